"""Acceptance and adequacy thresholds derived from the data: a parametric bootstrap under the null.

Why: the fixed model-form floors of the engine (BIC drop > 40, held-out drop > 5 %) were set on FRF
recordings of ~10^4 whitened lines; a modal table of ~30 rows can never pass them (the paper's
hysteretic damping: held-out error 0.172 -> 0.077 at F-test p = 0.00075, refused by the BIC floor).

Modal tables (``data type "modal_table"``): the null is the current model (the recalibrated
baseline, or the model accepted so far) with the tables' own noise model (the assumed scatter
``TABLE_SIGMA_F_REL`` on frequencies, ``TABLE_SIGMA_ZETA_REL`` on damping ratios, Gaussian). Each
replicate is a table drawn from that model; the null model and every candidate are refitted on its
fit rows and scored on its held-out rows. The fits are LINEARISED (Gauss-Newton, one step) about
the fits to the measured table: with whitened residual Jacobians J_b (null model) and J_c
(candidate), whitened offset d = (m_b - m_c) / s between their predictions, and replicate noise e,

    held-out residual of a model refitted on the fit rows: r_h = d_h + e_h - J_h pinv(J_f) (d_f + e_f)

(d = 0 for the null model itself), so B = 20000 replicates are matrix products of a few
milliseconds (a nonlinear refit per replicate would take minutes per diagnosis). The parameter bounds
are ignored (a loss factor may go negative in a replicate): more freedom than the real fit, so the
null drops are if anything larger and the test conservative. The replicate refit has a unit Gaussian
prior on its move in the fit's coordinates (ridge, ``RIDGE_PRIOR``: within a factor e of the fit to
the measured table): without it a direction the fit rows barely determine (a loss factor on a
frequency-only table, a finite-difference column of ~1e-10) followed the replicate noise without
bound, the null's held-out quantile reached ~1e10 and no table of one hinge count could be flagged;
the bounded nonlinear fit does not move that way, and a well-determined direction (singular value
>> 1) is left as it was. Accepted: the measured held-out chi2 drop exceeds the replicate drops with
bootstrap p < alpha / (number of candidates) (Bonferroni) and is at least ``MIN_TABLE_DROP`` (1: one
row's noise variance; the linearised null of a term with no effect has drops of ~0 while nonlinear
fits differ by more than that through optimiser tolerance: three loss factors were accepted on a
frequency-only null table on drops of 0.008).

The nonlinear check (only for a candidate that passed the linearised test; the engine runs it on the
passing candidates in order of held-out chi2 until one passes). The linearised null is too narrow for
candidates whose real fit is multi-start or bounded (``hub_mass`` from 17 starts over five decades,
``discrete_hinges`` with a bounded width: the best of many fits finds more on noise than a
linearisation about one fit predicts; 11 of 168 null tables accepted a term at linearised p = 5e-5 to
1e-3). ``NL_REPLICATES`` = 19 replicate tables of the null model with the tables' scatter (seeded
``NL_SEED``, shared by every candidate against that null) are refitted nonlinearly, the null model
and the candidate each exactly as the engine fitted them (same starts, bounds, max_nfev; the
candidate's starts from the measured table's recalibrated model where the engine uses it); the
candidate is accepted only when (a) its held-out drop exceeds all 19 replicate drops (the 95 %
quantile, ``NL_ALPHA`` = 0.05 at the resolution 1/20 that 19 give) and (b) it passes the linearised
null WIDENED by the nonlinear refits: the linearised drops times s = RMS(positive nonlinear drops) /
RMS(positive linearised drops) on the same 19 replicates (s >= 1; needs ``NL_MIN_PAIRS`` positive
linearised drops), at the Bonferroni level alpha / candidates that 19 replicates cannot resolve. (a)
alone is too loose (per candidate, no Bonferroni: 9 of the 11 null acceptances passed it); (b) borrows
the linearised null's shape and takes its spread from the refits the engine really does.

Adequacy of tables: the held-out chi2 of the final model against the (1 - alpha) quantile of the
same linearised null (the held-out rows carry the refit's parameter error: their chi2 has mean
n_h + tr(J_h (J_f^T J_f)^-1 J_h^T), above the n_h of a plain chi2 band).

Measured on both generators (``benchmarks/dtypes.py --part tables``, full engine, machine shared): 168
null tables (84 harmonic-model, 84 FE-ring, 14 per layout in six layouts: 4 hinge counts or one, f
and/or zeta, one row per harmonic or both modes of each pair): adequacy flag 3 of 168 (one-sided 95 %
bound 4.6 %), a term accepted 11 of 168 with the linearised test alone (6.5 %, bound 10.6 %), 7 of 168
with the nonlinear check (4.2 %, one-sided 95 % bound 7.7 %: hub_mass 5, discrete_hinges 2; re-scored:
``benchmarks/dtypes.py --rescore``, results/dtypes_tables_rescored.json); effects the library lacks
flagged in 13 of 18 tables listing both modes of each pair and 5 of 42 (4 before the check) with one row per harmonic (a
local defect is refitted away by the baseline's stiffnesses there; a hinge loss is mostly not seen).
Before the ridge prior and the drop floor (reduced runs under a machine load of 10-19 on 2 cores, so
few seeds; benchmarks/diagnose_calib.py):
null tables in the paper's free layout (4 runs x 6 damping ratios), full engine: 0 false alarms
and 0 adequacy flags in 42 (seeds 3000-3041; Clopper-Pearson 95 % upper bound 6.9 %); the p-value of a ring_loss
candidate refitted nonlinearly on 28 null tables of 2 runs (f and zeta, n = 1..6): 6 below 0.25,
3 below 0.05, the rest clustered at 0.27-0.32 where the bounded loss factor sits at its lower
bound (drop 0: the linearised null lets it go negative); the adequacy p below 0.01 in 0 of 28,
below 0.05 in 2. The paper's tables: ``tread_damping`` (viscous damping that does not scale
with the hinge count) accepted at p_boot < 5e-5 (held-out chi2 drop 219 against a null 99 % point
of 3.6), nothing on top; hysteretic damping was accepted before that term existed.

FRF recordings (time histories -> H1, FRF files): too expensive to bootstrap per diagnosis (one
candidate fit is seconds); their thresholds are a table per data type (:data:`FRF_RULES`) measured
by ``benchmarks/adequacy.py`` on null recordings of both generators (:mod:`mew.diagnose.fe_synth`,
:mod:`mew.diagnose.synth`), each setting the allowance checked on the other. The adequacy part needs
no table entry beyond 1: the chi2 band is itself derived from the data (its dof, the lines'
correlation factor), and with the sensor gains profiled both generators' nulls sit inside it.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mew.diagnose.evaluate import get_value, with_values
from mew.diagnose.fit import FreeParam, _scale, residuals
from mew.errors import MewInputError

#: bootstrap replicates per test (p resolution 5e-5, below 0.01 / 20 candidates)
N_BOOT = 20000
#: relative step of the finite-difference Jacobian (in the fit's coordinates: log or scaled)
STEP = 1e-3
SEED = 20261214
#: prior std of a replicate refit's move in the fit's coordinates (log p, or p / scale): module doc
RIDGE_PRIOR = 1.0
#: smallest held-out chi2 drop a table candidate needs (whitened: one row's noise variance); module doc
MIN_TABLE_DROP = 1.0
#: the nonlinear check of a table candidate that passed the linearised test (module doc): accepted only
#: when its held-out drop exceeds every one of ``NL_REPLICATES`` replicate drops, i.e. their (1 -
#: ``NL_ALPHA``) quantile at the resolution 1 / (NL_REPLICATES + 1) = 0.05 that 19 replicates give
NL_ALPHA = 0.05
NL_REPLICATES = 19
NL_SEED = 20261215
#: the widened linearised null needs this many replicates with a positive linearised drop (its scale)
NL_MIN_PAIRS = 3


def data_type(obs) -> str:
    """``"modal_table"`` when every run is a modal table, ``"time_history"`` when every FRF run was
    estimated from recorded hits, else ``"frf"`` (FRF files, or a mix)."""
    if obs.modal and not obs.frf:
        return "modal_table"
    if obs.frf and all(getattr(o, "hits", None) is not None for o in obs.frf):
        return "time_history"
    return "frf"


@dataclass(frozen=True)
class FrfRule:
    """Thresholds of FRF-based data: ``bic_min`` (BIC drop), ``min_rel_drop`` (held-out chi2 drop
    share) a term must exceed; ``adequacy_scale``: the adequacy flag is set when the held-out chi2/dof
    exceeds ``adequacy_scale`` times the upper edge of its 99 % chi2 band (1 = the plain band)."""

    bic_min: float
    min_rel_drop: float
    adequacy_scale: float
    source: str


#: per data type. Adequacy allowance 1 (the plain 99 % band) since the sensor gains are profiled
#: (mew.diagnose.nuisance), measured by benchmarks/adequacy.py (reduced: 8 sensors, 1 s, 3 hits,
#: milder level) across the two generators, each generator's nulls setting the allowance applied to
#: the other (both give 1): nulls flagged 1/39 fe (95 % interval 0-13 %; seeds 5000-5007 engine,
#: 6000-6039 fast), 0/48 synth (0-7 %), 0/40 synth FRF files (0-9 %, the "frf" type); effects the
#: library lacks (fe defects with the field search off, synth leave-one-term-out; seeds 5000-5005)
#: 26/26 (87-100 %). Before, the fe nulls sat at a median 4.3 times the band edge and an allowance
#: of 6 (from 2 seeds) hid missing effects below that. Acceptance floors unchanged (BIC drop 40,
#: held-out drop 5 %): the best candidate's BIC drop on 16 engine nulls at most 9.4 (fe), -2.6
#: (synth), no false alarm (0/16, 95 % interval 0-21 %). FRF files ("frf"): the plain band too, since the
#: sensor gains are profiled on FRF files (benchmarks/dtypes.py --part frf, 8 sensors, 1 s, 3 hits,
#: milder level, results/dtypes_frf_gains*.json): 0 of 60 nulls of either generator above it (Wilson
#: 95 % 0-6 %; FE ratios 0.37-0.47 of the band edge, synth 0.32-0.38), so each generator's nulls set
#: an allowance of 1 for the other; effects the library lacks 25 of 25 flagged (87-100 %; ratios
#: 1.27-287). Before (gains off on FRF files) the FE nulls set 1.09 (6 of 60 above the plain band).
#: Shaker runs fall under "frf" too; their gains are not profiled yet (mew.diagnose.nuisance).
FRF_RULES: dict[str, FrfRule] = {
    "time_history": FrfRule(40.0, 0.05, 1.0, "floors: no null of either generator near them; adequacy: the plain "
                            "99 % band, <= 5 % of the nulls of each generator above it (benchmarks/adequacy.py)"),
    "frf": FrfRule(40.0, 0.05, 1.0, "floors as time_history; adequacy: the plain 99 % band, the allowance the "
                   "nulls of each generator exported as analyser FRF files (H1 + coherence, sensor gains profiled) "
                   "set for the other (0 of 60 FE, 0 of 60 synth above it; 25 of 25 effects the library lacks "
                   "flagged): benchmarks/dtypes.py --part frf"),
}


def _mask_heldout(obs) -> np.ndarray:
    """Held-out flag per component of ``residuals(spec, obs, 'all')`` for modal-table runs."""
    out = []
    for o in obs.modal:
        for row in o.rows:
            k = (row.f_hz is not None) + (row.zeta is not None and row.zeta > 0)
            out += [row.heldout] * k
    return np.asarray(out, dtype=bool)


def jacobian(spec, free: list[FreeParam], obs) -> tuple[np.ndarray, np.ndarray]:
    """(r0, J): whitened residual of ``spec`` on every table row and its Jacobian d r / d x in the
    fit's coordinates (x = log p for positive parameters, p / scale otherwise), forward differences."""
    r0, _, _ = residuals(spec, obs, "all")
    cols = []
    for p in free:
        v = get_value(spec, p.name)
        v2 = v * np.exp(STEP) if (p.is_log() and v > 0) else v + STEP * _scale(p, v)
        r1, _, _ = residuals(with_values(spec, {p.name: v2}, obs.sensor_angles), obs, "all")
        cols.append((r1 - r0) / STEP if r1.shape == r0.shape else np.zeros_like(r0))
    J = np.column_stack(cols) if cols else np.zeros((len(r0), 0))
    # the residual is (measured - model) / s: d r / d x = - d m / d x / s
    return r0, J


