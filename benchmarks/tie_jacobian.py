"""The analytic Jacobian through the gain tie on benchmark-like 2-run recordings (mew.diagnose.jacobian).

Each recording is made as ``benchmarks/diagnose.py`` makes its rows (10 sensors, a soft and a hard run
of 3 hits at one point, 1.5 s: the two runs' gains are tied) and loaded on the diagnosis's band. Per
recording, for the baseline recalibration (``baseline_free``) and for the recording's own effect
hypothesis where it is matrix-based:

* the analytic Jacobian's largest column error against Richardson central differences (as
  tests/test_diagnose_jacobian.py, h = 2e-5) at x = 0.01, with the tie's covariance term and without
  it (``TIE_COVARIANCE`` False: the tied run's prior weight W held), so what leaving it out costs is
  measured on these cases;
* the fit by the analytic route and by scipy's 2-point rule (``ANALYTIC_JACOBIAN`` False), from the
  same start: the largest |p_analytic - p_2point| / sigma_p, the evaluations and the CPU seconds of
  each, and the Jacobian blocks the analytic fit took by each route.

Usage: ``python benchmarks/tie_jacobian.py [--cells synth:none:milder fe:none:milder synth:hub_mass:milder]
[--seed 1000]``; prints a table. CPU seconds are one process with one BLAS thread on a shared machine.
"""

from __future__ import annotations

import argparse
import os
import shutil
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

import numpy as np  # noqa: E402

from mew.diagnose import fe_synth as FS  # noqa: E402
from mew.diagnose import fit as F  # noqa: E402
from mew.diagnose import jacobian as JA  # noqa: E402
from mew.diagnose import nuisance as N  # noqa: E402
from mew.diagnose import synth as S  # noqa: E402
from mew.diagnose.data import load_observations, read_recording_tolerant  # noqa: E402
from mew.diagnose.engine import _band, _spec_from  # noqa: E402
from mew.diagnose.hypotheses import baseline_free  # noqa: E402

H = 2e-5
EXTRA = {"hub_mass": F.FreeParam("hub_mass", 0.1, 100.0, x0=5.0),
         "sensor_mass": F.FreeParam("sensor_mass", 1e-4, 1.0, x0=0.05),
         "hysteretic_damping": F.FreeParam("eta", 1e-4, 0.3, x0=0.02)}


def load(cell: str, seed: int):
    """The observations of one benchmark-like recording ``GEN:EFFECT:LEVEL``."""
    gen, eff, level = cell.split(":")
    effect = None if eff == "none" else eff
    tmp = Path(tempfile.mkdtemp(prefix="mewtiejac_"))
    try:  # the recording is scratch: read into memory, then removed
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if gen == "fe":
                path, _ = FS.make_fe_recording(tmp / "rec", effect, level, seed, duration=1.5, hits=3)
            else:
                path, _ = S.make_recording(tmp / "rec", effect, level, seed, duration=1.5, hits=3)
            rec = read_recording_tolerant(path.parent)
            return load_observations(rec, _band(rec, _spec_from(None), None)), effect
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def models(effect: str | None):
    """(label, spec, free) of the baseline and, where there is one here, the effect's hypothesis."""
    s0 = _spec_from(None)
    out = [("baseline", s0, baseline_free(s0))]
    if effect in EXTRA:
        p = EXTRA[effect]
        spec = s0.with_physics(add=(effect,))
        if effect == "hysteretic_damping":
            spec = replace(spec, params=replace(s0.params, eta=0.02))
        out.append((effect, spec, [*baseline_free(s0), p]))
    return out


def objective(spec, free, obs):
    """The fit's objective pieces, as :func:`mew.diagnose.fit.fit` builds them."""
    ref = {p.name: (F.get_value(spec, p.name) if p.x0 is None else p.x0) for p in free}
    lo = np.array([F._to_x(p, p.lo, ref[p.name]) for p in free])
    hi = np.array([F._to_x(p, p.hi, ref[p.name]) for p in free])

    def model(x):
        return F.with_values(spec, {p.name: F._from_x(p, xi, ref[p.name]) for p, xi in zip(free, x)},
                             obs.sensor_angles)

    memo, kept = {}, {}

    def evaluate(x):
        key = np.asarray(x, dtype=float).tobytes()
        if key not in memo:
            keep: dict = {}
            memo[key] = F.residuals(model(x), obs, "fit", keep=keep)
            kept[key] = keep
        return memo[key]

    def fun(x):
        return evaluate(x)[0].copy()

    return ref, lo, hi, model, evaluate, fun, kept


def column_errors(spec, free, obs) -> tuple[float, float, float]:
    """(max column error with the covariance term, without it, the reference's own h vs h/2 spread)."""
    out = []
    x = np.full(len(free), 0.01)
    for cov in (True, False):
        JA.TIE_COVARIANCE = cov
        ref, lo, hi, model, evaluate, fun, kept = objective(spec, free, obs)
        jac = F._jacobian_for(free, ref, lo, hi, model, evaluate, fun, obs, "fit", obs.sensor_angles, spec, x, kept)
        fun(x)
        Ja = jac(x)
        if cov:
            J1, J2 = (np.stack([(fun(x + h * e) - fun(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=1)
                      for h in (H, H / 2))
            R = (4 * J2 - J1) / 3
            norm = np.linalg.norm(R, axis=0)
            spread = float(np.max(np.linalg.norm(J1 - J2, axis=0) / norm))
        out.append(float(np.max(np.linalg.norm(Ja - R, axis=0) / norm)))
    JA.TIE_COVARIANCE = True
    return out[0], out[1], spread


def fits(spec, free, obs) -> dict:
    """The analytic and the 2-point fit from the same start: largest |dp| / sigma, nfev, CPU, blocks."""
    res = {}
    for analytic in (True, False):
        F.ANALYTIC_JACOBIAN = analytic
        JA.BLOCKS.clear()
        c0 = time.process_time()
        r = F.fit(spec, free, obs, part="fit", max_nfev=20)
        res[analytic] = (r, time.process_time() - c0, dict(JA.BLOCKS))
    F.ANALYTIC_JACOBIAN = True
    (ra, ca, blocks), (rf, cf, _b) = res[True], res[False]
    dp = max(abs(ra.values[p.name] - rf.values[p.name]) / max(rf.sigma[p.name], 1e-300) for p in free)
    return {"dp_sigma": dp, "nfev": (ra.nfev, rf.nfev), "cpu": (ca, cf), "blocks": blocks}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", nargs="+", default=["synth:none:milder", "fe:none:milder", "synth:hub_mass:milder"])
    ap.add_argument("--seed", type=int, default=1000)
    a = ap.parse_args(argv)
    print(f"{'recording':26s} {'model':20s} {'tied':>4s} {'col err':>9s} {'no cov':>9s} {'FD spread':>9s} "
          f"{'|dp|/sig':>9s} {'nfev a/fd':>9s} {'CPU a/fd [s]':>13s}  blocks (analytic fit)")
    for i, cell in enumerate(a.cells):
        obs, effect = load(cell, a.seed + i)
        tied = len(N.GainTie(obs.frf).group)
        for label, spec, free in models(effect):
            e_cov, e_nocov, spread = column_errors(spec, free, obs)
            f = fits(spec, free, obs)
            print(f"{cell:26s} {label:20s} {tied:4d} {e_cov:9.1e} {e_nocov:9.1e} {spread:9.1e} {f['dp_sigma']:9.1e} "
                  f"{f['nfev'][0]:4d}/{f['nfev'][1]:<4d} {f['cpu'][0]:6.1f}/{f['cpu'][1]:<6.1f}  {f['blocks']}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
