"""Quarter-car ride benchmark: co-simulation accuracy and cost.

Prints

1. co-simulation vs monolithic error (RMS of body acceleration, travel and contact force, relative)
   against the communication step, with the observed convergence order, for the held force (first
   order: ~1) and the linearly extrapolated force (the default, second order: ~2);
2. wall time of 10 s simulated at 1 ms for one quarter car through the wheel FMU (or, while the FMU
   builder is missing, the pure-Python state-space stand-in), the same through the monolithic
   reference, their ratio and the real-time factor (simulated / wall time);
3. sweep throughput (cases per minute) on 1 and 2 local processes;
4. the per-step cost of the empty pythonfmu FMU (``fmu_src/MEWEmpty.py``) driven by the same master
   loop (the same number of values per call), and the ratio of the wheel co-simulation's per-step
   cost to that floor;
5. exact contact events and chaos (issue 10, points 1 and 7; :mod:`vehicle.chaos`): per unilateral cell of
   the study (passenger car and special vehicle, classes B and C, 20-80 km/h, the study's road), the
   divergence rate of two runs whose roads differ by 1e-9 relative (finite-time largest Lyapunov
   exponent) in the co-simulation (native wheel FMU at 1 and 0.25 ms) and in the independent event
   reference; 5b: artefact checks (tread damping and stiffness, restitution, chattering);
6. a calm (non-chaotic) unilateral cell at trajectory level: 1e-9 perturbations, 1 / 0.5 / 0.25 ms and
   the observed order; 6b: results against the BLAS thread count (subprocesses, 1 and 2 threads);
7. a chaotic cell: spread (SD) of Wk RMS, DLC and contact-loss share over 20 perturbed runs against
   the record length (1/sqrt(T)), the length T* where it is < 0.5 %, and 1 ms against 0.25 ms on
   ensemble means with 95 % CIs;
8. against the event reference (:func:`vehicle.monolithic.simulate_events_reference`: continuous road,
   solve_ivp DOP853 with steps <= 0.05 ms and take-off/touch-down events): a bilateral run with the
   wheel hop excited (trajectory error at 1 and 0.25 ms) and the chaotic cell's statistics (reference
   ensemble against co-simulation ensembles).

9. speed (issue 10, point 9): CPU time and the real-time factor of one case at 1 ms with the event
   handling, native C wheel vs pythonfmu wheel, per contact mode and hinge count (class C, 60 km/h,
   the study's road), split into road, master loop and the wheel's doStep (the profile), and the
   wall and CPU time (this process and its workers) of the default study (``mew ride`` defaults:
   hinges 6 9 12 18, classes B C, 40 km/h, 5 seeds, 10 s, on 2 workers) on each wheel.

7L. (``--long T``, full size ``--long 600 --runs 20``) the chaotic cells (car C 40 km/h and B 80 km/h,
   N18) and a calm one: 20 records of T s on 1e-9-perturbed roads per step (1 and 0.25 ms), the spread
   measured on sub-lengths of the same records (5 s .. T), and the 1 ms against 0.25 ms change of the
   ensemble means with its 95 % CI; each run is appended to ``--json`` + ``l`` as it ends
   (``--summarize`` prints the tables of the runs so far);
8c. a calm unilateral cell's trajectories and metrics against the event reference at 1 and 0.25 ms.

``--accuracy`` runs section 1 only. ``--events`` runs sections 5-8 only (``--only 7,8`` a subset; ``--full`` at full size: N6 too, 3 seeds,
6 reference cells, records to 80 s and step ensembles of 20 x T*; reduced sizes by default, each table
says so); ``--speed`` section 9 only; ``--quick`` shortens every run (the numbers printed say how long)
and skips sections 7-8.

Timings are the fastest of ``--repeat`` runs (the machine is shared). Run:
``.venv/bin/python benchmarks/ride.py [--fmu PATH] [--repeat R] [--quick]``.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import sys
import tempfile
import time
from functools import cache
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
    ap.add_argument("--events", action="store_true", help="only the exact-event sections 5-8")
    ap.add_argument("--speed", action="store_true", help="only section 9 (real-time factor, default study time)")
    ap.add_argument("--no-study", action="store_true", help="section 9 without the default study's timing")
    ap.add_argument("--accuracy", action="store_true", help="only section 1 (co-simulation error and order)")
    ap.add_argument("--only", default="5,5r,5c,6,7,7b,8", help="with --events: the event sections to run, e.g. 7,8 "
                    "(8 = 8h hop case, 8s chaotic cell statistics, 8c calm unilateral cell trajectories)")
    ap.add_argument("--lengths", type=float, nargs="+", default=None,
                    help="section 7's record lengths [s] (default 5 10 20 40; --full adds 80)")
    ap.add_argument("--workers", type=int, default=2, help="processes for section 8's reference runs")
    ap.add_argument("--long", type=float, default=None, metavar="T",
                    help="only section 7L: records of T s (full size: 600) on the chaotic and calm cells")
    ap.add_argument("--runs", type=int, default=20, help="section 7L: perturbed runs per cell and step")
    ap.add_argument("--cells", default="all", help="section 7L: 'all' or indices into LONG_CELLS, e.g. 0,2")
    ap.add_argument("--steps", type=float, nargs="+", default=[1e-3, 2.5e-4], help="section 7L: steps [s]")
    ap.add_argument("--json", type=Path, default=None,
                    help="section 7L: write the summary here (and each run, as it ends, to the same name + 'l')")
    ap.add_argument("--first-run", type=int, default=0, help="section 7L: index of the first perturbed run")
    ap.add_argument("--compare", type=Path, nargs=2, default=None, metavar=("A_JSONL", "B_JSONL"),
                    help="section 7L': means of A's 1 ms runs against B's 0.25 ms runs on their first --long seconds")
    ap.add_argument("--summarize", type=Path, nargs="+", default=None, metavar="JSONL",
                    help="section 7L: print the tables of the runs in JSONL so far (with --long T)")
    ap.add_argument("--full", action="store_true",
                    help="sections 5-8 at full size (N6 too, 3 seeds, 6 reference cells, records to 80 s, "
                         "step ensembles of 20 x T*, 10 reference seeds of 6 s)")
    a = ap.parse_args(argv)
    duration = 2.0 if a.quick else 10.0
    tmp = Path(tempfile.mkdtemp(prefix="mew_bench_ride_"))

    fmu = a.fmu
    if fmu is None and hasattr(fmu_build, "build_wheel_fmu"):
        fmu = Path(fmu_build.build_wheel_fmu(tmp / "MEWWheel.fmu"))
    wheel_kind = f"wheel FMU {fmu.name}" if fmu else "state-space stand-in (no wheel FMU builder yet)"

    if a.compare is not None:
        compare_long(a.compare[0], a.compare[1], a.long or 300.0)
        return 0
    if a.long is not None and a.summarize is not None:
        import json

        summarize_long([json.loads(x) for f in a.summarize for x in f.read_text(encoding="utf-8").splitlines()],
                       a.long, a.workers, tuple(a.steps), out_json=a.json)
        return 0
    if a.long is not None:
        cells = LONG_CELLS if a.cells == "all" else tuple(LONG_CELLS[int(i)] for i in a.cells.split(","))
        long_statistics(a.long, a.runs, a.workers, cells, tuple(a.steps), a.json, a.first_run)
        return 0
    hinges = 12
    p = paper_wheel(hinges)
    load = CAR.static_load(p.hub_mass, p.ring_mass)
    if a.speed:
        if fmu is None:
            print("no wheel FMU: the speed section needs it")
            return 1
        return speed_section(fmu, a.quick, study=not a.no_study)
    if a.events:
        if fmu is None:
            print("no wheel FMU: the event sections need it")
            return 1
        return events_sections(fmu, a.quick, a.full, a.only, a.workers, tuple(a.lengths) if a.lengths else None)

    # 1. accuracy vs step: class B at 30 km/h (the bilateral linear reference keeps contact there)
    print("1. co-simulation vs monolithic, RMS error of body acceleration (class B, 30 km/h, 12 hinges, "
          f"{duration:g} s, state-space wheel)")
    case = RideCase(hinges=hinges, speed_kmh=30.0, road_class="B", seed=1, duration_s=duration, unilateral=False,
                    tread_stiffness=0.0)
    road = case_road(case)
    ss = loaded_wheel(p, load, 30.0).ss
    print("   the monolithic reference feels the same road inside a step (its cubic piece), so only the coupling "
          "error is left; coupling 'hold' (F_susp of the step's start, first order) against 'linear' (F_susp "
          "extrapolated from its last two samples, the default: second order)")
    print(f"   {'coupling':<9}{'step [ms]':>10} {'err body_a [%]':>15} {'err travel [%]':>15} {'err contact F [%]':>18} "
          f"{'order':>6}")
    for coupling in ("hold", "linear"):
        prev = None
        for dt in (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4):
            cs = cosimulate(CAR, StateSpaceWheel(p, load, 30.0), road, 30.0, duration, dt, coupling=coupling)
            mo = simulate_monolithic(CAR, p, road, 30.0, duration, dt, wheel_ss=ss)
            e = np.sqrt(np.mean((cs.body_a - mo.body_a) ** 2) / np.mean(mo.body_a**2))
            et = np.sqrt(np.mean((cs.travel - mo.travel) ** 2) / np.mean(mo.travel**2))
            ef = np.sqrt(np.mean((cs.contact_force - mo.contact_force) ** 2) / np.mean((mo.contact_force - load) ** 2))
            order = f"{np.log(prev / e) / np.log(2):6.2f}" if prev else "      "
            print(f"   {coupling:<9}{dt * 1e3:>10.2f} {100 * e:>15.4f} {100 * et:>15.4f} {100 * ef:>18.4f} {order}")
            prev = e
    if a.accuracy:
        return 0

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
    if fmu is not None:
        rc_ev = events_sections(fmu, a.quick, a.full)
        return rc_ev or speed_section(fmu, a.quick)
    return 0


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the sweep's workers)."""
    import resource

    me, ch = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def _split_case(case: RideCase, fmu: Path | None) -> tuple[float, float, float, float, dict]:
    """One case (:func:`vehicle.study.run_case` pieces, the native build taken from the cache first):
    CPU seconds of the whole case, of the road, of the master loop, of the wheel's doStep calls inside it,
    and the metric row."""
    from vehicle.study import case_metrics, open_wheel

    cpu = time.process_time
    from vehicle.ride_roads import case_patch_length

    open_wheel(case, fmu).close()  # the native FMU built (cached) before timing: a sweep builds once per set
    case_patch_length(case.hinges, case.car, case.tread_stiffness)  # likewise the static contact patch (cached)
    c0 = cpu()
    road = case_road(case)
    c1 = cpu()
    w = open_wheel(case, fmu)
    acc = [0.0]
    inner = w.do_step

    def timed(t: float, dt: float) -> None:
        t0 = cpu()
        inner(t, dt)
        acc[0] += cpu() - t0

    w.do_step = timed
    c2 = cpu()
    r = cosimulate(case.car, w, road, case.speed_kmh, case.duration_s, case.dt)
    c3 = cpu()
    w.close()
    row = case_metrics(case, r)
    c4 = cpu()
    return c4 - c0, c1 - c0, c3 - c2, acc[0], row


