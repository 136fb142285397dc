"""The diagnosis on small synthetic FRF recordings built here from a truth model (mew.frf-style FRFs of
the truth plus complex Gaussian noise, written as UFF FRF files): nothing missing -> none; hysteretic
damping, a free hub, discrete hinges and rotation -> found; the document's shape; bad input."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from mew.diagnose.data import Channel
from mew.diagnose.engine import diagnose
from mew.diagnose.evaluate import ModelSpec, run_system, system_frf
from mew.errors import MewInputError
from mew.io import Excitation, FrfData, Run, Sensor, write_recording
from mew.params import paper_wheel

ANGLES = (0, 25, 55, 80, 110, 140, 200, 265)  # uneven: an even layout aliases harmonics
FREE = {"hinges": 12, "support": "free", "load_n": 0.0, "speed_kmh": 0.0}


def base_params():
    p = paper_wheel(12)
    c_r, c_v = p.damping()
    return replace(p, c_r=c_r, c_v=c_v)


def truth_params():
    p = base_params()
    return replace(p, k_r=p.k_r * 1.03, EI=p.EI * 0.97)  # a few % parameter error


def make_recording(directory, truth: ModelSpec, runs, *, angles=ANGLES, noise_rel=0.02, seed=0, df=0.5,
                   f_max=260.0, exc_angle=10.0):
    rng = np.random.default_rng(seed)
    sensors = [Sensor(f"a{i:02d}", i + 1, 1, float(a)) for i, a in enumerate(angles)]
    ch = [Channel(s.name, s.angle_deg, "radial", "acceleration", "ring") for s in sensors]
    exc = Excitation("force", 100, 1, exc_angle)
    freq = np.arange(1, int(f_max / df) + 1) * df
    out = []
    for rid, cond in runs:
        H = system_frf(run_system(truth, cond), freq, exc_angle, "radial", ch)
        sig = noise_rel * np.median(np.abs(H), axis=1, keepdims=True)
        Hn = H + sig * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
        data = FrfData(freq=freq, H=Hn, sensors=tuple(s.name for s in sensors),
                       quantities=("acceleration",) * len(sensors))
        out.append((Run(rid, dict(cond), exc, file=f"{rid}.uff"), data))
    write_recording(directory, "synthetic test recording", sensors, out)
    return directory


SMEARED = ("ring", "smeared_foundation")


def _run(tmp_path, truth, runs, **kw):
    rec = make_recording(tmp_path / "rec", truth, runs, **kw)
    return diagnose(rec, None, out_dir=tmp_path / "out", plots=False)


def test_nothing_missing_parameter_error_is_recalibrated(tmp_path):
    doc = _run(tmp_path, ModelSpec(truth_params(), SMEARED), [("r1", FREE)])
    assert doc["verdict"]["physics"] == ["none"]
    rc = doc["baseline"]["recalibrated"]
    assert rc["k_r"] == pytest.approx(truth_params().k_r, rel=0.005)
    assert rc["EI"] == pytest.approx(truth_params().EI, rel=0.005)
    assert doc["baseline"]["heldout_error"] < 0.2 * doc["baseline"]["heldout_error_as_given"]
    assert not doc["verdict"]["unexplained"]


def test_hysteretic_damping_found(tmp_path):
    truth = ModelSpec(replace(truth_params(), eta=0.01), SMEARED + ("hysteretic_damping",))
    doc = _run(tmp_path, truth, [("r1", FREE)])
    assert doc["verdict"]["physics"][0] == "hysteretic_damping"
    f = doc["findings"][0]
    assert f["physics"] == "hysteretic_damping" and f["accepted"]
    assert f["parameters"]["eta"] == pytest.approx(0.01, rel=0.1)


def test_hub_mass_found_in_free_runs(tmp_path):
    truth = ModelSpec(replace(truth_params(), hub_mass=15.0), SMEARED + ("hub_mass",), hub_dofs=("x", "z"))
    doc = _run(tmp_path, truth, [("r1", FREE)])
    assert doc["verdict"]["physics"][0] == "hub_mass"
    f = doc["findings"][0]
    assert f["parameters"]["hub_mass"] == pytest.approx(15.0, rel=0.1)
    assert any(m["mode"] == "n=1" for m in doc["mismatch"])


def test_discrete_hinges_found_via_split_peak(tmp_path):
    # 10 deg clasps: the recalibrated smeared baseline still misses by a normalised error of 0.86;
    # with 3 deg clasps (0.95) it lands so far off that most of the residual counts as off-resonance
    truth = ModelSpec(replace(truth_params(), hinge_offset_deg=7.0, hinge_width_deg=10.0), ("ring", "discrete_hinges"))
    doc = _run(tmp_path, truth, [("r1", FREE)])
    assert doc["verdict"]["physics"][0] == "discrete_hinges"
    assert any(m["mode"] == "n=6" and m["signature"].startswith("split peak") for m in doc["mismatch"])
    f = next(f for f in doc["findings"] if f["physics"] == "discrete_hinges")
    assert f["parameters"]["hinges"] == 12
    assert f["parameters"]["hinge_offset_deg"] == pytest.approx(7.0, abs=1.5)


def test_rotation_found_at_80_kmh_ring_frame(tmp_path):
    truth = ModelSpec(truth_params(), SMEARED + ("rotation",))
    doc = _run(tmp_path, truth, [("r0", FREE), ("r80", dict(FREE, speed_kmh=80.0))])
    assert doc["verdict"]["physics"][0] == "rotation"
    assert any("r80" in m["runs"] for m in doc["mismatch"])
    assert doc["mismatch"][0]["runs"][0] == "r80"


def _check_shape(doc):
    assert doc["schema"] == "mew.diagnosis/1"
    b = doc["baseline"]
    assert isinstance(b["physics"], list) and isinstance(b["recalibrated"], dict)
    for k in ("error", "heldout_error"):
        assert isinstance(b[k], float)
    for m in doc["mismatch"]:
        assert set(m) >= {"band_hz", "mode", "runs", "sensors", "share", "signature"}
        assert len(m["band_hz"]) == 2 and isinstance(m["share"], float) and isinstance(m["runs"], list)
    assert doc["findings"]
    for f in doc["findings"]:
        assert set(f) >= {"physics", "parameters", "uncertainty", "score", "evidence"}
        assert isinstance(f["parameters"], dict) and isinstance(f["score"], dict) and isinstance(f["evidence"], str)
    v = doc["verdict"]
    assert isinstance(v["physics"], list) and v["physics"]
    assert 0.0 <= v["confidence"] <= 1.0 and isinstance(v["unexplained"], bool)
    adq = v["adequacy"]
    assert adq["nuisance_parameters"] > 0 and adq["correlation_factor"] >= 1.0
    assert set(adq["common_gain_error_rms"]) <= {o["run"] for o in doc["noise"]}
    json.dumps(doc)


def test_document_shape_and_files(tmp_path):
    rec = make_recording(tmp_path / "rec", ModelSpec(truth_params(), SMEARED), [("r1", FREE)], angles=ANGLES[:6])
    doc = diagnose(rec, None, out_dir=tmp_path / "out", plots=True)
    _check_shape(doc)
    on_disk = json.loads((tmp_path / "out" / "diagnosis.json").read_text())
    assert on_disk == doc
    assert (tmp_path / "out" / "report.md").read_text().startswith("# MEW model-vs-test diagnosis")
    assert list((tmp_path / "out").glob("*.png"))
    assert not list(tmp_path.glob(".out.*"))  # no temporary directory left behind


def test_bad_recording_names_the_file(tmp_path):
    d = tmp_path / "bad"
    d.mkdir()
    (d / "recording.json").write_text("{not json")
    with pytest.raises(MewInputError, match="recording.json"):
        diagnose(d)
    (d / "recording.json").write_text(json.dumps({"schema": "mew.recording/1", "sensors": [], "runs": []}))
    with pytest.raises(MewInputError, match="recording.json"):
        diagnose(d)
    with pytest.raises(MewInputError, match="nowhere"):
        diagnose(tmp_path / "nowhere")
