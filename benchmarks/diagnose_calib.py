"""Calibration of the diagnosis's acceptance and adequacy rules per data type (mew.diagnose.calibration).

Modal tables (``--tables N``): N null recordings of modal tables drawn from a perturbed REF model
(k_r, k_v, EI, c_r, c_v off by U(-3 %, 3 %), the baseline's own form: nothing missing) with the
assumed table scatter (1 % on f, 10 % on zeta), in the layout of ``--layout`` (``paper``: the
runs and rows of mew/data/paper; ``free``: its Table 4 runs only), diagnosed with the bootstrap
rule. Reported: false-alarm rate (verdict not ``none``) and the adequacy flag rate, with the
95 % Clopper-Pearson upper bound.

FRF recordings (``--frf N``, time histories from both generators): N null recordings per generator
(``fe``: mew.diagnose.fe_synth, the generator the rules were NOT built from; ``synth``:
mew.diagnose.synth) and N per defect the library lacks (fe: ``foundation_defect``, ``crack``).
Per recording: the adequacy statistic ratio = held-out chi2/dof / upper edge of its 99 % band, the
verdict, and the best candidate's BIC drop and relative held-out drop. The adequacy scale of
:data:`mew.diagnose.calibration.FRF_RULES` is the smallest s >= 1 that leaves <= 5 % of the fe
nulls flagged; the table shows the rate it gives on synth nulls and on defects. The rates behind
the FRF rules in use are measured by ``benchmarks/adequacy.py`` (more seeds, both generators each
calibrating the other, leave-one-term-out cases, the field search off); this FRF part is kept for
the larger 10-sensor recordings.

Usage: ``python benchmarks/diagnose_calib.py [--tables 40] [--layout free] [--frf 3] [--workers 1]``.
Writes benchmarks/results/diagnose_calib.json and prints a table.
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
from dataclasses import replace
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy.stats import beta  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "diagnose_calib.json"
PAPER = ROOT / "mew" / "data" / "paper" / "recording.json"


def template(layout: str) -> dict:
    doc = json.loads(PAPER.read_text())
    if layout == "free":
        doc["runs"] = [r for r in doc["runs"] if r["condition"].get("support") == "free"]
    return doc


def null_table_spec(seed: int):
    """The null truth of a table recording: REF with seeded parameter error, baseline physics."""
    from mew.diagnose.engine import _spec_from
    from mew.diagnose.synth import baseline_params, perturbed_params

    rng = np.random.default_rng(seed)
    base = _spec_from(None)
    p, _err = perturbed_params(baseline_params(base.params.hinges), rng)
    return replace(base, params=p), rng


def table_task(task: dict[str, Any]) -> dict[str, Any]:
    warnings.simplefilter("ignore")
    from mew.diagnose.calibration import simulate_tables
    from mew.diagnose.engine import diagnose

    tmp = Path(tempfile.mkdtemp(prefix="mewcalib_"))
    out: dict[str, Any] = {"kind": "table", "seed": task["seed"], "layout": task["layout"]}
    try:
        spec, rng = null_table_spec(task["seed"])
        rec = simulate_tables(template(task["layout"]), spec, rng, tmp / "rec")
        t0 = time.perf_counter()
        d = diagnose(rec, plots=False, max_nfev=task.get("max_nfev", 12))
        out["engine_s"] = time.perf_counter() - t0
        out["verdict"] = d["verdict"]["physics"]
        out["unexplained"] = d["verdict"]["unexplained"]
        out["p_min"] = min([f["score"].get("p_value") or 1.0 for f in d["findings"]] + [1.0])
    except Exception as exc:  # noqa: BLE001 - recorded per task
        out["verdict"], out["error"] = ["error"], f"{type(exc).__name__}: {exc}"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def frf_task(task: dict[str, Any]) -> dict[str, Any]:
    warnings.simplefilter("ignore")
    from mew.diagnose import fe_synth as FS
    from mew.diagnose import synth as S
    from mew.diagnose.engine import diagnose

    tmp = Path(tempfile.mkdtemp(prefix="mewcalib_"))
    out: dict[str, Any] = {"kind": "frf", **task}
    try:
        t0 = time.perf_counter()
        if task["generator"] == "fe":
            path, _ = FS.make_fe_recording(tmp / "rec", task["effect"], task["level"], task["seed"],
                                           duration=task["duration"], hits=3)
        else:
            path, _ = S.make_recording(tmp / "rec", task["effect"], task["level"], task["seed"],
                                       duration=task["duration"], hits=3)
        out["synth_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        d = diagnose(path.parent, plots=False)
        out["engine_s"] = time.perf_counter() - t0
        v = d["verdict"]
        out["verdict"], out["unexplained"] = v["physics"], v["unexplained"]
        out["ratio"] = v["heldout_chi2_per_dof"] / v["noise_band_99"][1]
        sc = [f["score"] for f in d["findings"] if f["score"].get("bic_drop") is not None]
        out["best_bic_drop"] = max([s["bic_drop"] for s in sc] + [float("-inf")])
        out["best_rel_drop"] = max([s.get("relative_drop") or float("-inf") for s in sc] + [float("-inf")])
    except Exception as exc:  # noqa: BLE001 - recorded per task
        out["verdict"], out["error"] = ["error"], f"{type(exc).__name__}: {exc}"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def upper95(k: int, n: int) -> float:
    """Clopper-Pearson one-sided 95 % upper bound of a rate seen k times in n."""
    return 1.0 if k >= n else float(beta.ppf(0.95, k + 1, n - k))


def scale_for(ratios: list[float], rate: float = 0.05) -> float:
    """Smallest s >= 1 with at most ``rate`` of ``ratios`` above s."""
    r = np.sort(np.asarray(ratios, float))
    if r.size == 0:
        return 1.0
    k = int(np.floor(rate * r.size))  # this many may stay above
    s = r[r.size - 1 - k] if k < r.size else 1.0
    return float(max(1.0, s * 1.0001))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tables", type=int, default=40, help="null table recordings (default 40)")
    ap.add_argument("--layout", choices=("paper", "free"), default="free")
    ap.add_argument("--frf", type=int, default=0, help="FRF recordings per generator and case (default 0)")
    ap.add_argument("--duration", type=float, default=1.5)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--first-seed", type=int, default=3000)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    tasks: list[tuple[Any, dict]] = [(table_task, {"seed": args.first_seed + i, "layout": args.layout})
                                     for i in range(args.tables)]
    for g, effects in (("fe", (None, "foundation_defect", "crack")), ("synth", (None,))):
        for e in effects:
            tasks += [(frf_task, {"generator": g, "effect": e, "level": "milder", "seed": args.first_seed + i,
                                  "duration": args.duration}) for i in range(args.frf)]
    t0 = time.perf_counter()
    results = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futs = [pool.submit(fn, t) for fn, t in tasks]
        for i, fu in enumerate(as_completed(futs), 1):
            r = fu.result()
            results.append(r)
            print(f"[{i}/{len(tasks)} {time.perf_counter() - t0:5.0f}s] {r['kind']} {r.get('generator', '')} "
                  f"{r.get('effect')} seed {r['seed']}: {','.join(r['verdict'])} unexplained {r.get('unexplained')} "
                  f"ratio {r.get('ratio', float('nan')):.3g} {r.get('engine_s', 0):.0f}s {r.get('error', '')}",
                  flush=True)
    rows = []
    tab = [r for r in results if r["kind"] == "table" and "error" not in r]
    if tab:
        fa = sum(r["verdict"] != ["none"] for r in tab)
        un = sum(bool(r["unexplained"]) for r in tab)
        rows.append({"case": f"tables/{args.layout} null", "n": len(tab), "false_alarm": fa / len(tab),
                     "false_alarm_u95": upper95(fa, len(tab)), "unexplained": un / len(tab),
                     "unexplained_u95": upper95(un, len(tab)),
                     "engine_s_mean": float(np.mean([r["engine_s"] for r in tab]))})
    frf = [r for r in results if r["kind"] == "frf" and "error" not in r]
    fe_null = [r["ratio"] for r in frf if r["generator"] == "fe" and r["effect"] is None]
    s = scale_for(fe_null) if fe_null else 1.0
    for g, e in sorted({(r["generator"], str(r["effect"])) for r in frf}):
        sel = [r for r in frf if r["generator"] == g and str(r["effect"]) == e]
        rows.append({"case": f"{g}/{e}", "n": len(sel),
                     "false_alarm" if e == "None" else "named": float(np.mean([r["verdict"] != ["none"] for r in sel])),
                     "unexplained_plain": float(np.mean([r["ratio"] > 1 for r in sel])),
                     "unexplained_calibrated": float(np.mean([r["ratio"] > s for r in sel])),
                     "ratio_max": float(max(r["ratio"] for r in sel)), "ratio_min": float(min(r["ratio"] for r in sel)),
                     "best_bic_drop_max": float(max(r["best_bic_drop"] for r in sel)),
                     "engine_s_mean": float(np.mean([r["engine_s"] for r in sel]))})
    elapsed = time.perf_counter() - t0
    doc = {"schema": "mew.benchmark.diagnose_calib/1", "args": {k: str(v) for k, v in vars(args).items()},
           "adequacy_scale_from_fe_nulls": s, "rows": rows, "results": results, "elapsed_s": elapsed}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1, default=float) + "\n", encoding="utf-8")
    for row in rows:
        print("  ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))
    print(f"adequacy scale from fe nulls: {s:.3g}; elapsed {elapsed:.0f} s; {len(results)} recordings, "
          f"{sum('error' in r for r in results)} errors")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
