"""The slack candidate's ranked start choice against the full search (docs/DECISIONS.md 84).

For each recording the diagnosis runs up to its first ranked start choice (``fit._ranked_choice``:
the slack_hinges fit of round 1), where every group head is also evaluated exactly
(``fit.RANK_AUDIT``), and stops there. Printed per recording: whether the ranked choice is the full
search's start (then the fit, its T0 and the verdict are the same), whether the full search's 2 best
heads are among the 3 best coarse ones, the coarse / exact misfit range over the heads, and the CPU
seconds of the coarse evaluations, of the ranked path's exact ones and of all exact ones.

    python benchmarks/slack_starts.py slackfe:150:2 slackfe:250:0 synth:concealed:1000 fe:concealed:1000

``slackfe:T0:SEED``: ``benchmarks/slack_fe.py``'s FE recording (18 hinges, milder, f_max 250 Hz);
``synth:LEVEL:SEED`` / ``fe:LEVEL:SEED``: the benchmark's slack_hinges cell (10 sensors, 1.5 s, 3 hits).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "benchmarks"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import numpy as np  # noqa: E402

from mew.diagnose import fit as FT  # noqa: E402


class _Stop(BaseException):
    """Ends the diagnosis after the audited choice (not an Exception: the engine catches those)."""


def audit(case: str) -> dict:
    """One recording's audited first ranked choice (module doc)."""
    kind, a, seed = case.split(":")
    orig, info = FT._ranked_choice, {}

    def ranked(cands, fun, coarse, group):
        tc, calls = [0.0], []

        def c2(x):
            t = time.process_time()
            v = coarse(x)
            tc[0] += time.process_time() - t
            return v

        def f2(x):
            t = time.process_time()
            v = fun(x)
            calls.append(time.process_time() - t)
            return v

        FT.RANK_AUDIT = []
        orig(cands, f2, c2, group)
        info.update(FT.RANK_AUDIT[0], coarse_cpu=tc[0], exact_cpu=sum(calls),
                    ranked_exact_cpu=sum(calls[:FT.RANKED_KEEP + 2 * 4]))
        FT.RANK_AUDIT = None
        raise _Stop

    FT._ranked_choice = ranked
    tmp = Path(tempfile.mkdtemp(prefix="mewstarts_"))
    c0 = time.process_time()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kw = {}
            if kind == "slackfe":
                import slack_fe as B

                path, _ = B.fe_recording(tmp / "rec", int(seed), float(a), level="milder", hit_spread=0.2, hinges=18)
                kw = {"f_max": 250.0}
            elif kind == "fe":
                from mew.diagnose import fe_synth as FS

                path, _ = FS.make_fe_recording(tmp / "rec", "slack_hinges", a, int(seed), duration=1.5, hits=3)
            else:
                from mew.diagnose import synth as S

                path, _ = S.make_recording(tmp / "rec", "slack_hinges", a, int(seed), duration=1.5, hits=3)
            from mew.diagnose.engine import diagnose

            try:
                diagnose(path.parent, plots=False, **kw)
                info["note"] = "no ranked choice reached"
            except _Stop:
                pass
    finally:
        FT._ranked_choice = orig
    info.update(case=case, cpu=time.process_time() - c0)
    if "exact" in info:
        e, c = np.array(info["exact"]), np.array(info["coarse"])
        best2 = {info["heads"][i] for i in np.argsort(e)[:2]}
        info.update(same=info["full"] == info["ranked"], top2_in_coarse3=best2 <= {info["heads"][i] for i in np.argsort(c)[:3]},
                    coarse_over_exact=[float(np.min(c / e)), float(np.max(c / e))])
    return info


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = []
    print("| recording | ranked = full | full's 2 best in coarse 3 | coarse / exact | CPU coarse | ranked exact | all exact |")
    print("|---|---|---|---|---|---|---|")
    for case in args.cases:
        r = audit(case)
        rows.append(r)
        if "exact" in r:
            print(f"| {case} | {r['same']} | {r['top2_in_coarse3']} | {r['coarse_over_exact'][0]:.2f}-"
                  f"{r['coarse_over_exact'][1]:.2f} | {r['coarse_cpu']:.1f} | {r['ranked_exact_cpu']:.1f} | "
                  f"{r['exact_cpu']:.1f} |", flush=True)
        if args.out:
            args.out.write_text(json.dumps({"rows": rows}, indent=1, default=float) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
