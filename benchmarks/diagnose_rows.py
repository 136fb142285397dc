"""Benchmark recordings diagnosed one by one with their full verdicts (for before/after comparisons).

Each row is one recording exactly as ``benchmarks/diagnose.py`` makes it (``run_task``: 10 sensors,
2 runs, 3 hits, 1.5 s) with its CPU seconds (synthesis + diagnosis, one process, one BLAS thread) and
the verdict's physics, ``unexplained`` flag, final parameters and every finding's parameters and
uncertainties, so that two code versions can be compared by verdict and by parameter moves against
their standard errors (``--compare A.json B.json``). Usage:
``python benchmarks/diagnose_rows.py --cells synth:none:concealed fe:crack:milder ... --seed 1000 --out X.json``
(``--cells all``: every generator x effect at ``--level``). ``--round-log``: each row also keeps every
selection round's candidate tests, the selection screen's decisions and the multi-basin fits' basins
(mew.diagnose.engine.ROUND_LOG), the evidence of DECISIONS 81, and every nested candidate's linearised
round-1 test and every candidate fit's CPU and residual evaluations (``--no-round-screen``: all fitted).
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

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mew.diagnose import fe_synth as FS  # noqa: E402
from mew.diagnose import synth as S  # noqa: E402


def all_cells(level: str) -> list[str]:
    """Every (generator, effect) of the identification benchmark at ``level``, as cell strings."""
    return ([f"synth:{e or 'none'}:{level}" for e in (None, *S.EFFECTS)]
            + [f"fe:{e or 'none'}:{level}" for e in (None, *FS.FE_EFFECTS)])


def make_cell_recording(cell: str, seed: int, dest: Path) -> Path:
    """Synthesise the benchmark recording ``GEN:EFFECT:LEVEL`` of ``seed`` into the new directory ``dest``
    (10 sensors, 1.5 s, 3 hits per run, as the benchmark); returns its recording directory."""
    gen, eff, level = cell.split(":")
    effect = None if eff == "none" else eff
    make = FS.make_fe_recording if gen == "fe" else S.make_recording
    path, _ = make(dest, effect, level, seed, duration=1.5, hits=3)
    return path.parent


def run_cell(cell: str, seed: int) -> dict[str, Any]:
    """Synthesise and diagnose one benchmark recording ``GEN:EFFECT:LEVEL``; CPU seconds of both."""
    from mew.diagnose.engine import diagnose

    tmp = Path(tempfile.mkdtemp(prefix="mewrows_"))
    audit = _audit_on()
    c0 = time.process_time()
    row: dict[str, Any] = {"cell": cell, "seed": seed}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec_dir = make_cell_recording(cell, seed, tmp / "rec")
            row["synth_cpu_s"] = time.process_time() - c0
            doc = diagnose(rec_dir, plots=False)
        v = doc["verdict"]
        row.update({"physics": v["physics"], "unexplained": v["unexplained"],
                    "final_parameters": v.get("final_parameters", {}),
                    "findings": [{"physics": f.get("physics"), "parameters": f.get("parameters", {}),
                                  "uncertainty": f.get("uncertainty", {})} for f in doc.get("findings", [])],
                    "baseline_uncertainty": (doc.get("baseline") or {}).get("uncertainty", {}),
                    "heldout_chi2_per_dof": v.get("heldout_chi2_per_dof"), "timings_s": doc.get("timings_s"),
                    "not_refitted": v.get("not_refitted", []), "not_fitted": v.get("not_fitted", []),
                    "near_runaway": v.get("near_runaway"),
                    "field_kind": (v.get("field_competition") or {}).get("winner"),
                    "field_competition": v.get("field_competition"),
                    "field_search_s": _field_search_s(doc),
                    "level_screen": v.get("level_screen")})
    except Exception as exc:  # noqa: BLE001 - recorded per row (a refused truth counts apart)
        row.update({"physics": ["error"], "error": f"{type(exc).__name__}: {exc}"})
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    row["cpu_s"] = time.process_time() - c0
    row["load_avg"] = os.getloadavg()[0]
    if audit is not None:
        row["start_audit"] = list(audit)
        audit.clear()
    if ROUND_LOG:
        from mew.diagnose import engine as EN

        row["round_log"] = list(EN.ROUND_LOG or [])
        EN.ROUND_LOG = []
    try:
        from mew.diagnose import jacobian as JA

        row["jacobian_blocks"] = dict(JA.BLOCKS)
        JA.BLOCKS.clear()
    except ImportError:  # the code before the analytic Jacobian
        pass
    return row


def _field_search_s(doc: dict) -> dict | None:
    """The field search's wall seconds by stage (grid, stage_a, stage_b) of the search on the baseline, as
    its findings carry them (None when no field was refined)."""
    for f in doc.get("findings", []):
        if (f.get("field") or {}).get("search_timings_s") and not f.get("on_top_of"):
            return f["field"]["search_timings_s"]
    return None


def _audit_on() -> list | None:
    """With ``--audit-starts``: the fit's start audit list (mew.diagnose.fit.START_AUDIT), if it has one."""
    if not AUDIT:
        return None
    from mew.diagnose import fit as F

    if not hasattr(F, "START_AUDIT"):
        return None
    if F.START_AUDIT is None:
        F.START_AUDIT = []
    return F.START_AUDIT


