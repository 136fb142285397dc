"""The measured modes of benchmark recordings by both refinement Jacobians (mew.io.modal.refine_modes):
the analytic variable-projection one against scipy's 2-point differences (the rule before).

Each recording is made as ``benchmarks/diagnose_rows.py`` makes it (10 sensors, 2 runs, 3 hits, 1.5 s),
screened as the diagnosis screens it (``engine.screen_recording``), and every FRF run's modes are
extracted on the locate step's band (``locate._extract``: 2 Hz to the diagnosis band's top, LSCF order
40) with each rule. Prints per run the mode counts, the largest relative frequency difference, the
largest relative damping difference, the smallest MAC of paired shapes and the CPU seconds of each
rule; the criterion of the speed pass: the same modes, frequencies within 1e-4 relative, MAC > 0.999.
Usage: ``python benchmarks/extraction_equality.py --cells fe:crack:concealed ... --seed 1000 --out X.json``
(``--cache F.pkl``: keep / reuse the screened FRFs).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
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

import numpy as np  # noqa: E402


def screened_runs(cell: str, seed: int) -> list[tuple]:
    """(run id, full-band FrfData, f_hi [Hz]) of each FRF run of the benchmark recording ``cell``."""
    from benchmarks.diagnose_rows import make_cell_recording
    from mew.diagnose.engine import _band, _spec_from, read_recording_tolerant, screen_recording

    tmp = Path(tempfile.mkdtemp(prefix="mewextract_"))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec_dir = make_cell_recording(cell, seed, tmp / "rec")
            obs = screen_recording(rec_dir)
            band = _band(read_recording_tolerant(rec_dir), _spec_from(None), None)
        return [(o.run_id, o.full, float(band[1])) for o in obs.frf]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _mac(a: np.ndarray, b: np.ndarray) -> float:
    return float(abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real))


def compare_run(full, f_hi: float) -> dict:
    """Both rules on one run: counts, largest relative frequency / damping differences, smallest MAC, CPU s."""
    from mew.io.modal import extract_modes

    out: dict = {}
    modes = {}
    for jac in ("2-point", "analytic"):
        c0 = time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            modes[jac] = extract_modes(full, 2.0, min(f_hi, float(full.freq[-1])), max_order=40, jacobian=jac)
        out[f"cpu_s_{jac}"] = time.process_time() - c0
    a, b = modes["2-point"], modes["analytic"]
    out["n_modes"] = [len(a), len(b)]
    if len(a) == len(b) and a:
        out["max_rel_df"] = max(abs(x.f_hz - y.f_hz) / x.f_hz for x, y in zip(a, b))
        out["max_rel_dzeta"] = max(abs(x.zeta - y.zeta) / x.zeta for x, y in zip(a, b))
        out["min_mac"] = min(_mac(x.shape, y.shape) for x, y in zip(a, b))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", nargs="+", required=True)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--cache", type=Path, default=None)
    args = ap.parse_args(argv)
    cache = pickle.loads(args.cache.read_bytes()) if args.cache and args.cache.exists() else {}
    rows = []
    print("| recording | run | modes (2-point, analytic) | max rel df | max rel dzeta | min MAC | CPU s 2-point | "
          "CPU s analytic |")
    print("|---|---|---|---|---|---|---|---|")
    for cell in args.cells:
        key = f"{cell}@{args.seed}"
        if key not in cache:
            cache[key] = screened_runs(cell, args.seed)
            if args.cache:
                args.cache.write_bytes(pickle.dumps(cache))
        for run_id, full, f_hi in cache[key]:
            r = {"cell": cell, "seed": args.seed, "run": run_id, **compare_run(full, f_hi)}
            rows.append(r)
            print(f"| {cell} | {run_id} | {r['n_modes']} | {r.get('max_rel_df', float('nan')):.2e} | "
                  f"{r.get('max_rel_dzeta', float('nan')):.2e} | {r.get('min_mac', float('nan')):.8f} | "
                  f"{r['cpu_s_2-point']:.2f} | {r['cpu_s_analytic']:.2f} |", flush=True)
            if args.out:
                args.out.write_text(json.dumps({"schema": "mew.benchmark.extraction_equality/1", "rows": rows},
                                               indent=1) + "\n", encoding="utf-8")
    ok = all(r["n_modes"][0] == r["n_modes"][1] and r.get("max_rel_df", 0.0) <= 1e-4 and r.get("min_mac", 1.0) > 0.999
             for r in rows)
    print(f"same modes (df <= 1e-4 relative, MAC > 0.999) on all {len(rows)} runs: {ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