def speed_section(fmu: Path, quick: bool, study: bool = True) -> int:
    """Section 9 (module docstring): per case native vs python wheel, per contact mode, and the default study."""
    from vehicle.study import STUDY_ROAD

    dur = 2.0 if quick else 10.0
    print(f"\n9. speed at 1 ms with the event handling ({dur:g} s per case, class C, 60 km/h, the study's road; "
          "CPU time of this process: the machine is shared, CPU is the load-independent figure; the native "
          "FMU's one-off build per parameter set (about 1 s) and the static contact patch are left out: a sweep "
          "reuses them for every seed)")
    print(f"   {'wheel':<7}{'contact':<11}{'hinges':>6} {'CPU [s]':>8} {'RTF CPU':>8}  {'road':>6} {'master':>7} "
          f"{'of it doStep':>12} {'us/step':>8} {'lost %':>7}")
    for contact in ("pinned", "bilateral", "unilateral"):
        for n in (6, 18):
            for wheel in ("native", "python"):
                case = RideCase(hinges=n, speed_kmh=60.0, road_class="C", seed=1, duration_s=dur, contact=contact,
                                wheel=wheel, **STUDY_ROAD)
                tot, road, loop, step, row = _split_case(case, fmu)
                print(f"   {wheel:<7}{contact:<11}{n:>6} {tot:>8.2f} {dur / tot:>8.1f}  {road:>6.2f} {loop:>7.2f} "
                      f"{step:>12.2f} {1e6 * loop / (dur / case.dt):>8.1f} {100 * row['contact_loss_share']:>7.1f}")
    print("   (road: synthesis, patch, envelope; master: vehicle.master.cosimulate; doStep: the wheel's own step "
          "inside it, the rest is the Python master: strut, body step, inputs/outputs through ctypes)")
    seeds, sdur = ([1, 2], 2.0) if quick else ([1, 2, 3, 4, 5], 10.0)
    for wheel in () if not study else ("native",) if quick else ("native", "python"):
        cases = make_cases([6, 9, 12, 18], [40.0], ["B", "C"], seeds, duration_s=sdur, wheel=wheel, **STUDY_ROAD)
        t0, c0 = time.perf_counter(), _cpu()
        run_sweep(cases, fmu, workers=2, progress=False)
        wall, cpu = time.perf_counter() - t0, _cpu() - c0
        scale = (5 * 10.0) / (len(seeds) * sdur)
        print(f"   default study, {wheel} wheel ({len(cases)} cases of {sdur:g} s, 2 workers, native builds "
              f"included): wall {wall:.0f} s, CPU {cpu:.0f} s"
              + (f"; the full one (x{scale:g} simulated time) about {scale * wall:.0f} s wall, {scale * cpu:.0f} s CPU"
                 if scale != 1 else "") + " (target: 600 s wall)")
    return 0


# --------------------------------------------------------------------------------------------------
# sections 5-8: exact contact events
# --------------------------------------------------------------------------------------------------
UNI = {"unilateral": True, "tread_stiffness": TREAD_STIFFNESS, "tread_damping": TREAD_DAMPING}


