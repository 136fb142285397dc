"""The mew command: mode tables, JSON, Campbell, and exit 2 with one line for bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from mew.cli import main

EQ10_12 = [32.143, 94.499, 112.611]  # Eq. 10, hub fixed, undamped, 12 hinges (damped values are lower)


def run(capsys, *args):
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_modes_json_free(capsys):
    rc, out, _ = run(capsys, "modes", "--json", "--undamped")
    assert rc == 0
    doc = json.loads(out)
    assert doc["schema"] == "mew.modes/1" and doc["frame"] == "ring"
    f = [m["f_hz"] for m in doc["modes"]]
    # undamped: exactly Eq. 10 (printed to 1e-3 Hz here; the physics tests check 1e-9)
    for k, f10 in enumerate(EQ10_12):
        assert f[2 * k] == pytest.approx(f10, abs=1e-3)
    assert any("n = 0" in n for n in doc["notes"])  # the excluded unstable mode is said


def test_modes_table_loaded_and_rolling(capsys):
    rc, out, _ = run(capsys, "modes", "--load-n", "3000", "--hinges", "9")
    assert rc == 0 and "ground-fixed frame" in out and "static contact: 1 point" in out
    rc, out, _ = run(capsys, "modes", "--speed-kmh", "100")
    assert rc == 0 and "forward" in out and "backward" in out


@pytest.mark.parametrize(
    "args, needle",
    [
        (["modes", "--hinges", "2"], "hinges"),
        (["modes", "--load-n", "1e8"], "load_n"),
        (["modes", "--speed-kmh", "-5"], "--speed-kmh"),
        (["modes", "--speed-kmh", "nan"], "--speed-kmh"),
        (["modes", "--frame", "ring", "--load-n", "3000", "--speed-kmh", "50"], "ground frame"),
    ],
)
def test_bad_input_exit_2_one_line(capsys, args, needle):
    rc, _, err = run(capsys, *args)
    assert rc == 2
    assert needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_model_file_errors(tmp_path, capsys):
    bad = tmp_path / "model.json"
    bad.write_text(json.dumps({"schema": "mew.model/1", "params": {"R": -1}, "physics": ["ring", "smeared_foundation"]}))
    rc, _, err = run(capsys, "modes", "--model", str(bad))
    assert rc == 2 and "model.json" in err and "R" in err
    bad.write_text(json.dumps({"schema": "mew.model/1", "physics": ["ring", "warp_drive"]}))
    rc, _, err = run(capsys, "modes", "--model", str(bad))
    assert rc == 2 and "warp_drive" in err


def test_campbell_writes_plot_and_json(tmp_path, capsys):
    out = tmp_path / "c.png"
    rc, _, _ = run(capsys, "campbell", "--out", str(out), "--max-speed-kmh", "150")
    assert rc == 0 and out.stat().st_size > 1000
    doc = json.loads(out.with_suffix(".json").read_text())
    import numpy as np

    v = np.array(doc["speed_kmh"])
    lo, hi = np.array(doc["curves_hz"]["n=2 lower"]), np.array(doc["curves_hz"]["n=2 upper"])
    # ground frame, undamped: split = 2 n Omega (n^2-1)/(n^2+1) in rad/s (n = 2: 2*2*3/5 Omega)
    omega = v / 3.6 / 0.425
    assert np.allclose((hi - lo) * 2 * np.pi, 2 * 2 * omega * 3 / 5, rtol=1e-6, atol=1e-9)


def test_console_script_no_traceback():
    r = subprocess.run([sys.executable, "-m", "mew.cli", "modes", "--hinges", "x"], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
