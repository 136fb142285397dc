"""The fit's analytic Jacobian (mew.diagnose.jacobian) is the derivative of the residual it fits.

On one small time-history recording (6 sensors, 1 s, a soft and a hard run: channel gains profiled
under their 2 % prior) the analytic Jacobian of the whitened, nuisance-profiled residual vector
(:func:`mew.diagnose.fit.residuals` as the fit evaluates it) is compared column by column with
Richardson-extrapolated central differences of that vector, for models whose matrices depend on
their parameters in every way the library has: linear stiffness and damping (smeared foundation),
a complex stiffness (hysteretic loss), the free hub's extra dofs and suspension, point masses that
couple every harmonic, the clasp geometry of discrete hinges (nonlinear in the assembly; also at a
symmetric offset, where the derivative couples blocks the model's eigen-solution keeps apart) and
the gyroscopic and centrifugal terms of rotation.

Tolerance 1e-5 relative per column (2-norm). The central difference at h = 2e-5 has a truncation
error h^2 f'''/6 that the difference of the h and h/2 estimates measures (at most 3e-6 of a
column here, on the hinges' EI); Richardson's (4 J(h/2) - J(h)) / 3 removes that term and leaves
O(h^4) ~ 1e-11 and round-off ~ eps |r| / h ~ 1e-9, so the reference is good to ~1e-8 and the
analytic Jacobian (exact up to its own assembly differences, ~1e-8 for the clasp geometry) must
match it well inside 1e-5. The test can fail: Kaufman's approximation (the projection's second
term dropped) misses by 0.07-0.8 per column on the same points, and any error in the modal double
sum, the assembly derivative or the gain terms is of order one.

The recording's two runs (one hammer at one point, hit softly and hard) have their gains tied
(mew.diagnose.nuisance.GainTie): the hard run's gain prior N(M x_1, Sigma_1 + s^2 I) moves with the
soft run's MAP gains x_1 and their covariance Sigma_1, and the Jacobian follows both (asserted to be
tied, and again with the hard run on its own, narrower lines, where M is not the identity). Dropping the
covariance's derivative (the weight W of the prior rows held) misses by 8e-5-1.2e-3 per column here
(43 and 54 lines x 6 channels: Sigma_1 is not small against s^2), so it is kept and shown to matter.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import replace

import numpy as np
import pytest

from mew.diagnose import fit as F
from mew.diagnose import jacobian as JA
from mew.diagnose import nuisance as N
from mew.diagnose import synth as S
from mew.diagnose.data import load_observations, read_recording_tolerant
from mew.diagnose.engine import _band, _spec_from
from mew.diagnose.fit import FreeParam
from mew.diagnose.hypotheses import baseline_free

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")
TOL = 1e-5
H = 2e-5


@pytest.fixture(scope="module")
def obs(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, _ = S.make_recording(tmp_path_factory.mktemp("jac") / "rec", None, "milder", 3, n_sensors=6,
                                   duration=1.0)
        rec = read_recording_tolerant(path.parent)
        return load_observations(rec, _band(rec, _spec_from(None), None))


def _tied(obs):
    """The recording's hard run tied to its soft run (the pair every case below differentiates)."""
    tie = N.GainTie(obs.frf)
    return tie.group and len(set(tie.group.values())) == 1 and set(tie.group) == {o.run_id for o in obs.frf}


def _cases():
    s0 = _spec_from(None)
    base = baseline_free(s0)
    hinges = replace(s0.with_physics(add=("discrete_hinges",), remove=("smeared_foundation",)),
                     params=replace(s0.params, hinge_width_deg=4.0, hinge_offset_deg=7.0))
    return {
        "smeared": (s0, base, False),
        "hysteretic": (replace(s0.with_physics(add=("hysteretic_damping",)), params=replace(s0.params, eta=0.02)),
                       [*base, FreeParam("eta", 1e-4, 0.3, x0=0.02)], False),
        "hub_mass": (s0.with_physics(add=("hub_mass",)), [*base, FreeParam("hub_mass", 0.1, 100.0, x0=5.0)], False),
        "sensor_mass": (s0.with_physics(add=("sensor_mass",)), [*base, FreeParam("sensor_mass", 1e-4, 1.0, x0=0.05)],
                        False),
        "discrete_hinges": (hinges, [*base, FreeParam("hinge_offset_deg", -0.01, 30.01, x0=7.0, log=False, scale=2.0),
                                     FreeParam("hinge_width_deg", 0.0, 27.0, x0=4.0, log=False, scale=2.0)], False),
        "rotation": (s0.with_physics(add=("rotation",)), base, True),
        # tension-only hinges whose recorded hits slacken nothing (pull <= 7 % of the 1000 N pre-tension):
        # the run is its all-taut linear model, analytic (mew.diagnose.slack.linear_run; the pre-tension
        # itself moves nothing there: its column is zero both ways, not a column to compare)
        "slack_taut": (_slack_spec(1000.0), base, False),
        # the clasp offset at a quarter pitch: the model's blocks decouple there, the offset's derivative
        # does not (applied densely); evaluated with the offset exactly at 7.5 deg
        "hinges_symmetric": (hinges, [*base, FreeParam("hinge_offset_deg", -0.01, 30.01, x0=7.5, log=False,
                                                       scale=2.0)], False),
    }


