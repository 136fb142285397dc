"""The level screen's statistic on benchmark recordings: synthesis and loading only, no fit.

For each generator (synth: mew.diagnose.synth, FE: mew.diagnose.fe_synth), effect (none and every
effect of the benchmark, or ``--effects``), level (concealed, milder) and seed, the recording exactly as
``benchmarks/diagnose.py`` makes it (10 sensors, 2 runs, 3 hits, 1.5 s), loaded as the engine loads it
(line selection around the baseline's and the measured peaks, noise model, level noise), and the level
screen's pairs (mew.diagnose.level_screen): the whitened difference ratio D / E0, the bounds on the
held-out and BIC drops a level-dependent term can bring, and whether the slack candidate is screened.
``--slack-fe``: benchmarks/slack_fe.py's FE recordings (18 hinges, 8 sensors, 1 s, 2 hits, 200 / 1500 N,
milder) at ``--pretension`` values, to set beside what the slack candidate reached there
(benchmarks/results/slack_fe_midpoint.json). Rows (JSON lines) to ``--out``; a table to stdout.

    python benchmarks/level_screen.py --generators synth fe --levels concealed milder --seeds 2000 2001 --out X.jsonl
    python benchmarks/level_screen.py --slack-fe --pretension 150 250 300 --seeds 0 1 2 3 4 --out Y.jsonl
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
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def load_as_engine(path: Path):
    """The Observations the engine starts from (mew.diagnose.engine.diagnose, steps 1: the same load)."""
    from mew.diagnose import engine as EN
    from mew.diagnose.data import read_recording_tolerant

    rec = read_recording_tolerant(path)
    spec0 = EN._spec_from(None)
    return EN.observations_for_fit(rec, spec0, EN._band(rec, spec0, None))


def row_for(path: Path, **meta) -> dict:
    from mew.diagnose.level_screen import level_screen

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obs = load_as_engine(path)
    scr = level_screen(obs.frf)
    out = dict(meta)
    out["screen"] = None if scr is None else scr.to_dict()
    out["scatter_over_noise"] = [None if o.level_scatter is None else o.level_scatter.ratio for o in obs.frf]
    return out


def main(argv: list[str] | None = None) -> int:
    from mew.diagnose import fe_synth as FS
    from mew.diagnose import synth as S

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--generators", nargs="*", default=["synth", "fe"])
    ap.add_argument("--effects", nargs="*", default=None, help="default: none and every effect")
    ap.add_argument("--levels", nargs="*", default=["concealed", "milder"])
    ap.add_argument("--seeds", nargs="*", type=int, default=[2000])
    ap.add_argument("--slack-fe", action="store_true")
    ap.add_argument("--pretension", nargs="*", type=float, default=[150.0, 250.0, 300.0])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    jobs = []
    if args.slack_fe:
        jobs = [("slack_fe", p, "milder", s) for s in args.seeds for p in args.pretension]
    else:
        for s in args.seeds:
            for g in args.generators:
                effs = args.effects if args.effects is not None else [None, *(S.EFFECTS if g == "synth" else FS.FE_EFFECTS)]
                for lv in args.levels:
                    jobs += [(g, None if e in (None, "none") else e, lv, s) for e in effs]
    for g, e, lv, s in jobs:
        tmp = Path(tempfile.mkdtemp(prefix="mewlscr_"))
        c0 = time.process_time()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if g == "slack_fe":
                    from benchmarks.slack_fe import fe_recording

                    path, _ = fe_recording(tmp / "rec", s, float(e), level=lv)
                    meta = {"generator": "fe", "case": "slack_fe", "pretension": float(e), "level": lv, "seed": s}
                elif g == "fe":
                    path, _ = FS.make_fe_recording(tmp / "rec", e, lv, s, duration=1.5, hits=3)
                    meta = {"generator": g, "effect": e or "none", "level": lv, "seed": s}
                else:
                    path, _ = S.make_recording(tmp / "rec", e, lv, s, duration=1.5, hits=3)
                    meta = {"generator": g, "effect": e or "none", "level": lv, "seed": s}
            row = row_for(path.parent, **meta)
        except Exception as exc:  # noqa: BLE001 - a refused truth is recorded, not fatal
            row = {"generator": g, "effect": str(e), "level": lv, "seed": s, "error": f"{type(exc).__name__}: {exc}"}
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        row["cpu_s"] = round(time.process_time() - c0, 2)
        sc = row.get("screen")
        print(f"{row.get('generator')} {row.get('effect', row.get('pretension'))} {lv} {s}: "
              + ("error " + row["error"] if "error" in row else "no pair" if sc is None else
                 f"ratio {max(p['ratio'] for p in sc['pairs']):.4f} rel_bound {sc['value']:.4f} "
                 f"bic_bound {max(p['bic_drop_bound'] for p in sc['pairs']):.1f} c {sc['pairs'][0]['correlation_factor']} "
                 f"screened {sc['screened']}") + f" ({row['cpu_s']} s)", flush=True)
        if args.out:
            with open(args.out, "a", encoding="utf-8") as fh:
                fh.write(json.dumps(row, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
