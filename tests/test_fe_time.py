"""Hammer responses of the FE wheel (mew.fe.dynamics): the closed-form modal superposition against a
direct Runge-Kutta integration of the full FE equations, and the tension-only hinges against it when
no hinge goes slack.

Tolerances: with every mode kept the two routes solve the same linear ODE; DOP853 at rtol 1e-10 agrees
to ~1e-7 of the peak (1e-5 asserted). All taut, the tension-only integration is the linear response to
its own rtol (1e-8; 1e-5 asserted).
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
from scipy.integrate import solve_ivp

from mew.fe import FeModel, assemble_fe
from mew.fe.dynamics import half_sine_response, modal_model, tension_only_response
from mew.params import paper_wheel

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    P = paper_wheel(12)
    P = replace(P, c_r=P.damping()[0], c_v=P.damping()[1])
AMP, TAU, T0 = -500.0, 1.0e-3, 2.0e-3
T = np.linspace(0.0, 0.05, 801)


def _hinged_wheel(angles: tuple[float, ...]):
    """The tension-only tests' wheel: 18 elements, clasp hinges 0.9 of the pitch wide, modes to 1500 Hz;
    (modal model, hammer row at 0 deg, radial output rows at ``angles`` [deg], k_r per hinge [N/m])."""
    p = replace(P, hinge_width_deg=0.9 * 30.0)
    fe = assemble_fe(FeModel(p, 18, "hinges"))
    mm = modal_model(fe, f_modes=1500.0)
    out = np.array([fe.rows(a, "radial") for a in angles])
    return mm, fe.rows(0.0, "radial"), out, p.k_r * 2 * np.pi * p.R / p.hinges


def _direct(fe, force_row, out_rows):
    n = fe.size
    Minv = np.linalg.inv(fe.M)

    def rhs(t, x):
        f = AMP * np.sin(np.pi * (t - T0) / TAU) if T0 <= t <= T0 + TAU else 0.0
        return np.r_[x[n:], Minv @ (force_row * f - fe.K @ x[:n] - (fe.C + fe.G) @ x[n:])]

    sol = solve_ivp(rhs, (0, T[-1]), np.zeros(2 * n), method="DOP853", t_eval=T, rtol=1e-10, atol=1e-16,
                    max_step=TAU / 8)
    acc = np.array([rhs(t, x)[n:] for t, x in zip(T, sol.y.T)]).T
    return out_rows @ acc


def test_modal_superposition_equals_direct_integration():
    fe = assemble_fe(FeModel(P, 12, "hinges", hub_dofs=("x", "z")))
    mm = modal_model(fe, f_modes=1e9)  # every mode
    frow = fe.rows(0.0, "radial")
    out = np.array([fe.rows(a, "radial") for a in (0.0, 77.0, 196.0)])
    y = half_sine_response(mm, T, AMP, TAU, T0, frow, out)
    ref = _direct(fe, frow, out)
    peak = np.max(np.abs(ref))
    assert peak > 1.0  # m/s^2: a real response
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-5 * peak)


def test_tension_only_all_taut_is_linear_and_slack_changes_it():
    p = replace(P, hinge_width_deg=0.9 * 30.0)
    fe = assemble_fe(FeModel(p, 24, "hinges"))
    mm = modal_model(fe, f_modes=2500.0)
    frow = fe.rows(0.0, "radial")
    out = np.array([fe.rows(a, "radial") for a in (0.0, 118.0)])
    lin = half_sine_response(mm, T, AMP, TAU, T0, frow, out)
    kr = p.k_r * 2 * np.pi * p.R / p.hinges
    taut, tmin = tension_only_response(mm, T, AMP, TAU, T0, frow, out, pretension=1e7, kappa_r=kr)
    assert np.all(tmin > 0)
    np.testing.assert_allclose(taut, lin, rtol=0, atol=1e-5 * np.max(np.abs(lin)))
    # a pre-tension below the hinge's peak load: the hinge under the hammer goes slack (far below it,
    # the published k_v < 0, left unopposed by slack hinges, makes n = 1 unstable: refused as a runaway)
    a_max = -(tmin - 1e7).min() / kr
    slack, tmin2 = tension_only_response(mm, T, AMP, TAU, T0, frow, out, pretension=0.8 * kr * a_max, kappa_r=kr)
    assert tmin2.min() < 0
    assert np.max(np.abs(slack - lin)) > 0.01 * np.max(np.abs(lin))


def test_tension_only_switch_to_closed_form_changes_nothing():
    """Integrating the whole record, or only until the hinges stay taut then continuing in closed form."""
    mm, frow, out, kr = _hinged_wheel((0.0, 118.0))
    t = np.linspace(0.0, 0.12, 481)
    args = (mm, t, 2 * AMP, TAU, T0, frow, out)
    full, tm = tension_only_response(*args, pretension=250.0, kappa_r=kr, t_switch=1.0)
    part, _ = tension_only_response(*args, pretension=250.0, kappa_r=kr, t_switch=0.01)
    assert tm.min() < 0  # it did go slack
    np.testing.assert_allclose(part, full, rtol=0, atol=1e-5 * np.max(np.abs(full)))


def test_half_sine_response_equals_its_plain_evaluation():
    """The column-restricted, output-folded evaluation (mew.fe.dynamics.half_sine_response) against the
    plain one it replaced (every mode at every sample, then coordinates, then outputs), for the three
    output quantities: to 1e-12 of the peak (both are the same closed form summed in another order:
    round-off ~1e-15; a pulse sample put in the wrong branch or a dropped force term is off by ~1e-3
    and more), on a grid that samples the pulse (16 samples in it), and a hit between samples."""
    from mew.fe.reference import _half_sine_response_plain

    fe = assemble_fe(FeModel(P, 12, "hinges", hub_dofs=("x", "z")))
    mm = modal_model(fe, f_modes=3000.0)
    frow = fe.rows(0.0, "radial")
    out = np.array([fe.rows(a, "radial") for a in (0.0, 77.0, 196.0)])
    t = np.arange(4096) / 32768.0
    for quantity in ("displacement", "velocity", "acceleration"):
        for t0 in (T0, T0 + 0.37 / 32768.0):
            y = half_sine_response(mm, t, AMP, TAU, t0, frow, out, quantity)
            ref = _half_sine_response_plain(mm, t, AMP, TAU, t0, frow, out, quantity)
            assert np.max(np.abs(ref)) > 0
            np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_chunked_routes_equal_the_whole_record_routes(monkeypatch):
    """The FE synthesis' cheaper routes (mew.fe.dynamics: the half-sine response and the tension-only
    continuation evaluated in chunks of samples, the slack check through BLAS, the clasp correction
    only near slack) against the routes they replaced (the whole record at once), with small chunks so
    that the pulse, the switch and the record's end fall inside and across chunk edges, on an odd and
    an even record length, a hit that slackens the hinge under the hammer and a switch time that has
    to double. Both compute every element by the same operations in the same order; only BLAS may
    accumulate a column of a chunk in another order than the whole record's (on this machine's
    OpenBLAS they are bit-identical: benchmarks/fe_synth_cost.py --compare). Asserted to 1e-12 of the
    peak (~2m eps = 2e-14 of a modal sum, x 50 for its cancellation); a sample put in the wrong chunk
    or branch, or a correction dropped where a point is slack, is off by >= 1e-3."""
    from mew.fe import dynamics as DY
    from mew.fe import reference as RF

    monkeypatch.setattr(DY, "CHUNK", 96)
    mm, frow, out, kr = _hinged_wheel((0.0, 118.0, 240.0))
    calls: list[bool] = []
    check = DY._goes_slack
    monkeypatch.setattr(DY, "_goes_slack", lambda *a: calls.append(check(*a)) or calls[-1])
    for n in (961, 960):
        t = np.arange(n) / 8000.0
        for t0 in (T0, T0 + 0.37 / 8000.0):
            y = half_sine_response(mm, t, AMP, TAU, t0, frow, out)
            ref = RF._half_sine_response_whole(mm, t, AMP, TAU, t0, frow, out)
            np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
        calls.clear()
        args = (mm, t, 2 * AMP, TAU, T0, frow, out)
        y, tmin = tension_only_response(*args, pretension=250.0, kappa_r=kr, t_switch=0.004)
        ref, tref = RF._tension_only_response_plain(*args, pretension=250.0, kappa_r=kr, t_switch=0.004)
        assert tref.min() < 0 and True in calls  # it went slack, and the switch time doubled
        np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
        np.testing.assert_allclose(tmin, tref, rtol=0, atol=1e-12 * np.max(np.abs(tref)))


def test_tension_only_slack_time_per_hinge():
    """``slack_time``: each hinge's time slack [s] from the FE's own tension history. The response is
    the one without the flag (bit for bit: the same integration); a hinge has slack time exactly where
    its least tension is below zero; the time counted on the record grid agrees with the one on a 4x
    finer grid within 2 steps of the coarse grid (a sampled interval's count is off by < 1 step at each
    end), and a slack spell of a hit lasts a fraction of a ring period, far below the record."""
    mm, frow, out, kr = _hinged_wheel((0.0, 118.0))
    t = np.linspace(0.0, 0.06, 1201)
    args = (mm, t, 2 * AMP, TAU, T0, frow, out)
    y0, tm0 = tension_only_response(*args, pretension=250.0, kappa_r=kr)
    y, tm, ts = tension_only_response(*args, pretension=250.0, kappa_r=kr, slack_time=True)
    np.testing.assert_array_equal(y, y0)
    np.testing.assert_array_equal(tm, tm0)
    assert ts.shape == tm.shape and tm.min() < 0  # it did go slack
    np.testing.assert_array_equal(ts > 0, tm < 0)
    tf = np.linspace(0.0, 0.06, 4801)
    _, tmf, tsf = tension_only_response(mm, tf, 2 * AMP, TAU, T0, frow, out, pretension=250.0, kappa_r=kr,
                                        slack_time=True)
    dt = t[1] - t[0]
    np.testing.assert_allclose(ts, tsf, rtol=0, atol=2 * dt)
    assert 0 < ts.max() < 0.1 * t[-1]