AUDIT = False
#: --round-log: every selection round's candidate tests and every multi-basin fit's basins per row
ROUND_LOG = False


def _sigmas(row: dict[str, Any]) -> dict[str, float]:
    """Standard errors of the final parameters: the accepted findings' first, then the recalibration's."""
    out: dict[str, float] = {}
    for f in [*row.get("findings", []), {"uncertainty": row.get("baseline_uncertainty", {})}]:
        for k, s in (f.get("uncertainty") or {}).items():
            if isinstance(s, (int, float)) and s and s > 0:
                out.setdefault(k, float(s))
    return out


def compare(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> dict[str, Any]:
    """Verdict differences and the largest |dp| / sigma of the final parameters (sigma: the findings'
    uncertainty of that parameter in ``a``; parameters without one are listed by relative change)."""
    ref = {(r["cell"], r["seed"]): r for r in a}
    diffs, worst, worst_rel, pairs = [], (0.0, ""), (0.0, ""), 0
    for r in b:
        q = ref.get((r["cell"], r["seed"]))
        if q is None:
            continue
        pairs += 1
        if r["physics"] != q["physics"] or r.get("unexplained") != q.get("unexplained"):
            diffs.append(f"{r['cell']} seed {r['seed']}: {r['physics']} {r.get('unexplained')} vs "
                         f"{q['physics']} {q.get('unexplained')}")
            continue
        sig = _sigmas(q)
        for k, v in (q.get("final_parameters") or {}).items():
            w = (r.get("final_parameters") or {}).get(k)
            if not isinstance(v, (int, float)) or not isinstance(w, (int, float)):
                continue
            if k in sig:
                z = abs(w - v) / sig[k]
                if z > worst[0]:
                    worst = (z, f"{r['cell']} {k}: {v:.6g} -> {w:.6g} (sigma {sig[k]:.3g})")
            rel = abs(w - v) / max(abs(v), 1e-300)
            if rel > worst_rel[0] and math.isfinite(rel):
                worst_rel = (rel, f"{r['cell']} {k}: {v:.6g} -> {w:.6g}")
    return {"pairs": pairs, "verdict_differences": diffs, "max_dp_over_sigma": worst, "max_rel_change": worst_rel}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", nargs="*", default=["all"])
    ap.add_argument("--level", default="concealed", help="level of --cells all (default concealed)")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--compare", type=Path, nargs=2, default=None, help="before.json after.json: compare rows")
    ap.add_argument("--audit-starts", action="store_true",
                    help="record what the separable start choice would pick against the full one (full used)")
    ap.add_argument("--separable-starts", action="store_true", help="choose grouped starts separably (fit.py)")
    ap.add_argument("--full-starts", action="store_true", help="evaluate every grouped start (the choice before)")
    ap.add_argument("--unranked-starts", action="store_true",
                    help="slack_hinges starts all evaluated exactly, not ranked by a coarse marching first (fit.py)")
    ap.add_argument("--no-level-screen", action="store_true",
                    help="fit the free-run slack candidate on every recording (the code before the level screen)")
    ap.add_argument("--field-screen", type=float, default=None,
                    help="the field screen's threshold (mew.diagnose.field_screen.SCREEN_Q; 0: off, the numbers "
                         "still logged)")
    ap.add_argument("--round-log", action="store_true",
                    help="keep every selection round's candidate tests and the multi-basin fits' basins per row")
    ap.add_argument("--no-round-screen", action="store_true",
                    help="fit every round-1 candidate (score_screen.ROUND1_SHARE = 0; with --round-log the "
                         "nested candidates' linearised tests are still logged)")
    ap.add_argument("--full-prefit", action="store_true",
                    help="the modal prefit runs its 30 evaluations, not stopped once close (fit.PREFIT_CLOSE = 0)")
    ap.add_argument("--slack-tangent", action="store_true",
                    help="the slack run's Jacobian from one frozen-set marching (mew.diagnose.slack_jacobian."
                         "SLACK_TANGENT; default off: 2-point differences of the full marching)")
    args = ap.parse_args(argv)
    if args.slack_tangent:
        from mew.diagnose import slack_jacobian as SJ

        SJ.SLACK_TANGENT = True
    if args.full_prefit:
        from mew.diagnose import fit as F

        F.PREFIT_CLOSE = 0.0
    if args.field_screen is not None:
        from mew.diagnose import field_screen as FSC

        FSC.SCREEN_Q = args.field_screen
    if args.no_round_screen:
        from mew.diagnose import score_screen as SS

        SS.ROUND1_SHARE = 0.0
    global AUDIT, ROUND_LOG
    AUDIT = args.audit_starts
    ROUND_LOG = args.round_log
    if ROUND_LOG:
        from mew.diagnose import engine as EN

        EN.ROUND_LOG = []
    if args.unranked_starts:
        from mew.diagnose import fit as F

        F.RANKED_STARTS = False
    if args.no_level_screen:
        from mew.diagnose import level_screen as LS

        LS.SCREEN_REL = float("-inf")
    if args.separable_starts or args.full_starts:
        from mew.diagnose import fit as F

        F.SEPARABLE_STARTS = bool(args.separable_starts)
    if args.compare:
        a, b = (json.loads(p.read_text())["rows"] for p in args.compare)
        res = compare(a, b)
        print(json.dumps(res, indent=1))
        ca = {(r["cell"], r["seed"]): r["cpu_s"] for r in a}
        both = [(ca[(r["cell"], r["seed"])], r["cpu_s"], r["cell"]) for r in b if (r["cell"], r["seed"]) in ca]
        for x, y, c in both:
            print(f"| {c} | {x:.1f} | {y:.1f} | {x / y:.2f} |")
        if both:
            print(f"mean CPU s per recording: {sum(x for x, _, _ in both) / len(both):.2f} -> "
                  f"{sum(y for _, y, _ in both) / len(both):.2f} over {len(both)} recordings")
        return 1 if res["verdict_differences"] else 0
    cells = all_cells(args.level) if args.cells == ["all"] else args.cells
    rows = []
    for cell in cells:
        rows.append(run_cell(cell, args.seed))
        r = rows[-1]
        print(f"{cell} seed {args.seed}: {r['cpu_s']:.1f} s CPU, {r['physics']}"
              + (" unexplained" if r.get("unexplained") else "") + (f" {r['error']}" if "error" in r else ""),
              flush=True)
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps({"schema": "mew.benchmark.diagnose_rows/1", "rows": rows}, indent=1,
                                           default=float) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
