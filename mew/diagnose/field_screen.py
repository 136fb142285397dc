"""The field screen: is the field search's refinement worth running where the library's term is adequate?

Step 5b of the engine lets the best spatial field F on the recalibrated baseline compete with the
library's accepted terms T. When T's model is adequate (held-out chi2 within the noise), F replaces T
only if F holds out better: chi2_h(F) < chi2_h(T) (the engine's :func:`_field_competition`). F is the
grid's best starts refined by nonlinear fits with 2-point Jacobians (:mod:`mew.diagnose.fields`:
stage A over the field's 2-3 parameters, stage B with the baseline's k_r, k_v, EI, c_r, c_v), about
2/3 of the search's cost. Before those fits this module predicts what they can reach, from the grid
the search has computed anyway:

* whitened held-out residual r0 of the baseline and, at each start the fits would refine (the best grid
  minimum of every kind and the best alias, :meth:`mew.diagnose.fields.FieldGrid.chosen`), r1 at the
  grid's trial depth; the start's Gauss-Newton prediction of the held-out residual at the depth the
  FIT blocks profiled (the grid's d: the fit would choose it from the fit blocks, not the held-out
  ones) is r0 + (r1 - r0) d / d_trial, so its held-out chi2 is |r0 + g d|^2 (as the round-1 screen
  predicts a nested term's held-out chi2, :mod:`mew.diagnose.score_screen`);
* the same with the baseline's :data:`mew.diagnose.fields.REFIT` parameters (k_r, k_v, EI, c_r, c_v:
  stage B's freedom) in the step: the Gauss-Newton step of [J_b, g] on the fit blocks (J_b analytic,
  :func:`mew.diagnose.fit.residual_jacobian`, once per recording), the held-out residual predicted
  with the held-out [J_b, g] (:func:`linearised_heldout_refit`);
* the linearised field drop L = chi2_h(baseline) - min over the starts of that prediction, against
  T's measured drop D = chi2_h(baseline) - chi2_h(T): ``q_refit = L / D`` (``q`` the same with the
  depth alone, reported beside it).

F can win only if its refined drop exceeds D, i.e. only if the refinement gains more than
1 / q_refit over the linearisation. The fits do gain over it (the centre and width move, the depth
leaves the linear regime), so the screen skips the refinement only when ``q_refit`` is below
:data:`SCREEN_Q`, set from the gain a / q_refit (a = the refined field's drop / D) measured on both
generators (docs/DECISIONS.md, the field screen): at most 2.5 on the FE generator, 1.17 on the
harmonic one, so a field at the threshold 0.3 would need a gain of 3.3. With the depth alone the
gain reached 4.7 (an FE hub mass: the field and the baseline's stiffnesses trade off), which is why
the decision is on ``q_refit``. It is never applied when the model is unexplained (there a field on
top of T may be needed, and the search is the only way to name a defect no term names), nor when T's
held-out drop is not positive.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from mew.diagnose.fields import WIDTHS, FieldGrid, _spec_with
from mew.diagnose.fit import _one_blas_thread, residuals
from mew.errors import MewInputError, MewPhysicsError

#: the refinement is skipped when the grid's linearised held-out drop (q_refit: the baseline's REFIT
#: parameters in the step) is below SCREEN_Q x the accepted terms' held-out drop (both from the
#: recalibrated baseline); 0 turns the screen off (the numbers are still computed and reported).
#: Calibrated in docs/DECISIONS.md (the field screen): the refinement's gain over q_refit measured <= 2.5
#: on both generators, so a field at 0.3 would need 3.3 to beat the terms
SCREEN_Q = 0.3


@dataclass
class FieldScreen:
    """The screen's numbers (held-out chi2 of the whitened residuals): the baseline's, the accepted
    terms', the grid's best linearised prediction (its kind and centre [deg]), q = linearised field
    drop / the terms' drop, the threshold, and the decision with its reason."""

    base_heldout: float
    terms_heldout: float
    linearised_heldout: float
    linearised_kind: str | None
    linearised_center_deg: float | None
    q: float
    threshold: float
    screened: bool
    why: str
    #: filled after a search that ran: the best refined field's held-out chi2 and kind (the evidence the
    #: threshold is set from)
    field_heldout: float | None = None
    field_kind: str | None = None
    #: the same prediction with the baseline's :data:`mew.diagnose.fields.REFIT` parameters in the
    #: Gauss-Newton step (stage B's freedom, :func:`linearised_heldout_refit`), its kind and q
    refit_heldout: float | None = None
    refit_kind: str | None = None
    q_refit: float | None = None

    def to_dict(self) -> dict:
        """The screen as data (the verdict's ``field_competition.screen``)."""
        return {k: (round(v, 6) if isinstance(v, float) and math.isfinite(v) else v) for k, v in asdict(self).items()}


