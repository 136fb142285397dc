"""The spatial-field search (mew.diagnose.fields) on FE-truth recordings (benchmarks/defects.py).

Small recordings (8 sensors, one FRF run to 150 Hz, 2 % noise) so that each test takes seconds: the
search runs on the recalibrated baseline as the engine's step 5b does, and is judged by the engine's
own acceptance test (engine._field_step). Asserted: a damaged stretch of foundation (50 % over 30 deg,
the FE's, not the harmonic model's) is accepted and located within 10 deg of the truth (the issue's
criterion) with its depth within 0.15 and width within 10 deg (the FE-vs-harmonic model-form error
is ~1e-3 in frequency, far below this); nothing is accepted on a null (no defect, parameter error
only); the Gauss-Newton depth profile is exact for a residual linear in the depth. Uncertainty and
identifiability (issue 11 point 4): the integrated loss's sigma is the linear propagation (checked by
Monte Carlo, 1 %), the model-form sigma adds in quadrature, the resolution is where a top hat's sinc
drops to 0.9, a ring field on its depth bound is named crack-like by EI loss x width with bounds, an
FE crack's EI loss x width is covered by 2 total sigma (and not by 3 statistical ones), and the kinds
within the engine's indistinguishability margin are listed.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from benchmarks.defects import angle_error, effective_truth, fe_recording
from mew.diagnose.data import load_observations, read_recording_tolerant
from mew.diagnose.engine import _field_step, _grid_starts, _spec_from, diagnose
from mew.diagnose.evaluate import model_modes
from mew.diagnose.fields import _profile_depth
from mew.diagnose.fit import fit, score
from mew.diagnose.hypotheses import baseline_free

F_MAX = 150.0


def _recalibrated(path):
    spec0 = _spec_from(None)
    rec = read_recording_tolerant(path)

    def peaks(run):
        return [(m.f_hz, max(m.zeta, 0.01) * m.f_hz) for m in model_modes(spec0, run.condition, f_max=F_MAX * 1.1)]

    obs = load_observations(rec, (5.0, F_MAX), peaks)
    base = fit(spec0, baseline_free(spec0), obs, part="fit", max_nfev=24, starts=_grid_starts(spec0, []))
    return obs, base, score(base.spec, obs, "heldout", correlation=True)


def test_foundation_defect_is_located(tmp_path):
    path, truth = fe_recording(tmp_path / "rec", "foundation", "strong", seed=3, n_sensors=8, f_max=F_MAX, runs=1)
    obs, base, held = _recalibrated(path)
    findings, best = _field_step(base.spec, base, held, obs, max_nfev=8)
    assert best is not None and best.hyp.name == "field:foundation"
    f = next(f for f in findings if f["accepted"])
    assert angle_error(f["field"]["center_deg"], truth["center_deg"]) <= 10.0
    assert f["field"]["depth"] == pytest.approx(0.5, abs=0.15)
    assert f["field"]["width_deg"] == pytest.approx(30.0, abs=10.0)
    assert f["field"]["center_sigma_deg"] > 0 and f["heldout_error_after"] < f["heldout_error_before"]
    assert "foundation stiffness down" in f["field"]["summary"]
    # the stated (total) 1-sigma is honest here: each within 2 sigma of the FE truth, the defect as the FE
    # has it (its quadrature points: benchmarks.defects.effective_truth; the nominal centre is 0.1 deg off)
    fd = f["field"]
    eff = effective_truth("foundation", truth["center_deg"], 30.0, 0.5, 48)
    assert angle_error(fd["center_deg"], eff["center_deg"]) < 2 * fd["center_sigma_deg"]
    assert abs(fd["depth"] - 0.5) < 2 * fd["depth_sigma"] and abs(fd["width_deg"] - eff["width_deg"]) < 2 * fd["width_sigma_deg"]


def test_nothing_accepted_on_a_null(tmp_path):
    path, _ = fe_recording(tmp_path / "rec", None, "strong", seed=3, n_sensors=8, f_max=F_MAX, runs=1)
    obs, base, held = _recalibrated(path)
    findings, best = _field_step(base.spec, base, held, obs, max_nfev=8)
    assert best is None
    assert not any(f["accepted"] for f in findings)


def test_depth_profile_is_exact_for_a_linear_residual():
    rng = np.random.default_rng(0)
    r0, g = rng.normal(size=50), rng.normal(size=50)
    d_true = -(g @ r0) / (g @ g)
    d, chi = _profile_depth(r0, r0 + 0.3 * g, 0.3, (-10.0, 10.0))
    assert d == pytest.approx(d_true, rel=1e-12)
    assert chi == pytest.approx(float(np.sum((r0 + d_true * g) ** 2)), rel=1e-12)
    d, _ = _profile_depth(r0, r0 + 0.3 * g, 0.3, (0.0, 0.0))  # clipped to the bounds
    assert d == 0.0


def test_report_has_a_fields_section():
    from mew.diagnose.report import _fields_section

    f = {"physics": "field:mass", "accepted": False, "heldout_error_before": 0.2, "heldout_error_after": 0.19,
         "score": {"p_value": 0.3, "bic_drop": -4.0}, "field": {"summary": "mass 0.1 +- 0.2 kg added at 40 +- 30 deg"}}
    lines = _fields_section({"findings": [{"physics": "hub_mass", "accepted": False, "score": {}}, f]})
    text = "\n".join(lines)
    assert "mass 0.1 +- 0.2 kg added at 40 +- 30 deg" in text and "stays unexplained" in text
    assert _fields_section({"findings": []}) == []



@pytest.mark.skipif(not os.environ.get("MEW_SLOW"), reason="a whole diagnosis (~1-3 min here): set MEW_SLOW=1")
def test_engine_names_the_field_end_to_end(tmp_path):
    path, truth = fe_recording(tmp_path / "rec", "foundation", "strong", seed=3, n_sensors=8, f_max=F_MAX, runs=1)
    doc = diagnose(path, None, out_dir=tmp_path / "out", plots=False, f_max=F_MAX)
    assert "field:foundation" in doc["verdict"]["physics"]
    f = next(f for f in doc["findings"] if f["physics"] == "field:foundation")
    assert f["accepted"] and angle_error(f["field"]["center_deg"], truth["center_deg"]) <= 10.0
    assert "field:foundation" in (tmp_path / "out" / "report.md").read_text()


# --- uncertainty and identifiability (issue 11 point 4) ---

def _ring_candidate(depth: float, width: float, centre: float, cov: np.ndarray, resolution: float):
    """A refined ring field as search_fields returns it (no fit: the values and covariance given)."""
    from mew.diagnose.fields import KINDS, FieldCandidate, _free_params
    from mew.diagnose.fit import FitResult
    from mew.diagnose.hypotheses import Hypothesis

    kind = next(k for k in KINDS if k.name == "field:ring")
    free = _free_params(kind, depth, centre)
    names = [p.name for p in free]
    vals = {kind.depth: depth, kind.center: centre, kind.width: width}
    sig = {n: float(np.sqrt(cov[i, i])) for i, n in enumerate(names)}
    res = FitResult(None, vals, dict(sig), cov, names, 1.0, 10, 7, float("nan"), 1, True)
    c = FieldCandidate(kind, Hypothesis(kind.name, (kind.term,), free=free), res, {"chi2": 1.0})
    c.stat_sigma, c.resolution_deg = dict(sig), resolution
    return c


def test_loss_sigma_is_the_linear_propagation_checked_by_monte_carlo():
    """var(d w) = w^2 var d + d^2 var w + 2 d w cov: against 400k draws (MC error ~0.2 %; the neglected
    second-order term var d var w is 0.1 % of it here): 1 % tolerance."""
    from mew.diagnose.fields import KINDS, quantity_sigmas

    kind = next(k for k in KINDS if k.name == "field:foundation")
    names = [kind.depth, kind.center, kind.width]
    mean = np.array([0.5, 200.0, 30.0])
    A = np.array([[0.02, 0.0, 0.0], [0.1, 2.0, 0.0], [-0.5, 0.3, 1.5]])
    cov = A @ A.T  # depth and width anti-correlated, as a narrow stretch trades them off
    s = quantity_sigmas(kind, dict(zip(names, mean)), names, cov)
    x = np.random.default_rng(1).multivariate_normal(mean, cov, size=400_000)
    assert s["loss_deg"] == pytest.approx(np.std(x[:, 0] * x[:, 2]), rel=0.01)
    assert s["center_deg"] == pytest.approx(np.sqrt(cov[1, 1]), rel=1e-12) and s["depth"] == pytest.approx(0.02)


def test_total_sigma_adds_the_model_form_in_quadrature():
    """The library's own MODEL_FORM (its forms: tests/test_diagnose_field_sigma.py)."""
    from mew.diagnose.fields import model_form_sigma, total_sigma

    q = {"center_deg": 100.0, "mass_kg": 2.0}
    mf = model_form_sigma("field:mass", q, 6.4)
    assert mf["center_deg"] > 0 and mf["mass_kg"] > 0
    tot = total_sigma("field:mass", q, {"center_deg": 0.3, "mass_kg": 0.01}, 6.4)
    assert tot["center_deg"] == pytest.approx(np.hypot(0.3, mf["center_deg"]), rel=1e-12)
    assert tot["mass_kg"] == pytest.approx(np.hypot(0.01, mf["mass_kg"]), rel=1e-12)
    assert all(tot[k] >= s for k, s in {"center_deg": 0.3, "mass_kg": 0.01}.items())


