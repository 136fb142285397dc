"""The modal prefit stops once every measured frequency is within PREFIT_CLOSE (0.25 % of f) of a model mode.

The prefit (:func:`mew.diagnose.fit.modal_prefit_residuals`, in 1 % of f) only has to bring the model
into the FRF fit's basin: a mode's half-power half-width is zeta f >= 1 % of f at the damping the line
selection assumes, so a quarter of it changes no basin. On a small synthetic recording (6 sensors, 1 s,
the REF model's own modes as the measured ones) the recalibration is started with k_r 8 % and EI 6 %
off (the peaks moved by 2-4 % of f, several bandwidths: where the prefit matters; 30 % off, the nearest
model mode of a measured one is another mode's and the prefit stalls 9.5 % away with or without the stop):

* the stopped prefit ends within PREFIT_CLOSE of every measured frequency (checked on the prefit's own
  point: its residual is recomputed there), having taken fewer residual evaluations than the full 30;
* the FRF fit after it lands in the same basin as after the full prefit: the final fit chi2 within 2 %
  of the full prefit's and k_r, EI within 1 % (a fit left in another basin keeps much of the 6-8 %
  start error, so the comparison can fail).
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from mew.diagnose import fit as F
from mew.diagnose import synth as S
from mew.diagnose.data import load_observations, read_recording_tolerant
from mew.diagnose.engine import _band, _spec_from
from mew.diagnose.evaluate import model_modes
from mew.diagnose.hypotheses import baseline_free

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")


@pytest.fixture(scope="module")
def obs(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, _ = S.make_recording(tmp_path_factory.mktemp("prefit") / "rec", None, "milder", 3, n_sensors=6,
                                   duration=1.0)
        rec = read_recording_tolerant(path.parent)
        return load_observations(rec, _band(rec, _spec_from(None), None))


def _run(obs, close: float, monkeypatch) -> tuple[F.FitResult, int, list]:
    """The recalibration from the detuned start with the prefit, PREFIT_CLOSE = ``close``: (the fit,
    the prefit's residual evaluations, the prefit's points)."""
    s0 = _spec_from(None)
    measured = {o.run_id: [m.f_hz for m in model_modes(s0, o.condition, f_max=250.0) if m.kind != "hub" and
                           10.0 < m.f_hz < 240.0] for o in obs.frf}
    start = replace(s0, params=replace(s0.params, k_r=1.08 * s0.params.k_r, EI=1.06 * s0.params.EI))
    monkeypatch.setattr(F, "PREFIT_CLOSE", close)
    calls, points = [0], []
    inner = F.modal_prefit_residuals

    def counted(spec, o, m):
        calls[0] += 1
        r = inner(spec, o, m)
        points.append((spec, r))
        return r

    monkeypatch.setattr(F, "modal_prefit_residuals", counted)
    res = F.fit(start, baseline_free(start), obs, part="fit", max_nfev=12, prefit=measured)
    return res, calls[0], points


def test_prefit_stops_close_and_lands_in_the_same_basin(obs, monkeypatch):
    full, n_full, _ = _run(obs, 0.0, monkeypatch)
    stop, n_stop, pts = _run(obs, F.PREFIT_CLOSE if F.PREFIT_CLOSE > 0 else 0.25, monkeypatch)
    assert n_stop < n_full
    # the stopped prefit's last point is within the threshold everywhere (the detuned start was not)
    assert np.max(np.abs(pts[0][1])) > 5.0
    assert np.max(np.abs(pts[-1][1])) < 0.25
    assert stop.chi2 == pytest.approx(full.chi2, rel=0.02)
    for name in ("k_r", "EI"):
        assert stop.values[name] == pytest.approx(full.values[name], rel=0.01)


def test_prefit_stop_rule():
    """_prefit_close: every residual below PREFIT_CLOSE (a non-finite one never is); 0 turns it off."""
    assert F._prefit_close(np.array([0.1, -0.2]))
    assert not F._prefit_close(np.array([0.1, -0.3]))
    assert not F._prefit_close(np.array([0.1, np.nan]))
    assert not F._prefit_close(np.zeros(0))
    with pytest.raises(StopIteration):
        F._prefit_stop(type("R", (), {"fun": np.array([0.01])})())
