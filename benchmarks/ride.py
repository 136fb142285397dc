"""Quarter-car ride benchmark: co-simulation accuracy and cost.

Prints

1. co-simulation vs monolithic error (RMS of body acceleration, relative) against the communication
   step, with the observed convergence order (first-order explicit coupling: ~1);
2. wall time of 10 s simulated at 1 ms for one quarter car through the wheel FMU (or, while the FMU
   builder is missing, the pure-Python state-space stand-in), the same through the monolithic
   reference, their ratio and the real-time factor (simulated / wall time);
3. sweep throughput (cases per minute) on 1 and 2 local processes;
4. the per-step cost of the empty pythonfmu FMU (``fmu_src/MEWEmpty.py``) driven by the same master
   loop (the same number of values per call), and the ratio of the wheel co-simulation's per-step
   cost to that floor.

Timings are the fastest of ``--repeat`` runs (the machine is shared). Run:
``.venv/bin/python benchmarks/ride.py [--fmu PATH] [--repeat R] [--quick]``.
"""

from __future__ import annotations

import argparse
import ctypes
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import fmu_src.build as fmu_build  # noqa: E402
from mew.params import paper_wheel  # noqa: E402
from mew.wheel import loaded_wheel  # noqa: E402
from vehicle.master import cosimulate  # noqa: E402
from vehicle.monolithic import simulate_monolithic  # noqa: E402
from vehicle.quarter_car import QuarterCar  # noqa: E402
from vehicle.slaves import OUTPUTS, FmuWheel, StateSpaceWheel, extracted_fmu  # noqa: E402
from vehicle.study import (  # noqa: E402
    STATESPACE,
    TREAD_DAMPING,
    TREAD_STIFFNESS,
    RideCase,
    case_road,
    make_cases,
    run_sweep,
)

CAR = QuarterCar()


class EmptyFmuWheel:
    """The empty FMU behind the master's wheel interface, moving as many values per step as the wheel:
    4 inputs (the one input's reference repeated), 8 Real outputs and 1 Boolean (the one output)."""

    def __init__(self, fmu_path: Path, load_n: float, hub_mass: float, ring_mass: float) -> None:
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu_path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.load_n, self.hub_mass, self.ring_mass = load_n, hub_mass, ring_mass
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extracted_fmu(fmu_path),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="empty")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        self._fmu, self._c = fmu, fmu.component
        self._in_vr = (ctypes.c_uint * 4)(*[vr["u"]] * 4)
        self._in = (ctypes.c_double * 4)()
        self._out_vr = (ctypes.c_uint * 8)(*[vr["y"]] * 8)
        self._out = (ctypes.c_double * 8)()
        self._b_vr = (ctypes.c_uint * 1)(vr["y"])
        self._b = (ctypes.c_double * 1)()

    def set_inputs(self, f: float, z: float, zd: float, zdd: float) -> None:
        v = self._in
        v[0], v[1], v[2], v[3] = 0.0, z, zd, zdd
        self._fmu.fmi2SetReal(self._c, self._in_vr, 4, v)

    def do_step(self, t: float, dt: float) -> None:
        self._fmu.fmi2DoStep(self._c, t, dt, 1)

    def outputs(self) -> np.ndarray:
        self._fmu.fmi2GetReal(self._c, self._out_vr, 8, self._out)
        self._fmu.fmi2GetReal(self._c, self._b_vr, 1, self._b)  # stands for the Boolean read
        y = np.zeros(len(OUTPUTS))
        y[3] = self.load_n
        return y

    def close(self) -> None:
        self._fmu.terminate()
        self._fmu.freeInstance()


