"""The Table 4 trend against the hinge count: which damping mechanism fits, and why none fits all of it.

Table 4 of the paper gives the damping ratios of the free wheel's radial modes n = 1..6 for 6, 9, 12 and
18 hinges. For the free wheel with the hub fixed (Eq. 10) each harmonic is a one-degree-of-freedom
oscillator, so every mechanism's damping ratio is closed-form (mew/terms/viscous.py,
mew/terms/structural.py; equal to the assembled model's complex eigenvalues to 1e-9,
tests/test_physics_viscous.py):

    viscous      zeta_n = c_n / (2 sqrt(k_n m_n))          c_n the mechanism's damping per length
    structural   zeta_n = sin(atan(eta_n) / 2)               eta_n the loss factor's strain-energy mean

with k_n(N) = EI n^2 (n^2-1)^2 / R^4 + (N / 12)(k_r n^2 + k_v) (the published 12-hinge k_r, k_v, EI).
Each mechanism's parameters are fitted (least squares, 20 random starts) to the 24 ratios with the
table's assumed 10 % scatter, passive parameters >= 0 (the tangential c_v, c_tread_v signed); printed: chi2 and its parameters. (The diagnosis itself,
``mew diagnose mew/data/paper``, also refits k_r, k_v, EI on Table 3 and judges each term on held-out
rows with the bootstrap rule; this script is the mechanism comparison on Table 4 alone.)

Then the bound that no mechanism of the library escapes: a damping coefficient that does not fall with
the hinge count gives zeta_n(6) / zeta_n(18) <= sqrt(k_n(18) / k_n(6)) (viscous) and a loss factor that
does not depend on the hinge count <= k_n(18) / k_n(6) (all loss in the bending, none in the hinges);
both are printed beside Table 4's ratio.

Usage: ``python benchmarks/table4.py`` (a second; no options).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from mew.damping import TABLE4_ZETA_PCT
from mew.diagnose.data import TABLE_SIGMA_ZETA_REL
from mew.params import paper_free_k_m, paper_wheel


def table4_arrays():
    """Per tabulated ratio: hinge count N, harmonic n, k_n [N/m^2], m_n [kg/m], bending part of k_n,
    measured zeta [-] (24 entries)."""
    p = paper_wheel()
    n = np.arange(1, 7, dtype=float)
    rows = []
    for N, z in TABLE4_ZETA_PCT.items():
        k, m = paper_free_k_m(N, n)
        kb = p.EI * n**2 * (n**2 - 1) ** 2 / p.R**4
        rows += [(N, n[i], k[i], m[i], kb[i], z[i] / 100) for i in range(6)]
    return tuple(np.array(c) for c in zip(*rows))


def mechanisms():
    """name -> (parameter names, zeta(x) on the 24 entries)."""
    N, n, k, m, kb, _ = table4_arrays()
    s = N / 12.0  # the hinges' damping scales with the hinge count
    d = 2 * np.sqrt(k * m)
    kf = k - kb

    def hyst(eta):
        return np.sin(np.arctan(eta) / 2)

    return {
        "per-hinge viscous (the library's baseline)": (("c_r", "c_v"), lambda x: s * (n**2 * x[0] + x[1]) / d),
        "+ hysteretic_damping": (("c_r", "c_v", "eta"), lambda x: s * (n**2 * x[0] + x[1]) / d + hyst(x[2])),
        "+ hinge_loss": (("c_r", "c_v", "eta_hinge"), lambda x: s * (n**2 * x[0] + x[1]) / d + hyst(x[2] * kf / k)),
        "+ ring_loss": (("c_r", "c_v", "eta_ring"), lambda x: s * (n**2 * x[0] + x[1]) / d + hyst(x[2] * kb / k)),
        "+ ring Kelvin-Voigt beta K_bend": (("c_r", "c_v", "beta"),
                                            lambda x: (s * (n**2 * x[0] + x[1]) + x[2] * kb) / d),
        "+ mass_damping": (("c_r", "c_v", "alpha_m*rhoA"), lambda x: (s * (n**2 * x[0] + x[1]) + x[2] * m) / d),
        "+ tread_damping (constant c_tread_r, c_tread_v)": (
            ("c_r", "c_v", "c_tread_r", "c_tread_v"),
            lambda x: (s * (n**2 * x[0] + x[1]) + n**2 * x[2] + x[3]) / d),
        "tread_damping alone (no per-hinge part)": (("c_tread_r", "c_tread_v"), lambda x: (n**2 * x[0] + x[1]) / d),
        "tread_damping + hysteretic_damping": (("c_tread_r", "c_tread_v", "eta"),
                                               lambda x: (n**2 * x[0] + x[1]) / d + hyst(x[2])),
    }


#: parameters that are signed (smeared tangential dashpots); every other one is >= 0 (passive)
SIGNED = ("c_v", "c_tread_v")


def fit_mechanism(f, pars: tuple[str, ...], z: np.ndarray, seeds: int = 20):
    """Best least-squares fit of zeta model ``f`` (parameters ``pars``; all but :data:`SIGNED` kept
    >= 0, as the diagnosis's bounds do) to ``z`` with the table's scatter."""
    k = len(pars)
    lb = np.array([-np.inf if p in SIGNED else 0.0 for p in pars])
    best = None
    for seed in range(seeds):
        x0 = np.abs(np.random.default_rng(seed).standard_normal(k)) * np.array(
            [1e-2 if p.startswith(("eta", "beta")) else 1000.0 for p in pars])
        if "beta" in pars:
            x0[pars.index("beta")] = 1e-5
        sol = least_squares(lambda x: (f(x) - z) / (TABLE_SIGMA_ZETA_REL * z), x0, bounds=(lb, np.inf),
                            x_scale="jac")
        if best is None or sol.cost < best.cost:
            best = sol
    return best


def main() -> None:
    N, n, k, _, kb, z = table4_arrays()
    print(f"Table 4 (24 damping ratios, {TABLE_SIGMA_ZETA_REL:.0%} scatter): chi2 per mechanism (hub fixed, Eq. 10)")
    print(f"{'mechanism':52s} {'k':>2s} {'chi2':>8s}  parameters")
    for name, (pars, f) in mechanisms().items():
        sol = fit_mechanism(f, pars, z)
        ps = ", ".join(f"{a}={b:.4g}" for a, b in zip(pars, sol.x))
        print(f"{name:52s} {len(pars):2d} {2 * sol.cost:8.1f}  {ps}")
    print()
    print("6 vs 18 hinges: Table 4's ratio zeta(6)/zeta(18) against the most any mechanism whose damping")
    print("coefficient (or loss factor) does not fall with the hinge count can give")
    print("(viscous max = sqrt(k_n(18)/k_n(6)); loss max = k_n(18)/k_n(6); a sum of mechanisms is bounded by the larger)")
    print(f"{'n':>2s} {'table':>7s} {'viscous max':>12s} {'loss max':>9s}")
    for i in range(1, 7):
        a = (N == 6) & (n == i)
        b = (N == 18) & (n == i)
        ratio = float(z[a][0] / z[b][0])
        kr = float(k[b][0] / k[a][0])
        print(f"{i:2d} {ratio:7.3f} {np.sqrt(kr):12.3f} {kr:9.3f}")


if __name__ == "__main__":
    main()
