"""The native wheel FMU (fmu_src/native): exact stepping, exact contact events, conformance, non-Python hosts.

Builds once per session (``mew fmu build --native``): the default (bilateral, pinned) wheel and a
unilateral one (tread 5e5 N/m, 200 N s/m), each as FMI 2.0 and 3.0. Road scenarios, 1 s at 1 ms, inputs
held over each step:

* ``bump_ramp``: a 2 mm half-cosine bump (0.2-0.3 s) and a 500 N ramp of F_susp (0.5-0.8 s): contact only;
* ``launch``: a 15 mm bump in 50 ms at 0.1 s and a 12 mm road drop at 0.5 s: the unilateral wheel takes
  off and lands several times, mostly inside communication steps.

Routes the FMU is checked against: the pythonfmu FMU (MEWWheel.fmu via fmpy); a long-double (80-bit)
exact ZOH recursion in physical coordinates for contact; for unilateral runs the same switched pair
(fmu_src/wheel_pair) advanced with scipy ``expm`` in its own coordinates and ``brentq`` on the guards
(neither the native modal form, bound test and root finder nor the Python FMU's Taylor screening).
"""

from __future__ import annotations

import ctypes
import math
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from fmu_src.wheel_model import (
    INPUTS,
    OUTPUTS,
    build_wheel,
    default_parameters,
    static_suspension_force,
    to_table_model,
)

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
H = 1e-3
N_STEPS = 1000
UNILATERAL = {"tread_stiffness": 5e5, "tread_damping": 200.0, "unilateral": True}


def _params(**extra) -> dict:
    p = default_parameters()
    p.update(extra)
    return p


def bump_ramp(t: float, f0: float) -> list[float]:
    """2 mm bump at 0.2-0.3 s, F_susp ramp +500 N over 0.5-0.8 s (contact all along)."""
    z = zd = zdd = 0.0
    if 0.2 <= t <= 0.3:
        w, s, a = 2 * math.pi / 0.1, t - 0.2, 0.002
        z, zd, zdd = a / 2 * (1 - math.cos(w * s)), a / 2 * w * math.sin(w * s), a / 2 * w * w * math.cos(w * s)
    return [f0 + 500.0 * min(max((t - 0.5) / 0.3, 0.0), 1.0), z, zd, zdd]


def launch(t: float, f0: float) -> list[float]:
    """15 mm bump in 50 ms at 0.1 s, then a 12 mm road drop at 0.5 s (the wheel flies)."""
    z = zd = zdd = 0.0
    if 0.1 <= t <= 0.15:
        w, s, a = 2 * math.pi / 0.05, t - 0.1, 0.015
        z, zd, zdd = a / 2 * (1 - math.cos(w * s)), a / 2 * w * math.sin(w * s), a / 2 * w * w * math.cos(w * s)
    if t >= 0.5:
        z = -0.012
    return [f0, z, zd, zdd]


def table(road, f0: float) -> np.ndarray:
    """Rows [t, F_susp, z_road, z_road_dot, z_road_ddot] at every communication point."""
    return np.array([[k * H] + road(k * H, f0) for k in range(N_STEPS + 1)])


def variables(path: Path) -> dict:
    return {v.name: v for v in fmpy.read_model_description(str(path)).modelVariables}


def f_static_of(path: Path) -> float:
    return float(variables(path)["F_susp"].start)


def run_fmpy(path: Path, tab: np.ndarray, params: dict | None = None, road_every: int = 1) -> np.ndarray:
    """Outputs (one row per communication point, from t = 0) driving the FMU with fmpy's FMU2/3Slave;
    F_susp is set every step, the road inputs every ``road_every`` steps (the road chain restarts only then)."""
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = fmpy.read_model_description(str(path))
    V = {v.name: v for v in md.modelVariables}
    kw = dict(guid=md.guid, unzipDirectory=fmpy.extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
              instanceName="fmpy")
    v3 = md.fmiVersion.startswith("3")
    fmu = FMU3Slave(**kw) if v3 else FMU2Slave(**kw)
    fmu.instantiate()
    if v3:
        fmu.enterInitializationMode(startTime=0.0)
        get, put = fmu.getFloat64, fmu.setFloat64
    else:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        get, put = fmu.getReal, fmu.setReal
    for name, value in (params or {}).items():
        var = V[name]
        {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean}[var.type]([var.valueReference],
                                                                                              [value])
    iv = [V[n].valueReference for n in INPUTS]
    ov = [V[n].valueReference for n in OUTPUTS]
    fmu.exitInitializationMode()
    out = [get(ov)]
    for k in range(len(tab) - 1):
        if k % road_every == 0:
            put(iv, list(tab[k, 1:]))
        else:
            put(iv[:1], [float(tab[k, 1])])
        fmu.doStep(tab[k, 0], tab[k + 1, 0] - tab[k, 0])
        out.append(get(ov))
    fmu.terminate()
    fmu.freeInstance()
    return np.array(out)


