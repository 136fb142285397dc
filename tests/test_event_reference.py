"""vehicle.monolithic.simulate_events_reference: the quarter car and wheel on the continuous road with
exact contact events (solve_ivp), the reference that shares no stepping code with the co-simulation.

Checks: the ZOH monolithic solution (one expm per step, the FMU's road chain) converges to it as the
step shrinks; with a road drop the wheel flies, and the wheel FMU co-simulated at 0.25 ms leaves and
meets the road at the reference's instants.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmu_src.build import build_wheel_fmu
from mew.params import paper_wheel
from mew.wheel import loaded_wheel
from vehicle.master import cosimulate
from vehicle.monolithic import simulate_events_reference, simulate_monolithic
from vehicle.quarter_car import QuarterCar
from vehicle.roads import RoadProfile, bump
from vehicle.slaves import FmuWheel

CAR = QuarterCar()
P = paper_wheel(12)
LOAD = CAR.static_load(P.hub_mass, P.ring_mass)
K_T, C_T, V = 1.0e7, 2.0e3, 30.0


@pytest.fixture(scope="module")
def wheel():
    return loaded_wheel(P, LOAD, V, tread_stiffness=K_T, tread_damping=C_T)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2) / np.mean((b - b.mean()) ** 2)))


def test_zoh_monolithic_converges_to_the_reference(wheel) -> None:
    """A 2 mm bump, bilateral tread: the exact-ZOH monolithic model with the road chain approaches the
    continuous-road reference at second order (measured 3.4e-4, 9.7e-6 of the contact force's swing
    at 1 and 0.25 ms over 0.3 s): both bounds fail if the reference's road, strut or tread rows are off
    by more than a part in 1e4."""
    road = bump(height_m=0.002, length_m=0.3, start_m=0.2, run_out_m=3.0)
    ref = simulate_events_reference(CAR, P, road, V, 0.12, 1e-3, contact="bilateral", tread_stiffness=K_T,
                                    tread_damping=C_T, built=wheel)
    errs = []
    for dt in (1e-3, 2.5e-4):
        mono = simulate_monolithic(CAR, P, road, V, 0.12, dt, wheel_ss=wheel.ss)
        k = round(1e-3 / dt)
        errs.append((_rel(mono.body_a[::k], ref.body_a), _rel(mono.contact_force[::k], ref.contact_force)))
    assert errs[0][1] < 3e-3 and errs[1][1] < 1e-4
    assert errs[0][1] / errs[1][1] > 8.0  # better than first order (ratio 4) in the step
    assert errs[1][0] < 1e-4


def test_unilateral_fmu_events_at_the_reference_instants(wheel, tmp_path) -> None:
    """The road drops 4 mm (smoothstep over 5 cm): the wheel flies and lands. The FMU co-simulation at
    0.25 ms switches at the same 0.25 ms samples as the reference (+-1 sample: the co-simulation's
    coupling lag), and its contact force stays within 3 % of the reference's swing (RMS)."""
    x = np.arange(0.0, 5.0, 0.005)
    s = np.clip((x - 0.3) / 0.05, 0.0, 1.0)
    road = RoadProfile(x, -0.004 * (3 * s**2 - 2 * s**3))
    dt, T = 2.5e-4, 0.08
    ref = simulate_events_reference(CAR, P, road, V, T, dt, contact="unilateral", tread_stiffness=K_T,
                                    tread_damping=C_T, built=wheel)
    assert len(ref.info["events"]) >= 2
    fmu = build_wheel_fmu(tmp_path / "MEWWheel.fmu")
    with FmuWheel(fmu, 12, LOAD, V, hub_mass=P.hub_mass, unilateral=True, tread_stiffness=K_T,
                  tread_damping=C_T) as w:
        cs = cosimulate(CAR, w, road, V, T, dt)
    sw_ref = np.flatnonzero(np.diff(ref.contact_lost.astype(int)))
    sw_cs = np.flatnonzero(np.diff(cs.contact_lost.astype(int)))
    assert len(sw_cs) == len(sw_ref) >= 2
    assert np.all(np.abs(sw_cs - sw_ref) <= 1), (sw_cs, sw_ref)
    assert _rel(cs.contact_force, ref.contact_force) < 0.03


def test_events_between_output_samples(wheel) -> None:
    """Output samples 25 ms apart, coarser than the flight after a 4 mm drop: take-off and touch-down
    fall between two samples (solve_ivp then reaches no output time before the event; that crashed
    the reference). The samples equal those of the 0.25 ms run at the same instants to 1e-6 of the
    contact force's swing (same solver steps and events, only the dense-output evaluation differs)."""
    x = np.arange(0.0, 5.0, 0.005)
    s = np.clip((x - 0.3) / 0.05, 0.0, 1.0)
    road = RoadProfile(x, -0.004 * (3 * s**2 - 2 * s**3))
    kw = {"contact": "unilateral", "tread_stiffness": K_T, "tread_damping": C_T, "built": wheel}
    coarse = simulate_events_reference(CAR, P, road, V, 0.1, 0.025, **kw)
    fine = simulate_events_reference(CAR, P, road, V, 0.1, 2.5e-4, **kw)
    ev = [t for t, _ in coarse.info["events"]]
    assert any(np.floor(a / 0.025) == np.floor(b / 0.025) for a, b in zip(ev, ev[1:]))  # two in one interval
    swing = np.ptp(fine.contact_force)
    assert np.max(np.abs(coarse.contact_force - fine.contact_force[::100])) < 1e-6 * swing
    assert np.max(np.abs(coarse.hub_z - fine.hub_z[::100])) < 1e-6 * np.ptp(fine.hub_z)
