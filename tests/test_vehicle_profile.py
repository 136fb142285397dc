"""`mew ride --road-csv`: a measured road profile instead of ISO 8608 classes; bad files exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mew.cli import main as mew_main
from vehicle.study import RideCase, case_road


def _profile(path: Path, length: float = 60.0, dx: float = 0.02) -> Path:
    x = np.arange(0.0, length + dx / 2, dx)
    z = 0.004 * np.sin(2 * np.pi * x / 3.7) + 0.002 * np.sin(2 * np.pi * x / 0.9)
    path.write_text("distance_m,height_m\n" + "\n".join(f"{a:.4f},{b:.6e}" for a, b in zip(x, z)) + "\n")
    return path


def test_profile_case_uses_the_measured_road(tmp_path: Path) -> None:
    p = _profile(tmp_path / "lane.csv")
    c = RideCase(hinges=12, speed_kmh=40.0, road_class="csv", seed=0, duration_s=3.0, profile=str(p))
    assert c.road_class == "csv-lane"
    road = case_road(c)
    # past the run-in the road is the file's heights, shifted to start at 0 (exact: same samples)
    x0 = 40.0 / 3.6 * c.run_in_s
    k = road.x > x0 + 0.1
    raw = np.loadtxt(p, delimiter=",", skiprows=1)
    assert np.allclose(road.z[k], raw[k, 1] - raw[0, 1], atol=1e-12)


def test_profile_too_short_is_refused(tmp_path: Path) -> None:
    p = _profile(tmp_path / "short.csv", length=5.0)
    from mew.errors import MewInputError

    with pytest.raises(MewInputError, match="short.csv.*need"):
        RideCase(hinges=12, speed_kmh=40.0, road_class="csv", seed=0, duration_s=3.0, profile=str(p))


def test_cli_bad_profile_exit_2_and_no_files(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("distance_m,height_m\n0,0\n1,0.001\n0.5,0.002\n")  # distance not increasing
    out = tmp_path / "ride"
    rc = mew_main(["ride", "--road-csv", str(bad), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "bad.csv" in err and "Traceback" not in err
    assert not out.exists()


def test_cli_profile_sweep_through_the_fmu(tmp_path: Path, monkeypatch) -> None:
    # through the real wheel FMU (built once into tmp); short runs, two hinge counts
    from fmu_src.build import build_wheel_fmu

    fmu = build_wheel_fmu(tmp_path / "MEWWheel.fmu")
    monkeypatch.setenv("MEW_WHEEL_FMU", str(fmu))
    p = _profile(tmp_path / "lane.csv")
    out = tmp_path / "ride"
    rc = mew_main(["ride", "--road-csv", str(p), "--hinges", "6", "12", "--speed-kmh", "30", "--duration", "2.5",
                   "--workers", "1", "--out", str(out)])
    assert rc == 0
    rows = json.loads((out / "ride.json").read_text())["cases"]
    assert [r["road_class"] for r in rows] == ["csv-lane", "csv-lane"]
    assert all(r["awk_rms"] > 0 for r in rows)


@pytest.mark.parametrize("flag, value, needle", [("--body-mass", "-5", "body_mass"),
                                                 ("--tread-stiffness", "0", "--tread-stiffness"),
                                                 ("--spring", "nan", "spring")])
def test_cli_bad_quarter_car_exit_2(tmp_path: Path, capsys, flag: str, value: str, needle: str) -> None:
    out = tmp_path / "ride"
    rc = mew_main(["ride", flag, value, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and "Traceback" not in err and not out.exists()