def rel_err(y: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Largest deviation of each output over the run, relative to that output's largest magnitude."""
    return np.abs(y - ref).max(axis=0) / np.abs(ref).max(axis=0)


# ------------------------------------------------------------------------------------------ references
def _table_model(params: dict):
    lw, fw, p = build_wheel(params)
    load = float(params["load_n"])
    fs = static_suspension_force(load, p)
    tab, x_c = to_table_model(lw.ss, load, fs)
    ins, outs = list(tab.input_names), list(tab.output_names)
    iu = [ins.index(n) for n in INPUTS]
    iy = [outs.index(n) for n in OUTPUTS]
    return tab, x_c, fw, fs, load, tab.A, tab.B[:, iu], tab.C[iy], tab.D[np.ix_(iy, iu)], tab.y0[iy]


def _expm_longdouble(M: np.ndarray) -> np.ndarray:
    """expm in 80-bit long double: Taylor series (29 terms) on M / 2^s with |M / 2^s|_1 <= 1/4, squared s times."""
    M = M.astype(np.longdouble)
    norm = float(np.abs(M).sum(axis=0).max())
    s = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0 else 0
    X = M / np.longdouble(2.0) ** s
    T = np.eye(M.shape[0], dtype=np.longdouble)
    R = T.copy()
    for p in range(1, 30):
        T = T @ X / p
        R = R + T
    for _ in range(s):
        R = R @ R
    return R


def contact_reference(params: dict, tab: np.ndarray) -> np.ndarray:
    """Exact recursion of the pythonfmu FMU's contact model (fmu_src/wheel_pair, with its road chain) in
    long double at the fixed step H: the master sets every input each step, so the road chain's states
    restart from 0 at every step start and reach ``z' H + z'' H^2/2`` and ``z'' H`` at its end."""
    from fmu_src.wheel_pair import wheel_pair

    wp = wheel_pair(params)
    mode, rs = wp.pair.modes[0], list(wp.road_states)
    assert len(rs) == 3  # the road chain is there (zeta, zeta_v, zeta_a)
    n, m = mode.B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = mode.A * H, mode.B * H
    E = _expm_longdouble(aug)
    Ad, Bd = E[:n, :n], E[:n, n:]
    Y = wp.Y[0].astype(np.longdouble)
    x = wp.x0.astype(np.longdouble)
    tail = np.zeros(m - 5)  # the input derivatives z_road_dddot, F_susp_dot: 0 (not set by this test)
    u0 = np.r_[tab[0, 1], 0.0, 0.0, 0.0].astype(np.longdouble)  # the start values, read before any set
    out = [Y @ np.r_[x, u0, 1.0, tail]]
    for k in range(len(tab) - 1):
        u = np.r_[tab[k, 1:], 1.0, tail].astype(np.longdouble)
        x[rs] = 0.0  # the road inputs were set
        x = Ad @ x + Bd @ u
        out.append(Y @ np.r_[x, u])
    return np.array(out, dtype=float)


def iso_b(f0: float, seed: int = 3, speed_mps: float = 30.0 / 3.6) -> np.ndarray:
    """An ISO 8608 class B road (vehicle.iso8608, seeded) under the contact point at 30 km/h, sampled at H with
    its z_road_dot and z_road_ddot (vehicle.road_profile.road_inputs), level at t = 0, F_susp static."""
    from vehicle.roads import iso8608_road, road_inputs

    t = np.arange(N_STEPS + 1) * H
    ri = road_inputs(iso8608_road("B", length_m=speed_mps * t[-1] + 5.0, seed=seed), speed_mps, t)
    return np.column_stack([t, np.full_like(t, f0), ri.z - ri.z[0], ri.z_dot, ri.z_ddot])


class SwitchedReference:
    """The unilateral wheel's switched pair (fmu_src.wheel_pair, the pythonfmu FMU's model) advanced in its
    own (physical) coordinates with scipy ``expm`` per mode and span, events by ``brentq`` on the guards.

    Semantics as stated in fmu_src/switched.py: a mode is left when its guard falls to <= 0 while armed
    (armed once the guard has been > tol since the mode was entered); at a step start with the new
    inputs if it is <= 0 and (armed or < -tol); the exit reset maps the state; if the entered mode's
    guard is < -tol there, straight back. Not shared with either FMU: no modal form, bound test, Taylor
    screening or their root finders.
    """

    def __init__(self, params: dict, K: int = 32) -> None:
        from fmu_src.wheel_pair import wheel_pair

        self.wp = wheel_pair(params)  # with its road chain (states road_states)
        self.rs = list(self.wp.road_states)
        self.modes = self.wp.pair.modes
        self.tol = self.wp.pair.guard_tol
        self.x = self.wp.x0.copy()
        self.mode, self.armed, self.events, self.K = 0, True, [], K

    def _u(self, u):
        """The pair's input: the 4 table inputs, the constant 1, the input derivatives (0 here)."""
        return np.r_[u, 1.0, np.zeros(self.wp.pair.m - 5)]

    def _z(self, x, u):
        return np.concatenate([x, self._u(u)])

    def _g(self, mode, x, u) -> float:
        return float(self.modes[mode].guard @ self._z(x, u))

    def _aug(self, mode, u, tau):
        md = self.modes[mode]
        b = md.B @ self._u(u)
        n = len(b)
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n] = md.A * tau, b * tau
        return expm(M)

    def _prop(self, mode, x, u, tau):
        E = self._aug(mode, u, tau)
        return E[:-1, :-1] @ x + E[:-1, -1]

    def _switch(self, x, u):
        m = self.mode
        R = self.modes[m].exit_reset
        x = x if R is None else R @ self._z(x, u)
        g = self._g(1 - m, x, u)
        if g < -self.tol:
            R = self.modes[1 - m].exit_reset
            x = x if R is None else R @ self._z(x, u)
            self.armed = self._g(m, x, u) > self.tol
            return x
        self.mode, self.armed = 1 - m, g > self.tol
        return x

    def outputs(self, u) -> np.ndarray:
        x, mode = self.x, self.mode
        g = self._g(mode, x, u)
        if g <= 0 and (self.armed or g < -self.tol):  # at the present instant, as after setReal
            keep = (self.mode, self.armed)
            x = self._switch(x, u)
            mode = self.mode
            self.mode, self.armed = keep
        return self.wp.outputs(mode, x, self._u(u))

    def set_road(self) -> None:
        """A road input was set: the road chain restarts from it."""
        self.x = self.x.copy()
        self.x[self.rs] = 0.0

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        done, x, start = 0.0, self.x, True
        while True:
            m, rest, tau = self.mode, h - done, None
            if start:
                g0 = self._g(m, x, u)
                if g0 <= 0 and (self.armed or g0 < -self.tol):
                    tau = 0.0
                elif g0 > self.tol:
                    self.armed = True
            if tau is None:
                E = self._aug(m, u, rest / self.K)  # sample the exact solution K times
                xa, ga = x, self._g(m, x, u)
                for j in range(1, self.K + 1):
                    xb = E[:-1, :-1] @ xa + E[:-1, -1]
                    gb = self._g(m, xb, u)
                    if self.armed and gb <= 0 < ga:
                        lo, hi = (j - 1) * rest / self.K, j * rest / self.K
                        tau = brentq(lambda s, m=m, x=x: self._g(m, self._prop(m, x, u, s), u), lo, hi, xtol=1e-17,
                                     rtol=8.9e-16)
                        break
                    if gb > self.tol:
                        self.armed = True
                    xa, ga = xb, gb
            if tau is None:
                x = self._prop(m, x, u, rest)
                break
            x = self._prop(m, x, u, tau) if tau > 0 else x
            done += tau
            self.events.append(t + done)
            x = self._switch(x, u)
            start = False
            if done >= h:
                break
        self.x = x


