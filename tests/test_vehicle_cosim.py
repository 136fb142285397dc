"""Co-simulation master vs the monolithic reference; the stiff wheel vs a 2-DOF quarter car; errors."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import control
import numpy as np
import pytest
from scipy.linalg import eig

from mew.errors import MewInputError
from mew.params import paper_wheel
from mew.wheel import loaded_wheel
from vehicle.master import cosimulate
from vehicle.monolithic import modes_hz, quarter_car_state_space, simulate_monolithic
from vehicle.quarter_car import QuarterCar
from vehicle.roads import RoadProfile, bump, iso8608_road
from vehicle.slaves import StateSpaceWheel

CAR = QuarterCar()
SPEED = 30.0  # km/h; on class B at 30 km/h the bilateral wheel keeps contact (min force ~1.7 kN)
DURATION = 2.5


@cache
def _setup(hinges: int = 12):
    p = paper_wheel(hinges)
    load = CAR.static_load(p.hub_mass, p.ring_mass)
    ss = loaded_wheel(p, load, SPEED).ss
    v = SPEED / 3.6
    road = iso8608_road("B", length_m=v * DURATION + 2.0, seed=3)
    x = road.x
    ramp = np.clip(x / (0.5 * v), 0, 1)
    road = RoadProfile(x, (road.z - road.z[0]) * (0.5 - 0.5 * np.cos(np.pi * ramp)))
    return p, load, ss, road


def _rel_rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2)))


def _errors(dt: float, coupling: str = "linear") -> float:
    p, load, ss, road = _setup()
    cs = cosimulate(CAR, StateSpaceWheel(p, load, SPEED), road, SPEED, DURATION, dt, coupling=coupling)
    mono = simulate_monolithic(CAR, p, road, SPEED, DURATION, dt, wheel_ss=ss)
    assert cs.t.shape == mono.t.shape
    return _rel_rms(cs.body_a, mono.body_a)


def test_static_equilibrium_stays_put() -> None:
    p, load, _, _ = _setup()
    flat = RoadProfile(np.array([0.0, 100.0]), np.array([0.0, 0.0]))
    r = cosimulate(CAR, StateSpaceWheel(p, load, SPEED), flat, SPEED, 0.5, 1e-3)
    # at rest on a flat road nothing moves: every perturbation stays at round-off level
    assert np.max(np.abs(r.body_a)) < 1e-9
    assert np.max(np.abs(r.contact_force - load)) < 1e-6 * load
    assert np.allclose(r.f_susp, CAR.body_mass * 9.81)


def test_cosim_matches_monolithic_within_1pct_at_1ms() -> None:
    # Spec: 1 % RMS of body acceleration at the default step. Measured 0.057 % with the linear coupling
    # (0.48 % with the held force): the margin covers other seeds/hinge counts.
    assert _errors(1e-3) < 0.01


@pytest.mark.parametrize("coupling, order, e_1ms", [("hold", 1.0, 0.01), ("linear", 2.0, 1e-3)])
def test_cosim_error_falls_with_the_order_of_the_coupling(coupling: str, order: float, e_1ms: float) -> None:
    # the monolithic reference feels the same road inside a step, so only the coupling error is left.
    # "hold" (F_susp of the step's start, the former coupling; this test asserted its slope ~1 before the
    # linear coupling became the default): first order, measured slopes 1.01, 1.01 and 0.48 % at 1 ms;
    # "linear" (F_susp extrapolated from its last two samples, vehicle.master): the force error over a
    # step is s (s + dt) F''/2, so second order, measured slopes 2.02, 2.01 and 0.057 % at 1 ms (wheel hop
    # ~30 Hz: omega dt = 0.2 at 1 ms, asymptotic already). Bounds: +-0.25 on the slope (a first-order
    # coupling cannot pass the second-order band), the 1 ms error within 2x of the measured one.
    e = [_errors(dt, coupling) for dt in (1e-3, 5e-4, 2.5e-4)]
    slopes = np.diff(np.log(e)) / np.log(0.5)
    assert np.all(np.abs(slopes - order) < 0.25), (e, slopes)
    assert e[0] < e_1ms, e


def test_bump_transient_agrees() -> None:
    p, load, ss, _ = _setup()
    road = bump(height_m=0.01, length_m=1.0, start_m=2.0, run_out_m=10.0)
    cs = cosimulate(CAR, StateSpaceWheel(p, load, SPEED), road, SPEED, 1.2, 1e-3)
    mono = simulate_monolithic(CAR, p, road, SPEED, 1.2, 1e-3, wheel_ss=ss)
    # measured: body_a 0.84 %, travel 0.31 %, contact force 2.8 % (its ring-mode content is where
    # the one-step force lag matters most); the bounds are the spec's 1 % and ~2x the measured ones
    assert _rel_rms(cs.body_a, mono.body_a) < 0.01
    assert _rel_rms(cs.travel, mono.travel) < 0.006
    assert _rel_rms(cs.contact_force - load, mono.contact_force - load) < 0.06


def test_stiff_wheel_reduces_to_point_contact_spring_tyre() -> None:
    """EI and k_r x 1e3: the wheel is a stiff point-contact spring; the quarter car's body and wheel-hop
    modes then equal a 2-DOF quarter car's with tyre stiffness = the wheel's static vertical stiffness.

    The scaled wheel is the same elastic system 1e3 times stiffer, so its hub mode carries the modal
    (effective) mass m_u = k_t / omega_w^2 of the wheel alone (hub free, no body), not the full
    hub + ring mass: that is the unsprung mass of the equivalent 2-DOF model.
    """
    p = paper_wheel(12)
    stiff = replace(p, EI=p.EI * 1e3, k_r=p.k_r * 1e3)
    load = CAR.static_load(stiff.hub_mass, stiff.ring_mass)
    ss = loaded_wheel(stiff, load, 0.0).ss
    k_t = 1.0 / control.dcgain(ss)[list(ss.output_labels).index("hub_z"), list(ss.input_labels).index("F_hub")]
    w_wheel = np.min(np.abs(np.linalg.eigvals(ss.A)))
    m_u = k_t / w_wheel**2
    assert 0.5 * (stiff.hub_mass + stiff.ring_mass) < m_u < stiff.hub_mass + stiff.ring_mass
    k, c, m = CAR.spring_k, CAR.damper_c, CAR.body_mass
    M = np.diag([m, m_u])
    K = np.array([[k, -k], [-k, k + k_t]])
    C = np.array([[c, -c], [-c, c]])
    A2 = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    ev = eig(A2, right=False)
    ev = np.sort_complex(ev[ev.imag > 0])
    f2 = np.sort(np.abs(ev)) / (2 * np.pi)
    f_qc, zeta_qc = modes_hz(CAR, ss)
    assert f_qc[0] == pytest.approx(f2[0], rel=0.01)  # body
    assert f_qc[1] == pytest.approx(f2[1], rel=0.01)  # wheel hop
    zeta2 = -ev.real / np.abs(ev)
    assert zeta_qc[0] == pytest.approx(zeta2[np.argmin(np.abs(ev))], rel=0.01)
    # and the body's response to the road, where a wrong coupling sign or gain would show
    A, B, Cm, D = quarter_car_state_space(CAR, ss)
    for f in (0.5, 1.2, 3.0, 10.0, 20.0):
        w = 2 * np.pi * f
        u = np.array([1.0, 1j * w, -w * w])
        h_qc = (Cm @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B @ u) + D @ u)[2]
        X = np.linalg.solve(-w * w * M + 1j * w * C + K, np.array([0.0, k_t]))
        h_2 = -w * w * X[0]
        assert abs(h_qc - h_2) < 0.01 * abs(h_2), f


def test_rejected_step_is_a_clear_input_error() -> None:
    p, load, _, _ = _setup()
    # a 5 cm step-like cleat at 60 km/h throws the bilateral wheel off the road
    road = iso8608_road("E", length_m=40.0, seed=1)
    with pytest.raises(MewInputError, match=r"wheel.*contact force would go negative.*t = "):
        cosimulate(CAR, StateSpaceWheel(p, load, 60.0), road, 60.0, 2.0, 1e-3)


def test_bad_arguments() -> None:
    p, load, _, road = _setup()
    w = StateSpaceWheel(p, load, SPEED)
    with pytest.raises(MewInputError, match="speed_kmh"):
        cosimulate(CAR, w, road, -5.0, 1.0, 1e-3)
    with pytest.raises(MewInputError, match="step"):
        cosimulate(CAR, w, road, SPEED, 1.0, 0.0)
    with pytest.raises(MewInputError, match="whole number of steps"):
        cosimulate(CAR, w, road, SPEED, 1.0, 3e-4)
    with pytest.raises(MewInputError, match="leave the road"):
        cosimulate(CAR, w, road, SPEED, 60.0, 1e-3)
    with pytest.raises(MewInputError, match="load_n"):
        cosimulate(QuarterCar(body_mass=300.0), w, road, SPEED, 1.0, 1e-3)
    with pytest.raises(MewInputError, match="body_mass"):
        QuarterCar(body_mass=-1.0)
    with pytest.raises(MewInputError, match="linear"):
        from vehicle.quarter_car import BumpStops

        simulate_monolithic(QuarterCar(bump_stops=BumpStops()), p, road, SPEED, 1.0)