def _slack_spec(t0: float):
    s0 = _spec_from(None)
    return replace(s0.with_physics(add=("slack_hinges",), remove=("smeared_foundation",)),
                   params=replace(s0.params, hinge_width_deg=29.0, hinge_offset_deg=0.0, hinge_pretension=t0))


def _objective(spec, free, obs):
    """The fit's own objective pieces (as :func:`mew.diagnose.fit.fit` builds them)."""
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


def _central(fun, x: np.ndarray, h: float) -> np.ndarray:
    """Central differences of ``fun`` at ``x``, step ``h`` in every (scaled) parameter."""
    cols = []
    for i in range(len(x)):
        e = np.zeros(len(x))
        e[i] = h
        cols.append((fun(x + e) - fun(x - e)) / (2 * h))
    return np.stack(cols, axis=1)


def _jacobians(obs, name):
    assert _tied(obs)
    spec, free, spinning = _cases()[name]
    if spinning:  # the same measured FRFs, diagnosed as if run at 40 km/h (the model then spins)
        obs = dataclasses.replace(obs, frf=[dataclasses.replace(o, condition=dict(o.condition, speed_kmh=40.0))
                                            for o in obs.frf])
    ref, lo, hi, model, evaluate, fun, kept = _objective(spec, free, obs)
    x = np.full(len(free), 0.01)  # off the start point: nonzero residual, gains and model misfit
    if name == "hinges_symmetric":
        x[-1] = 0.0
    jac = F._jacobian_for(free, ref, lo, hi, model, evaluate, fun, obs, "fit", obs.sensor_angles, spec, x, kept)
    assert callable(jac), "the analytic route must be taken for a matrix-based model"
    before = JA.BLOCKS["analytic"]
    fun(x)
    Ja = jac(x)
    assert JA.BLOCKS["analytic"] - before == len(obs.frf)  # every run analytic, none by differences

    return Ja, _central(fun, x, H), _central(fun, x, H / 2)


@pytest.mark.parametrize("name", list(_cases()))
def test_analytic_jacobian_matches_central_differences(obs, name):
    Ja, J1, J2 = _jacobians(obs, name)
    ref = (4 * J2 - J1) / 3  # Richardson: the h^2 truncation removed
    norm = np.linalg.norm(ref, axis=0)
    assert np.all(norm > 0), "every parameter moves the residual"
    assert np.max(np.linalg.norm(J1 - J2, axis=0) / norm) < TOL  # the reference itself is converged
    err = np.linalg.norm(Ja - ref, axis=0) / norm
    assert np.max(err) < TOL, f"{name}: column errors {err}"


def test_kaufman_approximation_is_outside_the_tolerance(obs, monkeypatch):
    """The tolerance discriminates: without the projection's second term the columns are off by far more."""
    monkeypatch.setattr(JA, "GOLUB_PEREYRA", False)
    Ja, J1, J2 = _jacobians(obs, "smeared")
    ref = (4 * J2 - J1) / 3
    err = np.linalg.norm(Ja - ref, axis=0) / np.linalg.norm(ref, axis=0)
    assert np.min(err) > 100 * TOL


