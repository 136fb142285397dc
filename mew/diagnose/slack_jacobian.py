"""The Jacobian block of a free run of the tension-only hinges under its recorded hits (the
``slack_hinges`` term's hard run, :mod:`mew.diagnose.slack`) from ONE batched marching with the
active set frozen, instead of one nonlinear marching per parameter column (the 2-point differences
it replaces: docs/DECISIONS.md 84, the term's largest cost).

The model. The run's FRF is H(p) = H_lin(p) + G(p) c(p): the all-taut linear FRF plus the linear map
G (:func:`mew.diagnose.slack.forces_correction`: the clipped forces' windowed DFT, the H1 average
over the hits and the points' FRFs to the channels) of the clipped forces c, which the marching
(:mod:`mew.diagnose.slack_march`) makes by the recursion y_(i+1) = E y_i + Gam (b_F F_i + B_p c_i +
B_v d_i) with c_i = w min(0, T0 + kappa_r Re(C_p y_i)) (and d_i = s v_i on the same points, the
exponential midpoint rule's predictor and corrector). Write A for the active set: at which steps
which clasp points are slack (the start mask of each slack step and its midpoint mask).

The derivative with A frozen. Where no point sits exactly on the clip (T0 + kappa_r x = 0), A is
locally constant in p, and on it the recursion is c_i = w m_i (T0 + kappa_r x_i) (m the masks): linear
in the state, affine in T0. Its derivative is the tangent-linear recursion d y_(i+1) = E d y_i + Gam
(B_p d c_i + B_v d d_i) + (the step map's explicit derivative), d c_i = w m_i (dT0 + kappa_r d x_i + ...)
on the slack points (entry 84's "not done"). How each parameter enters:

- T0 (``hinge_pretension``) enters the clip only, not the all-taut system (the matrices are compared,
  not assumed): the same propagators E, Gam, B, and the frozen-set recursion is AFFINE in T0, so its
  difference quotient at any step IS the tangent (no truncation; round-off ~1e-16 |c| / (h |dc/dT0|),
  measured below 1e-9 relative at h = 1e-6 T0), and H_lin and G do not move.
- Every other parameter (the clasp offset, stiffnesses, dampings, masses: the system parameters the
  later fits vary) changes the modes: lam, V and hence E, Gam, B_p, C_p (and for the offset the clasp
  rows themselves). Its exact tangent needs every mode's eigenvalue and eigenvector derivative; here
  instead the step map's explicit derivative is taken as a difference of the LINEAR part only: the
  perturbed system (p + h e_j, its own modes and propagators, :func:`mew.diagnose.slack._marcher`) is
  marched on the same frozen active set (linear, no clip decided), and H_lin and G are its own. The
  column is the one-sided difference of a smooth map: truncation (h / 2) |d2 H / dp2| / |dH / dp|,
  ~1e-6 relative at h = 1e-6 of the parameter's scale (:data:`STEP`), round-off of the eigen-solutions
  ~1e-12 / 1e-6 = 1e-6 relative of H (tests/test_slack_jacobian.py measures both against central
  differences of the full marching).

All members (the nominal system and the p perturbed ones) are marched together,
:func:`mew.diagnose.slack_march.replay_frozen`: per slack step one batched product over the members
(the per-step cost is the products' fixed cost), so p columns cost about one marching plus p
eigen-solutions and corrections, against p nonlinear marchings (block searches, bounds, stepped taut
gaps) plus p nuisance solves: the projection onto the profiled residual is the analytic one of
:func:`mew.diagnose.jacobian.derivative_block` (variable projection, gain ties).

The kink, and the gate's jumps. The radial clipped force w min(0, T0 + kappa_r x) is continuous in
p (its derivative jumps where a point crosses the clip within a step): the frozen-set derivative is the
one-sided derivative on the nominal's side, and a difference quotient of step h differs from it by
the (step, point) pairs whose mask flips, each at most w kappa_r |d x_p| of force for one step (its clip
value is O(h) there): first order in the share of flipped pairs, vanishing as h -> 0 (flips ~ h).
Measured on the small wheel without the gate: 1e-3 of the column at h = 1e-3, 1e-10 at 1e-5. The
tangential gate is binary (a slack point loses its whole taut share s_p, mew.diagnose.slack), so its
force s_p v_p chi_p (chi: 1 while slack) JUMPS by s_p v_p where a point's spell begins or ends: the
full marching is a staircase in p, and its slope on any scale a fit's step sees (the 2-point columns'
h = 1e-3 straddles tens of flips) is the smooth part plus the mean of the jumps, which the frozen set
alone misses (measured: 27 % of T0's column at 0.65 of the all-taut peak load, x 1.7-7 at 0.5). In
continuous time that mean is the boundary term of d/dp of the integral of s v chi: chi = H(-g),
g = T0 + kappa_r x, so d chi / dp = -sum_b delta(t - t_b) (dg/dp) / |dg/dt| (t_b the spell's ends),
an impulse -s_p v_p (dg_p/dp) / |dg_p/dt| at each end; :func:`mew.diagnose.slack_march.replay_frozen`
adds it at the run's first and last slack step (``boundary``). With it the column is within 2 % of the
regression slope of the full marching over +-3e-3 of T0 (0.65; 20 % at 0.5, where the staircase is as
rough as the slope: tests/test_slack_jacobian.py). The grazing points (|dg/dt| -> 0, an unbounded
boundary sensitivity) are floored (``BOUNDARY_RATE_FLOOR``).
"""