def test_resolution_is_where_the_top_hat_stops_looking_like_a_point():
    from mew.diagnose.fields import resolution_deg

    for n in (5, 7, 12):
        w = np.deg2rad(resolution_deg(n))
        assert np.sinc(n * w / np.pi) == pytest.approx(0.9, abs=2e-3)  # np.sinc(x) = sin(pi x) / (pi x)


def test_a_crack_is_named_by_its_integrated_loss_and_bounded():
    """Depth on its bound: only depth x width is determined; the summary says crack-like, the bounds
    follow from depth <= 1 and width below the resolution."""
    cov = np.diag([1e-6, 0.04, 0.25])
    d = _ring_candidate(0.99, 5.0, 118.0, cov, resolution=6.4).describe()
    assert d["summary"].startswith("crack-like (local EI loss, width below the model's resolution ~6 deg)")
    assert d["loss_deg"] == pytest.approx(0.99 * 5.0) and d["identifiable"] == ["loss_deg", "center_deg"]
    assert d["bounds"]["width_deg"] == pytest.approx([4.95, 6.4]) and d["bounds"]["depth"][1] == 1.0
    assert d["loss_sigma_deg"] >= d["sigma_statistical"]["loss_deg"] > 0
    wide = _ring_candidate(0.4, 20.0, 118.0, np.diag([1e-4, 0.04, 1.0]), resolution=6.4).describe()
    assert wide["summary"].startswith("ring bending stiffness EI down 40") and "crack_like" not in wide


