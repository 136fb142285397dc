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
   cost to that floor;
5. exact contact events (issue 10, point 1), unilateral wheel FMU: Wk RMS and dynamic load
   coefficient at 1 ms against 0.25 ms (change, %), per case;
6. 20 runs with 1e-9 relative road perturbations (18 hinges, class C): spread (SD) of Wk RMS and DLC;
7. the same case in subprocesses with OPENBLAS_NUM_THREADS=1 and 2: relative differences;
8. accuracy against the event reference that shares nothing with the co-simulation
   (:func:`vehicle.monolithic.simulate_events_reference`: continuous road, solve_ivp DOP853 with
   steps <= 0.05 ms and take-off/touch-down events): a bilateral run where the wheel hop is excited
   and unilateral runs, co-simulation at 1 and 0.25 ms.

9. speed (issue 10, point 9): CPU time and the real-time factor of one case at 1 ms with the event
   handling, native C wheel vs pythonfmu wheel, per contact mode and hinge count (class C, 60 km/h,
   the study's road), split into road, master loop and the wheel's doStep (the profile), and the
   wall and CPU time (this process and its workers) of the default study (``mew ride`` defaults:
   hinges 6 9 12 18, classes B C, 40 km/h, 5 seeds, 10 s, on 2 workers) on each wheel.

``--events`` runs sections 5-8 only; ``--speed`` section 9 only; ``--quick`` shortens every run (the numbers printed say how long).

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
    ap.add_argument("--events", action="store_true", help="only the exact-event sections 5-8")
    ap.add_argument("--speed", action="store_true", help="only section 9 (real-time factor, default study time)")
    ap.add_argument("--ref-duration", type=float, default=None,
                    help="simulated seconds per event-reference run (default 3, quick 1.5; ~20 s wall per s)")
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
    if a.speed:
        if fmu is None:
            print("no wheel FMU: the speed section needs it")
            return 1
        return speed_section(fmu, a.quick)
    if a.events:
        if fmu is None:
            print("no wheel FMU: the event sections need it")
            return 1
        return events_sections(fmu, a.quick, a.ref_duration)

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
    if fmu is not None:
        rc_ev = events_sections(fmu, a.quick, a.ref_duration)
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


def speed_section(fmu: Path, quick: bool) -> int:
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
    for wheel in ("native",) if quick else ("native", "python"):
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


def fmu_run(fmu: Path, case: RideCase, dt: float, road=None):
    """One co-simulation of ``case`` through the FMU at step ``dt`` on ``road`` (default: the case's);
    returns (RideResult, metric row, wall seconds of the master loop, FMU load and init excluded)."""
    from vehicle.study import case_metrics

    p = paper_wheel(case.hinges)
    load = case.car.static_load(p.hub_mass, p.ring_mass)
    road = case_road(case) if road is None else road
    w = FmuWheel(fmu, case.hinges, load, case.speed_kmh, hub_mass=p.hub_mass, unilateral=case.unilateral,
                 tread_stiffness=case.tread_stiffness, tread_damping=case.tread_damping)
    try:
        t0 = time.perf_counter()
        r = cosimulate(case.car, w, road, case.speed_kmh, case.duration_s, dt)
        wall = time.perf_counter() - t0
    finally:
        w.close()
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


def events_sections(fmu: Path, quick: bool, ref_duration: float | None) -> int:
    duration = 3.0 if quick else 10.0
    discard = 0.5 if quick else 1.0
    # 5. step-size convergence of the unilateral metrics
    print(f"\n5. unilateral wheel FMU, exact events: 1 ms against 0.25 ms ({duration:g} s per run, "
          f"{discard:g} s left out)")
    print(f"   {'case':<22}{'Wk 1ms':>9}{'Wk .25ms':>10}{'chg %':>8}{'DLC 1ms':>9}{'DLC .25':>9}{'chg %':>8}"
          f"{'loss %':>8}{'RTF 1ms':>9}")
    worst = 0.0
    for hinges, rc, v in ((6, "B", 40.0), (18, "B", 40.0), (6, "C", 40.0), (18, "C", 40.0), (12, "B", 60.0)):
        case = RideCase(hinges=hinges, speed_kmh=v, road_class=rc, seed=1, duration_s=duration, discard_s=discard)
        _, r1, wall = fmu_run(fmu, case, 1e-3)
        _, r4, _ = fmu_run(fmu, case, 2.5e-4)
        cw, cd = _pct(r1["awk_rms"], r4["awk_rms"]), _pct(r1["dlc"], r4["dlc"])
        worst = max(worst, abs(cw), abs(cd))
        loss = 100.0 * r4["contact_loss_s"] / (duration - discard)
        print(f"   {case.label:<22}{r1['awk_rms']:>9.4f}{r4['awk_rms']:>10.4f}{cw:>8.2f}{r1['dlc']:>9.4f}"
              f"{r4['dlc']:>9.4f}{cd:>8.2f}{loss:>8.1f}{duration / wall:>9.1f}")
    print(f"   largest change {worst:.2f} % (target < 1 %); RTF = simulated / wall time of the master loop at 1 ms "
          "(FMU load and initialisation excluded; target >= 50)")
    # a wheel that flies half the time is sensitive to any perturbation (section 6: the event reference
    # drifts apart as fast), so one long run's metric moves with the step like with a new road seed;
    # over seeds the step's own effect is the mean paired difference
    seeds = (1, 2, 3) if quick else (1, 2, 3, 4, 5)
    dw, dd = [], []
    for seed in seeds:
        case = RideCase(hinges=18, speed_kmh=40.0, road_class="C", seed=seed, duration_s=duration, discard_s=discard)
        r1, r4 = fmu_run(fmu, case, 1e-3)[1], fmu_run(fmu, case, 2.5e-4)[1]
        dw.append(_pct(r1["awk_rms"], r4["awk_rms"]))
        dd.append(_pct(r1["dlc"], r4["dlc"]))
    for name, d in (("Wk RMS", np.array(dw)), ("DLC", np.array(dd))):
        print(f"   N18_C_40kmh over seeds {seeds}: {name} 1 ms vs 0.25 ms paired change {d.mean():+.2f} % "
              f"+- {d.std(ddof=1) / np.sqrt(d.size):.2f} % (SE); per seed {np.array2string(d, precision=2)}")

    # 6. 1e-9 relative road perturbations
    n_runs = 20
    case = RideCase(hinges=18, speed_kmh=40.0, road_class="C", seed=1, duration_s=duration, discard_s=discard)
    base = case_road(case)
    from vehicle.roads import RoadProfile

    rows, traces = [], []
    for j in range(n_runs):
        rng = np.random.default_rng(1000 + j)
        road = RoadProfile(base.x, base.z * (1.0 + 1e-9 * rng.standard_normal(base.z.size)), label="perturbed")
        r, row, _ = fmu_run(fmu, case, 1e-3, road)
        rows.append(row)
        if j < 2:
            traces.append(r)
    wk = np.array([r["awk_rms"] for r in rows])
    dl = np.array([r["dlc"] for r in rows])
    print(f"\n6. {n_runs} runs of {case.label} ({duration:g} s, 1 ms), road heights x (1 + 1e-9 N(0,1)) per sample")
    print(f"   Wk RMS mean {wk.mean():.6f} m/s2, SD {100 * wk.std(ddof=1) / wk.mean():.2e} %, range "
          f"{100 * np.ptp(wk) / wk.mean():.2e} %")
    print(f"   DLC    mean {dl.mean():.6f},      SD {100 * dl.std(ddof=1) / dl.mean():.2e} %, range "
          f"{100 * np.ptp(dl) / dl.mean():.2e} %   (target SD < 0.5 %)")
    dz = np.abs(traces[0].hub_z - traces[1].hub_z) / np.ptp(traces[0].hub_z)
    when = ", ".join(f"{thr:.0e} at {traces[0].t[np.argmax(dz > thr)]:.2f} s" if dz.max() > thr else f"{thr:.0e} never"
                     for thr in (1e-10, 1e-8, 1e-6, 1e-4, 1e-2))
    print(f"   two of the runs: hub_z apart by (fraction of its range) {when}")

    # 7. BLAS thread count
    import json
    import os
    import subprocess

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
    print(f"\n7. {case.label} in subprocesses with OPENBLAS_NUM_THREADS = 1 and 2")
    for k in ("awk_rms", "dlc", "contact_loss_s", "contact_loss_events"):
        a1, a2 = got["1"][k], got["2"][k]
        rel = abs(a1 - a2) / abs(a1) if a1 else abs(a2)
        print(f"   {k:<20} {a1:>14.9g} {a2:>14.9g}   relative difference {rel:.1e}")

    # 8. accuracy against the event reference
    from mew.wheel import loaded_wheel
    from vehicle import comfort
    from vehicle.monolithic import simulate_events_reference

    dref = max(1.5, ref_duration if ref_duration is not None else (1.5 if quick else 3.0))
    print(f"\n8. co-simulation against the event reference (continuous road, solve_ivp DOP853, steps <= 0.05 ms, "
          f"exact events; {dref:g} s per run, first 0.5 s left out)")
    print(f"   {'case':<34}{'step':>6}{'err a_b %':>10}{'err F %':>9}{'Wk err %':>9}{'DLC err %':>10}"
          f"{'loss ref %':>11}{'loss err':>9}")
    from vehicle.monolithic import modes_hz
    from vehicle.roads import RoadProfile

    hop_case = RideCase(hinges=12, speed_kmh=60.0, road_class="A", seed=1, duration_s=dref, discard_s=0.5,
                        contact="bilateral")
    p12 = paper_wheel(12)
    lw12 = loaded_wheel(p12, CAR.static_load(p12.hub_mass, p12.ring_mass), 60.0, tread_stiffness=TREAD_STIFFNESS,
                        tread_damping=TREAD_DAMPING)
    f_modes, _ = modes_hz(CAR, lw12.ss)
    f_hop = float(f_modes[1])  # the body mode first, then the wheel hop
    x = np.arange(0.0, 60.0 / 3.6 * dref + 2.0, 0.01)
    fade = np.clip(x / 3.0, 0.0, 1.0)
    hop_road = RoadProfile(x, 5e-5 * fade * np.sin(2 * np.pi * f_hop * x / (60.0 / 3.6)),
                           label=f"0.05 mm sine at the {f_hop:.1f} Hz hop")
    cases = [
        (f"bilateral, sine at hop {f_hop:.1f} Hz", hop_case, hop_road),
        ("unilateral, class B 60 km/h", RideCase(hinges=12, speed_kmh=60.0, road_class="B", seed=1, duration_s=dref,
                                                 discard_s=0.5), None),
        ("unilateral, class C 40 km/h, N18", RideCase(hinges=18, speed_kmh=40.0, road_class="C", seed=1,
                                                      duration_s=dref, discard_s=0.5), None),
    ]
    for name, case, road in cases:
        road = case_road(case) if road is None else road
        p = paper_wheel(case.hinges)
        load = case.car.static_load(p.hub_mass, p.ring_mass)
        lw = loaded_wheel(p, load, case.speed_kmh, tread_stiffness=case.tread_stiffness,
                          tread_damping=case.tread_damping)
        t0 = time.perf_counter()
        ref = simulate_events_reference(case.car, p, road, case.speed_kmh, dref, 2.5e-4,
                                        contact=case.contact, tread_stiffness=case.tread_stiffness,
                                        tread_damping=case.tread_damping, built=lw)
        t_ref = time.perf_counter() - t0
        i0 = round(0.5 / 2.5e-4)
        fs = 4000.0
        wk_ref = comfort.weighted_rms(ref.body_a, fs, "Wk", discard_s=0.5)
        dlc_ref = comfort.dynamic_load_coefficient(ref.contact_force[i0:], load)
        loss_ref = float(np.mean(ref.contact_lost[i0:]))
        for dt in (1e-3, 2.5e-4):
            r, row, _ = fmu_run(fmu, case, dt, road)
            k = round(dt / 2.5e-4)
            j0 = round(0.5 / dt)
            ra, rf = ref.body_a[::k][j0:], ref.contact_force[::k][j0:]
            ea = 100 * np.sqrt(np.mean((r.body_a[j0:] - ra) ** 2) / np.mean(ra**2))
            ef = 100 * np.sqrt(np.mean((r.contact_force[j0:] - rf) ** 2) / np.mean((rf - load) ** 2))
            loss = float(np.mean(r.contact_lost[j0:]))
            print(f"   {name:<34}{dt * 1e3:>6.2f}{ea:>10.2f}{ef:>9.2f}{_pct(row['awk_rms'], wk_ref):>9.2f}"
                  f"{_pct(row['dlc'], dlc_ref):>10.2f}{100 * loss_ref:>11.1f}{100 * (loss - loss_ref):>9.2f}")
        print(f"   {'':<34}reference: Wk {wk_ref:.4f} m/s2, DLC {dlc_ref:.4f}, {len(ref.info['events'])} events, "
              f"{t_ref:.0f} s wall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