def switched_reference(params: dict, tab: np.ndarray) -> tuple[np.ndarray, list[float]]:
    ref = SwitchedReference(params)
    out = [ref.outputs(np.r_[tab[0, 1], 0.0, 0.0, 0.0])]  # the start values, read before any set
    for k in range(len(tab) - 1):
        ref.set_road()
        ref.step(tab[k, 0], tab[k + 1, 0] - tab[k, 0], tab[k, 1:])
        out.append(ref.outputs(tab[k, 1:]))
    return np.array(out), ref.events


# ------------------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="session")
def native(tmp_path_factory) -> dict[str, Path]:
    """The native FMUs: contact2/3 through the CLI (default parameters), uni2/3 (unilateral)."""
    from fmu_src.native.build import build_native_fmus

    out = tmp_path_factory.mktemp("native")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run([PY, "-m", "mew.cli", "fmu", "build", "--native", "-o", str(out / "contact")],
                         capture_output=True, text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr
    printed = [Path(line) for line in res.stdout.split()]
    uni = build_native_fmus(out / "uni", _params(**UNILATERAL))
    return {"contact2": printed[0], "contact3": printed[1], "uni2": uni[0], "uni3": uni[1]}


@pytest.fixture(scope="session")
def pythonfmu(tmp_path_factory) -> Path:
    """The pythonfmu wheel FMU (dist/MEWWheel.fmu's build), parameters set at run time."""
    from fmu_src.build import build_wheel_fmu

    return build_wheel_fmu(tmp_path_factory.mktemp("pythonfmu") / "MEWWheel.fmu")


@pytest.fixture(scope="session")
def c_host(tmp_path_factory) -> Path:
    from fmu_src.native.build import fmi_headers_dir

    exe = tmp_path_factory.mktemp("c_host") / "host"
    res = subprocess.run(["cc", "-O2", "-std=c99", "-Wall", "-Werror", f"-I{fmi_headers_dir()}", "-o", str(exe),
                          str(ROOT / "tests" / "c_host" / "host.c"), "-ldl"], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    return exe


@pytest.fixture(scope="session")
def fmusim() -> Path:
    """fmusim built from ../shared/tools/fmusim (tests/fmusim_host.py: cached, a failure if it cannot build)."""
    from tests.fmusim_host import fmusim_path

    return fmusim_path()


def _binary(path: Path) -> tuple[str, str, str]:
    """(FMI major version, path of the extracted binary, GUID/instantiation token)."""
    md = fmpy.read_model_description(str(path))
    v = md.fmiVersion[0]
    plat = "linux64" if v == "2" else "x86_64-linux"
    so = Path(fmpy.extract(str(path))) / "binaries" / plat / f"{md.coSimulation.modelIdentifier}.so"
    return v, str(so), md.guid


# ------------------------------------------------------------------------------------------ exactness
def test_contact_run_is_exact_and_matches_the_pythonfmu_fmu(native, pythonfmu):
    """Contact only, SLOPED roads through the road chain (a raised-cosine bump with its z_road_dot and
    z_road_ddot plus an F_susp ramp; an ISO class B road sampled at 1 ms): the native FMU against the
    long-double exact recursion of wheel_pair's contact model (<= 1e-10 relative per output: it measures
    ~1e-11, the modal transform's rounding) and against the pythonfmu FMU (MEWWheel.fmu via fmpy) within
    1e-9 relative (measured 4e-12 on the bump, 2e-11 on the class B road). The road chain must matter:
    the same runs with the slopes dropped differ from these by far more than the tolerance. With the road
    inputs set only every 4th step the chain restarts only then, in both FMUs alike (1e-9)."""
    f0 = f_static_of(native["contact2"])
    assert f0 == pytest.approx(static_suspension_force(3000.0, build_wheel(_params())[2]), rel=1e-12)
    for road in ("bump", "iso"):
        tab = table(bump_ramp, f0) if road == "bump" else iso_b(f0)
        ref = contact_reference(_params(), tab)
        assert np.abs(ref[:, OUTPUTS.index("hub_z")]).max() > 1e-5  # the run moves the hub
        flat = tab.copy()
        flat[:, 3:] = 0.0
        assert rel_err(contact_reference(_params(), flat), ref)[OUTPUTS.index("contact_force")] > 1e-4, road
        py = run_fmpy(pythonfmu, tab)
        assert rel_err(py, ref).max() < 2e-9, road  # the reference is the pythonfmu FMU's own model
        for key in ("contact2", "contact3"):
            nat = run_fmpy(native[key], tab)
            assert rel_err(nat, ref).max() < 1e-10, (road, key, rel_err(nat, ref))
            assert rel_err(nat, py).max() < 1e-9, (road, key, rel_err(nat, py))
    # road inputs set only every 4th step (F_susp every step): the chain runs on over 4 ms and restarts
    # only at a road set, as in the pythonfmu FMU; the staircase of the per-step run differs visibly
    tab = table(bump_ramp, f0)
    py4 = run_fmpy(pythonfmu, tab, road_every=4)
    assert rel_err(py4, run_fmpy(pythonfmu, tab))[OUTPUTS.index("contact_force")] > 1e-3
    nat4 = run_fmpy(native["contact2"], tab, road_every=4)
    assert rel_err(nat4, py4).max() < 1e-9, rel_err(nat4, py4)


def test_unilateral_events_inside_the_step_match_the_pythonfmu_fmu_and_a_reference(native, pythonfmu):
    """Launch scenario (a 15 mm raised-cosine bump with its slopes, then a 12 mm drop): take-off and
    touch-down located inside the steps; outputs within 1e-9 relative of the expm + brentq reference of
    the same switched pair with its road chain (measured ~1e-10) and of the pythonfmu FMU (MEWWheel.fmu,
    fmu_src/switched.py; measured 6e-11); an ISO class B road at 1 ms within 1e-9 of the pythonfmu FMU
    (measured 2e-10). contact_force is exactly 0 and contact_lost true in flight."""
    f0 = f_static_of(native["uni2"])
    tab = table(launch, f0)
    ref, events = switched_reference(_params(**UNILATERAL), tab)
    assert len(events) >= 6
    inside = [t for t in events if abs(t / H - round(t / H)) > 1e-6]
    assert len(inside) >= 4  # most events fall strictly inside a communication step
    py = run_fmpy(pythonfmu, tab, params=UNILATERAL)
    assert rel_err(py, ref).max() < 1e-9
    for key in ("uni2", "uni3"):
        nat = run_fmpy(native[key], tab)
        assert rel_err(nat, ref).max() < 1e-9, (key, rel_err(nat, ref))
        assert rel_err(nat, py).max() < 1e-9, (key, rel_err(nat, py))
    py4 = run_fmpy(pythonfmu, tab, params=UNILATERAL, road_every=4)  # the chain restarts at road sets only
    nat4 = run_fmpy(native["uni3"], tab, road_every=4)
    assert rel_err(nat4, py4).max() < 1e-9, rel_err(nat4, py4)
    tab_b = iso_b(f0)
    py_b = run_fmpy(pythonfmu, tab_b, params=UNILATERAL)
    for key in ("uni2", "uni3"):
        nat = run_fmpy(native[key], tab_b)
        assert rel_err(nat, py_b).max() < 1e-9, (key, rel_err(nat, py_b))
    lost = _bool_run(native["uni2"], tab)
    flying = ref[:, OUTPUTS.index("contact_force")] == 0.0
    assert flying.sum() > 50 and np.array_equal(lost, flying)


def _bool_run(path: Path, tab: np.ndarray) -> np.ndarray:
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    V = {v.name: v for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="b")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    iv = [V[n].valueReference for n in INPUTS]
    lost = [fmu.getBoolean([V["contact_lost"].valueReference])[0]]
    for k in range(len(tab) - 1):
        fmu.setReal(iv, list(tab[k, 1:]))
        fmu.doStep(tab[k, 0], H)
        lost.append(fmu.getBoolean([V["contact_lost"].valueReference])[0])
    fmu.terminate()
    fmu.freeInstance()
    return np.array(lost, dtype=bool)


@pytest.mark.parametrize("key, z_road, t_end", [("contact2", 0.001, 0.2), ("uni3", -0.012, 0.3)])
def test_any_step_size_is_exact(native, key, z_road, t_end):
    """Constant inputs: 1 ms steps, a few long steps and one step to t_end give the same end outputs
    (1e-9 relative; with a 12 mm road drop the unilateral wheel bounces, so the long steps hold several
    take-offs and touch-downs each)."""
    f0 = f_static_of(native[key])
    ends = []
    for steps in (np.full(int(round(t_end / H)), H), np.array([0.05, 0.1, t_end - 0.15]), np.array([t_end])):
        t = np.concatenate([[0.0], np.cumsum(steps)])
        tab = np.column_stack([t, np.full_like(t, f0), np.full_like(t, z_road), 0 * t, 0 * t])
        ends.append(run_fmpy(native[key], tab)[-1])
    scale = np.abs(np.array(ends)).max(axis=0) + 1e-300
    for e in ends[1:]:
        assert np.all(np.abs(e - ends[0]) <= 1e-9 * scale), (e, ends[0])
    assert np.abs(ends[0][0]) > 1e-5  # the hub moved
    if key.startswith("uni"):  # the long steps really hold several take-offs and touch-downs
        t = np.arange(int(round(t_end / H)) + 1) * H
        tab = np.column_stack([t, np.full_like(t, f0), np.full_like(t, z_road), 0 * t, 0 * t])
        lost = _bool_run(native["uni2"], tab)
        assert np.count_nonzero(np.diff(lost.astype(int))) >= 3


# ------------------------------------------------------------------------------------------ description
def test_model_descriptions(native, pythonfmu):
    """Valid (fmpy), exact feedthrough, SI units with display units (every variable's unit and display unit
    the pythonfmu FMU's), build parameters as constants, F_susp_static exposed, sources (and
    buildDescription.xml for FMI 3) inside."""
    from fmpy.validation import validate_fmu

    from fmu_src.native.codegen import native_model

    p = _params()
    f_static = static_suspension_force(p["load_n"], build_wheel(p)[2])
    models = {"contact": native_model(p), "uni": native_model(_params(**UNILATERAL))}
    for key, path in native.items():
        assert validate_fmu(str(path)) == [], key
        V = variables(path)
        assert V["F_susp_static"].variability == "constant"
        assert float(V["F_susp_static"].start) == pytest.approx(f_static, rel=1e-12)
        assert V["speed_kmh"].unit == "m/s" and V["speed_kmh"].displayUnit == "km/h"
        assert V["hinge_offset_deg"].unit == "rad" and V["hinge_offset_deg"].displayUnit == "deg"
        for name, pv in variables(pythonfmu).items():  # the same units as the pythonfmu FMU's table
            if pv.type == "Real" and name in V:
                assert (V[name].unit, V[name].displayUnit) == (pv.unit, pv.displayUnit), (key, name)
        assert int(V["hinges"].start) == 12 and V["hinges"].causality == "local"
        md = fmpy.read_model_description(str(path))
        deps = {u.variable.name: {d.name for d in (u.dependencies or [])} for u in md.outputs}
        assert deps["hub_z"] == deps["hub_v"] == set(), key  # no direct feedthrough
        assert "F_susp" in deps["hub_a"]
        # exactly the inputs with a non-zero feedthrough factor in the contact or the flight model
        nm = models["uni" if "uni" in key else "contact"]
        Ds = [nm.contact.D] + ([nm.flight.D] if nm.flight is not None else [])
        for i, name in enumerate(OUTPUTS):
            assert deps[name] == {INPUTS[j] for j in range(len(INPUTS)) if any(D[i, j] != 0 for D in Ds)}, name
        assert "z_road" in deps["contact_force"] and deps["contact_lost"] == deps["contact_force"]
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
        v = md.fmiVersion[0]
        assert {f"sources/fmi{v}.c", "sources/mew_core.h", "sources/model.h", f"sources/fmi{v}Functions.h"} <= names
        assert ("sources/buildDescription.xml" in names) == (v == "3")
        root = ET.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
        unit = root.find(".//Unit[@name='m/s']/DisplayUnit")
        assert unit is not None and float(unit.get("factor")) == pytest.approx(3.6)


def test_fmpy_cmake_build_compiles_the_shipped_sources(native, tmp_path):
    """A tool can rebuild the FMU elsewhere: fmpy's CMake build of sources/ (FMI 2: the SourceFiles of
    modelDescription.xml; FMI 3: buildDescription.xml) gives a binary that runs the same (1e-12 relative:
    another compiler run, other flags)."""
    import shutil


    if shutil.which("cmake") is None:
        pytest.skip("no cmake")
    for key in ("contact2", "contact3"):
        src = Path(native[key])
        unzipped, build = tmp_path / key, tmp_path / "build" / key
        build.mkdir(parents=True)
        with zipfile.ZipFile(src) as z:
            z.extractall(unzipped, [n for n in z.namelist() if not n.startswith("binaries/")])
        res = subprocess.run([PY, "-c", "import sys; from fmpy.build import build_platform_binary; "
                              "build_platform_binary(sys.argv[1], sys.argv[2])", str(unzipped), str(build)],
                             capture_output=True, text=True, timeout=600)
        assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
        rebuilt = tmp_path / f"rebuilt_{key}.fmu"
        with zipfile.ZipFile(rebuilt, "w") as z:
            for f in sorted(unzipped.rglob("*")):
                if f.is_file():
                    z.write(f, f.relative_to(unzipped).as_posix())
        assert any(n.startswith("binaries/") for n in zipfile.ZipFile(rebuilt).namelist())
        tab = table(bump_ramp, f_static_of(src))[:301]
        np.testing.assert_allclose(run_fmpy(rebuilt, tab), run_fmpy(src, tab), rtol=1e-12, atol=1e-9)


# ------------------------------------------------------------------------------------------ conformance
class Fmi2:
    """ctypes driver of an FMI 2.0 binary that records statuses and log messages."""

    def __init__(self, path: Path) -> None:
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        v, so, guid = _binary(path)
        self.lib = ctypes.CDLL(so)
        self.V = variables(path)
        self.messages: list[str] = []
        self.cb = fmi2CallbackFunctions()
        self.cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, st, cat, msg: self.messages.append(msg.decode()))
        self.lib.fmi2Instantiate.restype = ctypes.c_void_p
        self.c = ctypes.c_void_p(self.lib.fmi2Instantiate(b"t", 1, guid.encode(), b"", ctypes.byref(self.cb), 0, 0))
        assert self.c.value

    def vr(self, *names):
        return (ctypes.c_uint * len(names))(*[self.V[n].valueReference for n in names])

    def call(self, fn, *args) -> int:
        return getattr(self.lib, fn)(self.c, *args)

    def init(self) -> None:
        assert self.call("fmi2SetupExperiment", 0, ctypes.c_double(0), ctypes.c_double(0.0), 0, ctypes.c_double(0)) == 0
        assert self.call("fmi2EnterInitializationMode") == 0
        assert self.call("fmi2ExitInitializationMode") == 0

    def set(self, **values) -> int:
        vals = (ctypes.c_double * len(values))(*values.values())
        return self.call("fmi2SetReal", self.vr(*values), ctypes.c_size_t(len(values)), vals)

    def get(self, *names) -> list[float]:
        out = (ctypes.c_double * len(names))()
        assert self.call("fmi2GetReal", self.vr(*names), ctypes.c_size_t(len(names)), out) == 0
        return list(out)

    def step(self, t: float, h: float) -> int:
        return self.call("fmi2DoStep", ctypes.c_double(t), ctypes.c_double(h), 1)

    def last_successful_time(self) -> float:
        v = ctypes.c_double(-1.0)
        assert self.call("fmi2GetRealStatus", 2, ctypes.byref(v)) == 0  # fmi2LastSuccessfulTime
        return v.value

    def terminated(self) -> bool:
        v = ctypes.c_int(7)
        assert self.call("fmi2GetBooleanStatus", 3, ctypes.byref(v)) == 0  # fmi2Terminated
        return bool(v.value)

    def free(self) -> None:
        self.lib.fmi2FreeInstance(self.c)


def test_fmi2_state_machine_errors_and_discards(native):
    f = Fmi2(native["contact2"])
    # wrong state: Error with a message naming the call and the state; Reset recovers
    assert f.step(0.0, H) == 3 and "fmi2DoStep must not be called in state Instantiated" in f.messages[-1]
    assert f.call("fmi2Reset") == 0
    f.init()
    assert f.call("fmi2SetupExperiment", 0, ctypes.c_double(0), ctypes.c_double(0), 0, ctypes.c_double(0)) == 3
    assert f.call("fmi2Reset") == 0
    f.init()
    # outputs and constants cannot be set; unknown value references are errors
    assert f.set(hub_z=1.0) == 3 and "hub_z" in f.messages[-1] and "not an input" in f.messages[-1]
    assert f.call("fmi2Reset") == 0
    f.init()
    bad = (ctypes.c_uint * 1)(9999)
    out = (ctypes.c_double * 1)()
    assert f.call("fmi2GetReal", bad, ctypes.c_size_t(1), out) == 3 and "9999" in f.messages[-1]
    assert f.call("fmi2Reset") == 0
    f.init()
    # Discard (NaN input) does not terminate; lastSuccessfulTime is right; the run continues
    f0 = f.get("F_susp")[0]
    for k in range(5):
        assert f.step(k * H, H) == 0
    y5 = f.get("hub_z", "contact_force")
    assert f.set(z_road=float("nan")) == 0
    assert f.step(5 * H, H) == 2 and "z_road" in f.messages[-1]
    assert not f.terminated() and f.last_successful_time() == pytest.approx(5 * H, abs=1e-15)
    assert f.get("contact_force") == [y5[1]]
    assert f.set(z_road=0.0) == 0 and f.step(5 * H, H) == 0 and f.last_successful_time() == pytest.approx(6 * H)
    # outside the validity band (a 5 cm road step deflects the pinned ring beyond 30 mm) is a Discard too;
    # contact loss of a bilateral build is not (discard_on_contact_loss false, the pythonfmu FMU's default):
    # the linear contact holds in tension and contact_lost is true while the force is negative
    assert f.set(z_road=0.05) == 0 and f.step(6 * H, H) == 2 and "outside its validity band" in f.messages[-1]
    assert f.set(z_road=0.0) == 0
    assert f.set(F_susp=f0 - 2e4) == 0 and f.step(6 * H, 0.1) == 0 and f.get("contact_force")[0] < 0.0
    lost = (ctypes.c_int * 1)()
    vr_lost = (ctypes.c_uint * 1)(int(f.V["contact_lost"].valueReference))
    assert f.call("fmi2GetBoolean", vr_lost, ctypes.c_size_t(1), lost) == 0 and lost[0] == 1
    assert f.set(F_susp=f0) == 0 and f.step(6 * H + 0.1, H) == 0
    assert f.call("fmi2Terminate") == 0
    assert f.step(7 * H + 0.1, H) == 3 and "Terminated" in f.messages[-1]
    # initialisation failure is an Error, not OK
    assert f.call("fmi2Reset") == 0
    assert f.call("fmi2SetupExperiment", 0, ctypes.c_double(0), ctypes.c_double(0), 0, ctypes.c_double(0)) == 0
    assert f.call("fmi2EnterInitializationMode") == 0
    assert f.set(z_road=5.0) == 0
    assert f.call("fmi2ExitInitializationMode") == 3 and "z_road" in f.messages[-1]
    f.free()


def test_bilateral_contact_loss_is_a_discard_when_built_so(tmp_path):
    """A bilateral build with discard_on_contact_loss = true returns Discard for a step in which the contact
    force reaches zero (message naming contact_force), commits nothing and stays at lastSuccessfulTime."""
    from fmu_src.native.build import build_native_fmus

    f = Fmi2(build_native_fmus(tmp_path, _params(discard_on_contact_loss=True), versions=(2,))[0])
    f.init()
    f0 = f.get("F_susp")[0]
    assert f.step(0.0, H) == 0
    before = f.get("hub_z", "contact_force")
    assert f.set(F_susp=f0 - 2e4) == 0 and f.step(H, 0.1) == 2 and "contact_force" in f.messages[-1]
    assert not f.terminated() and f.last_successful_time() == pytest.approx(H, abs=1e-15)
    assert f.set(F_susp=f0) == 0 and f.get("hub_z", "contact_force") == before
    assert f.step(H, H) == 0
    f.free()


def _logged_run(path: Path, tab: np.ndarray, logging_from: int | None) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Outputs and contact_lost after every step of ``tab`` through fmi2 (ctypes), with fmi2SetDebugLogging
    on from step ``logging_from`` (None: never), and the messages logged."""
    f = Fmi2(path)
    f.init()
    names = [n for n in OUTPUTS if n != "contact_lost"]
    lost_vr, lost = f.vr("contact_lost"), (ctypes.c_int * 1)()
    ys, ls = [], []
    for k in range(len(tab) - 1):
        if k == logging_from:
            assert f.call("fmi2SetDebugLogging", 1, ctypes.c_size_t(0), None) == 0
        assert f.set(**dict(zip(INPUTS, tab[k, 1:]))) == 0
        assert f.step(tab[k, 0], tab[k + 1, 0] - tab[k, 0]) == 0
        ys.append(f.get(*names))
        assert f.call("fmi2GetBoolean", lost_vr, ctypes.c_size_t(1), lost) == 0
        ls.append(lost[0])
    f.free()
    return np.array(ys), np.array(ls, dtype=bool), f.messages


def test_pinned_and_bilateral_steps_without_logging_skip_the_search_and_change_nothing(native, tmp_path):
    """Pinned (default build) and bilateral (tread 5e5 N/m) wheels without discard_on_contact_loss: with
    logging off a step skips the contact-event search (the model is the same on both sides of the sign
    change) and takes contact_lost from the end-of-step contact force. On the launch scenario (the contact
    force turns negative and back many times, inside steps too) the outputs equal those of the searched
    steps (logging on from the start, or switched on mid-run at the drop) within 1e-12 of each output's
    largest magnitude (measured 1e-13..2e-13: a step split at the located instant only rounds differently),
    contact_lost is the same at every step and is exactly the sign of the end-of-step contact force."""
    from fmu_src.native.build import build_native_fmus

    builds = {"pinned": native["contact2"],
              "bilateral": build_native_fmus(tmp_path, _params(tread_stiffness=5e5, tread_damping=200.0),
                                             versions=(2,))[0]}
    jf = [n for n in OUTPUTS if n != "contact_lost"].index("contact_force")
    for key, path in builds.items():
        tab = table(launch, f_static_of(path))
        y_off, lost_off, msg_off = _logged_run(path, tab, None)
        y_on, lost_on, msg_on = _logged_run(path, tab, 0)
        y_mid, lost_mid, _ = _logged_run(path, tab, 500)
        assert 50 < lost_off.sum() < len(lost_off) - 50, key  # the scenario does lose and regain contact
        assert any("contact force negative at t=" in m for m in msg_on) and not msg_off, key  # the search ran
        for y, lost in ((y_on, lost_on), (y_mid, lost_mid)):
            assert rel_err(y_off, y).max() < 1e-12, (key, rel_err(y_off, y))
            np.testing.assert_array_equal(lost_off, lost, err_msg=key)
        np.testing.assert_array_equal(lost_off, y_off[:, jf] < 0.0, err_msg=key)


def test_fmi2_state_get_set_serialise_and_reset(native):
    f, g = Fmi2(native["uni2"]), Fmi2(native["uni2"])
    f.init()
    g.init()
    f0 = f.get("F_susp")[0]
    tab = table(launch, f0)

    def run(inst, k0, k1):
        rows = []
        for k in range(k0, k1):
            inst.set(**dict(zip(INPUTS, tab[k, 1:])))
            assert inst.step(tab[k, 0], H) == 0
            rows.append(inst.get(*OUTPUTS))
        return np.array(rows)

    run(f, 0, 130)
    state = ctypes.c_void_p()
    assert f.call("fmi2GetFMUstate", ctypes.byref(state)) == 0
    first = run(f, 130, 300)  # take-offs and touch-downs in here
    assert f.call("fmi2SetFMUstate", state) == 0
    np.testing.assert_array_equal(run(f, 130, 300), first)
    size = ctypes.c_size_t()
    assert f.call("fmi2SerializedFMUstateSize", state, ctypes.byref(size)) == 0
    blob = (ctypes.c_char * size.value)()
    assert f.call("fmi2SerializeFMUstate", state, blob, size) == 0
    other = ctypes.c_void_p()
    assert g.call("fmi2DeSerializeFMUstate", blob, size, ctypes.byref(other)) == 0
    assert g.call("fmi2SetFMUstate", other) == 0
    np.testing.assert_array_equal(run(g, 130, 300), first)
    assert f.call("fmi2Reset") == 0
    f.init()
    np.testing.assert_array_equal(f.get(*OUTPUTS), run_fmpy(native["uni2"], tab[:1])[0])  # back at rest
    f.free()
    g.free()


def test_fmi3_state_machine_discard_and_state(native):
    from fmpy.fmi3 import fmi3LogMessageCallback

    v, so, token = _binary(native["contact3"])
    lib = ctypes.CDLL(so)
    V = variables(native["contact3"])
    messages: list[str] = []
    cb = fmi3LogMessageCallback(lambda env, st, cat, msg: messages.append(msg.decode()))
    lib.fmi3InstantiateCoSimulation.restype = ctypes.c_void_p
    c = ctypes.c_void_p(lib.fmi3InstantiateCoSimulation(b"t", token.encode(), b"", False, False, False, False, None,
                                                        ctypes.c_size_t(0), None, cb, None))
    assert c.value
    b = [ctypes.c_bool() for _ in range(3)]
    last = ctypes.c_double(-1)

    def step(t, h):
        return lib.fmi3DoStep(c, ctypes.c_double(t), ctypes.c_double(h), True, *[ctypes.byref(x) for x in b],
                              ctypes.byref(last))

    def vrs(*names):
        return (ctypes.c_uint * len(names))(*[V[n].valueReference for n in names])

    assert step(0.0, H) == 3 and "fmi3DoStep must not be called in state Instantiated" in messages[-1]
    assert lib.fmi3Reset(c) == 0
    assert lib.fmi3EnterInitializationMode(c, False, ctypes.c_double(0), ctypes.c_double(0), False,
                                           ctypes.c_double(0)) == 0
    assert lib.fmi3ExitInitializationMode(c) == 0
    assert step(0.0, H) == 0 and last.value == pytest.approx(H)
    nan = (ctypes.c_double * 1)(float("nan"))
    assert lib.fmi3SetFloat64(c, vrs("z_road_dot"), ctypes.c_size_t(1), nan, ctypes.c_size_t(1)) == 0
    assert step(H, H) == 2 and last.value == pytest.approx(H) and not b[1].value and "z_road_dot" in messages[-1]
    zero = (ctypes.c_double * 1)(0.0)
    assert lib.fmi3SetFloat64(c, vrs("z_road_dot"), ctypes.c_size_t(1), zero, ctypes.c_size_t(1)) == 0
    assert step(H, H) == 0 and last.value == pytest.approx(2 * H)
    state = ctypes.c_void_p()
    assert lib.fmi3GetFMUState(c, ctypes.byref(state)) == 0
    out = (ctypes.c_double * 2)()
    road = (ctypes.c_double * 1)(0.0005)
    assert lib.fmi3SetFloat64(c, vrs("z_road"), ctypes.c_size_t(1), road, ctypes.c_size_t(1)) == 0
    assert step(2 * H, 0.01) == 0
    assert lib.fmi3GetFloat64(c, vrs("hub_z", "contact_force"), ctypes.c_size_t(2), out, ctypes.c_size_t(2)) == 0
    first = list(out)
    assert lib.fmi3SetFMUState(c, state) == 0
    assert lib.fmi3SetFloat64(c, vrs("z_road"), ctypes.c_size_t(1), road, ctypes.c_size_t(1)) == 0
    assert step(2 * H, 0.01) == 0
    assert lib.fmi3GetFloat64(c, vrs("hub_z", "contact_force"), ctypes.c_size_t(2), out, ctypes.c_size_t(2)) == 0
    assert list(out) == first and abs(first[0]) > 1e-6
    size = ctypes.c_size_t()
    assert lib.fmi3SerializedFMUStateSize(c, state, ctypes.byref(size)) == 0
    blob = (ctypes.c_char * size.value)()
    assert lib.fmi3SerializeFMUState(c, state, blob, size) == 0
    other = ctypes.c_void_p()
    assert lib.fmi3DeserializeFMUState(c, blob, size, ctypes.byref(other)) == 0
    assert lib.fmi3SetFMUState(c, other) == 0
    assert lib.fmi3SetFloat64(c, vrs("z_road"), ctypes.c_size_t(1), road, ctypes.c_size_t(1)) == 0
    assert step(2 * H, 0.01) == 0
    assert lib.fmi3GetFloat64(c, vrs("hub_z", "contact_force"), ctypes.c_size_t(2), out, ctypes.c_size_t(2)) == 0
    assert list(out) == first  # the serialised state restores bit for bit
    lib.fmi3FreeFMUState(c, ctypes.byref(other))
    bad = (ctypes.c_uint * 1)(4242)
    assert lib.fmi3GetFloat64(c, bad, ctypes.c_size_t(1), out, ctypes.c_size_t(1)) == 3 and "4242" in messages[-1]
    assert lib.fmi3Reset(c) == 0
    lib.fmi3FreeFMUState(c, ctypes.byref(state))
    lib.fmi3FreeInstance(c)


# ------------------------------------------------------------------------------------------ hosts
def _write_inputs(path: Path, tab: np.ndarray, header: bool) -> None:
    with path.open("w") as f:
        if header:
            f.write("time," + ",".join(INPUTS) + "\n")
        for row in tab:
            f.write(",".join(repr(float(x)) for x in row) + "\n")


def _scenario(key: str):
    return launch if key.startswith("uni") else bump_ramp


def test_c_host_and_fmusim_run_every_native_fmu_20_times(native, c_host, fmusim, tmp_path):
    """No environment variables (env -i): 20 of 20 runs exit 0 in each host and match fmpy to 1e-9
    relative (the same C code: the C host to the last bits bar the input CSV's round trip, fmusim to its
    16 printed digits)."""
    for key, path in native.items():
        tab = table(_scenario(key), f_static_of(path))
        want = run_fmpy(path, tab)
        scale = np.abs(want).max(axis=0)
        v, so, guid = _binary(path)
        V = variables(path)
        vin = ",".join(str(V[n].valueReference) for n in INPUTS)
        vout = ",".join(str(V[n].valueReference) for n in OUTPUTS)
        csv_host, csv_sim = tmp_path / f"{key}_host.csv", tmp_path / f"{key}_sim.csv"
        _write_inputs(csv_host, tab, header=False)
        _write_inputs(csv_sim, tab, header=True)
        for run in range(20):
            res = subprocess.run([str(c_host), "run", v, so, guid, str(csv_host), vin, vout], env={},
                                 capture_output=True, text=True, timeout=60)
            assert res.returncode == 0, (key, run, res.stderr)
            got = np.loadtxt(res.stdout.splitlines(), delimiter=",")
            assert np.all(np.abs(got - want).max(axis=0) <= 1e-9 * scale), key
            out = tmp_path / f"{key}_out.csv"
            res = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "1", "--output-interval",
                                  "0.001", "--input-file", str(csv_sim), "--output-file", str(out), str(path)], env={},
                                 capture_output=True, text=True, timeout=60)
            assert res.returncode == 0, (key, run, res.stdout, res.stderr)
            sim = np.genfromtxt(out, delimiter=",", names=True)
            assert len(sim) == N_STEPS + 1
            got = np.column_stack([sim[n] for n in OUTPUTS])
            assert np.all(np.abs(got - want).max(axis=0) <= 1e-9 * scale), (key, np.abs(got - want).max(axis=0))


def test_ride_study_case_through_the_native_fmu_equals_the_pythonfmu_fmu(pythonfmu, tmp_path):
    """One short ride case (12 hinges, unilateral tread, ISO class C at 60 km/h, 1.5 s at 1 ms) through
    vehicle.master.cosimulate on the native FMU (vehicle.slaves.NativeWheel.for_parameters: built for the
    case's parameters, cached by them) gives the ride metrics (vehicle.study.case_metrics) of the same case
    through the pythonfmu FMU (vehicle.study.run_case) within 1e-6 relative (the wheels agree to ~1e-10;
    the metrics are sums and maxima of those samples), contact-loss event counts equal. A second
    for_parameters with the same parameters reuses the cached build (no rebuild)."""
    from vehicle.master import cosimulate
    from vehicle.slaves import NativeWheel, native_wheel_fmu
    from vehicle.study import RideCase, case_metrics, case_road, run_case

    case = RideCase(hinges=12, speed_kmh=60.0, road_class="C", seed=2, duration_s=1.5, discard_s=0.5)
    want = run_case(case, pythonfmu).row
    from mew.params import paper_wheel

    wp = paper_wheel(case.hinges)
    load = case.car.static_load(wp.hub_mass, wp.ring_mass)
    kw = dict(hub_mass=wp.hub_mass, n_modes=case.n_modes, unilateral=case.unilateral,
              tread_stiffness=case.tread_stiffness, tread_damping=case.tread_damping,
              discard_on_contact_loss=False)
    with NativeWheel.for_parameters(case.hinges, load, case.speed_kmh, build_dir=tmp_path, **kw) as wheel:
        got = case_metrics(case, cosimulate(case.car, wheel, case_road(case), case.speed_kmh, case.duration_s,
                                            case.dt))
    fmu = native_wheel_fmu(case.hinges, load, case.speed_kmh, build_dir=tmp_path, **kw)
    mtime = fmu.stat().st_mtime_ns
    NativeWheel.for_parameters(case.hinges, load, case.speed_kmh, build_dir=tmp_path, **kw).close()
    # cached, one build (one build folder; its lock file beside it, vehicle.slaves.native_wheel_fmu)
    assert fmu.stat().st_mtime_ns == mtime and len([p for p in tmp_path.iterdir() if p.is_dir()]) == 1
    assert want["awk_rms"] > 0.1 and want["dlc"] > 0.05  # the road shakes the car and loads the wheel
    assert set(want) - set(got) == {"wall_s"}
    for key, a in got.items():
        b = want[key]
        if isinstance(b, float):
            assert abs(a - b) <= 1e-6 * abs(b), (key, a, b)
        else:
            assert a == b, (key, a, b)


def test_libcosimpy_runs_the_fmi2_fmus(native):
    """libcosimpy (FMI 2.0) runs both FMI 2 builds 1 s at 1 ms with a 1 mm road step and matches fmpy."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    for key in ("contact2", "uni2"):
        V = variables(native[key])
        f0 = f_static_of(native[key])
        execution = CosimExecution.from_step_size(step_size=1_000_000)
        index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(native[key]), instance_name=key))
        observer, manipulator = CosimObserver.create_last_value(), CosimManipulator.create_override()
        assert execution.add_observer(observer) and execution.add_manipulator(manipulator)
        out_vr = [V[n].valueReference for n in OUTPUTS]
        rows = []
        for k in range(N_STEPS):
            if k == 100:
                assert manipulator.slave_real_values(index, [V["z_road"].valueReference], [0.001])
            assert execution.step(1)
            rows.append(observer.last_real_values(index, out_vr))
        t = np.arange(N_STEPS + 1) * H
        tab = np.column_stack([t, np.full_like(t, f0), np.where(t >= 0.1 - 1e-12, 0.001, 0.0), 0 * t, 0 * t])
        want = run_fmpy(native[key], tab)[1:]
        np.testing.assert_allclose(np.array(rows), want, rtol=0, atol=1e-9 * np.abs(want).max())


