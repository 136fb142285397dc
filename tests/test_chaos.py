"""Chaos of the unilateral (bouncing) wheel and reproducibility of the calm one (issue 10, point 1).

The divergence-rate estimator (vehicle.chaos) is checked on a closed form; then the native wheel FMU
co-simulation: a calm unilateral cell is reproduced to the perturbation's size under a 1e-9 relative
road perturbation and converges with the step at first order; a chaotic cell (the wheel flies half
the time) separates exponentially at a rate independent of the step.
"""

from __future__ import annotations

import numpy as np
import pytest

from mew.errors import MewInputError
from mew.params import paper_wheel
from vehicle.chaos import divergence_rate, envelope, perturbed_road, separation
from vehicle.master import cosimulate
from vehicle.presets import load_preset
from vehicle.study import STUDY_ROAD, RideCase, case_metrics, case_road


def test_divergence_rate_recovers_a_closed_form_exponent() -> None:
    """d = 1e-9 exp(3 t) |sin(2 pi 25 t)| (a separation oscillating with a 25 Hz motion), saturating at
    1: the fitted rate is 3 /s within 2 % (the window maxima sit within 1 ms of the sine's crests,
    a bias below 0.01 % on ln d per window), and the fit stops where d reaches 1e-2."""
    t = np.arange(0.0, 10.0, 1e-3)
    d = np.minimum(1e-9 * np.exp(3.0 * t), 1.0) * np.abs(np.sin(2 * np.pi * 25 * t))
    dv = divergence_rate(t, d)
    assert dv.saturated and abs(dv.rate - 3.0) < 0.06
    assert abs(dv.t1 - np.log(1e7) / 3.0) < 0.15  # 1e-9 -> 1e-2 in ln(1e7)/3 = 5.4 s
    calm = divergence_rate(t, 1e-9 * np.abs(np.sin(2 * np.pi * 25 * t)))
    assert not calm.saturated and abs(calm.rate) < 1e-3
    tm, env = envelope(t, d, 0.1)
    assert tm.size == 100 and np.all(env <= 1.0)


def test_separation_and_perturbation_refuse_bad_input() -> None:
    from vehicle.master import RideResult

    def result(n: int) -> RideResult:
        t = np.arange(n) * 1e-3
        z = np.sin(t)
        return RideResult(t=t, body_z=z, body_v=z, body_a=z, hub_z=z, hub_v=z, hub_a=z, contact_force=z,
                          contact_lost=z < 0, travel=z, f_susp=z, road_z=z, w=np.zeros((n, 4)), load_n=1.0,
                          dt=1e-3, info={})

    with pytest.raises(MewInputError, match="time grid"):
        separation(result(10), result(11))
    road = case_road(RideCase(hinges=12, speed_kmh=40.0, road_class="B", seed=1, duration_s=2.0))
    with pytest.raises(MewInputError, match="rel"):
        perturbed_road(road, float("nan"), 1)
    p = perturbed_road(road, 1e-9, 1)
    rel = np.abs(p.z - road.z)[road.z != 0] / np.abs(road.z[road.z != 0])
    assert 0 < rel.max() < 1e-8 and np.array_equal(p.x, road.x)


def _case(preset: str, road_class: str, speed: float, hinges: int, duration: float) -> RideCase:
    pr = load_preset(preset)
    return RideCase(hinges=hinges, speed_kmh=speed, road_class=road_class, seed=1, duration_s=duration,
                    discard_s=1.0, car=pr.car, contact="unilateral", tread_stiffness=pr.tread_stiffness,
                    tread_damping=pr.tread_damping, preset=pr.name, **STUDY_ROAD)


@pytest.fixture(scope="module")
def native_run(tmp_path_factory: pytest.TempPathFactory):
    """Run a case through the native wheel FMU (built once per parameter set into a private folder)."""
    from vehicle.slaves import NativeWheel

    build = tmp_path_factory.mktemp("native")

    def run(case: RideCase, dt: float, road=None):
        p = paper_wheel(case.hinges)
        load = case.car.static_load(p.hub_mass, p.ring_mass)
        with NativeWheel.for_parameters(case.hinges, load, case.speed_kmh, build_dir=build, hub_mass=p.hub_mass,
                                        n_modes=case.n_modes, unilateral=True, tread_stiffness=case.tread_stiffness,
                                        tread_damping=case.tread_damping) as w:
            r = cosimulate(case.car, w, case_road(case) if road is None else road, case.speed_kmh,
                           case.duration_s, dt)
        return r, case_metrics(case, r)

    return run


