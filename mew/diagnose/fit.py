"""Weighted least-squares fit of a model's parameters to measured FRFs and modal tables.

Residuals: for FRF runs the whitened complex residual (H_meas - H_model) / sigma (Re and Im stacked)
on the selected lines of each run (:mod:`mew.diagnose.data`); for modal-table runs
(f_meas - f_model) / (s_f f_meas) and (zeta_meas - zeta_model) / (s_z zeta_meas) with the assumed
table scatter s_f, s_z. Both are divided by sqrt of the noise model's chi^2 inflation, so that a model
consistent with the noise has chi2/dof = 1.

Parameters: positive ones are fitted in log(p / p0), signed ones (k_v, c_v, hinge_offset_deg) in
(p - p0) / scale; bounds in the same coordinates. ``scipy.optimize.least_squares`` (trf, few
evaluations) with the analytic Jacobian of :mod:`mew.diagnose.jacobian` for matrix-based runs (2-point
differences, the former route, for loaded runs, the tension-only hinges' hit response and tables;
``ANALYTIC_JACOBIAN = False`` restores them everywhere); the covariance is (J^T J)^-1 chi2/dof at the
solution, mapped back to the parameters (sigma_p = p sigma_x for log parameters). Starts: the best by
one evaluation each, grouped starts chosen separably (:func:`_choose_start`).
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from mew.diagnose.evaluate import (
    ModelSpec,
    _spec_key,
    get_value,
    pair_rows,
    predict_frf,
    run_system,
    with_values,
)
from mew.diagnose.nuisance import GainTie, n_prior_rows, whitened_residual
from mew.errors import MewInputError, MewPhysicsError

SIGNED = ("k_v", "c_v", "hinge_offset_deg")


@dataclass(frozen=True)
class FreeParam:
    """A parameter to fit: ``name`` (WheelParams field or ``sensor_mass`` / ``sensor_mass:<sensor>``),
    bounds [lo, hi] in the parameter's unit, optional start ``x0`` (None: the model's value),
    ``log`` (None: log unless the name is signed), ``scale`` for linear parameters."""

    name: str
    lo: float
    hi: float
    x0: float | None = None
    log: bool | None = None
    scale: float | None = None

    def is_log(self) -> bool:
        return self.log if self.log is not None else self.name not in SIGNED and self.lo > 0


@dataclass
class FitResult:
    spec: ModelSpec
    values: dict[str, float]
    sigma: dict[str, float]
    covariance: np.ndarray
    names: list[str]
    chi2: float
    n: int
    dof: int
    error: float  # normalised FRF error on the data used (see noise.ERROR_MEASURE); nan without FRFs
    nfev: int
    success: bool
    message: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def k(self) -> int:
        return len(self.names)

    def bic(self) -> float:
        """n ln(chi2/n) + k ln n on the fitted data."""
        n = max(self.n, 1)
        return float(n * np.log(max(self.chi2, 1e-300) / n) + self.k * np.log(n))


def _one_blas_thread():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _select(obs, part: str):
    if part == "all":
        return np.ones(len(obs.freq), dtype=bool)
    return obs.heldout if part == "heldout" else ~obs.heldout


#: residual evaluations so far (every call of :func:`residuals`; the round logs' cost counts)
EVALUATIONS = 0


def residuals(spec: ModelSpec, obs, part: str = "all", runs=None, blocks: list | None = None,
              keep: dict | None = None) -> tuple[np.ndarray, float, float]:
    """(whitened residual vector, numerator, denominator of the normalised error) on ``part`` ('all',
    'fit' or 'heldout') of the runs (ids) given (all when None). The error is the FRF one
    (noise.ERROR_MEASURE) when there are FRF runs, else the mean squared relative error of the
    tabulated frequencies and damping ratios (also 0 = perfect, 1 = predicting zero). ``blocks``: a
    list to which every FRF run with >= 2 selected lines appends (r complex (channels, lines), lines
    [Hz], line spacing [Hz]), what :func:`lag_correlation_factor` reads (:func:`score` takes the
    correlation factor from the same evaluation instead of predicting the FRFs again). ``keep``: a
    dict that receives, per FRF run id, (model FRF, profiled residual, common gain, prior rows, the pass's
    GainTie, lines) at the selected lines (what the analytic Jacobian at the same point reads,
    mew.diagnose.jacobian)."""
    global EVALUATIONS
    EVALUATIONS += 1
    out, num, den = [], 0.0, 0.0
    num_m, den_m = 0.0, 0.0
    tie = GainTie(obs.frf)  # a hammer's runs share its calibration (mew.diagnose.nuisance)
    for o in obs.frf:
        if runs is not None and o.run_id not in runs:
            continue
        m = _select(o, part)
        if not np.any(m):
            continue
        Hm = predict_frf(spec, o, o.freq[m])
        d = o.H[:, m] - Hm
        r, _p, _g, prior = whitened_residual(o, Hm, m, tie=tie)  # nuisance terms profiled out (mew.diagnose.nuisance)
        out += [r.real.ravel(), r.imag.ravel(), prior]
        if keep is not None:
            keep[o.run_id] = (Hm, r, _g, prior, tie, o.freq[m])
        if blocks is not None and np.sum(m) >= 2:
            blocks.append((r, o.freq[m], float(np.median(np.diff(o.freq))) if len(o.freq) > 1 else 1.0))
        num += float(np.sum(np.abs(d) ** 2))
        den += float(np.sum(np.abs(o.H[:, m]) ** 2))
    for o in obs.modal:
        if runs is not None and o.run_id not in runs:
            continue
        paired = _predict_modal(spec, o)
        rr = []
        for row, mm in zip(o.rows, paired):
            if part != "all" and row.heldout != (part == "heldout"):
                continue
            if mm is None:  # nothing to pair with: a fixed large residual (keeps the vector length)
                rr += [100.0] * ((row.f_hz is not None) + (row.zeta is not None and row.zeta > 0))
                continue
            if row.f_hz is not None:
                rr.append((row.f_hz - mm.f_hz) / (o.sigma_f_rel * row.f_hz))
                num_m += ((row.f_hz - mm.f_hz) / row.f_hz) ** 2
                den_m += 1
            if row.zeta is not None and row.zeta > 0:
                rr.append((row.zeta - mm.zeta) / (o.sigma_zeta_rel * row.zeta))
                num_m += ((row.zeta - mm.zeta) / row.zeta) ** 2
                den_m += 1
        out.append(np.asarray(rr, dtype=float))
    v = np.concatenate(out) if out else np.zeros(0)
    if den == 0:
        num, den = num_m, den_m
    return v, num, den


@dataclass(frozen=True)
class _Freq:
    """A mode as the table residuals and the prefit use it: frequency [Hz], zeta [-], harmonic n,
    kind ``"hub"`` or ``"ring"`` (the ring's modes, torsion included)."""

    f_hz: float
    zeta: float
    n: int
    kind: str


def _kept_modes(system, s: np.ndarray, V: np.ndarray, f_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`fast_modes` keeps of an eigen-solution (s, positions V): the indices into s, the
    harmonic n and the hub flag of each (an unstable model refused)."""
    from mew.modes import RIGID_HZ

    scale = max(1.0, float(np.max(np.abs(s))) if s.size else 1.0)
    rigid = np.abs(s) < 2 * np.pi * RIGID_HZ
    hysteretic = np.iscomplexobj(system.K)
    mirror = hysteretic & (s.imag < 0) & ~rigid
    bad = (s.real > 1e-9 * scale) & ~rigid & ~mirror
    if np.any(bad):
        sj = s[bad][0]
        raise MewPhysicsError(f"unstable mode: eigenvalue s = {sj:.4g} rad/s (growth rate {sj.real:.3g} 1/s, "
                              f"|s|/2pi = {abs(sj) / (2 * np.pi):.3g} Hz); a time-domain run would diverge")
    idx = np.flatnonzero(~rigid & (s.imag > 0) & (s.imag / (2 * np.pi) <= f_max))
    if idx.size == 0:
        return idx, np.zeros(0, dtype=int), np.zeros(0, dtype=bool)
    Vk = V[:, idx]
    b = system.basis
    nr = b.n_ring
    E = np.abs(Vk) ** 2 * np.real(np.diag(system.M))[:, None]
    onehot = np.zeros((b.n_max + 1, nr))
    onehot[b.harmonics, np.arange(nr)] = 1.0
    per_n = onehot @ E[:nr]
    return idx, np.argmax(per_n, axis=0), E[nr:].sum(axis=0) > per_n.max(axis=0)


def fast_modes(spec: ModelSpec, condition: dict, f_max: float = 300.0) -> list[_Freq]:
    """The modes of :func:`mew.diagnose.evaluate.model_modes` (dense eigen-solution, rigid modes
    dropped, an unstable model refused) with only what the tables and the prefit need: the harmonic
    n and the hub/ring split are classified for all modes at once (the energy argument of
    ``mew.modes._label``, vectorised) instead of per mode, the shapes are not normalised. Written
    here because the per-mode labelling was ~25 % of a modal-table diagnosis (profiled)."""
    from mew.diagnose.evaluate import per_system

    system = run_system(spec, condition)
    s, V = per_system(system, "modes", _dense_eigen)
    idx, n, hub = _kept_modes(system, s, V, f_max)
    if idx.size == 0:
        return []
    out = [_Freq(float(sj.imag / (2 * np.pi)), float(-sj.real / abs(sj)), int(nj), "hub" if h else "ring")
           for sj, nj, h in zip(s[idx], n, hub)]
    out.sort(key=lambda m: (m.f_hz, m.n))
    return out


def _dense_eigen(system) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mew.modes.eigenvalues` (``dense``: the constraints eliminated, q = N z) with the
    eigen-solution block by block (:func:`mew.diagnose.evaluate.block_eig`)."""
    from mew.diagnose.evaluate import block_eig, per_system
    from mew.modes import null_basis

    if system.contact is None:
        # no constraints: N = I, so N^T X N = X and N V = V exactly; the modal prefit's Jacobian takes the
        # same eigen-solution of the same system (its full eigenvectors): solved once for both
        s, V = per_system(system, "modes_full", _full_eigen)
        return s, V[: system.size]
    N = null_basis(system)
    M, C, K = (N.T @ X @ N for X in (system.M, system.C, system.K))
    s, V = block_eig(M, C, K)
    return s, N @ V[: N.shape[1]]


def _full_eigen(system) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues and full first-order eigenvectors (2n, 2n) of the assembled M, C, K (no hub suspension,
    no constraints): what the modal prefit's Jacobian perturbs (``per_system`` tag ``"modes_full"``)."""
    from mew.diagnose.modal_cache import block_eig

    return block_eig(system.M, system.C, system.K)


def _predict_modal(spec: ModelSpec, o) -> list:
    """:func:`mew.diagnose.evaluate.predict_modal` on :func:`fast_modes`."""
    fmax = max([r.f_hz for r in o.rows if r.f_hz is not None] + [250.0]) * 1.5
    return pair_rows(o.rows, fast_modes(spec, o.condition, f_max=fmax))


def count_residuals(obs, part: str = "all") -> int:
    """Length of the residual vector of ``residuals`` on ``part`` (independent of the model)."""
    n = 0
    for o in obs.frf:
        lines = int(np.sum(_select(o, part)))
        if lines:
            n += 2 * len(o.channels) * lines + n_prior_rows(len(o.channels), lines)
    for o in obs.modal:
        for row in o.rows:
            if part != "all" and row.heldout != (part == "heldout"):
                continue
            n += (row.f_hz is not None) + (row.zeta is not None and row.zeta > 0)
    return n


def _to_x(p: FreeParam, v: float, v0: float) -> float:
    if p.is_log():
        return float(np.log(max(v, 1e-300) / v0))
    return float((v - v0) / _scale(p, v0))


def _from_x(p: FreeParam, x: float, v0: float) -> float:
    return float(v0 * np.exp(x)) if p.is_log() else float(v0 + x * _scale(p, v0))


def _scale(p: FreeParam, v0: float) -> float:
    if p.scale is not None:
        return p.scale
    return abs(v0) if v0 != 0 else max(abs(p.hi - p.lo) / 10, 1e-12)


def modal_prefit_residuals(spec: ModelSpec, obs, measured: dict) -> np.ndarray:
    """Relative distance (in 1 % units) of every measured mode frequency to the nearest model mode
    of its run: a smooth, wide-basin objective that brings a model into the FRF fit's basin when a
    term moves peaks by more than their bandwidth."""
    out = []
    for o in obs.frf:
        fs = measured.get(o.run_id) or []
        if not fs:
            continue
        fm = np.array([m.f_hz for m in fast_modes(spec, o.condition, f_max=max(fs) * 1.3) if m.kind != "hub"])
        if fm.size == 0:
            out.append(np.full(len(fs), 100.0))
            continue
        out.append(np.array([np.min(np.abs(fm - f)) / (0.01 * f) for f in fs]))
    return np.concatenate(out) if out else np.zeros(0)


#: relative step of the finite-difference Jacobian columns (scipy's 2-point rule), where they remain
DIFF_STEP = 1e-3
#: False: every fit takes scipy's 2-point Jacobian (the route before the analytic one; tests, benchmarks)
ANALYTIC_JACOBIAN = True


def _fd_step(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """scipy's 2-point step: DIFF_STEP sign(x) max(1, |x|), reversed where it would leave the bounds."""
    h = DIFF_STEP * np.where(x >= 0, 1.0, -1.0) * np.maximum(1.0, np.abs(x))
    out = (x + h < lo) | (x + h > hi)
    h[out] = -h[out]
    return (x + h) - x


def _forward_differences(fun, x: np.ndarray, r0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The whole Jacobian (rows, params) of ``fun`` at ``x`` (``r0 = fun(x)``) by scipy's 2-point rule
    with :func:`_fd_step`: what a fit falls back to when its analytic route cannot be taken."""
    h = _fd_step(x, lo, hi)
    J = np.empty((len(r0), len(x)))
    for i in range(len(x)):
        xi = np.array(x, dtype=float)
        xi[i] += h[i]
        J[:, i] = (fun(xi) - r0) / h[i]
    return J


def _run_rows(obs, part: str) -> list[tuple[object, slice, bool]]:
    """(run, its rows in the vector of :func:`residuals`, whether it is an FRF run) for every run
    with rows on ``part``."""
    out, k = [], 0
    for o in obs.frf:
        lines = int(np.sum(_select(o, part)))
        if lines:
            n = 2 * len(o.channels) * lines + n_prior_rows(len(o.channels), lines)
            out.append((o, slice(k, k + n), True))
            k += n
    for o in obs.modal:
        n = sum((row.f_hz is not None) + (row.zeta is not None and row.zeta > 0) for row in o.rows
                if part == "all" or row.heldout == (part == "heldout"))
        out.append((o, slice(k, k + n), False))
        k += n
    return out


def _jacobian_for(free, ref, lo, hi, model, evaluate, fun, obs, part, sensor_angles, spec, x0, kept=None):
    """The ``jac`` of the fit's least squares: a callable assembling the Jacobian run by run, analytic
    where the run's model is matrix-based (:mod:`mew.diagnose.jacobian`), 2-point finite differences
    (the same rule as scipy's) elsewhere; ``"2-point"`` itself when no run of the start model is
    analytic (loaded runs, the tension-only hinges' hit response, tables: nothing changes there)."""
    from mew.diagnose import jacobian as JA
    from mew.diagnose import modal_cache as MC
    from mew.diagnose import slack_jacobian as SJ

    if not ANALYTIC_JACOBIAN:
        return "2-point"
    try:
        s0 = model(x0)
        if not any(JA.analytic_run(s0, o) or (SJ.SLACK_TANGENT and SJ.slack_run(s0, o))
                   for o in obs.frf if np.any(_select(o, part))):
            return "2-point"
    except (MewInputError, MewPhysicsError, np.linalg.LinAlgError, ValueError):
        return "2-point"
    rows = _run_rows(obs, part)

    def fd_columns(x, r0, o, sl, kept_o=None):
        h = _fd_step(x, lo, hi)
        cols = np.empty((sl.stop - sl.start, len(x)))
        ref_id = JA.tie_reference(o, kept_o)  # a tied run is re-solved after its reference (its rows last)
        runs = {o.run_id} if ref_id is None else {ref_id, o.run_id}
        for i in range(len(x)):
            xi = np.array(x, dtype=float)
            xi[i] += h[i]
            try:
                ri = residuals(model(xi), obs, part, runs=runs)[0][-(sl.stop - sl.start):]
            except (MewInputError, MewPhysicsError, np.linalg.LinAlgError, ValueError):
                ri = fun(xi)[sl]
            cols[:, i] = (ri - r0[sl]) / h[i]
        return cols

    def jac(x, *_args):
        x = np.asarray(x, dtype=float)
        r0 = fun(x)
        try:
            spec_x = model(x)
            evaluate(x)
        except (MewInputError, MewPhysicsError, np.linalg.LinAlgError, ValueError):
            return _forward_differences(fun, x, r0, lo, hi)
        vals = {p.name: _from_x(p, xi, ref[p.name]) for p, xi in zip(free, x)}
        here = (kept or {}).get(x.tobytes(), {})
        dmats: dict[tuple, list | None] = {}
        ties: dict = {}  # a gain tie's reference leaves its gains' derivative here for its tied runs
        J = np.empty((len(r0), len(x)))
        for o, sl, is_frf in rows:
            block, why = None, "not matrix-based"
            if is_frf and JA.analytic_run(spec_x, o):
                why = "derivative couples blocks or assembly changed"
                frame = o.channels[0].frame if o.channels else "ring"
                key = (repr(o.condition.get("hinges", spec.params.hinges)), repr(o.condition.get("speed_kmh", 0.0)),
                       repr(o.condition.get("load_n", 0.0)), repr(o.condition.get("support", "free")), frame)
                if key not in dmats:
                    system = run_system(spec_x, o.condition, sensor_frame=frame)
                    base = MC.suspended_matrices(system)[:3]
                    dm: list | None = []
                    for p in free:
                        v = vals[p.name]
                        dp_dx = v if p.is_log() else _scale(p, ref[p.name])
                        d = JA.matrix_derivatives(lambda pv, p=p: with_values(spec, {**vals, p.name: pv}, sensor_angles),
                                                  v, dp_dx, o.condition, frame, JA.ASSEMBLY_STEP * abs(dp_dx),
                                                  base=base, linear=p.name in JA.LINEAR)
                        if d is None:
                            dm = None
                            break
                        dm.append(d)
                    dmats[key] = None if dm is None else JA.modal_blocks(system, dm)
                if dmats[key] is not None:
                    why = "rank-deficient nuisance or non-finite derivative"
                    block = JA.frf_block_jacobian(spec_x, o, _select(o, part), dmats[key], here.get(o.run_id),
                                                     ties)
            elif is_frf and SJ.SLACK_TANGENT and SJ.slack_run(spec_x, o):
                # the tension-only hit response: every column from one frozen-set marching (slack_jacobian)
                why = "slack frozen-set marching not applicable"
                members = []
                for p in free:
                    v = vals[p.name]
                    dp_dx = v if p.is_log() else _scale(p, ref[p.name])
                    h = SJ.STEP * abs(dp_dx) * (1.0 if v + SJ.STEP * abs(dp_dx) <= p.hi else -1.0)
                    members.append((with_values(spec, {**vals, p.name: v + h}, sensor_angles), dp_dx / h))
                try:
                    block = SJ.slack_block(spec_x, o, _select(o, part), members, here.get(o.run_id), ties)
                except (MewInputError, MewPhysicsError, np.linalg.LinAlgError, ValueError):
                    block = None
                if block is not None and block.shape == (sl.stop - sl.start, len(x)):
                    J[sl] = block
                    JA.BLOCKS["slack frozen-set"] += 1
                    continue
            if block is not None and block.shape == (sl.stop - sl.start, len(x)):
                J[sl] = block
                JA.BLOCKS["analytic"] += 1
            else:
                J[sl] = fd_columns(x, r0, o, sl, here.get(o.run_id))
                JA.BLOCKS[f"finite differences: {why}"] += 1
        return J

    return jac


#: True: starts given as groups (``start_grid``) are chosen group head first (:func:`_choose_start`);
#: False: every start evaluated (the choice before; benchmarks/diagnose_rows.py --audit-starts)
SEPARABLE_STARTS = True
#: a list: every grouped start choice appends what the separable rule would choose against the full
#: search (which is then used): {"starts", "full", "separable", "cost_ratio"} (benchmarks only)
START_AUDIT: list | None = None


#: separable start choice: the stiffness variations of this many best group heads are evaluated
SEPARABLE_TOP = 2


def _separable_seen(heads: list[int], cost, group: int, n: int) -> list[int]:
    """The starts the separable rule evaluates after the group heads: the other members of the
    SEPARABLE_TOP best groups (by their head's cost)."""
    best = sorted(heads[1:], key=cost)[:SEPARABLE_TOP]
    return [i for b in best for i in range(b + 1, min(b + group, n))]


def _choose_start(cands: list[np.ndarray], fun, group: int) -> int:
    """Index of the start of least cost. ``group`` > 0: ``cands[1:]`` come in consecutive groups of
    that many (a candidate's own start, then its stiffness variations: engine._grid_starts); with
    SEPARABLE_STARTS only the first of each group is evaluated, then the rest of the SEPARABLE_TOP
    best groups' (1 + groups + 2 (group - 1) evaluations instead of 1 + groups x group: 25 instead
    of 81 for the 16 starts of slack_hinges), else all of them."""
    heads = [0] + list(range(1, len(cands), group)) if group > 0 else list(range(len(cands)))
    if group > 0 and SEPARABLE_STARTS and START_AUDIT is None:
        cost = {i: float(np.sum(fun(cands[i]) ** 2)) for i in heads}
        for i in _separable_seen(heads, cost.__getitem__, group, len(cands)):
            cost[i] = float(np.sum(fun(cands[i]) ** 2))
        return min(cost, key=lambda i: cost[i])
    costs = [float(np.sum(fun(c) ** 2)) for c in cands]
    full = int(np.argmin(costs))
    if group > 0 and START_AUDIT is not None:
        seen = heads + _separable_seen(heads, costs.__getitem__, group, len(cands))
        sep = min(seen, key=lambda i: costs[i])
        START_AUDIT.append({"starts": len(cands), "full": full, "separable": sep,
                            "cost_ratio": costs[sep] / max(costs[full], 1e-300), "costs": costs})
    return full


#: True: the starts of a model with tension-only hinges (``slack_hinges``) are ranked by a coarse
#: marching (:func:`mew.diagnose.slack.coarse_marching`) and only the RANKED_KEEP best group heads
#: are evaluated exactly (:func:`_ranked_choice`); False: every head exactly (the choice before)
RANKED_STARTS = True
#: how many group heads, best by the coarse misfit, :func:`_ranked_choice` evaluates exactly
RANKED_KEEP = 3
#: a list: every ranked choice also evaluates every head exactly and appends {"full", "ranked",
#: "coarse", "exact"} (the indices chosen both ways and both costs per head; benchmarks only)
RANK_AUDIT: list | None = None


def _start_index(spec: ModelSpec, obs, part: str, model, cands: list[np.ndarray], fun, group: int) -> int:
    """The start the fit takes: :func:`_ranked_choice` for grouped starts of a model with
    tension-only hinges (RANKED_STARTS; not while START_AUDIT audits the separable rule), else
    :func:`_choose_start`."""
    if not (RANKED_STARTS and group > 0 and SEPARABLE_STARTS and START_AUDIT is None
            and "slack_hinges" in spec.physics and len(cands) > 1 + RANKED_KEEP * group):
        return _choose_start(cands, fun, group)
    from mew.diagnose.slack import coarse_marching

    def coarse(x: np.ndarray) -> float:
        try:
            with coarse_marching():
                return float(np.sum(residuals(model(x), obs, part)[0] ** 2))
        except (MewInputError, MewPhysicsError, np.linalg.LinAlgError, ValueError):
            return float("inf")

    return _ranked_choice(cands, fun, coarse, group)


def _ranked_choice(cands: list[np.ndarray], fun, coarse, group: int) -> int:
    """:func:`_choose_start`'s separable rule with its group heads ranked first by ``coarse`` (a cost
    from a cheaper evaluation, x -> float) and only the RANKED_KEEP best of them evaluated by ``fun``
    (then the stiffness variations of the SEPARABLE_TOP best of those, as there). It chooses what the
    separable rule chooses whenever its SEPARABLE_TOP best heads are among the RANKED_KEEP best by
    ``coarse``: the coarse cost need only keep the order of the best few heads, not their values.
    Why a few and not one: near a narrow well the coarse and exact misfits differ most (the
    well's depth moves with the clipped impulse), and the hub-mass candidate's precedent (3 best
    starts, docs/DECISIONS.md 70) showed one evaluation's ranking of near-equal starts flips."""
    heads = [0] + list(range(1, len(cands), group))
    rough = {i: coarse(cands[i]) for i in heads}
    keep = sorted(heads, key=lambda i: rough[i])[:RANKED_KEEP]
    cost = {i: float(np.sum(fun(cands[i]) ** 2)) for i in keep}
    for i in _separable_seen([0] + [i for i in keep if i != 0], cost.__getitem__, group, len(cands)):
        cost[i] = float(np.sum(fun(cands[i]) ** 2))
    chosen = min(cost, key=lambda i: cost[i])
    if RANK_AUDIT is not None:
        exact = {i: cost[i] if i in cost else float(np.sum(fun(cands[i]) ** 2)) for i in heads}
        for i in _separable_seen(heads, exact.__getitem__, group, len(cands)):
            exact.setdefault(i, cost.get(i, float(np.sum(fun(cands[i]) ** 2))))
        full = min(exact, key=lambda i: exact[i])
        RANK_AUDIT.append({"full": full, "ranked": chosen, "coarse": [rough[i] for i in heads],
                           "exact": [exact[i] for i in heads], "heads": heads,
                           "full_cost": exact[full], "ranked_cost": cost[chosen]})
    return chosen


def _prefit_jacobian_for(free, ref, lo, hi, model, fun_m, obs, measured: dict, sensor_angles, spec):
    """The ``jac`` of the modal prefit (:func:`modal_prefit_residuals`): each measured frequency's
    distance to its nearest model mode moves with that mode, d f_m = Im(d lam_m) / 2 pi, from the
    first-order eigenvalue derivative (mew.diagnose.jacobian.eigenvalue_derivatives) with the
    assembly's matrix derivatives; ``"2-point"`` (as before) when ANALYTIC_JACOBIAN is off, and
    2-point differences where a run is loaded (its contact constraints move) or anything fails."""
    from mew.diagnose import jacobian as JA
    from mew.diagnose.evaluate import per_system

    if not ANALYTIC_JACOBIAN:
        return "2-point"

    def fd(x):
        # the residual at x only where differences need it (least_squares has evaluated it already; the
        # analytic route needs only its length, the measured frequencies' count)
        return _forward_differences(fun_m, x, fun_m(x), lo, hi)

    n_rows = sum(len(measured.get(o.run_id) or []) for o in obs.frf)  # len(fun_m(x)) at every x

    def jac(x, *_args):
        x = np.asarray(x, dtype=float)
        try:
            spec_x = model(x)
            vals = {p.name: _from_x(p, xi, ref[p.name]) for p, xi in zip(free, x)}
            rows = []
            dmats: dict[tuple, list | None] = {}  # per condition key: the runs of one condition share them
            for o in obs.frf:
                fs = measured.get(o.run_id) or []
                if not fs:
                    continue
                system = run_system(spec_x, o.condition)
                if system.contact is not None:
                    return fd(x)
                s_, V = per_system(system, "modes_full", _full_eigen)
                idx, _n, hub = _kept_modes(system, s_, V[: system.size], max(fs) * 1.3)
                ring = idx[~hub]
                if ring.size == 0:
                    rows.append(np.zeros((len(fs), len(x))))
                    continue
                fm = s_[ring].imag / (2 * np.pi)
                near = [int(np.argmin(np.abs(fm - f))) for f in fs]
                dm = _raw_matrix_derivatives(dmats, free, vals, ref, spec, sensor_angles, o.condition, system)
                if dm is None:
                    return fd(x)
                modes = ring[np.unique(near)]
                dl = JA.eigenvalue_derivatives(system.M, system.C, system.K, s_, V, modes, dm)
                if dl is None:
                    return fd(x)
                where = {int(m): k for k, m in enumerate(modes)}
                block = np.empty((len(fs), len(x)))
                for i, (f, j) in enumerate(zip(fs, near)):
                    df = dl[:, where[int(ring[j])]].imag / (2 * np.pi)
                    block[i] = np.sign(fm[j] - f) * df / (0.01 * f)
                rows.append(block)
            J = np.vstack(rows) if rows else np.zeros((0, len(x)))
            if J.shape != (n_rows, len(x)) or not np.all(np.isfinite(J)):
                return fd(x)
            JA.BLOCKS["prefit analytic"] += 1
            return J
        except (MewInputError, MewPhysicsError, np.linalg.LinAlgError, ValueError):
            return fd(x)

    return jac


def _raw_matrix_derivatives(cache: dict, free, vals: dict, ref: dict, spec: ModelSpec, sensor_angles,
                            condition: dict, system) -> list | None:
    """(dM, dC, dK) per free parameter of the assembled (raw: no hub suspension) matrices of ``system``
    (``spec`` at ``vals``, at ``condition``), what the modal prefit's Jacobian perturbs the eigenvalues
    by; kept in ``cache`` under the condition's key of :func:`mew.diagnose.evaluate.run_system` (the
    hinges, speed, load and support it assembles from): the soft and hard runs of a hammer test share
    one set, the same numbers (it was computed per run, half of the prefit's Jacobian). None when a
    derivative cannot be taken from the assembly (then 2-point differences)."""
    from mew.diagnose import jacobian as JA

    key = _spec_key(spec, condition, "ring")[-2]
    if key in cache:
        return cache[key]
    base = (system.M, system.C, system.K)
    dm: list | None = []
    for p in free:
        v = vals[p.name]
        dp_dx = v if p.is_log() else _scale(p, ref[p.name])
        d = JA.matrix_derivatives(lambda pv, p=p: with_values(spec, {**vals, p.name: pv}, sensor_angles),
                                  v, dp_dx, condition, "ring", JA.ASSEMBLY_STEP * abs(dp_dx),
                                  base=base, linear=p.name in JA.LINEAR, raw=True)
        if d is None:
            dm = None
            break
        dm.append(d)
    cache[key] = dm
    return dm


def _problem(spec: ModelSpec, free: list[FreeParam], obs, part: str, sensor_angles):
    """The least-squares problem of :func:`fit` in its coordinates x (0 at the reference values):
    (ref, lo, hi, model, evaluate, fun, kept); ``evaluate`` memoises the residuals per x, ``kept``
    holds per x what the analytic Jacobian reads (:func:`_jacobian_for`)."""
    ref = {}
    for p in free:
        v = get_value(spec, p.name) if p.x0 is None else p.x0
        if p.is_log() and v <= 0:
            v = p.x0 if p.x0 and p.x0 > 0 else np.sqrt(p.lo * p.hi)
        ref[p.name] = min(max(v, p.lo), p.hi) if p.is_log() else v
    lo = np.array([_to_x(p, p.lo, ref[p.name]) for p in free])
    hi = np.array([_to_x(p, p.hi, ref[p.name]) for p in free])

    bad_penalty = [None]
    # residuals already evaluated at exactly this x (the starts' costs, the prefit's comparison,
    # least_squares' first evaluation and its last accepted point, the final model): looked up, not
    # recomputed (the same arrays, so the same numbers); failed evaluations are not kept
    memo: dict[bytes, tuple[np.ndarray, float, float]] = {}

    def model(x):
        return with_values(spec, {p.name: _from_x(p, xi, ref[p.name]) for p, xi in zip(free, x)}, sensor_angles)

    kept: dict[bytes, dict] = {}  # per point: the runs' model FRFs and nuisance fits (the Jacobian's)

    def evaluate(x):
        key = np.asarray(x, dtype=float).tobytes()
        hit = memo.get(key)
        if hit is None:
            keep: dict = {}
            hit = memo[key] = residuals(model(x), obs, part, keep=keep)
            kept[key] = keep
        return hit

    def fun(x):
        try:
            r = evaluate(x)[0].copy()
        except (MewInputError, MewPhysicsError, np.linalg.LinAlgError, ValueError):
            if bad_penalty[0] is None:
                return np.full(_n_resid(), 1e6)
            return bad_penalty[0] * 10
        if bad_penalty[0] is None or len(bad_penalty[0]) != len(r):
            bad_penalty[0] = np.abs(r) + 1.0
        return r

    def _n_resid():
        return count_residuals(obs, part)

    return ref, lo, hi, model, evaluate, fun, kept


#: the modal prefit stops once every measured frequency is within this many of its units (1 % of f) of its
#: nearest model mode, i.e. 0.25 % of f: a quarter of the half-power half-width of a mode at the 1 %
#: damping the line selection assumes at least (data.py), so nearer does not change which FRF basin the
#: fit starts in. It reached that in 2-5 evaluations on the benchmark recordings and then spent the rest
#: of its 30 on refining the frequencies to 0.02-0.27 % (the model-form floor), after which its point
#: was taken (a lower FRF cost than the start) in 1 of 11 fits (docs/DECISIONS.md 88). 0: the full 30.
PREFIT_CLOSE = 0.25


def _prefit_close(r: np.ndarray) -> bool:
    """Whether the modal prefit's residual ``r`` (measured frequencies' distances to the nearest model mode,
    in 1 % of f) is within :data:`PREFIT_CLOSE` everywhere."""
    return bool(PREFIT_CLOSE > 0 and r.size and np.all(np.isfinite(r)) and np.max(np.abs(r)) < PREFIT_CLOSE)


def _prefit_stop(intermediate_result) -> None:
    """``least_squares``' callback of the modal prefit: stop (StopIteration) once :func:`_prefit_close`."""
    if _prefit_close(np.asarray(intermediate_result.fun)):
        raise StopIteration


#: the polish of an accepted tension-only (slack-hinge) model (``fit(..., stall=True)``) stops once
#: STALL_ITERATIONS iterations in a row each lowered chi2 by less than STALL_CHI2 (DECISIONS 98); 0: off
STALL_CHI2, STALL_ITERATIONS = 0.1, 2


class _Stall:
    """``least_squares``' callback: StopIteration once ``n`` iterations in a row each lowered chi2 (2 x
    the cost) by less than ``dchi2``. Why: the clip makes a tension-only model's misfit a staircase in
    its parameters, and the trust region ends crawling along a step edge, every iteration a full
    2-point Jacobian of the marching (7 marchings) for a chi2 gain of 1e-3 to 1e-1 (synth slack
    concealed 1016: the polish's last 12 of 35 evaluations lowered chi2 by 0.06 of 32456)."""

    def __init__(self, dchi2: float, n: int) -> None:
        self.dchi2, self.n, self.last, self.flat = float(dchi2), int(n), None, 0
        self.stopped = False

    def __call__(self, intermediate_result) -> None:
        chi2 = 2.0 * float(intermediate_result.cost)
        if self.last is not None:
            self.flat = self.flat + 1 if self.last - chi2 < self.dchi2 else 0
        self.last = chi2
        if self.flat >= self.n:
            self.stopped = True
            raise StopIteration


def _tension_only(model, x0, obs) -> bool:
    """Whether the start model has a free run of tension-only hinges under recorded hits."""
    from mew.diagnose import slack_jacobian as SJ

    try:
        s0 = model(x0)
        return any(SJ.slack_run(s0, o) for o in obs.frf)
    except (MewInputError, MewPhysicsError, np.linalg.LinAlgError, ValueError):
        return False


def fit(spec: ModelSpec, free: list[FreeParam], obs, *, part: str = "all", sensor_angles=None,
        max_nfev: int = 20, starts: list[dict[str, float]] | None = None,
        prefit: dict | None = None, start_grid: int = 0, analytic: bool = True, stall: bool = False) -> FitResult:
    """Fit ``free`` parameters of ``spec`` to ``obs`` (Observations) on ``part`` of the data.

    ``starts``: optional list of alternative starting points (name -> value); the best by cost after
    one evaluation each is used (``start_grid``: they come in groups of that size, see
    :func:`_choose_start`). ``analytic`` False: scipy's 2-point Jacobian throughout (the field search:
    its stated uncertainties were calibrated on that Jacobian's covariance, DECISIONS 73). ``prefit``: {run id: measured mode frequencies}: first fit the
    stiffness-like parameters to those (:func:`modal_prefit_residuals`), then the FRFs. ``stall``: on a
    tension-only model, stop once the fit crawls (:class:`_Stall`; the engine's polish of an accepted
    slack model)."""
    sensor_angles = sensor_angles if sensor_angles is not None else obs.sensor_angles
    names = [p.name for p in free]
    ref, lo, hi, model, evaluate, fun, kept = _problem(spec, free, obs, part, sensor_angles)

    x0 = np.clip(np.zeros(len(free)), lo + 1e-9, hi - 1e-9) if free else np.zeros(0)
    with _one_blas_thread():
        if starts:
            cands = [x0] + [np.clip(np.array([_to_x(p, s.get(p.name, ref[p.name]), ref[p.name]) for p in free]),
                                    lo + 1e-9, hi - 1e-9) for s in starts]
            x0 = cands[_start_index(spec, obs, part, model, cands, fun, start_grid)]
        if free and prefit:
            def fun_m(x):
                try:
                    return modal_prefit_residuals(model(x), obs, prefit)
                except (MewInputError, MewPhysicsError, np.linalg.LinAlgError, ValueError):
                    return np.full(sum(len(v) for v in prefit.values()), 100.0)
            try:
                c0 = float(np.sum(fun(x0) ** 2))
                if not _prefit_close(fun_m(x0)):
                    jac_m = (_prefit_jacobian_for(free, ref, lo, hi, model, fun_m, obs, prefit, sensor_angles, spec)
                             if analytic else "2-point")
                    pre = least_squares(fun_m, x0, jac=jac_m, bounds=(lo, hi), method="trf", max_nfev=30,
                                        diff_step=DIFF_STEP, callback=_prefit_stop)
                    if float(np.sum(fun(pre.x) ** 2)) < c0:
                        x0 = np.clip(pre.x, lo + 1e-9, hi - 1e-9)
            except ValueError:
                pass
        if free:
            jac = (_jacobian_for(free, ref, lo, hi, model, evaluate, fun, obs, part, sensor_angles, spec, x0, kept)
                   if analytic else "2-point")
            crawl = (_Stall(STALL_CHI2, STALL_ITERATIONS)
                     if stall and STALL_CHI2 > 0 and _tension_only(model, x0, obs) else None)
            sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf", max_nfev=max_nfev, x_scale=1.0,
                                diff_step=DIFF_STEP, callback=crawl)
            x, J, nfev, ok, msg = sol.x, sol.jac, sol.nfev, sol.success, sol.message
        else:
            x, J, nfev, ok, msg = x0, np.zeros((0, 0)), 1, True, "no free parameters"
        final = model(x)
        r, num, den = evaluate(x)
    chi2 = float(np.sum(r ** 2))
    n = len(r)
    dof = max(n - len(free), 1)
    cov_x = np.zeros((len(free), len(free)))
    if free:
        try:
            cov_x = np.linalg.pinv(J.T @ J) * max(chi2 / dof, 1.0)
        except np.linalg.LinAlgError:
            cov_x = np.full((len(free), len(free)), np.nan)
    vals = {p.name: _from_x(p, xi, ref[p.name]) for p, xi in zip(free, x)}
    sig = {}
    for i, p in enumerate(free):
        sx = float(np.sqrt(max(cov_x[i, i], 0.0)))
        sig[p.name] = vals[p.name] * sx if p.is_log() else sx * _scale(p, ref[p.name])
    err = num / den if den > 0 else float("nan")
    return FitResult(final, vals, sig, cov_x, names, chi2, n, dof, err, int(nfev), bool(ok), str(msg))



def residual_jacobian(spec: ModelSpec, free: list[FreeParam], obs, part: str, sensor_angles=None
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(r, J) at the reference values of ``free`` in ``spec``: the whitened residual on ``part`` (as
    :func:`residuals`, nuisance profiled) and its Jacobian in the fit's coordinates x (d r / d x; a
    log parameter's column per unit of ln p, a linear one's per ``scale``), analytic where the run's
    model is matrix-based, else 2-point differences: what :func:`fit`'s first Gauss-Newton step sees.
    A model the physics refuses raises (MewPhysicsError, MewInputError, LinAlgError, ValueError)."""
    sensor_angles = sensor_angles if sensor_angles is not None else obs.sensor_angles
    ref, lo, hi, model, evaluate, fun, kept = _problem(spec, free, obs, part, sensor_angles)
    x0 = np.zeros(len(free))
    with _one_blas_thread():
        r = evaluate(x0)[0].copy()
        jac = _jacobian_for(free, ref, lo, hi, model, evaluate, fun, obs, part, sensor_angles, spec, x0, kept)
        J = jac(x0) if callable(jac) else _forward_differences(fun, x0, r, lo, hi)
    return r, np.asarray(J, dtype=float)

#: largest lag [lines] of the residual autocorrelation (correlation factor, :func:`correlation_factor`)
MAX_LAG = 8


def correlation_factor(spec: ModelSpec, obs, part: str, max_lag: int = MAX_LAG) -> float:
    """Variance inflation c = 1 + 2 sum_k rho_k of a sum over FRF lines of the whitened residuals.

    Neighbouring lines of an H1 FRF are not independent: the exponential window convolves the
    spectrum (a Lorentzian of width 1 / (pi tau)) and the noise variance is pooled over lines, so even
    a perfect model leaves residuals with rho_1 ~ 0.5; a systematic misfit (smooth in frequency) adds
    more. rho_k is the mean of Re(r_i conj r_{i+k}) over pairs of lines exactly k lines apart (inside
    the selected, contiguous lines of ``part``) over the mean |r|^2, summed while positive. The
    chi^2 of n correlated residuals then has the spread of n / c independent ones: the acceptance
    test counts n / c held-out points and divides the chi^2 drop by c. Modal-table rows count as
    independent (c = 1 for tables alone); clipped to [1, 10]."""
    blocks = []
    tie = GainTie(obs.frf)
    with _one_blas_thread():
        for o in obs.frf:
            m = _select(o, part)
            if np.sum(m) < 2:
                continue
            f = o.freq[m]
            r, _p, _g, _prior = whitened_residual(o, predict_frf(spec, o, f), m, tie=tie)
            df = float(np.median(np.diff(o.freq))) if len(o.freq) > 1 else 1.0
            blocks.append((r, f, df))
    return lag_correlation_factor(blocks, max_lag)


def lag_correlation_factor(blocks, max_lag: int = MAX_LAG) -> float:
    """c = 1 + 2 sum_k rho_k (see :func:`correlation_factor`) of residual blocks ``(r, f, df)``: r
    (channels, lines) complex on lines f [Hz] of spacing df; lags only between lines exactly k df
    apart; the sum stops at the first rho_k <= 0 or a lag with fewer than 10 pairs; clipped to [1, 10]."""
    num = np.zeros(max_lag + 1)
    cnt = np.zeros(max_lag + 1)
    for r, f, df in blocks:
        num[0] += float(np.sum(np.abs(r) ** 2))
        cnt[0] += r.size
        for k in range(1, max_lag + 1):
            if len(f) <= k:
                break
            ok = np.abs(f[k:] - f[:-k] - k * df) < 0.1 * df
            if not np.any(ok):
                continue
            prod = (r[:, k:] * np.conj(r[:, :-k])).real[:, ok]
            num[k] += float(np.sum(prod))
            cnt[k] += prod.size
    if cnt[0] == 0 or num[0] <= 0:
        return 1.0
    var = num[0] / cnt[0]
    c = 1.0
    for k in range(1, max_lag + 1):
        if cnt[k] < 10:
            break
        rho = num[k] / cnt[k] / var
        if rho <= 0:
            break
        c += 2.0 * rho
    return float(min(max(c, 1.0), 10.0))


def score(spec: ModelSpec, obs, part: str, *, correlation: bool = False) -> dict:
    """chi2, n and normalised error of a fixed model on ``part`` of the data (with ``correlation``
    also ``c``, the residuals' :func:`correlation_factor`)."""
    blocks: list | None = [] if correlation else None
    with _one_blas_thread():
        r, num, den = residuals(spec, obs, part, blocks=blocks)
    out = {"chi2": float(np.sum(r ** 2)), "n": int(len(r)), "error": num / den if den > 0 else float("nan")}
    if correlation:
        out["c"] = lag_correlation_factor(blocks)  # = correlation_factor(spec, obs, part), one evaluation
    return out