def test_tension_only_hit_response_takes_the_frozen_set_marching_where_it_slackens(obs, monkeypatch):
    """slack_hinges' time-stepped response of recorded hits is not matrix-based where a hit slackens a
    hinge: with ``SLACK_TANGENT`` on (DECISIONS 96; off by default) that run's block comes from one
    frozen-set marching (mew.diagnose.slack_jacobian; before, this test asserted the 2-point route,
    which is again the default); the soft run, whose hits pull no clasp
    point beyond 25 % of the 300 N pre-tension, is its linear model and analytic (DECISIONS 80); with
    ``SLACK_TANGENT`` off the hard run takes the 2-point differences as before. No column comparison
    here: this null recording fitted at 300 N slackens deeply, and its 2-point columns are no derivative
    (central differences at 3e-3, 3e-4 and 1e-4 differ from those at 1e-3 by 50-110 % of their norm,
    measured for k_r and T0), so the frozen-set route's accuracy is tested where a derivative exists,
    tests/test_slack_jacobian.py."""
    from mew.diagnose import slack_jacobian as SJ

    monkeypatch.setattr(SJ, "SLACK_TANGENT", True)  # off by default (DECISIONS 96)
    s0 = _spec_from(None)
    free = [*baseline_free(s0), FreeParam("hinge_pretension", 1.0, 1e4, x0=300.0)]
    ref, lo, hi, model, evaluate, fun, kept = _objective(_slack_spec(300.0), free, obs)
    x = np.zeros(len(free))
    route = {o.run_id: JA.analytic_run(model(x), o) for o in obs.frf}
    assert route == {"soft": True, "hard": False}
    jac = F._jacobian_for(free, ref, lo, hi, model, evaluate, fun, obs, "fit", obs.sensor_angles, _slack_spec(300.0),
                          x, kept)
    assert callable(jac)
    before = dict(JA.BLOCKS)
    fun(x)
    J = jac(x)
    assert JA.BLOCKS["analytic"] - before.get("analytic", 0) == 1
    assert JA.BLOCKS["slack frozen-set"] - before.get("slack frozen-set", 0) == 1
    monkeypatch.setattr(SJ, "SLACK_TANGENT", False)
    before = dict(JA.BLOCKS)
    J_fd = jac(x)
    assert JA.BLOCKS["finite differences: not matrix-based"] - before.get("finite differences: not matrix-based", 0) == 1
    hard = next(sl for o, sl, _f in F._run_rows(obs, "fit") if o.run_id == "hard")
    soft = next(sl for o, sl, _f in F._run_rows(obs, "fit") if o.run_id == "soft")
    assert np.all(np.isfinite(J[hard])) and np.all(np.linalg.norm(J[hard], axis=0) > 0)
    np.testing.assert_array_equal(J[soft], J_fd[soft])  # the soft run's analytic block is untouched


@pytest.mark.parametrize("name", ["smeared", "hysteretic", "hub_mass", "discrete_hinges", "rotation"])
def test_modal_prefit_jacobian_matches_central_differences(obs, name):
    """The modal prefit's Jacobian (each measured frequency's distance to its nearest model mode) from
    first-order eigenvalue derivatives, against Richardson central differences (same tolerance; the
    measured frequencies sit between model modes, so the nearest mode does not switch within 2 h)."""
    spec, free, spinning = _cases()[name]
    if spinning:
        obs = dataclasses.replace(obs, frf=[dataclasses.replace(o, condition=dict(o.condition, speed_kmh=40.0))
                                            for o in obs.frf])
    ref, lo, hi, model, _evaluate, _fun, _kept = _objective(spec, free, obs)
    measured = {obs.frf[0].run_id: [37.0, 95.0, 118.0, 141.0, 170.0], obs.frf[1].run_id: [52.0, 160.0]}

    def fun_m(x):
        return F.modal_prefit_residuals(model(x), obs, measured)

    jac = F._prefit_jacobian_for(free, ref, lo, hi, model, fun_m, obs, measured, obs.sensor_angles, spec)
    x = np.full(len(free), 0.01)
    before = JA.BLOCKS["prefit analytic"]
    Ja = jac(x)
    assert JA.BLOCKS["prefit analytic"] == before + 1

    J1, J2 = _central(fun_m, x, H), _central(fun_m, x, H / 2)
    ref_j = (4 * J2 - J1) / 3
    norm = np.linalg.norm(ref_j, axis=0)
    moved = norm > 1e-8 * norm.max()  # parameters that move no mode (a damping) give zero columns
    assert np.max(np.linalg.norm(Ja - ref_j, axis=0)[moved] / norm[moved]) < TOL
    assert np.all(np.abs(Ja[:, ~moved]) < 1e-6 * norm.max())


def test_tie_covariance_term_is_outside_the_tolerance(obs, monkeypatch):
    """The prior weight's derivative through Sigma_1 (it multiplies x_2 - mu) matters on this pair:
    held, the columns are off by more than the tolerance."""
    monkeypatch.setattr(JA, "TIE_COVARIANCE", False)
    Ja, J1, J2 = _jacobians(obs, "smeared")
    ref = (4 * J2 - J1) / 3
    err = np.linalg.norm(Ja - ref, axis=0) / np.linalg.norm(ref, axis=0)
    assert np.max(err) > 3 * TOL