# ------------------------------------------------------------------------------------------ bad input
def _cli(args: list[str], **env) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "mew.cli", *args], capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **env})


def test_bad_build_input_is_one_line_exit_2_and_writes_nothing(tmp_path):
    out = tmp_path / "dist"
    for args, env, word in (
        (["--param", "load_n=-5"], {}, "load_n"),
        (["--param", "nonsense=1"], {}, "nonsense"),
        (["--param", "hinges=many"], {}, "hinges"),
        (["--param", "unilateral=true"], {}, "tread_stiffness"),
        ([], {"CC": "/nonexistent/cc"}, "C compiler"),
        ([], {"CC": "false"}, "compiler failed"),
    ):
        res = _cli(["fmu", "build", "--native", "-o", str(out), *args], **env)
        assert res.returncode == 2, (args, res.stderr)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and word in lines[0] and "Traceback" not in res.stderr, res.stderr
        assert not out.exists() or not any(out.iterdir())
    # through mew/io/safe.py like the pythonfmu build: a foreign file where an FMU goes is refused (and
    # kept), --force replaces it
    out.mkdir(exist_ok=True)
    foreign = out / "MEWWheelNative2.fmu"
    foreign.write_text("not an FMU")
    res = _cli(["fmu", "build", "--native", "-o", str(out)])
    assert res.returncode == 2 and "not a result" in res.stderr and len(res.stderr.strip().splitlines()) == 1, \
        res.stderr
    assert foreign.read_text() == "not an FMU" and not (out / "MEWWheelNative3.fmu").exists()
    res = _cli(["fmu", "build", "--native", "-o", str(out), "--force"])
    assert res.returncode == 0, res.stderr
    assert zipfile.is_zipfile(foreign) and zipfile.is_zipfile(out / "MEWWheelNative3.fmu")
