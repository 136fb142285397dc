"""A slack hinge loses its tangential share of k_v as well as its radial spring (the FE truth,
mew.fe.dynamics.tension_only_response, and the term, mew.diagnose.slack.tangential_shares; derivation
in the FE module's docstring: a pin-jointed link carries only its own force, so taut it adds kappa_r
radially and a tangential stiffness through its tension, slack nothing).

1. The FE's per-point tangential share is the smeared k_v over the clasp: sum_p s_p v_p^T v_p against
   R k_v int_clasp v_rel^T v_rel dtheta by an independent 400-point midpoint rule on the FE's own rows.
   Tolerance 1e-4 relative: the midpoint rule's error at 400 points over one 19 deg clasp of a cubic
   Hermite field (~1e-6), far below a wrong width or weight (>= 5 %).
2. Taut everywhere the gate changes nothing: a hit that slackens no hinge gives the same FE response
   with and without the gate to round-off (the gate only acts on slack points: asserted equal to
   1e-12 of the peak), and the term's prediction is exactly the linear FRF (no correction at all).
3. The issue's 150 N case: 18 hinges, a 1500 N hit. With the smeared k_v kept under slack hinges the FE
   response runs away (measured at 0.08 s, 36 elements); with the gate it does not, while hinges do go
   slack. (An 1800 N hit still runs away at 150 N with the gate: docs/DECISIONS.md, not asserted.)
"""

from __future__ import annotations

import numpy as np
import pytest

from mew.diagnose import synth as S
from mew.diagnose.fe_synth import HAMMER_DEG, fe_model
from mew.errors import MewPhysicsError
from mew.fe.dynamics import modal_model, tension_only_response
from mew.fe.ring import assemble_fe

P18 = S.baseline_params(18)
KR = P18.k_r * 2 * np.pi * P18.R / 18


def _fe(pretension: float, n_elements: int = 24):
    return assemble_fe(fe_model(P18, "slack_hinges", pretension, n_elements=n_elements, angle=0.0, offset=0.0,
                                angles=(0.0,)))


def test_fe_tangential_share_is_the_smeared_kv_over_the_clasp():
    fe = _fe(250.0)
    p = fe.model.params
    assert p.k_v < 0 and p.hinge_width_deg > 0
    j = 3
    _, vr, _ = fe.hinge_points[j]
    S_share = (vr * fe.hinge_kv[j][:, None]).T @ vr
    width = np.deg2rad(p.hinge_width_deg)
    th = np.rad2deg(fe.hinge_angles[j]) + np.rad2deg(width) * ((np.arange(400) + 0.5) / 400 - 0.5)
    rows = np.array([fe.rows(float(a), "tangential", relative=True) for a in th])
    S_ref = p.R * p.k_v * (width / 400) * rows.T @ rows
    assert np.linalg.norm(S_share - S_ref) <= 1e-4 * np.linalg.norm(S_ref)


def test_gate_changes_nothing_while_every_hinge_is_taut():
    fe = _fe(1e7)
    mm = modal_model(fe, 2000.0)
    frow = fe.rows(HAMMER_DEG)
    t = np.arange(int(0.05 * 16384)) / 16384.0
    y1, tmin = tension_only_response(mm, t, -1500.0, 0.7e-3, 0.01, frow, frow[None, :], pretension=1e7, kappa_r=KR)
    y0, _ = tension_only_response(mm, t, -1500.0, 0.7e-3, 0.01, frow, frow[None, :], pretension=1e7, kappa_r=KR,
                                  gate_tangential=False)
    assert tmin.min() > 0
    assert np.max(np.abs(y1 - y0)) <= 1e-12 * np.max(np.abs(y0))


def test_term_prediction_is_linear_when_nothing_slackens():
    from dataclasses import replace

    from mew.diagnose.slack import HitForces, clipped_correction

    p = S._effect_params(S.baseline_params(12), "slack_hinges", 1.0, (), 0.0)
    system = S.truth_system(replace(p, hinge_pretension=1e7), "slack_hinges", harmonics=8)
    fs, n = 2048.0, 512
    tt = np.arange(n) / fs
    force = np.where((tt >= 0.02) & (tt <= 0.026), -1500.0 * np.sin(np.pi * (tt - 0.02) / 6e-3), 0.0)

    class Obs:
        hits = HitForces(force[None, :], fs)
        exc_angle_deg, exc_direction, exp_tau_s, channels = 0.0, "radial", None, []

    assert clipped_correction(system, Obs, np.linspace(10, 200, 20), None) is None


def test_150n_hit_runs_away_without_the_gate_and_not_with_it():
    fe = _fe(150.0)
    mm = modal_model(fe, 2000.0)
    frow = fe.rows(HAMMER_DEG)
    t = np.arange(int(0.25 * 16384)) / 16384.0
    with pytest.raises(MewPhysicsError, match="runs away"):
        tension_only_response(mm, t, -1500.0, 0.7e-3, 0.05, frow, frow[None, :], pretension=150.0, kappa_r=KR,
                              gate_tangential=False)
    y, tmin = tension_only_response(mm, t, -1500.0, 0.7e-3, 0.05, frow, frow[None, :], pretension=150.0, kappa_r=KR)
    assert np.sum(tmin < 0) >= 1 and np.all(np.isfinite(y))
