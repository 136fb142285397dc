"""Speed of the diagnosis on representative recordings: CPU and wall seconds, per stage.

Cases (all 10-12 radial accelerometers unless said, 1.5 s records, 3 hits per run, seed 1000):

* ``effect``: :func:`mew.diagnose.synth.make_recording`, discrete hinges, milder level, 12 sensors,
  2 runs (soft, hard);
* ``null``: the same generator with nothing missing (parameter error only);
* ``loaded``: 12 sensors, 2 runs: the free soft run of the generator and one run on the ground at
  3000 N (support ``ground``, 40 harmonics with the pinned contact: the costliest model the engine
  assembles), both from a truth with ``ground_contact`` (:func:`loaded_recording`);
* ``fe``: :func:`mew.diagnose.fe_synth.make_fe_recording`, discrete hinges, 12 sensors, 2 runs;
* ``shaker``: random shaker, 10 sensors, 2 runs of 32 s (``--shaker-s`` shortens them);
* ``roving``: roving hammer, 6 positions x 2 levels = 12 one-sensor runs.

Stages (from the ``timings_s`` of ``mew.diagnosis/1``, differences of its cumulative clocks): load
(read, units, data-quality screen, FRF estimation), recalibrate, locate, candidates, calibration,
select (greedy pairs and polishing), adequacy, fields (only when the final model is unexplained),
the rest (indistinguishable effects, the document).

``--evaluation [CELL ...]`` times one residual evaluation (new model and cached, per stage: assembly,
eigen-solution, modal FRF, nuisance solve) and one baseline fit on benchmark cells (default EVAL_CELLS),
process time, min over repetitions (results in ``<out>_evaluation.json``).
``--bitwise`` diagnoses each case cold, after another diagnosis (warm caches) and with the caches off,
and compares the verdicts' floats at full precision (results in ``<out>_bitwise.json``).
``--check REF.json`` compares verdicts and final parameters with a previous run's ``--out`` (the
speed work must not change results: parameters to ``--rtol``, 1e-6 relative);
``benchmarks/diagnose_speed_reference.json`` holds the ``--equality`` set from main before the third speed pass
(297d4d1; the second pass's reference, 9feaab9, no longer matched main itself after the slack and level-noise
merges: slack offset 0.0393 vs 0.1073 deg, FE null c_v -914.5 vs -914.1). Since the analytic Jacobians
(DECISIONS 73) the fits' paths move by the finite differences' truncation error, so ``--rtol 1e-3`` is the
check that holds (verdicts exact). Usage:
``python benchmarks/diagnose_speed.py [--cases effect null ...] [--out results/diagnose_speed.json]``.
Prints a table; the machine's load (``os.getloadavg``) is printed with it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mew.diagnose import fe_synth as FS  # noqa: E402
from mew.diagnose import synth as S  # noqa: E402

CASES = ("effect", "null", "loaded", "fe", "shaker", "roving")
STAGES = ("load_s", "recalibrate_s", "locate_s", "candidates_s", "calibration_s", "select_s", "adequacy_s",
          "fields_s")
RESULTS = ROOT / "benchmarks" / "results" / "diagnose_speed.json"
LOAD_N = 3000.0


def loaded_recording(out: Path, seed: int = 1000, n_sensors: int = 12, duration: float = 1.5, hits: int = 3,
                     noise: float = 0.01) -> Path:
    """A 2-run hammer recording (free soft run, ground run at LOAD_N) from a truth with ground
    contact (the synth generator's parameter error, 24 harmonics free, 40 on the ground)."""
    from mew.diagnose.synth import (
        BASE_PHYSICS,
        HAMMER_DEG,
        _assemble,
        _n_fft,
        baseline_params,
        grid_frf,
        perturbed_params,
        sensor_angles,
        synth_hit,
    )
    from mew.io import Excitation, Run, Sensor, TimeData
    from mew.io.write import write_recording
    from mew.simulate import HalfSine

    rng = np.random.default_rng([seed, 77])
    params, _ = perturbed_params(baseline_params(12), rng, 0.03)
    angles = sensor_angles(n_sensors)
    fs = 2048.0
    n_samples, n_fft = int(round(fs * duration)), _n_fft(fs, duration)
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    sensors = [Sensor(name=f"a{k + 1:02d}", node=k + 1, dir=1, angle_deg=a) for k, a in enumerate(angles)]
    runs = []
    for rid, support, load, amp0 in (("free", "free", 0.0, 150.0), ("loaded", "ground", LOAD_N, 1500.0)):
        if load > 0:
            system = _assemble(params, (*BASE_PHYSICS, "ground_contact"), 40, frame="ground", load_n=load)
        else:
            system = _assemble(params, BASE_PHYSICS, S.TRUTH_HARMONICS)
        H = grid_frf(system, angles, f, exc_deg=HAMMER_DEG)
        force = np.empty((hits, n_samples))
        resp = np.empty((len(angles), hits, n_samples))
        for k in range(hits):
            amp = amp0 * (1.0 + rng.uniform(-0.2, 0.2))
            fk, yk = synth_hit(system, HalfSine(-amp, 1.2e-3 * (1 + rng.uniform(-0.1, 0.1)), 0.05), angles, fs,
                               n_samples, n_fft, H=H)
            rms = np.sqrt(np.mean(yk ** 2, axis=1))
            force[k] = fk + rng.normal(0.0, 0.002 * amp, n_samples)
            resp[:, k] = yk + rng.normal(0.0, 1.0, yk.shape) * (noise * rms)[:, None]
        td = TimeData(fs=fs, force=force, responses={s.name: resp[i] for i, s in enumerate(sensors)},
                      quantities={s.name: "acceleration" for s in sensors})
        cond = {"hinges": 12, "support": support, "load_n": load, "speed_kmh": 0.0, "excitation_level": amp0}
        runs.append((Run(id=rid, condition=cond, excitation=Excitation(name="force", node=100, dir=1,
                                                                       angle_deg=HAMMER_DEG), file=f"{rid}.uff"), td))
    return write_recording(out, "synthetic hammer test, one free and one loaded run", sensors, runs)


#: the fixed set of the equality check (``--equality``): effects and nulls of both generators, 6 sensors
EQUALITY = (("synth", None), ("synth", "discrete_hinges"), ("synth", "hysteretic_damping"), ("synth", "hub_mass"),
            ("synth", "sensor_mass"), ("synth", "slack_hinges"), ("synth", "rotation"), ("fe", None),
            ("fe", "discrete_hinges"), ("fe", "hinge_loss"))


def make_case(case: str, out: Path, seed: int, shaker_s: float | None) -> Path:
    """Write the recording of ``case`` into ``out``; return its recording.json (``eq:GEN:EFFECT``: a
    recording of the equality set, 6 sensors, milder level)."""
    if case.startswith("eq:"):
        _, gen, eff = case.split(":")
        effect = None if eff == "none" else eff
        if gen == "fe":
            return FS.make_fe_recording(out, effect, "milder", seed, n_sensors=6, duration=1.5)[0]
        return S.make_recording(out, effect, "milder", seed, n_sensors=6, duration=1.5)[0]
    if case == "effect":
        return S.make_recording(out, "discrete_hinges", "milder", seed, n_sensors=12, duration=1.5)[0]
    if case == "null":
        return S.make_recording(out, None, "milder", seed, n_sensors=12, duration=1.5)[0]
    if case == "loaded":
        return loaded_recording(out, seed)
    if case == "fe":
        return FS.make_fe_recording(out, "discrete_hinges", "milder", seed, n_sensors=12, duration=1.5)[0]
    if case == "shaker":
        return S.make_recording(out, "discrete_hinges", "concealed", seed, test_kind="random", duration=shaker_s)[0]
    if case == "roving":
        return S.make_recording(out, None, "milder", seed, test_kind="roving_hammer", duration=1.5,
                                angles=(0.0, 47.0, 101.0, 166.0, 222.0, 291.0))[0]
    raise ValueError(case)


def stages(timings: dict[str, float]) -> dict[str, float]:
    """Per-stage seconds from the engine's cumulative clocks (a stage not run: 0)."""
    out, last = {}, 0.0
    for k in STAGES:
        if k in timings:
            out[k] = timings[k] - last
            last = timings[k]
        else:
            out[k] = 0.0
    out["rest_s"] = timings.get("total_s", last) - last
    return out


def run_case(case: str, seed: int, shaker_s: float | None) -> dict[str, Any]:
    """Synthesise and diagnose one case; a refused recording (MewInputError, e.g. the data-quality
    screen) is a row with verdict ``["error: ..."]`` (compared like any verdict)."""
    from mew.diagnose.engine import diagnose
    from mew.errors import MewInputError

    tmp = Path(tempfile.mkdtemp(prefix="mewspeed_"))
    try:
        path = make_case(case, tmp / "rec", seed, shaker_s)
        n_runs = len(json.loads(path.read_text())["runs"])
        c0, w0 = time.process_time(), time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                doc = diagnose(path.parent, plots=False)
            except MewInputError as exc:
                return {"case": case, "seed": seed, "runs": n_runs, "cpu_s": time.process_time() - c0,
                        "wall_s": time.perf_counter() - w0, "stages": stages({}),
                        "verdict": [f"error: {str(exc).split(': ', 1)[-1][:80]}"], "unexplained": False,
                        "final_parameters": {}, "load_avg": os.getloadavg()[0]}
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    v = doc["verdict"]
    return {"case": case, "seed": seed, "runs": n_runs, "cpu_s": cpu, "wall_s": wall,
            "stages": stages(doc["timings_s"]), "verdict": v["physics"], "unexplained": v["unexplained"],
            "final_parameters": v["final_parameters"], "load_avg": os.getloadavg()[0]}


def compare(rows: list[dict], ref: list[dict], rtol: float = 1e-6) -> list[str]:
    """Differences of verdicts and final parameters against a reference run (empty: identical)."""
    bad = []
    refs = {(r["case"], r["seed"]): r for r in ref}
    for r in rows:
        q = refs.get((r["case"], r["seed"]))
        if q is None:
            continue
        if r["verdict"] != q["verdict"] or r["unexplained"] != q["unexplained"]:
            bad.append(f"{r['case']}: verdict {r['verdict']} {r['unexplained']} vs {q['verdict']} {q['unexplained']}")
        for k, v in q["final_parameters"].items():
            w = r["final_parameters"].get(k)
            if w is None or not math.isclose(w, v, rel_tol=rtol, abs_tol=1e-12):
                bad.append(f"{r['case']}: {k} = {w} vs {v}")
    return bad


def bitwise(case: str, seed: int, shaker_s: float | None) -> dict[str, Any]:
    """Diagnose one recording three ways in this process: first (cold caches), again after another
    recording's diagnosis (warm caches holding other systems) and with the caches off
    (``mew.diagnose.modal_cache.CACHE = False``), every float of the verdict at full precision (the
    document rounds to 6 digits: ``engine._fmt`` is replaced for the run); whether the three verdicts
    are bitwise equal, and the largest relative difference of any final parameter or chi2."""
    from mew.diagnose import engine as EN
    from mew.diagnose import modal_cache as MC

    tmp = Path(tempfile.mkdtemp(prefix="mewbit_"))
    fmt = EN._fmt
    EN._fmt = lambda v: float(v) if v == v and math.isfinite(v) else None  # type: ignore[assignment]
    try:
        path = make_case(case, tmp / "rec", seed, shaker_s)
        other = S.make_recording(tmp / "other", "hub_mass", "milder", seed + 1, n_sensors=6, duration=1.0)[0]
        out = []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for mode in ("cold", "warm", "no_cache"):
                if mode == "warm":
                    EN.diagnose(other.parent, plots=False)
                MC.CACHE = mode != "no_cache"
                try:
                    v = EN.diagnose(path.parent, plots=False)["verdict"]
                finally:
                    MC.CACHE = True
                out.append({"physics": v["physics"], "unexplained": v["unexplained"],
                            "heldout_chi2_per_dof": v["heldout_chi2_per_dof"], **v["final_parameters"]})
    finally:
        EN._fmt = fmt
        shutil.rmtree(tmp, ignore_errors=True)
    worst = 0.0
    for o in out[1:]:
        for k, a in out[0].items():
            b = o.get(k)
            if isinstance(a, float) and isinstance(b, float) and a != b:
                worst = max(worst, abs(a - b) / max(abs(a), 1e-300))
    return {"case": case, "seed": seed, "identical": all(o == out[0] for o in out), "max_rel_diff": worst,
            "verdicts": out}


#: the benchmark recordings of ``--evaluation`` (benchmarks/diagnose_rows.py cells: 10 sensors, 2 tied runs)
EVAL_CELLS = ("synth:none:concealed", "fe:crack:concealed", "synth:pretension:concealed")
#: the stages timed inside one residual evaluation (module, function) -> label
EVAL_STAGES = {("evaluate", "_run_system"): "assembly", ("modal_cache", "_modal_solution"): "eigen-solution",
               ("evaluate", "system_frf"): "modal FRF", ("nuisance", "_solve"): "nuisance solve"}


def _cell_observations(cell: str, seed: int):
    """(baseline spec, Observations) of a benchmark cell ``GEN:EFFECT:LEVEL`` as the engine loads it."""
    from benchmarks.diagnose_rows import make_cell_recording
    from mew.diagnose import engine as EN

    tmp = Path(tempfile.mkdtemp(prefix="meweval_"))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = EN.read_recording_tolerant(make_cell_recording(cell, seed, tmp / "rec"))
            spec0 = EN._spec_from(None)
            obs = EN.observations_for_fit(rec, spec0, EN._band(rec, spec0, None))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return spec0, obs


def evaluation_profile(cell: str, seed: int, reps: int = 4, n: int = 20) -> dict[str, Any]:
    """CPU milliseconds (process time, min over ``reps`` of ``n`` evaluations: the machine is shared) of
    one residual evaluation (mew.diagnose.fit.residuals on the fit lines) of a new model (a system not
    in the cache: the baseline's k_r moved by 1e-7 relative each time) and of a cached one, for the
    smeared baseline and a discrete-hinge model, per stage (EVAL_STAGES, inclusive), and of the
    baseline recalibration (one fit, caches cleared)."""
    from mew.diagnose import engine as EN
    from mew.diagnose import evaluate as EV
    from mew.diagnose import fit as F
    from mew.diagnose import modal_cache as MC
    from mew.diagnose import nuisance as NU
    from mew.diagnose.hypotheses import baseline_free

    mods = {"evaluate": EV, "modal_cache": MC, "nuisance": NU}
    clock: dict[str, float] = {}
    saved = {}
    for (mod, name), label in EVAL_STAGES.items():
        f0 = saved[(mod, name)] = getattr(mods[mod], name)

        def timed(*a, _f=f0, _label=label, **k):
            t = time.process_time()
            try:
                return _f(*a, **k)
            finally:
                clock[_label] = clock.get(_label, 0.0) + time.process_time() - t

        setattr(mods[mod], name, timed)
    try:
        spec0, obs = _cell_observations(cell, seed)
        row: dict[str, Any] = {"cell": cell, "seed": seed,
                               "runs": [[o.run_id, len(o.channels), int((~o.heldout).sum())] for o in obs.frf]}
        models = {"smeared": spec0,
                  "discrete_hinges": spec0.with_physics(add=("discrete_hinges",), remove=("smeared_foundation",))}
        for label, sp0 in models.items():
            best: dict[str, Any] = {"new_ms": math.inf, "cached_ms": math.inf}
            for rep in range(reps):
                clock.clear()
                t0 = time.process_time()
                for i in range(n):
                    sp = EV.with_values(sp0, {"k_r": sp0.params.k_r * (1 + 1e-7 * (1 + i + n * rep))},
                                        obs.sensor_angles)
                    F.residuals(sp, obs, "fit")
                new = (time.process_time() - t0) / n * 1e3
                stages_ms = {k: v / n * 1e3 for k, v in clock.items()}
                t1 = time.process_time()
                for _ in range(n):
                    F.residuals(sp, obs, "fit")
                cached = (time.process_time() - t1) / n * 1e3
                if new < best["new_ms"]:
                    best.update(new_ms=new, stages_ms=stages_ms)
                best["cached_ms"] = min(best["cached_ms"], cached)
            row[label] = best
        fit_s = math.inf
        for _ in range(reps):
            MC._SYSTEMS.clear()
            MC._MODAL.clear()
            t0 = time.process_time()
            res = F.fit(spec0, baseline_free(spec0), obs, part="fit", max_nfev=24, starts=EN._grid_starts(spec0, []))
            fit_s = min(fit_s, time.process_time() - t0)
        row["fit"] = {"cpu_s": fit_s, "nfev": int(res.nfev), "chi2": float(res.chi2)}
    finally:
        for (mod, name), f0 in saved.items():
            setattr(mods[mod], name, f0)
    return row


def table(rows: list[dict]) -> str:
    head = ["case", "runs", "CPU s", "wall s", *[k[:-2] for k in STAGES], "rest", "verdict", "load"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        st = r["stages"]
        lines.append("| " + " | ".join([r["case"], str(r["runs"]), f"{r['cpu_s']:.1f}", f"{r['wall_s']:.1f}",
                                        *[f"{st[k]:.1f}" for k in STAGES], f"{st['rest_s']:.1f}",
                                        ",".join(r["verdict"]) + (" (unexpl.)" if r["unexplained"] else ""),
                                        f"{r['load_avg']:.1f}"]) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="*", default=list(CASES),
                    help=f"of {', '.join(CASES)} or eq:GENERATOR:EFFECT (default all of the former)")
    ap.add_argument("--equality", action="store_true",
                    help="instead of --cases: the fixed set EQUALITY (10 recordings) for --check")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--shaker-s", type=float, default=None, help="shaker record length [s] (default the generator's 32 s)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--check", type=Path, nargs="+", default=None,
                    help="previous --out file(s) to compare results with (their rows pooled)")
    ap.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance of --check on parameters")
    ap.add_argument("--rows", type=Path, nargs="+", default=None,
                    help="with --check: compare these --out files' rows instead of running anything")
    ap.add_argument("--bitwise", action="store_true",
                    help="diagnose every case cold, with warm caches and with the caches off; compare bitwise")
    ap.add_argument("--evaluation", nargs="*", default=None, metavar="CELL",
                    help="instead: CPU ms of one residual evaluation per stage and of one fit on benchmark cells "
                         f"(default {' '.join(EVAL_CELLS)}); rows to <out>_evaluation.json")
    args = ap.parse_args(argv)
    if args.evaluation is not None:
        res = []
        for cell in args.evaluation or EVAL_CELLS:
            r = evaluation_profile(cell, args.seed)
            res.append(r)
            for label in ("smeared", "discrete_hinges"):
                st = ", ".join(f"{k} {v:.2f}" for k, v in r[label]["stages_ms"].items())
                print(f"{cell} {label}: {r[label]['new_ms']:.2f} ms per evaluation of a new model ({st}), "
                      f"{r[label]['cached_ms']:.2f} ms cached", flush=True)
            print(f"{cell} baseline fit: {r['fit']['cpu_s']:.3f} s CPU, {r['fit']['nfev']} evaluations, "
                  f"chi2 {r['fit']['chi2']:.9g}", flush=True)
        out = args.out.with_name(args.out.stem + "_evaluation.json")
        out.write_text(json.dumps({"schema": "mew.benchmark.diagnose_evaluation/1", "load_avg": os.getloadavg()[0],
                                   "rows": res}, indent=1) + "\n", encoding="utf-8")
        return 0
    if args.bitwise:
        cases = [f"eq:{g}:{e or 'none'}" for g, e in EQUALITY] if args.equality else args.cases
        res = []
        for case in cases:
            res.append(bitwise(case, args.seed, args.shaker_s))
            r = res[-1]
            print(f"{case}: {'bitwise identical' if r['identical'] else 'DIFFERENT'} across cold / warm / no cache "
                  f"(largest relative difference {r['max_rel_diff']:.2g}; verdict {r['verdicts'][0]['physics']})",
                  flush=True)
        out = args.out.with_name(args.out.stem + "_bitwise.json")
        out.write_text(json.dumps({"schema": "mew.benchmark.diagnose_bitwise/1", "rows": res}, indent=1) + "\n",
                       encoding="utf-8")
        return 0 if all(r["identical"] for r in res) else 1
    if args.rows and args.check:
        bad = compare([r for f in args.rows for r in json.loads(f.read_text())["rows"]],
                      [r for f in args.check for r in json.loads(f.read_text())["rows"]], args.rtol)
        print(f"results identical to the reference (parameters to {args.rtol:g})" if not bad else "DIFFERENT:\n" + "\n".join(bad))
        return 1 if bad else 0
    rows = []
    cases = [f"eq:{g}:{e or 'none'}" for g, e in EQUALITY] if args.equality else args.cases
    for case in cases:
        r = run_case(case, args.seed, args.shaker_s)
        rows.append(r)
        print(f"{case}: {r['cpu_s']:.1f} s CPU, {r['wall_s']:.1f} s wall, {r['verdict']}", flush=True)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"schema": "mew.benchmark.diagnose_speed/1", "rows": rows}, indent=1) + "\n",
                            encoding="utf-8")
    print()
    print(table(rows))
    print(f"\nload average (1 min) at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"schema": "mew.benchmark.diagnose_speed/1", "rows": rows}, indent=1) + "\n",
                        encoding="utf-8")
    if args.check is not None:
        bad = compare(rows, [r for f in args.check for r in json.loads(f.read_text())["rows"]], args.rtol)
        print(f"results identical to the reference (parameters to {args.rtol:g})" if not bad else "DIFFERENT:\n" + "\n".join(bad))
        return 1 if bad else 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
