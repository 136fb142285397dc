"""``tread_damping`` and ``mass_damping``: viscous damping that does not scale with the hinge count.

Why these exist (the Table 4 trend, issue 11 point 5). The library's viscous damping is the hinges'
(``smeared_foundation``: c_r, c_v per unit length, scaled with the hinge count N like k_r, k_v by
:meth:`mew.params.WheelParams.with_hinges`). For the free wheel with the hub fixed (Eq. 10) every
harmonic n is a one-degree-of-freedom oscillator per unit length,

    m_n = rho A (1 + n^2),   k_n = EI n^2 (n^2 - 1)^2 / R^4 + k_r n^2 + k_v,   c_n = c_r n^2 + c_v,

    s = -c_n / (2 m_n) +- i sqrt(k_n / m_n - c_n^2 / (4 m_n^2)),   zeta_n = -Re s / |s| = c_n / (2 sqrt(k_n m_n))

(exact, not a small-damping approximation). With c_n and k_n both proportional to N (the hinges'
damping) zeta_n ~ sqrt(N) at low n: it RISES with the hinge count, while Table 4 falls (n = 1: 6.85 %
at 6 hinges, 3.92 % at 18). A damping coefficient that does not depend on N gives zeta_n ~ 1 /
sqrt(k_n(N)), falling with N: at n = 1, 2, where the foundation carries ~98 % of k_n, as N^(-1/2),
which is what Table 4 shows there (zeta(6)^2 / zeta(18)^2 = 3.05 and 3.00 at n = 1, 2 against the
model's k_n(18) / k_n(6) = 3.00, 2.93). Such damping sits outside the hinges: in the rubber coating of
the ring, or in the air around it. Two forms:

``tread_damping`` (c_tread_r, c_tread_v [N s/m^2], per unit length of ring, the same for every hinge
count): radial and tangential dashpots of the foundation's form, acting on the ring's motion relative
to the hub and turning with the ring (like the hinges),

    C += pi R (c_tread_r n^2 + c_tread_v)   per harmonic (n = 0 halved),

so c_n = (c_r + c_tread_r) n^2 + c_v + c_tread_v: with the baseline's per-hinge c_r(N), c_v(N) it is
the mix c(N) = c0 + c1 N of :mod:`mew.damping`'s Table 4 law. c_tread_v may be negative (like k_v and
the law's c_v, a smeared fit parameter, not a physical tangential dashpot; a mode stays damped while
c_n > 0).

``mass_damping`` (alpha_m [1/s]): every mass element damped against the surrounding air in proportion
to its mass, C += alpha_m M (the whole mass matrix assembled before it: ring, hub, sensor and lumped
masses). The modes of (M, K) stay the modes, and for every one of them, hub modes included,

    s^2 + alpha_m s + w_n^2 = 0,   zeta_n = alpha_m / (2 w_n)   (exact while alpha_m < 2 w_n).

On the ring alone (hub fixed) it is the special case c_tread_r = c_tread_v = alpha_m rho A of
``tread_damping`` (M = pi R rho A (1 + n^2)); it falls as 1 / w_n with n, faster than Table 4 does.

Ring-proportional (Kelvin-Voigt) damping of the bending, C = beta K_bend, gives zeta_n ~ n^4 beta EI / w_n
and rises steeply with n: not offered (benchmarks/table4.py: chi2 436 on the 24 ratios with the
per-hinge law, against 25 with tread_damping).
"""

from __future__ import annotations

import math

from mew.terms.base import Context, Matrices, harmonic_diag


def add_tread_damping(ctx: Context, m: Matrices) -> None:
    """C += pi R (c_tread_r n^2 + c_tread_v) on the ring's harmonics [N s/m]."""
    p = ctx.params
    if p.c_tread_r or p.c_tread_v:
        m.C += harmonic_diag(ctx.basis, lambda n: ctx.piR * (p.c_tread_r * n * n + p.c_tread_v))


def add_mass_damping(ctx: Context, m: Matrices) -> None:
    """C += alpha_m M (the mass assembled so far: call after every mass term)."""
    if ctx.params.alpha_m:
        m.C += ctx.params.alpha_m * m.M


def viscous_modal_zeta(c_n: float, k_n: float, m_n: float) -> float:
    """Damping ratio [-] of a one-harmonic oscillator with damping c_n [N s/m^2], stiffness k_n
    [N/m^2] and mass m_n [kg/m] per unit length: c_n / (2 sqrt(k_n m_n)) (exact, module doc)."""
    return float(c_n / (2.0 * math.sqrt(k_n * m_n)))


def mass_modal_zeta(alpha_m: float, omega_n: float) -> float:
    """Damping ratio [-] of an undamped mode of natural frequency omega_n [rad/s] under mass-proportional
    damping alpha_m [1/s]: alpha_m / (2 omega_n) (exact, module doc)."""
    return float(alpha_m / (2.0 * omega_n))
