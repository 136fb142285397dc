"""One-sensor FE roving-hammer nulls held against their own noise-free twin: where a low chi2 comes from.

``benchmarks/roving_noise.py`` found FE seed 1002 below its 99 % band (held-out chi2/dof 0.77, band
0.88-1.12). Here each recording is made twice with the same seed (``mew.diagnose.fe_synth`` draws
the same hits and the same normal variates whatever the noise level): as usual, and with
``noise=0, force_noise=0``. The second's H1 is the exact windowed FRF of the first's hits, so per run:

* ``raw``: mean over the selected lines of |H - H_clean|^2 / (2 sigma_ch^2), divided by the few-hits
  inflation nu / (nu - 2): 1 when the noise model (hit-to-hit scatter, the one-channel force-noise
  correction of :mod:`mew.io.frf`) is right about the error of the averaged FRF;
* ``profiled``: chi2 per degree of freedom of the same error after the nuisance terms
  (:mod:`mew.diagnose.nuisance`) are profiled out against H_clean, as the adequacy test sees it
  (1 when they take up no more than their parameter count);
* ``s_ch^2/s^2``: the share of the hit-to-hit scatter left as channel noise.

Variants: the generator's noise as it is; force noise off; response noise white instead of half
pink (the same variates). Usage: ``python benchmarks/roving_truth.py [--seeds 1000,1002]
[--variants as_is,no_force,white]``; writes benchmarks/results/roving_truth.json.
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

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
ROOT = Path(__file__).resolve().parents[1]


def _observations(seed: int, positions: int, level: str, **kw):
    from mew.diagnose import fe_synth as FS
    from mew.diagnose.data import load_observations, read_recording_tolerant
    from mew.diagnose.engine import _band, _spec_from, baseline_frf
    from mew.diagnose.evaluate import model_modes

    spec0 = _spec_from(None)
    tmp = Path(tempfile.mkdtemp(prefix="mewrt_"))
    try:  # the recording is scratch: read into memory, then removed
        path, _ = FS.make_fe_recording(tmp / "rec", None, level, seed, duration=1.5,
                                       hits=3, n_sensors=positions, test_kind="roving_hammer", **kw)
        rec = read_recording_tolerant(path.parent)
        band = _band(rec, spec0, None)
        peaks = lambda run: [(m.f_hz, max(m.zeta, 0.01) * m.f_hz)  # noqa: E731 - as the engine's line selection
                             for m in model_modes(spec0, run.condition, f_max=band[1] * 1.1) if m.kind != "hub"]
        return load_observations(rec, band, peaks, model_frf_for=baseline_frf(rec, spec0))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def one(seed: int, variant: str, positions: int = 6, level: str = "concealed") -> dict:
    warnings.simplefilter("ignore")
    from mew.diagnose import fe_synth as FS
    from mew.diagnose import nuisance

    cn0 = FS.coloured_noise
    if variant == "white":  # the same two draws per call, the second unused: the same variates as pink
        FS.coloured_noise = lambda rng, shape: (rng.standard_normal(shape), rng.standard_normal(shape))[0]
    try:
        noisy = _observations(seed, positions, level, **({"force_noise": 0.0} if variant == "no_force" else {}))
        clean = _observations(seed, positions, level, noise=0.0, force_noise=0.0)
    finally:
        FS.coloured_noise = cn0
    raw, prof, share = [], [], []
    for o in noisy.frf:
        c = next(x for x in clean.frf if x.run_id == o.run_id)
        Hc = c.full.H[:, np.searchsorted(c.full.freq, o.freq)]
        s_ch = nuisance.noise_sigma(o)
        raw.append(float(np.mean(np.abs(o.H - Hc) ** 2 / (2 * s_ch ** 2)) / o.noise.inflation))
        r, p, _g, _pr = nuisance.whitened_residual(o, Hc)
        prof.append(float(np.sum(np.abs(r) ** 2) / (2 * r.size - p)))
        share.append(float(np.mean(s_ch ** 2 / o.sigma ** 2)))
    return {"seed": seed, "variant": variant, "runs": len(raw), "raw": float(np.mean(raw)), "raw_range": [min(raw), max(raw)],
            "profiled": float(np.mean(prof)), "profiled_range": [min(prof), max(prof)], "s_ch2_over_s2": float(np.mean(share))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="1000,1002")
    ap.add_argument("--variants", default="as_is,no_force,white")
    ap.add_argument("--positions", type=int, default=6)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "roving_truth.json")
    a = ap.parse_args(argv)
    rows = []
    print("| seed | variant | raw error / noise model (runs' range) | profiled chi2/dof vs truth (range) | s_ch^2/s^2 |")
    print("|---|---|---|---|---|")
    for seed in (int(s) for s in a.seeds.split(",")):
        for v in a.variants.split(","):
            r = one(seed, v, a.positions)
            rows.append(r)
            print(f"| {seed} | {v} | {r['raw']:.3f} ({r['raw_range'][0]:.2f}-{r['raw_range'][1]:.2f}) | "
                  f"{r['profiled']:.3f} ({r['profiled_range'][0]:.2f}-{r['profiled_range'][1]:.2f}) | "
                  f"{r['s_ch2_over_s2']:.3f} |", flush=True)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps({"args": {k: str(v) for k, v in vars(a).items()}, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
