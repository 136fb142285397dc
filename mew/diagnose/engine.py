"""The diagnosis: ``diagnose(recording, model=None, *, out_dir=None) -> dict`` (``mew.diagnosis/1``).

Steps (DESIGN.md section 8):

1. read the recording; units to SI (:mod:`mew.io.units`); the data-quality screen
   (:mod:`mew.diagnose.quality`: failed channels and hits excluded and named in ``quality``, the
   verdict's ``rests_on`` lists what is used); time histories -> H1 FRFs; FRFs and modal tables as given; noise model
   (:mod:`mew.diagnose.noise`); selected lines around the measured and model peaks, split into
   alternating 3 Hz blocks: even blocks are fitted, odd blocks are *held out* (modal tables: every
   other row). Frequency blocks rather than every other sensor: interleaved sensors alias harmonics.
2. recalibrate the baseline's own k_r, k_v, EI, c_r, c_v on the fit blocks (a parameter error is not
   missing physics);
3. locate the remaining whitened residual (:mod:`mew.diagnose.locate`);
4. every candidate of the library (:mod:`mew.diagnose.hypotheses`): add it, fit its parameters with
   the baseline's, score on the held-out blocks. A term is accepted when (a) the held-out chi^2 drop
   passes an F-test, F = (drop / k) / (c chi2_held / n_held) with k the extra parameter count (1 for a
   term without parameters), chi2_held / n_held the fuller model's own held-out dispersion and c its
   residuals' correlation factor (:func:`mew.diagnose.fit.correlation_factor`: neighbouring FRF lines
   are correlated, c ~ 3-5, so there are n_held / c independent points), at p < 1 % / (number of
   candidates) (Bonferroni), (b) BIC on the fit data with the same effective count,
   n ln(chi2_b / chi2_c) / c - k ln(n / c), drops by more than ``BIC_MIN`` = 40, and (c) the held-out
   chi2 drops by more than ``MIN_REL_DROP`` = 5 %. (b) and (c) are the model-form floor: with nothing
   missing the recalibrated baseline still leaves a structured misfit (truncation, noise-estimate
   error) that a small extra parameter reduces by 1-2 % at BIC drops up to ~25; missing physics at the
   benchmark's concealment levels brings 20 % and more at BIC drops in the hundreds. These floors are
   per data type (:data:`mew.diagnose.calibration.FRF_RULES`). Modal tables (~30 numbers can never
   pass a BIC floor set on 10^4 FRF lines) are instead judged by a parametric bootstrap under the
   null (:class:`mew.diagnose.calibration.TableNull`: the current model with the tables' assumed
   scatter, linearised refits): the held-out drop must beat the null's with p < 1 % / candidates, and
   then a small nonlinear bootstrap (19 replicate tables refitted as here: ``TableNull.nonlinear_check``).
   Greedy forward selection: the best accepted
   term is added and the remaining candidates are tried again on top of it (pairs, triples), except
   those whose test of that round was below ``SCREEN_SHARE`` of a floor when the model with the term is
   already adequate (``verdict.not_refitted``); and none on top of an accepted ``slack_hinges`` model that
   is unexplained while the recorded force's own noise, marched through its clip, moves it beyond the
   noise band (:mod:`mew.diagnose.force_noise`, ``verdict.near_runaway``: named, flagged, no field search);
5. adequacy (:mod:`mew.diagnose.adequacy`): chi2/dof of the best model on the held-out data,
   whitened by the channel noise, against its 99 % sampling band (times the data type's calibrated
   allowance, ``FRF_RULES``; modal tables: against the 99 % quantile of the final model's bootstrap
   null); outside it, ``unexplained: true`` with the located residual of the final model;

Every FRF residual (fits, scores, location, adequacy) has the run's nuisance terms profiled out
(:mod:`mew.diagnose.nuisance`: the measurement chain's common gain error and per-channel upper
residuals), which are not physics of the wheel.
6. report effects the recording cannot tell apart (held-out scores statistically equal; members of a
   split pair the sensor layout cannot see) and write diagnosis.json, report.md and plots.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import f as f_dist

from mew.diagnose.adequacy import adequacy
from mew.diagnose.calibration import (
    FRF_RULES,
    NL_REPLICATES,
    TableNull,
    data_type,
    table_blind_to_local_defects,
)
from mew.diagnose.channels import Channel
from mew.diagnose.data import (
    TABLE_SIGMA_F_REL,
    TABLE_SIGMA_ZETA_REL,
    Observations,
    load_observations,
    read_recording_tolerant,
)
from mew.diagnose.evaluate import (
    ModelSpec,
    _rows,
    model_modes,
    predict_modal,
    run_system,
    system_frf,
    with_values,
)
from mew.diagnose.fit import FitResult, fit, residuals, score
from mew.diagnose.force_noise import near_runaway
from mew.diagnose.hypotheses import Hypothesis, baseline_free, combine, library
from mew.diagnose.locate import locate
from mew.diagnose.noise import ERROR_MEASURE
from mew.errors import MewInputError, MewPhysicsError, MewWarning
from mew.io import Recording
from mew.model import ModelDescription, load_model, model_from_dict

SCHEMA = "mew.diagnosis/1"
ALPHA = 0.01
#: BIC drop (on the correlation-corrected count, see _test) a term must exceed
BIC_MIN = FRF_RULES["time_history"].bic_min
#: smallest held-out chi2 drop, as a share of the current model's held-out chi2, a term must bring
MIN_REL_DROP = FRF_RULES["time_history"].min_rel_drop
MAX_TERMS = 3
#: adequacy: the final model's held-out misfit is flagged above this quantile of its null
ADEQUACY_LEVEL = 0.99
#: a list: every selection round appends each candidate's test ({"round", "candidate", **test}) and
#: every multi-basin fit its basins' chi2 (benchmarks/diagnose_rows.py --round-log; None: nothing kept)
ROUND_LOG: list | None = None


def _spec_from(model) -> ModelSpec:
    if model is None:
        md = ModelDescription()
    elif isinstance(model, ModelDescription):
        md = model
    elif isinstance(model, dict):
        md = model_from_dict(model)
    else:
        md = load_model(model)
    p = md.params
    c_r, c_v = p.damping()
    p = replace(p, c_r=c_r, c_v=c_v)
    opts = {k: v for k, v in md.options.items() if k in ("harmonics", "hoop_tension")}
    return ModelSpec(p, tuple(md.physics), opts)


def _band(obs_rec: Recording, spec: ModelSpec, f_max: float | None) -> tuple[float, float]:
    return (5.0, float(f_max) if f_max else 250.0)


def _fmt(v: float) -> float:
    return float(f"{v:.6g}") if v == v and math.isfinite(v) else None  # type: ignore[return-value]


class _Candidate:
    def __init__(self, hyp: Hypothesis, res: FitResult, held: dict, free: list | None = None) -> None:
        self.hyp, self.res, self.held = hyp, res, held
        self.free = list(free or [])  # every parameter fitted (baseline's and the term's)
        self.boot: dict = {}  # the bootstrap test against the current null (calibration.TableNull)
        #: replicate Observations -> held-out chi2 of this candidate fitted there as it was fitted here
        #: (the nonlinear bootstrap of modal tables, calibration.TableNull.nonlinear_check), or None
        self.refit = None


def _test(base_held: dict, base_fit: FitResult, cand: _Candidate, n_cands: int, rule: dict | None = None,
          nonlinear: bool = False) -> dict:
    """The acceptance test of ``cand`` against the current model. Modal tables: the linearised
    bootstrap, then (``nonlinear``, or its result cached from an earlier call) the nonlinear one;
    a table candidate that passed the linearised test but was not checked nonlinearly (a candidate with
    a lower held-out chi2 was accepted first) says so in ``nonlinear_check``."""
    k = max(cand.hyp.k, 1)
    if not math.isfinite(cand.held["chi2"]):
        return {"heldout_chi2_drop": None, "F": None, "p_value": None, "bic_drop": None, "k": cand.hyp.k,
                "accepted": False, "failed": cand.res.message}
    drop = base_held["chi2"] - cand.held["chi2"]
    nh = max(cand.held["n"], 1)
    # correlated lines (exponential window, pooled noise, smooth misfit): n / c independent points,
    # c from the fuller model's own held-out residuals (fit.correlation_factor)
    c = max(float(cand.held.get("c", 1.0)), 1.0)
    nh_eff = max(nh / c, k + 1.0)
    disp = max(cand.held["chi2"] / nh, 1e-300)  # the fuller model's held-out dispersion
    F = (drop / k) / (c * disp)
    p = float(f_dist.sf(F, k, nh_eff)) if drop > 0 else 1.0
    # BIC on the fit data with the same effective count: n ln(chi2_b / chi2_c) / c - dk ln(n / c)
    n_fit = max(cand.res.n, 1)
    dk = cand.res.k - base_fit.k
    ratio = max(base_fit.chi2, 1e-300) / max(cand.res.chi2, 1e-300)
    bic_drop = n_fit * math.log(ratio) / c - dk * math.log(max(n_fit / c, 2.0))
    rel = drop / max(base_held["chi2"], 1e-300)
    rule = rule or {}
    null: TableNull | None = rule.get("null")
    if null is not None:
        # modal tables: the parametric bootstrap under the null replaces F-test and floors (calibration)
        key = id(null)
        if cand.boot.get("key") != key:
            cand.boot = {"key": key, **null.drop_pvalue(cand.res.spec, cand.free, drop)}
        pb = cand.boot["p_boot"]
        accept = drop > 0 and pb < ALPHA / max(n_cands, 1)
        checkable = accept and null.refit is not None and cand.refit is not None
        if checkable and nonlinear and "nonlinear" not in cand.boot:
            # passed the linearised test: the nonlinear bootstrap decides (calibration.NL_*)
            cand.boot["nonlinear"] = null.nonlinear_check(drop, cand.refit, lin=cand.boot.get("_lin"),
                                                          alpha_lin=ALPHA / max(n_cands, 1))
        nl = cand.boot.get("nonlinear") or {}
        if checkable and nl:
            accept = nl["accepted"]
        return {"heldout_chi2_drop": _fmt(drop), "F": _fmt(F), "p_value": _fmt(pb), "p_value_F": _fmt(p),
                "bic_drop": _fmt(bic_drop), "relative_drop": _fmt(rel), "k": cand.hyp.k,
                "null_drop_q99": _fmt(cand.boot.get("null_drop_q99") or float("nan")),
                "term_information": [_fmt(v) for v in cand.boot.get("term_information", [])],
                **({} if cand.boot.get("determined", True) else
                   {"not_determined": "the fit rows do not determine this term (its profiled information is below "
                                      "calibration.MIN_TERM_INFORMATION): its held-out drop is not a prediction"}),
                **({"p_value_nonlinear": _fmt(nl["p_nonlinear"]), "nonlinear_replicates": nl["nonlinear_replicates"],
                    "nonlinear_drop_max": _fmt(nl["nonlinear_drop_max"]),
                    "nonlinear_scale": _fmt(nl.get("nonlinear_scale", float("nan"))),
                    "p_value_scaled": _fmt(nl.get("p_scaled", float("nan")))} if nl else {}),
                **({"nonlinear_check": "not run (passed the linearised test; a candidate with a lower held-out "
                                       "chi2 was accepted)"} if checkable and not nl else {}),
                "rule": "bootstrap", "correlation_factor": _fmt(c), "accepted": bool(accept)}
    frf_rule = rule.get("frf", FRF_RULES["time_history"])
    accept = p < ALPHA / max(n_cands, 1) and bic_drop > frf_rule.bic_min and rel > frf_rule.min_rel_drop
    return {"heldout_chi2_drop": _fmt(drop), "F": _fmt(F), "p_value": _fmt(p), "bic_drop": _fmt(bic_drop),
            "relative_drop": _fmt(rel), "k": cand.hyp.k, "correlation_factor": _fmt(c), "rule": "floors",
            "accepted": bool(accept)}


#: the selection screen (DECISIONS 81): after a term is accepted and the model with it is adequate
#: (its held-out chi2 within the noise band, :func:`mew.diagnose.adequacy.adequacy`), a remaining
#: candidate is refitted on top of it only if its test of that round (against the model before the
#: term) reached at least this share of EACH floor (held-out relative drop ``min_rel_drop`` and BIC
#: drop ``bic_min`` of the data type's FRF rule: acceptance needs all of them); an unexplained model
#: refits every candidate, modal tables (bootstrap rule) are never screened. 0 turns the screen off.
SCREEN_SHARE = 0.2


def _hopeless(t: dict | None, frf_rule) -> bool:
    """Whether a candidate's test ``t`` of the round just decided (:func:`_test`) lies so far below an
    FRF floor that refitting it on top of the accepted term is not tried: its held-out chi2 drop below
    SCREEN_SHARE x the relative-drop floor or its BIC drop below SCREEN_SHARE x the BIC floor. A failed
    fit, a bootstrap-ruled (modal-table) test or a missing number is never hopeless (``frf_rule``: the
    data type's :class:`mew.diagnose.calibration.FrfRule` the test was judged by)."""
    if not SCREEN_SHARE or t is None or t.get("rule") != "floors" or t.get("failed"):
        return False
    rel, bic = t.get("relative_drop"), t.get("bic_drop")
    if rel is None or bic is None:
        return False
    return rel < SCREEN_SHARE * frf_rule.min_rel_drop or bic < SCREEN_SHARE * frf_rule.bic_min


def _fit_hyp(spec: ModelSpec, hyp: Hypothesis, obs: Observations, extra_free=(), max_nfev: int = 12,
             start_from: ModelSpec | None = None, prefit: dict | None = None) -> _Candidate:
    """Add ``hyp`` to ``spec`` and fit it with the baseline's parameters (and ``extra_free``), starting
    from ``start_from``'s parameter values when given (a previous fit)."""
    s = hyp.apply(start_from if start_from is not None else spec)
    if hyp.fixed:
        s = replace(s, params=replace(s.params, **{k: v for k, v in hyp.fixed.items()}))
    names = set()
    free = []
    for p in [*baseline_free(spec), *extra_free, *hyp.free]:
        if p.name not in names:
            names.add(p.name)
            free.append(replace(p, x0=None) if start_from is not None and p.name in _fitted_names(start_from) else p)
    starts = _grid_starts(s, list(hyp.starts))
    try:
        if hyp.basins > 1 and len(hyp.starts) > 1 and obs.frf:
            # several basins (Hypothesis.basins): a fit from each of the best own starts, the lowest kept;
            # FRF data only (measured there; the modal tables' bootstrap was calibrated on one start)
            fits = [fit(s, free, obs, part="fit", max_nfev=max_nfev, starts=_grid_starts(s, [st]), prefit=prefit,
                        start_grid=len(GRID))
                    for st in _ranked_starts(s, hyp.starts, obs)[: hyp.basins]]
            res = min(fits, key=lambda r: r.chi2)
            if ROUND_LOG is not None:
                ROUND_LOG.append({"basins": hyp.name, "chi2": [r.chi2 for r in fits],
                                  "values": [{k: float(v) for k, v in r.values.items()} for r in fits]})
        else:
            res = fit(s, free, obs, part="fit", max_nfev=max_nfev, starts=starts, prefit=prefit, start_grid=len(GRID))
        held = score(res.spec, obs, "heldout", correlation=True)
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError) as exc:
        # the physics refuses this model at these data (e.g. an unstable mode): a candidate that failed
        res = FitResult(s, {}, {}, np.zeros((0, 0)), [], float("inf"), 1, 1, float("nan"), 0, False, str(exc))
        held = {"chi2": float("inf"), "n": 1, "error": float("nan")}
    cand = _Candidate(hyp, res, held, free)
    if obs.modal and not obs.frf:  # modal tables: the same fit on a replicate table (nonlinear bootstrap)
        cand.refit = lambda o: _fit_hyp(spec, hyp, o, extra_free, max_nfev, start_from, prefit).held["chi2"]
    return cand


