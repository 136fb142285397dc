"""The road and force chains inside a step (fmu_src.wheel_pair): a cubic road and a linear suspension force.

Over a step the wheel feels ``z + z' s + z'' s^2/2 + z''' s^3/6`` (inputs z_road .. z_road_dddot) and
``F_susp + F_susp_dot s``. Reference that shares no code with the chains: the wheel's physics model
(``mew.wheel.loaded_wheel``, inputs F_hub, z, z', z'') driven by a polynomial input generator ``g' = N g``
(N nilpotent), solved by one ``scipy.linalg.expm`` of the augmented system. For a cubic road and a linear
force that is the exact solution, so the chains must match it to rounding (1e-12 relative).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from fmu_src.wheel_model import build_wheel, default_parameters
from fmu_src.wheel_pair import wheel_pair
from mew.errors import MewInputError
from mew.params import paper_wheel
from vehicle.road_profile import step_cubics
from vehicle.slaves import StateSpaceWheel

SMALL = {"n_modes": 12, "harmonics": 30, "load_n": 3000.0}
CONTACTS = {
    "pinned": {},
    "unilateral": {"tread_stiffness": 1.0e7, "tread_damping": 2.0e3, "unilateral": True},
}
# a cubic road (m, m/s, m/s^2, m/s^3 at s = 0) and a linear force change (N, N/s): small enough that the
# unilateral wheel keeps contact over the step (no event), large enough that every term matters
Z = (2e-4, 3e-2, 40.0, -6e4)
F = (400.0, 3e5)
H = 1e-3


@pytest.fixture(scope="module", params=sorted(CONTACTS))
def built(request: pytest.FixtureRequest):
    params = {**default_parameters(), **SMALL, **CONTACTS[request.param]}
    b = build_wheel(params)
    return params, b, wheel_pair(params, b)


def exact_wheel_state(lw, f_static: float, xw0: np.ndarray, h: float) -> np.ndarray:
    """The physics model's state after ``h`` [s] under the cubic road Z and the force F (generator route)."""
    A, B = np.asarray(lw.ss.A, dtype=float), np.asarray(lw.ss.B, dtype=float)
    n = A.shape[0]
    # generator g = [z, z', z'', z''', F_up, F_up', 1], F_up = f_static - F_susp(s) (upward perturbation)
    M = np.zeros((n + 7, n + 7))
    M[:n, :n] = A
    M[:n, n + 4] = B[:, 0]
    M[:n, n:n + 3] = B[:, 1:4]
    M[n, n + 1] = M[n + 1, n + 2] = M[n + 2, n + 3] = M[n + 4, n + 5] = 1.0
    g0 = np.array([Z[0], Z[1], Z[2], Z[3], -F[0], -F[1], 1.0])
    return (expm(M * h) @ np.r_[xw0, g0])[:n]


def pair_input(f_static: float, m: int, z=Z, f=F) -> np.ndarray:
    u = np.zeros(m)
    u[:5] = [f_static + f[0], z[0], z[1], z[2], 1.0]
    u[5:7] = [z[3], f[1]]
    return u


def test_one_step_is_exact_for_a_cubic_road_and_a_linear_force(built) -> None:
    params, (lw, _, _), wp = built
    nw = np.asarray(lw.ss.A).shape[0]
    rng = np.random.default_rng(7)
    x0 = np.zeros(wp.n_states)
    x0[:nw] = 1e-5 * rng.standard_normal(nw)  # a wheel already moving
    r = wp.pair.advance(x0, pair_input(wp.f_static, wp.pair.m), 0, True, H)
    assert not r.events and r.mode == 0
    want = exact_wheel_state(lw, wp.f_static, x0[:nw], H)
    err = np.max(np.abs(r.x[:nw] - want)) / np.max(np.abs(want))
    assert err < 1e-12, err
    # and the chains really act: the held (quadratic) road and held force miss it by far more
    u0 = pair_input(wp.f_static, wp.pair.m)
    u0[5:7] = 0.0
    r0 = wp.pair.advance(x0, u0, 0, True, H)
    assert np.max(np.abs(r0.x[:nw] - want)) / np.max(np.abs(want)) > 1e-4


def test_steps_resplit_with_the_polynomial_restarted_agree(built) -> None:
    # 4 steps of H/4, each restarted (chains zeroed) from the polynomial's Taylor coefficients at its start,
    # equal one step of H: the chains continue the same cubic, to rounding
    params, (lw, _, _), wp = built
    m = wp.pair.m
    x = wp.x0.copy()
    for i in range(4):
        s = i * H / 4
        z = (Z[0] + Z[1] * s + Z[2] * s**2 / 2 + Z[3] * s**3 / 6, Z[1] + Z[2] * s + Z[3] * s**2 / 2,
             Z[2] + Z[3] * s, Z[3])
        x[list(wp.road_states) + list(wp.force_states)] = 0.0
        x = wp.pair.advance(x, pair_input(wp.f_static, m, z, (F[0] + F[1] * s, F[1])), 0, True, H / 4).x
    one = wp.pair.advance(wp.x0.copy(), pair_input(wp.f_static, m), 0, True, H).x
    nw = np.asarray(lw.ss.A).shape[0]
    assert np.max(np.abs(x[:nw] - one[:nw])) < 1e-12 * np.max(np.abs(one[:nw]))


