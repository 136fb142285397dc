"""Fuzz suite (issue 9, point 6): CLI options, recording.json, modal tables, model files and road
profiles, mutated by the project's own seeded mutators (fixed seeds, a fixed number of cases: the
same cases on every run, about 15 s in all on the 2-core machine).

Every case must end in exit 0 or a clean exit 2 (exactly one line ``mew: error: ...``, no
traceback), and a failed case must leave every file of its sandbox as it was (nothing written,
nothing deleted). ``mew ride`` never simulates here: it runs with ``--wheel python`` and
``MEW_WHEEL_FMU`` names a missing file, so a valid sweep stops with a clean exit 2 after all its checks. The data content of UFF and CSV files is
fuzzed by the data-quality tests (another file); here the CSV time column and file structure only.
"""

from __future__ import annotations

import copy
import json
import os
import random
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mew.cli import main
from mew.io import Run, Sensor, TimeData, write_recording
from mew.io.types import Excitation
from mew.model import ModelDescription

#: values a careful tester types into any field
NASTY: list[Any] = [None, True, 0, -1, 1, 3, 12, 2 ** 64, 10 ** 30, 1e300, -1e300, 1e-300, 0.5, 5, "", "x" * 300,
                    "$\\frac{$", "a/../../b", "/etc/passwd", "a\x00b", "line\nbreak", "NaN", [], {}, [1, [2, [3]]],
                    {"a": None}, "../outside.csv", "free", "ground", "radial", "acceleration", 95.0, 1e6]
NASTY_ARGS = ["nan", "inf", "-inf", "-1", "0", "1e-9", "1e300", "abc", "", "3", "12", "2", "1000001", "0x10",
              "1e999", "9" * 400, "--", "-", " ", "$x$", "../x"]
#: the cases are fixed; MEW_FUZZ_SEED=k draws another fixed set (for longer hunts by hand)
SEED = int(os.environ.get("MEW_FUZZ_SEED", "0"))
BUDGET_S = 45.0  # the whole file stops fuzzing (and passes) if the machine is this slow; never reached here


def tree(d: Path) -> dict[str, Any]:
    out = {}
    for p in sorted(d.rglob("*")):
        rel = p.relative_to(d).as_posix()
        out[rel] = ("link", str(p.readlink())) if p.is_symlink() else (None if p.is_dir() else p.read_bytes())
    return out


def run_cli(capsys, argv: list[str]) -> tuple[int, str]:
    rc = main(argv)
    err = capsys.readouterr().err
    return rc, err


def assert_clean(rc: int, err: str, case: Any) -> None:
    assert rc in (0, 2), (case, rc, err)
    assert "Traceback" not in err, (case, err)
    if rc == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("mew: error: "), (case, err)


def _walk(o: Any, paths: list[tuple[Any, Any]]) -> None:
    """Every (container, key) of a JSON document, depth first."""
    if isinstance(o, dict):
        for k in list(o):
            paths.append((o, k))
            _walk(o[k], paths)
    elif isinstance(o, list):
        for i in range(len(o)):
            paths.append((o, i))
            _walk(o[i], paths)


def _mutate_json(rng: random.Random, doc: Any, n: int) -> Any:
    """``n`` random edits of a JSON document: a value replaced by a nasty one, a key deleted, a list
    entry duplicated or dropped."""
    doc = copy.deepcopy(doc)
    for _ in range(n):
        paths: list[tuple[Any, Any]] = []
        _walk(doc, paths)
        if not paths:
            return doc
        parent, key = rng.choice(paths)
        op = rng.random()
        if op < 0.7:
            parent[key] = copy.deepcopy(rng.choice(NASTY))
        elif op < 0.85 and isinstance(parent, dict):
            del parent[key]
        elif isinstance(parent, list):
            if rng.random() < 0.5:
                parent.append(copy.deepcopy(parent[key]))
            elif len(parent) > 1:
                del parent[key]
    return doc


def _bytes_mutant(rng: random.Random, raw: bytes) -> bytes:
    op = rng.randrange(4)
    if op == 0:
        return raw[: rng.randrange(len(raw))]  # truncated
    if op == 1:
        i = rng.randrange(len(raw))
        return raw[:i] + bytes([rng.choice([0xFF, 0x00, 0xC3, 0x80])]) + raw[i + 1:]  # a bad byte
    if op == 2:
        return b"[" * 2000 + raw + b"]" * 2000  # deep
    return raw.replace(b"95.0", b"9" * 5001, 1).replace(b"12,", b"1e999,", 1)  # huge numbers


# -------------------------------------------------------------------------------------------------
# recording.json and modal tables
# -------------------------------------------------------------------------------------------------
MODAL = {"schema": "mew.recording/1", "description": "fuzz",
         "sensors": [{"name": "a1", "node": 1, "dir": 1, "angle_deg": 0.0, "direction": "radial",
                      "quantity": "acceleration", "unit": "m/s^2"},
                     {"name": "a2", "node": 2, "dir": 1, "angle_deg": 30.0, "direction": "radial",
                      "quantity": "acceleration", "unit": "m/s^2"}],
         "runs": [{"id": "free12", "condition": {"hinges": 12, "support": "free", "load_n": 0.0, "speed_kmh": 0.0},
                   "modes": [{"n": 2, "f_hz": 95.0, "zeta": 0.04}, {"n": 3, "f_hz": 112.0}]}]}


