"""The noise estimate of an FRF file (no hits, no coherence) held against the exact error of its H.

An analyser's FRF file (``benchmarks/dtypes.py --part frf``: H1 averaged over 3 hits, force window,
no exponential window) gives H only, so the diagnosis estimates the noise per line from H itself
(:func:`mew.diagnose.noise.roughness_variance`). Here each recording is made twice with the same
seed (both generators draw the same hits and normal variates whatever the noise level), as usual and
with ``noise=0, force_noise=0``; the H1 of the second is the exact FRF of the first's hits, so the
error e = H - H_clean of every line is known (the response noise's part from a third twin with
``force_noise=0``, the same variates). Per line and estimator: z = |e|^2 / (2 v) (v: the
estimated variance of each of Re and Im, times the few-dof inflation nu / (nu - 2) the diagnosis
divides the chi2 by); its mean over a class of lines is what the chi2/dof of a perfect model
whitened by v comes to there (1 when v is right). Classes: ``near`` (within 1.5
half-power widths of a peak of the clean H: where the diagnosis selects its lines), ``far`` (the
rest of 10-400 Hz) and ``all``. The truth's variance per line is also the running mean of |e|^2 / 2
over +-10 lines (``ratio``: median of v / that, per class).

The error has two parts: the response noise (independent from line to line: it is what a roughness
estimate can see) and the force channel's noise through the force window (a few samples long, so
smooth in frequency and common to every channel of a hit: the nuisance gain's business, not line
noise). ``--force-noise 0`` separates them.

Usage: ``python benchmarks/frf_noise.py [--seeds 3] [--noise 0.01,0.03] [--durations 1,2]
[--generators synth,fe] [--estimators old,new]``; prints a table, writes
benchmarks/results/frf_noise.json.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy.ndimage import uniform_filter1d  # noqa: E402
from scipy.signal import find_peaks, peak_widths  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
ROOT = Path(__file__).resolve().parents[1]
BAND = (10.0, 400.0)


def exported_frfs(generator: str, seed: int, duration: float, **kw) -> dict:
    """{run id: FrfData} of one recording as ``benchmarks/dtypes.py`` exports it (H1, force window)."""
    from mew.diagnose import fe_synth as FS
    from mew.diagnose import synth as S
    from mew.io import ImpactWindow, estimate_frf, load_run, read_recording

    tmp = Path(tempfile.mkdtemp(prefix="mewfn_"))
    try:
        mk = FS.make_fe_recording if generator == "fe" else S.make_recording
        path, _ = mk(tmp / "th", None, "milder", seed, duration=duration, hits=3, n_sensors=8, **kw)
        rec = read_recording(path.parent)
        return {r.id: estimate_frf(load_run(rec, r), ImpactWindow(), f_max=0.4 * 2048.0) for r in rec.runs}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def near_mask(freq: np.ndarray, H_clean: np.ndarray) -> np.ndarray:
    """Lines within 1.5 half-power widths of a peak of sum_c |H_clean|^2."""
    p = np.sum(np.abs(H_clean) ** 2, axis=0)
    pk, _ = find_peaks(np.log(p), prominence=0.5)
    w = peak_widths(p, pk, rel_height=0.5)[0]
    m = np.zeros(len(freq), dtype=bool)
    idx = np.arange(len(freq))
    for k, wk in zip(pk, w):
        m |= np.abs(idx - k) <= max(1.5 * wk, 2.0)
    return m


def estimators() -> dict:
    """{name: (estimator of the per-line variance from H, its degrees of freedom)}."""
    from mew.diagnose import noise as N

    return {"old": (lambda H: N.roughness_variance(H, 41), 2.0 * 41 / 3.0),
            "new": (lambda H: N.difference_variance(H), N.difference_dof())}


def one(generator: str, seed: int, duration: float, noise: float, force_noise: float, which: list[str]) -> list[dict]:
    """Rows per run, estimator and class of lines: the estimate from the FRF as exported (force noise
    included) against the exact response-noise error (module doc)."""
    warnings.simplefilter("ignore")
    noisy = exported_frfs(generator, seed, duration, noise=noise, force_noise=force_noise)
    resp = exported_frfs(generator, seed, duration, noise=noise, force_noise=0.0) if force_noise else noisy
    clean = exported_frfs(generator, seed, duration, noise=0.0, force_noise=0.0)
    from mew.diagnose.noise import expected_chi2_per_component

    est = estimators()
    rows = []
    for rid, d in noisy.items():
        c = clean[rid]
        inb = (d.freq >= BAND[0]) & (d.freq <= BAND[1])
        e2 = np.abs(resp[rid].H - c.H) ** 2 / 2.0
        e2_all = np.abs(d.H - c.H) ** 2 / 2.0
        truth = uniform_filter1d(e2, 21, axis=1, mode="nearest")
        near = near_mask(d.freq, c.H)
        for name in which:
            fn, nu = est[name]
            v = fn(d.H) * expected_chi2_per_component(nu)  # the diagnosis divides chi2 by nu / (nu - 2)
            for cls, m in (("near", near & inb), ("far", ~near & inb), ("all", inb)):
                rows.append({"generator": generator, "seed": seed, "duration": duration, "noise": noise,
                             "force_noise": force_noise, "run": rid, "estimator": name, "class": cls,
                             "lines": int(m.sum()) * d.H.shape[0], "z_mean": float(np.mean(e2[:, m] / v[:, m])),
                             "z_total": float(np.mean(e2_all[:, m] / v[:, m])),
                             "ratio_median": float(np.median(v[:, m] / truth[:, m]))})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=41000)
    ap.add_argument("--noise", default="0.01,0.03")
    ap.add_argument("--durations", default="1,2")
    ap.add_argument("--generators", default="synth,fe")
    ap.add_argument("--force-noise", type=float, default=0.002)
    ap.add_argument("--estimators", default="old,new")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "frf_noise.json")
    a = ap.parse_args(argv)
    which = [w for w in a.estimators.split(",") if w in estimators()]
    rows = []
    for g in a.generators.split(","):
        for dur in (float(x) for x in a.durations.split(",")):
            for nz in (float(x) for x in a.noise.split(",")):
                for s in range(a.first_seed, a.first_seed + a.seeds):
                    rows += one(g, s, dur, nz, a.force_noise, which)
    print("| generator | record [s] | noise | estimator | class | lines | mean |e|^2/(2v) (runs' range) | "
          "with the force noise's error | median v / truth |")
    print("|---|---|---|---|---|---|---|---|---|")
    key = lambda r: (r["generator"], r["duration"], r["noise"], r["estimator"], r["class"])  # noqa: E731
    for k in sorted({key(r) for r in rows}, key=lambda t: (t[0], t[1], t[2], t[3], ("near", "far", "all").index(t[4]))):
        sel = [r for r in rows if key(r) == k]
        z = np.array([r["z_mean"] for r in sel])
        zt = np.array([r["z_total"] for r in sel])
        w = np.array([r["lines"] for r in sel], dtype=float)
        print(f"| {k[0]} | {k[1]:g} | {k[2]:g} | {k[3]} | {k[4]} | {int(w.sum())} | {np.sum(z * w) / w.sum():.3f} "
              f"({z.min():.2f}-{z.max():.2f}) | {np.sum(zt * w) / w.sum():.3f} | {np.median([r['ratio_median'] for r in sel]):.2f} |", flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"args": {k: str(v) for k, v in vars(a).items()}, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
