"""The identification benchmark's re-scoring (benchmarks/diagnose.py): the first-round verdict under
given acceptance floors, the BIC floor calibrated on null recordings, and the adequacy allowance
applied across generators, on hand-made result rows (no diagnosis is run)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # `from adequacy import ...`
from benchmarks.diagnose import calibrated_bic_floor, calibration_across, first_verdict  # noqa: E402


def _cand(name, p, bic, rel, chi2):
    return {"physics": name, "p": p, "bic": bic, "rel": rel, "chi2_heldout": chi2}


def _row(gen, effect, ratio, cands, level="milder"):
    return {"generator": gen, "effect": effect, "level": level, "seed": 0, "verdict": ["none"], "ratio": ratio,
            "candidates": cands, "data_type": "time_history"}


def test_first_verdict_is_the_passing_candidate_of_least_heldout_chi2():
    cands = [_cand("a", 1e-9, 300.0, 0.30, 900.0), _cand("b", 1e-9, 90.0, 0.40, 800.0),
             _cand("c", 1e-9, 35.0, 0.50, 700.0),  # below the BIC floor 40
             _cand("d", 0.5, 500.0, 0.60, 600.0)]  # not significant (p > 0.01 / 4)
    r = _row("synth", "x", 0.9, cands)
    assert first_verdict(r, 40.0, 0.05) == "b"
    assert first_verdict(r, 20.0, 0.05) == "c"
    assert first_verdict(r, 1000.0, 0.05) == "none"
    assert first_verdict(r, 40.0, 0.45) == "none"  # the relative-drop floor applies too


def test_calibrated_bic_floor_leaves_at_most_five_percent_of_the_nulls_passing():
    # 40 nulls: best passing BIC drops 1..40; 5 % of 40 = 2 may pass, so the floor is the 3rd largest
    nulls = [_row("fe", None, 0.8, [_cand("a", 1e-9, float(b), 0.1, 1.0)]) for b in range(1, 41)]
    floor = calibrated_bic_floor(nulls, 0.05)
    assert floor == pytest.approx(38.0)
    assert sum(first_verdict(r, floor, 0.05) != "none" for r in nulls) <= 2
    # no null has a passing candidate: the floor is 0 (nothing to guard against)
    assert calibrated_bic_floor([_row("fe", None, 0.8, [_cand("a", 0.9, 100.0, 0.1, 1.0)])], 0.05) == 0.0


def test_allowance_from_one_generator_is_applied_to_the_other():
    rows = [_row("synth", None, 0.5 + 0.01 * i, []) for i in range(40)]  # all inside the band: s = 1
    rows += [_row("fe", None, 1.0 + 0.1 * i, []) for i in range(40)]  # fe nulls spread up to 4.9
    rows += [_row("fe", "crack", 3.0, []), _row("synth", "crack", 3.0, [])]
    cal = calibration_across(rows)
    by = {(r["calibrated_on"], r["applied_to"]): r for r in cal["by"]}
    assert by[("synth", "fe")]["allowance"] == 1.0
    assert by[("synth", "fe")]["nulls_flagged"]["k"] == 39  # ratios 1.1 .. 4.9 above s = 1
    s_fe = by[("fe", "synth")]["allowance"]
    assert 4.7 < s_fe < 4.8  # 2 of 40 fe nulls (4.8, 4.9) may stay above it
    assert by[("fe", "fe")]["nulls_flagged"]["k"] == 2
    assert by[("fe", "synth")]["lacking_flagged"]["k"] == 0  # a 3.0 residual passes under s = 4.7
    lo, hi = by[("synth", "fe")]["nulls_flagged"]["ci95"]
    assert lo < 39 / 40 < hi
