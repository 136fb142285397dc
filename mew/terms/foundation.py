"""``smeared_foundation`` (Eq. 21-22) and ``hysteretic_damping``.

The hinges smeared round the circumference: radial k_r and tangential k_v [N/m^2], viscous c_r, c_v
[N s/m^2]. Per unit length, harmonic n: stiffness k_r n^2 + k_v, damping n^2 c_r + c_v (times pi R;
n = 0 halved). They act on the ring's motion relative to the hub.

``hysteretic_damping``: structural damping, loss factor eta, as the complex stiffness K (1 + i eta) of
the elastic ring and its foundation (bending + foundation or hinges). Exact in the frequency domain
(FRFs) and for eigenvalues; a time-domain run needs an equivalent viscous damping (eta k / omega).
"""

from __future__ import annotations

from mew.terms.base import Context, Matrices, harmonic_diag


def foundation_matrices(ctx: Context):
    p = ctx.params
    K = harmonic_diag(ctx.basis, lambda n: ctx.piR * (p.k_r * n * n + p.k_v))
    C = harmonic_diag(ctx.basis, lambda n: ctx.piR * (ctx.c_r * n * n + ctx.c_v))
    return K, C


def add_smeared_foundation(ctx: Context, m: Matrices) -> None:
    K, C = foundation_matrices(ctx)
    m.K += K
    m.C += C


def add_hysteretic(ctx: Context, m: Matrices) -> None:
    """Kh = eta * (elastic stiffness assembled so far): call after the ring and foundation terms."""
    m.Kh += ctx.params.eta * m.K
