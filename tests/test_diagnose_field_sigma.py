"""How a field finding's 1 sigma is formed (issue 11 point 4): statistical (+) model-form, each
model-form part in its derived form (centres and widths in units of the model's resolution, depths,
losses and masses relative to the value), and the calibration that sizes it, on synthetic cases whose
truth is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.defects import _coefficient, _covered, effective_truth
from mew.diagnose.fields import MODEL_FORM, MODEL_FORM_UNITS, model_form_sigma, resolution_deg, total_sigma

TABLE = {"field:foundation": {"center_deg_res": 0.1, "depth_rel": 0.02, "width_deg_res": 0.05, "loss_deg_rel": 0.03,
                              "ignored": 1.0},
         "field:mass": {"center_deg": 0.02, "mass_kg_rel": 0.004}}


def test_model_form_forms_and_quadrature_sum():
    q = {"center_deg": 200.0, "depth": 0.5, "width_deg": 30.0, "loss_deg": 15.0}
    mf = model_form_sigma("field:foundation", q, 7.5, TABLE)
    assert mf == pytest.approx({"center_deg": 0.75, "depth": 0.01, "width_deg": 0.375, "loss_deg": 0.45}, rel=1e-12)
    stat = {"center_deg": 0.2, "depth": 0.0, "width_deg": float("nan"), "loss_deg": 1.0}
    tot = total_sigma("field:foundation", q, stat, 7.5, TABLE)
    assert tot["center_deg"] == pytest.approx(math.hypot(0.2, 0.75), rel=1e-12)
    assert tot["depth"] == pytest.approx(0.01, rel=1e-12)  # no statistical part: the model-form alone
    assert tot["width_deg"] == pytest.approx(0.375, rel=1e-12)  # an undefined statistical sigma counts as 0
    assert tot["loss_deg"] == pytest.approx(math.hypot(1.0, 0.45), rel=1e-12)
    # without an entry of its own the loss is propagated from the depth's and the width's parts
    t2 = {"field:foundation": {k: v for k, v in TABLE["field:foundation"].items() if k != "loss_deg_rel"}}
    d = model_form_sigma("field:foundation", q, 7.5, t2)
    assert d["loss_deg"] == pytest.approx(math.hypot(30.0 * 0.01, 0.5 * 0.375), rel=1e-12)
    # a negative value's relative part is |value| x coefficient; absolute entries ignore the resolution
    m = model_form_sigma("field:mass", {"center_deg": 10.0, "mass_kg": -2.0}, 6.0, TABLE)
    assert m == pytest.approx({"center_deg": 0.02, "mass_kg": 0.008}, rel=1e-12)
    # second-order and loss-scaled forms: 0.001 m^2, 0.04 loss^2, 0.02 loss^2 / res, a centre in losses
    sq = {"field:mass": {"mass_kg_sq": 0.001}, "field:ring": {"loss_deg_sq": 0.04, "center_deg_loss": 0.05}}
    assert model_form_sigma("field:mass", {"center_deg": 1.0, "mass_kg": 3.0}, 7.0, sq)["mass_kg"] == pytest.approx(0.009)
    ring = model_form_sigma("field:ring", {"center_deg": 9.0, "loss_deg": 5.0, "depth": 0.9, "width_deg": 5.6}, 7.0, sq)
    assert ring == pytest.approx({"loss_deg": 1.0, "center_deg": 0.25}, rel=1e-12)
    sqres = {"field:ring": {"loss_deg_sqres": 0.02}}
    assert model_form_sigma("field:ring", {"loss_deg": 5.0}, 6.25, sqres)["loss_deg"] == pytest.approx(0.08)
    # an undefined resolution falls back to the one at n_max = 7
    r = model_form_sigma("field:foundation", q, float("nan"), TABLE)
    assert r["center_deg"] == pytest.approx(0.1 * resolution_deg(7), rel=1e-12)


def test_library_model_form_has_a_form_for_every_reported_quantity():
    """Every finding's identifiable quantities carry a model-form entry (a crack's depth and width do
    not: only their product is identified), each in one of the three forms."""
    want = {"field:foundation": {"center_deg", "depth", "width_deg", "loss_deg"},
            "field:ring": {"center_deg", "loss_deg"}, "field:mass": {"center_deg", "mass_kg"}}
    for name, keys in want.items():
        got = {next((k[: -len(u)] for u in MODEL_FORM_UNITS if k.endswith(u) and k[: -len(u)] in keys), k)
               for k in MODEL_FORM[name]}
        assert got == keys, name
        assert all(v >= 0 and math.isfinite(v) for v in MODEL_FORM[name].values())


def test_calibration_recovers_a_known_model_form_and_covers_68_percent():
    """Synthetic truth: each case's error is its statistical noise N(0, s_i) plus a model-form error
    N(0, a res_i) with a = 0.06 and the resolution res_i in [6.4, 7.5] deg (s_i log-uniform, mostly
    smaller). The calibration recovers a within 6 % (4000 cases: the 68.3 % quantile's sampling error
    is ~0.7 % in coverage, ~3 % in a) and the total sigma then covers 68.3 +- 2.5 % of 4000 fresh
    cases (binomial sd 0.7 %), while the statistical sigma alone covers far fewer (< 45 %)."""
    rng = np.random.default_rng(7)

    def draw(n):
        s = np.exp(rng.uniform(np.log(0.02), np.log(0.5), n))
        res = rng.uniform(6.4, 7.5, n)
        e = rng.normal(0.0, s) + rng.normal(0.0, 0.06 * res)
        return [(float(a), float(b), 100.0, float(c), {"center_deg": 100.0, "x": 100.0}) for a, b, c in zip(e, s, res)]

    cal, fresh = draw(4000), draw(4000)
    a = _coefficient(cal, "center_deg_res", 0.683)
    assert a == pytest.approx(0.06, rel=0.06)
    assert _covered(fresh, "center_deg_res", a) == pytest.approx(0.683, abs=0.025)
    assert _covered(fresh, "center_deg_res", 0.0) < 0.45
    # the relative form scales with the value: the same errors at a tenth of the value need 10x the share
    at = {v: _coefficient([(e, s, v, r, {"x": v}) for e, s, _, r, _ in cal], "x_rel", 0.683) for v in (10.0, 100.0)}
    assert at[10.0] == pytest.approx(10.0 * at[100.0], rel=1e-6)


def test_effective_truth_is_the_fe_quadrature_centroid():
    """The FE scales its field at its own quadrature points (8 Gauss points per element): a stretch
    whose edges fall between points is the points it covers. A 30 deg stretch on 48 elements (4 whole
    elements) always covers 30 deg of weight, its centroid is within half the largest point spacing
    (~0.6 deg) of the nominal centre, and a centre on an element boundary is exact by symmetry."""
    t = effective_truth("foundation", 97.3, 30.0, 0.5, 48)
    assert t["width_deg"] == pytest.approx(30.0, abs=1e-9) and t["loss_deg"] == pytest.approx(15.0, abs=1e-9)
    assert 0.0 < abs(t["center_deg"] - 97.3) < 0.6
    assert effective_truth("foundation", 7.5 * 13, 30.0, 0.5, 48)["center_deg"] == pytest.approx(97.5, abs=1e-9)
    c = effective_truth("crack", 50.0, 6.0, 0.9, 36)  # 6 deg on 10 deg elements: a few points' weight
    assert 4.0 < c["width_deg"] < 8.0 and c["loss_deg"] == pytest.approx(0.9 * c["width_deg"])