def test_tied_pair_on_its_own_lines(obs):
    """The hard run fitted on 13-180 Hz only (lines a run selects differ): the soft run's cubic is
    carried onto the hard run's variable by a non-identity M; the tied Jacobian still matches. Tolerance
    1e-5 as above: Richardson's reference is good to ~1e-8 (its h vs h/2 spread, the h^2 truncation it
    removes, is 2e-7 here); measured 2e-11 to 3e-9 per column, while an error in the tie's terms (dmu,
    dW, the carried M) is 1e-4 or more (the covariance term alone: 8e-5 to 1.2e-3)."""
    hard = obs.frf[1]
    obs2 = dataclasses.replace(obs, frf=[obs.frf[0], dataclasses.replace(hard, heldout=hard.heldout | (hard.freq > 180.0))])
    tie = N.GainTie(obs2.frf)
    f1, f2 = (o.freq[~o.heldout] for o in obs2.frf)
    q = 2 * (N.GAIN_DEGREE + 1) + len(hard.channels)
    tie.record(obs2.frf[0], f1, np.zeros(q), np.eye(q))
    _rid, M, _x, _c = tie.carried(obs2.frf[1], f2)
    assert np.max(np.abs(M - np.eye(q))) > 0.1
    Ja, J1, J2 = _jacobians(obs2, "smeared")
    ref = (4 * J2 - J1) / 3
    norm = np.linalg.norm(ref, axis=0)
    assert np.max(np.linalg.norm(J1 - J2, axis=0) / norm) < TOL
    err = np.linalg.norm(Ja - ref, axis=0) / norm
    assert np.max(err) < TOL, f"column errors {err}"


def test_tied_recording_fit_takes_the_analytic_route(obs, monkeypatch):
    """A fit of the tied pair: every Jacobian block analytic (the BLOCKS counter, none by differences),
    and the fitted parameters those of the 2-point route within 0.01 of their standard errors (both
    minimise the same objective; measured ~2e-3 sigma, the 2-point rule's own step error)."""
    s0 = _spec_from(None)
    free = baseline_free(s0)
    before = dict(JA.BLOCKS)
    fa = F.fit(s0, free, obs, part="fit", max_nfev=20)
    moved = {k: v - before.get(k, 0) for k, v in JA.BLOCKS.items() if v != before.get(k, 0)}
    assert set(moved) == {"analytic"} and moved["analytic"] >= 2 * len(obs.frf)
    monkeypatch.setattr(F, "ANALYTIC_JACOBIAN", False)
    fd = F.fit(s0, free, obs, part="fit", max_nfev=20)
    assert fa.success and fd.success
    for p in free:
        assert abs(fa.values[p.name] - fd.values[p.name]) < 0.01 * fd.sigma[p.name], p.name


@pytest.mark.parametrize("differenced", ["soft", "hard"])
def test_tied_run_by_differences_keeps_its_tie(obs, monkeypatch, differenced):
    """A run whose block takes finite differences (loaded runs, say) while the other is analytic: the
    tied run's columns are differences of its TIED residual (re-solved after its reference; alone it
    would be solved untied, off by 0.1-0.17 per column, what this file's cases missed by before the
    tie's derivative), and a tied run whose reference took differences takes them too. Its block is
    then exactly scipy's 2-point rule on the whole vector (the same evaluations: 1e-9 per column,
    round-off of the differences), which itself is off the central differences by its truncation."""
    real = JA.analytic_run
    monkeypatch.setattr(JA, "analytic_run", lambda spec, o: o.run_id != differenced and real(spec, o))
    spec, free, _ = _cases()["smeared"]
    ref, lo, hi, model, evaluate, fun, kept = _objective(spec, free, obs)
    x = np.full(len(free), 0.01)
    jac = F._jacobian_for(free, ref, lo, hi, model, evaluate, fun, obs, "fit", obs.sensor_angles, spec, x, kept)
    before = JA.BLOCKS["analytic"]
    r0 = fun(x)
    Ja = jac(x)
    assert JA.BLOCKS["analytic"] - before == (1 if differenced == "hard" else 0)
    h = F._fd_step(x, lo, hi)
    J2 = np.stack([(fun(x + hi_ * e) - r0) / hi_ for hi_, e in zip(h, np.eye(len(x)))], axis=1)
    sl = F._run_rows(obs, "fit")[1][1]  # the tied (hard) run's rows: by differences in both cases
    err = np.linalg.norm(Ja[sl] - J2[sl], axis=0) / np.linalg.norm(J2[sl], axis=0)
    assert np.max(err) < 1e-9, f"column errors {err}"
