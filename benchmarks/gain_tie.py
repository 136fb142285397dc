"""The common gain tied across a hammer's runs (mew.diagnose.nuisance.GainTie): before / after on the
same recordings.

Every recording is generated once and diagnosed twice, with ``nuisance.GAIN_TIE`` False (each run's
gains alone, the state before) and True. Modes: ``fast`` (the recalibrated baseline and its held-out
adequacy only, as benchmarks/adequacy.py --mode fast: what a null's verdict rests on) and ``engine``
(the full diagnosis: candidates, selection, field search). Cases ``generator/effect`` (effect None: a
null) of the harmonic generator (``synth``) and the FE truth (``fe``); every recording has a soft and a
hard run of one hammer (rotation: three speeds, not tied). Per recording and state: verdict,
unexplained, held-out chi2/dof and its 99 % band. Prints the paired table and writes ``--out``.

    python benchmarks/gain_tie.py --mode fast --cases fe/None,synth/None --seeds 20
    python benchmarks/gain_tie.py --mode engine --cases synth/None,fe/None --seeds 12 --sensors 5
    python benchmarks/gain_tie.py --mode engine --cases synth/hysteretic_damping,synth/discrete_hinges,...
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
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def _task(task: dict[str, Any]) -> dict[str, Any]:
    warnings.simplefilter("ignore")
    from benchmarks.adequacy import _fast
    from mew.diagnose import engine as E
    from mew.diagnose import fe_synth as FS
    from mew.diagnose import nuisance
    from mew.diagnose import synth as S

    tmp = Path(tempfile.mkdtemp(prefix="mewtie_"))
    out: dict[str, Any] = {**task}
    try:
        mk = FS.make_fe_recording if task["generator"] == "fe" else S.make_recording
        effect = None if task["effect"] == "None" else task["effect"]
        path, _truth = mk(tmp / "rec", effect, "milder", task["seed"], duration=task["duration"], hits=task["hits"],
                          n_sensors=task["sensors"])
        for tied in (False, True):
            nuisance.GAIN_TIE = tied
            t0 = time.perf_counter()
            key = "after" if tied else "before"
            if task["mode"] == "fast":
                r = _fast(path.parent)
                out[key] = {"verdict": r["verdict"], "chi2_per_dof": r["chi2_per_dof"],
                            "band": [r["band_lo"], r["chi2_per_dof"] / r["ratio"]],
                            "unexplained": bool(r["ratio"] > 1.0)}
            else:
                d = E.diagnose(path.parent, plots=False)
                v = d["verdict"]
                out[key] = {"verdict": v["physics"], "unexplained": v["unexplained"],
                            "chi2_per_dof": v["heldout_chi2_per_dof"], "band": v["noise_band_99"]}
            out[key]["seconds"] = round(time.perf_counter() - t0, 1)
    except Exception as exc:  # noqa: BLE001 - recorded per task
        out["error"] = f"{type(exc).__name__}: {str(exc)[:200]}"
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def table(rows: list[dict[str, Any]]) -> str:
    out = ["| case | mode | recordings | verdict same | named a term before / after | unexplained before / after | "
           "chi2/dof after - before (median, range) | in 99 % band after |", "|---|---|---|---|---|---|---|---|"]
    groups: dict[tuple, list] = {}
    for r in rows:
        if "after" in r and "before" in r:
            groups.setdefault((f"{r['generator']}/{r['effect']}", r["mode"]), []).append(r)
    import numpy as np

    for (case, mode), g in groups.items():
        same = sum(sorted(r["before"]["verdict"]) == sorted(r["after"]["verdict"]) for r in g)
        named = [sum(r[k]["verdict"] not in (["none"], []) for r in g) for k in ("before", "after")]
        unex = [sum(bool(r[k]["unexplained"]) for r in g) for k in ("before", "after")]
        dc = np.array([r["after"]["chi2_per_dof"] - r["before"]["chi2_per_dof"] for r in g])
        inb = sum(r["after"]["band"][0] <= r["after"]["chi2_per_dof"] <= r["after"]["band"][1] for r in g)
        out.append(f"| {case} | {mode} | {len(g)} | {same} of {len(g)} | {named[0]} / {named[1]} | {unex[0]} / {unex[1]} | "
                   f"{np.median(dc):+.4f} ({dc.min():+.4f} .. {dc.max():+.4f}) | {inb} of {len(g)} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mode", choices=("fast", "engine"), default="fast")
    ap.add_argument("--cases", default="fe/None,synth/None")
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--first-seed", type=int, default=12000)
    ap.add_argument("--sensors", type=int, default=8)
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--hits", type=int, default=2)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "gain_tie.json")
    a = ap.parse_args(argv)
    tasks = [{"generator": c.split("/")[0], "effect": c.split("/")[1], "seed": s, "mode": a.mode,
              "sensors": a.sensors, "duration": a.duration, "hits": a.hits}
             for s in range(a.first_seed, a.first_seed + a.seeds) for c in a.cases.split(",")]
    rows = []
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=a.workers) as ex:
        for r in ex.map(_task, tasks):
            rows.append(r)
            print(json.dumps(r), flush=True)
            a.out.parent.mkdir(parents=True, exist_ok=True)
            a.out.write_text(json.dumps({"args": vars(a) | {"out": str(a.out)}, "rows": rows}, indent=1))
    print(table(rows))
    print(f"({time.perf_counter() - t0:.0f} s wall, {a.workers} worker(s))")
    return 0


if __name__ == "__main__":
    sys.exit(main())