def test_state_space_wheel_chains_are_exact_for_a_cubic() -> None:
    p = paper_wheel(12)
    w = StateSpaceWheel(p, 3000.0, 0.0, n_modes=12)
    from mew.wheel import loaded_wheel

    lw = loaded_wheel(p, 3000.0, 0.0, n_modes=12)
    f_static = w._f_static
    w.set_inputs(f_static + F[0], *Z, F[1])
    w.do_step(0.0, H)
    nw = np.asarray(lw.ss.A).shape[0]
    want = exact_wheel_state(lw, f_static, np.zeros(nw), H)
    assert np.max(np.abs(w._x[:nw] - want)) < 1e-12 * np.max(np.abs(want))


def test_step_cubics_reproduce_a_cubic_road_and_join_continuously() -> None:
    t = np.arange(11) * 2e-3
    c = np.array([1e-3, -0.02, 30.0, 5e3])  # z = c0 + c1 t + c2 t^2 + c3 t^3

    def z(tt):
        return c[0] + c[1] * tt + c[2] * tt**2 + c[3] * tt**3

    zd = c[1] + 2 * c[2] * t + 3 * c[3] * t**2
    a, j = step_cubics(z(t), zd, 2e-3)
    assert np.allclose(a, 2 * c[2] + 6 * c[3] * t, rtol=1e-9, atol=0)
    assert np.allclose(j, 6 * c[3], rtol=1e-9, atol=0)
    # any road: each piece ends on the next sample's height and velocity (continuous in z and z')
    rng = np.random.default_rng(1)
    zs, vs = rng.standard_normal(11) * 1e-3, rng.standard_normal(11) * 1e-2
    a, j = step_cubics(zs, vs, 2e-3)
    h = 2e-3
    end_z = zs[:-1] + vs[:-1] * h + a[:-1] * h**2 / 2 + j[:-1] * h**3 / 6
    end_v = vs[:-1] + a[:-1] * h + j[:-1] * h**2 / 2
    assert np.allclose(end_z, zs[1:], rtol=0, atol=1e-15) and np.allclose(end_v, vs[1:], rtol=0, atol=1e-13)


def test_step_cubics_bad_input() -> None:
    with pytest.raises(MewInputError, match="dt"):
        step_cubics(np.zeros(3), np.zeros(3), 0.0)
    with pytest.raises(MewInputError, match="step_cubics"):
        step_cubics(np.zeros(3), np.zeros(2), 1e-3)


def test_native_wheel_feels_the_same_cubic_road_and_linear_force(tmp_path) -> None:
    # the native C FMU (modal form, its own stepping) against the pure-Python wheel on one step with every
    # chain input set, then a second step with only the road re-set (the force chain carries on): the same
    # physics, so the outputs agree to the modal form's rounding (measured ~1e-12; bound 1e-9 of each
    # output's swing); without the new inputs (0) both differ from this by > 1e-4
    from vehicle.slaves import NativeWheel

    p = paper_wheel(12)
    py = StateSpaceWheel(p, 3000.0, 0.0, n_modes=12)
    nat = NativeWheel.for_parameters(12, 3000.0, 0.0, hub_mass=p.hub_mass, n_modes=12, build_dir=tmp_path)
    try:
        f0 = py._f_static
        ys = []
        for w in (py, nat):
            w.set_inputs(f0 + F[0], *Z, F[1])
            w.do_step(0.0, H)
            y1 = w.outputs()
            w.set_inputs(f0 + F[0] + F[1] * H, Z[0], Z[1], Z[2], Z[3], F[1])
            w.do_step(H, H)
            ys.append((y1, w.outputs()))
        for a, b in zip(*ys):
            scale = np.maximum(np.abs(a), 1e-12)
            assert np.all(np.abs(a - b) <= 1e-9 * scale + 1e-15), (a, b)
        held = StateSpaceWheel(p, 3000.0, 0.0, n_modes=12)
        held.set_inputs(f0 + F[0], Z[0], Z[1], Z[2])
        held.do_step(0.0, H)
        assert np.max(np.abs(held.outputs()[:2] - ys[1][0][:2]) / np.abs(ys[1][0][:2])) > 1e-4
    finally:
        nat.close()


def test_master_refuses_a_scheme_the_wheel_cannot_take() -> None:
    from vehicle.master import cosimulate
    from vehicle.quarter_car import QuarterCar
    from vehicle.roads import RoadProfile

    car = QuarterCar()
    p = paper_wheel(12)
    w = StateSpaceWheel(p, car.static_load(p.hub_mass, p.ring_mass), 0.0, n_modes=12)
    flat = RoadProfile(np.array([0.0, 100.0]), np.array([0.0, 0.0]))
    with pytest.raises(MewInputError, match="road_hold"):
        cosimulate(car, w, flat, 10.0, 0.01, 1e-3, road_hold="spline")
    with pytest.raises(MewInputError, match="coupling"):
        cosimulate(car, w, flat, 10.0, 0.01, 1e-3, coupling="implicit")
    w.input_derivatives = False  # as an FMU with the 4 table inputs only
    with pytest.raises(MewInputError, match="does not take z_road_dddot"):
        cosimulate(car, w, flat, 10.0, 0.01, 1e-3, coupling="linear")
    r = cosimulate(car, w, flat, 10.0, 0.01, 1e-3)  # its default: quadratic road, held force
    assert r.info["road_hold"] == "quadratic" and r.info["coupling"] == "hold"
