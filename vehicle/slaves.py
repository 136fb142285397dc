"""The wheel as seen by the quarter-car master: one small interface, two implementations.

The master (:mod:`vehicle.master`) talks to the wheel only through :class:`WheelSlave`:

* ``set_inputs(f_susp, z_road, z_road_dot, z_road_ddot, z_road_dddot=0, f_susp_dot=0)``: the inputs of
  the next step at its start; over the step the wheel feels the cubic road
  ``z + z' s + z'' s^2/2 + z_dddot s^3/6`` and the force ``F_susp + F_susp_dot s`` they describe;
  a wheel whose ``input_derivatives`` attribute is missing or false takes the first four only (the
  master then gives it the quadratic road and the held force);
* ``do_step(t, dt)``: advance from ``t`` to ``t + dt`` [s]; a rejected step raises :class:`StepRejected`;
* ``outputs()``: the outputs at the current time as a float array in the order of :data:`OUTPUTS`.

Variables (the wheel FMU's, ``fmu_src/MEWWheel.py``; SI units, heights up positive):

inputs   F_susp [N]        force of the suspension ON the hub, positive DOWNWARD, total (not a
                           perturbation): at static equilibrium ``load_n - (hub_mass + ring_mass) g``
         z_road [m], z_road_dot [m/s], z_road_ddot [m/s^2]   road under the contact point
outputs  hub_z [m], hub_v [m/s], hub_a [m/s^2]   hub motion about its static equilibrium
         contact_force [N]  total upward contact force (= load_n at rest)
         contact_lost [-]   1.0 when the contact force went negative (unilateral wheel in flight)
         w_0, w_90, w_180, w_270 [m]   radial ring deflections

:class:`FmuWheel` is the real thing: the wheel FMU loaded with fmpy (``FMU2Slave``), extracted into a
private temporary directory (so every process or case has its own copy), value references looked up
once, inputs and outputs moved with preallocated ctypes arrays (one ``fmi2SetReal``, one
``fmi2DoStep``, one ``fmi2GetReal`` and one ``fmi2GetBoolean`` per step).

:class:`StateSpaceWheel` is an equivalent pure-Python stand-in built from
:func:`mew.wheel.loaded_wheel` and discretised exactly with a zero-order hold of the inputs and the
FMU's road chain (the road inside a step advances with its held velocity and acceleration,
``fmu_src.wheel_pair``), for tests and for checking the FMU itself; it is bilateral only (a negative contact force rejects the step, like the
FMU with ``unilateral = false``).
"""

from __future__ import annotations

import atexit
import ctypes
import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol, Self, runtime_checkable

import numpy as np
from scipy.linalg import expm

from mew.errors import MewInputError
from mew.params import WheelParams, paper_wheel
from vehicle.quarter_car import check_number

G = 9.81
#: Names of the wheel's outputs in the order :meth:`WheelSlave.outputs` returns them.
OUTPUTS: tuple[str, ...] = (
    "hub_z", "hub_v", "hub_a", "contact_force", "contact_lost", "w_0", "w_90", "w_180", "w_270",
)
#: Names of the wheel's inputs in the order :meth:`WheelSlave.set_inputs` takes them.
INPUTS: tuple[str, ...] = ("F_susp", "z_road", "z_road_dot", "z_road_ddot")
#: The optional input derivatives, after :data:`INPUTS` (:meth:`WheelSlave.set_inputs` keywords): the road's
#: third derivative [m/s^3] and the rate of F_susp [N/s] (inside a step the wheel feels the cubic road and
#: the linear force they describe; ``fmu_src.wheel_pair``). An FMU without them ignores them.
INPUT_DERIVATIVES: tuple[str, ...] = ("z_road_dddot", "F_susp_dot")
I_HUB_Z, I_HUB_V, I_HUB_A, I_CONTACT, I_LOST = 0, 1, 2, 3, 4


class StepRejected(RuntimeError):
    """The wheel refused a step (fmi2Discard or worse); ``messages`` holds what it logged."""

    def __init__(self, message: str, messages: Sequence[str] = ()) -> None:
        self.messages = list(messages)
        super().__init__(message + (": " + " | ".join(self.messages) if self.messages else ""))


