"""The synth slack-hinges recordings at their truth's own parameters: what the recorded force's noise,
marched through the tension-only clip, does to the held-out fit, against its estimate from the record.

For each recording (the benchmark's: 10 sensors, 2 runs, 3 hits, 1.5 s, seeds and levels given) the
truth's model (24 harmonics, its parameters) is scored on the held-out blocks (the diagnosis's own
adequacy, mew.diagnose.adequacy) twice: marching the force as recorded (with its 0.2 % transducer noise)
and marching the noise-free force the truth felt (rebuilt from the truth's hit list, as the generator
makes it; the H1 weights stay the record's). Their difference is what the record's noise put into the
prediction. Beside it, the estimate the diagnosis can make without the truth
(mew.diagnose.force_noise.marched_noise_spread: re-marchings with an independent draw of the noise the
pre-trigger shows) and the largest clipped-impulse share (the slack points' lost impulse over the hit's).
Usage: ``python benchmarks/slack_force_noise.py --seeds 1000 1001 --levels concealed milder --out X.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def one(level: str, seed: int, duration: float = 1.5) -> dict:
    from mew.diagnose import synth as S
    from mew.diagnose.adequacy import adequacy
    from mew.diagnose.data import read_recording_tolerant
    from mew.diagnose.engine import _band, _spec_from, observations_for_fit
    from mew.diagnose.evaluate import ModelSpec
    from mew.diagnose.force_noise import clipped_impulse_shares, marched_noise_spread
    from mew.params import WheelParams

    c0 = time.process_time()
    with warnings.catch_warnings(), tempfile.TemporaryDirectory(prefix="sdfn_") as tmp:  # its own directory, removed
        warnings.simplefilter("ignore")
        path, truth = S.make_recording(tmp, "slack_hinges", level, seed,
                                       duration=duration, hits=3)
        rec = read_recording_tolerant(path)
        spec0 = _spec_from(None)
        band = _band(rec, spec0, None)

        obs = observations_for_fit(rec, spec0, band)  # the observations the diagnosis fits
        spec = ModelSpec(WheelParams.from_dict(truth["params"]), tuple(truth["physics"]), spec0.options,
                         spec0.hub_dofs)
        rec_adq = adequacy(spec, obs, "heldout")
        clean = replace(obs, frf=[o if o.hits is None else replace(o, hits=o.hits.with_marched(
            S.noise_free_forces(truth, o.run_id, o.hits.fs, o.hits.force.shape[1], duration))) for o in obs.frf])
        clean_adq = adequacy(spec, clean, "heldout")
        spread = marched_noise_spread(spec, obs)
        shares = clipped_impulse_shares(spec, obs)
    return {"level": level, "seed": seed, "T0": truth["params"]["hinge_pretension"],
            "chi2_dof_record": rec_adq["chi2_per_dof"], "chi2_dof_noise_free_force": clean_adq["chi2_per_dof"],
            "band_upper": rec_adq["band"][1], "spread": None if spread is None else spread["spread"],
            "spread_draws": None if spread is None else spread["draws"],
            "largest_share": max(s for r in shares for s in r["share"]), "cpu_s": time.process_time() - c0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=list(range(1000, 1006)))
    ap.add_argument("--levels", nargs="*", default=["concealed", "milder"])
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    rows = []
    print("| level | seed | held-out chi2/dof, record marched | noise-free force marched | difference | "
          "estimated spread | band edge | largest clipped share | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for lv in a.levels:
        for sd in a.seeds:
            r = one(lv, sd)
            rows.append(r)
            d = r["chi2_dof_record"] - r["chi2_dof_noise_free_force"]
            print(f"| {lv} | {sd} | {r['chi2_dof_record']:.3f} | {r['chi2_dof_noise_free_force']:.3f} | {d:.3f} | "
                  f"{r['spread']:.3f} | {r['band_upper']:.3f} | {r['largest_share']:.2f} | {r['cpu_s']:.1f} |", flush=True)
            if a.out is not None:
                a.out.write_text(json.dumps({"rows": rows}, indent=1))


if __name__ == "__main__":
    main()
