"""The fmpy side of the master (vehicle.slaves.FmuWheel) against a real pythonfmu FMU.

Until the wheel FMU exists, a test-only pythonfmu slave with the wheel FMU's exact interface (the
variable names, types and causalities of fmu_src/MEWWheel.py) wraps the state-space stand-in, so the
value-reference lookup, the preallocated ctypes transfers, Boolean/Integer parameters, the log
capture and fmi2Discard -> StepRejected -> MewInputError are exercised through fmpy for real.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from mew.errors import MewInputError
from mew.params import paper_wheel
from vehicle.master import cosimulate
from vehicle.quarter_car import QuarterCar
from vehicle.roads import iso8608_road
from vehicle.slaves import FmuWheel, StateSpaceWheel, StepRejected
from vehicle.study import RideCase, case_road

SLAVE = textwrap.dedent('''
    from pythonfmu import Boolean, Fmi2Causality as C, Fmi2Slave, Fmi2Variability as V, Integer, Real
    from pythonfmu.enums import Fmi2Status


    class MEWWheelTestDouble(Fmi2Slave):
        """Test double of the wheel FMU: the vehicle.slaves.StateSpaceWheel behind the FMU's interface."""

        def __init__(self, **kw):
            super().__init__(**kw)
            self.hinges, self.n_modes, self.unilateral = 12, 20, False
            self.load_n, self.speed_kmh, self.hub_mass = 4692.6, 0.0, 20.0
            self.F_susp = self.z_road = self.z_road_dot = self.z_road_ddot = 0.0
            self.hub_z = self.hub_v = self.hub_a = self.contact_force = 0.0
            self.w_0 = self.w_90 = self.w_180 = self.w_270 = 0.0
            self.contact_lost = False
            self._w = None
            for n in ("hinges", "n_modes"):
                self.register_variable(Integer(n, causality=C.parameter, variability=V.fixed))
            self.register_variable(Boolean("unilateral", causality=C.parameter, variability=V.fixed))
            for n in ("load_n", "speed_kmh", "hub_mass"):
                self.register_variable(Real(n, causality=C.parameter, variability=V.fixed))
            for n in ("F_susp", "z_road", "z_road_dot", "z_road_ddot"):
                self.register_variable(Real(n, causality=C.input))
            for n in ("hub_z", "hub_v", "hub_a", "contact_force", "w_0", "w_90", "w_180", "w_270"):
                self.register_variable(Real(n, causality=C.output))
            self.register_variable(Boolean("contact_lost", causality=C.output, variability=V.discrete))

        def _publish(self):
            y = self._w.outputs()
            (self.hub_z, self.hub_v, self.hub_a, self.contact_force) = (float(v) for v in y[:4])
            self.contact_lost = bool(y[4])
            (self.w_0, self.w_90, self.w_180, self.w_270) = (float(v) for v in y[5:])

        def exit_initialization_mode(self):
            from dataclasses import replace

            from mew.params import paper_wheel
            from vehicle.slaves import StateSpaceWheel

            p = replace(paper_wheel(int(self.hinges)), hub_mass=float(self.hub_mass))
            # the wheel FMU's speed_kmh is in m/s (display km/h), and so is this stand-in's
            self._w = StateSpaceWheel(p, self.load_n, self.speed_kmh * 3.6, n_modes=int(self.n_modes))
            self._w.set_inputs(self.F_susp, self.z_road, self.z_road_dot, self.z_road_ddot)
            self._publish()

        def set_real(self, vrs, values):
            # like the wheel FMU: outputs refer to the present instant with the present inputs
            super().set_real(vrs, values)
            if self._w is not None:
                self._w.set_inputs(self.F_susp, self.z_road, self.z_road_dot, self.z_road_ddot)
                self._publish()

        def do_step(self, t, dt):
            from vehicle.slaves import StepRejected

            self._w.set_inputs(self.F_susp, self.z_road, self.z_road_dot, self.z_road_ddot)
            try:
                self._w.do_step(t, dt)
            except StepRejected as exc:
                self.log(str(exc), Fmi2Status.discard, "logStatusDiscard")
                return False
            self._publish()
            return True
''')


@pytest.fixture(scope="module")
def double_fmu(tmp_path_factory) -> Path:
    import sys

    from pythonfmu import FmuBuilder

    d = tmp_path_factory.mktemp("double")
    script = d / "MEWWheelTestDouble.py"
    script.write_text(SLAVE, encoding="utf-8")
    path_before = list(sys.path)
    try:
        fmu = FmuBuilder.build_FMU(script, dest=d)
    finally:
        sys.path[:] = path_before
        sys.modules.pop("MEWWheelTestDouble", None)
    return Path(fmu)


CAR = QuarterCar()


def test_fmu_wheel_equals_stand_in(double_fmu: Path) -> None:
    p = paper_wheel(12)
    load = CAR.static_load(p.hub_mass, p.ring_mass)
    case = RideCase(hinges=12, speed_kmh=30.0, road_class="B", seed=2, duration_s=1.5, discard_s=0.5,
                    unilateral=False)
    road = case_road(case)
    with FmuWheel(double_fmu, 12, load, 30.0, hub_mass=p.hub_mass) as w:
        y0 = w.outputs()
        assert y0[3] == pytest.approx(load) and y0[4] == 0.0 and abs(y0[0]) < 1e-12
        # the test double has the 4 table inputs only (no z_road_dddot, F_susp_dot): the master gives it the
        # quadratic road and the held force (its default for such a wheel), the stand-in is asked for the same
        assert not w.input_derivatives
        a = cosimulate(CAR, w, road, 30.0, 1.5, 1e-3)
    b = cosimulate(CAR, StateSpaceWheel(p, load, 30.0), road, 30.0, 1.5, 1e-3, road_hold="quadratic", coupling="hold")
    # the same arithmetic on both sides of fmpy: identical up to the float round trip (exact)
    np.testing.assert_allclose(a.body_a, b.body_a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.contact_force, b.contact_force, rtol=0, atol=1e-8)
    np.testing.assert_allclose(a.w, b.w, rtol=0, atol=1e-15)


def test_fmu_discard_becomes_input_error_with_the_fmu_log(double_fmu: Path) -> None:
    p = paper_wheel(12)
    load = CAR.static_load(p.hub_mass, p.ring_mass)
    road = iso8608_road("E", length_m=40.0, seed=1)
    with FmuWheel(double_fmu, 12, load, 60.0, hub_mass=p.hub_mass) as w:
        with pytest.raises(MewInputError, match="rejected the step.*contact force would go negative"):
            cosimulate(CAR, w, road, 60.0, 2.0, 1e-3)
    with FmuWheel(double_fmu, 12, load, 60.0, hub_mass=p.hub_mass) as w:
        w.set_inputs(float("nan"), 0.0, 0.0, 0.0)
        with pytest.raises(StepRejected, match="non-finite input"):
            w.do_step(0.0, 1e-3)


def test_fmu_wheel_bad_file_and_interface(double_fmu: Path, tmp_path: Path) -> None:
    with pytest.raises(MewInputError, match="no such FMU"):
        FmuWheel(tmp_path / "missing.fmu", 12, 4000.0)
    # an FMU without the wheel's variables (the test double lacks nothing, so strip one by name)
    import zipfile

    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(double_fmu) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'name="z_road_ddot"', b'name="z_road_acc"')
            zout.writestr(item, data)
    with pytest.raises(MewInputError, match="lacks variable.*z_road_ddot"):
        FmuWheel(bad, 12, 4000.0)