def _heldout_chi2(offset: np.ndarray, J: np.ndarray, E: np.ndarray, held: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(held-out chi2, fit chi2) per replicate column of ``E`` of a model whose whitened residual at
    the replicate is offset + e - (-J) dx, refitted (linearised) on the fit rows."""
    fitr = ~held
    Y = offset[:, None] + E
    if J.shape[1]:
        Jf = J[fitr]
        # r = Y - J dx minimised on the fit rows with a unit Gaussian prior on dx (ridge, RIDGE_PRIOR:
        # module doc): a direction the fit rows do not determine does not follow the noise unbounded
        A = Jf.T @ Jf + np.eye(J.shape[1]) / RIDGE_PRIOR ** 2
        dx = np.linalg.solve(A, Jf.T @ Y[fitr])
        R = Y - J @ dx
    else:
        R = Y
    return np.sum(R[held] ** 2, axis=0), np.sum(R[fitr] ** 2, axis=0)


def replicate_tables(spec, obs, rng: np.random.Generator):
    """A copy of the modal-table Observations ``obs`` whose every f [Hz] and zeta [-] is the paired mode
    of ``spec`` (ModelSpec) times (1 + sigma_rel e), e standard normal, with the run's stated scatter
    (the tables' noise model): one replicate table under the null ``spec``. Rows the model cannot pair
    keep their measured values (their fixed residual does not depend on the data)."""
    from mew.diagnose.fit import _predict_modal

    rep = copy.copy(obs)
    rep.modal = []
    for o in obs.modal:
        paired = _predict_modal(spec, o)
        rows = []
        for row, mm in zip(o.rows, paired):
            f, z = row.f_hz, row.zeta
            if mm is not None and f is not None:
                f = float(mm.f_hz * (1.0 + o.sigma_f_rel * rng.standard_normal()))
            if mm is not None and z is not None and z > 0:
                z = float(mm.zeta * (1.0 + o.sigma_zeta_rel * rng.standard_normal()))
                z = z if z > 0 else row.zeta  # a ratio drawn <= 0 is not a table entry (P ~ 1e-23 at 10 %)
            rows.append(replace(row, f_hz=f, zeta=z))
        rep.modal.append(replace(o, rows=rows))
    return rep


class TableNull:
    """The linearised parametric bootstrap of one null model on modal tables (module doc); with
    ``refit`` (replicate Observations -> held-out chi2 of the null model refitted on its fit rows, as
    the engine fits it) also the nonlinear check of :meth:`nonlinear_check`."""

    def __init__(self, spec, free: list[FreeParam], obs, n_boot: int = N_BOOT, seed: int = SEED,
                 refit: Callable[[object], float] | None = None) -> None:
        self.obs = obs
        self.spec = spec
        self.refit = refit
        self._reps: list = []  # replicate tables and the null's refitted held-out chi2 on each (shared)
        self.held = _mask_heldout(obs)
        self.r0, self.J = jacobian(spec, free, obs)
        self.pred0 = self.r0  # whitened residual of the null model at the measured table
        rng = np.random.default_rng(seed)
        self.E = rng.standard_normal((len(self.r0), n_boot))
        self.null_held, _ = _heldout_chi2(np.zeros(len(self.r0)), self.J, self.E, self.held)

    def drop_pvalue(self, cand_spec, cand_free: list[FreeParam], observed_drop: float) -> dict:
        """Bootstrap p-value of a candidate's measured held-out chi2 drop ``observed_drop``, and the
        null drop quantiles."""
        r_c, Jc = jacobian(cand_spec, cand_free, self.obs)
        if r_c.shape != self.r0.shape:
            return {"p_boot": 1.0, "null_drop_q99": None}
        # replicate tables are null model + noise: the candidate's whitened residual at them is its
        # residual at the measured table minus the null model's residual there (d = r_c - r_b) + e
        d = r_c - self.r0
        cand_held, _ = _heldout_chi2(d, Jc, self.E, self.held)
        drops = self.null_held - cand_held
        p = (1.0 + float(np.sum(drops >= observed_drop))) / (drops.size + 1.0)
        if not observed_drop >= MIN_TABLE_DROP:
            p = 1.0  # below one row's noise variance: not evidence (MIN_TABLE_DROP)
        return {"p_boot": p, "null_drop_q99": float(np.quantile(drops, 0.99)),
                "null_drop_q999": float(np.quantile(drops, 0.999)), "_lin": (d, Jc, drops)}

    def linear_drop(self, rep, lin: tuple) -> float:
        """The linearised null's drop at replicate table ``rep`` (its whitened noise: the null model's
        residual there), for the candidate of ``lin`` = (d, Jc, drops) from :meth:`drop_pvalue`."""
        e, _, _ = residuals(self.spec, rep, "all")
        d, Jc, _ = lin
        nh, _ = _heldout_chi2(np.zeros(len(e)), self.J, e[:, None], self.held)
        ch, _ = _heldout_chi2(d, Jc, e[:, None], self.held)
        return float(nh[0] - ch[0])

    def _replicate(self, k: int) -> tuple[object, float]:
        """Replicate table k (deterministic: seed NL_SEED, drawn in order) and the null model's
        held-out chi2 refitted on it; shared by every candidate tested against this null."""
        if not self._reps:
            self._rng = np.random.default_rng(NL_SEED)
        while len(self._reps) <= k:
            rep = replicate_tables(self.spec, self.obs, self._rng)
            self._reps.append((rep, float(self.refit(rep))))
        return self._reps[k]

    def nonlinear_check(self, observed_drop: float, refit_cand: Callable[[object], float],
                        n_rep: int = NL_REPLICATES, alpha: float = NL_ALPHA, lin: tuple | None = None,
                        alpha_lin: float | None = None) -> dict:
        """The nonlinear parametric bootstrap of a candidate (module doc): on ``n_rep`` replicate tables
        of the null model with the tables' scatter, the null model and the candidate (``refit_cand``:
        replicate Observations -> the candidate's held-out chi2, fitted as the engine fits it) are both
        refitted; accepted when ``observed_drop`` exceeds the (1 - alpha) quantile of the replicate
        drops, p = (1 + #{drops >= observed}) / (n_rep + 1) <= alpha. Stops at the first replicate
        that rules acceptance out (same decision, fewer fits); ``p_nonlinear`` is then a lower bound.
        With ``lin`` (from :meth:`drop_pvalue`) and ``alpha_lin``, also the linearised null widened by
        the nonlinear refits: its drops times s = the RMS ratio of the positive nonlinear and linearised
        drops on the same replicates (s >= 1), and p_scaled = P(s x linearised drop >= observed) <
        alpha_lin (the Bonferroni level the 19 replicates cannot resolve), when at least NL_MIN_PAIRS
        replicates have a positive linearised drop."""
        if self.refit is None:
            raise ValueError("nonlinear_check needs the null model's refit (TableNull(refit=...))")
        allowed = int(np.floor(alpha * (n_rep + 1) + 1e-9)) - 1  # replicate drops >= observed that still accept
        drops: list[float] = []
        lins: list[float] = []
        above = 0
        for k in range(n_rep):
            rep, null_chi2 = self._replicate(k)
            c = float(refit_cand(rep))
            drops.append(null_chi2 - c if np.isfinite(c) else -np.inf)
            if lin is not None:
                lins.append(self.linear_drop(rep, lin))
            above += drops[-1] >= observed_drop
            if above > allowed:
                break
        p = (1.0 + above) / (n_rep + 1.0)
        accepted = bool(above <= allowed and len(drops) == n_rep)
        out = {"p_nonlinear": p, "nonlinear_replicates": len(drops), "complete": len(drops) == n_rep,
               "nonlinear_drop_max": float(max(drops)) if drops else None}
        li = np.maximum(np.asarray(lins), 0.0)
        if lin is not None and alpha_lin is not None and accepted and np.count_nonzero(li > 0) >= NL_MIN_PAIRS:
            # (fewer positive linearised drops: that null has no spread to widen, e.g. a candidate whose
            # linearised drops are all negative; the replicate test alone decides)
            nl = np.maximum(np.asarray(drops), 0.0)
            scale = max(1.0, float(np.sqrt(np.mean(nl ** 2) / max(np.mean(li ** 2), 1e-300))))
            p_s = (1.0 + float(np.sum(scale * lin[2] >= observed_drop))) / (lin[2].size + 1.0)
            out.update({"nonlinear_scale": scale, "p_scaled": p_s})
            accepted = p_s < alpha_lin
        out["accepted"] = accepted
        return out

    def adequacy_threshold(self, alpha: float) -> float:
        """(1 - alpha) quantile of the null model's held-out chi2 under its own noise model."""
        return float(np.quantile(self.null_held, 1.0 - alpha))

    def heldout_pvalue(self, chi2_held: float) -> float:
        return (1.0 + float(np.sum(self.null_held >= chi2_held))) / (self.null_held.size + 1.0)




def simulate_tables(template: dict, spec, rng: np.random.Generator, out_dir) -> Path:
    """Write a ``mew.recording/1`` of modal tables drawn from ``spec`` (ModelSpec) with the assumed
    table scatter (Gaussian, relative ``TABLE_SIGMA_F_REL`` on f [Hz], ``TABLE_SIGMA_ZETA_REL`` on
    zeta [-]), with the runs, conditions and rows of ``template`` (a recording.json dict whose runs
    carry inline ``modes``; a row without f_hz stays without). For null recordings (the false-alarm
    rate of the acceptance rule on tables: ``benchmarks/diagnose_calib.py``)."""
    import copy
    import json

    from mew.diagnose.data import TABLE_SIGMA_F_REL, TABLE_SIGMA_ZETA_REL
    from mew.diagnose.evaluate import model_modes

    doc = copy.deepcopy(template)
    for run in doc["runs"]:
        ms = [m for m in model_modes(spec, run["condition"], f_max=400.0) if m.kind != "hub"]
        for row in run["modes"]:
            cand = [m for m in ms if m.n == row["n"]]
            if not cand:
                raise MewInputError(f"the model has no mode n = {row['n']} below 400 Hz", where=f"run {run['id']}")
            m = min(cand, key=lambda m: m.f_hz)
            if row.get("f_hz") is not None:
                row["f_hz"] = round(float(m.f_hz * (1 + TABLE_SIGMA_F_REL * rng.standard_normal())), 4)
            if row.get("zeta") is not None:
                row["zeta"] = round(float(m.zeta * (1 + TABLE_SIGMA_ZETA_REL * rng.standard_normal())), 6)
        run["source"] = "simulated: the model's modes with the assumed table scatter (null recording)"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "recording.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return out


__all__ = ["FRF_RULES", "NL_ALPHA", "NL_REPLICATES", "FrfRule", "N_BOOT", "TableNull", "data_type", "jacobian",
           "replicate_tables", "simulate_tables"]
