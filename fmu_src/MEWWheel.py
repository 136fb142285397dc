"""pythonfmu slave script of the MEW wheel FMU (``MEWWheel.fmu``, model identifier ``MEWWheel``).

The file name is the FMU's Python module name: it must stay unique among all FMUs loaded in one
process (pythonfmu 0.7.0 imports it by name). Variables, signs and frame: :mod:`fmu_src.wheel_model`.

Inputs are held constant over every communication step (zero-order hold of F_susp, z_road,
z_road_dot and z_road_ddot, each on its own: the project's decision), and the model is advanced
exactly for those held inputs (:mod:`fmu_src.switched`). Outputs always refer to the present
instant: after ``do_step(t, h)`` the state at ``t + h`` with the inputs of the step; after a
``setReal`` of new inputs, the same state with the new inputs (the feedthrough of the road into
the contact force and of F_susp into hub_a), including a take-off or touch-down those inputs cause
at that instant (not committed before the next ``do_step``, which makes the same switch).

Every contact mode steps through :mod:`fmu_src.wheel_pair` (the switched pair of
:mod:`fmu_src.switched`, with the road and force chains: inside a step the road advances as the cubic
of ``z_road`` .. ``z_road_dddot`` and F_susp as ``F_susp + F_susp_dot s``; the discrete-hinge model
keeps the quadratic road and the held force and ignores the two appended inputs). With ``unilateral`` false (pinned ring, ``tread_stiffness`` 0,
or a bilateral tread) the linear contact holds in tension like the
paper's model, with ``contact_lost`` set while the force is negative (the default: pythonfmu turns any
Discard into a permanent fmi2Terminated), or, with ``discard_on_contact_loss`` true, a step in which
the contact force would reach 0 returns fmi2Discard naming the instant. With ``unilateral`` true (needs ``tread_stiffness`` > 0) take-off (contact force reaching
0) and touch-down (the ring reaching the released tread's free end; with no tread damper, tread
compression reaching 0) are located inside the step on the exact solution, the model is switched
there and the step finished on the other one; several events in one step work.
:class:`fmu_src.linear_slave.LinearModalSlave` provides the FMI plumbing (variables, parameters,
FMU state, error handling).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from pythonfmu.enums import Fmi2Status

from fmu_src.linear_slave import DISCARD_OPTION, LinearModalSlave, LinearStateSpace
from fmu_src.modeldescription import VarSpec
from fmu_src.rolling_model import DISCRETE, rolling_pair
from fmu_src.switched import SwitchError
from fmu_src.wheel_model import (
    OUTPUTS,
    WHEEL_OUTPUT_DEPENDENCIES,
    WHEEL_VARIABLES,
    build_wheel,
    f_susp_static,
    speed_kmh,
    static_suspension_force,
    to_table_model,
)
from fmu_src.wheel_pair import FLIGHT, wheel_pair


class MEWWheel(LinearModalSlave):
    """Mechanical elastic wheel on the ground: the reduced REF ring model with the hub inside."""

    description = (
        "Non-pneumatic mechanical elastic wheel (ring on elastic foundation, Wang et al. 2016), loaded on "
        "flat ground, hub inside: reduced modal state space (Eq. 60 Arnoldi modes, Craig-Bampton), "
        "advanced exactly (zero-order hold). Ground-fixed frame; heights up positive from the static "
        "equilibrium; F_susp is the suspension force on the hub, positive downward, total; contact_force "
        "the road's upward force on the ring, total."
    )
    author = "mew project"
    version = "0.1.0"
    license = "MIT"
    VARIABLES: ClassVar[tuple[VarSpec, ...]] = WHEEL_VARIABLES
    OUTPUT_DEPENDENCIES = WHEEL_OUTPUT_DEPENDENCIES
    CALCULATED = {"F_susp_static": f_susp_static}
    INPUT_FROM_CALCULATED = {"F_susp": "F_susp_static"}
    #: Python packages the host interpreter must provide (the documentation lists them)
    host_packages = ("numpy", "scipy", "python-control (import name control)")
    contact_force_output = "contact_force"
    contact_lost_output = "contact_lost"
    doc_validity = (
        "Linear about the static equilibrium under load_n with a single pinned contact point (the static "
        "contact of the published parameters is a single point at every load checked, 1-60 kN). Valid "
        "while |hub_z| < 0.3 m and ring deflections stay within 30 mm (7 % of R); outside, do_step "
        "returns fmi2Discard. Reduction: with n_modes = 20 and harmonics = 40 (the defaults) the frequency "
        "response from F_susp and the road (z_road, z_road_dot, z_road_ddot) to hub_z, hub_v, hub_a and "
        "contact_force matches the unreduced model's within 1 % from 0 to 700 Hz (3 kN, 0 and 60 km/h; "
        "tests/test_fmu_wheel.py); fewer modes narrow the band. The torsional n = 0 harmonic is "
        "excluded (k_v < 0 makes it unstable). "
        "Rolling contact uses the axisymmetric (smeared) hinges by default (hinge_model = 0). hinge_model = 1 "
        "models the hinges passing the contact (any contact mode): the time-periodic LPV model of "
        "mew.rolling, its hinge angle a state (start: hinge_phase_deg), stepped on fourth-order Magnus cells over one pitch "
        "through whole-step maps on a phase grid (4-point interpolation in the start phase), with the road "
        "chain of hinge_model 0 and contact events located inside the step on the frozen-coefficient model "
        "(fmu_src/rolling_pair.py); 6 and 9 published hinges are refused. "
        "Off the ground (unilateral) the flying "
        "wheel is linear too; touch-down engages the tread spring and dashpot again on the same state (no "
        "velocity jump, so the wheel can bounce). Stepping: the inputs are held constant over each "
        "communication step (zero-order hold); inside the step the road advances with the held z_road_dot "
        "and z_road_ddot from the held z_road (restarted whenever a road input is set), and the model is "
        "advanced exactly for that. Take-off (contact force reaching 0) and touch-down (the ring reaching "
        "the released tread's free end) are located inside the step on the exact solution, the model is "
        "switched there and the step finished on the other one; several events per step work. Every "
        "output refers to the present instant: after doStep the end of the step, after setReal of inputs "
        "the same state with the new inputs. A bilateral wheel whose contact force would reach 0 inside "
        "a step returns fmi2Discard naming the instant."
    )
    doc_sources = (
        "Q. Wang, Y. Zhao, F. Lin, H. Fu, X. Du, Research on vibration characteristics and its key "
        "influencing factors of new mechanical elastic wheel, J. Vibroengineering 18(8), 2016 (Eq. 7-64, "
        "Tables 1, 3, 4)",
        "mew: mew.wheel.loaded_wheel / flight_wheel (physics), fmu_src.wheel_model (interface)",
    )

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._wp = None  # fmu_src.wheel_pair.WheelPair while unilateral
        self._sx: np.ndarray | None = None  # switched state [xw; d]
        self._mode = 0
        self._armed = True
        self._discard = True
        self._sign_only = False
        names = [s.name for s in self._outputs]
        self._y_bands = [(float(s.min), float(s.max), s.name, s.unit) for s in self._outputs]
        self._u_bands = [(float(s.min), float(s.max), s.name, s.unit) for s in self._inputs]
        self._jy = {nm: j for j, nm in enumerate(names)}
        self._road_vrs = frozenset(self._vr[nm] for nm in ("z_road", "z_road_dot", "z_road_ddot", "z_road_dddot"))
        self._force_vrs = frozenset((self._vr["F_susp"],))

    # ------------------------------------------------------------------ model
    def build_state_space(self, params) -> LinearStateSpace:
        from threadpoolctl import threadpool_limits

        if int(params["hinge_model"]) == DISCRETE:
            return self._build_rolling(params)
        with threadpool_limits(1):  # the same model to the bit whatever the host's BLAS thread count
            built = build_wheel(params)
            lw, fw, p = built
            f_static = static_suspension_force(params["load_n"], p)
            model, _ = to_table_model(lw.ss, float(params["load_n"]), f_static)
            wp = wheel_pair(params, built)
        self._discard = bool(params[DISCARD_OPTION]) and not bool(params["unilateral"])
        self._adopt_pair(wp, lw.notes)
        self.log(f"MEWWheel: {model.n_states} states, {int(params['hinges'])} hinges, load {float(params['load_n']):g} N, "
                 f"speed {speed_kmh(params):g} km/h, ring mass {p.ring_mass:.2f} kg"
                 + (", unilateral (exact contact events)" if fw is not None else ", bilateral"), Fmi2Status.ok)
        return model

    def _adopt_pair(self, pair, notes) -> None:
        """Start stepping ``pair`` (a wheel_pair or rolling_pair) at its static state, in contact."""
        self._wp = pair
        self._sx = pair.x0.copy()
        self._jf_out = list(OUTPUTS).index("contact_force")
        self._mode, self._armed = 0, True
        # pinned/bilateral: one model twice (mode 1 only tracks a negative contact force), so without a
        # Discard on contact loss a step needs no event search, only the end-of-step sign (advance_sign)
        self._sign_only = bool(getattr(pair, "bilateral", False)) and bool(getattr(pair.pair, "one_model", False))
        # u = [F_susp, z, zd, zdd, 1, zddd, F_susp_dot] (wheel_pair; a pair of 5 inputs takes the first 5)
        self._u5 = np.zeros(getattr(pair.pair, "m", 5))
        self._u5[4] = 1.0  # the constant input that carries the static load
        for note in notes:
            self.log(f"MEWWheel: {note}", Fmi2Status.ok)

    def _build_rolling(self, params) -> LinearStateSpace:
        """hinge_model = 1: the discrete-hinge rolling wheel (fmu_src.rolling_model), stepped like the pair."""
        rp = rolling_pair(params, tuple(OUTPUTS))
        self._discard = bool(params[DISCARD_OPTION])
        self._adopt_pair(rp, rp.notes)
        self.log(f"MEWWheel: discrete hinges, {rp.n_states} states, {int(params['hinges'])} hinges, load "
                 f"{float(params['load_n']):g} N, speed {speed_kmh(params):g} km/h", Fmi2Status.ok)
        return rp.table

    def exit_initialization_mode(self) -> None:
        super().exit_initialization_mode()
        if self._wp is not None and self._failure is None:
            self._switched_outputs()
            try:  # the matrices of the default step now rather than in the first doStep
                de = LinearModalSlave.default_experiment  # pythonfmu sets the instance's own to None
                self._wp.pair.plan(float(de.step_size) if de is not None else 1e-3)
            except Exception as exc:  # noqa: BLE001 - never raise into pythonfmu
                self.log(f"MEWWheel: precomputing the default step failed ({exc!r})", Fmi2Status.warning)

    # ------------------------------------------------------------------ unilateral stepping
    def _inputs5(self) -> np.ndarray:
        u = self._u5
        n = self._n
        u[:4] = self._buf[n : n + 4]
        if u.size > 5:  # the input derivatives (table inputs 4, 5)
            u[5:7] = self._buf[n + 4 : n + 6]
        return u

    def _switched_outputs(self) -> None:
        """Outputs at the present instant with the present inputs (a switch they cause included)."""
        u = self._inputs5()
        if not math.isfinite(float(u.sum())):
            self._stale = False  # outputs keep their last values; the next do_step reports the input
            return
        x, mode, _ = self._wp.pair.instant(self._sx, u, self._mode, self._armed)
        y = self._wp.outputs(mode, x, u)
        self._tail = y.tolist() + [1.0 if mode == FLIGHT else 0.0]
        self._stale = False

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._wp is None:
            return super().do_step(current_time, step_size)
        try:
            if self._failure is not None:
                self.log(self._failure, Fmi2Status.error)
                return False
            if not (math.isfinite(step_size) and step_size > 0):
                return self._reject(current_time, f"communication step size {step_size!r} s is not positive "
                                    "and finite")
            u = self._inputs5()
            for v, (lo, hi, name, unit) in zip(self._buf[self._n : self._n + len(self._u_bands)].tolist(),
                                               self._u_bands):
                if not lo <= v <= hi:  # also catches NaN
                    return self._reject(current_time, f"input '{name}' = {v!r} {unit} is outside its valid "
                                        f"range [{lo:g}, {hi:g}] {unit}" if math.isfinite(v) else
                                        f"input '{name}' is {v!r} (not finite)")
            try:
                if self._wp.bilateral and not self._discard and self._sign_only:
                    # the same model on both sides of the sign change: no event search (as the native FMU)
                    r = self._wp.pair.advance_sign(self._sx, u, self._mode, step_size)
                else:
                    r = self._wp.pair.advance(self._sx, u, self._mode, self._armed, step_size)
            except SwitchError as exc:
                return self._reject(current_time, str(exc))
            if r.events and self._wp.bilateral and self._discard:
                return self._reject(current_time, f"output 'contact_force' would go negative at t="
                                    f"{current_time + r.events[0].time:.9g} s: contact lost, the linear contact "
                                    "model no longer holds (unilateral = true releases the tread)")
            y = r.y.tolist()
            for v, (lo, hi, name, unit) in zip(y, self._y_bands):
                if not lo <= v <= hi:
                    return self._reject(current_time, f"output '{name}' would reach {v:g} {unit}, outside its "
                                        f"validity band [{lo:g}, {hi:g}] {unit}")
            if not math.isfinite(float(r.x.sum())):
                return self._reject(current_time, "the state would overflow")
            if self._wp.bilateral and r.mode == FLIGHT and self._mode != FLIGHT:  # once per episode
                self.log(f"t={current_time + step_size:g} s: output 'contact_force' is negative "
                         f"({y[self._jf_out]:g} N): the linear contact pulls on the road (contact_lost = true); "
                         f"set '{DISCARD_OPTION}' to get fmi2Discard instead", Fmi2Status.warning)
            self._sx, self._mode, self._armed = r.x, r.mode, r.armed
            y.append(1.0 if r.mode == FLIGHT else 0.0)
            self._tail = y
            self._stale = False
            return True
        except Exception as exc:  # never raise into pythonfmu
            self.log(f"do_step at t={current_time:g} s: internal error {exc!r}", Fmi2Status.error)
            return False

    def get_real(self, vrs: list[int]) -> list[float]:
        if self._wp is None:
            return super().get_real(vrs)
        if self._stale:
            self._switched_outputs()
        tail, slot = self._tail, self._out_slot
        try:
            return [tail[slot[vr]] for vr in vrs]
        except KeyError:
            return [self._get_real_slow(vr) for vr in vrs]

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        super().set_real(vrs, values)
        if self._wp is not None:
            self._stale = True
            rs = self._wp.road_states
            fs = getattr(self._wp, "force_states", ())
            road, force = rs and not self._road_vrs.isdisjoint(vrs), fs and not self._force_vrs.isdisjoint(vrs)
            if road or force:  # new road data / a new F_susp: its chain restarts from it
                x = self._sx.copy()
                if road:
                    x[list(rs)] = 0.0
                if force:
                    x[list(fs)] = 0.0
                self._sx = x

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> dict[str, Any]:
        state = super()._get_fmu_state()
        if self._wp is not None:
            state["switched"] = {"x": self._sx.tolist(), "mode": self._mode, "armed": self._armed,
                                 "tail": list(self._tail)}
        return state

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        super()._set_fmu_state(state)
        sw = state.get("switched")
        if sw is not None and self._wp is not None:
            x = np.asarray(sw["x"], dtype=float)
            if x.shape != (self._wp.n_states,):
                self.log("setFMUstate: switched state dimensions do not match the model; ignored", Fmi2Status.error)
                return
            self._sx, self._mode, self._armed = x, int(sw["mode"]), bool(sw["armed"])
            self._tail = list(sw["tail"])
            self._stale = bool(state.get("stale", False))
