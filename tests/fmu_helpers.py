"""A hand-driven fmpy FMU2Slave for the FMU tests (tests/test_fmu_infra.py, tests/test_fmu_wheel.py)."""

from __future__ import annotations

import ctypes
from collections.abc import Mapping, Sequence
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.model_description import ModelDescription

#: callbacks whose logger fmpy's logging proxy may point at (see Instance): never collected
_PROXY_TARGETS: list = []


def load_fmu(path: Path) -> tuple[ModelDescription, str]:
    """(model description, directory it is extracted into) of an FMU file."""
    return fmpy.read_model_description(str(path)), fmpy.extract(str(path))


class Instance:
    """A hand-driven FMU2Slave instance that records every log message.

    Subclasses name the outputs :meth:`outputs` returns (``output_names``) and the parameters set at
    initialisation before the test's own ``params`` (``default_params``).
    """

    output_names: Sequence[str] = ()
    default_params: Mapping[str, object] = {}

    def __init__(self, wheel: tuple, name: str, params: dict | None = None, inputs: dict | None = None,
                 init: bool = True) -> None:
        md, unzipdir = wheel
        self.messages: list[tuple[int, str]] = []
        self.vars = {v.name: v for v in md.modelVariables}
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(self._callbacks))
        # the proxy's process-wide target is now this instance's logger: keep it alive for the process, or
        # every later FMU on fmpy's default callbacks crashes on its first message (vehicle/slaves.NativeWheel)
        _PROXY_TARGETS.append(self._callbacks)
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set({**self.default_params, **(params or {})})
        self.set(inputs or {})
        self.t = 0.0
        self.out_vr = self.vr(self.output_names)
        if init:
            self.fmu.exitInitializationMode()

    def _log(self, env, instance, status, category, message) -> None:  # noqa: ANN001
        self.messages.append((status, message.decode()))

    def vr(self, names: Sequence[str]) -> list[int]:
        return [self.vars[n].valueReference for n in names]

    def set(self, values: dict) -> None:
        for name, value in values.items():
            v = self.vars[name]
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "Boolean": self.fmu.setBoolean}[
                v.type]([v.valueReference], [value])

    def outputs(self) -> np.ndarray:
        return np.array(self.fmu.getReal(self.out_vr))

    def step(self, h: float, inputs: dict | None = None) -> np.ndarray:
        if inputs:
            self.set(inputs)
        self.fmu.doStep(self.t, h)
        self.t += h
        return self.outputs()

    def log_text(self) -> str:
        return "\n".join(m for _, m in self.messages)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def cosim_beside_fmpy(fmu_path: Path, inst: Instance, initial: dict, z_road_step: float, steps: int = 60,
                      step_at: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """The outputs of ``inst`` (stepped by hand, 1 ms) and of a libcosimpy slave of the same FMU.

    ``initial`` are the libcosimpy slave's initial values (Integer or Real, as the FMU declares them);
    ``inst`` must already have the same. Both get ``z_road = z_road_step`` before step ``step_at``.
    Returns (via libcosimpy, via fmpy), one row a step; closes ``inst``.
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    vr = {name: v.valueReference for name, v in inst.vars.items()}
    execution = CosimExecution.from_step_size(step_size=1_000_000)  # ns
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu_path), instance_name="cosim"))
    observer = CosimObserver.create_last_value()
    manipulator = CosimManipulator.create_override()
    assert execution.add_observer(observer) and execution.add_manipulator(manipulator)
    for name, value in initial.items():
        set_initial = {"Integer": execution.integer_initial_value, "Real": execution.real_initial_value}[
            inst.vars[name].type]
        assert set_initial(index, vr[name], value)
    out_vr = [vr[n] for n in inst.output_names]
    via_cosim, via_fmpy = [], []
    for k in range(steps):
        if k == step_at:
            assert manipulator.slave_real_values(index, [vr["z_road"]], [z_road_step])
            inst.set({"z_road": z_road_step})
        assert execution.step(1)
        via_cosim.append(observer.last_real_values(index, out_vr))
        via_fmpy.append(inst.step(1e-3))
    inst.close()
    return np.array(via_cosim), np.array(via_fmpy)


def assert_state_round_trip(inst: Instance, run, make_other, check_other=None) -> None:
    """getFMUstate / setFMUstate and serialise / deserialise reproduce later steps bit for bit.

    ``run(instance) -> array`` continues a run; ``make_other()`` opens the instance the serialised state
    is restored into (with other parameters: the state must bring its own); ``check_other(other)``
    runs extra assertions right after the restore. ``inst`` is closed.
    """
    state, t_state = inst.fmu.getFMUstate(), inst.t
    first = run(inst)
    inst.fmu.setFMUstate(state)
    inst.t = t_state
    second = run(inst)
    np.testing.assert_array_equal(first, second)
    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    inst.close()
    other = make_other()
    restored = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(restored)
    other.t = t_state
    if check_other is not None:
        check_other(other)
    third = run(other)
    other.fmu.freeFMUstate(restored)
    assert "error" not in other.log_text().lower()
    other.close()
    np.testing.assert_array_equal(first, third)
