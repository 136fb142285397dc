"""Reduction: the dominant Arnoldi modes of an assembled system as a ``control.StateSpace``.

Ritz basis (DESIGN.md section 6), all inside the coordinates that satisfy the contact constraints:

* fixed-interface modes: the dominant (lowest) modes of the system with the hub held and the contact
  points pinned (Eq. 60), found by ARPACK shift-invert (:func:`mew.modes.modes`); for a spinning or
  damped system the real and imaginary parts of each complex mode shape (the pair spans an invariant
  subspace, so the kept eigenvalues are exact);
* the hub's static constraint mode (hub up 1 m, road held: Craig-Bampton boundary coordinate) when the
  hub coordinate z is present;
* static attachment (residual flexibility) modes of every point-force input, so the static response is
  exact and the truncated modes' flexibility is not lost;
* the road's static constraint mode enters as the input coordinate (:mod:`mew.linear`).

The basis is M-orthonormalised and the model projected (Rayleigh-Ritz). With a hub coordinate it is
kept explicit: the first reduced coordinate is the hub's vertical displacement.
"""

from __future__ import annotations

from dataclasses import replace

import control
import numpy as np
import scipy.linalg as sla

from mew.errors import MewInputError
from mew.linear import ROAD, PointForce, build, state_space_matrices
from mew.modes import modes
from mew.system import System


def m_orthonormalise(V: np.ndarray, M: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """M-orthonormal basis of span(V), dropping (numerically) dependent vectors."""
    L = np.linalg.cholesky((M + M.T) / 2)
    W = L.T @ V
    W = W / np.linalg.norm(W, axis=0, keepdims=True)  # unit columns: the tolerance is then relative to each
    U, sv, _ = np.linalg.svd(W, full_matrices=False)
    keep = sv > tol * sv.max()
    return sla.solve_triangular(L.T, U[:, keep])


def fixed_interface_modes(system: System, n_modes: int | None, f_max: float | None):
    """Mode shapes (full coordinates, hub coordinates zero) of the hub-held, contact-pinned system."""
    b = system.basis
    nr = b.n_ring
    if b.hub_dofs:
        from mew.basis import Basis

        sub_basis = Basis(b.n_max, b.include_n0, (), b.R)
        mats = system.mats.copy()
        for name in ("M", "G", "C", "K", "Kh"):
            setattr(mats, name, getattr(mats, name)[:nr, :nr].copy())
        mats.f0 = mats.f0[:nr].copy()
        contact = system.contact
        if contact is not None:
            contact = replace(contact, H=contact.H[:nr], Kgeo=contact.Kgeo[:nr, :nr], q=contact.q[:nr])
        sub = replace(system, basis=sub_basis, mats=mats, contact=contact)
    else:
        sub = system
    ms = modes(sub, method="arnoldi", k=n_modes, f_max=f_max, include_rigid=False)
    X = np.zeros((b.size, 2 * len(ms)))
    for i, m in enumerate(ms):
        X[:nr, 2 * i] = np.real(m.shape[:nr])
        X[:nr, 2 * i + 1] = np.imag(m.shape[:nr])
    return X, ms


def ritz_basis(system: System, inputs, n_modes: int | None = None, f_max: float | None = None) -> np.ndarray:
    """M-orthonormal Ritz basis (columns) in full coordinates; see module docstring."""
    b = system.basis
    X, _ = fixed_interface_modes(system, n_modes, f_max)
    cols = [X]
    K = np.real(system.mats.K)
    M = system.M
    N = sla.null_space(system.contact.H.T) if system.contact is not None else np.eye(system.size)
    Kz = N.T @ K @ N
    Mz = N.T @ M @ N
    # a free hub makes K singular: attachment modes with a small mass shift (inertia-relief-like)
    try:
        cond = np.linalg.cond(Kz)
    except np.linalg.LinAlgError:
        cond = np.inf
    Ks = Kz if cond < 1e12 else Kz + (2 * np.pi * 1.0) ** 2 * Mz
    forces = []
    if "z" in b.hub_dofs:
        e = np.zeros(system.size)
        e[b.index("hub_z")] = 1.0
        forces.append(e)
    for u in inputs:
        if isinstance(u, PointForce):
            from mew.linear import point_rows

            forces.append(point_rows(system, u.angle_deg, u.direction))
    if forces:
        Fz = N.T @ np.array(forces).T
        cols.append(N @ np.linalg.solve(Ks, Fz))
    if b.hub_dofs and system.contact is None:
        # rigid-body motions of the free hub (ring moving with it)
        for d in b.hub_dofs:
            e = np.zeros(system.size)
            e[b.index(f"hub_{d}")] = 1.0
            cols.append(e[:, None])
    V = np.hstack(cols)
    V = N @ np.linalg.lstsq(N, V, rcond=None)[0]  # stay exactly in the constraint space
    return m_orthonormalise(V, M)


def reduce(system: System, inputs, outputs, *, n_modes: int | None = None, f_max: float | None = 400.0,
           name: str = "mew") -> control.StateSpace:
    """Reduced state space of ``system`` with named inputs and outputs (python-control StateSpace).

    inputs: PointForce, 'hub_force', 'road' (expands to z_road, z_road_dot, z_road_ddot); outputs:
    PointResponse, 'hub_z', 'hub_v', 'hub_a', 'contact_force'. n_modes / f_max [Hz]: the
    fixed-interface modes kept (the lowest n_modes, or all up to f_max). States are
    [p, p'] with p the Ritz coordinates [m-ish, M-normalised].
    """
    return reduce_with_basis(system, inputs, outputs, n_modes=n_modes, f_max=f_max, name=name)[0]


def reduce_with_basis(system: System, inputs, outputs, *, n_modes: int | None = None,
                      f_max: float | None = 400.0, name: str = "mew") -> tuple[control.StateSpace, np.ndarray]:
    """:func:`reduce` and its Ritz basis T (full coordinates q = T p + road mode z_road)."""
    if n_modes is None and f_max is None:
        raise MewInputError("give n_modes or f_max for the reduction")
    if np.iscomplexobj(system.K):
        raise MewInputError("hysteretic damping has no real state space: use viscous damping for reduction")
    T = ritz_basis(system, inputs, n_modes, f_max)
    model = build(system, inputs, outputs, T)
    A, B, C, D = state_space_matrices(model)
    ss = control.ss(A, B, C, D, inputs=model.input_names, outputs=model.output_names, name=name)
    return ss, T


def full_state_space(system: System, inputs, outputs):
    """(A, B, C, D, input_names, output_names) of the unreduced model (the reference for reduction)."""
    model = build(system, inputs, outputs)
    A, B, C, D = state_space_matrices(model)
    return A, B, C, D, model.input_names, model.output_names


__all__ = ["reduce", "reduce_with_basis", "full_state_space", "ritz_basis", "fixed_interface_modes", "ROAD"]
