"""The native FMU with discrete hinges (hinge_model = 1: fmu_src/native/c/mew_rolling.h, codegen_rolling.py)
against the pythonfmu FMU's stepping of the same model (fmu_src.rolling_pair.RollingSwitchedPair.advance,
what MEWWheel.do_step calls), in fmpy (FMI 2 and 3) and in fmusim.

Tolerances, derived: on a step without a possible event both evaluate the SAME phase-grid rows (only the
summation order differs): 1e-12 of the state per step, so a run without events agrees to ~1e-10 (asserted
1e-9). On an event step the C solves every sub-interval on its exact Magnus-cell exponent, Python the
sub-intervals without a possible event from interpolated cell maps: they differ by that interpolation error
(below 1e-6 of the state, tests/test_rolling_pair.py) on those steps only, and the stable wheel forgets it:
asserted 1e-5 of each output's range, with events required to happen (so the event path is exercised).
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from fmu_src.native.build import build_native_fmus
from fmu_src.rolling_model import rolling_pair
from fmu_src.wheel_model import INPUTS, OUTPUTS, default_parameters, static_suspension_force, wheel_params

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")
H = 1e-3
N_STEPS = 400
LOAD = 4693.0


def params(unilateral: bool, pinned: bool = False) -> dict:
    p = default_parameters()
    p.update(hinges=12, load_n=LOAD, speed_kmh=40 / 3.6, hinge_model=1, unilateral=unilateral,
             tread_stiffness=0.0 if pinned else 1e7, tread_damping=0.0 if pinned else 2e3, harmonics=12, n_modes=6)
    return p


@pytest.fixture(scope="module")
def builds(tmp_path_factory) -> dict:
    out = {}
    for key, uni, pin in (("uni", True, False), ("bil", False, False), ("pin", False, True)):
        folder = tmp_path_factory.mktemp(f"discrete_{key}")
        out[key] = build_native_fmus(folder, params(uni, pin), versions=(2, 3) if key == "uni" else (2,),
                                     step_size=H)
    return out


def inputs(prm: dict, amp: float) -> np.ndarray:
    """(N_STEPS, 4): F_susp about its static value at 3 Hz, a road sine of amplitude ``amp`` [m] at 12 Hz."""
    fs = static_suspension_force(LOAD, wheel_params(prm))
    t = np.arange(N_STEPS) * H
    w = 2 * np.pi * 12
    return np.column_stack([fs + 300 * np.sin(2 * np.pi * 3 * t), amp * np.sin(w * t), amp * w * np.cos(w * t),
                            -amp * w * w * np.sin(w * t)])


def python_run(prm: dict, U: np.ndarray) -> tuple[np.ndarray, int]:
    """Outputs after every step of the pythonfmu FMU's stepping (road chain restarted by every road input)."""
    rp = rolling_pair(prm, tuple(OUTPUTS))
    pair, x, mode, armed = rp.pair, rp.x0.copy(), 0, True
    jf = OUTPUTS.index("contact_force")
    Y, events = [], 0
    for u4 in U:
        x = x.copy()
        x[list(rp.road_states)] = 0.0
        r = pair.advance(x, np.append(u4, 1.0), mode, armed, H)
        x, mode, armed = r.x, r.mode, r.armed
        events += len(r.events)
        y = r.y.copy()
        if mode == 1 and not rp.bilateral:
            y[jf] = 0.0
        Y.append(y)
    return np.array(Y), events


def own_callbacks():
    """FMI 2 callbacks owned by the caller (kept alive with the instance): fmpy's defaults route messages
    through its logging proxy, whose one process-wide target other code re-points and may leave dangling."""
    from fmpy import calloc, free
    from fmpy.fmi2 import (
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda *a: None)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return cb


