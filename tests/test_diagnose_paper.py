"""The shipped paper example (mew/data/paper: Tables 3 and 4 as modal tables), the CLI, and the
diagnosis time of a 12-sensor time-history recording."""

from __future__ import annotations

import json
import os
import time
from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest

from mew.diagnose import cli as diag_cli
from mew.diagnose.engine import diagnose
from mew.errors import MewInputError

PAPER = Path(__file__).resolve().parents[1] / "mew" / "data" / "paper"


def test_paper_tables(tmp_path):
    doc = diagnose(PAPER, out_dir=tmp_path / "out", plots=False)
    b = doc["baseline"]
    # the published model misses the loaded experiment (2-6 % below) and the damping table: recalibration
    # lowers the error but the damping against hinge count stays above the assumed 10 % table scatter
    assert b["error"] < b["error_as_given"]
    assert b["recalibrated"]["k_v"] < 0  # the fit keeps a negative smeared tangential stiffness
    assert doc["verdict"]["unexplained"] is True
    names = {f["physics"] for f in doc["findings"]}
    assert {"hysteretic_damping", "ground_contact", "hub_mass"} <= names
    failed = [f for f in doc["findings"] if f["evidence"].startswith("could not be evaluated")]
    assert all(not f["accepted"] for f in failed)
    assert any("assumed table scatter" in n["source"] for n in doc["noise"])
    assert "f_hz" in (tmp_path / "out" / "diagnosis.json").read_text()


def test_cli_summary_and_bad_input(tmp_path, capsys):
    rc = diag_cli.run(Namespace(recording=PAPER, model=None, out=tmp_path / "d"))
    assert rc == 0
    out = capsys.readouterr().out
    assert "verdict:" in out and (tmp_path / "d" / "diagnosis.json").is_file()
    with pytest.raises(MewInputError, match="nowhere"):
        diag_cli.run(Namespace(recording=tmp_path / "nowhere", model=None, out=tmp_path / "e"))
    bad = tmp_path / "model.json"
    bad.write_text(json.dumps({"schema": "mew.model/1", "params": {"k_r": -1}}))
    with pytest.raises(MewInputError, match="model.json"):
        diag_cli.run(Namespace(recording=PAPER, model=bad, out=tmp_path / "f"))
    assert not (tmp_path / "f").exists()


@pytest.mark.skipif(not os.environ.get("MEW_SLOW"), reason="timing run (MEW_SLOW=1)")
def test_time_history_recording_speed(tmp_path):
    """12 sensors, 3 hits, 4 s at 2048 Hz: FRFs estimated from the time data, then the diagnosis."""
    from dataclasses import replace

    from mew.diagnose.data import Channel
    from mew.diagnose.evaluate import ModelSpec, run_system, system_frf
    from mew.io import Excitation, Run, Sensor, TimeData, write_recording
    from mew.params import paper_wheel

    p = paper_wheel(12)
    c_r, c_v = p.damping()
    truth = ModelSpec(replace(p, c_r=c_r, c_v=c_v, k_r=p.k_r * 1.02), ("ring", "smeared_foundation"))
    angles = (0, 25, 55, 80, 110, 140, 170, 200, 235, 265, 300, 330)
    sensors = [Sensor(f"a{i:02d}", i + 1, 1, float(a)) for i, a in enumerate(angles)]
    ch = [Channel(s.name, s.angle_deg, "radial", "acceleration", "ring") for s in sensors]
    fs, T, hits = 2048.0, 4.0, 3
    n = int(fs * T)
    f = np.fft.rfftfreq(n, 1 / fs)
    H = np.zeros((len(ch), len(f)), complex)
    H[:, 1:] = system_frf(run_system(truth, {"hinges": 12, "support": "free"}), f[1:], 10.0, "radial", ch)
    rng = np.random.default_rng(1)
    force, resp = [], []
    t = np.arange(n) / fs
    for k in range(hits):
        fk = np.where((t >= 0.1) & (t < 0.1 + 2e-3), 300 * (1 + 0.1 * k) * np.sin(np.pi * (t - 0.1) / 2e-3), 0.0)
        X = np.fft.irfft(H * np.fft.rfft(fk)[None, :], n)
        X += 0.01 * np.std(X, axis=1, keepdims=True) * rng.standard_normal(X.shape)
        force.append(fk)
        resp.append(X)
    resp = np.array(resp)
    data = TimeData(fs=fs, force=np.array(force), responses={s.name: resp[:, i] for i, s in enumerate(sensors)},
                    quantities={s.name: "acceleration" for s in sensors})
    run = Run("hammer", {"hinges": 12, "support": "free", "load_n": 0.0, "speed_kmh": 0.0},
              Excitation("force", 100, 1, 10.0), file="hammer.uff")
    write_recording(tmp_path / "rec", "timing", sensors, [(run, data)])
    t0 = time.perf_counter()
    doc = diagnose(tmp_path / "rec", out_dir=tmp_path / "out")
    dt = time.perf_counter() - t0
    print(f"\n12-sensor time-history diagnosis: {dt:.1f} s, {doc['timings_s']}, verdict {doc['verdict']['physics']}")
    assert dt < 120
