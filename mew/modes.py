"""Eigen-solutions: natural frequencies, damping and mode shapes of an assembled system.

First-order descriptor form with x = [q, q', lambda] (lambda the contact-force perturbations when the
system has ground contact):

    E x' = A x,  E = diag(I, M, 0),  A = [[0, I, 0], [-K, -C, -H], [H^T, 0, 0]]

(H^T q = 0: the contact points stay on the fixed ground, Eq. 54; Kgeo of Eq. 55 is in K). The pencil
(A, E) has the physical eigenvalues s plus infinite ones from the constraints. ``method='arnoldi'``
finds the dominant (lowest) modes with ARPACK in shift-invert mode, operator (A - sigma E)^-1 E, whose
largest eigenvalues nu give s = sigma + 1/nu and whose infinite eigenvalues map to nu = 0;
``method='dense'`` solves the whole generalised problem with LAPACK (the cross-check).

A mode is reported once, with Im(s) > 0: f_hz = Im(s) / 2 pi (damped natural frequency, in the
system's frame), zeta = -Re(s) / |s|. Labels: the dominant harmonic n (largest share of kinetic
energy) and the kind: 'cos' / 'sin' (radial shape w ~ cos n theta or sin n theta; with ground contact
'cos' is symmetric about the contact point), 'forward' / 'backward' (travelling toward increasing /
decreasing theta, i.e. with / against the spin) for a spinning axisymmetric wheel, 'rigid' for the
zero-frequency rigid-body modes of a free hub, 'hub' when the hub coordinates dominate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse.linalg as spla

from mew.errors import MewPhysicsError
from mew.system import System

RIGID_HZ = 1e-3


@dataclass
class Mode:
    """One mode: s [rad/s] complex eigenvalue, f_hz [Hz] damped frequency, zeta [-], shape (q, complex)."""

    s: complex
    f_hz: float
    zeta: float
    n: int
    kind: str
    shape: np.ndarray
    frame: str

    @property
    def label(self) -> str:
        return "rigid" if self.kind == "rigid" else f"n={self.n} {self.kind}"

    @property
    def f_undamped_hz(self) -> float:
        return abs(self.s) / (2 * np.pi)

    def to_dict(self) -> dict:
        return {"label": self.label, "n": self.n, "kind": self.kind, "f_hz": self.f_hz,
                "zeta": self.zeta, "frame": self.frame}


def pencil(system: System) -> tuple[np.ndarray, np.ndarray]:
    """(A, E) of the first-order descriptor form (see module docstring)."""
    n = system.size
    H = system.contact.H if system.contact is not None else np.zeros((n, 0))
    m = H.shape[1]
    K, C, M = system.K, system.C, system.M
    dtype = complex if np.iscomplexobj(K) else float
    A = np.zeros((2 * n + m, 2 * n + m), dtype=dtype)
    E = np.zeros((2 * n + m, 2 * n + m))
    A[:n, n : 2 * n] = np.eye(n)
    A[n : 2 * n, :n] = -K
    A[n : 2 * n, n : 2 * n] = -C
    A[n : 2 * n, 2 * n :] = -H
    A[2 * n :, :n] = H.T
    E[:n, :n] = np.eye(n)
    E[n : 2 * n, n : 2 * n] = M
    return A, E


def eigenvalues(system: System, method: str = "dense", k: int = 12, sigma: float | None = None):
    """Eigenvalues s and q-parts of the eigenvectors (columns).

    ``dense``: all finite eigenvalues. ``arnoldi``: the ``k`` modes nearest ``sigma`` (default: 0, or
    just below 0 when a free hub makes A singular), 2k eigenvalues counting conjugates.
    """
    n = system.size
    if method == "dense":
        # The cross-check route: the constraints eliminated exactly (q = N z, N spanning the null space
        # of H^T), then a standard eigenproblem. (QZ on the index-3 descriptor pencil itself loses
        # accuracy on the high modes; the Arnoldi route below works on the pencil.)
        N = null_basis(system)
        M, C, K = (N.T @ X @ N for X in (system.M, system.C, system.K))
        nz = N.shape[1]
        Az = np.zeros((2 * nz, 2 * nz), dtype=complex if np.iscomplexobj(K) else float)
        Az[:nz, nz:] = np.eye(nz)
        Az[nz:, :nz] = -np.linalg.solve(M, K)
        Az[nz:, nz:] = -np.linalg.solve(M, C)
        w, V = sla.eig(Az)
        return w, N @ V[:nz]
    A, E = pencil(system)
    if method != "arnoldi":
        raise ValueError(f"method must be 'dense' or 'arnoldi', got {method!r}")
    if sigma is None:
        sigma = -2 * np.pi * 0.5 if system.basis.hub_dofs else 0.0
    nev = min(2 * k, A.shape[0] - 2)
    # the shift-invert operator (A - sigma E)^-1 E, formed once: the systems here are small and dense
    Op = sla.lu_solve(sla.lu_factor(A - sigma * E), E.astype(A.dtype))
    op = spla.aslinearoperator(Op)
    v0 = np.random.default_rng(0).standard_normal(A.shape[0])  # a fixed start: reproducible bases
    nu, V = spla.eigs(op, k=nev, which="LM", tol=1e-13, ncv=min(A.shape[0], max(2 * nev + 1, 40)), v0=v0)
    keep = np.abs(nu) > 0
    s = sigma + 1.0 / nu[keep]
    return _complete_degenerate(system, s, V[:n, keep])


def partner_map(system: System) -> np.ndarray:
    """Rotation by a quarter wave of each harmonic: (a_n, b_n) -> (-b_n, a_n), hub (x, z) -> (z, -x).

    For an axisymmetric wheel without contact it maps a mode shape onto its degenerate partner.
    """
    b = system.basis
    P = np.zeros((b.size, b.size))
    if b.include_n0:
        P[0, 0] = 1.0
    for n in range(1, b.n_max + 1):
        i, j = b.pair(n)
        P[i, j] = -1.0
        P[j, i] = 1.0
    names = b.names
    if "hub_x" in names and "hub_z" in names:
        ix, iz = names.index("hub_x"), names.index("hub_z")
        P[ix, iz] = 1.0
        P[iz, ix] = -1.0
    if "hub_psi" in names:
        k = names.index("hub_psi")
        P[k, k] = 1.0
    return P


def _complete_degenerate(system: System, s: np.ndarray, V: np.ndarray):
    """A Krylov method finds one vector per multiple eigenvalue: rebuild the degenerate pairs.

    For an axisymmetric wheel without contact, every eigenvalue of harmonic n >= 1 is double (cos and
    sin partners). Within each cluster of equal eigenvalues the vectors are replaced by an orthonormal
    basis of span(V, P V) (P the quarter-wave rotation), which is the whole eigenspace.
    """
    if system.contact is not None or not system.axisymmetric:
        return s, V
    P = partner_map(system)
    order = np.argsort(s.imag)
    s, V = s[order], V[:, order]
    out_s, out_V = [], []
    i = 0
    tol = 1e-7
    while i < s.size:
        j = i + 1
        while j < s.size and abs(s[j] - s[i]) <= tol * max(abs(s[i]), 1.0):
            j += 1
        if j - i == 1:  # a simple eigenvalue: nothing to complete
            out_s.append(s[i])
            out_V.append(V[:, i])
            i = j
            continue
        block = V[:, i:j]
        span = np.hstack([block, P @ block])
        U, sv, _ = np.linalg.svd(span, full_matrices=False)
        r = int(np.sum(sv > 1e-6 * sv[0]))
        # the partner is an eigenvector only if the eigenvalue really is double: check the residual
        Q = s[i] ** 2 * system.M + s[i] * system.C + system.K
        good = [U[:, k] for k in range(r)
                if np.linalg.norm(Q @ U[:, k]) <= 1e-6 * np.linalg.norm(system.K @ U[:, k]) + 1e-30]
        vecs = good if len(good) >= (j - i) else [V[:, k] for k in range(i, j)]
        for v in vecs:
            out_s.append(s[i])
            out_V.append(v)
        i = j
    return np.asarray(out_s), np.array(out_V).T


def null_basis(system: System) -> np.ndarray:
    """Orthonormal basis N of the coordinates that satisfy the contact constraints (H^T N = 0)."""
    if system.contact is None:
        return np.eye(system.size)
    return sla.null_space(system.contact.H.T)


def _label(system: System, s: complex, x: np.ndarray) -> tuple[int, str]:
    b = system.basis
    nr = b.n_ring
    if abs(s) < 2 * np.pi * RIGID_HZ:
        return 0, "rigid"
    diagM = np.real(np.diag(system.M))
    energy = np.abs(x) ** 2 * diagM
    ring_e = energy[:nr]
    hub_e = energy[nr:].sum()
    harm = b.harmonics
    per_n = np.bincount(harm, weights=ring_e, minlength=b.n_max + 1)
    n = int(np.argmax(per_n))
    if hub_e > per_n.max():
        return n, "hub"
    if n == 0:
        return 0, "torsion"
    i, j = b.pair(n)
    a, bb = x[i], x[j]
    spinning_axi = system.omega > 0 and system.axisymmetric and system.contact is None
    if spinning_axi:
        return n, "forward" if np.imag(np.conj(a) * bb) < 0 else "backward"
    return n, "cos" if abs(bb) >= abs(a) else "sin"


def modes(system: System, *, method: str = "auto", k: int | None = None, f_max: float | None = None,
          include_rigid: bool = True) -> list[Mode]:
    """Modes of an assembled system sorted by frequency.

    method: 'dense', 'arnoldi' or 'auto' (Arnoldi when ``k`` or ``f_max`` limits the count); k: number
    of modes wanted; f_max [Hz]: all modes up to this frequency (Arnoldi grows k until it is reached).
    Refuses an unstable system (an eigenvalue with Re(s) > 0) with MewPhysicsError.
    """
    if method == "auto":
        # Arnoldi for the loaded (descriptor) problem when the count is limited; the free systems are
        # small and the dense solve is as fast and finds every degenerate pair directly
        method = "arnoldi" if (k is not None or f_max is not None) and system.contact is not None else "dense"
    if method == "dense":
        s, V = eigenvalues(system, "dense")
    else:
        kk = k or 12
        while True:
            try:
                s, V = eigenvalues(system, "arnoldi", k=kk)
            except spla.ArpackNoConvergence:
                s, V = eigenvalues(system, "dense")  # ARPACK gave up: the dense route always answers
                break
            if f_max is None or np.max(np.abs(s.imag)) / (2 * np.pi) > f_max or 2 * kk >= 2 * system.size - 2:
                break
            kk *= 2
    out: list[Mode] = []
    scale = max(1.0, float(np.max(np.abs(s))) if s.size else 1.0)
    hysteretic = np.iscomplexobj(system.K)
    for sj, xj in zip(s, V.T):
        if hysteretic and sj.imag < 0 and abs(sj) > 2 * np.pi * RIGID_HZ:
            # K (1 + i eta) holds for positive frequencies: s^2 = -w^2 (1 + i eta) has the physical root
            # s = i w sqrt(1 + i eta) (Im > 0, Re < 0) and a mirror -i w sqrt(1 + i eta) with Re > 0
            # (the non-causal side of the model; the physical one's conjugate stands for it). Not unstable.
            continue
        if sj.real > 1e-9 * scale and abs(sj) > 2 * np.pi * RIGID_HZ:
            f = abs(sj) / (2 * np.pi)
            raise MewPhysicsError(
                f"unstable mode: eigenvalue s = {sj:.4g} rad/s (growth rate {sj.real:.3g} 1/s, |s|/2pi = "
                f"{f:.3g} Hz); a time-domain run would diverge"
            )
        rigid = abs(sj) < 2 * np.pi * RIGID_HZ
        if not rigid and sj.imag <= 0:
            continue
        if rigid and not include_rigid:
            continue
        n, kind = _label(system, sj, xj)
        xj = xj / xj[np.argmax(np.abs(xj))]
        f = 0.0 if rigid else sj.imag / (2 * np.pi)
        zeta = 0.0 if rigid else -sj.real / abs(sj)
        out.append(Mode(complex(sj), float(f), float(zeta), n, kind, xj, system.frame))
    out.sort(key=lambda m: (m.f_hz, m.n))
    if any(m.kind == "rigid" for m in out):
        # a rigid mode shows as a (numerically split) pair of near-zero eigenvalues: keep one per coordinate
        rig = [m for m in out if m.kind == "rigid"]
        out = rig[: len(system.basis.hub_dofs)] + [m for m in out if m.kind != "rigid"]
    if f_max is not None:
        out = [m for m in out if m.f_hz <= f_max]
    if k is not None and f_max is None:
        out = out[:k]
    return out


def unstable_n0_frequency(params) -> complex:
    """The n = 0 'frequency' [Hz] sqrt(k_v / rho A) / 2 pi: imaginary when k_v < 0 (Eq. 10 at n = 0)."""
    return complex(np.sqrt(complex(params.k_v / params.rhoA))) / (2 * np.pi)


def check_stable(system: System) -> None:
    """Raise MewPhysicsError if any eigenvalue has positive real part."""
    modes(system, method="dense")


__all__ = ["Mode", "modes", "eigenvalues", "pencil", "null_basis", "unstable_n0_frequency", "check_stable", "MewPhysicsError"]
