"""``ring``: inertia and bending of the inextensible ring (Eq. 7-10), and ``pretension`` (Eq. 7).

Per unit length, harmonic n: mass rho A (1 + n^2) and bending stiffness EI n^2 (n^2 - 1)^2 / R^4; the
generalised matrices are these times pi R (the integral of cos^2 over the ring times R), halved for
n = 0. With the hub as a rigid body the ring's kinetic energy uses absolute velocities: the ring's
coordinates are relative to the hub and the hub's translation enters harmonic 1 (a1 = -X, b1 = Z) and
its rotation harmonic 0 (a0 = 2 R psi), so the mass matrix couples the hub to n = 1 (and n = 0) only.
"""

from __future__ import annotations

import numpy as np

from mew.terms.base import Context, Matrices, harmonic_diag


def hub_map(ctx: Context) -> np.ndarray:
    """T (n_ring x n_hub): ring coordinates of a unit rigid motion of each hub coordinate."""
    b = ctx.basis
    T = np.zeros((b.n_ring, len(b.hub_dofs)))
    for j, d in enumerate(b.hub_dofs):
        if d == "x":
            T[b.pair(1)[0], j] = -1.0
        elif d == "z":
            T[b.pair(1)[1], j] = 1.0
        elif d == "psi" and b.include_n0:
            T[0, j] = 2 * b.R
    return T


def add_ring(ctx: Context, m: Matrices) -> None:
    p, b = ctx.params, ctx.basis
    Mr = harmonic_diag(b, lambda n: ctx.piR * p.rhoA * (1 + n * n))[: b.n_ring, : b.n_ring]
    Kb = harmonic_diag(b, lambda n: ctx.piR * p.EI * n * n * (n * n - 1) ** 2 / p.R**4)
    m.K += Kb
    nr = b.n_ring
    T = hub_map(ctx)
    m.M[:nr, :nr] += Mr
    if b.hub_dofs:
        m.M[:nr, nr:] += Mr @ T
        m.M[nr:, :nr] += T.T @ Mr
        m.M[nr:, nr:] += T.T @ Mr @ T
        if "psi" in b.hub_dofs and not b.include_n0:
            # the ring turns rigidly with the hub when n = 0 is excluded
            j = nr + b.hub_dofs.index("psi")
            m.M[j, j] += p.ring_mass * p.R**2


def add_pretension(ctx: Context, m: Matrices) -> None:
    """Hoop pre-stress sigma0 [Pa]: stiffness sigma0 A (n^2 - 1)^2 / R^2 per unit length, n >= 1."""
    p = ctx.params
    m.K += harmonic_diag(
        ctx.basis, lambda n: ctx.piR * p.sigma0 * p.A * (n * n - 1) ** 2 / p.R**2 if n >= 1 else 0.0
    )
