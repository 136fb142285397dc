"""The round-1 screen: a nested one-parameter candidate's linearised (Gauss-Newton) score from the baseline.

A nested term has an "off" value at which the model with it IS the recalibrated baseline (a loss factor,
a sensor mass or a pre-stress of 0; a hub of infinite mass). Linearised about the baseline fit
(whitened residual r on the fit part, its Jacobian J = [J_b, j] in the baseline's five parameters and
the term's, :func:`mew.diagnose.fit.residual_jacobian`), the candidate's fit is the Gauss-Newton step

    delta = argmin |r + J delta|^2     (the term's component on the side of its domain: >= 0 for a
                                        loss factor or a mass, <= 0 in ln m for a hub lighter than
                                        the bound; a step outside it is replaced by the baseline's own),

and its test numbers are predicted as the engine's :func:`mew.diagnose.engine._test` computes them from
a fit: the fit chi2 |r + J delta|^2 (-> the BIC drop, with the baseline's held-out correlation
factor), and the held-out chi2 |r_h + J_h delta|^2 (J_h the held-out Jacobian at the same point,
delta from the fit part). For a model linear in the term (its FRF change first order in it, the
baseline re-fitted with it), the prediction is exact; the nonlinear fit can do better only by
curvature (a larger step) or by another basin the linearisation does not see (a light hub far from
the fixed one). The engine does not fit a candidate whose prediction is below a share of a floor
(``ROUND1_SHARE``); the share was set from the ratio nonlinear / linearised measured on unscreened round
logs (docs/DECISIONS.md, the round-1 screen). Discrete and tension-only clasps have no nested off
state (the smeared foundation is not a clasp of some width) and are never screened here.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mew.diagnose.evaluate import with_values
from mew.diagnose.fit import FitResult, FreeParam, residual_jacobian
from mew.diagnose.hypotheses import HUB_MASS_BOUNDS, Hypothesis, baseline_free
from mew.errors import MewInputError, MewPhysicsError

#: nested one-parameter candidates: name -> (parameter, off value, side of the step in the fit's
#: coordinate: +1 only increasing, -1 only decreasing, 0 either). The hub's off state is its bound
#: HUB_MASS_BOUNDS[1] (1e5 kg: n = 1 within ~3 % of a bandwidth of the fixed hub's), its step towards
#: lighter hubs only.
NESTED: dict[str, tuple[str, float, int]] = {
    "hysteretic_damping": ("eta", 0.0, +1),
    "ring_loss": ("eta_ring", 0.0, +1),
    "hinge_loss": ("eta_hinge", 0.0, +1),
    "sensor_mass": ("sensor_mass", 0.0, +1),
    "pretension": ("sigma0", 0.0, 0),
    "hub_mass": ("hub_mass", HUB_MASS_BOUNDS[1], -1),
}

#: a nested candidate is not fitted in round 1 when its linearised held-out relative drop is below
#: ROUND1_SHARE x the data type's floor ``min_rel_drop`` or its linearised BIC drop below ROUND1_SHARE
#: x ``bic_min`` (acceptance needs both floors); 0 turns the screen off (the scores are still computed
#: when the engine keeps a round log)
ROUND1_SHARE = 0.2

#: nested terms whose linearised test is logged but never screens them: the hub mass. Its off state is
#: the 1e5 kg bound, where the response's derivative in the (log) mass is ~m_ring / m, so one
#: Gauss-Newton step from there predicts nearly nothing while a light hub moves n = 1 by bandwidths
#: (tests/test_diagnose_engine.py::test_hub_mass_found_in_free_runs: a 15 kg hub came back ``none``
#: with it screened; its three basins, DECISIONS 70, exist because its misfit is not one-step
#: quadratic). Found at the merge; the ratio evidence of the round logs had no strong hub effect.
NOT_SCREENED: frozenset[str] = frozenset({"hub_mass"})


def _term_param(hyp: Hypothesis) -> FreeParam | None:
    """The term's parameter as fitted from its off value: linear in the parameter (its scale the
    hypothesis's own start) where the off value is 0, the hypothesis's own (log) one at the hub's bound."""
    name, off, _side = NESTED[hyp.name]
    p = hyp.free[0]
    if p.is_log() and off > 0:
        return replace(p, x0=off)
    scale = p.scale if p.scale is not None else (abs(p.x0) if p.x0 else (p.hi - p.lo) / 10)
    return FreeParam(name, min(p.lo, off), p.hi, x0=off, log=False, scale=scale)