def best(fn, repeat: int) -> float:
    """Fastest wall time [s] of ``repeat`` calls of ``fn``."""
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return min(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmu", type=Path, default=None, help="wheel FMU (default: build one if possible)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="shorter runs (2 s) for a smoke test")
    a = ap.parse_args(argv)
    duration = 2.0 if a.quick else 10.0
    tmp = Path(tempfile.mkdtemp(prefix="mew_bench_ride_"))

    fmu = a.fmu
    if fmu is None and hasattr(fmu_build, "build_wheel_fmu"):
        fmu = Path(fmu_build.build_wheel_fmu(tmp / "MEWWheel.fmu"))
    wheel_kind = f"wheel FMU {fmu.name}" if fmu else "state-space stand-in (no wheel FMU builder yet)"

    hinges = 12
    p = paper_wheel(hinges)
    load = CAR.static_load(p.hub_mass, p.ring_mass)

    # 1. accuracy vs step: class B at 30 km/h (the bilateral linear reference keeps contact there)
    print("1. co-simulation vs monolithic, RMS error of body acceleration (class B, 30 km/h, 12 hinges, "
          f"{duration:g} s, state-space wheel)")
    case = RideCase(hinges=hinges, speed_kmh=30.0, road_class="B", seed=1, duration_s=duration, unilateral=False,
                    tread_stiffness=0.0)
    road = case_road(case)
    ss = loaded_wheel(p, load, 30.0).ss
    print(f"   {'step [ms]':>10} {'err body_a [%]':>15} {'err travel [%]':>15} {'order':>6}")
    prev = None
    for dt in (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4):
        cs = cosimulate(CAR, StateSpaceWheel(p, load, 30.0), road, 30.0, duration, dt)
        mo = simulate_monolithic(CAR, p, road, 30.0, duration, dt, wheel_ss=ss)
        e = np.sqrt(np.mean((cs.body_a - mo.body_a) ** 2) / np.mean(mo.body_a**2))
        et = np.sqrt(np.mean((cs.travel - mo.travel) ** 2) / np.mean(mo.travel**2))
        order = f"{np.log(prev / e) / np.log(2):6.2f}" if prev else "      "
        print(f"   {dt * 1e3:>10.2f} {100 * e:>15.3f} {100 * et:>15.3f} {order}")
        prev = e

    # 2. one quarter car, 10 s at 1 ms: the study's case (class C, 60 km/h, unilateral FMU); the
    # bilateral stand-in loses contact there, so without the FMU: class B, 30 km/h
    dt = 1e-3
    rc, v = ("C", 60.0) if fmu is not None else ("B", 30.0)
    case = RideCase(hinges=hinges, speed_kmh=v, road_class=rc, seed=1, duration_s=duration,
                    unilateral=fmu is not None)
    road = case_road(case)
    n_steps = round(duration / dt)

    def run_cosim() -> None:
        if fmu is not None:
            w = FmuWheel(fmu, hinges, load, v, hub_mass=p.hub_mass, unilateral=True,
                         tread_stiffness=TREAD_STIFFNESS, tread_damping=TREAD_DAMPING)
        else:
            w = StateSpaceWheel(p, load, v)
        try:
            cosimulate(CAR, w, road, v, duration, dt)
        finally:
            w.close()

    def run_loop_only(w) -> float:
        t0 = time.perf_counter()
        cosimulate(CAR, w, road, v, duration, dt)
        return time.perf_counter() - t0

    ss_v = loaded_wheel(p, load, v).ss
    # the linear bilateral reference runs through contact loss regardless (cost is what is measured)
    t_co = best(run_cosim, a.repeat)
    t_mono = best(lambda: simulate_monolithic(CAR, p, road, v, duration, dt, wheel_ss=ss_v), a.repeat)
    t_mono_full = best(lambda: simulate_monolithic(CAR, p, road, v, duration, dt), 1)
    print(f"\n2. one quarter car, {duration:g} s at 1 ms (class {rc}, {v:g} km/h), {wheel_kind}")
    print(f"   co-simulation (incl. FMU load + init)  {t_co:8.3f} s   real-time factor {duration / t_co:7.1f}")
    print(f"   monolithic reference (given wheel ss)  {t_mono:8.3f} s   (incl. building the wheel model: "
          f"{t_mono_full:.3f} s)")
    print(f"   ratio co-sim / monolithic              {t_co / t_mono:8.1f}")

    # 3. sweep throughput on 1 and 2 processes: 4 hinge counts x 2 seeds
    cases = make_cases([6, 9, 12, 18], [v], [rc], [1, 2], duration_s=duration, unilateral=fmu is not None)
    src = fmu if fmu is not None else STATESPACE
    print(f"\n3. sweep throughput ({len(cases)} cases of {duration:g} s, {wheel_kind})")
    for workers in (1, 2):
        t = best(lambda w=workers: run_sweep(cases, src, workers=w, progress=False), 1)
        print(f"   {workers} process(es): {t:7.2f} s  = {60 * len(cases) / t:6.1f} cases/min")

    # 4. per-step floor: the empty pythonfmu FMU under the same master loop
    empty = fmu_build.build_fmu(tmp, fmu_build.EMPTY_SCRIPT)
    t_empty = []
    for _ in range(a.repeat):
        w = EmptyFmuWheel(Path(empty), load, p.hub_mass, p.ring_mass)
        t_empty.append(run_loop_only(w))
        w.close()
    t_wheel = []
    for _ in range(a.repeat):
        if fmu is not None:
            w = FmuWheel(fmu, hinges, load, v, hub_mass=p.hub_mass, unilateral=True,
                         tread_stiffness=TREAD_STIFFNESS, tread_damping=TREAD_DAMPING)
        else:
            w = StateSpaceWheel(p, load, v)
        t_wheel.append(run_loop_only(w))
        w.close()
    us_empty = 1e6 * min(t_empty) / n_steps
    us_wheel = 1e6 * min(t_wheel) / n_steps
    print(f"\n4. per-step cost under the same master loop ({n_steps} steps, loop only, no load/init)")
    print(f"   empty pythonfmu FMU (floor)            {us_empty:8.1f} us/step")
    print(f"   {wheel_kind:<38} {us_wheel:8.1f} us/step")
    print(f"   ratio wheel / floor                    {us_wheel / us_empty:8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
