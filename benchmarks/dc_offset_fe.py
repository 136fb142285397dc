"""The ``dc_offset`` check on clean FE-generator recordings: the white + flicker standard error
(mew.diagnose.quality.offset_se) against the AR(1) one used before.

Clean nulls of :func:`mew.diagnose.fe_synth.make_fe_recording` (milder: 1 % half-pink noise, 8 sensors,
1 s, 3 hits, 2 runs: 54 per-hit tests each, force included) go through the screen; printed per
recording: the screen's ``dc_offset`` findings and how many of its per-hit tests the former AR(1) rule
(|mean| > z sigma / sqrt(m_eff)) would have failed. Usage: ``python benchmarks/dc_offset_fe.py
[--first-seed 100] [--seeds 50]``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main(argv: list[str] | None = None) -> int:
    from mew.diagnose import quality as Q
    from mew.diagnose.engine import screen_recording
    from mew.diagnose.fe_synth import make_fe_recording
    from mew.io import load_run, read_recording

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--seeds", type=int, default=50)
    a = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    old_total = new_total = tests = 0
    tmp = Path(tempfile.mkdtemp(prefix="mewdc_"))
    try:
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            d = tmp / f"r{seed}"
            make_fe_recording(d, None, "milder", seed, duration=1.0, hits=3, n_sensors=8)
            t0 = time.perf_counter()
            q = screen_recording(d).quality
            dt = time.perf_counter() - t0
            new = [f for f in q if f["check"] == "dc_offset"]
            rec = read_recording(d)
            old = 0
            for r in rec.runs:
                td = load_run(rec, r)
                for k in range(td.n_hits):
                    pre, _ = Q.pretrigger(np.asarray(td.force[k]))
                    for x in [td.force[k], *[v[k] for v in td.responses.values()]]:
                        seg = np.asarray(x[:pre])
                        tests += 1
                        old += bool(abs(seg.mean()) > Q.Z * seg.std() / np.sqrt(Q.m_eff(seg)))
            old_total += old
            new_total += len(new)
            print(f"seed {seed}: screen {dt:.1f} s, dc_offset findings {len(new)}, AR(1) rule failures {old}", flush=True)
            shutil.rmtree(d)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"{a.seeds} recordings, {tests} per-hit tests: dc_offset findings {new_total} (white + flicker), "
          f"{old_total} tests beyond z with the AR(1) standard error")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