def _fitted(hyp: Hypothesis, round_index: int, fit_it) -> _Candidate:
    """``fit_it()`` (a candidate's fit), its CPU seconds and residual evaluations appended to ROUND_LOG
    (``{"cost": name, "round_index", "cpu_s", "evaluations"}``) when a log is kept."""
    if ROUND_LOG is None:
        return fit_it()
    from mew.diagnose import fit as F

    c0, n0 = time.process_time(), F.EVALUATIONS
    cand = fit_it()
    ROUND_LOG.append({"cost": hyp.name, "round_index": round_index, "cpu_s": time.process_time() - c0,
                      "evaluations": F.EVALUATIONS - n0})
    return cand


def _round_one(spec0: ModelSpec, base: FitResult, base_held: dict, hyps: list[Hypothesis], obs: Observations,
               frf_rule, max_nfev: int, prefit: dict | None) -> tuple[list[_Candidate], list[dict]]:
    """Round 1's candidates fitted from the baseline, except the nested one-parameter terms whose
    linearised test from the recalibrated baseline (:func:`mew.diagnose.score_screen.linearised_test`)
    is below ``ROUND1_SHARE`` of a floor of ``frf_rule`` (the round-1 screen; FRF data only, never with
    modal tables: their bootstrap rule has no floors). Returns (fitted candidates, the others as
    {"hyp", "linearised"}). With ROUND_LOG kept, every nested candidate's linearised test is logged
    (``{"linearised": name, "cpu_s", "evaluations", ...}``), also when the screen is off."""
    from mew.diagnose import fit as F
    from mew.diagnose import score_screen as SS

    on = bool(SS.ROUND1_SHARE) and bool(obs.frf) and not obs.modal
    cands, unfitted = [], []
    if ROUND_LOG is not None and obs.frf:  # the evidence's: was the baseline itself adequate?
        ROUND_LOG.append({"baseline_unexplained": bool(adequacy(base.spec, obs, "heldout",
                                                                 scale=frf_rule.adequacy_scale)["unexplained"])})
    for h in hyps:
        lin = None
        screenable = on and h.name not in SS.NOT_SCREENED
        if (screenable or ROUND_LOG is not None) and SS.nested(h):
            c0, n0 = time.process_time(), F.EVALUATIONS
            lin = SS.linearised_test(spec0, base, base_held, h, obs)
            if ROUND_LOG is not None:
                ROUND_LOG.append({"linearised": h.name, "cpu_s": time.process_time() - c0,
                                  "evaluations": F.EVALUATIONS - n0, **(lin or {"failed": True})})
        if screenable and SS.below_share(lin, frf_rule):
            unfitted.append({"hyp": h, "linearised": lin})
            continue
        cands.append(_fitted(h, 0, lambda h=h: _fit_hyp(spec0, h, obs, max_nfev=max_nfev, prefit=prefit,
                                                        start_from=base.spec if h.from_recalibrated else None)))
    return cands, unfitted