#: the co-simulation's road and coupling (vehicle.master.cosimulate) for the event sections: the defaults, or
#: with MEW_BENCH_SCHEME=former (read by spawned workers too) the former quadratic road and held force
SCHEME = ({"road_hold": "quadratic", "coupling": "hold"} if os.environ.get("MEW_BENCH_SCHEME") == "former"
          else {})


def _timed_cosim(case: RideCase, w, road, dt: float):
    """Co-simulate ``case`` on the wheel slave ``w`` (closed afterwards); (result, wall seconds)."""
    try:
        t0 = time.perf_counter()
        r = cosimulate(case.car, w, road, case.speed_kmh, case.duration_s, dt, **SCHEME)
        return r, time.perf_counter() - t0
    finally:
        w.close()


def fmu_run(fmu: Path, case: RideCase, dt: float, road=None):
    """One co-simulation of ``case`` through the FMU at step ``dt`` on ``road`` (default: the case's);
    returns (RideResult, metric row, wall seconds of the master loop, FMU load and init excluded)."""
    from vehicle.study import case_metrics

    p = paper_wheel(case.hinges)
    load = case.car.static_load(p.hub_mass, p.ring_mass)
    road = case_road(case) if road is None else road
    w = FmuWheel(fmu, case.hinges, load, case.speed_kmh, hub_mass=p.hub_mass, unilateral=case.unilateral,
                 tread_stiffness=case.tread_stiffness, tread_damping=case.tread_damping)
    r, wall = _timed_cosim(case, w, road, dt)
    from dataclasses import replace

    row = case_metrics(replace(case, dt=dt, contact=None, unilateral=None, tread_stiffness=None), r)
    return r, row, wall


def blas_child() -> None:
    """Section 7's subprocess: argv = FMU, duration, discard; prints the metrics as JSON."""
    import json

    fmu, duration, discard = Path(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
    case = RideCase(hinges=18, speed_kmh=40.0, road_class="C", seed=1, duration_s=duration, discard_s=discard)
    r = fmu_run(fmu, case, 1e-3)[1]
    print(json.dumps({k: r[k] for k in ("awk_rms", "dlc", "contact_loss_s", "contact_loss_events")}))


def _pct(a: float, b: float) -> float:
    return 100.0 * (a - b) / b


# --------------------------------------------------------------------------------------------------
# sections 5-8: exact contact events, chaos and converged statistics (issue 10, points 1 and 7)
# --------------------------------------------------------------------------------------------------
PRESETS = ("passenger_car", "special_vehicle")
METRICS = (("awk_rms", "Wk RMS"), ("dlc", "DLC"), ("contact_loss_share", "loss share"))


@cache
def _preset(name: str):
    from vehicle.presets import load_preset

    return load_preset(name)


def study_case(preset: str, road_class: str, speed_kmh: float, hinges: int, duration_s: float, *,
               seed: int = 1, contact: str = "unilateral", **tread: float) -> RideCase:
    """A unilateral cell of the study: the preset's corner and tread (``tread``: ``tread_stiffness`` /
    ``tread_damping`` overrides), the study's road (wheel band, enveloped), 1 s left out."""
    from vehicle.study import STUDY_ROAD

    pr = _preset(preset)
    return RideCase(hinges=hinges, speed_kmh=speed_kmh, road_class=road_class, seed=seed, duration_s=duration_s,
                    discard_s=1.0, car=pr.car, contact=contact,
                    tread_stiffness=tread.get("tread_stiffness", pr.tread_stiffness),
                    tread_damping=tread.get("tread_damping", pr.tread_damping), preset=pr.name, **STUDY_ROAD)


def native_run(case: RideCase, dt: float, road=None):
    """``case`` through the native wheel FMU (:class:`vehicle.slaves.NativeWheel`, built once per parameter
    set) at step ``dt`` [s] on ``road`` (default the case's): (RideResult, metric row, wall s of the loop)."""
    from dataclasses import replace

    from vehicle.slaves import NativeWheel
    from vehicle.study import case_metrics

    p = paper_wheel(case.hinges)
    load = case.car.static_load(p.hub_mass, p.ring_mass)
    road = case_road(case) if road is None else road
    w = NativeWheel.for_parameters(case.hinges, load, case.speed_kmh, hub_mass=p.hub_mass, n_modes=case.n_modes,
                                   unilateral=case.unilateral, tread_stiffness=case.tread_stiffness,
                                   tread_damping=case.tread_damping, discard_on_contact_loss=False)
    r, wall = _timed_cosim(case, w, road, dt)
    return r, case_metrics(replace(case, dt=dt), r), wall


def ref_run(case: RideCase, road, duration_s: float, dt: float = 1e-3):
    """The monolithic event reference (solve_ivp DOP853, steps <= 0.05 ms, exact events, continuous road)
    of ``case`` on ``road`` for ``duration_s`` [s], sampled every ``dt``: (RideResult, metric row)."""
    from dataclasses import replace

    from mew.wheel import loaded_wheel
    from vehicle.monolithic import simulate_events_reference
    from vehicle.study import case_metrics

    p = paper_wheel(case.hinges)
    load = case.car.static_load(p.hub_mass, p.ring_mass)
    lw = loaded_wheel(p, load, case.speed_kmh, n_modes=case.n_modes, tread_stiffness=case.tread_stiffness,
                      tread_damping=case.tread_damping)
    r = simulate_events_reference(case.car, p, road, case.speed_kmh, duration_s, dt, contact=case.contact,
                                  tread_stiffness=case.tread_stiffness, tread_damping=case.tread_damping, built=lw)
    return r, case_metrics(replace(case, dt=dt, duration_s=duration_s), r)


def _rate(a, b) -> float:
    from vehicle.chaos import divergence_rate, separation

    return divergence_rate(a.t, separation(a, b, discard_s=1.0), t_start=1.0).rate


def cell_rates(case: RideCase, dt: float, seeds) -> tuple[list[float], dict]:
    """Divergence rates [1/s] of ``case`` co-simulated at ``dt``, one pair (road, road x (1 + 1e-9 N(0,1)))
    per road seed; and the metric row of the first seed's unperturbed run."""
    from dataclasses import replace

    from vehicle.chaos import perturbed_road

    rates, row0 = [], None
    for seed in seeds:
        c = replace(case, seed=seed)
        road = case_road(c)
        base, row, _ = native_run(c, dt, road)
        row0 = row0 or row
        rates.append(_rate(base, native_run(c, dt, perturbed_road(road, 1e-9, 100 + seed))[0]))
    return rates, row0


def _mean_ci(x: np.ndarray, conf: float = 0.95) -> tuple[float, float]:
    """Mean and the half width of its ``conf`` Student-t interval."""
    from scipy import stats

    x = np.asarray(x, dtype=float)
    return float(x.mean()), float(stats.t.ppf(0.5 + conf / 2, x.size - 1) * x.std(ddof=1) / np.sqrt(x.size))


def _diff_ci(a: np.ndarray, b: np.ndarray, conf: float = 0.95) -> tuple[float, float]:
    """Relative difference of the means, 100 (mean a - mean b) / mean b [%], and the half width of its
    Welch interval [%] (the two ensembles are independent: chaos decorrelates them within seconds)."""
    from scipy import stats

    ma, mb = a.mean(), b.mean()
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    nu = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1)) if va + vb > 0 else 1e9
    return 100.0 * (ma - mb) / mb, 100.0 * float(stats.t.ppf(0.5 + conf / 2, nu) * np.sqrt(va + vb)) / mb