def _heldout_resid(spec, obs) -> np.ndarray | None:
    try:
        r, _, _ = residuals(spec, obs, "heldout")
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError, ValueError):
        return None
    return r


def linearised_heldout(spec, obs, grid: FieldGrid) -> tuple[float, list[tuple[float, str, float]]]:
    """(held-out chi2 of ``spec``, [(predicted held-out chi2, kind, centre [deg])] per start the search
    would refine), the prediction one Gauss-Newton step in the depth from ``spec`` at the depth the
    grid profiled on the fit blocks (module docstring). A start whose trial model cannot be evaluated
    predicts no drop."""
    angles = obs.sensor_angles
    with _one_blas_thread():
        r0 = _heldout_resid(spec, obs)
        if r0 is None:
            return float("nan"), []
        chi0 = float(r0 @ r0)
        out = []
        for _chi, kind, centre, depth in grid.chosen():
            trial = {kind.center: float(centre), kind.depth: kind.trial}
            if kind.width is not None:
                trial[kind.width] = WIDTHS[kind.name][0]
            r1 = _heldout_resid(_spec_with(spec, kind, trial, angles), obs)
            if r1 is None or r1.shape != r0.shape:
                out.append((chi0, kind.name, float(centre)))
                continue
            r = r0 + (r1 - r0) * (depth / kind.trial)
            out.append((float(r @ r), kind.name, float(centre)))
    return chi0, sorted(out)


def linearised_heldout_refit(spec, obs, grid: FieldGrid) -> tuple[float, list[tuple[float, str, float]]]:
    """As :func:`linearised_heldout`, with the baseline's :data:`mew.diagnose.fields.REFIT` parameters
    in the step: at each start the Gauss-Newton step of [J_b, g] on the FIT blocks (J_b the baseline
    parameters' Jacobian at ``spec``, :func:`mew.diagnose.fit.residual_jacobian`; g the field's depth
    column from the trial depth), the held-out residual predicted with the held-out [J_b, g] at that
    step (the round-1 screen's prediction, :mod:`mew.diagnose.score_screen`). A depth step below the
    kind's lower bound keeps the depth at the start's (no field)."""
    from mew.diagnose.fields import REFIT, _resid
    from mew.diagnose.fit import residual_jacobian
    from mew.diagnose.hypotheses import baseline_free

    angles = obs.sensor_angles
    free = [p for p in baseline_free(spec) if p.name in REFIT]
    try:
        r0f, Jf = residual_jacobian(spec, free, obs, "fit")
        r0h, Jh = residual_jacobian(spec, free, obs, "heldout")
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError, ValueError):
        return float("nan"), []
    if not (np.all(np.isfinite(Jf)) and np.all(np.isfinite(Jh))):
        return float("nan"), []
    chi0 = float(r0h @ r0h)
    out = []
    with _one_blas_thread():
        for _chi, kind, centre, _depth in grid.chosen():
            trial = {kind.center: float(centre), kind.depth: kind.trial}
            if kind.width is not None:
                trial[kind.width] = WIDTHS[kind.name][0]
            s1 = _spec_with(spec, kind, trial, angles)
            r1f, r1h = _resid(s1, obs), _heldout_resid(s1, obs)
            if r1f is None or r1h is None or r1f.shape != r0f.shape or r1h.shape != r0h.shape:
                out.append((chi0, kind.name, float(centre)))
                continue
            Af = np.column_stack([Jf, (r1f - r0f) / kind.trial])
            Ah = np.column_stack([Jh, (r1h - r0h) / kind.trial])
            d = np.linalg.lstsq(Af, -r0f, rcond=None)[0]
            lo, hi = kind.depth_bounds
            if not lo <= d[-1] <= hi:  # the depth on its bound, the baseline's step re-solved with it
                dd = float(np.clip(d[-1], max(lo, 0.0), hi))
                d = np.append(np.linalg.lstsq(Jf, -(r0f + Af[:, -1] * dd), rcond=None)[0], dd)
            r = r0h + Ah @ d
            out.append((float(r @ r), kind.name, float(centre)))
    return chi0, sorted(out)


