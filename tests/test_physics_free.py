"""Physics of the free (non-rolling, unloaded) wheel: Eq. 10, the n = 0 mode, hub mass, damping, sensors.

Every reference value is computed here from a closed form, independently of mew's assembly; the
tolerances say what each comparison can be expected to reach.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq

from mew.errors import MewPhysicsError, MewWarning
from mew.modes import modes, unstable_n0_frequency
from mew.params import SensorMass, paper_wheel
from mew.system import assemble
from tests.physics_helpers import eq10_omega

# MewWarning ignored (tests/conftest.py): the n = 0 exclusion warning is tested explicitly below;
# elsewhere it is expected noise
pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")


def test_free_frequencies_equal_eq10_for_n_1_to_20():
    p = paper_wheel().undamped()
    ms = modes(assemble(p, harmonics=20), method="dense")
    assert len(ms) == 40  # both members of n = 1..20, no n = 0
    f = np.array([m.f_hz for m in ms])
    ref = np.repeat(eq10_omega(p, np.arange(1, 21)) / (2 * np.pi), 2)
    # The smeared model is diagonal in n, so Eq. 10 is exact; only eigen-solver round-off remains
    # (~1e-15 relative). 1e-9 catches any wrong coefficient or factor (they are O(1e-2) or larger).
    np.testing.assert_allclose(f, ref, rtol=1e-9)
    # the dominant-harmonic labels follow the pairs
    assert [m.n for m in ms] == list(np.repeat(np.arange(1, 21), 2))
    assert all(m.zeta == 0.0 for m in ms)
    # spot values of the published wheel (n = 1..3), as printed by mew elsewhere
    np.testing.assert_allclose(f[[0, 2, 4]], [32.1429, 94.4990, 112.6110], atol=5e-5)


def test_hinge_count_scales_both_foundation_stiffnesses_not_EI():
    p12, p6 = paper_wheel(), paper_wheel(6)
    # exact arithmetic up to one rounding (N/12 = 0.5 is exact in binary)
    assert p6.hinges == 6
    assert p6.k_r == pytest.approx(0.5 * p12.k_r, rel=1e-15)
    assert p6.k_v == pytest.approx(0.5 * p12.k_v, rel=1e-15)
    assert p6.EI == p12.EI
    # per-hinge stiffness is the same wheel's hinge: k * 2 pi R / N unchanged
    np.testing.assert_allclose(p6.per_hinge(), p12.per_hinge(), rtol=1e-14)
    f6 = [m.f_hz for m in modes(assemble(p6.undamped(), harmonics=8), method="dense")][::2]
    np.testing.assert_allclose(f6, eq10_omega(p6, np.arange(1, 9)) / (2 * np.pi), rtol=1e-9)


def test_n0_with_negative_kv_is_refused_or_excluded_with_warning():
    p = paper_wheel().undamped()
    assert p.k_v < 0
    with pytest.raises(MewPhysicsError, match="k_v"):
        assemble(p, harmonics=10, include_n0=True)
    with pytest.warns(MewWarning, match="n = 0"):
        s = assemble(p, harmonics=10)
    assert "a0" not in s.basis.names
    assert any("n = 0" in note for note in s.notes)
    f0 = unstable_n0_frequency(p)
    # Eq. 10 at n = 0: sqrt(k_v / rho A) / 2 pi, imaginary for k_v < 0 (computed here by hand)
    ref = math.sqrt(-p.k_v / p.rhoA) / (2 * math.pi)
    assert f0.real == 0.0
    assert f0.imag == pytest.approx(ref, rel=1e-12)
    # DESIGN.md section 5: "about 108.9j Hz"; measured 108.851j Hz
    assert abs(f0.imag - 108.9) < 0.1


def test_n0_mode_with_positive_kv_is_eq10_at_n0():
    # with k_v > 0 the torsional mode may be kept: its frequency is Eq. 10 at n = 0 (the halved n = 0
    # mass and stiffness cancel in the ratio)
    p = paper_wheel(k_v=1.0e6).undamped()
    ms = modes(assemble(p, harmonics=6, include_n0=True), method="dense")
    tors = [m for m in ms if m.kind == "torsion"]
    assert len(tors) == 1
    assert tors[0].f_hz == pytest.approx(math.sqrt(p.k_v / p.rhoA) / (2 * math.pi), rel=1e-9)


def test_hub_mass_rigid_modes_and_reduced_mass_n1():
    p = paper_wheel().undamped()
    s = assemble(p, ["ring", "smeared_foundation", "hub_mass"], harmonics=20)
    assert s.basis.hub_dofs == ("x", "z", "psi")
    ms = modes(s, method="dense")
    rigid = [m for m in ms if m.kind == "rigid"]
    assert len(rigid) == 3 and all(m.f_hz == 0.0 for m in rigid)
    flex = [m for m in ms if m.kind != "rigid"]
    k1 = math.pi * p.R * (p.k_r + p.k_v)  # n = 1 generalised stiffness [N/m]
    m_ring = 2 * math.pi * p.R * p.rhoA  # = n = 1 generalised mass pi R rho A (1 + 1)
    ref = math.sqrt(k1 * (1 / m_ring + 1 / p.hub_mass)) / (2 * math.pi)
    # two-mass oscillator, exact for the smeared foundation (the hub couples to n = 1 only):
    # measured 81.4275 Hz; only round-off remains, 1e-9 would catch a mass or coupling error
    assert [m.n for m in flex[:2]] == [1, 1]
    np.testing.assert_allclose([flex[0].f_hz, flex[1].f_hz], ref, rtol=1e-9)
    # the hub leaves n >= 2 untouched (no inertial coupling): still Eq. 10
    f = np.array([m.f_hz for m in flex[2:12]])
    np.testing.assert_allclose(f, np.repeat(eq10_omega(p, np.arange(2, 7)) / (2 * np.pi), 2), rtol=1e-9)


@pytest.mark.parametrize("eta", [0.05, 0.2])
def test_hysteretic_damping_ratio_is_exact_complex_stiffness_root(eta):
    # K (1 + i eta) with no viscous damping: s^2 = -w^2 (1 + i eta), so
    # s = i w (1 + eta^2)^(1/4) exp(i phi / 2), phi = atan(eta):
    #   zeta = -Re(s)/|s| = sin(phi / 2)            (~ eta / 2 for small eta)
    #   f    = Im(s)/2 pi = f_n (1 + eta^2)^(1/4) cos(phi / 2)
    p = replace(paper_wheel().undamped(), eta=eta)
    ms = modes(
        assemble(p, ["ring", "smeared_foundation", "hysteretic_damping"], harmonics=20), method="dense"
    )
    assert len(ms) == 40  # the mirror roots (Re > 0, Im < 0) of the non-causal model are not modes
    phi = math.atan(eta)
    fn = np.repeat(eq10_omega(p, np.arange(1, 21)) / (2 * np.pi), 2)
    # closed forms, exact for a stiffness-proportional complex stiffness: 1e-9 is round-off headroom
    np.testing.assert_allclose([m.zeta for m in ms], math.sin(phi / 2), rtol=1e-9)
    np.testing.assert_allclose([m.f_hz for m in ms], fn * (1 + eta**2) ** 0.25 * math.cos(phi / 2), rtol=1e-9)
    # zeta = eta/2 - 3 eta^3/16 + O(eta^5): "close to eta/2"
    assert abs(math.sin(phi / 2) - eta / 2) < 0.2 * eta**3


def test_sensor_mass_at_zero_matches_secular_equation():
    """A point mass m at theta = 0 (absolute motion, kinetic energy m (v'^2 + w'^2)/2).

    At theta = 0, v = sum a_p and w = -sum p b_p: the a-family (w ~ sin n theta, a radial node at the
    mass) and the b-family (w ~ cos n theta) decouple, and each is a rank-one mass update with
    u_p = 1 (a) or u_p = -p (b). Its frequencies are the roots of the secular equation
        1 = lam m sum_p u_p^2 / (k_p - lam m_p),
    one in each interval (lam_{n-1}, lam_n). So BOTH members of every pair drop: the member with the
    radial node still carries the mass tangentially (v(0) = a_n) and drops about n^2 times less.
    (The brief's "leaves the node member unchanged" would hold for a purely radial mass only.)
    """
    p0 = paper_wheel().undamped()
    m_s = 0.05
    H = 20
    p = replace(p0, sensor_masses=(SensorMass(0.0, m_s),))
    s = assemble(p, ["ring", "smeared_foundation", "sensor_mass"], harmonics=H)
    ms = modes(s, method="dense")
    n = np.arange(1, H + 1, dtype=float)
    piR = math.pi * p.R
    kp = piR * (p.EI * n**2 * (n**2 - 1) ** 2 / p.R**4 + p.k_r * n**2 + p.k_v)
    mp = piR * p.rhoA * (1 + n**2)
    lam0 = kp / mp

    def roots(u):
        g = lambda lam: 1.0 - lam * m_s * np.sum(u**2 / (kp - lam * mp))  # noqa: E731
        out, lo = [], 0.0
        for k in range(H):
            hi = lam0[k]
            eps = 1e-13 * hi
            out.append(brentq(g, lo + eps if lo else 0.0, hi - eps, xtol=1e-14 * hi, rtol=1e-15))
            lo = hi
        return np.sqrt(np.array(out)) / (2 * np.pi)

    fa, fb = roots(np.ones(H)), roots(-n)
    f = np.array([m.f_hz for m in ms])
    ref = np.sort(np.concatenate([fa, fb]))
    # same truncated model solved two ways (rank-one secular equation vs dense eigen-solve): only
    # root-finding and round-off differ, so 1e-9 relative
    np.testing.assert_allclose(f[:30], ref[:30], rtol=1e-9)
    # both members lower than the bare pair, the radial-node member much less (~ 1/n^2 of the shift)
    f_bare = eq10_omega(p0, n) / (2 * np.pi)
    assert np.all(fa < f_bare) and np.all(fb < f_bare)
    da, db = 1 - fa[1:6] / f_bare[1:6], 1 - fb[1:6] / f_bare[1:6]
    np.testing.assert_allclose(db / da, n[1:6] ** 2, rtol=0.05)  # first-order Rayleigh ratio
    # and the modes of the a-family really have a radial node at the mass
    pw = s.basis.shapes(0.0)[1][0]
    for m in ms[:10]:
        node = abs(pw @ m.shape) < 1e-9 * np.max(
            np.abs(s.basis.shapes(np.linspace(0, 6.28, 64))[1] @ m.shape)
        )
        in_a = np.min(np.abs(fa - m.f_hz)) < 1e-9 * m.f_hz
        assert node == in_a