from __future__ import annotations

import numpy as np

from mew.diagnose import slack as L
from mew.diagnose.evaluate import run_system, system_frf
from mew.diagnose.jacobian import derivative_block
from mew.diagnose.modal_cache import per_system
from mew.diagnose.slack_march import Schedule, fine_forces, replay_frozen

#: True: a slack run's Jacobian block from the frozen-set marching (module doc); False (the default):
#: the 2-point differences of the full marching. Off by default because on the deep-slackening
#: recording it was measured on (synth slack hinges concealed seed 1001, `unexplained`) it changed the
#: fit's path (81 blocks against 42, ring_loss added to the verdict) and cost 669 s CPU against 247 s
#: (docs/DECISIONS.md 96); on: benchmarks/diagnose_rows.py --slack-tangent
SLACK_TANGENT = False
#: relative step (of the parameter's scale dp/dx) of the perturbed members (module doc: truncation and
#: round-off both ~1e-6 relative)
STEP = 1e-6


def slack_run(spec, o) -> bool:
    """Whether FrfObs ``o`` of model ``spec`` is a free run of the tension-only hinges under recorded
    hits (its FRF :func:`mew.diagnose.slack.predict_slack_frf`): the runs this module takes."""
    frame = o.channels[0].frame if o.channels else "ring"
    system = run_system(spec, o.condition, sensor_frame=frame)
    return ("slack_hinges" in system.physics and system.contact is None and not system.basis.hub_dofs
            and getattr(o, "hits", None) is not None)


def _schedule(system, o, dt: float, up: int):
    """(the nominal Marcher, its Schedule of run ``o``'s hits) — marched again if not kept."""
    key = ("slack_marcher", float(o.exc_angle_deg), o.exc_direction, dt)
    build = lambda s: L._marcher(s, o.exc_angle_deg, o.exc_direction, dt)  # noqa: E731
    _ang, marcher = per_system(system, key, build)
    fine = fine_forces(o.hits, up, half_step=True)
    sch = marcher.schedules.get(id(fine))
    if sch is None or sch.Fu is not fine:  # marched again, keeping its masks (Marcher.record)
        marcher.record = True
        L.clipped_forces(system, o.hits, o.exc_angle_deg, o.exc_direction)
        _ang, marcher = per_system(system, key, build)
        sch = marcher.schedules.get(id(fine))
    return marcher, (sch if sch is not None and sch.Fu is fine else None)


def _same_system(a, b) -> bool:
    """Whether two slack systems march alike but for T0: the same matrices and clasp geometry."""
    return (all(np.array_equal(x, y) for x, y in ((a.M, b.M), (a.C, b.C), (a.K, b.K)))
            and np.array_equal(L.clasp_points(a)[0], L.clasp_points(b)[0])
            and L.hinge_constants(a.context())[0] == L.hinge_constants(b.context())[0]
            and np.array_equal(L.tangential_shares(a), L.tangential_shares(b)))