def nested(hyp: Hypothesis) -> bool:
    """Whether ``hyp`` is a nested one-parameter term this screen can score."""
    return hyp.name in NESTED and len(hyp.free) == 1 and hyp.free[0].name == NESTED[hyp.name][0]


def _step(r: np.ndarray, J: np.ndarray, side: int) -> np.ndarray:
    """The Gauss-Newton step argmin |r + J d| with the last component on ``side`` (0: free); a step
    that leaves it is replaced by the one with that component held at 0 (a convex problem in one
    bounded coordinate: its minimum is then on the bound)."""
    d = np.linalg.lstsq(J, -r, rcond=None)[0]
    if side and d[-1] * side < 0:
        d = np.zeros(J.shape[1])
        d[:-1] = np.linalg.lstsq(J[:, :-1], -r, rcond=None)[0]
    return d


def linearised_test(spec0, base: FitResult, base_held: dict, hyp: Hypothesis, obs) -> dict | None:
    """The linearised one-step test of nested ``hyp`` from the recalibrated baseline ``base`` (fitted
    from ``spec0``'s :func:`mew.diagnose.hypotheses.baseline_free`), held-out score ``base_held``
    (with its correlation factor ``c``). Returns {"heldout_chi2_drop", "relative_drop", "bic_drop",
    "fit_chi2_drop", "term_step"} (chi2 units; the term's step in the fit coordinate) or None when
    ``hyp`` is not nested or the model at the off value is refused by the physics."""
    if not nested(hyp) or not obs.frf:
        return None
    name, off, side = NESTED[hyp.name]
    s = hyp.apply(base.spec)
    if hyp.fixed:
        s = replace(s, params=replace(s.params, **dict(hyp.fixed)))
    s = with_values(s, {name: off}, obs.sensor_angles)
    free = [*baseline_free(spec0), _term_param(hyp)]
    try:
        r_f, J_f = residual_jacobian(s, free, obs, "fit")
        r_h, J_h = residual_jacobian(s, free, obs, "heldout")
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError, ValueError):
        return None
    if not (np.all(np.isfinite(J_f)) and np.all(np.isfinite(J_h))):
        return None
    d = _step(r_f, J_f, side)
    chi2_fit = float(np.sum((r_f + J_f @ d) ** 2))
    chi2_held = float(np.sum((r_h + J_h @ d) ** 2))
    c = max(float(base_held.get("c", 1.0)), 1.0)
    n_fit = max(len(r_f), 1)
    bic = n_fit * math.log(max(base.chi2, 1e-300) / max(chi2_fit, 1e-300)) / c - math.log(max(n_fit / c, 2.0))
    drop = base_held["chi2"] - chi2_held
    return {"heldout_chi2_drop": drop, "relative_drop": drop / max(base_held["chi2"], 1e-300),
            "bic_drop": bic, "fit_chi2_drop": base.chi2 - chi2_fit, "term_step": float(d[-1])}


def below_share(lin: dict | None, frf_rule, share: float | None = None) -> bool:
    """Whether the linearised test ``lin`` is below ``share`` (default ROUND1_SHARE) of a floor of
    ``frf_rule`` (:class:`mew.diagnose.calibration.FrfRule`): not fitted in round 1. None: never."""
    share = ROUND1_SHARE if share is None else share
    if not share or lin is None:
        return False
    return lin["relative_drop"] < share * frf_rule.min_rel_drop or lin["bic_drop"] < share * frf_rule.bic_min
