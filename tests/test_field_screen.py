"""The field screen (mew.diagnose.field_screen, engine._field_competition): the field refinement is
skipped behind an adequate accepted term only where no field can hold out better than it.

Small FE-truth recordings as in tests/test_diagnose_field_competition.py (8 sensors, one FRF run to
150 Hz, 2 % noise; the FE ring, not the harmonic model the diagnosis fits), a few seconds each:

* structural damping in the FE ring (loss factor 0.02) and the RIGHT term, ``hysteretic_damping``,
  fitted on the recalibrated baseline, its model taken as adequate: the grid's linearised field drop
  is a small share of the term's held-out drop (measured q_refit = 0.14 with the baseline's parameters
  in the step, q = 0.18 with the depth alone; threshold 0.3), so the fields are not refined
  (``screened``). That this is the right decision is checked by running the refinement anyway (screen
  off): the best refined field holds out worse than the term (measured: its drop 0.20 of the term's);
* a lumped 2 kg mass and a WRONG term, ``sensor_mass``, taken as adequate: the field must still
  compete and win (measured q_refit = 3.0, q = 2.0: 10x the threshold), and with the model
  unexplained the screen is not even computed (never screened there).
"""

from __future__ import annotations

from dataclasses import replace

import benchmarks.defects as D
from mew.diagnose import field_screen as FSC
from mew.diagnose.engine import _field_competition
from tests.test_diagnose_field_competition import _with_wrong_term
from tests.test_diagnose_fields import F_MAX


def _damped_null(tmp_path, monkeypatch, eta: float = 0.02):
    orig = D.perturbed_params

    def with_eta(*a, **k):
        p, err = orig(*a, **k)
        return replace(p, eta=eta), err

    monkeypatch.setattr(D, "perturbed_params", with_eta)
    path, _ = D.fe_recording(tmp_path / "rec", None, "strong", seed=3, n_sensors=8, f_max=F_MAX, runs=1)
    return _with_wrong_term(path, "hysteretic_damping")  # here the right term


def test_screen_skips_the_fields_behind_an_adequate_right_term(tmp_path, monkeypatch):
    obs, base, held, term = _damped_null(tmp_path, monkeypatch)
    assert term.held["chi2"] < 0.95 * held["chi2"]  # the term explains the damping
    comp = _field_competition(base, held, term, obs, 8, unexplained=False)
    sc = comp["screen"]
    assert sc is not None and sc.screened and sc.q_refit is not None and sc.q_refit < FSC.SCREEN_Q
    assert comp["winner"] == "library" and comp["selected"] is None and comp["findings"] == []
    assert "screened" in comp["why"]
    # the decision is right: refined anyway, no field holds out better than the term
    monkeypatch.setattr(FSC, "SCREEN_Q", 0.0)
    full = _field_competition(base, held, term, obs, 8, unexplained=False)
    assert not full["screen"].screened and full["winner"] == "library"
    assert full["findings"] and min(f["score"]["chi2_heldout"] for f in full["findings"]) > term.held["chi2"]
    # and the screen's numbers are those the search starts from (the same grid, the same prediction)
    assert full["screen"].q_refit == sc.q_refit and full["screen"].q == sc.q


def test_screen_lets_a_field_that_should_win_through(tmp_path):
    path, truth = D.fe_recording(tmp_path / "rec", "mass", "strong", seed=3, n_sensors=8, f_max=F_MAX, runs=1)
    obs, base, held, wrong = _with_wrong_term(path, "sensor_mass")
    comp = _field_competition(base, held, wrong, obs, 8, unexplained=False)
    sc = comp["screen"]
    assert sc is not None and not sc.screened and sc.q_refit is not None and sc.q_refit >= FSC.SCREEN_Q
    assert comp["winner"] == "field" and comp["selected"].hyp.name == "field:mass"
    assert D.angle_error(comp["selected"].res.values["mdef_center_deg"], truth["center_deg"]) <= 10.0
    # never screened where the model is unexplained: the screen is not computed
    assert _field_competition(base, held, wrong, obs, 8, unexplained=True)["screen"] is None
