"""The slack run's Jacobian from one frozen-set marching (mew.diagnose.slack_jacobian) against
differences of the full nonlinear marching, on the small tension-only wheel of tests/slack_helpers.py
(12 hinges, 8 harmonics, two half-sine hits, 3 accelerometers, 60 lines; the model's tangential gate on).

Tolerances. Where no clasp point changes its state under the difference step (shallow slackening,
share 0.8, central step 1e-5 relative): the central difference's truncation (h^2 / 6) |f'''| / |f'| is
~1e-10 relative and its round-off ~1e-16 |H| / h ~ 1e-11 |H|, so the reference is good to ~1e-9;
the T0 column is exact up to round-off (the frozen-set recursion is affine in T0: measured 4e-10, asserted
1e-7), the stiffness and offset columns carry the one-sided truncation of their 1e-6 step, (h / 2)
|f''| / |f'| (measured 4.5e-5 for k_r, 8e-6 for the offset; asserted 3e-4: f'' / f' up to ~100 near a
resonance line). A dropped term of the recursion (a mask, an input, the tangential share) is an O(1)
error. Where the active set moves under the step (deeper slackening, share 0.65), the binary tangential
gate makes the full marching a staircase in the parameter (each (step, point) that flips switches the
share s_p v_p on or off for one step): a 2-point quotient then measures the smooth slope plus the jumps
it happens to straddle. The frozen set alone misses the mean of those jumps (measured 27 % of the
regression slope over +-3e-3 of T0); with the spell-boundary impulse it is within 2 % (asserted 6 %:
the regression's own scatter, 21 points over ~40 flips, is ~1/sqrt(40) of the jump part)."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from mew.diagnose import slack as L
from mew.diagnose import slack_jacobian as SJ
from mew.diagnose import slack_march as SM
from mew.diagnose import synth as S
from mew.diagnose.channels import Channel
from mew.diagnose.evaluate import system_frf
from mew.diagnose.modal_cache import per_system
from tests.slack_helpers import slack_case

FREQ = np.linspace(20.0, 250.0, 60)


def _case(share: float):
    truth, hits = slack_case(share)
    chans = [Channel(f"c{i}", a, "radial", "acceleration", "ring") for i, a in enumerate((0.0, 130.0, 250.0))]
    obs = SimpleNamespace(hits=hits, exc_angle_deg=0.0, exc_direction="radial", exp_tau_s=0.2, channels=chans)
    p0 = truth.params

    def at(name: str, dx: float):
        """The system with ``name`` moved by dx of its scale (T0, k_r: relative; the offset: in deg)."""
        scale = 1.0 if name == "hinge_offset_deg" else getattr(p0, name)
        return S.truth_system(replace(p0, **{name: getattr(p0, name) + dx * scale}), "slack_hinges", harmonics=8)

    def H(system):
        return L.predict_slack_frf(system, obs, FREQ, system_frf)

    return truth, obs, at, H


NAMES = ("hinge_pretension", "k_r", "hinge_offset_deg")


def _frozen(truth, obs, at, boundary: bool = True):
    """(H0, dH) of the frozen-set route; ``boundary`` False: without the gate's spell-boundary impulse
    (the exact derivative where the active set holds)."""
    members = [(at(n, SJ.STEP), 1.0 / SJ.STEP) for n in NAMES]
    orig = SM.replay_frozen
    SJ.replay_frozen = lambda *a: orig(*a, boundary=boundary)
    try:
        return SJ.systems_derivative(truth, members, obs, FREQ)
    finally:
        SJ.replay_frozen = orig


def _masks(system, obs):
    """The marching's (hit, step, point) slack set (midpoint masks) of ``obs``'s hits on ``system``."""
    up = L._SUBSTEPS[0]
    dt = 1.0 / (obs.hits.fs * up)
    _ang, m = per_system(system, ("slack_marcher", 0.0, "radial", dt), lambda s: L._marcher(s, 0.0, "radial", dt))
    m.record = True
    L.clipped_forces(system, obs.hits, 0.0, "radial")
    sched = m.schedules[id(SM.fine_forces(obs.hits, up, half_step=True))]
    return {(k, i, p) for k, steps in enumerate(sched.masks) for i, _ms, mh in steps for p in np.flatnonzero(mh)}


def test_frozen_marching_is_the_marching():
    truth, obs, at, H = _case(0.65)
    H0, _dH = _frozen(truth, obs, at)
    # the nominal member replays the schedule: the marching's own forces, up to the order of the sums
    assert np.max(np.abs(H0 - H(truth))) <= 1e-10 * np.max(np.abs(H0))


def test_columns_equal_central_differences_where_the_active_set_holds():
    truth, obs, at, H = _case(0.8)
    _H0, dH = _frozen(truth, obs, at, boundary=False)
    nominal = _masks(truth, obs)
    assert len(nominal) > 20  # some points slack
    tol = {"hinge_pretension": 1e-7, "k_r": 3e-4, "hinge_offset_deg": 3e-4}
    for name, d in zip(NAMES, dH):
        h = 1e-5
        # the reference's premise: the step moves no point across the clip
        assert _masks(at(name, h), obs) == nominal and _masks(at(name, -h), obs) == nominal
        cd = (H(at(name, h)) - H(at(name, -h))) / (2 * h)
        assert np.max(np.abs(d - cd)) <= tol[name] * np.max(np.abs(cd)), name


def test_moving_active_set_disagrees_by_the_flips_and_the_boundary_impulse_takes_their_mean():
    truth, obs, at, H = _case(0.65)
    nominal = _masks(truth, obs)
    rel = 3e-3
    u = np.linspace(-rel, rel, 21)
    Hs = np.array([H(at("hinge_pretension", x)) for x in u])
    flips = len(_masks(at("hinge_pretension", rel), obs) ^ nominal)
    assert flips > 10  # the active set moves under this step
    slope = np.tensordot(u, Hs - Hs.mean(axis=0), axes=(0, 0)) / np.sum(u ** 2)
    scale = np.max(np.abs(slope))
    d_b = _frozen(truth, obs, at)[1][0]
    d_f = _frozen(truth, obs, at, boundary=False)[1][0]
    err_b, err_f = np.max(np.abs(d_b - slope)) / scale, np.max(np.abs(d_f - slope)) / scale
    assert err_b < 0.06  # measured 0.019
    assert err_f > 3 * err_b  # measured 0.27: the gate's moving spell boundaries are the difference