@runtime_checkable
class WheelSlave(Protocol):
    """What the master needs from a wheel (see the module docstring for the variables)."""

    load_n: float
    hub_mass: float
    ring_mass: float

    def set_inputs(self, f_susp: float, z_road: float, z_road_dot: float, z_road_ddot: float,
                   z_road_dddot: float = 0.0, f_susp_dot: float = 0.0) -> None:
        """Inputs for the next step [N, m, m/s, m/s^2, m/s^3, N/s] at its start (module docstring)."""

    def do_step(self, t: float, dt: float) -> None:
        """Advance from ``t`` to ``t + dt`` [s]; raise :class:`StepRejected` if refused."""

    def outputs(self) -> np.ndarray:
        """Outputs at the current time in the order of :data:`OUTPUTS` (contact_lost as 0.0/1.0)."""

    def close(self) -> None:
        """Release the wheel (terminate, free, delete temporary files). Idempotent."""


def static_suspension_force(load_n: float, hub_mass: float, ring_mass: float) -> float:
    """F_susp [N] at static equilibrium: the load minus the wheel's own weight (hub + ring) [N]."""
    return load_n - (hub_mass + ring_mass) * G


# --------------------------------------------------------------------------------------------------
# pure-Python stand-in
# --------------------------------------------------------------------------------------------------
class StateSpaceWheel:
    """The wheel's reduced state space (``mew.wheel.loaded_wheel``) advanced with an exact ZOH.

    Same variables and conventions as the FMU (module docstring). ``params`` [WheelParams] (its
    ``hub_mass`` is the hub's), ``load_n`` [N] static contact load, ``speed_kmh`` [km/h], ``n_modes``
    fixed-interface modes kept. The discrete matrices are cached per step size.
    """

    def __init__(self, params: WheelParams, load_n: float, speed_kmh: float = 0.0, *, n_modes: int = 20,
                 tread_stiffness: float = 0.0, tread_damping: float = 0.0) -> None:
        from mew.wheel import loaded_wheel

        self.params = params
        self.load_n = check_number("load_n", load_n, positive=True)
        self.speed_kmh = check_number("speed_kmh", speed_kmh, non_negative=True)
        self.hub_mass = float(params.hub_mass)
        self.ring_mass = float(params.ring_mass)
        ss = loaded_wheel(params, self.load_n, self.speed_kmh, n_modes=n_modes, tread_stiffness=tread_stiffness,
                          tread_damping=tread_damping).ss
        names = list(ss.output_labels)
        order = [names.index(n) for n in ("hub_z", "hub_v", "hub_a", "contact_force")]
        order += [names.index(n) for n in OUTPUTS[5:]]
        A, B = np.asarray(ss.A, dtype=float), np.asarray(ss.B, dtype=float)
        C, D = np.asarray(ss.C, dtype=float)[order], np.asarray(ss.D, dtype=float)[order]
        # the road and force chains of the wheel FMU (fmu_src.wheel_pair): states zeta, zeta_v, zeta_a, phi_F
        # after the wheel's; inside a step the wheel feels z + zeta, z' + zeta_v, z'' + zeta_a and the
        # upward force perturbation u_0 - phi_F, with zeta' = z' + zeta_v, zeta_v' = z'' + zeta_a,
        # zeta_a' = z_dddot and phi_F' = F_susp_dot; u = [f_static - F_susp, z, z', z'', z_dddot, F_susp_dot]
        nw = A.shape[0]
        self._A = np.zeros((nw + 4, nw + 4))
        self._A[:nw, :nw] = A
        self._A[:nw, nw:nw + 3] = B[:, 1:4]
        self._A[:nw, nw + 3] = -B[:, 0]
        self._A[nw, nw + 1] = self._A[nw + 1, nw + 2] = 1.0
        self._B = np.zeros((nw + 4, 6))
        self._B[:nw, :4] = B
        self._B[nw, 2] = self._B[nw + 1, 3] = self._B[nw + 2, 4] = self._B[nw + 3, 5] = 1.0
        self._C = np.hstack([C, D[:, 1:4], -D[:, :1]])
        self._D = np.hstack([D, np.zeros((D.shape[0], 2))])
        self._road = slice(nw, nw + 3)
        self._force = nw + 3
        self.input_derivatives = True
        self.n_states = nw + 4
        self._x = np.zeros(self.n_states)
        self._u = np.zeros(6)
        self._f_static = static_suspension_force(self.load_n, self.hub_mass, self.ring_mass)
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._y = self._update_outputs(self._x, self._u)
        self._fresh = True

    def set_inputs(self, f_susp: float, z_road: float, z_road_dot: float, z_road_ddot: float,
                   z_road_dddot: float = 0.0, f_susp_dot: float = 0.0) -> None:
        """Inputs of the next step (see module docstring); F_susp converted to the upward perturbation."""
        self._u[0] = self._f_static - f_susp
        self._u[1] = z_road
        self._u[2] = z_road_dot
        self._u[3] = z_road_ddot
        self._u[4] = z_road_dddot
        self._u[5] = f_susp_dot
        self._x[self._road] = 0.0  # the road and force chains restart from the values just set
        self._x[self._force] = 0.0
        self._fresh = False

    def _discrete(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        got = self._cache.get(dt)
        if got is None:
            n, m = self._B.shape
            M = np.zeros((n + m, n + m))
            M[:n, :n] = self._A
            M[:n, n:] = self._B
            E = expm(M * dt)
            got = (E[:n, :n].copy(), E[:n, n:].copy())
            self._cache[dt] = got
        return got

    def _update_outputs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        y = np.empty(len(OUTPUTS))
        lin = self._C @ x + self._D @ u
        y[:4] = lin[:4]
        y[I_CONTACT] += self.load_n
        y[I_LOST] = 1.0 if y[I_CONTACT] < 0 else 0.0
        y[5:] = lin[4:]
        return y

    def do_step(self, t: float, dt: float) -> None:
        """Exact ZOH step; a non-finite input or a negative contact force rejects it (state kept)."""
        if not (dt > 0 and math.isfinite(dt)):
            raise StepRejected(f"step size {dt!r} s at t = {t:g} s must be finite and positive")
        if not np.all(np.isfinite(self._u)):
            raise StepRejected(f"non-finite input at t = {t:g} s: {self._u.tolist()}")
        Ad, Bd = self._discrete(float(dt))
        x = Ad @ self._x + Bd @ self._u
        y = self._update_outputs(x, self._u)
        if y[I_CONTACT] < 0:
            raise StepRejected(f"contact force would go negative ({y[I_CONTACT]:.1f} N) at t = {t + dt:.6g} s")
        self._x, self._y = x, y
        self._fresh = True

    def outputs(self) -> np.ndarray:
        """Outputs at the current time with the present inputs (order of :data:`OUTPUTS`)."""
        if not self._fresh:
            self._y = self._update_outputs(self._x, self._u)
            self._fresh = True
        return self._y.copy()

    def hub_motion(self) -> tuple[float, float]:
        """hub_z [m], hub_v [m/s] now."""
        y = self.outputs()
        return float(y[I_HUB_Z]), float(y[I_HUB_V])

    def close(self) -> None:
        """Nothing to release."""


# --------------------------------------------------------------------------------------------------
# the wheel FMU through fmpy
# --------------------------------------------------------------------------------------------------
_EXTRACTED: dict[tuple[str, int, float], str] = {}


def _remove_extracted() -> None:
    for d in _EXTRACTED.values():
        shutil.rmtree(d, ignore_errors=True)
    _EXTRACTED.clear()


atexit.register(_remove_extracted)


def extracted_fmu(fmu_path: str | Path) -> str:
    """This process's private extraction of ``fmu_path`` (``fmpy.extract`` into a temp dir), cached.

    Keyed by (path, process id, modification time): a rebuilt FMU or a forked worker gets a new copy.
    """
    from fmpy import extract

    path = Path(fmu_path).resolve()
    key = (str(path), os.getpid(), path.stat().st_mtime)
    d = _EXTRACTED.get(key)
    if d is None or not Path(d).is_dir():
        d = tempfile.mkdtemp(prefix=f"mew_fmu_{os.getpid()}_")
        extract(str(path), unzipdir=d)
        _EXTRACTED[key] = d
    return d


class _FmuInstance:
    """``close()`` and the context-manager protocol of a wheel slave holding an fmpy instance ``_fmu``."""

    _fmu: object | None

    def close(self) -> None:
        """Terminate and free the instance (the process's extracted copy stays for the next one)."""
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            try:
                fmu.terminate()
            except Exception:  # noqa: BLE001 - a failed instance may refuse terminate; still free it
                pass
            try:
                fmu.freeInstance()
            except Exception:  # noqa: BLE001
                pass

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FmuWheel(_FmuInstance):
    """The wheel FMU (FMI 2.0 co-simulation) through fmpy's ``FMU2Slave``.

    ``fmu_path`` the ``.fmu`` file; ``hinges`` hinge count; ``load_n`` [N] static contact load;
    ``speed_kmh`` [km/h]; ``hub_mass`` [kg]; ``n_modes`` modes kept; ``unilateral`` switch to flight
    on contact loss instead of rejecting the step; ``tread_stiffness`` [N/m], ``tread_damping``
    [N s/m] the tread spring between ring and road (0 = ring pinned; unilateral needs > 0);
    ``hinge_model`` 1: discrete hinges passing the contact; ``extra_params``
    further FMU parameters by name (e.g. ``k_r``, ``table4_damping``);
    ``discard_on_contact_loss`` false lets a bilateral wheel hold in tension (the paper's linear
    model; contact_lost then flags a negative contact force). The FMU is extracted once per process into a
    private temporary directory (:func:`extracted_fmu`, removed at process exit), so every worker
    process loads its own copy; pythonfmu keeps the slave module imported for the life of the
    process, so the copy must outlive each instance. The ring
    mass, which the FMU does not report, is ``mew.params.paper_wheel(hinges).ring_mass``.

    Raises :class:`MewInputError` when the FMU is missing, lacks a variable of the interface, or
    refuses the parameters at initialisation.
    """

    PARAMETERS = ("hinges", "load_n", "speed_kmh", "hub_mass", "n_modes", "unilateral")

    def __init__(self, fmu_path: str | Path, hinges: int, load_n: float, speed_kmh: float = 0.0, *,
                 hub_mass: float = 20.0, n_modes: int = 20, unilateral: bool = False,
                 tread_stiffness: float = 0.0, tread_damping: float = 0.0, discard_on_contact_loss: bool = True,
                 instance_name: str = "wheel", hinge_model: int = 0,
                 extra_params: dict[str, float | bool] | None = None) -> None:
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        path = Path(fmu_path)
        if not path.is_file():
            raise MewInputError("no such FMU file (build it with `mew fmu build`)", where=str(path))
        self.load_n = check_number("load_n", load_n, positive=True)
        self.speed_kmh = check_number("speed_kmh", speed_kmh, non_negative=True)
        self.hub_mass = check_number("hub_mass", hub_mass, positive=True)
        self.ring_mass = float(paper_wheel(int(hinges)).ring_mass)
        self.messages: list[str] = []
        self._fmu = None
        try:
            try:
                md = read_model_description(str(path))
            except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exception/ValidationError/BadZipFile
                raise MewInputError(f"not a readable FMU ({exc})", where=str(path)) from None
            vars_ = {v.name: v for v in md.modelVariables}
            missing = [n for n in (*self.PARAMETERS, *INPUTS, *OUTPUTS) if n not in vars_]
            if missing:
                raise MewInputError(f"the FMU lacks variable(s) {', '.join(missing)}", where=str(path))
            self._tmp = extracted_fmu(path)

            def _log(env, instance, status, category, message) -> None:  # noqa: ANN001
                text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
                self.messages.append(text)

            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = fmi2CallbackLoggerTYPE(_log)
            from fmpy import calloc, free
            from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE

            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._tmp,
                            modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
            fmu.instantiate(loggingOn=True, callbacks=self._callbacks)
            self._fmu = fmu
            vr = {n: vars_[n].valueReference for n in vars_}
            f_static = static_suspension_force(self.load_n, self.hub_mass, self.ring_mass)
            try:
                fmu.setupExperiment(startTime=0.0)
                fmu.enterInitializationMode()
                fmu.setInteger([vr["hinges"], vr["n_modes"]], [int(hinges), int(n_modes)])
                # the FMU parameter speed_kmh is in m/s (SI, display unit km/h)
                fmu.setReal([vr["load_n"], vr["speed_kmh"], vr["hub_mass"]],
                            [self.load_n, self.speed_kmh / 3.6, self.hub_mass])
                fmu.setBoolean([vr["unilateral"]], [bool(unilateral)])
                if "tread_stiffness" in vr:
                    fmu.setReal([vr["tread_stiffness"], vr["tread_damping"]],
                                [float(tread_stiffness), float(tread_damping)])
                if "discard_on_contact_loss" in vr:
                    fmu.setBoolean([vr["discard_on_contact_loss"]], [bool(discard_on_contact_loss)])
                elif not discard_on_contact_loss and not unilateral:
                    raise MewInputError("this FMU has no discard_on_contact_loss parameter: its bilateral wheel "
                                        "cannot hold in tension", where=str(path))
                if hinge_model or extra_params:  # hinge_model 1: discrete hinges passing (FMU parameter)
                    for name in ["hinge_model"] * bool(hinge_model) + list(extra_params or ()):
                        if name not in vr:
                            raise MewInputError(f"this FMU has no {name} parameter", where=str(path))
                    if hinge_model:
                        fmu.setInteger([vr["hinge_model"]], [int(hinge_model)])
                    for name, value in (extra_params or {}).items():
                        (fmu.setBoolean if isinstance(value, bool) else fmu.setReal)([vr[name]], [value])
                fmu.setReal([vr[n] for n in INPUTS], [f_static, 0.0, 0.0, 0.0])
                fmu.exitInitializationMode()
            except Exception as exc:
                raise MewInputError(
                    f"the wheel FMU refused hinges={hinges}, load_n={self.load_n:g} N, "
                    f"speed_kmh={self.speed_kmh:g}, hub_mass={self.hub_mass:g} kg, n_modes={n_modes} ({exc})"
                    + (": " + " | ".join(self.messages) if self.messages else ""), where=str(path)) from None
            self._comp = fmu.component
            self._set_real = fmu.fmi2SetReal
            self._do_step = fmu.fmi2DoStep
            self._get_real = fmu.fmi2GetReal
            self._get_bool = fmu.fmi2GetBoolean
            real_out = [n for n in OUTPUTS if n != "contact_lost"]
            # an older FMU lacks the input derivatives; the discrete-hinge model (hinge_model 1) has them as
            # variables but steps the quadratic road and the held force, so they are not passed to it
            ins = list(INPUTS) + [n for n in INPUT_DERIVATIVES if n in vr and not hinge_model]
            self._n_in = len(ins)
            self.input_derivatives = self._n_in > 4
            self._in_vr = (ctypes.c_uint * len(ins))(*[vr[n] for n in ins])
            self._in_val = (ctypes.c_double * len(ins))()
            self._out_vr = (ctypes.c_uint * len(real_out))(*[vr[n] for n in real_out])
            self._out_val = (ctypes.c_double * len(real_out))()
            self._lost_vr = (ctypes.c_uint * 1)(vr["contact_lost"])
            self._lost_val = (ctypes.c_int * 1)()
            self._n_out = len(real_out)
            self._hub_vr = (ctypes.c_uint * 2)(vr["hub_z"], vr["hub_v"])
            self._hub_val = (ctypes.c_double * 2)()
        except BaseException:
            self.close()
            raise

    def set_inputs(self, f_susp: float, z_road: float, z_road_dot: float, z_road_ddot: float,
                   z_road_dddot: float = 0.0, f_susp_dot: float = 0.0) -> None:
        """Write F_susp [N, down +, total], z_road [m], z_road_dot [m/s], z_road_ddot [m/s^2] and, if the
        FMU has them, z_road_dddot [m/s^3] and F_susp_dot [N/s]."""
        v = self._in_val
        v[0] = f_susp
        v[1] = z_road
        v[2] = z_road_dot
        v[3] = z_road_ddot
        if self._n_in > 4:
            v[4] = z_road_dddot
            v[5] = f_susp_dot
        self._set_real(self._comp, self._in_vr, self._n_in, v)

    def do_step(self, t: float, dt: float) -> None:
        """``fmi2DoStep(t, dt)``; fmi2Discard or worse raises :class:`StepRejected` with the FMU's log."""
        n_before = len(self.messages)
        try:
            self._do_step(self._comp, t, dt, 1)
        except Exception as exc:
            raise StepRejected(f"the wheel FMU rejected the step t = {t:.6g} s, dt = {dt:g} s ({exc})",
                               self.messages[n_before:]) from None

    def hub_motion(self) -> tuple[float, float]:
        """hub_z [m], hub_v [m/s] now (one ``fmi2GetReal`` of two values: the master's per-step read)."""
        self._get_real(self._comp, self._hub_vr, 2, self._hub_val)
        return self._hub_val[0], self._hub_val[1]

    def outputs(self) -> np.ndarray:
        """Current outputs (order of :data:`OUTPUTS`)."""
        self._get_real(self._comp, self._out_vr, self._n_out, self._out_val)
        self._get_bool(self._comp, self._lost_vr, 1, self._lost_val)
        y = np.empty(len(OUTPUTS))
        vals = self._out_val
        y[:I_LOST] = vals[:I_LOST]
        y[I_LOST] = 1.0 if self._lost_val[0] else 0.0
        y[I_LOST + 1:] = vals[I_LOST:]
        return y



# --------------------------------------------------------------------------------------------------
# the native wheel FMU (fmu_src/native: C, parameters baked in at build time)
# --------------------------------------------------------------------------------------------------
def _native_build_dir() -> Path:
    """Default build folder of native wheel FMUs: ``$MEW_NATIVE_BUILD_DIR`` or a per-user temp folder."""
    env = os.environ.get("MEW_NATIVE_BUILD_DIR")
    return Path(env) if env else Path(tempfile.gettempdir()) / f"mew-native-fmus-{os.getuid()}"


def native_wheel_fmu(hinges: int, load_n: float, speed_kmh: float = 0.0, *, hub_mass: float = 20.0,
                     n_modes: int = 20, unilateral: bool = False, tread_stiffness: float = 0.0,
                     tread_damping: float = 0.0, discard_on_contact_loss: bool = False,
                     build_dir: str | Path | None = None, hinge_model: int = 0, step_size: float = 1e-3) -> Path:
    """The native FMI 2.0 wheel FMU for these parameters, built once and cached (a path to the ``.fmu``).

    The native FMU has its parameters as build-time constants, so every parameter set (hinge count,
    load, speed, ...: one per ride case) is its own FMU. The cache key is a SHA-256 of the full wheel
    parameter table (the FMU's parameter names; ``speed_kmh`` [km/h] here is converted to the table's
    m/s) and of the native generator's sources (``fmu_src/native``, and the model it generates from,
    ``fmu_src/wheel_pair.py``, ``wheel_model.py``, ``switched.py``: a changed model, code generator or C core
    rebuilds); the FMU is ``<build_dir>/<key[:16]>/MEWWheelNative2.fmu``, written through
    :func:`fmu_src.native.build.build_native_fmus` (all or nothing, ``mew/io/safe.py``: the finished zip is
    moved in by an atomic rename, so no other process ever sees a half-built FMU); concurrent processes
    serialise on an ``fcntl`` lock per key (``<key[:16]>.lock`` beside the folder), so each parameter
    set is compiled once. ``build_dir`` defaults to ``$MEW_NATIVE_BUILD_DIR`` or
    ``<tmp>/mew-native-fmus-<uid>``. Units as :class:`FmuWheel`: ``load_n`` [N], ``speed_kmh`` [km/h],
    ``hub_mass`` [kg], ``tread_stiffness`` [N/m], ``tread_damping`` [N s/m]; ``hinge_model`` 1: discrete hinges,
    their step maps made for ``step_size`` [s] (the case's step; part of the key). Bad parameters raise
    :class:`MewInputError` (the build's range check); a missing C compiler too.
    """
    import hashlib
    import json

    from fmu_src.native import build as nbuild
    from fmu_src.wheel_model import default_parameters

    params = default_parameters()
    params.update(hinges=int(hinges), load_n=check_number("load_n", load_n, positive=True),
                  speed_kmh=check_number("speed_kmh", speed_kmh, non_negative=True) / 3.6,  # table: m/s
                  hub_mass=check_number("hub_mass", hub_mass, positive=True), n_modes=int(n_modes),
                  unilateral=bool(unilateral), tread_stiffness=float(tread_stiffness),
                  tread_damping=float(tread_damping), discard_on_contact_loss=bool(discard_on_contact_loss),
                  hinge_model=int(hinge_model))
    h = hashlib.sha256(json.dumps(sorted((k, repr(v)) for k, v in params.items())).encode())
    if int(hinge_model):
        h.update(f"step_size={float(step_size)!r}".encode())
    src = Path(nbuild.__file__).resolve().parent
    model_src = [src.parent / f for f in ("wheel_pair.py", "wheel_model.py", "switched.py")]  # the model it codes
    for f in sorted([*src.glob("*.py"), *(src / "c").glob("*")]) + model_src:
        h.update(f.name.encode() + f.read_bytes())
    folder = Path(build_dir) if build_dir is not None else _native_build_dir()
    folder = folder / h.hexdigest()[:16]
    fmu = folder / "MEWWheelNative2.fmu"
    if fmu.is_file():  # appears only complete (atomic rename of the finished zip)
        return fmu
    # one builder per parameter set across processes (pool workers, Dask workers on this machine): an
    # exclusive lock on a file beside the folder; who gets it second finds the FMU built and returns it
    import fcntl

    folder.parent.mkdir(parents=True, exist_ok=True)
    with open(folder.parent / f"{folder.name}.lock", "a+b") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not fmu.is_file():
                nbuild.build_native_fmus(folder, params, versions=(2,), step_size=float(step_size))
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return fmu


class NativeWheel(_FmuInstance):
    """A :class:`WheelSlave` over a native FMI 2.0 wheel FMU (:mod:`fmu_src.native`; parameters are constants
    of the build: get the FMU for a case's parameters with :func:`native_wheel_fmu`, or :meth:`for_parameters`).

    Same variables, units and step semantics as :class:`FmuWheel` on the pythonfmu FMU (the native FMU
    steps the same switched pair with its road chain and matches it to 1e-9). The FMU's C functions are
    called through ctypes directly (no fmpy wrapper, no argument conversion): one fmi2SetReal, one
    fmi2DoStep, per :meth:`outputs` two fmi2GetReal straight into the master's output layout plus one
    fmi2GetBoolean, per :meth:`hub_motion` one fmi2GetReal of two values. ``ring_mass`` [kg] (the FMU does not report it); ``hub_mass`` and ``load_n`` are read
    from the FMU's constants. Raises :class:`MewInputError` for a missing or foreign FMU.
    """

    def __init__(self, fmu_path: str | Path, ring_mass: float, *, instance_name: str = "native") -> None:
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        path = Path(fmu_path)
        if not path.is_file():
            raise MewInputError("no such FMU file (build it with `mew fmu build --native`)", where=str(path))
        try:
            md = read_model_description(str(path))
        except Exception as exc:  # noqa: BLE001 - fmpy raises bare Exception/ValidationError/BadZipFile
            raise MewInputError(f"not a readable FMU ({exc})", where=str(path)) from None
        V = {v.name: v for v in md.modelVariables}
        missing = [n for n in ("hub_mass", "load_n", *INPUTS, *OUTPUTS) if n not in V]
        if missing or not md.fmiVersion.startswith("2"):
            raise MewInputError(f"not a native FMI 2.0 wheel FMU (lacks {', '.join(missing) or 'FMI 2.0'})",
                                where=str(path))
        self.hub_mass = float(V["hub_mass"].start)
        self.load_n = float(V["load_n"].start)
        self.ring_mass = check_number("ring_mass", ring_mass, positive=True)
        self._fmu = FMU2Slave(guid=md.guid, unzipDirectory=extracted_fmu(path),
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        # our own callbacks, kept on self: fmpy's default ones go through its logging proxy, whose one
        # process-wide target is re-pointed by every addLoggerProxy call (fmpy.simulate_fmu does it with
        # a local logger) and dangles once that logger is collected; the FMU's first message then crashes
        # the process (seen: a Discard message after an fmpy.simulate_fmu call). The C core formats its
        # messages itself and passes no '%', so no proxy is needed.
        self.messages: list[str] = []

        def _log(env, instance, status, category, message) -> None:  # noqa: ANN001
            self.messages.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message))

        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(_log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._fmu.instantiate(callbacks=self._callbacks)
        try:
            self._fmu.setupExperiment(startTime=0.0)
            self._fmu.enterInitializationMode()
            self._fmu.exitInitializationMode()
        except Exception as exc:
            self.close()
            raise MewInputError(f"the native wheel FMU failed to initialise ({exc})", where=str(path)) from None
        # the same shared library again without fmpy's argtypes: ctypes objects pass straight through
        dll = ctypes.CDLL(self._fmu.dll._name)
        self._c = ctypes.c_void_p(self._fmu.component)
        self._set, self._step, self._get, self._getb = (dll.fmi2SetReal, dll.fmi2DoStep, dll.fmi2GetReal,
                                                        dll.fmi2GetBoolean)
        self._t, self._h = ctypes.c_double(0.0), ctypes.c_double(0.0)

        def vrs(names: Sequence[str]) -> ctypes.Array:
            return (ctypes.c_uint * len(names))(*[V[n].valueReference for n in names])

        ins = list(INPUTS) + [n for n in INPUT_DERIVATIVES if n in V]  # an older build lacks them
        self._in_vr, self._in = vrs(ins), (ctypes.c_double * len(ins))()
        self._n_in = ctypes.c_size_t(len(ins))
        # the discrete-hinge build (hinge_model = 1: fmu_src/native/c/mew_rolling.h) has the two inputs in its
        # table (shared with the smeared core) but steps the quadratic road and the held force, as the
        # pythonfmu discrete wheel does: the master must give it the former scheme
        discrete = "hinge_model" in V and int(V["hinge_model"].start or 0) == 1
        self.input_derivatives = len(ins) > 4 and not discrete
        # outputs straight into the master's layout: [hub_z, hub_v, hub_a, contact_force | lost | w...]
        self._vr_a, self._vr_b = vrs(OUTPUTS[:I_LOST]), vrs(OUTPUTS[I_LOST + 1:])
        self._na, self._nb = ctypes.c_size_t(I_LOST), ctypes.c_size_t(len(OUTPUTS) - I_LOST - 1)
        self._buf = (ctypes.c_double * len(OUTPUTS))()
        self._ptr_b = ctypes.cast(ctypes.addressof(self._buf) + 8 * (I_LOST + 1), ctypes.POINTER(ctypes.c_double))
        self._lost_vr, self._lost = vrs(["contact_lost"]), (ctypes.c_int * 1)()
        self._one, self._two, self._four = ctypes.c_size_t(1), ctypes.c_size_t(2), ctypes.c_size_t(4)
        self._hub_vr, self._hub = vrs(["hub_z", "hub_v"]), (ctypes.c_double * 2)()

    @classmethod
    def for_parameters(cls, hinges: int, load_n: float, speed_kmh: float = 0.0, *,
                       build_dir: str | Path | None = None, instance_name: str = "native",
                       **params: float | int | bool) -> NativeWheel:
        """Build (or take from the cache, :func:`native_wheel_fmu`) the native FMU for these parameters and
        open it; arguments as :class:`FmuWheel` (``speed_kmh`` in km/h)."""
        fmu = native_wheel_fmu(hinges, load_n, speed_kmh, build_dir=build_dir, **params)
        return cls(fmu, float(paper_wheel(int(hinges)).ring_mass), instance_name=instance_name)

    def set_inputs(self, f_susp: float, z_road: float, z_road_dot: float, z_road_ddot: float,
                   z_road_dddot: float = 0.0, f_susp_dot: float = 0.0) -> None:
        """Write F_susp [N, down +, total], z_road [m], z_road_dot [m/s], z_road_ddot [m/s^2], z_road_dddot
        [m/s^3], F_susp_dot [N/s] (the last two only if the build has them)."""
        v = self._in
        v[0], v[1], v[2], v[3] = f_susp, z_road, z_road_dot, z_road_ddot
        if self._n_in.value > 4:
            v[4], v[5] = z_road_dddot, f_susp_dot
        self._set(self._c, self._in_vr, self._n_in, v)

    def do_step(self, t: float, dt: float) -> None:
        """``fmi2DoStep(t, dt)``; any status but fmi2OK raises :class:`StepRejected`."""
        self._t.value, self._h.value = t, dt
        if self._step(self._c, self._t, self._h, 1) != 0:
            raise StepRejected(f"the native wheel FMU rejected the step at t = {t:.6g} s", self.messages[-3:])

    def hub_motion(self) -> tuple[float, float]:
        """hub_z [m], hub_v [m/s] now (one ``fmi2GetReal`` of two values: the master's per-step read)."""
        h = self._hub
        self._get(self._c, self._hub_vr, self._two, h)
        return h[0], h[1]

    def outputs(self) -> list[float]:
        """The outputs in :data:`OUTPUTS` order as a list of floats (the master indexes and stores it like
        the array of the WheelSlave protocol; Python floats keep its arithmetic fast)."""
        buf = self._buf
        self._get(self._c, self._vr_a, self._na, buf)
        self._get(self._c, self._vr_b, self._nb, self._ptr_b)
        self._getb(self._c, self._lost_vr, self._one, self._lost)
        buf[I_LOST] = 1.0 if self._lost[0] else 0.0
        return buf[:]