def _unfitted_later(unfitted: list[dict], combo: Hypothesis, adequate: bool, after: str) -> list[Hypothesis]:
    """The round-1 screen's candidates for the round after ``after`` was accepted (``combo``: all
    accepted so far): none when the model with it is adequate (each entry marked ``left_after``), else
    every one whose foundation ``combo`` keeps (marked ``refitted_after``: fitted from now on, as a pool
    candidate; one whose foundation is replaced is marked ``dropped_after``)."""
    keep = []
    for u in _pending(unfitted):
        if set(u["hyp"].replaces) & set(combo.replaces):
            u["dropped_after"] = after  # as the pool's: its foundation is replaced by an accepted term
        elif adequate:
            u["left_after"] = after
        else:
            u["refitted_after"] = after
            keep.append(u["hyp"])
    return keep


def _pending(unfitted: list[dict]) -> list[dict]:
    """The round-1 screen's candidates not yet decided for a later round (:func:`_unfitted_later`)."""
    return [u for u in unfitted if not {"left_after", "refitted_after", "dropped_after"} & set(u)]


def _level_screened(hyps: list[Hypothesis], obs: Observations) -> tuple[list[Hypothesis], Any]:
    """The level screen (:mod:`mew.diagnose.level_screen`): the free-run ``slack_hinges`` candidate
    (tension-only hinges in free runs hit at two levels; not the loaded runs' one, which adds
    ground_contact) is dropped from ``hyps`` when the soft and hard runs differ by no more than the
    noise and the tied gain allow. Returns (the candidates to fit, the screen's LevelScreen or None
    when no free slack candidate was offered or no run pair could be compared)."""
    from mew.diagnose.level_screen import level_screen

    free_slack = [h for h in hyps if h.name == "slack_hinges" and "ground_contact" not in h.terms]
    if not free_slack:
        return hyps, None
    scr = level_screen(obs.frf)
    if scr is None or not scr.screened:
        return hyps, scr
    return [h for h in hyps if h not in free_slack], scr


def _ranked_starts(spec: ModelSpec, starts, obs: Observations) -> list[dict]:
    """``starts`` (name -> value) ordered by the misfit on the fit part of ``spec`` at each (one
    evaluation each; a start the physics refuses last)."""
    def cost(st: dict) -> float:
        try:
            return float(np.sum(residuals(with_values(spec, st, obs.sensor_angles), obs, "fit")[0] ** 2))
        except (MewPhysicsError, MewInputError, np.linalg.LinAlgError, ValueError):
            return float("inf")

    costs = [cost(st) for st in starts]
    return [dict(starts[i]) for i in np.argsort(costs, kind="stable")]


def _grid_starts(spec: ModelSpec, starts: list[dict]) -> list[dict]:
    """Starting points: the hypothesis's own (or none) times a 3 x 3 grid of k_r, EI (+-3 %): a term that
    moves the peaks leaves local minima of the FRF misfit in the stiffnesses (seen with discrete hinges)."""
    p = spec.params
    base = starts or [{}]
    return [dict(st, k_r=p.k_r * a, EI=p.EI * b) for st in base for a, b in GRID]


#: the k_r, EI factors of :func:`_grid_starts` (the unchanged stiffness first: fit's start groups)
GRID = ((1.0, 1.0), (0.97, 1.0), (1.03, 1.0), (1.0, 0.97), (1.0, 1.03))


def _fitted_names(spec: ModelSpec) -> set:
    return {"k_r", "k_v", "EI", "c_r", "c_v", "eta", "eta_ring", "eta_hinge", "sigma0", "hub_mass", "hinge_offset_deg", "hinge_width_deg",
            "hinge_pretension", "sensor_mass", "c_tread_r", "c_tread_v", "alpha_m"}


def _Named(h: Hypothesis, combo: Hypothesis) -> Hypothesis:
    """``h`` named as an addition to ``combo`` (its terms only: combo's are already in the start model)."""
    return replace(h, name=f"{combo.name}+{h.name.split('+')[-1]}")


def _blind_pairs(spec: ModelSpec, obs: Observations, f_hi: float) -> list[str]:
    """Split pairs of the model whose one member the sensor layout cannot see (all sensors near its nodes)."""
    notes = []
    for o in obs.frf[:1]:
        system = run_system(spec, o.condition, sensor_frame=o.channels[0].frame)
        from mew.modes import modes

        ms = [m for m in modes(system, method="dense", include_rigid=False) if m.f_hz < f_hi]
        R = np.array([_rows(system, c.angle_deg, c.direction) for c in o.channels])
        e = _rows(system, o.exc_angle_deg, o.exc_direction)
        amp = [(m, float(np.linalg.norm(R @ m.shape[: R.shape[1]])), abs(e @ m.shape[: R.shape[1]])) for m in ms]
        if not amp:
            continue
        for _i, (m, a, ea) in enumerate(amp):
            full = np.linalg.norm(m.shape[: R.shape[1]]) * np.sqrt(len(o.channels) / 2)
            if full > 0 and a < 0.05 * full and m.n >= 1:
                notes.append(f"the {m.label} mode at {m.f_hz:.1f} Hz has its nodes at every sensor: this layout "
                             "cannot see it (nor tell a split of its pair)")
            elif full > 0 and ea < 0.05 * np.linalg.norm(m.shape[: R.shape[1]]) and m.n >= 1:
                notes.append(f"the {m.label} mode at {m.f_hz:.1f} Hz is not excited from {o.exc_angle_deg:g} deg "
                             "(node at the excitation)")
    return sorted(set(notes))


def baseline_frf(rec: Recording, spec0: ModelSpec):
    """``model_frf_for(run, frf, freq)`` for the data-quality screen: the baseline AS GIVEN (no fit)
    at the FRF rows' channels and the lines ``freq`` [Hz], or None when the model cannot be evaluated."""
    sens = {s.name: s for s in rec.sensors}

    def model_frf_for(run, frf, freq):
        try:
            qty = frf.quantities if frf.quantities else tuple(sens[n].quantity for n in frf.sensors)
            ch = [Channel(n, sens[n].angle_deg, sens[n].direction, q or sens[n].quantity, sens[n].frame)
                  for n, q in zip(frf.sensors, qty)]
            system = run_system(spec0, run.condition, sensor_frame=ch[0].frame)
            return system_frf(system, freq, run.excitation.angle_deg, run.excitation.direction, ch, frf.exp_tau_s)
        except Exception:  # noqa: BLE001 - without a model the screen skips the model comparison
            return None

    return model_frf_for