def test_confusable_kinds_are_those_within_the_engines_margin():
    """n = 5000 held-out points at chi2/n = 2: the margin is 2 sqrt(2 n) 2 = 400 (a tenth of the drop
    from 20000 is larger); a mass 300 behind is confusable, a crack 500 behind is not."""
    from types import SimpleNamespace

    from mew.diagnose.fields import KINDS, _confusable

    def cand(name, chi2):
        return SimpleNamespace(kind=next(k for k in KINDS if k.name == name), held={"chi2": chi2, "n": 5000})

    cands = [cand("field:foundation", 10000.0), cand("field:mass", 10300.0), cand("field:ring", 10500.0)]
    assert _confusable(cands, 20000.0) == [("field:mass", 10300.0)]
    assert _confusable(cands, 11000.0) == []  # the margin capped at a tenth of the drop (100)


def test_fe_crack_is_named_crack_like_and_its_loss_covered(tmp_path):
    """The FE truth's crack (EI x 0.1 over 6 deg: depth x width 5.4 deg) is accepted as a ring field,
    named crack-like (its depth runs to the bound), located within 10 deg; its EI loss x width is
    within 2 total sigma of the truth's, and outside 2 statistical sigma, the model-form part more than
    twice the statistical one (it is what makes the stated uncertainty honest: the FE's kink is not a
    20-harmonic ring's). Changed with the sensor gains profiled on FRF files (docs/DECISIONS.md 71):
    the statistical sigma of the loss grew from 0.10 to 0.99 deg (a sensor's flat gain takes up part
    of what a crack near it does), the error 2.17 -> 2.30 deg, the total sigma 2.41 -> 2.68 deg; the
    assertion was err > 3 statistical sigma (2.3 now)."""
    path, truth = fe_recording(tmp_path / "rec", "crack", "strong", seed=3, n_sensors=8, f_max=F_MAX, runs=1)
    obs, base, held = _recalibrated(path)
    findings, best = _field_step(base.spec, base, held, obs, max_nfev=8)
    assert best is not None and best.hyp.name == "field:ring"
    fd = next(f for f in findings if f["accepted"])["field"]
    assert fd["summary"].startswith("crack-like") and angle_error(fd["center_deg"], truth["center_deg"]) <= 10.0
    err = abs(fd["loss_deg"] - 0.9 * 6.0)
    assert err < 2.0 * fd["loss_sigma_deg"]
    assert err > 2.0 * fd["sigma_statistical"]["loss_deg"]
    assert fd["loss_sigma_deg"] > 2.0 * fd["sigma_statistical"]["loss_deg"]
