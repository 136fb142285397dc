"""The round-1 screen (mew.diagnose.score_screen, engine._round_one): a nested one-parameter candidate
whose linearised (Gauss-Newton) test from the recalibrated baseline is below ROUND1_SHARE of a floor is
not fitted, and that changes what is computed, not what is found.

* On a small null (synth, 6 sensors, 1 s, 2 hits; the tension-only candidate left out to keep the
  test short) the nested candidates (loss factors, sensor mass, pre-tension; not the hub mass) are screened:
  listed in ``verdict.not_fitted`` with linearised numbers below the share, absent from the first
  round's fitted tests. The same recording diagnosed with the screen off gives the same verdict and
  final parameters to 1e-12 relative (the screened fits have no side effect), and there every
  screened candidate's nonlinear test is below both floors (it could not have been accepted) and its
  nonlinear held-out drop is within 0.5 % of the baseline's chi2 of its linearised one (what a
  Gauss-Newton step from the optimum predicts for a small step: the two differ by the curvature
  of the model in the term, second order in a step that is itself at the noise level).
* On a small effect recording (synth hysteretic damping, milder) the effect's candidate is not
  screened (its linearised relative drop is far above the share of the floor) and is accepted.
* ``_step``: the term's step is kept on its side of the domain (a loss factor cannot go negative).
* ``fit.residual_jacobian`` at the off values the screen linearises about (a loss factor, a sensor
  mass, a pre-stress of 0; the hub at its 1e5 kg bound), the whitened residual of the fit part of that
  recording: every column against Richardson-extrapolated forward differences (2 D(h/2) - D(h),
  h = 2e-5 and 1e-5 in the fit coordinates; one-sided because the off value is the domain's bound: a
  negative loss factor makes the model unstable, its residual 3e6 times larger) to 1e-5 relative
  (2-norm); the reference's own spread between the step pairs (4e-5, 2e-5) and (2e-5, 1e-5) is
  asserted below 1e-6. test_diagnose_jacobian checks the same terms away from their off values.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mew.diagnose import engine as EN
from mew.diagnose import fit as F
from mew.diagnose import hypotheses as HY
from mew.diagnose import score_screen as SS
from mew.diagnose import synth as S
from mew.diagnose.calibration import FRF_RULES
from mew.diagnose.data import load_observations, read_recording_tolerant
from mew.diagnose.hypotheses import baseline_free, library

RULE = FRF_RULES["time_history"]


def _diagnose(path, share: float) -> tuple[dict, list]:
    mp = pytest.MonkeyPatch()
    mp.setattr(HY, "_free_slack", lambda *a, **k: None)
    mp.setattr(SS, "ROUND1_SHARE", share)
    mp.setattr(EN, "ROUND_LOG", [])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            doc = EN.diagnose(path.parent, plots=False)
        return doc, list(EN.ROUND_LOG)
    finally:
        mp.undo()


def _recording(tmp_path_factory, effect):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, _ = S.make_recording(tmp_path_factory.mktemp("rs") / "rec", effect, "milder", 4, n_sensors=6,
                                   duration=1.0, hits=2)
    return path


@pytest.fixture(scope="module")
def null_path(tmp_path_factory):
    return _recording(tmp_path_factory, None)


@pytest.fixture(scope="module")
def null_obs(null_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = read_recording_tolerant(null_path.parent)
        return load_observations(rec, EN._band(rec, EN._spec_from(None), None))


@pytest.fixture(scope="module")
def null_pair(null_path):
    return _diagnose(null_path, 0.2), _diagnose(null_path, 0.0)


def test_null_screens_its_nested_candidates_and_keeps_the_verdict(null_pair):
    (doc, log), (plain, plain_log) = null_pair
    v, w = doc["verdict"], plain["verdict"]
    assert v["physics"] == w["physics"] == ["none"]
    assert v["unexplained"] == w["unexplained"]
    for k, x in w["final_parameters"].items():
        assert v["final_parameters"][k] == pytest.approx(x, rel=1e-12, abs=1e-300), k
    left = {e["candidate"] for e in v["not_fitted"]}
    assert left and left <= set(SS.NESTED), left
    assert len(left) >= 4, "most nested candidates of a null are far below the floors"
    for e in v["not_fitted"]:
        assert (e["linearised_relative_drop"] < 0.2 * RULE.min_rel_drop
                or e["linearised_bic_drop"] < 0.2 * RULE.bic_min), e
    fitted0 = {e["candidate"] for e in log if e.get("round") == 0}
    assert not (fitted0 & left), "a screened candidate was fitted"
    assert w["not_fitted"] == []
    lin = {e["linearised"]: e for e in plain_log if "linearised" in e}
    held0 = next(f["score"] for f in plain["findings"] if f["physics"] == "pretension")  # any finding: base chi2
    base_held = held0["chi2_heldout"] + held0["heldout_chi2_drop"]
    for e in plain_log:
        if e.get("round") == 0 and e["candidate"] in left:
            assert not e["accepted"]
            assert e["relative_drop"] < RULE.min_rel_drop and e["bic_drop"] < RULE.bic_min, e
            gap = abs(e["heldout_chi2_drop"] - lin[e["candidate"]]["heldout_chi2_drop"]) / base_held
            if lin[e["candidate"]]["term_step"] != 0.0 or SS.NESTED[e["candidate"]][2] == 0:
                assert gap < 5e-3, (e["candidate"], gap)


def test_effect_candidate_is_not_screened(tmp_path_factory):
    doc, log = _diagnose(_recording(tmp_path_factory, "hysteretic_damping"), 0.2)
    v = doc["verdict"]
    assert v["physics"] == ["hysteretic_damping"]
    assert "hysteretic_damping" not in {e["candidate"] for e in v["not_fitted"]}
    lin = {e["linearised"]: e for e in log if "linearised" in e}
    assert lin["hysteretic_damping"]["relative_drop"] > 0.2 * RULE.min_rel_drop
    assert lin["hysteretic_damping"]["bic_drop"] > 0.2 * RULE.bic_min


def test_step_stays_on_the_term_side():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(40, 3))
    r = -J @ np.array([0.3, -0.2, -0.5])  # the unconstrained optimum has the term at -0.5
    d = SS._step(r, J, +1)
    assert d[-1] == 0.0
    np.testing.assert_allclose(d[:-1], np.linalg.lstsq(J[:, :-1], -r, rcond=None)[0], rtol=1e-12)
    np.testing.assert_allclose(SS._step(r, J, 0), [0.3, -0.2, -0.5], rtol=1e-10)
    np.testing.assert_allclose(SS._step(r, J, -1), [0.3, -0.2, -0.5], rtol=1e-10)


@pytest.mark.parametrize("name", ["hysteretic_damping", "hinge_loss", "sensor_mass", "pretension", "hub_mass"])
def test_residual_jacobian_at_the_off_value(null_obs, name):
    obs = null_obs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s0 = EN._spec_from(None)
        hyp = next(h for h in library(s0, obs) if h.name == name)
        pname, off, _side = SS.NESTED[name]
        s = F.with_values(hyp.apply(s0), {pname: off}, obs.sensor_angles)
        free = [*baseline_free(s0), SS._term_param(hyp)]
        r, J = F.residual_jacobian(s, free, obs, "fit")
        _ref, _lo, _hi, _model, _evaluate, fun, _kept = F._problem(s, free, obs, "fit", obs.sensor_angles)

        r0 = fun(np.zeros(len(free)))

        def forward(h):  # one-sided: the off value is on the domain's boundary (a negative loss is unstable)
            cols = []
            for i in range(len(free)):
                e = np.zeros(len(free))
                e[i] = h
                cols.append((fun(e) - r0) / h)
            return np.stack(cols, axis=1)

        D1, D2, D4 = forward(4e-5), forward(2e-5), forward(1e-5)
    np.testing.assert_array_equal(r, r0)
    ref, ref2 = 2 * D4 - D2, 2 * D2 - D1  # Richardson: the O(h) truncation removed, O(h^2) left
    norm = np.linalg.norm(ref, axis=0)
    assert np.all(norm > 0), "every parameter moves the residual"
    assert np.max(np.linalg.norm(ref - ref2, axis=0) / norm) < 1e-6  # the reference itself is converged
    err = np.linalg.norm(J - ref, axis=0) / norm
    assert np.max(err) < 1e-5, f"{name}: column errors {err}"
