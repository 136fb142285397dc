"""The selection screen and the located modes' cache change what is computed, not what is found.

* ``engine._hopeless``: a candidate is left out of the next round only when its test of the round
  just decided lies below SCREEN_SHARE of a floor of the data type's rule (relative held-out drop or
  BIC drop; acceptance needs both); both shares reached, a failed fit, a bootstrap-ruled (modal-table)
  test or a missing number keeps it, and SCREEN_SHARE = 0 turns the screen off;
* end to end on a small two-level recording with an effect (synth pretension, 6 sensors, 1 s, the
  tension-only candidate left out to keep the test short), whose model with the accepted term is
  adequate (the screen's gate): the screened diagnosis lists what it did not refit, exactly the
  candidates below a share of a floor in the round's own tests, and its
  verdict (physics, accepted terms, ``unexplained``) and final parameters are those of the diagnosis
  without the screen to 1e-12 relative (a screened candidate's fit has no side effect: the caches
  are exact, so the rest of the computation is the same arithmetic);
* ``locate.measured_modes`` extracts a run's modes once: a second call does not extract again and
  returns equal, independent copies.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mew.diagnose import engine as EN
from mew.diagnose import hypotheses as HY
from mew.diagnose import locate as LO
from mew.diagnose import score_screen as SS
from mew.diagnose import synth as S
from mew.diagnose.calibration import FRF_RULES

RULE = FRF_RULES["time_history"]


def _t(rel, bic, rule="floors", **kw):
    return {"relative_drop": rel, "bic_drop": bic, "rule": rule, **kw}


def test_hopeless_is_far_below_one_floor(monkeypatch):
    monkeypatch.setattr(EN, "SCREEN_SHARE", 0.2)
    lo_rel, lo_bic = 0.2 * RULE.min_rel_drop, 0.2 * RULE.bic_min
    assert EN._hopeless(_t(0.5 * lo_rel, 0.5 * lo_bic), RULE)
    assert EN._hopeless(_t(-0.3, -50.0), RULE)  # worse than the current model on both counts
    assert EN._hopeless(_t(1.01 * lo_rel, 0.99 * lo_bic), RULE)  # the BIC floor's share not reached
    assert EN._hopeless(_t(0.99 * lo_rel, 1.01 * lo_bic), RULE)  # the held-out floor's not reached
    assert not EN._hopeless(_t(1.01 * lo_rel, 1.01 * lo_bic), RULE)  # both reached
    assert not EN._hopeless(_t(0.9, 5000.0), RULE)
    assert not EN._hopeless(_t(0.0, 0.0, rule="bootstrap"), RULE)  # modal tables: never screened
    assert not EN._hopeless(_t(None, None, failed="unstable mode"), RULE)
    assert not EN._hopeless(_t(None, 0.0), RULE)
    assert not EN._hopeless(None, RULE)
    monkeypatch.setattr(EN, "SCREEN_SHARE", 0.0)
    assert not EN._hopeless(_t(-0.3, -50.0), RULE)


@pytest.fixture(scope="module")
def two_diagnoses(tmp_path_factory):
    """(screened doc, its round log, unscreened doc) of one small effect recording."""
    mp = pytest.MonkeyPatch()
    mp.setattr(HY, "_free_slack", lambda *a, **k: None)
    mp.setattr(SS, "ROUND1_SHARE", 0.0)  # every round-1 candidate fitted: this tests the later rounds' screen
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            path, _ = S.make_recording(tmp_path_factory.mktemp("screen") / "rec", "pretension", "milder", 4,
                                       n_sensors=6, duration=1.0, hits=2)
            mp.setattr(EN, "SCREEN_SHARE", 0.2)
            mp.setattr(EN, "ROUND_LOG", [])
            screened = EN.diagnose(path.parent, plots=False)
            log = list(EN.ROUND_LOG)
            mp.setattr(EN, "ROUND_LOG", None)
            mp.setattr(EN, "SCREEN_SHARE", 0.0)
            plain = EN.diagnose(path.parent, plots=False)
    finally:
        mp.undo()
    return screened, log, plain


def test_screen_keeps_the_verdict_and_lists_what_it_left_out(two_diagnoses):
    screened, log, plain = two_diagnoses
    v, w = screened["verdict"], plain["verdict"]
    assert v["physics"] == w["physics"] == ["pretension"]
    assert v["unexplained"] == w["unexplained"]
    assert [f["physics"] for f in screened["findings"] if f["accepted"]] == \
        [f["physics"] for f in plain["findings"] if f["accepted"]]
    for k, x in w["final_parameters"].items():
        assert v["final_parameters"][k] == pytest.approx(x, rel=1e-12, abs=1e-300), k
    assert w["not_refitted"] == []
    gate = [e for e in log if "adequate" in e]
    assert [e["after"] for e in gate] == ["pretension"] and gate[0]["adequate"], \
        "the model with the accepted term is adequate here (else nothing is screened and the test shows nothing)"
    assert [e["after"] for e in v["not_refitted"]] == ["pretension"]
    left = set(v["not_refitted"][0]["candidates"])
    round0 = {e["candidate"]: e for e in log if e.get("round") == 0}
    assert round0, "the round log holds the first round's tests"
    below = {n for n, t in round0.items() if n != "pretension" and t["rule"] == "floors"
             and (t["relative_drop"] < 0.2 * RULE.min_rel_drop or t["bic_drop"] < 0.2 * RULE.bic_min)}
    assert below, "this recording has candidates far below the floors (else the test shows nothing)"
    assert left == below
    later = {e["candidate"].split("+")[-1] for e in log if e.get("round", 0) >= 1}
    assert not (later & left), "a screened candidate was refitted"


def test_measured_modes_are_extracted_once(monkeypatch):
    calls = []

    def fake_extract(o, f_hi):
        calls.append(f_hi)
        return [{"f_hz": 40.0, "zeta": 0.02, "shape": np.ones(3)}]

    monkeypatch.setattr(LO, "_extract", fake_extract)

    class Run:
        pass

    o = Run()
    a = LO.measured_modes(o, 200.0)
    a[0]["f_hz"] = -1.0  # a caller's change does not reach the cache
    b = LO.measured_modes(o, 200.0)
    assert calls == [200.0] and b[0]["f_hz"] == 40.0
    LO.measured_modes(o, 150.0)
    assert calls == [200.0, 150.0]
