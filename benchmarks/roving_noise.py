"""One-sensor roving-hammer nulls: the held-out chi2/dof of the recalibrated baseline against its band.

Recordings: ``roving_hammer`` nulls of both generators (``mew.diagnose.synth.make_recording``,
``mew.diagnose.fe_synth.make_fe_recording``; one radial accelerometer at 0 deg, the hammer at
``--positions`` angles of the jittered layout, 2 levels, 3 hits of 1.5 s, the ``concealed`` level: 3 %
noise), diagnosed through the recalibrated baseline alone (``benchmarks/adequacy.py``'s fast route:
the engine's final model when it accepts nothing). Printed per recording: the held-out chi2/dof, its
99 % band and the noise source; with ``--compare-force-noise`` also with the one-channel force-noise
correction of :mod:`mew.io.frf` switched off (the state before it: the force channel's noise counted
in the hit-to-hit scatter AND taken up by the run's nuisance gain).

Usage: ``python benchmarks/roving_noise.py [--seeds 3] [--positions 6] [--compare-force-noise]``.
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

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
ROOT = Path(__file__).resolve().parents[1]


def one(generator: str, seed: int, positions: int, level: str, force_noise_correction: bool) -> dict:
    warnings.simplefilter("ignore")
    from benchmarks.adequacy import _fast
    from mew.diagnose import fe_synth as FS
    from mew.diagnose import synth as S
    from mew.io import frf as F

    F.ONE_CHANNEL_FORCE_NOISE = force_noise_correction  # before the fix: no module flag, same as False
    tmp = Path(tempfile.mkdtemp(prefix="mewrov_"))
    try:
        mk = FS.make_fe_recording if generator == "fe" else S.make_recording
        path, _ = mk(tmp / "rec", None, level, seed, duration=1.5, hits=3, n_sensors=positions,
                     test_kind="roving_hammer")
        t0 = time.perf_counter()
        r = _fast(path.parent)
        return {"generator": generator, "seed": seed, "correction": force_noise_correction,
                "chi2_per_dof": r["chi2_per_dof"], "band_hi": r["chi2_per_dof"] / r["ratio"],
                "band_lo": r.get("band_lo"), "s": time.perf_counter() - t0}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--positions", type=int, default=6)
    ap.add_argument("--level", default="concealed")
    ap.add_argument("--generators", default="synth,fe")
    ap.add_argument("--compare-force-noise", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "roving_noise.json")
    a = ap.parse_args(argv)
    rows = []
    for g in a.generators.split(","):
        for seed in range(a.first_seed, a.first_seed + a.seeds):
            for corr in ((True, False) if a.compare_force_noise else (True,)):
                r = one(g, seed, a.positions, a.level, corr)
                rows.append(r)
                print(f"{g:5s} seed {seed} correction {'on ' if corr else 'off'}: held-out chi2/dof "
                      f"{r['chi2_per_dof']:.3f}, band [{r['band_lo']:.3f}, {r['band_hi']:.3f}] ({r['s']:.0f} s)",
                      flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"args": {k: str(v) for k, v in vars(a).items()}, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