REF_CELLS = (("passenger_car", "C", 40.0), ("passenger_car", "B", 20.0))
REF_CELLS_FULL = REF_CELLS + (("special_vehicle", "C", 40.0), ("passenger_car", "B", 60.0),
                              ("special_vehicle", "B", 60.0), ("passenger_car", "C", 80.0))


def _sd(x) -> float:
    return float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")


def chaos_section(full: bool) -> dict:
    """Section 5: divergence rates per unilateral cell of the co-simulation at 1 and 0.25 ms; artefact checks."""
    dur = 10.0 if full else 8.0
    hinge_list = (6, 18) if full else (18,)
    seeds = (1, 2, 3) if full else (1,)
    speeds = (20.0, 40.0, 60.0, 80.0) if full else (20.0, 40.0, 80.0)
    cells = [(pr, rc, v) for pr in PRESETS for rc in ("B", "C") for v in speeds]
    print(f"\n5. divergence of nearby trajectories (road heights x (1 + 1e-9 N(0,1))): finite-time largest "
          f"Lyapunov exponent lambda [1/s], fitted on the separation envelope from 1 s until it reaches 1e-2 of "
          f"the motion; co-simulation: native wheel FMU, {dur:g} s, road seeds {seeds} (mean +- SD)"
          + ("" if full else "; reduced: N18, 20/40/80 km/h, 1 seed, 8 s (--full: N6 too, 20-80 km/h, 3 seeds, 10 s)"))
    print(f"   {'cell':<32}{'loss %':>7}{'flights/s':>10}{'lambda 1ms':>11}{'+-':>6}{'lambda .25ms':>13}{'+-':>6}")
    found = {"chaotic": [], "calm": []}
    for preset, rc, v in cells:
        for n in hinge_list:
            case = study_case(preset, rc, v, n, dur)
            r1, row = cell_rates(case, 1e-3, seeds)
            r4, _ = cell_rates(case, 2.5e-4, seeds)
            span = case.duration_s - case.discard_s
            label = f"{preset} {rc} {v:g} km/h N{n}"
            fl = row["contact_loss_events"] / span
            lam = float(np.mean(r4))
            print(f"   {label:<32}{100 * row['contact_loss_share']:>7.1f}{fl:>10.1f}{np.mean(r1):>11.2f}"
                  f"{_sd(r1):>6.2f}{lam:>13.2f}{_sd(r4):>6.2f}", flush=True)
            (found["chaotic"] if lam > 0.5 else found["calm"]).append((preset, rc, v, n, lam, row["contact_loss_share"]))
    print(f"   chaotic (lambda at 0.25 ms > 0.5 /s): {len(found['chaotic'])} of "
          f"{len(found['chaotic']) + len(found['calm'])} runs; the rest keep their perturbation's size")
    return found


def reference_rates(full: bool) -> object:
    """Section 5r: the divergence rate in the monolithic event reference (shares no code with the
    co-simulation) on the same cells and roads; returns the chaotic cell's reference run (for 5b)."""
    from vehicle.chaos import perturbed_road

    dref = 5.0
    cells = REF_CELLS_FULL if full else REF_CELLS
    print(f"\n5r. divergence rate in the event reference (solve_ivp DOP853, steps <= 0.05 ms, exact events), "
          f"{dref:g} s, road seed 1, N18, the same fit" + ("" if full else " (reduced: 2 cells; --full: 6)"))
    print(f"   {'cell':<32}{'lambda ref':>11}{'d(1 s)':>9}{'d(end of fit)':>14}{'events':>8}{'wall s':>8}")
    keep = None
    from vehicle.chaos import divergence_rate, separation

    for preset, rc, v in cells:
        case = study_case(preset, rc, v, 18, dref)
        road = case_road(case)
        t0 = time.perf_counter()
        ra, _ = ref_run(case, road, dref)
        rb, _ = ref_run(case, perturbed_road(road, 1e-9, 101), dref)
        dv = divergence_rate(ra.t, separation(ra, rb, discard_s=1.0), t_start=1.0)
        print(f"   {preset + ' ' + rc + f' {v:g} km/h N18':<32}{dv.rate:>11.2f}{dv.d0:>9.1e}{dv.d1:>14.1e}"
              f"{len(ra.info['events']):>8}{time.perf_counter() - t0:>8.0f}", flush=True)
        if (preset, rc, v) == ("passenger_car", "C", 40.0):
            keep = ra
    return keep


def artefact_checks() -> None:
    """Section 5b: is the chaos the tread model's? Tread damping and stiffness varied; contact restitution;
    event statistics of the reference (chattering, grazing)."""
    preset, rc, v, n = "passenger_car", "C", 40.0, 18
    dur = 8.0
    pr = _preset(preset)
    p = paper_wheel(n)
    m_u = p.hub_mass + p.ring_mass
    print(f"\n5b. artefact checks on {preset} {rc} {v:g} km/h N{n} (co-simulation, native FMU, 0.25 ms, {dur:g} s, "
          "road seed 1)")
    print(f"   {'tread k [N/m]':>14}{'c [N s/m]':>10}{'zeta':>7}{'e':>6}{'loss %':>8}{'lambda':>8}{'+-':>6}")
    for k_t, c_t in ((pr.tread_stiffness, pr.tread_damping), (pr.tread_stiffness, 1.2e4),
                     (pr.tread_stiffness, 3.0e4), (5.0e6, pr.tread_damping), (2.0e7, pr.tread_damping)):
        case = study_case(preset, rc, v, n, dur, tread_stiffness=k_t, tread_damping=c_t)
        rates, row = cell_rates(case, 2.5e-4, (1,))
        zeta = c_t / (2.0 * np.sqrt(k_t * m_u))
        e = np.exp(-np.pi * zeta / np.sqrt(1.0 - zeta**2)) if zeta < 1 else 0.0
        print(f"   {k_t:>14.3g}{c_t:>10.3g}{zeta:>7.3f}{e:>6.2f}{100 * row['contact_loss_share']:>8.1f}"
              f"{np.mean(rates):>8.2f}{_sd(rates):>6.2f}", flush=True)
    print(f"   zeta = c / (2 sqrt(k m_u)) of the whole unsprung mass m_u = {m_u:.0f} kg on the tread, e = exp(-pi zeta / "
          "sqrt(1 - zeta^2)) the restitution of one bounce on it (the ring's own modes add their loss)")


def chatter_stats(ref) -> None:
    """Section 5r (end): chattering / grazing, from the phases between the reference's events."""
    ev = [t for t, _ in ref.info["events"] if t >= 1.0]
    ph = np.diff(ev)
    kinds = [m for t, m in ref.info["events"] if t >= 1.0][:-1]  # mode entered at the start of each phase
    fl = ph[np.array(kinds) == 1] if ph.size else ph
    co = ph[np.array(kinds) == 0] if ph.size else ph
    print(f"   reference (seed 1) 1-{ref.t[-1]:g} s: {len(ev)} events, flights: {fl.size}, shortest {1e3 * fl.min():.2f} ms, median "
          f"{1e3 * np.median(fl):.1f} ms; contacts: shortest {1e3 * co.min():.2f} ms, median {1e3 * np.median(co):.1f} ms; "
          f"phases < 1 ms: {int(np.sum(ph < 1e-3))} of {ph.size}")


