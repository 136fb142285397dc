"""Roving-hammer and multi-point layouts of both recording generators (mew.diagnose.synth and the
independent FE truth, mew.diagnose.fe_synth): the runs they write, and Maxwell-Betti reciprocity as the
physics check (the FRF from a hammer at A to a sensor at B equals the one from B to A; both generators'
truths are symmetric systems at rest, so a roving-hammer run must reproduce the fixed-hammer run with
sensor and hammer swapped)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mew.diagnose import fe_synth as FS
from mew.diagnose import synth as S
from mew.errors import MewInputError
from mew.io import load_run, read_recording

ANGLES = (0.0, 77.0, 196.0)


def _h1(rec_dir, run_id: str, sensor: str, f_lo: float = 20.0, f_hi: float = 200.0):
    """H1 of one run and sensor over the hits (the FFT of the record; force and response passed the same
    anti-alias filter, so it cancels) on lines f_lo..f_hi [Hz]."""
    rec = read_recording(rec_dir)
    td = load_run(rec, run_id)
    F = np.fft.rfft(td.force, axis=-1)
    Y = np.fft.rfft(td.responses[sensor], axis=-1)
    f = np.fft.rfftfreq(td.force.shape[-1], 1.0 / td.fs)
    H = np.sum(Y * np.conj(F), axis=0) / np.sum(np.abs(F) ** 2, axis=0)
    m = (f >= f_lo) & (f <= f_hi)
    return f[m], H[m]


def _runs(path):
    return json.loads(path.read_text())["runs"]


def test_layouts_and_bad_positions():
    assert S.excitation_layout("roving_hammer", ANGLES) == ((S.HAMMER_DEG,), ANGLES)
    assert S.excitation_layout("multi_point", ANGLES) == (ANGLES, S.MULTI_POINT_DEG)
    assert S.excitation_layout("impact", ANGLES) == (ANGLES, (S.HAMMER_DEG,))
    with pytest.raises(MewInputError, match="positions"):
        S.excitation_layout("impact", ANGLES, (10.0, 20.0))
    with pytest.raises(MewInputError, match="positions"):
        S.excitation_layout("multi_point", ANGLES, (float("nan"),))
    with pytest.raises(MewInputError, match="test_kind"):
        FS.make_fe_recording("/nonexistent", None, test_kind="random")
    with pytest.raises(MewInputError, match="slack_hinges"):
        FS.make_fe_recording("/nonexistent", "slack_hinges", test_kind="multi_point")


@pytest.mark.parametrize("gen", ["synth", "fe"])
def test_roving_hammer_is_the_fixed_hammer_test_reciprocated(tmp_path, gen):
    """A roving run with the hammer at 77 / 196 deg and the sensor at 0 deg against the impact run with
    the hammer at 0 and sensors at 77 / 196 deg: the same FRF over 20-200 Hz, noise-free and without
    gain errors, within 1e-5 RMS for the harmonic truth (measured 7e-13 and 5e-7: the same exact
    system, only the 1 s records' truncation differs with the pulse) and 0.5 % for the FE (measured
    0.08 %: its time integration per hit and the anti-alias filter at 16 fs); a generator that mixed up hammer
    and sensor rows in a non-reciprocal way, or used the hammer at 0 deg in every roving run, would be
    off by the whole mode-shape difference, tens of %)."""
    kw = dict(duration=1.0, hits=1, noise=0.0, force_noise=0.0, angles=ANGLES)
    if gen == "fe":
        make = FS.make_fe_recording
        kw.update(gain_error=0.0, n_elements=24, f_modes=800.0)
    else:
        make = S.make_recording
    p_imp, _ = make(tmp_path / "imp", None, "milder", 5, **kw)
    p_rov, t_rov = make(tmp_path / "rov", None, "milder", 5, test_kind="roving_hammer",
                        **{**kw, "angles": ANGLES[1:]})
    runs = _runs(p_rov)
    assert [r["id"] for r in runs] == ["soft_p01", "soft_p02", "hard_p01", "hard_p02"]
    assert [r["excitation"]["angle_deg"] for r in runs[:2]] == list(ANGLES[1:])
    assert t_rov["excitation_deg"] == list(ANGLES[1:])
    sensors = json.loads(p_imp.read_text())["sensors"]
    for j, ang in enumerate(ANGLES[1:]):
        name = next(s["name"] for s in sensors if s["angle_deg"] == ang)
        f, h_imp = _h1(p_imp.parent, "soft", name)
        _, h_rov = _h1(p_rov.parent, f"soft_p{j + 1:02d}", "a01")
        rel = np.sqrt(np.mean(np.abs(h_rov - h_imp) ** 2) / np.mean(np.abs(h_imp) ** 2))
        assert rel < (1e-5 if gen == "synth" else 5e-3), (gen, ang, rel)


def test_multi_point_runs_every_sensor_per_point(tmp_path):
    p, truth = S.make_recording(tmp_path / "mp", None, "milder", 3, duration=1.0, hits=1, test_kind="multi_point",
                                angles=ANGLES)
    runs = _runs(p)
    assert [r["excitation"]["angle_deg"] for r in runs] == list(S.MULTI_POINT_DEG) * 2
    assert len({r["excitation"]["node"] for r in runs}) == len(S.MULTI_POINT_DEG)
    assert truth["sensor_angles_deg"] == list(ANGLES)