def field_screen(spec, obs, grid: FieldGrid, terms_heldout: float, terms: str,
                 threshold: float | None = None) -> FieldScreen:
    """The screen of the field refinement on the baseline ``spec`` (the grid ``grid`` computed on it)
    against the accepted terms ``terms`` whose model holds out at ``terms_heldout`` (held-out chi2;
    the caller applies it only where that model is adequate). Decided on ``q_refit`` (the prediction
    with the baseline's parameters in the step, :func:`linearised_heldout_refit`); ``q`` (the depth
    alone, :func:`linearised_heldout`) is reported beside it. ``threshold``: :data:`SCREEN_Q` by
    default. Not screened when either prediction cannot be had."""
    thr = SCREEN_Q if threshold is None else float(threshold)
    chi0, preds = linearised_heldout(spec, obs, grid)
    lin, kind, centre = preds[0] if preds else (chi0, None, None)
    drop_t = chi0 - float(terms_heldout)
    ok = math.isfinite(chi0) and math.isfinite(drop_t) and drop_t > 0
    q = (chi0 - lin) / drop_t if ok else float("nan")
    chi0b, preds_b = linearised_heldout_refit(spec, obs, grid) if ok else (float("nan"), [])
    lin_b, kind_b = (preds_b[0][0], preds_b[0][1]) if preds_b else (float("nan"), None)
    q_b = (chi0b - lin_b) / drop_t if ok and preds_b else float("nan")
    # no start at all (no grid minimum below the baseline): no field to refine, q_b = 0
    if ok and not grid.chosen():
        q_b = 0.0
    screened = bool(ok and thr > 0 and math.isfinite(q_b) and q_b < thr)
    if not ok:
        why = "not screened: the terms' held-out drop from the baseline is not positive or not defined"
    elif screened:
        why = (f"screened: the grid's best linearised field ({kind_b or 'none'}, the baseline's stiffnesses and "
               f"damping refitted with it) drops the held-out chi2 by {max(chi0b - lin_b, 0.0) if preds_b else 0.0:.0f}, "
               f"{q_b:.2g} of {terms}'s {drop_t:.0f} (below {thr:g}): no field is expected to hold out better "
               f"than {terms}, the fields were not refined")
    else:
        why = f"searched: q = {q_b:.2g}" + (f" (threshold {thr:g})" if thr > 0 else " (screen off)")
    return FieldScreen(chi0, float(terms_heldout), lin, kind, centre, q, thr, screened, why,
                       refit_heldout=lin_b if preds_b else None, refit_kind=kind_b,
                       q_refit=q_b if math.isfinite(q_b) else None)


__all__ = ["SCREEN_Q", "FieldScreen", "field_screen", "linearised_heldout"]