def native_run(path, U: np.ndarray, h: float = H, set_every: int = 1) -> np.ndarray:
    """Outputs after every step of the native FMU at ``path`` (inputs set every ``set_every`` steps)."""
    md = read_model_description(str(path))
    V = {v.name: v.valueReference for v in md.modelVariables}
    cls = FMU3Slave if md.fmiVersion.startswith("3") else FMU2Slave
    s = cls(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="discrete")
    cb = own_callbacks() if cls is FMU2Slave else None
    s.instantiate(callbacks=cb) if cb is not None else s.instantiate()
    if cls is FMU2Slave:
        s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    vin, vout = [V[n] for n in INPUTS], [V[n] for n in OUTPUTS]
    setter, getter = (s.setFloat64, s.getFloat64) if cls is FMU3Slave else (s.setReal, s.getReal)
    Y = []
    for k, u4 in enumerate(U):
        if k % set_every == 0:  # setting a road input restarts the road chain: only when new data comes
            setter(vin, list(u4))
        s.doStep(k * h, h)
        Y.append(getter(vout))
    s.terminate()
    s.freeInstance()
    return np.array(Y)


def test_native_discrete_unilateral_matches_the_pythonfmu_stepping_with_events(builds):
    prm = params(True)
    U = inputs(prm, 0.003)
    want, events = python_run(prm, U)
    assert events >= 2  # take-offs and touch-downs: the event path ran
    scale = np.ptp(want, axis=0) + 1e-300
    for path in builds["uni"]:  # FMI 2 and FMI 3, the same C
        got = native_run(path, U)
        err = np.abs(got - want).max(axis=0) / scale
        assert np.all(err < 1e-5), (path.name, dict(zip(OUTPUTS, err)))


@pytest.mark.parametrize("key", ["bil", "pin"])
def test_native_discrete_without_events_is_the_same_table_step(builds, key):
    """Bilateral tread and the paper's pinned ring (its own feedthrough: the road reaches every output)."""
    prm = params(False, key == "pin")
    U = inputs(prm, 2e-4)
    want, events = python_run(prm, U)
    assert events == 0
    got = native_run(builds[key][0], U)
    scale = np.abs(want).max(axis=0) + 1e-300
    err = np.abs(got - want).max(axis=0) / scale
    assert np.all(err < 1e-9), dict(zip(OUTPUTS, err))
    # hinges pass: the contact force carries the pitch-periodic part (not the smeared wheel's constant)
    f = want[:, OUTPUTS.index("contact_force")]
    assert np.ptp(f) > 1.0


def test_native_discrete_whole_multiple_steps_and_refuses_others(builds):
    """A 2 ms step is two of the build's 1 ms steps (same numbers to 1e-12); 1.5 ms is a Discard."""
    path = builds["bil"][0]
    prm = params(False)
    U = inputs(prm, 2e-4)
    fine = native_run(path, np.repeat(U[:50:2], 2, axis=0), set_every=2)  # inputs held over pairs of steps
    coarse = native_run(path, U[:50:2], h=2 * H)
    assert np.abs(coarse - fine[1::2]).max(axis=0) == pytest.approx(0.0, abs=1e-12 * np.abs(fine).max())
    md = read_model_description(str(path))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="odd")
    cb = own_callbacks()
    s.instantiate(callbacks=cb)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException, match="discard"):
        s.doStep(0.0, 1.5e-3)
    s.doStep(0.0, H)  # nothing was committed: the instance is still at t = 0
    s.freeInstance()


def test_magnus_exponent_nodes_are_exact_at_any_start_phase():
    """codegen_rolling stores Omega_4 at 4 D + 1 start phases; at an off-node phase their trigonometric
    interpolation must be the pair's own magnus_matrix to rounding (1e-12 of its size)."""
    from mew.rolling import trig_weights

    rp = rolling_pair(params(True), tuple(OUTPUTS))
    pair = rp.pair
    nom = 2 * pair.M - 1
    for k in (0, 1):
        nodes = np.array([pair.magnus_matrix(k, pair.Tp * q / nom, pair.tau) for q in range(nom)])
        for t in (0.123 * pair.Tp, 0.77 * pair.Tp):
            want = pair.magnus_matrix(k, t, pair.tau)
            got = np.tensordot(trig_weights(nom, t / pair.Tp), nodes, axes=1)
            assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()


