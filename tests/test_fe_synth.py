"""The FE recording generator (mew.diagnose.fe_synth): what it writes is a mew.recording/1 that mew.io
reads unchanged, whose H1 FRF (window off, no noise, no gain error) is the FE wheel's own FRF computed
by a direct solve (a check of the whole chain: closed-form modal superposition, causal anti-alias
filter on every channel, decimation, UFF round trip); effects calibrated on the FE's own modes."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

from mew.diagnose import fe_synth as FS
from mew.errors import MewInputError
from mew.fe import assemble_fe
from mew.fe.dynamics import fe_modes
from mew.io import estimate_frf, load_run, read_recording


def _direct_frf(fe, freq, exc_deg, angles):
    frow = fe.rows(exc_deg)
    out = np.array([fe.rows(a) for a in angles])
    K = fe.K + 1j * fe.Kh
    H = []
    for f in freq:
        w = 2 * np.pi * f
        H.append(-(w**2) * (out @ np.linalg.solve(K - w * w * fe.M + 1j * w * (fe.C + fe.G), frow)))
    return np.array(H).T


def test_recording_reads_back_and_h1_is_the_fe_frf(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, truth = FS.make_fe_recording(tmp_path / "rec", None, "milder", 3, n_sensors=4, duration=1.0, hits=2,
                                           noise=0.0, force_noise=0.0, gain_error=0.0, n_elements=24,
                                           f_modes=2000.0)
    rec = read_recording(path.parent)
    assert [r.id for r in rec.runs] == ["soft", "hard"]
    td = load_run(rec, rec.runs[1])
    assert td.n_hits == 2 and td.fs == pytest.approx(2048.0)
    fr = estimate_frf(td, window=None)
    band = (fr.freq >= 20) & (fr.freq <= 230)
    fe = assemble_fe(FS.fe_model(FS.baseline_params(12).__class__(**{**truth["params"], "sensor_masses": ()}),
                                 None, 0.0, n_elements=24, angle=0.0, offset=0.0))
    H = _direct_frf(fe, fr.freq[band], 0.0, [s.angle_deg for s in rec.sensors])
    err = np.abs(fr.H[:, band] - H) / np.max(np.abs(H), axis=1, keepdims=True)
    # measured 2.9e-3 of the peak (at 218 Hz): what the internal 16 fs sampling of the 0.7 ms pulse
    # aliases (0.05 %) and the modes above f_modes leave; an effect at the concealed level changes the
    # FRF by tens of % near a peak. (At 4 fs the force aliasing alone gave 4.8e-3.)
    assert np.max(err) < 5e-3


@pytest.mark.parametrize("effect,metric_target", [("hinge_loss", 0.20), ("lumped_mass", 0.5)])
def test_calibration_reaches_the_level_on_fe_modes(effect, metric_target):
    p = FS.baseline_params(12)
    kw = dict(n_elements=24, angle=140.0, offset=5.0, angles=(3.0, 41.0, 77.0))
    v = FS.calibrate_fe(p, effect, metric_target, **kw)
    ref = [m for m in fe_modes(assemble_fe(FS.fe_model(p, None, 0.0, **kw)), f_max=230.0, label=False)]
    eff = [m for m in fe_modes(assemble_fe(FS.fe_model(p, effect, v, **kw)), f_max=300.0, label=False)]
    assert FS.fe_effect_size(ref, eff, FS.FE_METRIC[effect]) == pytest.approx(metric_target, rel=1e-5)
    if effect == "hinge_loss":  # the loss sits in the hinges: zeta's rise falls with n
        dz = np.array([b.zeta - a.zeta for a, b in zip(ref, eff)])
        assert dz[0] > 2 * dz[-1] > 0


def test_expected_verdicts_and_bad_effect():
    # a defect no library term names is right only when the spatial field that locates it is named
    assert FS.expected_verdict("crack") == "field:ring" and FS.expected_verdict("hinge_loss") == "hinge_loss"
    assert FS.expected_verdict("foundation_defect") == "field:foundation"
    assert FS.expected_verdict("lumped_mass") == "field:mass" and FS.expected_verdict(None) == "none"
    with pytest.raises(MewInputError, match="unknown effect"):
        FS.make_fe_recording("/nonexistent/x", "dent")


@pytest.mark.skipif(not os.environ.get("MEW_SLOW"), reason="a full diagnosis, ~60 s CPU: MEW_SLOW=1")
def test_diagnosis_names_hinge_loss_on_an_fe_recording(tmp_path):
    """The issue's miss: structural damping sitting in the hinges (zeta falling with n), recorded from
    the FE truth (another discretisation, hammer, filter and noise), is named ``hinge_loss`` (not
    ``none`` or ``hysteretic_damping``) and its loss factor recovered within 15 % (measured 2.6 % on
    the benchmark's 10-sensor recording). Small recording: 6 sensors, 2 hits, 1 s, milder level."""
    from mew.diagnose.engine import diagnose

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, truth = FS.make_fe_recording(tmp_path / "rec", "hinge_loss", "milder", 5, n_sensors=6, duration=1.0,
                                           hits=2, n_elements=24)
        doc = diagnose(path.parent, plots=False)
    assert doc["verdict"]["physics"][0] == "hinge_loss"
    f = next(f for f in doc["findings"] if f["physics"] == "hinge_loss")
    assert f["parameters"]["eta_hinge"] == pytest.approx(truth["value"], rel=0.15)