def perturbation_shape() -> None:
    """Section 5c: the separation of the first 2 s under a white (per-sample) and a uniform 1e-9 perturbation
    at 1 and 0.25 ms: the held road chain is exact for a quadratic in time, so it passes the white
    perturbation's sub-sample roughness (the spline's cubic term, ~h^3) far more strongly at 1 ms."""
    from vehicle.chaos import perturbed_road, separation
    from vehicle.roads import RoadProfile

    case = study_case("passenger_car", "C", 40.0, 18, 2.0)
    road = case_road(case)
    times = (0.2, 0.6, 1.0, 1.5, 2.0)
    print("\n5c. passenger_car C 40 km/h N18: largest separation up to t [s] (native FMU), white per-sample "
          "against uniform x (1 + 1e-9) perturbation")
    print(f"   {'step':>8}{'perturbation':>14}" + "".join(f"{t:>9g}" for t in times))
    for dt in (1e-3, 2.5e-4):
        a = native_run(case, dt, road)[0]
        for name, rd in (("white", perturbed_road(road, 1e-9, 100)),
                         ("uniform", RoadProfile(road.x, road.z * (1 + 1e-9), interpolation=road.interpolation))):
            d = separation(a, native_run(case, dt, rd)[0], discard_s=1.0)
            print(f"   {dt * 1e3:>6.2f}ms{name:>14}" + "".join(f"{d[:int(round(t / dt))].max():>9.1e}" for t in times),
                  flush=True)


#: the calm cell of tests/test_chaos.py
CALM_CELL = ("passenger_car", "B", 20.0, 6)


def calm_section(found: dict, quick: bool) -> None:
    """Section 6: non-chaotic unilateral cells at trajectory level (1e-9 perturbation, step size): the
    test's calm cell and, from section 5, the calm cell that flies the most."""
    from vehicle.chaos import divergence_rate, perturbed_road, separation

    cells = [CALM_CELL] + [c[:4] for c in sorted(found.get("calm", []), key=lambda c: -c[5])[:1]]
    dur = 4.0 if quick else 8.0
    for preset, rc, v, n in cells:
        case = study_case(preset, rc, v, n, dur)
        road = case_road(case)
        base, r1, _ = native_run(case, 1e-3, road)
        print(f"\n6. non-chaotic cell {preset} {rc} {v:g} km/h N{n} ({dur:g} s, native FMU, off the ground "
              f"{100 * r1['contact_loss_share']:.0f} %): trajectory level")
        worst, rel = 0.0, 0.0
        for j in range(3):
            pert, rp, _ = native_run(case, 1e-3, perturbed_road(road, 1e-9, 100 + j))
            d = separation(base, pert, discard_s=1.0)
            worst = max(worst, float(d.max()))
            rel = max(rel, *(abs(rp[k] / r1[k] - 1.0) for k, _ in METRICS))
        print(f"   3 runs with 1e-9 perturbations: largest separation {worst:.1e} of the motion, metrics within "
              f"{rel:.1e} relative; divergence rate {divergence_rate(base.t, d, t_start=1.0).rate:.2f} /s")
        t2, r2, _ = native_run(case, 5e-4, road)
        t4, r4, _ = native_run(case, 2.5e-4, road)
        i0 = round(case.discard_s / 1e-3)
        txt = []
        for ch in ("body_a", "hub_z", "contact_force"):
            y1, y2, y4 = getattr(base, ch)[i0:], getattr(t2, ch)[::2][i0:], getattr(t4, ch)[::4][i0:]
            txt.append(f"{ch} {100 * np.std(y1 - y4) / np.std(y4):.2f} % "
                       f"(ratio {np.linalg.norm(y1 - y4) / np.linalg.norm(y1 - y2):.2f})")
        print("   traces 1 ms against 0.25 ms, RMS difference / RMS swing: " + ", ".join(txt)
              + "; ratio ||1 - 0.25 ms|| / ||1 - 0.5 ms|| (first order: 1.5)")
        for key, name in METRICS:
            a, b, c = r1[key], r2[key], r4[key]
            ratio = abs(a - c) / abs(a - b) if a != b else float("nan")
            print(f"   {name:<11} 1 ms {a:.6g}, 0.5 ms {b:.6g}, 0.25 ms {c:.6g}: change 1 -> 0.25 ms {_pct(a, c):+.3f} %, "
                  f"(1 - 0.25) / (1 - 0.5 ms) = {ratio:.2f} (first order: 1.5)")


def ensemble(case: RideCase, dt: float, n_runs: int, road=None, seed0: int = 1000) -> dict[str, np.ndarray]:
    """Metrics of ``n_runs`` native co-simulations of ``case`` at ``dt`` on 1e-9-perturbed roads."""
    from vehicle.chaos import perturbed_road

    road = case_road(case) if road is None else road
    rows = [native_run(case, dt, perturbed_road(road, 1e-9, seed0 + j))[1] for j in range(n_runs)]
    return {k: np.array([r[k] for r in rows]) for k, _ in METRICS}


def statistics_section(full: bool, series: bool = True, step: bool = True,
                       lengths: tuple[float, ...] | None = None) -> float:
    """Section 7: the spread over 20 perturbed runs against the record length T, the length T* where it is
    < 0.5 %, and the 1 ms against 0.25 ms change of the ensemble means. Returns T* [s].

    Once the runs have decorrelated (section 5: within ~2-5 s) a statistic over a span S is a mean of
    ~S / tau independent pieces, so its SD falls as 1/sqrt(S) and the ensemble mean's standard error
    depends only on the total simulated span n S: the step comparison is made on ensembles of records
    as long as the budget allows (default 20 x 60 s per step, about 2 T*; full: 20 records of T*)."""
    preset, rc, v, n = "passenger_car", "C", 40.0, 18
    n_runs = 20
    lengths = lengths or ((5.0, 10.0, 20.0, 40.0, 80.0) if full else (5.0, 10.0, 20.0, 40.0))
    if not series:  # the step comparison alone: T* as measured by the series (reduced run, 20 x 5-40 s)
        return _step_comparison(preset, rc, v, n, full, T_STAR_MEASURED)
    print(f"\n7. chaotic cell {preset} {rc} {v:g} km/h N{n}: {n_runs} runs on 1e-9-perturbed roads, native FMU at 1 ms; "
          "spread (SD / mean, %) against the record length T (1 s left out)" + ("" if full else
                                                                            "; reduced lengths (--full: to 80 s)"))
    print(f"   {'T [s]':>7}" + "".join(f"{name + ' SD %':>15}" for _, name in METRICS) + f"{'wall s':>8}")
    sds = {k: [] for k, _ in METRICS}
    for T in lengths:
        t0 = time.perf_counter()
        e = ensemble(study_case(preset, rc, v, n, T), 1e-3, n_runs)
        for k, _ in METRICS:
            sds[k].append(100 * e[k].std(ddof=1) / e[k].mean())
        print(f"   {T:>7g}" + "".join(f"{sds[k][-1]:>15.3f}" for k, _ in METRICS) + f"{time.perf_counter() - t0:>8.1f}",
              flush=True)
    span = np.array(lengths) - 1.0
    need = 0.0
    for k, name in METRICS:
        slope = np.polyfit(np.log(span), np.log(sds[k]), 1)[0] if span.size > 1 else float("nan")
        # the 1/sqrt(S) law fitted through all lengths: SD = c / sqrt(S), c = mean of SD sqrt(S)
        c = float(np.mean(np.array(sds[k]) * np.sqrt(span)))
        t_half = (c / 0.5) ** 2 + 1.0
        need = max(need, t_half)
        print(f"   {name:<11} SD ~ T^{slope:.2f} (1/sqrt(T): -0.5); SD = {c:.1f} % / sqrt(T - 1 s) is < 0.5 % "
              f"from T = {t_half:.0f} s")
    T_star = float(np.ceil(need / 10.0) * 10.0)
    print(f"   record length for an SD < 0.5 % of all three: T* = {T_star:g} s")
    return _step_comparison(preset, rc, v, n, full, T_star) if step else T_star