def test_native_discrete_runs_in_fmusim(builds, tmp_path):
    """fmusim (no Python, the reference host) runs the FMI 3 and FMI 2 builds (resources found from its own
    resource path) to the same outputs as fmpy (the same C: 1e-9 of each output's range)."""
    from tests.fmusim_host import run_fmusim

    prm = params(True)
    U = inputs(prm, 0.003)
    want = native_run(builds["uni"][0], U)
    csv = tmp_path / "in.csv"
    t = np.arange(N_STEPS + 1) * H
    Ux = np.vstack([U, U[-1]])
    with open(csv, "w") as fh:
        fh.write("time," + ",".join(INPUTS) + "\n")
        for ti, row in zip(t, Ux):
            fh.write(repr(float(ti)) + "," + ",".join(repr(float(v)) for v in row) + "\n")
    scale = np.ptp(want, axis=0) + 1e-300
    for path in builds["uni"]:
        done, rows = run_fmusim(path, tmp_path / f"{path.stem}.csv", stop_time=N_STEPS * H, interval=H,
                                input_csv=csv)
        assert done.returncode == 0, (done.stdout[-500:], done.stderr[-500:])
        got = np.array([[r[n] for n in OUTPUTS] for r in rows[1 : N_STEPS + 1]])
        assert np.all(np.abs(got - want).max(axis=0) <= 1e-9 * scale)


def test_cli_step_size_refused_by_name(tmp_path):
    """``mew fmu build --native --step-size nan``: exit 2, one line naming --step-size, nothing written."""
    import subprocess
    import sys

    out = tmp_path / "o"
    res = subprocess.run([sys.executable, "-m", "mew.cli", "fmu", "build", "--native", "-o", str(out), "--param",
                          "hinge_model=1", "--param", "speed_kmh=11.11", "--step-size", "nan"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "--step-size" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "Traceback" not in res.stderr and not out.exists()


def test_native_discrete_wheel_takes_the_former_scheme_in_the_master(builds):
    """The discrete-hinge build carries z_road_dddot and F_susp_dot in its table (shared with the smeared
    core) but steps the quadratic road and the held force: NativeWheel must say it does not take them, so
    the master gives it the former scheme (quadratic road, held force) instead of inputs it would ignore,
    and asking for the cubic road is refused by name."""
    from mew.errors import MewInputError
    from vehicle.master import cosimulate
    from vehicle.quarter_car import G, QuarterCar
    from vehicle.roads import iso8608_road
    from vehicle.slaves import NativeWheel

    fmu = next(p for p in builds["bil"] if p.name.endswith("2.fmu"))
    wheel = NativeWheel(fmu, float(wheel_params(params(False)).ring_mass))
    try:
        assert wheel.input_derivatives is False
        road = iso8608_road("B", 60.0, seed=3)
        car = QuarterCar(body_mass=LOAD / G - wheel.hub_mass - wheel.ring_mass)  # the load the FMU was built for
        res = cosimulate(car, wheel, road, 40.0, 0.2, H)
        assert res.info["road_hold"] == "quadratic" and res.info["coupling"] == "hold"
        with pytest.raises(MewInputError, match="z_road_dddot"):
            cosimulate(car, wheel, road, 40.0, 0.2, H, road_hold="cubic")
    finally:
        wheel.close()


def test_native_wheel_owns_its_fmi_callbacks(builds):
    """fmpy's default callbacks route messages through its logging proxy, whose one process-wide target
    fmpy.simulate_fmu (and any addLoggerProxy call) re-points at a logger that is later collected: in the
    full test suite a Discard message of the native wheel then crashed the worker (segmentation fault in
    fmpy's logMessage). NativeWheel must own its callbacks (not fmpy's defaults) and keep the FMU's
    messages: a discarded step raises StepRejected carrying the FMU's reason."""
    import fmpy.fmi2

    from vehicle.slaves import NativeWheel, StepRejected

    fmu = next(p for p in builds["bil"] if p.name.endswith("2.fmu"))
    w = NativeWheel(fmu, float(wheel_params(params(False)).ring_mass))
    try:
        assert w._fmu.callbacks is not fmpy.fmi2.defaultCallbacks
        with pytest.raises(StepRejected) as info:
            w.do_step(0.0, 1.5e-3)
        assert any("whole multiple" in m for m in info.value.messages), info.value.messages
    finally:
        w.close()
