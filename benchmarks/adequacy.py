"""Adequacy flag (``unexplained``) and FRF acceptance floors, calibrated across the two generators.

Recordings (time histories, free suspension, radial accelerometers, ``milder`` level: 1 % response
noise, 0.2 % force noise):

* nulls of both generators: ``synth`` (mew.diagnose.synth, the harmonic truth the library was built
  on) and ``fe`` (mew.diagnose.fe_synth: FE ring, other hammer and filter, coloured noise, 1 % sensor
  gain errors); ``synth-frf``: synth nulls written as UFF FRF files (data type ``frf``: no hit
  scatter, noise from the line-to-line roughness);
* effects the library LACKS, built three ways: (a) the FE truth's local defects
  (``foundation_defect``, ``crack``, ``lumped_mass``) with the spatial-field search switched off
  (the engine's step 5b is skipped: nothing in the library names a stretch of the ring);
  (b) leave-one-term-out on synth: a recording with ``hysteretic_damping`` or ``discrete_hinges``
  diagnosed with that term (and, for damping, every loss-factor term: ``ring_loss``,
  ``hinge_loss``) removed from the library; (c) physics no term has: none here (see the report).

Every recording is diagnosed by the full engine (candidates, greedy selection) with the field search
off. Per recording: the adequacy statistic ``ratio`` = held-out chi2/dof over the upper edge of its
plain 99 % band (scale 1), so the flag at an allowance s is ``ratio > s``; the verdict; the best
candidate's BIC drop and relative held-out drop (the acceptance floors).

Calibration across generators: the allowance s_fe = the smallest s >= 1 leaving <= 5 % of the fe
nulls flagged, applied to synth nulls and the missing cases; s_synth the same from synth nulls,
applied to fe. Rates with two-sided 95 % Clopper-Pearson intervals.

Usage: ``python benchmarks/adequacy.py [--full] [--seeds N] [--workers 2] [--channel-gain-prior X]``.
Default (reduced): 6 seeds per null case and 3 per missing case, 8 sensors, 1 s records, 3 hits
(~30-60 min on this shared machine); ``--full``: 60 / 20. ``--large K`` adds K recordings per case
at 10 sensors, 1.5 s. The README's table came from (workers 1-2, the machine shared):
``--mode engine --seeds 8 --missing-seeds 6 --cases fe/None,synth/None,fe/foundation_defect,fe/crack,
fe/lumped_mass,synth/hysteretic_damping,synth/discrete_hinges``; ``--mode fast --seeds 40
--first-seed 6000 --cases fe/None,synth/None,synth-frf/None``; ``--mode fast --seeds 0 --large 3
--first-seed 7000 --cases fe/None,synth/None``; ``--mode fast --seeds 0 --missing-seeds 5 --level
concealed --first-seed 8000``; ``--mode fast --seeds 16 --first-seed 6000 --channel-gain-prior 1e-9
--cases fe/None`` (before); then ``--summarise`` of the five result files.
``--channel-gain-prior 1e-9`` switches the per-channel gain nuisance off (the state before it).
Writes benchmarks/results/adequacy.json and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy.stats import beta  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "adequacy.json"

#: (generator, effect, library terms removed for the test); effect None = null
NULLS = (("fe", None, ()), ("synth", None, ()), ("synth-frf", None, ()))
MISSING = (("fe", "foundation_defect", ()), ("fe", "crack", ()), ("fe", "lumped_mass", ()),
           ("synth", "hysteretic_damping", ("hysteretic_damping", "ring_loss", "hinge_loss")),
           ("synth", "discrete_hinges", ("discrete_hinges",)))


def _task(task: dict[str, Any]) -> dict[str, Any]:
    warnings.simplefilter("ignore")
    from mew.diagnose import engine as E
    from mew.diagnose import fe_synth as FS
    from mew.diagnose import nuisance
    from mew.diagnose import synth as S
    from mew.diagnose.calibration import FRF_RULES

    if task.get("channel_gain_prior") is not None:
        nuisance.CHANNEL_GAIN_PRIOR = float(task["channel_gain_prior"])
    removed = set(task["removed"])
    lib0 = E.library
    E.library = lambda spec, obs, **kw: [h for h in lib0(spec, obs, **kw)  # noqa: E731 - leave-terms-out
                                         if not set(h.name.split("+")) & removed]
    E._field_step = lambda *a, **k: ([], None)  # the field search off: what the library alone leaves
    tmp = Path(tempfile.mkdtemp(prefix="mewadq_"))
    out: dict[str, Any] = {**task}
    try:
        t0 = time.perf_counter()
        mk = FS.make_fe_recording if task["generator"] == "fe" else S.make_recording
        kw = {"frf_runs": True} if task["generator"] == "synth-frf" else {}  # UFF FRF files (data type "frf")
        path, truth = mk(tmp / "rec", task["effect"], task.get("level", "milder"), task["seed"], duration=task["duration"],
                         hits=task["hits"], n_sensors=task["sensors"], **kw)
        out["synth_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if task.get("mode") == "fast":
            out.update(_fast(path.parent))
            out["engine_s"] = time.perf_counter() - t0
            return out
        d = E.diagnose(path.parent, plots=False)
        out["engine_s"] = time.perf_counter() - t0
        v = d["verdict"]
        scale = FRF_RULES[v["adequacy"]["data_type"]].adequacy_scale
        out["verdict"], out["unexplained_engine"] = v["physics"], v["unexplained"]
        out["ratio"] = v["heldout_chi2_per_dof"] / (v["noise_band_99"][1] / scale)
        out["chi2_per_dof"] = v["heldout_chi2_per_dof"]
        sc = [f["score"] for f in d["findings"] if f["score"].get("bic_drop") is not None]
        out["best_bic_drop"] = max([s["bic_drop"] for s in sc] + [float("-inf")])
        out["best_rel_drop"] = max([s.get("relative_drop") or float("-inf") for s in sc] + [float("-inf")])
        out["gains_true"] = truth.get("sensor_gains")
    except Exception as exc:  # noqa: BLE001 - recorded per task
        out["verdict"], out["error"] = ["error"], f"{type(exc).__name__}: {exc}"
    finally:
        E.library = lib0
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def _fast(rec_dir: Path) -> dict[str, Any]:
    """The adequacy of the recalibrated baseline alone (the engine's steps 1-2 and 5, no candidates):
    the engine's final model whenever it accepts no term, as on a null it should (checked by the
    engine runs of the same table)."""
    from mew.diagnose.adequacy import adequacy
    from mew.diagnose.data import load_observations, read_recording_tolerant
    from mew.diagnose.engine import _band, _grid_starts, _spec_from, baseline_frf
    from mew.diagnose.evaluate import model_modes
    from mew.diagnose.fit import fit
    from mew.diagnose.hypotheses import baseline_free

    spec0 = _spec_from(None)
    rec = read_recording_tolerant(rec_dir)
    band = _band(rec, spec0, None)
    peaks = lambda run: [(m.f_hz, max(m.zeta, 0.01) * m.f_hz)  # noqa: E731 - as the engine's line selection
                         for m in model_modes(spec0, run.condition, f_max=band[1] * 1.1) if m.kind != "hub"]
    obs = load_observations(rec, band, peaks, model_frf_for=baseline_frf(rec, spec0))
    base = fit(spec0, baseline_free(spec0), obs, part="fit", max_nfev=24, starts=_grid_starts(spec0, []))
    a = adequacy(base.spec, obs, "heldout")
    return {"verdict": ["none"], "ratio": a["chi2_per_dof"] / a["band"][1], "chi2_per_dof": a["chi2_per_dof"], "band_lo": a["band"][0],
            "best_bic_drop": float("nan"), "best_rel_drop": float("nan"), "runs": sorted(a["per_run"])}


def interval95(k: int, n: int) -> tuple[float, float]:
    """Two-sided 95 % Clopper-Pearson interval of a rate seen k times in n."""
    lo = 0.0 if k == 0 else float(beta.ppf(0.025, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(0.975, k + 1, n - k))
    return lo, hi


def allowance(ratios: list[float], rate: float = 0.05) -> float:
    """Smallest s >= 1 with at most ``rate`` of ``ratios`` above s."""
    r = np.sort(np.asarray(ratios, float))
    if r.size == 0:
        return 1.0
    k = int(np.floor(rate * r.size))  # this many may stay above
    return float(max(1.0, r[r.size - 1 - k] * 1.0001)) if k < r.size else 1.0


def rate_row(sel: list[dict], s: float) -> tuple[int, int, str]:
    k = sum(r["ratio"] > s for r in sel)
    lo, hi = interval95(k, len(sel))
    return k, len(sel), f"{k}/{len(sel)} = {k / max(len(sel), 1):.0%} [{lo:.0%}, {hi:.0%}]"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--full", action="store_true", help="60 seeds per null case, 20 per missing case")
    ap.add_argument("--seeds", type=int, default=None, help="seeds per null case (default 6; --full 60)")
    ap.add_argument("--missing-seeds", type=int, default=None, help="seeds per missing case (default 3; --full 20)")
    ap.add_argument("--large", type=int, default=0, help="extra recordings per case at 10 sensors, 1.5 s")
    ap.add_argument("--sensors", type=int, default=8)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--hits", type=int, default=3)
    ap.add_argument("--level", choices=("milder", "concealed"), default="milder",
                    help="effect size and noise (mew.diagnose.synth.LEVELS): milder 0.5 bandwidths at 1 %%, "
                         "concealed 0.25 at 3 %%")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--first-seed", type=int, default=5000)
    ap.add_argument("--channel-gain-prior", type=float, default=None)
    ap.add_argument("--mode", choices=("engine", "fast"), default="engine",
                    help="engine: the full diagnosis; fast: the recalibrated baseline's adequacy only (nulls)")
    ap.add_argument("--cases", default="all", help="comma list of generator/effect (e.g. fe/None,synth/None)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--summarise", type=Path, nargs="*", default=None,
                    help="only tabulate the results of earlier runs (their .json or .partial.json files)")
    args = ap.parse_args(argv)
    n_null = args.seeds if args.seeds is not None else (60 if args.full else 6)
    n_miss = args.missing_seeds if args.missing_seeds is not None else (20 if args.full else 3)
    cases = [(*c, n_null) for c in NULLS] + [(*c, n_miss) for c in MISSING]
    if args.cases != "all":
        keep = set(args.cases.split(","))
        cases = [c for c in cases if f"{c[0]}/{c[1]}" in keep]
    per_case = []
    for g, e, removed, n in cases:
        base = {"generator": g, "effect": e, "removed": list(removed), "channel_gain_prior": args.channel_gain_prior,
                "mode": args.mode, "level": args.level}
        per_case.append([{**base, "seed": args.first_seed + i, "sensors": args.sensors, "duration": args.duration,
                          "hits": args.hits, "size": "small"} for i in range(n)]
                        + [{**base, "seed": args.first_seed + 900 + i, "sensors": 10, "duration": 1.5, "hits": 3,
                            "size": "large"} for i in range(args.large)])
    # round robin over the cases: a run stopped early still has every case
    tasks = [c[i] for i in range(max(map(len, per_case), default=0)) for c in per_case if i < len(c)]
    t0 = time.perf_counter()
    results = []
    if args.summarise:
        for f in args.summarise:
            d = json.loads(f.read_text())
            results += d["results"] if isinstance(d, dict) else d
        tasks = []
        keys = {(r["generator"], r["effect"]) for r in results}
        cases = [c for c in [(*c, 0) for c in NULLS + MISSING] if (c[0], c[1]) in keys]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futs = [pool.submit(_task, t) for t in tasks]
        for i, fu in enumerate(as_completed(futs), 1):
            r = fu.result()
            results.append(r)
            args.out.parent.mkdir(parents=True, exist_ok=True)  # partial results survive a stop
            args.out.with_suffix(".partial.json").write_text(json.dumps(results, default=float) + "\n", encoding="utf-8")
            print(f"[{i}/{len(tasks)} {time.perf_counter() - t0:5.0f}s] {r['generator']} {r['effect']} {r['size']} "
                  f"seed {r['seed']}: {','.join(r['verdict'])} ratio {r.get('ratio', float('nan')):.3g} "
                  f"bic {r.get('best_bic_drop', float('nan')):.3g} {r.get('engine_s', 0):.0f}s {r.get('error', '')}",
                  flush=True)
    ok = [r for r in results if "error" not in r]
    small = [r for r in ok if r["size"] == "small" and r.get("level", "milder") == "milder"]
    nulls = {g: [r for r in small if r["generator"] == g and r["effect"] is None] for g in ("fe", "synth", "synth-frf")}
    s_from = {g: allowance([r["ratio"] for r in v]) for g, v in nulls.items()}
    rows = []
    levels = sorted({r.get("level", "milder") for r in ok}, reverse=True)
    for size, mode, level in [(a, b, c) for a in ("small", "large") for b in ("engine", "fast") for c in levels]:
        for g, e, _rm, _n in cases:
            sel = [r for r in ok if r["size"] == size and r.get("mode", "engine") == mode and r["generator"] == g
                   and r["effect"] == e and r.get("level", "milder") == level]
            if not sel:
                continue
            other = "synth" if g == "fe" else "fe"  # the generator the allowance was NOT measured on
            ratios = np.array([r["ratio"] for r in sel])
            named = sum(r["verdict"] != ["none"] for r in sel)
            rows.append({
                "case": f"{g}/{e}" + (f" (without {'+'.join(_rm)})" if _rm else ""), "size": size, "mode": mode, "level": level, "n": len(sel),
                "flag_plain_band": rate_row(sel, 1.0)[2],
                f"flag_at_s_from_{other}": rate_row(sel, s_from[other])[2],
                "named_a_term": f"{named}/{len(sel)}",
                "refused_by_screen": sum("data-quality screen" in r.get("error", "") for r in results
                                         if r["size"] == size and r.get("mode", "engine") == mode
                                         and r["generator"] == g and r["effect"] == e
                                         and r.get("level", "milder") == level),
                "ratio_median": float(np.median(ratios)), "ratio_min": float(ratios.min()), "ratio_max": float(ratios.max()),
                "best_bic_drop_max": float(max(r["best_bic_drop"] for r in sel)),
                "best_rel_drop_max": float(max(r["best_rel_drop"] for r in sel)),
                "engine_s_mean": float(np.mean([r["engine_s"] for r in sel]))})
    # pooled: every small null of a generator (engine and fast: the same statistic), every missing case
    pooled = {f"{g} nulls, all modes": v for g, v in nulls.items() if v}
    miss = [r for r in small if r["effect"] is not None and r.get("mode", "engine") == "engine"]
    if miss:
        pooled["every effect the library lacks"] = miss
    for name, sel in pooled.items():
        g = sel[0]["generator"] if name.endswith("modes") else "fe"
        s_other = s_from["synth" if g == "fe" else "fe"]
        rows.append({"case": name, "size": "small", "mode": "pooled", "n": len(sel),
                     "flag_plain_band": rate_row(sel, 1.0)[2], "flag_at_s_from_other": rate_row(sel, s_other)[2],
                     "named_a_term": f"{sum(r['verdict'] != ['none'] for r in sel)}/{len(sel)}",
                     "ratio_median": float(np.median([r["ratio"] for r in sel])),
                     "ratio_min": float(min(r["ratio"] for r in sel)), "ratio_max": float(max(r["ratio"] for r in sel))})
    elapsed = time.perf_counter() - t0
    doc = {"schema": "mew.benchmark.adequacy/1", "args": {k: str(v) for k, v in vars(args).items()},
           "allowance_from_nulls": s_from, "rows": rows, "results": results, "elapsed_s": elapsed}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1, default=float) + "\n", encoding="utf-8")
    print("\nallowance s (smallest >= 1 leaving <= 5 % of a generator's nulls flagged): "
          + ", ".join(f"{g} {v:.3g} ({len(nulls[g])} nulls)" for g, v in s_from.items()))
    for row in rows:
        print("  ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))
    print(f"elapsed {elapsed:.0f} s; {len(results)} recordings, {len(results) - len(ok)} errors")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
