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

Fitted far from the null. The linearised replicate refit starts from the candidate's fit to the
measured table and its ridge prior holds it within a factor e there; a candidate fitted far from the
null (the paper's tread_damping, c_tread_r = 2372 N s/m^2 against 0) cannot return to the null on a
replicate of it, so every linearised drop is negative (the paper: q99 = -11.8; before the ridge prior,
entry 58, the plain least squares could return, and the same quantile was 3.6) and the linearised
test would pass any positive drop. Then the nonlinear replicates alone set the tail at the Bonferroni
level: their drops taken as s chi2_k (k the term's parameters, the held-out drop of a nested
k-parameter term), s from their RMS (the paper: 19 drops up to 3.2 against 219, p_scaled 1e-178).

Determined by the fit rows (before any bootstrap; ``MIN_TERM_INFORMATION``). A held-out drop is
evidence only if the fit rows chose the term's value: the term must move the fit rows in a direction
the baseline's own parameters cannot, by at least one row's noise variance per factor-e change
(whitened, in the fit's coordinates: the largest singular value of its columns with the baseline's
span projected out, the square root of its profiled Fisher information, at least 1 = the prior
precision of the replicate refits). Otherwise the fit has a valley along which its fit rows do not
change and its held-out rows do, and the engine's multi-start fit stops somewhere along it (the
starts' tie broken at 1e-4 chi2): the held-out drop is drawn, not predicted. The linearised null cannot
follow it (its ridge prior dominates such a direction: this is why it was too narrow), nor could a
19-replicate nonlinear check at the Bonferroni level. Measured on the null acceptances that survived
the nonlinear check: ``hub_mass`` on one hinge count with frequencies only (3 fit rows fitted exactly
by k_r, k_v, EI: information 0, held-out drop 1.3), on four hinge counts with damping only
(information 1e-4 at m = 1.2e4 kg: a heavy hub's n = 1 shift is a c_r, c_v change on the fit rows;
held-out drop 12.7, linearised p 5e-5, widened p 1e-3), against 5-14 for the terms the paper's tables
accept. The rule is a property of the table layout and the term, not of the 168 diagnosed nulls.

Doublets (tables that list both modes of a pair as two rows of the same n). The loader holds out
every other row in order of (n, f), so of two rows of one n the upper is held out. Under the null the
two rows of a degenerate pair differ by scatter only, and the upper one is the larger of two draws:
the held-out rows sit ~0.56 sigma above the model and the fit rows ~0.56 sigma below it (order
statistics of two normals), so a term that separates the rows of a pair (``discrete_hinges``, any
split) "predicts" held-out rows the baseline fitted on the lower ones cannot. Replicates that keep the
draw's row unsorted do not have that bias: both nulls (the linearised one and the replicate tables of
the nonlinear check) now sort each replicate's modes of one n onto the rows in their measured order,
as the loader did with the measured table (``_sorted_doublet_noise``, :func:`replicate_tables`).

Adequacy of tables: the held-out chi2 of the final model against the (1 - alpha) quantile of the
same linearised null (the held-out rows carry the refit's parameter error: their chi2 has mean
n_h + tr(J_h (J_f^T J_f)^-1 J_h^T), above the n_h of a plain chi2 band). Where that would flag, the
threshold is widened by the final model's own refits (as the candidates' null, above): refitted on the
``NL_REPLICATES`` replicate tables as the engine fits it, s = RMS(refitted held-out chi2) / RMS(linearised
one on the same replicates), s >= 1, threshold s q. Why: on the four-hinge-count layouts the fit rows
leave a direction almost free (singular value 0.07 of 5 on a damping-only table) that the bounded
nonlinear fit moves and the linearisation (ridge or not) does not follow: on synth null 31007, 60 refits
gave a held-out chi2 of mean 23.0 against the linearised null's 15.5, 6 of 60 above its 99 % point
(docs/DECISIONS.md 74). It can only raise the threshold, so it runs only where the linearised one flags.

