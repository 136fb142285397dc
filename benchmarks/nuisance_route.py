"""The nuisance MAP fit's two routes on benchmark recordings: the normal equations (mew.diagnose.nuisance
``ROUTE = "gram"``, what the diagnosis takes) against the column-scaled QR routes (``"qr"``, the route
before), run by run at the reference model and at stiffness moves of +-3 % (k_r up, EI down), on the fit
and held-out lines, the gain tie on: the largest relative difference of the profiled residual and of the
coefficients, rank mismatches, how often the Gram route handed a run to the QR route (its eigenvalue floor)
and the CPU ms per solve of each route (process time, one BLAS thread; the machine may be shared). Usage:
``python benchmarks/nuisance_route.py --cells synth:none:concealed fe:crack:concealed`` (seed 1000).
"""

from __future__ import annotations

import argparse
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
from diagnose_rows import make_cell_recording  # noqa: E402

from mew.diagnose import engine as EN  # noqa: E402
from mew.diagnose import evaluate as EV  # noqa: E402
from mew.diagnose import fit as F  # noqa: E402
from mew.diagnose import nuisance as NU  # noqa: E402


def compare_cell(cell: str, seed: int) -> dict:
    """Both routes on every run of one recording (module doc): the worst differences and the costs."""
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory(prefix="mewnr_") as tmp:
        rec = EN.read_recording_tolerant(make_cell_recording(cell, seed, Path(tmp) / "rec"))
        spec0 = EN._spec_from(None)
        obs = EN.observations_for_fit(rec, spec0, EN._band(rec, spec0, None))
    res, coef, mism, fallback, solves = 0.0, 0.0, 0, 0, 0
    cpu = {"qr": 0.0, "gram": 0.0}
    for scale in (0.97, 1.0, 1.03):
        sp = F.with_values(spec0, {"k_r": spec0.params.k_r * scale, "EI": spec0.params.EI / scale}, obs.sensor_angles)
        for part in ("fit", "heldout"):
            out: dict[str, list] = {}
            for route in ("qr", "gram"):
                NU.ROUTE = route
                tie = NU.GainTie(obs.frf)
                out[route] = []
                for o in obs.frf:
                    m = F._select(o, part)
                    Hm = EV.predict_frf(sp, o, o.freq[m])
                    c0 = time.process_time()
                    sol = NU._solve(o, Hm, m, tie)
                    cpu[route] += time.process_time() - c0
                    out[route].append((o, m, Hm, sol))
            NU.ROUTE = "gram"
            for (o, m, Hm, s1), (_o, _m, _H, s2) in zip(out["qr"], out["gram"]):
                solves += 1
                res = max(res, float(np.linalg.norm(s2[1] - s1[1]) / np.linalg.norm(s1[1])))
                coef = max(coef, float(np.max(np.abs(s2[2] - s1[2])) / np.max(np.abs(s1[2]))))
                mism += int(s1[4] != s2[4])
                sig = NU.noise_sigma(o)[:, m] * np.sqrt(o.noise.inflation)
                d = (o.H[:, m] - Hm) / sig
                prior = NU._prior_weights(d.shape[0], NU.channel_gain_prior(o))
                fallback += int(NU._solve_gram(o, o.freq[m], Hm, sig, d, prior) is None)
    return {"cell": cell, "solves": solves, "residual": res, "coefficients": coef, "rank_mismatches": mism,
            "fallbacks_untied": fallback, "ms_qr": 1e3 * cpu["qr"] / solves, "ms_gram": 1e3 * cpu["gram"] / solves}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", nargs="+", required=True)
    ap.add_argument("--seed", type=int, default=1000)
    args = ap.parse_args(argv)
    print("| recording | solves | max rel. residual diff | max rel. coefficient diff | rank mismatches | "
          "QR fallbacks (untied) | ms per solve QR / Gram |")
    print("|---|---|---|---|---|---|---|")
    for cell in args.cells:
        r = compare_cell(cell, args.seed)
        print(f"| {r['cell']} | {r['solves']} | {r['residual']:.1e} | {r['coefficients']:.1e} | {r['rank_mismatches']} | "
              f"{r['fallbacks_untied']} | {r['ms_qr']:.2f} / {r['ms_gram']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