#: T* printed by section 7's reduced series (20 runs of 5, 10, 20, 40 s; shared machine, 14 Dec 2026)
T_STAR_MEASURED = 550.0


def _step_comparison(preset: str, rc: str, v: float, n: int, full: bool, T_star: float) -> float:
    """Section 7b: ensemble means at 1 ms against 0.25 ms (see :func:`statistics_section`)."""
    n_runs, T = (20, T_star) if full else (10, 40.0)
    case = study_case(preset, rc, v, n, T)
    t0 = time.perf_counter()
    e1 = ensemble(case, 1e-3, n_runs)
    e4 = ensemble(case, 2.5e-4, n_runs, seed0=5000)
    print(f"\n7b. 1 ms against 0.25 ms: {n_runs} records of {T:g} s per step ({n_runs * (T - 1):g} s analysed, "
          f"{(n_runs * (T - 1)) / (T_star - 1):.1f} T*; {time.perf_counter() - t0:.0f} s wall), ensemble means with "
          f"95 % CI" + ("" if full else " (reduced; --full: 20 records of T*)"), flush=True)
    print(f"   {'metric':<11}{'1 ms':>18}{'0.25 ms':>18}{'change %':>10}{'95 % CI':>9}{'SD % at T*':>11}")
    for k, name in METRICS:
        m1, h1 = _mean_ci(e1[k])
        m4, h4 = _mean_ci(e4[k])
        d, hd = _diff_ci(e1[k], e4[k])
        sd_star = 100 * e1[k].std(ddof=1) / m1 * np.sqrt((T - 1.0) / (T_star - 1.0))
        print(f"   {name:<11}{m1:>11.5f} +-{h1:<5.4f}{m4:>11.5f} +-{h4:<5.4f}{d:>+10.3f}{hd:>9.3f}{sd_star:>11.3f}")
    print("   target: |change| < 1 %, its CI narrower than 1 % (the step told apart from the scatter); the last "
          "column is this ensemble's SD scaled to T* by 1/sqrt(T)")
    return T_star


def reference_section(full: bool, workers: int = 2, hop_case: bool = True, stats: bool = True) -> None:
    """Section 8: the co-simulation against the event reference: a bilateral run with the hop excited
    (trajectories) and the chaotic unilateral cell (ensemble statistics)."""

    print("\n8. co-simulation (native FMU) against the event reference (continuous road, solve_ivp DOP853, steps "
          "<= 0.05 ms, exact events)")
    dref = 2.0
    if hop_case:
        hop_section(dref)
    if stats:
        seed_statistics(full, workers)


def hop_section(dref: float) -> None:
    """Section 8, first part: the bilateral wheel with its hop excited, trajectories against the reference."""
    from mew.wheel import loaded_wheel
    from vehicle.monolithic import modes_hz
    from vehicle.roads import RoadProfile

    p12 = paper_wheel(12)
    pr = _preset("passenger_car")
    lw12 = loaded_wheel(p12, pr.car.static_load(p12.hub_mass, p12.ring_mass), 60.0,
                        tread_stiffness=pr.tread_stiffness, tread_damping=pr.tread_damping)
    f_hop = float(modes_hz(pr.car, lw12.ss)[0][1])  # the body mode first, then the wheel hop
    x = np.arange(0.0, 60.0 / 3.6 * dref + 2.0, 0.01)
    hop_road = RoadProfile(x, 5e-5 * np.clip(x / 3.0, 0.0, 1.0) * np.sin(2 * np.pi * f_hop * x / (60.0 / 3.6)),
                           label=f"0.05 mm sine at the {f_hop:.1f} Hz hop")
    hop = study_case("passenger_car", "A", 60.0, 12, dref, contact="bilateral")
    ref, _ = ref_run(hop, hop_road, dref, dt=2.5e-4)
    print(f"   bilateral, 0.05 mm sine at the {f_hop:.1f} Hz hop, 60 km/h, N12, {dref:g} s (0.5 s left out):")
    for dt in (1e-3, 2.5e-4):
        r = native_run(hop, dt, hop_road)[0]
        k, j0 = round(dt / 2.5e-4), round(0.5 / dt)
        ra, rf = ref.body_a[::k][j0:], ref.contact_force[::k][j0:]
        ea = 100 * np.sqrt(np.mean((r.body_a[j0:] - ra) ** 2) / np.mean(ra**2))
        ef = 100 * np.sqrt(np.mean((r.contact_force[j0:] - rf) ** 2) / np.mean((rf - ref.load_n) ** 2))
        print(f"     step {dt * 1e3:.2f} ms: RMS error body_a {ea:.3f} %, contact force {ef:.3f} % (of its RMS swing)")


def calm_reference_section(dur: float = 4.0) -> None:
    """Section 8c: a calm unilateral cell (no chaos, so trajectories can be compared) against the event
    reference: RMS trajectory errors and the metrics' differences at 1 and 0.25 ms."""
    preset, rc, v, n = CALM_CELL
    case = study_case(preset, rc, v, n, dur)
    road = case_road(case)
    c0 = time.process_time()
    ref, mref = ref_run(case, road, dur, dt=2.5e-4)
    cref = time.process_time() - c0
    print(f"   unilateral calm cell {preset} {rc} {v:g} km/h N{n}, {dur:g} s (1 s left out), off the ground "
          f"{100 * mref['contact_loss_share']:.1f} % in the reference ({cref:.0f} s CPU): trajectory RMS error / RMS "
          "swing, and metric differences, co-simulation - reference")
    for dt in (1e-3, 2.5e-4):
        r, m, _ = native_run(case, dt, road)
        k, j0 = round(dt / 2.5e-4), round(1.0 / dt)
        txt = []
        for ch in ("body_a", "hub_z", "contact_force"):
            y, yr = getattr(r, ch)[j0:], getattr(ref, ch)[::k][j0:]
            txt.append(f"{ch} {100 * np.std(y - yr) / np.std(yr):.3f} %")
        txt += [f"{name} {_pct(m[key], mref[key]):+.3f} %" for key, name in METRICS]
        print(f"     step {dt * 1e3:.2f} ms: " + ", ".join(txt))