Measured on both generators (``benchmarks/dtypes.py --part tables``, full engine, machine shared): 168
null tables (84 harmonic-model, 84 FE-ring, 14 per layout in six layouts: 4 hinge counts or one, f
and/or zeta, one row per harmonic or both modes of each pair): adequacy flag 3 of 168 (one-sided 95 %
bound 4.6 %), a term accepted 11 of 168 with the linearised test alone (6.5 %, bound 10.6 %), 7 of 168
with the nonlinear check (4.2 %, one-sided 95 % bound 7.7 %: hub_mass 5, discrete_hinges 2; re-scored:
``benchmarks/dtypes.py --rescore``, results/dtypes_tables_rescored.json); effects the library lacks
flagged in 13 of 18 tables listing both modes of each pair and 5 of 42 (4 before the check) with one row per harmonic (a
local defect is refitted away by the baseline's stiffnesses there; a hinge loss is mostly not seen).
With the fit-row determination, the doublet replicates and the chi2 tail (above), on 300 FRESH nulls
(seeds 30000-30024, never used to derive those rules; results/dtypes_tables_fresh*.json): a term
accepted synth 0 of 150 (one-sided 95 % bound 2.0 %), FE 1 of 150 (3.1 %); adequacy flag synth 0 of 150,
FE 5 of 150 (6.9 %), together 5 of 300 (3.5 %) -- the six layouts of a seed then shared their scatter
draws (three of the five were one draw of FE seed 30013); with independent scatter and the widened
adequacy threshold, on 300 further fresh nulls (31000-31024): synth 0 of 150 (2.0 %), FE 3 of 150 (5.1 %),
together 3 of 300 (2.6 %; DECISIONS 74); effects the library lacks (same seeds as before)
flagged 5 of 42 with one row per harmonic (where a local defect is first-order a uniform change:
:func:`table_blind_to_local_defects`) and 11 of 18 doublet tables (9 of 9 whose splits have a
noncentrality >= 72, 2 of 6 at 24-30, 0 of 3 at 9: docs/DECISIONS.md 68).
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
from scipy.stats import chi2 as chi2_dist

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
#: a table candidate is testable only when its own parameters are determined by the fit rows: the
#: largest singular value of their whitened columns, the baseline's span projected out, at least this
#: (a factor-e move of the term costs one row's noise variance on the fit rows; the prior precision
#: 1 / RIDGE_PRIOR^2 of the replicate refits): module doc, "Determined by the fit rows"
MIN_TERM_INFORMATION = 1.0 / RIDGE_PRIOR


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
#: sensor gains are profiled on FRF files and their line noise is estimated by
#: mew.diagnose.noise.difference_variance (docs/DECISIONS.md 78; benchmarks/dtypes.py --part frf,
#: 8 sensors, 1 s, 3 hits, milder level, fresh seeds 43000-43139, results/dtypes_frf_diffnoise*.json):
#: 0 of 140 nulls of either generator above it (Wilson 95 % 0-2.7 %; FE ratios 0.82-0.97 of the band
#: edge, synth 0.83-0.99), so each generator's nulls set an allowance of 1 for the other; effects
#: the library lacks flagged (ratios 5.4-1420; the removed damping, the closest, 5.4-5.9). With the
#: former roughness estimate (3-4 times the line noise near the modes) the nulls sat at 0.32-0.47
#: and the removed damping at 1.27-1.52. Before the gains (off on FRF files) the FE nulls set 1.09.
#: Shaker runs fall under "frf" too; their gains are not profiled yet (mew.diagnose.nuisance).
FRF_RULES: dict[str, FrfRule] = {
    "time_history": FrfRule(40.0, 0.05, 1.0, "floors: no null of either generator near them; adequacy: the plain "
                            "99 % band, <= 5 % of the nulls of each generator above it (benchmarks/adequacy.py)"),
    "frf": FrfRule(40.0, 0.05, 1.0, "floors as time_history; adequacy: the plain 99 % band, the allowance the "
                   "nulls of each generator exported as analyser FRF files (H1 + coherence, sensor gains profiled, "
                   "line noise from 6th differences) set for the other (0 of 140 FE, 0 of 140 synth above it; "
                   "the effects the library lacks flagged): benchmarks/dtypes.py --part frf"),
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
        # rows of one harmonic (a listed doublet) carry their modes in order of frequency, as a table
        # lists them and as the loader assigns the held-out rows (mew.diagnose.data.modal_obs: every other
        # row in order of (n, f)): the replicate's modes are sorted within each such group onto the rows
        # in their measured order, so its held-out row is again the upper one (module doc, "Doublets")
        for idx in _same_n_groups(o):
            drawn = sorted(((rows[i].f_hz, rows[i].zeta) for i in idx), key=lambda t: t[0])
            for i, (f, z) in zip(idx, drawn):
                rows[i] = replace(rows[i], f_hz=f, zeta=z)
        rep.modal.append(replace(o, rows=rows))
    return rep


def _same_n_groups(o) -> list[list[int]]:
    """Indices of the rows of modal-table run ``o`` that share a harmonic n (two or more, each with a
    frequency), per n in order of their measured frequency."""
    by_n: dict[int, list[int]] = {}
    for i, row in enumerate(o.rows):
        if row.n is not None and row.f_hz is not None:
            by_n.setdefault(row.n, []).append(i)
    return [sorted(v, key=lambda i: o.rows[i].f_hz) for v in by_n.values() if len(v) > 1]


def _sorted_doublet_noise(spec, obs, E: np.ndarray) -> np.ndarray:
    """The whitened replicate noise ``E`` (components x replicates, in the order of
    ``residuals(spec, obs, 'all')``) with the rows of each same-n group carrying their drawn modes in
    order of frequency (as :func:`replicate_tables`): replicate values y = m (1 + sigma e) of the null's
    paired modes m, sorted onto the rows in measured order, whitened as the residual is, (y - m) / (sigma y).
    The damping components follow their rows (their offset between the two modes of a pair neglected:
    the null's doublets are degenerate or split by far more than the scatter)."""
    from mew.diagnose.fit import _predict_modal

    E = E.copy()
    k = 0
    for o in obs.modal:
        comp_f: dict[int, int] = {}
        comp_z: dict[int, int] = {}
        for i, row in enumerate(o.rows):
            if row.f_hz is not None:
                comp_f[i] = k
                k += 1
            if row.zeta is not None and row.zeta > 0:
                comp_z[i] = k
                k += 1
        groups = _same_n_groups(o)
        if not groups:
            continue
        paired = _predict_modal(spec, o)
        for idx in groups:
            if any(paired[i] is None for i in idx):
                continue
            m = np.array([paired[i].f_hz for i in idx])[:, None]
            cf = [comp_f[i] for i in idx]
            y = m * (1.0 + o.sigma_f_rel * E[cf])
            order = np.argsort(y, axis=0, kind="stable")
            ys = np.take_along_axis(y, order, axis=0)
            E[cf] = (ys - m) / (o.sigma_f_rel * ys)
            if all(i in comp_z for i in idx):
                cz = [comp_z[i] for i in idx]
                E[cz] = np.take_along_axis(E[cz], order, axis=0)
    return E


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
        self.free_names = {p.name for p in free}
        self.pred0 = self.r0  # whitened residual of the null model at the measured table
        rng = np.random.default_rng(seed)
        self.E = _sorted_doublet_noise(spec, obs, rng.standard_normal((len(self.r0), n_boot)))
        self.null_held, _ = _heldout_chi2(np.zeros(len(self.r0)), self.J, self.E, self.held)
        #: the adequacy null's widening by the nonlinear refits (1: not widened; adequacy_threshold)
        self.adequacy_scale = 1.0

    def drop_pvalue(self, cand_spec, cand_free: list[FreeParam], observed_drop: float) -> dict:
        """Bootstrap p-value of a candidate's measured held-out chi2 drop ``observed_drop``, and the
        null drop quantiles."""
        r_c, Jc = jacobian(cand_spec, cand_free, self.obs)
        if r_c.shape != self.r0.shape:
            return {"p_boot": 1.0, "null_drop_q99": None}
        # replicate tables are null model + noise: the candidate's whitened residual at them is its
        # residual at the measured table minus the null model's residual there (d = r_c - r_b) + e
        d = r_c - self.r0
        info = self.term_information(Jc, cand_free)
        cand_held, _ = _heldout_chi2(d, Jc, self.E, self.held)
        drops = self.null_held - cand_held
        p = (1.0 + float(np.sum(drops >= observed_drop))) / (drops.size + 1.0)
        if not observed_drop >= MIN_TABLE_DROP:
            p = 1.0  # below one row's noise variance: not evidence (MIN_TABLE_DROP)
        determined = not info or max(info) >= MIN_TERM_INFORMATION
        if not determined:
            p = 1.0  # the fit rows do not determine the term: its held-out drop is no prediction (module doc)
        return {"p_boot": p, "null_drop_q99": float(np.quantile(drops, 0.99)), "term_information": info,
                "determined": determined,
                "null_drop_q999": float(np.quantile(drops, 0.999)), "_lin": (d, Jc, drops, max(len(info), 1))}

    def term_information(self, Jc: np.ndarray, cand_free: list[FreeParam]) -> list[float]:
        """Singular values (whitened, per unit move in the fit's coordinates) of the candidate's own
        parameters' columns on the fit rows after projecting out the span of the baseline's columns
        (the null's free parameters, at the candidate's fit): the square roots of the profiled Fisher
        information of the term's parameters on the fit rows, largest first."""
        fitr = ~self.held
        new = np.array([p.name not in self.free_names for p in cand_free], dtype=bool)
        if not new.any():
            return []
        Jn, Jb = Jc[fitr][:, new], Jc[fitr][:, ~new]
        if Jb.shape[1]:
            U, s, _ = np.linalg.svd(Jb, full_matrices=False)
            Q = U[:, : int(np.sum(s > 1e-9 * max(s.max(), 1e-300)))]
            Jn = Jn - Q @ (Q.T @ Jn)
        return [float(v) for v in np.linalg.svd(Jn, compute_uv=False)]

    def linear_drop(self, rep, lin: tuple) -> float:
        """The linearised null's drop at replicate table ``rep`` (its whitened noise: the null model's
        residual there), for the candidate of ``lin`` = (d, Jc, drops) from :meth:`drop_pvalue`."""
        e, _, _ = residuals(self.spec, rep, "all")
        d, Jc = lin[0], lin[1]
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
        elif lin is not None and alpha_lin is not None and accepted:
            # the linearised null has no spread to widen: its drops are (nearly) all negative, the
            # candidate's linearised refit cannot return to the null (fitted far from it in its own
            # coordinates, where the ridge holds it: module doc, "Fitted far from the null"). The tail at
            # the Bonferroni level then comes from the nonlinear drops alone, as a nested k-parameter term's
            # scaled chi2_k: s chi2_k with s = RMS(positive nonlinear drops) / RMS(chi2_k)
            k = int(lin[3]) if len(lin) > 3 else 1
            nl = np.maximum(np.asarray(drops), 0.0)
            scale = float(np.sqrt(np.mean(nl ** 2) / (k * k + 2.0 * k)))
            p_s = float(chi2_dist.sf(observed_drop / scale, k)) if scale > 0 else 0.0
            out.update({"nonlinear_scale_chi2": scale, "p_scaled": p_s, "scaled_shape": f"chi2_{k}"})
            accepted = p_s < alpha_lin
        out["accepted"] = accepted
        return out

    def adequacy_threshold(self, alpha: float, chi2_held: float | None = None) -> float:
        """(1 - alpha) quantile of the null model's held-out chi2 under its own noise model (linearised).
        With ``chi2_held`` (the measured held-out chi2) above it and a ``refit``: the linearised null
        WIDENED by the nonlinear refits, s q (s = RMS ratio of the refitted and the linearised held-out
        chi2 on the same ``NL_REPLICATES`` replicate tables, s >= 1; module doc, "Adequacy of tables"):
        can only raise the threshold, so it is run only where the linearised one would flag."""
        thr = float(np.quantile(self.null_held, 1.0 - alpha))
        if chi2_held is None or self.refit is None or not chi2_held > thr:
            return thr
        nl, li = [], []
        for k in range(NL_REPLICATES):
            rep, held_chi2 = self._replicate(k)
            e, _, _ = residuals(self.spec, rep, "all")
            nh, _ = _heldout_chi2(np.zeros(len(e)), self.J, e[:, None], self.held)
            if np.isfinite(held_chi2):
                nl.append(held_chi2)
                li.append(float(nh[0]))
        if len(nl) >= NL_MIN_PAIRS:
            self.adequacy_scale = max(1.0, float(np.sqrt(np.mean(np.square(nl)) / max(np.mean(np.square(li)), 1e-300))))
        return self.adequacy_scale * thr

    def heldout_pvalue(self, chi2_held: float) -> float:
        """P(null held-out chi2 >= chi2_held), the linearised null times ``adequacy_scale`` (1 unless
        :meth:`adequacy_threshold` widened it)."""
        return (1.0 + float(np.sum(self.adequacy_scale * self.null_held >= chi2_held))) / (self.null_held.size + 1.0)




def table_blind_to_local_defects(obs) -> list[str]:
    """What a modal table of one mode per harmonic cannot tell apart: a local defect of the ring from a
    uniform change of the baseline (one line, for ``cannot_tell_apart``), when every modal-table run
    lists at most one mode of each n. To first order a local change of the foundation, of EI or of
    the ring's mass over a stretch moves the mean of each split pair exactly as the same change spread
    uniformly round the ring (the trace of its 2x2 block), and its split is first order too but shows
    only in the pair's second mode; for a narrow stretch even the lowest mode alone is a uniform k_r
    change (tests/test_defect_pair_mean.py). Empty when a run lists both modes of some pair."""
    if not obs.modal or obs.frf:
        return []
    for o in obs.modal:
        ns = [r.n for r in o.rows if r.n is not None and r.f_hz is not None]
        if len(ns) != len(set(ns)):
            return []
    return ["a local defect of the ring (a stretch of damaged foundation, a crack, a lumped mass) and a uniform "
            "change of k_r, k_v, EI or the ring's mass: the tables list one mode per harmonic, and to first order a "
            "local defect moves the mean of each split pair as the uniform change does; its split shows only "
            "when both modes of a pair are listed (a 30 deg stretch with 30 % of the foundation lost, n = 1 down "
            "21 %, leaves 0.26 % rms on n = 1..6 after k_r, k_v, EI are refitted, against the 1 % table scatter)"]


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


__all__ = ["FRF_RULES", "MIN_TERM_INFORMATION", "NL_ALPHA", "NL_REPLICATES", "FrfRule", "N_BOOT", "TableNull", "data_type", "jacobian",
           "replicate_tables", "simulate_tables", "table_blind_to_local_defects"]