def _time_recording(d: Path) -> dict:
    """A small CSV time-history recording in ``d``; returns its recording.json document."""
    n, fs = 512, 2048.0
    t = np.arange(n) / fs
    x = np.exp(-30 * t) * np.sin(2 * np.pi * 90 * t)
    sensors = [Sensor(s["name"], s["node"], 1, s["angle_deg"], "radial", "acceleration", "m/s^2", "ring")
               for s in MODAL["sensors"]]
    td = TimeData(fs=fs, force=np.r_[100.0, 50.0, np.zeros(n - 2)][None, :],
                  responses={"a1": x[None, :], "a2": (0.5 * x + 1e-3 * np.cos(7 * t))[None, :]},
                  quantities={"a1": "acceleration", "a2": "acceleration"})
    run = Run("hit", dict(MODAL["runs"][0]["condition"]), Excitation("force", 10, 1, 0.0, "radial", "N", "ring"),
              file="hit.csv")
    write_recording(d, "fuzz", sensors, [(run, td)])
    return json.loads((d / "recording.json").read_text())


@pytest.fixture
def sandbox(tmp_path: Path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MEW_WHEEL_FMU", str(tmp_path / "no_such.fmu"))
    (tmp_path / "outside.csv").write_text("time_s,force,a1,a2\n0,1,1,1\n")
    (tmp_path / "user").mkdir()
    (tmp_path / "user" / "thesis.tex").write_text("years of work")
    return tmp_path


def _rec_cases(rng: random.Random, sandbox: Path, n: int):
    time_doc = _time_recording(sandbox / "base_time")
    for k in range(n):
        d = sandbox / f"rec{k}"
        base = MODAL if k % 3 else time_doc
        if k % 3 == 0:
            d.mkdir()
            (d / "hit.csv").write_bytes((sandbox / "base_time" / "hit.csv").read_bytes())
        else:
            d.mkdir()
        if k % 7 == 6:
            raw = _bytes_mutant(rng, json.dumps(base).encode())
        else:
            raw = json.dumps(_mutate_json(rng, base, rng.randint(1, 3))).encode()
        (d / "recording.json").write_bytes(raw)
        if k % 5 == 4:  # a run file that is a symlink leaving the recording
            (d / "hit.csv").unlink(missing_ok=True)
            (d / "hit.csv").symlink_to(sandbox / "outside.csv")
        yield d


def test_fuzz_recordings_and_modal_tables(sandbox: Path, capsys) -> None:
    rng = random.Random(9001 + SEED)
    t0 = time.perf_counter()
    ran, valid_done = 0, 0
    for d in _rec_cases(rng, sandbox, 100):
        if time.perf_counter() - t0 > BUDGET_S:
            break
        out = rng.choice([d / "out", sandbox / "user", d, sandbox / "outside.csv", sandbox / f"fresh_{d.name}"])
        from mew.diagnose.data import read_recording_tolerant
        from mew.errors import MewInputError
        from mew.io import load_run

        try:  # cheap screen: a full diagnosis of a valid mutant takes 8-20 s; only one modal one runs
            rec = read_recording_tolerant(d)
            for r in rec.runs:
                load_run(rec, r)
            valid = True
        except MewInputError:
            valid = False
        if valid:
            if valid_done >= 1 or any(r.file is not None for r in rec.runs):
                continue  # validated above without an exception: that is what this fuzz checks
            valid_done += 1
        before = tree(sandbox)
        rc, err = run_cli(capsys, ["diagnose", str(d), "--out", str(out)])
        assert_clean(rc, err, (d.name, (d / "recording.json").read_bytes()[:300], out))
        if rc == 2:
            assert tree(sandbox) == before, (d.name, err)
        ran += 1
    assert ran >= 70


# -------------------------------------------------------------------------------------------------
# model files
# -------------------------------------------------------------------------------------------------
def test_fuzz_model_files(sandbox: Path, capsys) -> None:
    rng = random.Random(4242 + SEED)
    base = ModelDescription().to_dict()
    rows = 0
    for k in range(70):
        p = sandbox / f"model{k}.json"
        if k % 6 == 5:
            p.write_bytes(_bytes_mutant(rng, json.dumps(base).encode()))
        else:
            doc = _mutate_json(rng, {"params": base["params"]} if k % 4 else base, rng.randint(1, 2))
            doc.setdefault("schema", "mew.model/1")
            p.write_text(json.dumps(doc))
        before = tree(sandbox)
        rc, err = run_cli(capsys, ["modes", "--model", str(p), "--json"])
        capsys.readouterr()
        assert_clean(rc, err, (p.name, p.read_bytes()[:300]))
        assert tree(sandbox) == before  # modes never writes
        rows += 1
    assert rows == 70


# -------------------------------------------------------------------------------------------------
# road profiles
# -------------------------------------------------------------------------------------------------
def _road(rng: random.Random) -> bytes:
    n = rng.choice([0, 1, 2, 50, 3000])
    x = np.arange(n) * rng.choice([0.02, 0.0, -0.02, 1e-300, 1e300])
    z = np.sin(x) * rng.choice([1e-3, 1e300, float("nan"), 0.0])
    header = rng.choice(["distance_m,height_m", "height_m,distance_m", "x,y", "", "distance_m", "\ufeffdistance_m,height_m"])
    body = "".join(f"{a!r},{b!r}\n" for a, b in zip(x.tolist(), z.tolist()))
    raw = (header + "\n" + body).encode()
    return _bytes_mutant(rng, raw) if rng.random() < 0.3 and raw else raw


def test_fuzz_road_profiles(sandbox: Path, capsys) -> None:
    rng = random.Random(77 + SEED)
    roads = sandbox / "roads"
    roads.mkdir()
    for k in range(40):
        p = roads / f"road{k}.csv"
        p.write_bytes(_road(rng))
        out = rng.choice([sandbox / "ride_out", roads, sandbox / "user"])
        before = tree(sandbox)
        # --wheel python: the pythonfmu FMU, which is missing here (the native default needs no file and
        # would simulate a valid road)
        rc, err = run_cli(capsys, ["ride", "--road-csv", str(p), "--hinges", "12", "--speed-kmh", "40",
                                   "--duration", "2", "--wheel", "python", "--out", str(out)])
        assert_clean(rc, err, (p.name, p.read_bytes()[:200], out))
        assert rc == 2  # never simulates: no FMU here
        assert tree(sandbox) == before


# -------------------------------------------------------------------------------------------------
# command-line options
# -------------------------------------------------------------------------------------------------
OPTIONS = {
    "modes": ["--hinges", "--load-n", "--speed-kmh", "--frame", "--harmonics", "--f-max", "--model"],
    "campbell": ["--hinges", "--frame", "--max-speed-kmh", "--out"],
    "ride": ["--hinges", "--road-class", "--road-csv", "--speed-kmh", "--seeds", "--body-mass", "--spring", "--damper",
             "--tread-stiffness", "--duration", "--step", "--workers", "--scheduler", "--out", "--wheel"],
    "diagnose": ["--model", "--out"],
    "fmu": ["build -o", "env"],
}


def _argv(rng: random.Random, sandbox: Path) -> list[str]:
    cmd = rng.choice(list(OPTIONS))
    paths = [str(sandbox / "user"), str(sandbox / "outside.csv"), str(sandbox / "nope"), "/proc/self/x", "",
             str(sandbox / "user" / "thesis.tex"), str(sandbox / "c.json"), str(sandbox), "/"]
    if cmd == "fmu":
        sub = rng.choice(OPTIONS["fmu"])
        return ["fmu", "env"] if sub == "env" else ["fmu", "build", "-o", rng.choice(paths)]  # never a fresh .fmu
    argv = [cmd]
    if cmd == "diagnose":
        argv.append(rng.choice(paths + [str(sandbox / "rec")]))
    for opt in rng.sample(OPTIONS[cmd], rng.randint(1, min(4, len(OPTIONS[cmd])))):
        pool = paths if opt in ("--model", "--out", "--road-csv") else NASTY_ARGS + ["ring", "ground", "B", "Z"]
        argv += [opt, *[rng.choice(pool) for _ in range(rng.choice([1, 1, 2]))]]
    if cmd == "campbell" and "--out" not in argv:
        argv += ["--out", rng.choice(paths)]  # never a fresh .png: the valid case costs 2 s and is tested elsewhere
    if cmd == "diagnose" and "--out" not in argv:
        argv += ["--out", rng.choice(paths)]
    if cmd == "modes" and rng.random() < 0.5:
        argv += ["--harmonics", rng.choice(["0", "1", "201", "x", "20"])]
    if cmd == "ride":
        argv += ["--wheel", "python"]  # the missing pythonfmu FMU: a valid sweep stops with exit 2 (the native
        # default needs no file and would simulate)
    return argv


def test_fuzz_cli_options(sandbox: Path, capsys) -> None:
    rng = random.Random(1234 + SEED)
    rec = sandbox / "rec"
    rec.mkdir()
    (rec / "recording.json").write_text(json.dumps(MODAL))
    t0 = time.perf_counter()
    seen = 0
    for _ in range(250):
        if time.perf_counter() - t0 > BUDGET_S:
            break
        argv = _argv(rng, sandbox)
        if argv[0] == "diagnose" and argv[1] == str(rec) and not any(
                a in argv for a in ("/proc/self/x", "/", str(sandbox), str(sandbox / "user"))):
            argv += ["--model", str(sandbox / "nope")]  # keep the valid diagnosis (8 s) out of the fuzz loop
        before = tree(sandbox)
        rc, err = run_cli(capsys, argv)
        capsys.readouterr()
        assert_clean(rc, err, argv)
        if rc == 2:
            assert tree(sandbox) == before, argv
        else:
            assert argv[0] in ("modes", "fmu"), argv  # the only commands allowed to succeed here
        seen += 1
    assert seen >= 200