def seed_statistics(full: bool, workers: int) -> None:
    """Section 8, second part: the chaotic cell's statistics, reference against co-simulation per road seed."""
    # the chaotic cell: statistics per road seed, reference and co-simulation on the same road (paired);
    # not a 1e-9 perturbation ensemble: at 0.25 ms and in the reference such runs stay together ~5 s
    # (lambda ~3 /s from 1e-10), so short perturbed records are one trajectory, not an ensemble
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    seeds, T = (tuple(range(1, 11)), 6.0) if full else ((1, 2, 3, 4), 4.0)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=min(workers, len(seeds)), mp_context=get_context("spawn")) as ex:
        got = list(ex.map(seed_triplet, seeds, [T] * len(seeds)))
    print(f"   unilateral passenger_car C 40 km/h N18, {T:g} s records (1 s left out), road seeds {seeds}: the "
          f"reference and the co-simulation at 1 and 0.25 ms on each seed's road ({time.perf_counter() - t0:.0f} s wall "
          f"on {min(workers, len(seeds))} processes)" + ("" if full else "; reduced (--full: 10 seeds of 6 s)"))
    print(f"   {'metric':<11}{'reference':>16}{'1 ms - ref %':>14}{'95 % CI':>9}{'0.25 ms - ref %':>17}{'95 % CI':>9}")
    for k, name in METRICS:
        ref = np.array([g["ref"][k] for g in got])
        cells = []
        for step in ("1ms", "0.25ms"):
            d = 100 * (np.array([g[step][k] for g in got]) / ref - 1.0)
            m, h = _mean_ci(d)
            cells.append(f"{m:>+{14 if step == '1ms' else 17}.2f}{h:>9.2f}")
        mr, hr = _mean_ci(ref)
        print(f"   {name:<11}{mr:>9.4f} +-{hr:<5.3f}" + "".join(cells))
    print("   paired over road seeds (mean of per-seed differences, Student-t 95 % CI; seed-to-seed scatter of the "
          "metric itself: the reference column's interval)")


def seed_triplet(seed: int, T: float) -> dict:
    """Section 8's worker: metrics of the chaotic cell's road ``seed`` over ``T`` [s] from the event
    reference and from the co-simulation at 1 and 0.25 ms."""
    case = study_case("passenger_car", "C", 40.0, 18, T, seed=seed)
    road = case_road(case)
    out = {"ref": ref_run(case, road, T)[1]}
    for name, dt in (("1ms", 1e-3), ("0.25ms", 2.5e-4)):
        out[name] = native_run(case, dt, road)[1]
    return {key: {k: float(v[k]) for k, _ in METRICS} for key, v in out.items()}


def events_sections(fmu: Path, quick: bool, full: bool = False, only: str = "5,5r,5c,6,7,7b,8",
                    workers: int = 2, lengths: tuple[float, ...] | None = None) -> int:
    """Sections 5-8 (module docstring); ``full``: every cell and hinge count, longer records; ``only``:
    the sections to run (comma separated: 5, 5r, 5c, 6, 7, 7b, 8 (= 8h hop case + 8s statistics); 6 adds 5's most-flying calm cell when run with it; 5b runs with 5)."""
    todo = {s.strip() for s in only.split(",")}
    found = chaos_section(full) if "5" in todo else {}
    ref = reference_rates(full) if "5r" in todo and not quick else None
    if ref is not None:
        chatter_stats(ref)
    if "5" in todo:
        artefact_checks()
    if "5c" in todo:
        perturbation_shape()
    if "6" in todo:
        calm_section(found, quick)
        if blas_section(fmu, quick):
            return 1
    if todo & {"7", "7b"} and not quick:
        statistics_section(full, series="7" in todo, step="7b" in todo, lengths=lengths)
    if todo & {"8", "8h", "8s"} and not quick:
        reference_section(full, workers, hop_case=bool(todo & {"8", "8h"}), stats=bool(todo & {"8", "8s"}))
    if todo & {"8", "8c"} and not quick:
        calm_reference_section()
    return 0


def blas_section(fmu: Path, quick: bool) -> int:
    """Section 6b: one unilateral run (pythonfmu FMU) in subprocesses with 1 and 2 BLAS threads."""
    import json
    import os
    import subprocess

    duration, discard = (3.0, 0.5) if quick else (10.0, 1.0)
    root = str(Path(__file__).resolve().parents[1])
    code = f"import sys; sys.path.insert(0, {root!r}); import benchmarks.ride as b; b.blas_child()"
    got = {}
    for threads in ("1", "2"):
        env = {**os.environ, "OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
        out = subprocess.run([sys.executable, "-c", code, str(fmu), str(duration), str(discard)], env=env,
                             capture_output=True, text=True, timeout=600)
        if out.returncode != 0:
            print(f"   BLAS run with {threads} thread(s) failed: {out.stderr.strip().splitlines()[-1:]}")
            return 1
        got[threads] = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"\n6b. N18_C_40kmh_s1 ({duration:g} s, pythonfmu wheel FMU) in subprocesses with OPENBLAS_NUM_THREADS = 1 and 2")
    for k in ("awk_rms", "dlc", "contact_loss_s", "contact_loss_events"):
        a1, a2 = got["1"][k], got["2"][k]
        rel = abs(a1 - a2) / abs(a1) if a1 else abs(a2)
        print(f"   {k:<20} {a1:>14.9g} {a2:>14.9g}   relative difference {rel:.1e}")
    return 0


# --------------------------------------------------------------------------------------------------
# section 7L: the chaotic cells' statistics on long records, run (not extrapolated)
# --------------------------------------------------------------------------------------------------
#: cells of section 7L: two chaotic (section 5) and one calm
LONG_CELLS = (("passenger_car", "C", 40.0, 18), ("passenger_car", "B", 80.0, 18), ("passenger_car", "B", 20.0, 6))
#: sub-lengths [s] at which the same records are also evaluated (the SD against the record length)
LONG_SUBLENGTHS = (5.0, 10.0, 20.0, 40.0, 80.0, 150.0, 300.0, 600.0)


def _sublengths(T: float) -> list[float]:
    return sorted({s for s in LONG_SUBLENGTHS if s < T} | {float(T)})


def _truncated(r, n: int):
    """The first ``n + 1`` samples of a RideResult."""
    from dataclasses import fields, replace

    kw = {f.name: getattr(r, f.name)[: n + 1] for f in fields(r)
          if isinstance(getattr(r, f.name), np.ndarray) and getattr(r, f.name).shape[:1] == r.t.shape}
    return replace(r, **kw)


def long_run(preset: str, rc: str, v: float, n: int, T: float, dt: float, j: int) -> dict:
    """Section 7L's worker: one native co-simulation of ``T`` [s] at ``dt`` [s] on the cell's road (seed 1)
    perturbed by 1e-9 relative (perturbation seed 1000 + j); metrics at every sub-length <= T, and the
    CPU seconds of the run."""
    from dataclasses import replace

    from vehicle.chaos import perturbed_road
    from vehicle.study import case_metrics

    case = study_case(preset, rc, v, n, T)
    road = perturbed_road(case_road(case), 1e-9, 1000 + j)
    c0 = time.process_time()
    r = native_run(case, dt, road)[0]
    cpu = time.process_time() - c0
    out = {}
    for S in _sublengths(T):
        m = case_metrics(replace(case, dt=dt, duration_s=S), _truncated(r, round(S / dt)))
        out[repr(S)] = {k: float(m[k]) for k, _ in METRICS}
    return {"metrics": out, "cpu_s": cpu}