#: a calm unilateral cell (benchmarks/ride.py section 5: divergence rate ~0.1 /s, the wheel flies
#: about 7 % of the time, a few dozen flights in the record)
CALM = ("passenger_car", "B", 20.0, 6)
#: a chaotic one: the wheel flies about 60 % of the time, divergence rate ~8 /s
CHAOTIC = ("passenger_car", "C", 40.0, 18)


def test_calm_unilateral_cell_is_reproduced_under_1e9_perturbation_and_converges_with_the_step(native_run) -> None:
    """Calm cell, 4 s with flights: three runs on roads perturbed by 1e-9 relative stay within 1e-7 of
    the motion (the perturbation's own size times the little growth a calm cell allows: e^(0.3 x 4)
    ~ 3, with 30x room for the response's gain to a white perturbation; measured 1e-7 over 8 s) and
    their Wk RMS and DLC within 1e-7 relative (measured 8e-9).

    Step: the coupling (strut force extrapolated linearly over a step, vehicle.master) and the road (its
    cubic piece over the step) are second order, y(h) = y + C h^2 + O(h^3), so ||y(1 ms) - y(0.25 ms)|| =
    (15/16) / (3/4) = 1.25 ||y(1 ms) - y(0.5 ms)|| to leading order; body acceleration, hub height and
    contact force traces must show it: 1.15-1.42 (measured 1.25, 1.25, 1.34; the former first-order
    coupling gave 1.52-1.53, the first-order value 1.5 is outside the band; an error that did not shrink
    with the step, e.g. an event tied to the communication points, gives ~1). This test asserted the
    first-order 1.35-1.65 before the coupling became second order. The Wk RMS and DLC change from 1 ms to 0.25 ms is
    below 1 % (issue 10; measured 0.12 and 0.30 %)."""
    case = _case(*CALM, 4.0)
    road = case_road(case)
    base, m1 = native_run(case, 1e-3, road)
    assert m1["contact_loss_events"] >= 10  # it does fly
    for j in range(3):
        r, m = native_run(case, 1e-3, perturbed_road(road, 1e-9, 100 + j))
        assert separation(base, r, discard_s=1.0).max() < 1e-7
        for key in ("awk_rms", "dlc"):
            assert abs(m[key] - m1[key]) < 1e-7 * m1[key]
    r2, _ = native_run(case, 5e-4, road)
    r4, m4 = native_run(case, 2.5e-4, road)
    i0 = 1000  # after the 1 s left out
    for name in ("body_a", "hub_z", "contact_force"):
        y1, y2, y4 = getattr(base, name)[i0:], getattr(r2, name)[::2][i0:], getattr(r4, name)[::4][i0:]
        ratio = np.linalg.norm(y1 - y4) / np.linalg.norm(y1 - y2)
        assert 1.15 < ratio < 1.42, (name, ratio)
    for key in ("awk_rms", "dlc"):
        assert abs(m1[key] - m4[key]) < 0.01 * m4[key], key


def test_chaotic_cell_diverges_exponentially_at_any_step(native_run) -> None:
    """Chaotic cell, 6 s: two runs whose roads differ by 1e-9 relative separate exponentially until they
    are 1e-2 of the motion apart (saturated) at a rate > 1 /s, at 1 ms and at 0.25 ms alike (measured
    4.3 and 4.3 /s over road seeds 1-3 with the second-order coupling and the cubic road piece, ~8 and ~3 /s
    before; benchmarks/ride.py section 5; the exact event reference, sharing no code, gives
    3.7 /s on this road: it is the system's, not the step's). A calm cell in the same fit gives
    ~0.1 /s and no saturation (previous test: < 1e-7 apart)."""
    case = _case(*CHAOTIC, 6.0)
    road = case_road(case)
    for dt in (1e-3, 2.5e-4):
        a, _ = native_run(case, dt, road)
        b, m = native_run(case, dt, perturbed_road(road, 1e-9, 101))
        assert m["contact_loss_share"] > 0.3
        dv = divergence_rate(a.t, separation(a, b, discard_s=1.0), t_start=1.0)
        assert dv.saturated and dv.rate > 1.0 and dv.d1 > 1e3 * dv.d0, (dt, dv)
