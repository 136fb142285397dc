"""``tread_damping`` and ``mass_damping`` (mew/terms/viscous.py): viscous damping that does not scale
with the hinge count, against an independent route (the complex eigenvalues of the assembled damped
model against each term's closed-form modal damping, 1e-9: both are exact, so only rounding is left)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla

from mew.errors import MewInputError
from mew.modes import modes
from mew.params import WheelParams, paper_wheel
from mew.system import assemble
from mew.terms.viscous import mass_modal_zeta, viscous_modal_zeta

TREAD = {"c_tread_r": 2400.0, "c_tread_v": -600.0}


def _lowest_per_n(ms, n_max=6):
    return {n: min((m for m in ms if m.n == n and m.kind != "hub"), key=lambda m: m.f_hz) for n in range(1, n_max + 1)}


@pytest.mark.parametrize("hinges", [6, 12, 18])
def test_tread_damping_modal_zeta_exact_and_not_scaled(hinges):
    """Free wheel, hub fixed: every harmonic is a 1-dof oscillator; zeta_n = c_n / (2 sqrt(k_n m_n)) with
    c_n = (c_r + c_tread_r) n^2 + c_v + c_tread_v, where c_r, c_v scale with the hinge count and the
    tread's do not (so the same c_tread at 6 and 18 hinges)."""
    p12 = replace(paper_wheel(12), c_r=300.0, c_v=100.0, **TREAD)
    p = p12.with_hinges(hinges)
    assert (p.c_tread_r, p.c_tread_v) == (TREAD["c_tread_r"], TREAD["c_tread_v"])
    assert p.c_r == pytest.approx(300.0 * hinges / 12, rel=1e-12)
    system = assemble(p, ("ring", "smeared_foundation", "tread_damping"), harmonics=12, warn=False)
    got = _lowest_per_n(modes(system, method="dense", include_rigid=False))
    for n, m in got.items():
        k_n = p.EI * n**2 * (n**2 - 1) ** 2 / p.R**4 + p.k_r * n**2 + p.k_v
        m_n = p.rhoA * (1 + n**2)
        c_n = (p.c_r + p.c_tread_r) * n**2 + p.c_v + p.c_tread_v
        assert m.zeta == pytest.approx(viscous_modal_zeta(c_n, k_n, m_n), rel=1e-9), n
    # the term adds exactly its own C and nothing else
    bare = assemble(p, ("ring", "smeared_foundation"), harmonics=12, warn=False)
    dC = system.mats.C - bare.mats.C
    n = bare.basis.harmonics
    expect = np.pi * p.R * (p.c_tread_r * n**2 + p.c_tread_v)
    assert np.allclose(np.diag(dC)[: bare.basis.n_ring], expect, rtol=1e-12)
    for name in ("M", "K", "G", "Kh"):
        assert np.array_equal(getattr(system.mats, name), getattr(bare.mats, name))


def test_mass_damping_every_mode_including_hub():
    """C = alpha_m M: the undamped modes of (M, K) (scipy eigh, the independent route) stay the modes,
    and every complex eigenvalue has zeta = alpha_m / (2 w_n), the hub's translation modes included."""
    alpha = 25.0
    p = replace(paper_wheel(12), c_r=0.0, c_v=0.0, alpha_m=alpha, hub_mass=8.0)
    system = assemble(p, ("ring", "smeared_foundation", "hub_mass", "mass_damping"), harmonics=10,
                      hub_dofs=("x", "z"), warn=False)
    M, K = system.mats.M, system.mats.K.copy()
    assert np.allclose(system.mats.C, alpha * M, rtol=1e-12, atol=0)
    for d in ("x", "z"):  # a soft suspension (2 Hz) so that the hub's rigid translations are modes too
        k = system.basis.index(f"hub_{d}")
        K[k, k] += (p.ring_mass + p.hub_mass) * (2 * np.pi * 2.0) ** 2
    w = np.sqrt(sla.eigh(K, M, eigvals_only=True))
    n = system.size
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -alpha * np.eye(n)]])
    s = np.linalg.eigvals(A)
    s = s[s.imag > 0]
    zeta = -s.real / np.abs(s)
    wn = np.abs(s)  # |s| = w_n exactly for s^2 + alpha s + w_n^2 = 0
    assert np.allclose(np.sort(wn), np.sort(w), rtol=1e-9)
    expect = np.array([mass_modal_zeta(alpha, x) for x in wn])
    assert np.allclose(zeta, expect, rtol=1e-9)
    # and mew.modes reports the same damping ratios
    ms = modes(system, method="dense", include_rigid=False)
    for m in ms:
        assert abs(m.s) > 2 * np.pi * 5.0  # elastic modes only (the free hub's rigid ones are left out)
        assert m.zeta == pytest.approx(mass_modal_zeta(alpha, abs(m.s)), rel=1e-9)
    assert np.min(wn) < 2 * np.pi * 3.0  # the suspended hub's modes are among those checked above


def test_mass_damping_is_tread_damping_on_the_ring():
    """Hub fixed, the ring's mass matrix is pi R rho A (1 + n^2): alpha_m M equals tread damping with
    c_tread_r = c_tread_v = alpha_m rho A (the two are one mechanism on a fixed hub)."""
    p = paper_wheel(12)
    a = assemble(replace(p, alpha_m=10.0), ("ring", "smeared_foundation", "mass_damping"), warn=False)
    b = assemble(replace(p, c_tread_r=10.0 * p.rhoA, c_tread_v=10.0 * p.rhoA),
                 ("ring", "smeared_foundation", "tread_damping"), warn=False)
    assert np.allclose(a.mats.C, b.mats.C, rtol=1e-12)


def test_bad_values_are_refused():
    with pytest.raises(MewInputError, match="alpha_m"):
        WheelParams(alpha_m=-1.0)
    with pytest.raises(MewInputError, match="c_tread_r"):
        WheelParams(c_tread_r=float("nan"))
    with pytest.raises(MewInputError, match="c_tread_v"):
        WheelParams.from_dict({"c_tread_v": "soft"})
    assert WheelParams(alpha_m=3.0, c_tread_r=5.0).undamped().alpha_m == 0.0
