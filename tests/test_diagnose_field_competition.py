"""Spatial fields as competitors of the library's accepted terms (engine._field_competition, issue 11.4).

The recordings are the small FE-truth ones of tests/test_diagnose_fields.py (8 sensors, one FRF run to
150 Hz, 2 % noise; the FE ring, not the harmonic model the diagnosis fits), so each test takes seconds.

A lumped 2 kg mass at one angle is partly taken by a WRONG library term, ``sensor_mass`` (the same mass
at every sensor angle): fitted on the recalibrated baseline it cuts the held-out chi2 by ~19 %. The
competition must (a) let the field on the bare baseline replace the term, because it holds out far
better (measured 1.7e3 vs 1.6e5), (b) read the mass near its truth (2 kg within 15 %: the FE-vs-harmonic
model-form error of a mass is ~0.3 %, the 15 % leaves room for the noise seed and 8 sensors; measured
2.02 kg) at the truth's angle within 10 deg (the issue's criterion), and (c) the field on top of the
wrong term holds out worse than the field alone (measured 1.9e4 vs 1.7e3: the wrong term costs fit).
On a null (parameter error only) with the same wrong term forced in and its model adequate, nothing is
accepted and only the field on the bare baseline is searched: the library keeps its model.
"""

from __future__ import annotations

import pytest

from benchmarks.defects import angle_error, fe_recording
from mew.diagnose.engine import _field_competition, _fit_hyp, _spec_from
from mew.diagnose.hypotheses import library
from tests.test_diagnose_fields import F_MAX, _recalibrated


def _with_wrong_term(path, term: str):
    obs, base, held = _recalibrated(path)
    spec0 = _spec_from(None)
    hyp = next(h for h in library(spec0, obs) if h.name == term)
    return obs, base, held, _fit_hyp(spec0, hyp, obs, max_nfev=8, start_from=base.spec)


def test_a_field_replaces_a_wrong_accepted_term(tmp_path):
    path, truth = fe_recording(tmp_path / "rec", "mass", "strong", seed=3, n_sensors=8, f_max=F_MAX, runs=1)
    obs, base, held, wrong = _with_wrong_term(path, "sensor_mass")
    assert wrong.held["chi2"] < 0.95 * held["chi2"]  # the wrong term does take part of the defect
    comp = _field_competition(base, held, wrong, obs, 8)
    assert comp["winner"] == "field" and comp["selected"].hyp.name == "field:mass"
    acc = [f for f in comp["findings"] if f["accepted"]]
    assert len(acc) == 1 and acc[0]["on_top_of"] == []
    fd = acc[0]["field"]
    assert angle_error(fd["center_deg"], truth["center_deg"]) <= 10.0
    assert fd["mass_kg"] == pytest.approx(2.0, rel=0.15)
    on_term = [f for f in comp["findings"] if f["on_top_of"] == ["sensor_mass"] and f["physics"] == "field:mass"]
    assert on_term and min(f["score"]["chi2_heldout"] for f in on_term) > acc[0]["score"]["chi2_heldout"]
    assert comp["selected"].held["chi2"] < wrong.held["chi2"]


def test_no_field_on_a_null_with_a_wrong_term(tmp_path):
    path, _ = fe_recording(tmp_path / "rec", None, "strong", seed=3, n_sensors=8, f_max=F_MAX, runs=1)
    obs, base, held, wrong = _with_wrong_term(path, "sensor_mass")
    # the term's model is adequate here (a null): the field on the baseline is searched (a wrong term
    # must be caught), the field on top of the term is not (nothing is left for it)
    comp = _field_competition(base, held, wrong, obs, 8, unexplained=False)
    assert comp["winner"] == "library" and comp["selected"] is None
    assert comp["findings"] and not any(f["accepted"] for f in comp["findings"])
    assert all(f["on_top_of"] == [] for f in comp["findings"])