def _pack(sched: Schedule, per_hit: list, member: int, active: np.ndarray, hi: int):
    """Member ``member``'s forces as :func:`mew.diagnose.slack.clipped_forces` returns them: radial and
    tangential (hits, active points, hi)."""
    n_hits = len(per_hit)
    c_r = np.zeros((n_hits, int(active.sum()), hi))
    c_v = np.zeros_like(c_r)
    for k, (idx, C, D) in enumerate(per_hit):
        if idx.size:
            c_r[k][:, idx] = C[member][:, active].T
            if D is not None:
                c_v[k][:, idx] = D[member][:, active].T
    return c_r, c_v


def slack_frf_derivative(spec_x, o, freq: np.ndarray, members: list[tuple[object, float]]
                         ) -> tuple[np.ndarray, np.ndarray] | None:
    """(H0 (channels, lines), dH (params, channels, lines)) of slack run ``o`` at ``freq`` [Hz]: the
    model FRF at ``spec_x`` and its derivative per fit coordinate from the frozen-set marching
    (module doc); ``members`` per parameter (the spec with that parameter stepped by h, dp/dx / h).
    None when a member's system cannot be marched on the nominal's active set (another mode count,
    clasp point count or tangential gate: then finite differences)."""
    frame = o.channels[0].frame if o.channels else "ring"
    return systems_derivative(run_system(spec_x, o.condition, sensor_frame=frame),
                              [(run_system(sp, o.condition, sensor_frame=frame), f) for sp, f in members], o, freq)


def systems_derivative(sys0, members: list[tuple[object, float]], o, freq: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`slack_frf_derivative` on the assembled systems: ``sys0`` the nominal, ``members`` per
    parameter (the perturbed system, dp/dx / h); ``o`` needs ``hits``, ``exc_angle_deg``,
    ``exc_direction``, ``channels`` and ``exp_tau_s``."""
    up = int(L._SUBSTEPS[0])
    dt = 1.0 / (o.hits.fs * up)
    m0, sched = _schedule(sys0, o, dt, up)
    if sched is None:
        return None
    systems, marchers, t0s, angs = [sys0], [m0], [float(sys0.params.hinge_pretension)], [L.clasp_points(sys0)[0]]
    for sj, _f in members:
        systems.append(sj)
        t0s.append(float(sj.params.hinge_pretension))
        angs.append(L.clasp_points(sj)[0])
        marchers.append(m0 if _same_system(sj, sys0) else L._marcher(sj, o.exc_angle_deg, o.exc_direction, dt)[1])
    try:
        per_hit = replay_frozen(marchers, np.array(t0s), sched)
    except ValueError:
        return None
    n_pts = m0._np
    active = np.zeros(n_pts, dtype=bool)
    for steps in sched.masks:
        for _i, _ms, mh in steps:
            active |= mh
    hi = 1 + max((steps[-1][0] for steps in sched.masks if steps), default=-1)
    H = []
    for s, (sy, mk) in enumerate(zip(systems, marchers)):
        # a member sharing the nominal's marcher shares its all-taut system: the same linear FRF
        Hs = H[0][0] if s and mk is m0 else system_frf(sy, freq, o.exc_angle_deg, o.exc_direction, o.channels,
                                                       o.exp_tau_s)
        corr = 0.0
        if active.any():
            c_r, c_v = _pack(sched, per_hit, s, active, hi)
            corr = L.forces_correction(sy, o, freq, system_frf, angs[s][active], c_r, c_v, dt)
        H.append((Hs, Hs + corr))
    H0 = H[0][1]
    dH = np.stack([(H[j + 1][1] - H0) * f for j, (_s, f) in enumerate(members)])
    return H0, dH


def slack_block(spec_x, o, m: np.ndarray, members: list[tuple[object, float]], kept=None,
                ties: dict | None = None) -> np.ndarray | None:
    """The Jacobian block (rows, params) of slack run ``o``'s profiled residual at the lines ``m``
    (:func:`slack_frf_derivative` projected by :func:`mew.diagnose.jacobian.derivative_block`;
    ``kept``, ``ties`` as there). None: take finite differences."""
    got = slack_frf_derivative(spec_x, o, o.freq[m], members)
    if got is None:
        return None
    H0, dH = got
    Hm = kept[0] if kept is not None else H0
    return derivative_block(o, m, Hm, dH, kept, ties)


__all__ = ["SLACK_TANGENT", "STEP", "slack_block", "slack_frf_derivative", "slack_run", "systems_derivative"]
