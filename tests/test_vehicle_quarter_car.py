"""Body and strut of the quarter car: damper curve, bump stops, exact body step, validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mew.errors import MewInputError
from vehicle.quarter_car import BumpStops, DamperCurve, QuarterCar, parse_damper_table


def test_damper_curve_asymmetric_and_extrapolated() -> None:
    d = DamperCurve.asymmetric(c_rebound=2000.0, c_compression=1000.0, knee_mps=0.1)
    assert d(0.05) == pytest.approx(100.0)  # rebound, low-speed rate 2000 N s/m
    assert d(-0.05) == pytest.approx(-50.0)  # compression, 1000 N s/m
    assert d(0.3) == pytest.approx(200.0 + 1000.0 * 0.2)  # high-speed rate c/2, beyond the table end too
    assert d(-0.3) == pytest.approx(-100.0 - 500.0 * 0.2)
    assert parse_damper_table([(0.1, 150.0), (-0.1, -80.0), (0.0, 0.0)])(0.05) == pytest.approx(75.0)


@pytest.mark.parametrize(("v", "f", "match"), [
    ((0.0, -0.1, 0.1), (0.0, -1.0, 1.0), "increase"),
    ((-0.1, 0.1), (-10.0, 5.0 + 0.0), None),
    ((-0.1, 0.0, 0.1), (5.0, 0.0, 5.0), "sign"),
    ((-0.1, 0.0, 0.1), (-5.0, 1.0, 5.0), r"\(0 m/s, 0 N\)"),
])
def test_damper_curve_rejects_bad_tables(v, f, match) -> None:
    if match is None:  # (-0.1,-10),(0.1,5) interpolates to -2.5 N at 0: not through the origin
        match = "origin|0 m/s"
    with pytest.raises(MewInputError, match=match):
        DamperCurve(v, f)


def test_bump_stops_engage_beyond_travel() -> None:
    b = BumpStops(compression_m=0.05, rebound_m=0.08, stiffness=1e5)
    assert b(-0.04) == 0.0 and b(0.07) == 0.0
    assert b(-0.06) == pytest.approx(-1e3)
    assert b(0.09) == pytest.approx(1e3)
    car = QuarterCar(bump_stops=b)
    assert not car.linear
    assert car.strut_force(-0.06, 0.0) == pytest.approx(20e3 * -0.06 - 1e3)


def _reference(car: QuarterCar, dt: float, zh, vh, n: int) -> np.ndarray:
    """Body state after n steps with the hub moving as zh(t), vh(t), by a tight adaptive integrator."""
    def rhs(t, x):
        return [x[1], -car.strut_force(x[0] - zh(t), x[1] - vh(t)) / car.body_mass]

    sol = solve_ivp(rhs, (0.0, n * dt), [0.0, 0.0], rtol=1e-11, atol=1e-13, max_step=dt / 4,
                    t_eval=np.arange(n + 1) * dt)
    return sol.y.T


@pytest.mark.parametrize("car", [QuarterCar(), QuarterCar(damper_curve=DamperCurve.asymmetric(),
                                                          bump_stops=BumpStops(compression_m=0.002))])
def test_body_step_against_ode_solver(car: QuarterCar) -> None:
    # hub moving linearly in time between samples (a ramp, then back): the FOH body step is exact for
    # the linear strut (to round-off) and RK4-accurate for the nonlinear one (kinks: first order)
    dt, n = 2e-3, 400
    tk = np.arange(n + 1) * dt
    zk = 0.01 * np.sin(2 * np.pi * 3.0 * tk)  # hub samples
    zh = lambda t: np.interp(t, tk, zk)  # noqa: E731 - piecewise-linear hub motion
    vk = np.gradient(zk, dt)
    vh = lambda t: np.interp(t, tk, vk)  # noqa: E731
    ref = _reference(car, dt, zh, vh, n)
    st = car.stepper(dt, substeps=8)
    x = np.zeros((n + 1, 2))
    for k in range(n):
        x[k + 1] = st.step(x[k, 0], x[k, 1], zk[k], vk[k], zk[k + 1], vk[k + 1])
    err = np.max(np.abs(x[:, 0] - ref[:, 0])) / np.max(np.abs(ref[:, 0]))
    assert err < (1e-7 if car.linear else 1e-4), err


def test_zoh_hold_is_first_order_and_foh_better() -> None:
    car = QuarterCar()
    dt, n = 5e-3, 200
    tk = np.arange(n + 1) * dt
    zk = 0.01 * np.sin(2 * np.pi * 2.0 * tk)
    vk = 0.01 * 2 * np.pi * 2.0 * np.cos(2 * np.pi * 2.0 * tk)
    ref = _reference(car, dt, lambda t: np.interp(t, tk, zk), lambda t: np.interp(t, tk, vk), n)
    errs = {}
    for hold in ("foh", "zoh"):
        st = car.stepper(dt, hold=hold)
        x = np.zeros(2)
        out = [x]
        for k in range(n):
            x = np.array(st.step(*x, zk[k], vk[k], zk[k + 1], vk[k + 1]))
            out.append(x)
        errs[hold] = np.max(np.abs(np.array(out)[:, 0] - ref[:, 0]))
    assert errs["foh"] < 1e-3 * errs["zoh"]


def test_static_load_and_validation() -> None:
    car = QuarterCar(body_mass=350.0)
    assert car.static_load(20.0, 108.0) == pytest.approx((350 + 20 + 108) * 9.81)
    assert car.static_suspension_force() == pytest.approx(350 * 9.81)
    for kw, name in (({"body_mass": 0.0}, "body_mass"), ({"spring_k": -1.0}, "spring_k"),
                     ({"damper_c": float("nan")}, "damper_c")):
        with pytest.raises(MewInputError, match=name):
            QuarterCar(**kw)
    with pytest.raises(MewInputError, match="hub_mass"):
        car.static_load(-1.0, 100.0)
    with pytest.raises(MewInputError, match="hold"):
        car.stepper(1e-3, hold="cubic")
