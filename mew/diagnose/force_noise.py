"""How far the recorded force's own noise moves a tension-only prediction, and when that refuses more terms.

The ``slack_hinges`` term marches the RECORDED hammer force through the clip c_p = w_p min(0, T0 +
kappa_r x_p) (:mod:`mew.diagnose.slack`). A linear model's H1 prediction does not depend on the force
record at all (it divides out); the marched one does, and the clip is concave, so the transducer's noise
n on the pulse changes the clipped forces by an amount that grows with how far the wheel slackens:
where the slack points' lost impulse is many times the hit's own (the identified parameters' thin n = 1
margin, docs/DECISIONS.md 55 and 75, seed 1001 concealed of the synth benchmark: -66 N s against the hit's
1.5 N s) a 0.2 % force noise changed the held-out chi2/dof at the truth's own parameters from 1.12
(the noise-free force marched) to 70.7 (DECISIONS 91).

Measured here, per recording, at the fitted model: the force noise's standard deviation per hit from the
force record's pre-trigger (:func:`force_noise_sd`: what a real hammer's record has before its pulse),
then ``DRAWS`` re-marchings of the record plus an independent draw of that white noise
(:func:`marched_noise_spread`). The record's own noise is such a draw on the noise-free force, so to
first order the whitened held-out residual's change per draw has the expected size of what the record's
noise already put into the prediction: ``spread`` = mean over draws of |r_k - r_0|^2 / n, per degree of
freedom of the held-out data (r the whitened, nuisance-profiled residual, :func:`mew.diagnose.fit.residuals`).

The rule (:func:`near_runaway`): a model with the term that is ``unexplained`` (held-out chi2/dof above
its 99 % band's upper edge hi) and whose spread is at least the band's room above 1, hi - 1, is a
prediction the data cannot check: the force's noise alone would carry a correct model outside the band,
so the excess cannot be told from a missing term, and any further term fitted on top of it takes up the
noise's marched response (stop 20: seed 1002 concealed took `hysteretic_damping`, 1003 milder
`sensor_mass` and a ring field). Then the engine names the term, keeps ``unexplained``, runs no later
round and no field search, and says why (``verdict.near_runaway``). The adequacy rule and the
acceptance floors are not changed.

What it assumes and would fail on: the force noise is white and as large on the pulse as before it (a
charge amplifier's noise floor). A real hammer's force error that is proportional to the signal (a
calibration or tip-nonlinearity error, double hits) is not seen in the pre-trigger: the spread would be
understated and the rule would not fire. A record without a pre-trigger (< 16 samples before the pulse)
gives no estimate: nothing is refused (``spread`` None, stated).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from mew.errors import MewPhysicsError

#: re-marchings of the force record with an independent draw of its noise
DRAWS = 4
#: fewest pre-trigger samples for a force noise estimate (as mew.diagnose.level_noise.MIN_PRETRIGGER)
MIN_PRETRIGGER = 16
#: the draws' random seed (the check is deterministic: the same recording, the same numbers)
SEED = 20261215


def force_noise_sd(hits) -> np.ndarray | None:
    """Standard deviation [N] (hits,) of each hit's force-transducer noise: the force record before the
    pulse (its peak minus 3 pulse lengths and 8 samples, as the responses' pre-trigger noise of
    :func:`mew.diagnose.level_noise.pretrigger_variance`), mean removed. None when a pre-trigger is
    shorter than ``MIN_PRETRIGGER`` samples or silent (a noise-free force)."""
    from mew.io.frf import _pulse_duration

    force = np.atleast_2d(np.asarray(hits.force, dtype=float))
    out = np.empty(force.shape[0])
    for k in range(force.shape[0]):
        p = int(np.argmax(np.abs(force[k])))
        pre = p - 3 * _pulse_duration(force[k], p) - 8
        if pre < MIN_PRETRIGGER:
            return None
        out[k] = float(np.std(force[k, :pre]))
    if not np.all(np.isfinite(out)) or np.min(out) <= 0:
        return None
    return out


def clipped_impulse_shares(spec, obs) -> list[dict[str, Any]]:
    """Per time-history run and hit of ``obs`` on the slack-hinge model ``spec``: the impulse [N s] the
    slack clasp points do not carry (:func:`mew.diagnose.slack.clipped_forces`, radial) and its share of
    the hit's own impulse (the recorded force's sum / fs). A share far above 1 is the n = 1 margin's
    near-runaway (module doc). A run whose marching runs away gets share inf."""
    from mew.diagnose.evaluate import run_system
    from mew.diagnose.slack import clipped_forces

    out = []
    for o in obs.frf:
        if o.hits is None:
            continue
        system = run_system(spec, o.condition, sensor_frame=o.channels[0].frame if o.channels else "ring")
        hit_imp = np.abs(np.sum(o.hits.force, axis=1)) / o.hits.fs
        try:
            _, c_r, _, dt = clipped_forces(system, o.hits, o.exc_angle_deg, o.exc_direction)
            lost = np.abs(np.sum(c_r, axis=(1, 2)) * dt) if c_r.size else np.zeros(len(hit_imp))
        except MewPhysicsError:
            lost = np.full(len(hit_imp), np.inf)
        out.append({"run": o.run_id, "hit_impulse_ns": [float(v) for v in hit_imp],
                    "clipped_impulse_ns": [float(v) for v in lost],
                    "share": [float(v / h) if h > 0 else float("inf") for v, h in zip(lost, hit_imp)]})
    return out


def marched_noise_spread(spec, obs, part: str = "heldout", draws: int = DRAWS,
                         seed: int = SEED) -> dict[str, Any] | None:
    """The whitened change of the ``part`` residual of ``spec`` per degree of freedom when every
    time-history run's marched force record gets an independent draw of its own noise
    (:func:`force_noise_sd`; the measured FRFs and the H1 weights unchanged,
    :meth:`mew.diagnose.slack.HitForces.with_marched`): {"spread": mean over draws, "draws": each,
    "force_noise_sd_n": per run}. A draw whose marching runs away counts inf. None when no run has a
    force noise estimate."""
    from mew.diagnose.fit import residuals

    rng = np.random.default_rng(seed)
    sds = {o.run_id: force_noise_sd(o.hits) for o in obs.frf if o.hits is not None}
    if not any(v is not None for v in sds.values()):
        return None
    r0 = residuals(spec, obs, part)[0]
    n = max(len(r0), 1)
    vals = []
    for _ in range(draws):
        frf = []
        for o in obs.frf:
            sd = sds.get(o.run_id)
            if sd is not None:
                noisy = o.hits.force + rng.normal(0.0, 1.0, o.hits.force.shape) * sd[:, None]
                o = replace(o, hits=o.hits.with_marched(noisy))
            frf.append(o)
        try:
            rk = residuals(spec, replace(obs, frf=frf), part)[0]
            vals.append(float(np.sum((rk - r0) ** 2) / n))
        except MewPhysicsError:
            vals.append(float("inf"))
    return {"spread": float(np.mean(vals)), "draws": vals,
            "force_noise_sd_n": {k: None if v is None else [float(x) for x in v] for k, v in sds.items()}}


def near_runaway(spec, obs, adq: dict, draws: int = DRAWS) -> dict[str, Any]:
    """The check of the module doc on the model ``spec`` with the slack term, ``adq`` its held-out
    :func:`mew.diagnose.adequacy.adequacy` (``unexplained``, ``band``, ``chi2_per_dof``): a dict for
    ``verdict.near_runaway`` with the numbers and ``refused`` (True: no later rounds, no field search)."""
    hi = float(adq["band"][1])
    allowance = hi - 1.0
    shares = clipped_impulse_shares(spec, obs)
    top = max((s for r in shares for s in r["share"]), default=0.0)
    spread = marched_noise_spread(spec, obs, draws=draws) if adq["unexplained"] else None
    s = None if spread is None else spread["spread"]
    refused = bool(adq["unexplained"] and s is not None and s >= allowance)
    return {"refused": refused, "heldout_chi2_per_dof": float(adq["chi2_per_dof"]), "band_upper": hi,
            "allowance": allowance, "force_noise_chi2_per_dof": s,
            "force_noise_draws": None if spread is None else spread["draws"],
            "force_noise_sd_n": None if spread is None else spread["force_noise_sd_n"],
            "largest_clipped_impulse_share": float(top), "clipped_impulses": shares}


__all__ = ["DRAWS", "force_noise_sd", "clipped_impulse_shares", "marched_noise_spread", "near_runaway"]
