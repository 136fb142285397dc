"""What separates a point mass from a narrow EI loss (mew.diagnose.field_kinds, issue 11 point 4).

The model's own pair splits (exact eigen-solutions with a small probe defect) against the first-order
derivation of the module docstring, on the paper's wheel (12 hinges, free): a point mass splits pair n
by mu (n^2 - 1) / (n^2 + 1) of its frequency (mu = mass / ring mass), a narrow EI loss by
lambda beta_n (lambda = depth x width / 2 pi, beta_n the bending share of the pair's stiffness, taken
from the model's response to a uniform EI change). Measured agreement 0.990-1.008 for both: asserted
within 3 % (the derivation neglects the hub, the tread and the damping, all small at n >= 2). The EI
loss leaves the node member (B) where it was (first order: zero curvature at the defect): its upper
member moves < 1 % of the lower's. The cosine of the two patterns in bandwidths is the derived one
(0.934 from the formulas, 0.933 numerically; asserted to 0.01) and not 1, and kind_evidence's
best-matched other kind reproduces a size-scaled pattern (least squares: a pattern of the kind itself
matches with zero difference).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mew.diagnose.engine import _spec_from
from mew.diagnose.evaluate import model_modes
from mew.diagnose.field_kinds import PROBE_EI, PROBE_MASS_KG, kind_evidence, pair_splits, split_patterns

FREE = {"hinges": 12, "support": "free", "load_n": 0.0, "speed_kmh": 0.0}
F_MAX = 260.0


def _setup():
    spec = _spec_from(None)
    p = spec.params
    base = pair_splits(spec, FREE, F_MAX)
    uni = pair_splits(replace(spec, params=replace(p, EI=p.EI * 0.999)), FREE, F_MAX)
    beta = {n: -2.0 * (uni[n][0] / base[n][0] - 1.0) / 0.001 for n in base}
    return spec, p, base, beta


def test_split_patterns_follow_the_first_order_derivation():
    spec, p, base, beta = _setup()
    ns, m, e = split_patterns(spec, FREE, 37.0, F_MAX)
    assert ns == [2, 3, 4, 5, 6, 7]
    nn = np.array(ns, dtype=float)
    f = np.array([base[n][0] for n in ns])
    bw = np.array([2.0 * base[n][1] * base[n][0] for n in ns])
    ring_mass = p.rho * p.A * 2.0 * np.pi * p.R
    m_an = (nn**2 - 1.0) / (nn**2 + 1.0) / ring_mass * f / bw
    e_an = np.array([beta[n] for n in ns]) * np.deg2rad(1.0) / (2.0 * np.pi) * f / bw
    np.testing.assert_allclose(m, m_an, rtol=0.03)
    np.testing.assert_allclose(e, e_an, rtol=0.03)
    cos_an = float(m_an @ e_an / np.linalg.norm(m_an) / np.linalg.norm(e_an))
    cos = float(m @ e / np.linalg.norm(m) / np.linalg.norm(e))
    assert cos == pytest.approx(cos_an, abs=0.01) and cos < 0.97


def test_an_ei_loss_leaves_the_node_member_and_a_mass_lowers_both():
    spec, p, base, _ = _setup()
    d, w = PROBE_EI

    def members(s):
        out = {}
        for mo in model_modes(s, FREE, f_max=F_MAX):
            if mo.kind != "hub" and mo.n >= 2:
                out.setdefault(mo.n, []).append(mo.f_hz)
        return {n: sorted(v) for n, v in out.items()}

    b = members(spec)
    ring = members(replace(spec.with_physics(add=("ring_defect",)),
                           params=replace(p, eidef_depth=d, eidef_width_deg=w, eidef_center_deg=37.0)))
    mass = members(replace(spec.with_physics(add=("mass_defect",)),
                           params=replace(p, mdef_mass=PROBE_MASS_KG, mdef_center_deg=37.0)))
    for n in range(3, 8):
        lo, hi = ring[n][0] - b[n][0], ring[n][1] - b[n][1]
        assert lo < 0 and abs(hi) < 0.01 * abs(lo)
        # the mass: the node member falls by 1 / n^2 of the antinode member (first order), within 15 %
        mlo, mhi = mass[n][0] - b[n][0], mass[n][1] - b[n][1]
        assert mlo < 0 and mhi < 0 and mhi / mlo == pytest.approx(1.0 / n**2, rel=0.15)


def test_kind_evidence_matches_the_other_kind_by_least_squares():
    spec, *_ = _setup()
    ev = kind_evidence(spec, FREE, 37.0, F_MAX, "field:mass", 2.0)
    ns, m, e = split_patterns(spec, FREE, 37.0, F_MAX)
    np.testing.assert_allclose(ev["split_bandwidths"], 2.0 * m, rtol=1e-9)
    alpha = float(2.0 * m @ e / (e @ e))
    assert ev["other_kind"] == "ring" and ev["other_size"] == pytest.approx(alpha, rel=1e-9)
    resid = 2.0 * m - alpha * e
    assert ev["max_difference_bandwidths"] == pytest.approx(float(np.max(np.abs(resid))), rel=1e-9)
    assert ev["at_n"] in (2, 3)  # a mass splits the low n where an EI loss hardly does
    assert kind_evidence(spec, FREE, 37.0, F_MAX, "field:foundation", 2.0) == {}