def long_statistics(T: float, n_runs: int, workers: int, cells=LONG_CELLS, steps=(1e-3, 2.5e-4),
                    out_json: Path | None = None, first_run: int = 0) -> dict:
    """Section 7L: per cell ``n_runs`` records of ``T`` [s] on 1e-9-perturbed roads at each step of ``steps``
    (native FMU, ``workers`` processes): the spread (SD / mean) at every sub-length, measured on the same
    records, and the 1 ms against 0.25 ms change of the ensemble means with its 95 % CI (Welch)."""
    import json
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from multiprocessing import get_context

    # cell by cell, 1 ms first: whatever is finished is usable (each run appended to out_json + "l" at once)
    jobs = [(c, dt, j) for c in cells for dt in steps for j in range(first_run, first_run + n_runs)]
    t0 = time.perf_counter()
    log = None if out_json is None else out_json.with_suffix(out_json.suffix + "l")
    if log is not None:
        log.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as ex:
        futs = {ex.submit(long_run, *c, T, dt, j): (c, dt, j) for c, dt, j in jobs}
        for f in as_completed(futs):
            c, dt, j = futs[f]
            if log is not None:
                with open(log, "a", encoding="utf-8") as fh:
                    fh.write(json.dumps({"cell": list(c), "dt": dt, "run": j, "T": T, **f.result()}) + "\n")
    wall = time.perf_counter() - t0
    lines = [json.loads(x) for x in log.read_text(encoding="utf-8").splitlines()] if log is not None else \
        [{"cell": list(futs[f][0]), "dt": futs[f][1], "T": T, **f.result()} for f in futs]
    return summarize_long(lines, T, workers, steps, wall, out_json)


def summarize_long(lines: list[dict], T: float, workers: int, steps=(1e-3, 2.5e-4), wall: float = float("nan"),
                   out_json: Path | None = None) -> dict:
    """Section 7L's tables from the runs (``long_statistics``; or ``--summarize FILE.jsonl`` of a run so far)."""
    import json

    seen: dict = {}
    for x in lines:  # one record per cell, step and run (several JSONL files may hold the same run)
        if x["T"] == T:
            seen[(tuple(x["cell"]), x["dt"], x["run"])] = x
    lines = list(seen.values())
    n_runs = max((sum(1 for x in lines if x["cell"] == y["cell"] and x["dt"] == y["dt"]) for y in lines), default=0)
    res: dict = {"T_s": T, "n_runs": n_runs, "wall_s": wall, "workers": workers, "cells": {}}
    for g in lines:
        cell = res["cells"].setdefault(" ".join(map(str, g["cell"])), {})
        st = cell.setdefault(repr(g["dt"]), {"cpu_s": [], "runs": []})
        st["cpu_s"].append(g["cpu_s"])
        st["runs"].append(g["metrics"])
    steps = [dt for dt in steps if any(repr(dt) in c for c in res["cells"].values())]
    scheme = "former quadratic road, held force" if SCHEME else "cubic road piece, linear coupling"
    print(f"\n7L. long records, run (not extrapolated): per cell {n_runs} runs of {T:g} s on the cell's road "
          f"(seed 1) x (1 + 1e-9 N(0,1)), native FMU at 1 and 0.25 ms ({scheme}); "
          f"{wall:.0f} s wall on {workers} processes (machine shared)")
    for key, cell in res["cells"].items():
        have = [dt for dt in steps if repr(dt) in cell]
        counts = ", ".join(f"{len(cell[repr(dt)]['runs'])} at {dt * 1e3:g} ms" for dt in have)
        print(f"   {key.replace(' ', ' / ')} (preset / class / km/h / hinges): spread SD / mean % over the runs "
              f"({counts}), evaluated on the first S seconds of the same records (1 s left out)")
        print(f"   {'S [s]':>7}" + "".join(f"{name + ' ' + format(dt * 1e3, 'g') + 'ms':>18}" for _, name in METRICS
                                        for dt in have))
        for S in _sublengths(T):
            row = f"   {S:>7g}"
            for k, _ in METRICS:
                for dt in have:
                    x = np.array([r[repr(S)][k] for r in cell[repr(dt)]["runs"]])
                    row += f"{100 * x.std(ddof=1) / x.mean() if x.size > 1 else float('nan'):>18.3f}"
            print(row)
        cpu = {dt: float(np.mean(cell[repr(dt)]["cpu_s"])) for dt in have}
        print("   CPU per run: " + ", ".join(f"{dt * 1e3:g} ms {c:.1f} s ({T / c:.0f}x real time)" for dt, c in cpu.items()))
        if len(have) < 2 or min(len(cell[repr(dt)]["runs"]) for dt in have) < 2:
            continue
        print(f"   1 ms against 0.25 ms at S = {T:g} s: ensemble means with 95 % CI, change % and its 95 % CI")
        for k, name in METRICS:
            a = np.array([r[repr(T)][k] for r in cell[repr(have[0])]["runs"]])
            b = np.array([r[repr(T)][k] for r in cell[repr(have[-1])]["runs"]])
            (ma, ha), (mb, hb) = _mean_ci(a), _mean_ci(b)
            d, hd = _diff_ci(a, b)
            print(f"     {name:<11}{ma:>11.5f} +-{ha:<8.5f}{mb:>11.5f} +-{hb:<8.5f}{d:>+9.3f} % +- {hd:.3f} %")
    if out_json is not None:
        out_json.parent.mkdir(parents=True, exist_ok=True)
        out_json.write_text(json.dumps(res, indent=1), encoding="utf-8")
        print(f"   written {out_json}")
    return res


def compare_long(a: Path, b: Path, S: float, step_a: float = 1e-3, step_b: float = 2.5e-4) -> None:
    """Section 7L's before/after line: the ensemble means of the runs in JSONL ``a`` at ``step_a`` against
    those in ``b`` at ``step_b``, per common cell, on their first ``S`` seconds (95 % Welch CI)."""
    import json

    def load(f: Path, dt: float) -> dict:
        out: dict = {}
        for x in (json.loads(y) for y in f.read_text(encoding="utf-8").splitlines()):
            if x["dt"] == dt and repr(S) in x["metrics"]:
                out.setdefault(" / ".join(map(str, x["cell"])), {})[x["run"]] = x["metrics"][repr(S)]
        return out

    ra, rb = load(a, step_a), load(b, step_b)
    print(f"\n7L'. {a.name} at {step_a * 1e3:g} ms against {b.name} at {step_b * 1e3:g} ms, first {S:g} s of each record")
    for cell in sorted(set(ra) & set(rb)):
        print(f"   {cell}: {len(ra[cell])} against {len(rb[cell])} runs")
        for k, name in METRICS:
            xa = np.array([m[k] for m in ra[cell].values()])
            xb = np.array([m[k] for m in rb[cell].values()])
            d, hd = _diff_ci(xa, xb)
            print(f"     {name:<11}{xa.mean():>11.5f}{xb.mean():>11.5f}{d:>+9.3f} % +- {hd:.3f} %")


if __name__ == "__main__":
    raise SystemExit(main())
