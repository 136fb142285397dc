"""``rotation``: the spinning ring (Eq. 4, 20-25), in the ring-fixed or the ground-fixed frame.

Ring-fixed frame (turns with the ring and the hub; the hinges and their damping are fixed there). From
the kinetic energy of Eq. 4 with w = -v', per unit length and harmonic n:

* Coriolis: gyroscopic block [[0, gamma], [-gamma, 0]] on (a_n, b_n) with gamma_n = -4 rho A n Omega;
* centrifugal softening -rho A (n^2 + 1) Omega^2;
* optionally (``hoop_tension``) the centrifugal hoop pre-stress sigma0 = rho Omega^2 R^2, i.e. the
  ``pretension`` stiffness rho A Omega^2 (n^2 - 1)^2 (n >= 0 here: at n = 0 it cancels the spurious
  centrifugal term of a rigid rotation exactly);
* no circulatory term: the foundation turns with the ring.

Then the ring-frame frequencies are, in rad/s (derived, not Eq. 13 as printed):
    with hoop tension:    omega = sqrt(w_n^2 + Omega^2 n^2 (n^2-1)^2/(n^2+1)^2) +- 2 n Omega/(n^2+1)
    without:              omega = sqrt(w_n^2 + Omega^2 (4 n^2/(n^2+1)^2 - 1)) +- 2 n Omega/(n^2+1)
(Eq. 13 read in rad/s is the first line), a forward/backward split of 2/(n^2+1) times 2 n Omega (Bryan).

Ground-fixed frame (the contact patch and road are fixed there): substituting q_ring = R(-n Omega t)
q_ground harmonic by harmonic (R the rotation of (a_n, b_n) by n Omega t) gives, for blocks that commute
with the rotation (axisymmetric terms),

    M q'' + (C + G - 2 n Omega M J) q' + (K - n^2 Omega^2 M - n Omega (C + G) J) q = f,  J = [[0,-1],[1,0]]

i.e. gamma_n = 2 rho A n (n^2 - 1) Omega, the circulatory tau_n = n Omega c_n of Eq. 25, and the
stiffness change (zero with hoop tension; -rho A Omega^2 (n^2-1)^2 without). Every frequency moves by
n Omega from the ring frame; the split becomes (n^2 - 1)/(n^2 + 1) times 2 n Omega. Hub translations are
inertial coordinates already and are not transformed. Non-axisymmetric terms (discrete or slack hinges,
sensor masses) are time-periodic in the ground frame while spinning: refused here.
"""

from __future__ import annotations

import numpy as np

from mew.errors import MewPhysicsError
from mew.terms.base import Context, Matrices, harmonic_diag

_J = np.array([[0.0, -1.0], [1.0, 0.0]])


def add_rotation_ring_frame(ctx: Context, m: Matrices) -> None:
    p, b, W = ctx.params, ctx.basis, ctx.omega
    if W == 0.0:
        return
    for n in range(1, b.n_max + 1):
        i, j = b.pair(n)
        g = -4 * p.rhoA * n * W * ctx.piR  # gamma_n (Eq. 23), upper right of the block
        m.G[i, j] += g
        m.G[j, i] -= g
    hoop = (lambda n: (n * n - 1) ** 2) if ctx.hoop_tension else (lambda n: 0.0)
    m.K += harmonic_diag(b, lambda n: ctx.piR * p.rhoA * W**2 * (hoop(n) - (n * n + 1)))


def to_ground_frame(ctx: Context, m: Matrices) -> None:
    """Transform the ring-ring blocks from the ring frame to the ground frame (in place)."""
    b, W = ctx.basis, ctx.omega
    if W == 0.0:
        return
    nr = b.n_ring
    # every ring-ring block must be axisymmetric: block-diagonal in n, commuting with J
    for name in ("M", "G", "C", "K", "Kh"):
        A = getattr(m, name)[:nr, :nr]
        D = np.zeros_like(A)
        for n in range(1, b.n_max + 1):
            i, j = b.pair(n)
            blk = A[i : j + 1, i : j + 1]
            if not np.allclose(blk @ _J, _J @ blk, rtol=1e-9, atol=1e-9 * (abs(blk).max() + 1e-300)):
                raise MewPhysicsError(_PERIODIC)
            D[i : j + 1, i : j + 1] = blk
        if b.include_n0:
            D[0, 0] = A[0, 0]
        if not np.allclose(A, D, rtol=0, atol=1e-9 * (abs(A).max() + 1e-300)):
            raise MewPhysicsError(_PERIODIC)
    if np.any(m.Kh):
        raise MewPhysicsError(
            "hysteretic_damping with rotation in the ground frame has no frequency-independent form "
            "(the loss acts at the material frequency): use frame='ring' or viscous damping"
        )
    Gn, Kn = m.G.copy(), m.K.copy()
    for n in range(1, b.n_max + 1):
        i, j = b.pair(n)
        s = slice(i, j + 1)
        Mb, Cb, Gb, Kb = m.M[s, s], m.C[s, s], m.G[s, s], m.K[s, s]
        Gn[s, s] = Gb - 2 * n * W * Mb @ _J
        Kn[s, s] = Kb - n * n * W**2 * Mb - n * W * (Cb + Gb) @ _J
    m.G[:], m.K[:] = Gn, Kn


_PERIODIC = (
    "a spinning wheel with non-axisymmetric terms (discrete or slack hinges, sensor masses) is "
    "time-periodic in the ground frame (hinges pass the contact at N*Omega): it has no eigenproblem; "
    "use frame='ring' without ground contact, or a time-domain simulation"
)
