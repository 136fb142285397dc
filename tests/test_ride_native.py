"""The ride study on the native wheel FMU (issue 10 point 9): ``RideCase.wheel`` / ``mew ride --wheel``.

Both wheels step the same exact switched pair (fmu_src.wheel_pair; the native FMU in C in block-modal
coordinates, the pythonfmu one in numpy): their outputs agree to about 1e-10 relative per sample
(tests/test_fmu_native.py). The ride metrics are RMS values, sums and maxima over those samples, and a
short (1.5 s) case is not long enough for such differences to be amplified by the switching (an event
moves by ~1e-10 of a step), so the metrics must agree to 1e-6 relative; a wrong parameter (a tread,
damping, load or mode not passed on) changes them by percent.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from mew.errors import MewInputError

PY = sys.executable


@pytest.fixture(scope="module")
def pythonfmu(tmp_path_factory) -> Path:
    """The pythonfmu wheel FMU (dist/MEWWheel.fmu's build)."""
    from fmu_src.build import build_wheel_fmu

    return build_wheel_fmu(tmp_path_factory.mktemp("pythonfmu") / "MEWWheel.fmu")


@pytest.fixture
def native_cache(tmp_path, monkeypatch) -> Path:
    d = tmp_path / "native-cache"
    monkeypatch.setenv("MEW_NATIVE_BUILD_DIR", str(d))
    return d


@pytest.mark.parametrize("contact", ["pinned", "bilateral", "unilateral"])
def test_native_and_python_wheels_give_the_same_ride_metrics(contact, pythonfmu, native_cache):
    """One 1.5 s case per contact mode (12 hinges, class C, 60 km/h, the study's road) on both wheels:
    Wk RMS, DLC, travel within 1e-6 relative, contact-loss share within 1e-6 absolute (module docstring).
    The unilateral case must really fly (contact lost > 1 % of the time), so the event path is compared."""
    from vehicle.study import STUDY_ROAD, RideCase, run_case

    kw = dict(hinges=12, speed_kmh=60.0, road_class="C", seed=2, duration_s=1.5, discard_s=0.5, contact=contact,
              **STUDY_ROAD)
    py = run_case(RideCase(**kw, wheel="python"), pythonfmu).row
    nat = run_case(RideCase(**kw, wheel="native"), pythonfmu).row  # the path is unused for a native case
    assert nat["wheel"] == "native" and py["wheel"] == "python"
    assert len(list(native_cache.glob("*/MEWWheelNative2.fmu"))) == 1  # built into the cache, once
    assert py["awk_rms"] > 0.1 and py["dlc"] > 0.02
    if contact == "unilateral":
        assert py["contact_loss_share"] > 0.01
    for key in ("awk_rms", "rms", "vdv", "dlc", "travel_rms", "travel_max", "working_space_pp"):
        assert abs(nat[key] - py[key]) <= 1e-6 * abs(py[key]), (key, nat[key], py[key])
    assert abs(nat["contact_loss_share"] - py["contact_loss_share"]) <= 1e-6
    assert nat["contact_loss_events"] == py["contact_loss_events"]


def test_native_case_takes_discrete_hinges_and_refuses_what_it_cannot_run(tmp_path):
    """The native FMU steps discrete hinges while rolling (tests/test_fmu_native_discrete.py): a native case
    with discrete hinges is accepted (this refused it before the native discrete wheel); an unknown wheel is
    still refused by name, and so is a discrete native build at rest (time-invariant: nothing to tabulate),
    with nothing written."""
    from fmu_src.native.build import build_native_fmus
    from fmu_src.wheel_model import default_parameters
    from vehicle.study import RideCase

    c = RideCase(hinges=12, speed_kmh=40.0, road_class="B", seed=1, contact="bilateral", hinge_model="discrete",
                 wheel="native")
    assert c.hinge_model == "discrete" and c.wheel == "native"
    with pytest.raises(MewInputError, match="unknown wheel"):
        RideCase(hinges=12, speed_kmh=40.0, road_class="B", seed=1, wheel="fortran")
    p = default_parameters()
    p.update(hinge_model=1, speed_kmh=0.0, harmonics=12)
    with pytest.raises(MewInputError, match="speed_kmh"):
        build_native_fmus(tmp_path / "out", p, versions=(2,))
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_choose_wheel_falls_back_or_refuses(monkeypatch):
    """Default: native (smeared or discrete hinges); no C compiler falls back to python with the reason in
    the note; the same asked for with --wheel native is a MewInputError naming --wheel."""
    from vehicle.cli import choose_wheel

    assert choose_wheel(None, "smeared")[0] == "native"
    assert choose_wheel("python", "smeared")[0] == "python"
    assert choose_wheel(None, "discrete")[0] == "native"
    assert choose_wheel("native", "discrete")[0] == "native"
    monkeypatch.setenv("CC", "no-such-compiler-mew")
    w, note = choose_wheel(None, "smeared")
    assert w == "python" and "no C compiler" in note
    with pytest.raises(MewInputError, match="--wheel"):
        choose_wheel("native", None)


def test_mew_ride_bad_wheel_exits_2_and_writes_nothing(tmp_path):
    """``--wheel foo``: exit 2, one line naming --wheel, no --out."""
    for extra in (["--wheel", "foo"],):
        out = tmp_path / "r"
        res = subprocess.run([PY, "-m", "mew.cli", "ride", "--hinges", "12", "--seeds", "1", "--duration", "2",
                              "--out", str(out), *extra], capture_output=True, text=True, timeout=120)
        assert res.returncode == 2, (extra, res.stderr)
        assert "--wheel" in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
        assert "Traceback" not in res.stderr and not out.exists()


def test_mew_ride_native_default_states_the_wheel(tmp_path, native_cache):
    """``mew ride`` (no --wheel) runs on the native FMU and says so in summary.txt and ride.csv."""
    out = tmp_path / "r"
    res = subprocess.run([PY, "-m", "mew.cli", "ride", "--hinges", "6", "--seeds", "1", "2", "--duration", "2",
                          "--road-class", "B", "--workers", "1", "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    second = (out / "summary.txt").read_text().splitlines()[1]
    assert second.startswith("wheel: the native C wheel FMU")
    import csv

    rows = list(csv.DictReader(open(out / "ride.csv")))
    assert len(rows) == 2 and {r["wheel"] for r in rows} == {"native"}
    assert len(list(native_cache.glob("*/MEWWheelNative2.fmu"))) == 1  # both seeds share one build


def test_mew_ride_wheel_python_runs_the_pythonfmu_fmu(tmp_path, pythonfmu, native_cache, monkeypatch):
    """``--wheel python`` runs the given pythonfmu FMU ($MEW_WHEEL_FMU), builds nothing native, says so."""
    monkeypatch.setenv("MEW_WHEEL_FMU", str(pythonfmu))
    out = tmp_path / "r"
    res = subprocess.run([PY, "-m", "mew.cli", "ride", "--hinges", "6", "--seeds", "1", "--duration", "2",
                          "--road-class", "B", "--wheel", "python", "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "wheel: the pythonfmu wheel FMU (--wheel python)" in (out / "summary.txt").read_text()
    assert '"wheel": "python"' in (out / "ride.json").read_text() and not native_cache.exists()


_BUILD = """
import sys
from vehicle.slaves import native_wheel_fmu
print(native_wheel_fmu(9, 4000.0, 50.0, hub_mass=20.0, unilateral=True, tread_stiffness=1e7, tread_damping=2e3,
                       build_dir=sys.argv[1]))
"""


def test_parallel_native_builds_of_one_parameter_set_build_once(tmp_path):
    """Three processes asking at once for the FMU of one parameter set: all get the same complete FMU,
    compiled once (the lock), and no temporary or partial file is left in the cache."""
    import zipfile

    procs = [subprocess.Popen([PY, "-c", _BUILD, str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(3)]
    outs = []
    for p in procs:
        o, e = p.communicate(timeout=300)
        assert p.returncode == 0, e
        outs.append(o.strip())
    assert len(set(outs)) == 1
    fmu = Path(outs[0])
    with zipfile.ZipFile(fmu) as z:
        assert z.testzip() is None and "modelDescription.xml" in z.namelist()
    folder = fmu.parent
    assert sorted(p.name for p in folder.iterdir()) == ["MEWWheelNative2.fmu"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([folder.name, f"{folder.name}.lock"])


def test_grid_rows_stream_resume_and_whole_cells(tmp_path, native_cache, capsys):
    """benchmarks/ride_grid.py --rows: every finished case is a JSON line; a rerun after a cut (two rows
    kept and a torn third line) runs only the missing cases and gives the same rows as the first run;
    the summary takes complete cells only (a cell missing one case is left out)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("ride_grid", Path(__file__).parents[1] / "benchmarks" / "ride_grid.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    g = {"speeds": [40.0], "classes": ["B"], "presets": ["passenger_car"], "treads": [1e7], "contacts": ["unilateral"],
         "hinges": [6, 18], "seeds": [1, 2], "duration": 1.6}
    cases = mod.grid_cases(g, "native", keep_trace=False)
    rows_file = tmp_path / "rows.jsonl"
    first = mod.run_streaming(cases, rows_file, 1)
    assert len(first) == 4 and len(mod.complete_cells(first, g)) == 4
    lines = rows_file.read_text().splitlines()
    rows_file.write_text("\n".join(lines[:2]) + "\n" + lines[2][:40])  # cut: two rows and a torn line
    assert len(mod.complete_cells(mod.read_rows(rows_file), g)) == 0  # the cell is incomplete: left out
    again = mod.run_streaming(cases, rows_file, 1)
    assert "2 cases already" in capsys.readouterr().out
    key = lambda r: mod.row_key(r)  # noqa: E731
    a = {key(r): r["awk_rms"] for r in first}
    b = {key(r): r["awk_rms"] for r in again}
    assert a == b  # the same cases, the same numbers (deterministic roads and wheel)
    from vehicle.study import summarize

    doc, _ = summarize(mod.complete_cells(again, g))
    scat = max(p["scatter_of_mean"] for p in doc["groups"][0]["per_hinges"].values())
    extra = mod.top_up_cases(cases, doc, 0.5 * scat, [3])  # the cell is above half its own scatter: topped up
    assert sorted((c.hinges, c.seed) for c in extra) == [(6, 3), (18, 3)]
    assert mod.top_up_cases(cases, doc, 2 * scat, [3]) == []
    res = tmp_path / "res" / "ride_grid.json"
    assert mod.main(["--speeds", "40", "--classes", "B", "--presets", "passenger_car", "--treads", "1e7",
                     "--contacts", "unilateral", "--hinges", "6", "18", "--seeds", "1", "2", "--duration", "1.6",
                     "--rows", str(rows_file), "--summarize-only", "--results", str(res)]) == 0
    import json

    doc = json.loads(res.read_text())
    assert doc["n_cells"] == 1 and doc["cells"][0]["per_hinges"]["6"]["n"] == 2
    assert len(res.with_suffix(".csv").read_text().splitlines()) == 3  # header + one line per hinge count