def observations_for_fit(rec: Recording, spec0: ModelSpec, band: tuple[float, float]) -> Observations:
    """The Observations the diagnosis fits (its step 1): ``rec`` on ``band`` [Hz], the lines chosen
    around the peaks of ``spec0``'s modes at each run's condition (hub modes left out, a half-power width
    of at least 1 % damping), the baseline's FRF for the data-quality screen."""

    def peaks_for(run):
        try:
            ms = model_modes(spec0, run.condition, f_max=band[1] * 1.1)
        except Exception:  # noqa: BLE001 - peaks only guide the line selection
            return []
        return [(m.f_hz, max(m.zeta, 0.01) * m.f_hz) for m in ms if m.kind != "hub"]

    return load_observations(rec, band, peaks_for, model_frf_for=baseline_frf(rec, spec0))


def screen_recording(recording, model=None, *, f_max: float | None = None) -> Observations:
    """Read a recording and run the data-quality screen only (no fit): the Observations the diagnosis
    would start from, with ``obs.quality`` and ``obs.rests_on()``. Raises MewInputError as diagnose does."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MewWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        rec = recording if isinstance(recording, Recording) else read_recording_tolerant(recording)
        spec0 = _spec_from(model)
        return load_observations(rec, _band(rec, spec0, f_max), model_frf_for=baseline_frf(rec, spec0))


def diagnose(recording, model=None, *, out_dir=None, f_max: float | None = None, plots: bool = True,
             max_nfev: int = 12, force: bool = False) -> dict:
    """Diagnose a recording (directory path or :class:`mew.io.Recording`) against a model
    (``mew.model/1`` path, dict or ModelDescription; None: the paper's REF model). Returns the
    ``mew.diagnosis/1`` document; with ``out_dir`` writes diagnosis.json, report.md and plots there
    (through :func:`mew.io.safe.output_dir`: checked before any computation, a non-empty directory
    that is not a previous diagnosis refused unless ``force``, the inputs never inside it)."""
    inputs = [recording.path if isinstance(recording, Recording) else recording,
              model if isinstance(model, (str, Path)) else None]
    if out_dir is not None:
        from mew.io.safe import check_output_dir

        check_output_dir(out_dir, "mew diagnose", force=force, inputs=[i for i in inputs if i is not None])
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MewWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        rec = recording if isinstance(recording, Recording) else read_recording_tolerant(recording)
        if out_dir is not None and rec.path is not None:  # the data files themselves (links inside the recording)
            inputs += [os.path.realpath(rec.path / r.file) for r in rec.runs if r.file is not None]
            check_output_dir(out_dir, "mew diagnose", force=force, inputs=[i for i in inputs if i is not None])
        spec0 = _spec_from(model)
        _check_budget(rec)
        _check_stable_at_runs(rec, spec0, str(model) if isinstance(model, (str, Path)) else "the model")
        band = _band(rec, spec0, f_max)
        obs = observations_for_fit(rec, spec0, band)
        timings["load_s"] = time.perf_counter() - t0
        if not obs.frf and not obs.modal:
            raise MewInputError("no usable run", where=str(getattr(rec, "path", "recording")))
        has_tables = bool(obs.modal)

        # 2. the baseline as given, then recalibrated
        before_all = score(spec0, obs, "all")
        before_held = score(spec0, obs, "heldout")
        base_free = baseline_free(spec0)
        base = fit(spec0, base_free, obs, part="fit", max_nfev=max_nfev * 2, starts=_grid_starts(spec0, []))
        base_held = score(base.spec, obs, "heldout", correlation=True)
        base_all = score(base.spec, obs, "all")
        timings["recalibrate_s"] = time.perf_counter() - t0

        # 3. locate
        measured: dict = {}
        mismatch, tables = _locate_or_note(base.spec, obs, band[1], {}, measured)
        for o in obs.modal:  # tabulated modes beside the model's (given and recalibrated)
            given = predict_modal(spec0, o)
            recal = predict_modal(base.spec, o)
            tables[o.run_id] = [
                {"n": r.n, "f_model_given": None if g is None else g.f_hz, "f_model": None if m is None else m.f_hz,
                 "zeta_model_given": None if g is None else g.zeta, "zeta_model": None if m is None else m.zeta,
                 "pair": False, "measured": [{"f_hz": r.f_hz, "zeta": r.zeta, "mac": None}], "heldout": r.heldout}
                for r, g, m in zip(o.rows, given, recal)]
        timings["locate_s"] = time.perf_counter() - t0

        # 4. candidates, greedy forward selection
        hyps = library(spec0, obs)
        n_cands = max(len(hyps), 1)  # a screened candidate still counts in the Bonferroni correction
        hyps, lscreen = _level_screened(hyps, obs)
        prefit = {k: [f for f in v if band[0] <= f <= band[1]] for k, v in measured.items()}
        prefit = {k: v for k, v in prefit.items() if v} or None
        dtype = data_type(obs)
        rule: dict = {"frf": FRF_RULES.get(dtype, FRF_RULES["frf"])}
        cands, unfitted = _round_one(spec0, base, base_held, hyps, obs, rule["frf"], max_nfev, prefit)
        order = {h.name: i for i, h in enumerate(hyps)}
        timings["candidates_s"] = time.perf_counter() - t0
        if dtype == "modal_table":
            def _refit_base(o: Observations) -> float:  # the recalibration above, on a replicate table
                r = fit(spec0, base_free, o, part="fit", max_nfev=max_nfev * 2, starts=_grid_starts(spec0, []))
                return score(r.spec, o, "heldout")["chi2"]

            rule["null"] = TableNull(base.spec, base_free, obs, refit=_refit_base)
        timings["calibration_s"] = time.perf_counter() - t0
        tests = {c.hyp.name: _test(base_held, base, c, n_cands, rule) for c in cands}
        rule0 = dict(rule)  # the first round's null: the tests above are redone with its nonlinear results
        accepted: list[_Candidate] = []
        current_fit, current_held, _current_spec = base, base_held, base.spec
        pool = list(cands)
        rounds: list[dict] = []
        not_refitted: list[dict] = []  # the selection screen's (_hopeless) per accepted term
        near: dict | None = None  # the force-noise check of an accepted slack term (mew.diagnose.force_noise)
        while pool and len(accepted) < MAX_TERMS:
            trial = {c.hyp.name: _test(current_held, current_fit, c, n_cands, rule) for c in pool}
            if ROUND_LOG is not None:
                ROUND_LOG.extend({"round": len(accepted), "candidate": k, **t} for k, t in trial.items())
            # the passing candidates in order of held-out chi2; on tables the nonlinear bootstrap is run
            # on them in that order until one passes it (the same choice as checking all, fewer fits)
            best = None
            for c in sorted((c for c in pool if trial[c.hyp.name]["accepted"]), key=lambda c: c.held["chi2"]):
                trial[c.hyp.name] = _test(current_held, current_fit, c, n_cands, rule, nonlinear=True)
                if trial[c.hyp.name]["accepted"]:
                    best = c
                    break
            if best is None:
                break
            # polish the accepted model before trying more terms on top of it
            acc_free = [p for a in [*accepted, best] for p in a.hyp.free]
            pol = fit(best.res.spec, [*baseline_free(spec0), *{p.name: replace(p, x0=None) for p in acc_free}.values()],
                      obs, part="fit", max_nfev=max_nfev * 3, stall=True)
            polished = bool(pol.chi2 < best.res.chi2)
            if polished:
                refit = best.refit
                best = _Candidate(best.hyp, pol, score(pol.spec, obs, "heldout", correlation=True), best.free)
                best.refit = refit  # the replicate null of the next round: the term's fit (polish not repeated)
            accepted.append(best)
            rounds.append({"added": best.hyp.name, **trial[best.hyp.name]})
            current_fit, current_held = best.res, best.held
            if dtype == "modal_table":  # the null of the next round: the model accepted so far
                rule["null"] = TableNull(best.res.spec, best.free, obs, refit=best.refit)
            pool = [c for c in pool if c is not best and c.hyp.name != best.hyp.name]
            # a tension-only model the recorded force's own noise moves beyond the noise band: named,
            # unexplained, nothing fitted on top of it (mew.diagnose.force_noise, DECISIONS 94). Checked
            # after the polish: refused before it, synth concealed seed 1004 (adequate once polished,
            # held-out chi2/dof 1.17 -> 1.08) was flagged; the polish is ~half of a refused recording's CPU
            post = _slack_check(best, obs, rule["frf"], "the polished fit" if polished else "the term's fit")
            adq_best = None
            if post is not None:
                adq_best = post.pop("_adequacy")
                near = post
                if near["refused"]:
                    break
            if not (pool or _pending(unfitted)) or len(accepted) >= MAX_TERMS:
                break
            combo = combine(*[a.hyp for a in accepted])
            # the remaining candidates on top of what is accepted, but those whose test of this round
            # was far below a floor (_hopeless: not refitted, DECISIONS 81)
            acc_free = [p for a in accepted for p in a.hyp.free]
            pool = [c for c in pool if not (set(c.hyp.replaces) & set(combo.replaces))]
            # screened only when the accepted model already holds out within the noise: where it does not
            # (a defect the library lacks, taken up term by term) a weak candidate can grow on top of it
            adequate = bool(SCREEN_SHARE and obs.frf and not (adq_best or adequacy(
                best.res.spec, obs, "heldout", scale=rule["frf"].adequacy_scale))["unexplained"])
            screened = [c.hyp.name for c in pool if _hopeless(trial.get(c.hyp.name), rule["frf"])] if adequate else []
            if ROUND_LOG is not None:
                ROUND_LOG.append({"after": best.hyp.name, "adequate": adequate, "not_refitted": screened})
            if screened:
                not_refitted.append({"after": best.hyp.name, "candidates": [n.split("+")[-1] for n in screened]})
            # the round-1 screen's candidates (never fitted) join like the others: refitted on top of an
            # unexplained model, left out of an adequate one (their linearised test is their round's)
            later = [c.hyp for c in pool if c.hyp.name not in screened]
            later += _unfitted_later(unfitted, combo, adequate, best.hyp.name)
            later.sort(key=lambda h: order[h.name.split("+")[-1]])  # the library's order, as without the screen
            named = [_Named(h, combo) for h in later]
            pool = [_fitted(h, len(accepted), lambda h=h, af=acc_free, st=best.res.spec: _fit_hyp(
                spec0, h, obs, extra_free=af, max_nfev=max_nfev, start_from=st)) for h in named]
        if rule0.get("null") is not None:
            tests = {c.hyp.name: _test(base_held, base, c, n_cands, rule0) for c in cands}
        final = accepted[-1] if accepted else None
        final_spec = final.res.spec if final else base.spec
        final_fit = final.res if final else base
        final_held = final.held if final else base_held
        timings["select_s"] = time.perf_counter() - t0

        # 5. adequacy of the best model
        n_h = max(final_held["n"], 1)
        adq = adequacy(final_spec, obs, "heldout", scale=rule["frf"].adequacy_scale)
        timings["adequacy_s"] = time.perf_counter() - t0
        if dtype == "modal_table":
            # the held-out chi2 against the bootstrap quantile of the final model's own null
            # with the final model's refit: the threshold is widened by nonlinear refits where the
            # linearised one would flag (calibration module doc, "Adequacy of tables")
            null_f = (TableNull(final_spec, final.free, obs, refit=final.refit) if final
                      else rule0["null"])  # the baseline's own null (its replicate refits shared)
            thr = null_f.adequacy_threshold(1.0 - ADEQUACY_LEVEL, adq["chi2"])
            dof_t = max(adq["n"] - adq["p"], 1)
            adq["band"] = [adq["band"][0], thr / dof_t]
            adq["unexplained"] = bool(not adq["chi2"] <= thr)
            adq["rule"] = (f"bootstrap: held-out chi2 {adq['chi2']:.1f} against the null's 99 % quantile {thr:.1f} "
                           f"(p = {null_f.heldout_pvalue(adq['chi2']):.2g})"
                           + (f"; the linearised null widened x{null_f.adequacy_scale:.3g} by "
                              f"{NL_REPLICATES} nonlinear refits" if null_f.adequacy_scale > 1 else ""))
        lo, hi = adq["band"]
        red_h = adq["chi2_per_dof"]
        unexplained = adq["unexplained"]
        # 5b. spatial fields as competitors of the library's terms (mew.diagnose.fields): searched when
        # the library leaves a residual above the noise or when it accepted a term (a defect no term
        # names is often taken in part by a wrong one); the held-out chi2 decides term, field or both
        field_findings: list[dict] = []
        replaced: list[str] = []
        field_winner, field_why = "library", "not searched (the library's model is adequate and accepted no term)"
        field_screen_rec = None
        refused = bool(near and near["refused"])
        if refused:
            field_why = ("not searched: the tension-only model is limited by the recorded force's noise "
                         "(verdict.near_runaway), so a field fitted on top of it or beside it cannot be trusted")
            obs.notes.append(_near_runaway_note(near))
        if (unexplained or accepted) and obs.frf and not refused:
            comp = _field_competition(base, base_held, final, obs, max_nfev, {"frf": rule["frf"]}, unexplained)
            field_findings = comp["findings"]
            field_winner, field_why = comp["winner"], comp["why"]
            field_screen_rec = None if comp.get("screen") is None else comp["screen"].to_dict()
            timings["fields_s"] = time.perf_counter() - t0
            if comp["winner"] != "library":
                fsel = comp["selected"]
                final_spec, final_fit, final_held = fsel.res.spec, fsel.res, fsel.held
                adq = adequacy(final_spec, obs, "heldout", scale=rule["frf"].adequacy_scale)
                lo, hi = adq["band"]
                red_h = adq["chi2_per_dof"]
                unexplained = adq["unexplained"]
            if comp["winner"] == "field" and accepted:  # the field holds out better: the terms are dropped
                replaced = [a.hyp.name.split("+")[-1] for a in accepted]
                obs.notes.append(comp["why"])
                accepted, rounds, final = [], [], None
        residual_after = []
        if unexplained:
            residual_after, _ = _locate_or_note(final_spec, obs, band[1], {} if accepted else tables)

        # 6. indistinguishable effects
        notes: list[str] = list(obs.notes)
        cannot: list[str] = []
        if final is not None:
            for c in cands:
                if c.hyp.name == accepted[0].hyp.name:
                    continue
                d = c.held["chi2"] - accepted[0].held["chi2"]
                thr = 2 * math.sqrt(2 * max(accepted[0].held["n"], 1)) * max(accepted[0].held["chi2"] / n_h, 1)
                close = abs(d) < min(thr, 0.1 * max(base_held["chi2"] - accepted[0].held["chi2"], 0))
                if close and tests[c.hyp.name]["accepted"] and rule0.get("null") is not None:
                    # tables: the same acceptance as the verdict's, nonlinear check included (run here only
                    # for a close competitor that passed the linearised test; cached on the candidate)
                    tests[c.hyp.name] = _test(base_held, base, c, n_cands, rule0, nonlinear=True)
                if close and tests[c.hyp.name]["accepted"]:
                    cannot.append(f"{accepted[0].hyp.name} and {c.hyp.name} explain the held-out data equally well "
                                  f"(held-out chi2 {accepted[0].held['chi2']:.0f} vs {c.held['chi2']:.0f})")
        cannot += table_blind_to_local_defects(obs)
        if obs.frf:
            try:
                cannot += _blind_pairs(final_spec, obs, band[1])
            except Exception:  # noqa: BLE001 - a note, not a result
                pass

    # the document
    def findings_entry(c: _Candidate) -> dict:
        t = tests[c.hyp.name]
        ex = {k: _fmt(v) for k, v in c.res.values.items() if k in {p.name for p in c.hyp.free}}
        ex.update({k: v for k, v in c.hyp.fixed.items()})
        unc = {k: _fmt(v) for k, v in c.res.sigma.items() if k in {p.name for p in c.hyp.free}}
        unc.update({k: 0 for k in c.hyp.fixed})
        ev = _evidence(c, t, mismatch, base_held)
        return {"physics": c.hyp.name, "parameters": ex, "uncertainty": unc,
                "recalibrated": {k: _fmt(v) for k, v in c.res.values.items() if k not in ex},
                "error_before": _fmt(base.error), "error_after": _fmt(c.res.error),
                "heldout_error_before": _fmt(base_held["error"]), "heldout_error_after": _fmt(c.held["error"]),
                "score": {**t, "chi2_fit": _fmt(c.res.chi2), "n_fit": c.res.n, "chi2_heldout": _fmt(c.held["chi2"]),
                          "n_heldout": c.held["n"]},
                "accepted": any(a.hyp.name == c.hyp.name for a in accepted[:1]) or t["accepted"] and False,
                "relevant_runs": list(c.hyp.relevant), "evidence": ev}

    findings = [findings_entry(c) for c in cands] + [_unfitted_entry(u) for u in unfitted]
    acc_names = [a.hyp.name for a in accepted]
    for f in findings:
        f["accepted"] = f["physics"] in acc_names
        if any(f["physics"] == r or f["physics"] in r.split("+") for r in replaced):
            f["replaced_by_field"] = True
            f["evidence"] += f"; accepted by the library's selection, then replaced: {field_why}"
    findings.sort(key=lambda f: (not f["accepted"], -(f["score"]["heldout_chi2_drop"]
                                                      if f["score"]["heldout_chi2_drop"] is not None else -1e300)))
    for r in rounds[1:]:
        findings.insert(len(acc_names), {"physics": r["added"], "parameters": {}, "uncertainty": {},
                                          "score": r, "accepted": True, "evidence": "added on top of the terms above"})
    # confidence: accepted -> 1 - p of the weakest accepted step; none -> smallest p among candidates
    if accepted:
        conf = 1.0 - max(r["p_value"] or 0.0 for r in rounds)
        verdict_physics = [a.hyp.name.split("+")[-1] for a in accepted]
    else:
        ps = [t["p_value"] for t in tests.values() if t["p_value"] is not None]
        conf = min(ps) if ps else 1.0
        verdict_physics = ["none"]
    for f in field_findings:  # 5b: an accepted field joins the verdict (after the library's terms)
        if f["accepted"]:
            verdict_physics = [*(p for p in verdict_physics if p != "none"), f["physics"]]
            conf = min(conf, 1.0 - (f["score"]["p_value"] or 0.0)) if accepted else 1.0 - (f["score"]["p_value"] or 0.0)
    n_acc = sum(1 for f in findings if f["accepted"])  # the library's accepted terms stay first
    findings = [*findings[:n_acc], *[f for f in field_findings if f["accepted"]], *findings[n_acc:],
                *[f for f in field_findings if not f["accepted"]]]
    if unexplained:
        conf *= 0.5
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "recording": str(getattr(rec, "path", "") or ""),
        "error_measure": ERROR_MEASURE if obs.frf else
        "mean squared relative error of tabulated frequencies and damping ratios (0 perfect, 1 = predicting zero)",
        "baseline": {"physics": list(spec0.physics),
                     "recalibrated": {k: _fmt(v) for k, v in base.values.items()},
                     "uncertainty": {k: _fmt(v) for k, v in base.sigma.items()},
                     "given": {p.name: _fmt(_given(spec0, p.name)) for p in base_free},
                     "error_as_given": _fmt(before_all["error"]), "heldout_error_as_given": _fmt(before_held["error"]),
                     "error": _fmt(base.error), "heldout_error": _fmt(base_held["error"]),
                     "error_all": _fmt(base_all["error"]),
                     "chi2_fit": _fmt(base.chi2), "n_fit": base.n, "chi2_heldout": _fmt(base_held["chi2"]),
                     "n_heldout": base_held["n"]},
        "mismatch": mismatch,
        "findings": findings,
        "verdict": {"physics": verdict_physics, "confidence": round(float(min(max(conf, 0.0), 0.999)), 3),
                    "unexplained": bool(unexplained),
                    "heldout_chi2_per_dof": _fmt(red_h), "noise_band_99": [_fmt(lo), _fmt(hi)],
                    "adequacy": {"rule": adq.get("rule", ""), "data_type": dtype, "nuisance_parameters": adq["p"], "correlation_factor": _fmt(adq["c"]),
                                 "noise": adq["noise"], "chi2_per_dof_by_run": {k: _fmt(v) for k, v in adq["per_run"].items()},
                                 "common_gain_error_rms": {k: _fmt(v) for k, v in adq["gain_error"].items()}},
                    "residual_after": residual_after,
                    "field_competition": {"winner": field_winner, "why": field_why, "replaced_terms": replaced,
                                          "screened": bool(field_screen_rec and field_screen_rec["screened"]),
                                          "screen": field_screen_rec},
                    "not_refitted": [dict(e, why=f"the model with it holds out within the noise and their test of that "
                                              f"round was below {SCREEN_SHARE:g} of a floor (held-out drop or BIC "
                                              "drop): not refitted on top of it")
                                     for e in not_refitted],
                    "not_fitted": [_not_fitted_entry(u) for u in unfitted],
                    "near_runaway": near,
                    "level_screen": None if lscreen is None else lscreen.to_dict(),
                    "final_parameters": {k: _fmt(v) for k, v in final_fit.values.items()},
                    "rests_on": obs.rests_on()},
        "quality": obs.quality,
        "cannot_tell_apart": cannot,
        "noise": [{"run": o.run_id, "source": o.noise.source + ("; residuals whitened by the channel noise (the part "
                   "not common to all channels of a hit)" if o.sigma_channel is not None else ""),
                   "dof": _fmt(o.noise.nu),
                   "chi2_inflation": _fmt(o.noise.inflation), "lines": int(len(o.freq)),
                   "heldout_lines": int(o.heldout.sum())} for o in obs.frf]
        + [{"run": o.run_id, "source": f"assumed table scatter: {100 * TABLE_SIGMA_F_REL:g} % on frequencies, "
            f"{100 * TABLE_SIGMA_ZETA_REL:g} % on damping ratios (tables carry no noise estimate)"} for o in obs.modal],
        "heldout": "alternating 3 Hz frequency blocks of every FRF run (odd blocks held out); every other row of modal tables",
        "acceptance": (f"modal tables: parametric bootstrap under the null (the current model with the tables' "
        f"assumed scatter, {rule['null'].E.shape[1] if 'null' in rule else 0} linearised refits): held-out chi2 drop "
        f"above the null's with p < {ALPHA:g}/{n_cands} (Bonferroni); mew.diagnose.calibration"
        if dtype == "modal_table" else
        f"held-out F-test p < {ALPHA:g}/{n_cands} (Bonferroni over the candidates; denominator the "
        "fuller model's held-out dispersion times the residuals' correlation factor c, n/c points), BIC drop "
        f"> {rule['frf'].bic_min:g} (n ln(chi2 ratio)/c - k ln(n/c)) and a held-out chi2 drop > "
        f"{100 * rule['frf'].min_rel_drop:g} % (the model-form misfit floor of data type {dtype}: "
        f"{rule['frf'].source})"),
        "mode_tables": {rid: [{k: v for k, v in r.items()} for r in rows] for rid, rows in tables.items()},
        "band_hz": list(band),
        "notes": notes + (["modal tables: significance judged against the assumed table scatter above"]
                          if has_tables else []),
        "timings_s": {k: round(v, 2) for k, v in timings.items()},
    }
    doc["timings_s"]["total_s"] = round(time.perf_counter() - t0, 2)
    doc = _jsonable(doc)
    if out_dir is not None:
        write_outputs(doc, Path(out_dir), obs=obs, spec_before=base.spec, spec_after=final_spec, plots=plots,
                      force=force, inputs=[i for i in inputs if i is not None])
    return doc


#: Resource model of a diagnosis (mew.budget), measured on this project's 2-core machine: a run of
#: hammer data (3 sensors, 2 hits, 1 s) costs about 15 s of the fits, a modal-table run about 2 s;
#: parsed data take about 10x their file size in memory. Bounds: at most MAX_MODE_ROWS table rows.
SECONDS_PER_DATA_RUN = 15.0
SECONDS_PER_MODAL_RUN = 2.0
MAX_MODE_ROWS = 5000


def _slack_check(best: _Candidate, obs: Observations, frf_rule, stage: str) -> dict | None:
    """:func:`mew.diagnose.force_noise.near_runaway` of an accepted model with the ``slack_hinges`` term
    (None for any other), with its held-out adequacy under ``"_adequacy"`` and ``stage`` (which fit)."""
    if not obs.frf or "slack_hinges" not in best.hyp.name.split("+"):
        return None
    adq = adequacy(best.res.spec, obs, "heldout", scale=frf_rule.adequacy_scale)
    near = near_runaway(best.res.spec, obs, adq)
    return {**near, "after": best.hyp.name, "checked_on": stage, "_adequacy": adq}


def _near_runaway_note(near: dict) -> str:
    """The report's sentence for a slack model refused by :func:`mew.diagnose.force_noise.near_runaway`."""
    return (f"{near['after']}: the recorded force's own noise, marched through the tension-only clip, moves the "
            f"held-out prediction by chi2/dof {near['force_noise_chi2_per_dof']:.3g} per draw, beyond the noise "
            f"band's allowance {near['allowance']:.3g} (held-out chi2/dof {near['heldout_chi2_per_dof']:.3g}, band "
            f"edge {near['band_upper']:.3g}; the slack points lose up to {near['largest_clipped_impulse_share']:.3g} "
            "x a hit's impulse): the term is named and stays unexplained, its parameters and uncertainties "
            "cannot be trusted, and no further term and no spatial field were fitted on top of it")


def _lin_numbers(u: dict) -> dict:
    lin = u["linearised"]
    return {"linearised_heldout_chi2_drop": _fmt(lin["heldout_chi2_drop"]),
            "linearised_relative_drop": _fmt(lin["relative_drop"]), "linearised_bic_drop": _fmt(lin["bic_drop"])}


def _not_fitted_entry(u: dict) -> dict:
    """``verdict.not_fitted``: a candidate the round-1 screen did not fit, with its linearised test."""
    from mew.diagnose.score_screen import ROUND1_SHARE

    later = ("refitted on top of " + u["refitted_after"] + " (that model is unexplained)" if "refitted_after" in u
             else "not refitted on top of " + u["left_after"] + " (that model holds out within the noise)"
             if "left_after" in u else "no term was accepted" if "dropped_after" not in u
             else "its foundation was replaced by " + u["dropped_after"])
    return {"candidate": u["hyp"].name, **_lin_numbers(u), "share": ROUND1_SHARE, "later_rounds": later,
            "why": f"its linearised test from the recalibrated baseline (one Gauss-Newton step) was below "
                   f"{ROUND1_SHARE:g} of a floor (held-out drop or BIC drop): not fitted in round 1"}


def _unfitted_entry(u: dict) -> dict:
    """The finding of a candidate the round-1 screen did not fit (no parameters, its linearised test)."""
    return {"physics": u["hyp"].name, "parameters": {}, "uncertainty": {}, "accepted": False,
            "score": {"heldout_chi2_drop": None, "F": None, "p_value": None, "bic_drop": None,
                      "relative_drop": None, "k": u["hyp"].k, "rule": "round-1 screen", "accepted": False,
                      **_lin_numbers(u)},
            "relevant_runs": list(u["hyp"].relevant),
            "evidence": "not fitted: its linearised test from the recalibrated baseline was below the round-1 "
                        "screen's share of a floor (verdict.not_fitted)"}


def _check_budget(rec: Recording) -> None:
    """Refuse, before loading any data, a recording whose estimated memory or time is above the
    limits of :mod:`mew.budget` (or with more than MAX_MODE_ROWS mode-table rows)."""
    from mew import budget

    rows = sum(len(r.modes) for r in rec.runs if r.modes is not None)
    where = str(rec.path / "recording.json") if rec.path is not None else "recording"
    if rows > MAX_MODE_ROWS:
        raise MewInputError(f"{rows} mode-table rows in all; at most {MAX_MODE_ROWS} (see mew diagnose --help)",
                            where=where)
    data = [r for r in rec.runs if r.file is not None]
    size = 0
    for r in data:
        try:
            size += (rec.path / r.file).stat().st_size if rec.path is not None else 0
        except OSError:
            pass  # named when the run is loaded
    secs = SECONDS_PER_DATA_RUN * len(data) + SECONDS_PER_MODAL_RUN * (len(rec.runs) - len(data))
    budget.check(f"{len(rec.runs)} runs ({size / 1e6:.3g} MB of data, {rows} table rows)", 10.0 * size + 1e3 * rows,
                 secs, where=where, hint="split the recording (limits: mew diagnose --help)")


def _check_stable_at_runs(rec: Recording, spec: ModelSpec, label: str) -> None:
    """Refuse, before any computation, a model that is unstable at a run's condition, naming the run,
    the condition field or the parameters that make it so (:func:`mew.stability.instability_cause`)."""
    from mew.stability import instability_cause

    seen: set[str] = set()
    for i, run in enumerate(rec.runs):
        key = json.dumps(run.condition, sort_keys=True, default=str)
        if key in seen:
            continue
        seen.add(key)

        def check(p, speed_kmh, load_n, cond=run.condition):
            return model_modes(replace(spec, params=p), dict(cond, speed_kmh=speed_kmh, load_n=load_n))

        try:
            model_modes(spec, run.condition)
        except MewPhysicsError as exc:
            if "unstable" not in str(exc):
                raise
            cond = run.condition
            cause = instability_cause(spec.params, check, speed_kmh=float(cond.get("speed_kmh", 0.0)),
                                      load_n=float(cond.get("load_n", 0.0)),
                                      speed_name=f"runs[{i}].condition.speed_kmh", load_name=f"runs[{i}].condition.load_n")
            raise MewInputError(f"unstable at run {run.id!r} (hinges {cond.get('hinges')}, {cond.get('support')}, "
                                f"load {cond.get('load_n'):g} N, {cond.get('speed_kmh'):g} km/h): {cause}; {exc}",
                                where=label) from None


def _locate_or_note(spec: ModelSpec, obs: Observations, f_hi: float, tables: dict, measured: dict | None = None
                    ) -> tuple[list[dict], dict]:
    """:func:`locate`, or no signature (and a note) when the model has an unstable mode: a baseline
    recalibrated to a defect the library lacks (a soft stretch of foundation) can fit the FRFs while
    statically unstable, and the FRF fit, the candidates and the field search still run."""
    try:
        return locate(spec, obs, f_hi=f_hi, tables=tables, measured_out=measured)
    except MewPhysicsError as exc:
        obs.notes.append(f"no located signature: the recalibrated model is unstable ({exc})")
        return [], tables


def _field_step(spec: ModelSpec, fit_res: FitResult, held: dict, obs: Observations, max_nfev: int,
                rule: dict | None = None, grid: Any = None) -> tuple[list[dict], Any]:
    """Step 5b (:mod:`mew.diagnose.fields`): the refined spatial fields on top of the final model, each
    scored by this engine's acceptance test with the field's parameter count (Bonferroni over the
    fields refined); returns (their findings, the accepted one or None). ``grid``: the search's grid
    on ``spec`` when computed already (:func:`mew.diagnose.fields.field_grid`)."""
    from mew.diagnose.fields import search_fields

    cands = search_fields(spec, obs, max_nfev=max_nfev, grid=grid)
    out, best = [], None
    for c in cands:
        # the test's BIC counts the parameters beyond the current model's: the field's own
        c_test = _Candidate(c.hyp, replace(c.res, names=[*fit_res.names, *[p.name for p in c.hyp.free]]), c.held)
        t = _test(held, fit_res, c_test, max(len(cands), 1), rule)
        t["accepted"] = bool(t["accepted"] and best is None)
        if t["accepted"]:
            best = c
        free = {p.name for p in c.hyp.free}
        desc = c.describe() if c.res.values else {}
        out.append({"physics": c.hyp.name, "parameters": {k: _fmt(v) for k, v in c.res.values.items() if k in free},
                    "uncertainty": {k: _fmt(v) for k, v in c.res.sigma.items() if k in free},
                    "recalibrated": {k: _fmt(v) for k, v in c.res.values.items() if k not in free},
                    "heldout_error_before": _fmt(held["error"]), "heldout_error_after": _fmt(c.held["error"]),
                    "score": {**t, "chi2_fit": _fmt(c.res.chi2), "n_fit": c.res.n, "chi2_heldout": _fmt(c.held["chi2"]),
                              "n_heldout": c.held["n"]},
                    "accepted": t["accepted"], "relevant_runs": list(c.hyp.relevant), "field": desc,
                    "evidence": (f"{desc.get('summary', 'spatial field')}; held-out chi2 {held['chi2']:.0f} -> "
                                 f"{c.held['chi2']:.0f} (p = {t['p_value'] if t['p_value'] is not None else float('nan'):.2g}, "
                                 f"BIC drop {t['bic_drop'] if t['bic_drop'] is not None else float('nan'):.1f}); "
                                 f"{'accepted' if t['accepted'] else 'not significant'}")})
    return out, best


def _field_screened(base: FitResult, final: _Candidate, obs: Observations) -> tuple[Any, Any]:
    """The field search's grid on the recalibrated baseline and the field screen against the adequate
    accepted terms ``final`` (:mod:`mew.diagnose.field_screen`): (grid or None, screen or None)."""
    from mew.diagnose.field_screen import field_screen
    from mew.diagnose.fields import field_grid

    grid = field_grid(base.spec, obs)
    if grid is None:
        return None, None
    return grid, field_screen(base.spec, obs, grid, float(final.held["chi2"]), final.hyp.name)


def _field_competition(base: FitResult, base_held: dict, final: _Candidate | None, obs: Observations,
                       max_nfev: int, rule: dict | None = None, unexplained: bool = True) -> dict:
    """Step 5b, screened: where the accepted terms' model is adequate, the grid's linearised held-out
    prediction first (:func:`_field_screened`); when it shows that no field can hold out better than
    the terms, the fields are not refined and the library wins (``screen`` in the result: the numbers,
    also when the search ran). Never screened when the model is unexplained. Otherwise
    :func:`_field_contest`."""
    grid, screen = (None, None) if final is None or unexplained else _field_screened(base, final, obs)
    if screen is not None and screen.screened:
        return {"winner": "library", "selected": None, "findings": [], "screen": screen,
                "why": f"the library's {final.hyp.name} is adequate; {screen.why}"}
    out = _field_contest(base, base_held, final, obs, max_nfev, rule, unexplained, grid)
    if screen is not None:
        base_finds = [f for f in out["findings"] if not f.get("on_top_of")]
        if base_finds:
            best = min(base_finds, key=lambda f: f["score"]["chi2_heldout"])
            screen.field_heldout, screen.field_kind = float(best["score"]["chi2_heldout"]), best["physics"]
    out["screen"] = screen
    return out


def _field_contest(base: FitResult, base_held: dict, final: _Candidate | None, obs: Observations,
                   max_nfev: int, rule: dict | None = None, unexplained: bool = True, grid: Any = None) -> dict:
    """Step 5b: the spatial fields as competitors of the library's accepted terms (not a last resort).

    Three models against each other, all on the held-out blocks (DECISIONS.md, fields as competitors):

    * T, the library's selection (``final``: its accepted terms; None when it accepted nothing);
    * F, the best field on the recalibrated baseline alone, accepted by this engine's test against the
      baseline (:func:`_field_step`), the same test any library term passed;
    * TF, the best field on top of T (the search on T's model), accepted by the test against T.

    F replaces T when it passes its test and holds out better than T (lower held-out chi2: both were
    selected on the fit blocks; the held-out blocks judge two models that are not nested); T's terms
    then come back only if TF passes the engine's test against F with the terms' parameter count (the
    terms explain something the field leaves). Otherwise TF when it passes against T, else T. TF is not
    searched when T is adequate (``unexplained`` false) and F does not beat it: nothing is left for a
    field on top of T to explain (as before fields competed), and it saves a search per recording.
    Returns {"winner": "library" | "field" | "terms+field", "selected": the field candidate or None,
    "findings": every field finding (accepted flags as decided), "why": one line}. ``grid``: the search's
    grid on the baseline when computed already."""
    f_find, f_best = _field_step(base.spec, base, base_held, obs, max_nfev, rule, grid)
    for f in f_find:
        f["on_top_of"] = []
    if final is None:
        return {"winner": "field" if f_best is not None else "library", "selected": f_best, "findings": f_find,
                "why": "the field on the recalibrated baseline" if f_best is not None else "no field accepted"}
    terms = [t for t in final.hyp.name.split("+") if t]
    t_chi, f_chi = float(final.held["chi2"]), float(f_best.held["chi2"]) if f_best is not None else math.inf
    if not unexplained and not f_chi < t_chi:
        why = (f"the library's {'+'.join(terms)} is adequate and holds out better than any field on the baseline"
               + (f" (held-out chi2 {t_chi:.0f} vs {f_chi:.0f})" if f_best is not None else ""))
        for f in f_find:
            if f["accepted"]:
                f["accepted"] = False
                f["evidence"] += f"; passed its test, not selected: {why}"
        return {"winner": "library", "selected": None, "findings": f_find, "why": why}
    tf_find, tf_best = _field_step(final.res.spec, final.res, final.held, obs, max_nfev, rule)
    for f in tf_find:
        f["on_top_of"] = terms
        f["physics_with_terms"] = "+".join([*terms, f["physics"]])

    def _mark(finds: list[dict], keep: bool, why: str) -> None:
        for f in finds:
            if f["accepted"] and not keep:
                f["accepted"] = False
                f["evidence"] += f"; passed its test, not selected: {why}"

    if f_best is not None and f_chi < t_chi:
        why_f = (f"{f_best.hyp.name} on the baseline holds out better than the library's {'+'.join(terms)} "
                 f"(held-out chi2 {f_chi:.0f} vs {t_chi:.0f}): the terms are replaced by the field")
        # do the terms add anything to the field? TF against F, k = the terms' parameters
        if tf_best is not None:
            term_free = tuple(p for p in final.free if p.name not in set(base.names))
            tf_c = _Candidate(replace(tf_best.hyp, free=term_free),
                              replace(tf_best.res, names=[*final.res.names, *[p.name for p in tf_best.hyp.free]]),
                              tf_best.held)
            f_ref = replace(f_best.res, names=[*base.names, *[p.name for p in f_best.hyp.free]])
            t = _test(f_best.held, f_ref, tf_c, 1, rule)
            if t["accepted"]:
                _mark(f_find, False, "the library's terms add to it (terms + field)")
                return {"winner": "terms+field", "selected": tf_best, "findings": [*tf_find, *f_find],
                        "why": f"{'+'.join(terms)} + {tf_best.hyp.name} holds out better than the field alone "
                               f"(p = {t['p_value']:.2g})"}
        _mark(tf_find, False, "the field alone holds out better than the terms (the terms are dropped)")
        return {"winner": "field", "selected": f_best, "findings": [*f_find, *tf_find], "why": why_f}
    _mark(f_find, False, f"the library's {'+'.join(terms)} holds out better (held-out chi2 {t_chi:.0f} vs "
                         f"{f_chi:.0f})" if f_best is not None else "")
    if tf_best is not None:
        return {"winner": "terms+field", "selected": tf_best, "findings": [*tf_find, *f_find],
                "why": f"{tf_best.hyp.name} on top of {'+'.join(terms)}"}
    return {"winner": "library", "selected": None, "findings": [*tf_find, *f_find], "why": "the library's terms"}


def _given(spec: ModelSpec, name: str) -> float:
    from mew.diagnose.evaluate import get_value

    return get_value(spec, name)


def _evidence(c: _Candidate, t: dict, mismatch: list[dict], base_held: dict) -> str:
    parts = []
    rel = [m for m in mismatch if set(m["runs"]) & set(c.hyp.relevant)]
    if rel:
        m = rel[0]
        parts.append(f"residual at {m['mode']} ({m['band_hz'][0]:g}-{m['band_hz'][1]:g} Hz, {m['signature']}, "
                     f"share {100 * m['share']:.0f} %)")
    if t.get("failed"):
        return f"could not be evaluated: {t['failed']}"
    parts.append(f"held-out chi2 {base_held['chi2']:.0f} -> {c.held['chi2']:.0f} (F = {t['F']:.3g}, p = {t['p_value']:.2g})")
    parts.append(f"BIC drop {t['bic_drop']:.1f}")
    parts.append("accepted" if t["accepted"] else "not significant")
    return "; ".join(parts)


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, (np.floating,)):
        return _fmt(float(o))
    if isinstance(o, float):
        return _fmt(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    return o


def write_outputs(doc: dict, out_dir: Path, *, obs=None, spec_before=None, spec_after=None, plots=True,
                  force: bool = False, inputs=()) -> Path:
    """diagnosis.json, report.md and plots into ``out_dir`` through :func:`mew.io.safe.output_dir`
    (a temporary sibling directory moved into place when complete; nothing half-written looks
    complete; a foreign non-empty ``out_dir`` refused unless ``force``; ``inputs`` never replaced)."""
    from mew.diagnose.report import make_plots, report_md
    from mew.io.safe import output_dir

    out_dir = Path(out_dir)
    with output_dir(out_dir, "mew diagnose", force=force, inputs=inputs) as tmp:
        figs = make_plots(doc, tmp, obs, spec_before, spec_after) if plots and obs is not None else []
        (tmp / "report.md").write_text(report_md(doc, figs), encoding="utf-8")
        (tmp / "diagnosis.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return out_dir
