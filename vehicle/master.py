"""Co-simulation master: the quarter car's body (plain Python) coupled to the wheel (FMU) step by step.

Every communication step ``[t_k, t_k + dt]`` (``dt`` chosen by the user):

1. strut force ``F_k = F(s_k, v_k)`` from the body state and the hub motion at ``t_k``
   (:mod:`vehicle.quarter_car`), the body acceleration ``a_b = -F_k / m_b`` at ``t_k``;
2. the wheel gets ``F_susp = m_b g - F_k`` (total, down +) with its rate ``F_susp_dot``, and the road
   under the contact point as the cubic piece it feels over the step (``road_hold``, below);
   ``do_step(t_k, dt)``;
3. the hub motion at ``t_k + dt`` is read back and the body is advanced over the same step with the
   hub motion interpolated between its two samples (exact for the linear strut).

The wheel's outputs are recorded at ``t_k`` after the inputs of step k are set, so every recorded
output refers to one instant: the wheel state at ``t_k`` with the road and the suspension force at
``t_k`` (the contact force feels the road through the tread spring at once; read before the new
inputs it would mix the state at ``t_k`` with the road of ``t_k - dt``).

Road (``road_hold``). ``"cubic"`` (default): over step k the wheel feels the cubic Hermite piece of the
road through its height and velocity at ``t_k`` and ``t_{k+1}`` (:func:`vehicle.road_profile.step_cubics`;
inputs z, z', and the piece's z'', z_dddot at ``t_k``): continuous from step to step, exact at every
communication point and for any road that is cubic over the step. ``"quadratic"``: the former road,
z, z', z'' of the profile at ``t_k`` and no third derivative (the road chain extrapolates the
quadratic, which misses the spline's cubic term and jumps at every restart).

Coupling (``coupling``). ``"linear"`` (default): over step k the wheel feels
``F_susp(t_k + s) = F_k + s (F_k - F_{k-1}) / dt`` (input ``F_susp_dot``; 0 on the first step), the
linear extrapolation of the last two samples. Its error over the step is
``F(t_k + s) - F_k - s (F_k - F_{k-1})/dt = s (s + dt)/2 F'' + O(dt^3)``, so the wheel's state takes a
local error O(dt^3) per step and the co-simulation converges at second order in ``dt`` (measured against
:mod:`vehicle.monolithic`: tests/test_vehicle_cosim.py and ``benchmarks/ride.py``). ``"hold"``: the
former explicit first-order coupling (the force of the step's start held; error O(dt)). Neither creates
an algebraic loop: the wheel takes force (and its rate, from past samples only) and returns motion, and
no output of the wheel depends on ``F_susp_dot`` at the instant it is set.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mew.errors import MewInputError
from vehicle.quarter_car import QuarterCar
from vehicle.roads import RoadProfile, road_inputs, step_cubics
from vehicle.slaves import I_CONTACT, I_HUB_V, I_HUB_Z, I_LOST, OUTPUTS, StepRejected, WheelSlave

KMH = 1.0 / 3.6


@dataclass
class RideResult:
    """Time histories of one quarter-car run, sampled at ``t`` [s] (``n_steps + 1`` samples).

    body_z [m], body_v [m/s], body_a [m/s^2]: body motion about static equilibrium (up +);
    hub_z, hub_v, hub_a: hub motion; contact_force [N]: total upward contact force;
    contact_lost [bool]; travel [m]: strut extension ``z_b - z_h``; f_susp [N]: suspension force on
    the hub (total, down +) applied over the step starting at each sample (last one: at the end);
    road_z [m]; w (n, 4) [m]: ring deflections w_0, w_90, w_180, w_270; load_n [N] static load.
    """

    t: np.ndarray
    body_z: np.ndarray
    body_v: np.ndarray
    body_a: np.ndarray
    hub_z: np.ndarray
    hub_v: np.ndarray
    hub_a: np.ndarray
    contact_force: np.ndarray
    contact_lost: np.ndarray
    travel: np.ndarray
    f_susp: np.ndarray
    road_z: np.ndarray
    w: np.ndarray
    load_n: float
    dt: float
    info: dict = field(default_factory=dict)

    @property
    def fs(self) -> float:
        """Sampling rate [Hz]."""
        return 1.0 / self.dt


def time_grid(duration_s: float, dt: float) -> tuple[int, float]:
    """Number of steps and step [s] for ``duration_s`` [s] at step ``dt`` [s]; both positive and finite,
    the duration a whole number of steps (to 1e-6 relative)."""
    for name, v in (("duration", duration_s), ("step", dt)):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise MewInputError(f"must be a finite positive number of seconds, got {v!r}", where=name)
    n = round(duration_s / dt)
    if n < 1 or abs(n * dt - duration_s) > 1e-6 * duration_s:
        raise MewInputError(f"duration {duration_s:g} s is not a whole number of steps of {dt:g} s", where="step")
    return n, float(dt)


def cosimulate(car: QuarterCar, wheel: WheelSlave, road: RoadProfile, speed_kmh: float, duration_s: float,
               dt: float = 1e-3, *, x0_m: float = 0.0, hold: str = "foh", substeps: int = 4,
               progress: Callable[[int], None] | None = None, road_hold: str | None = None,
               coupling: str | None = None) -> RideResult:
    """Run the quarter car over ``road`` at ``speed_kmh`` [km/h] for ``duration_s`` [s] at step ``dt`` [s].

    ``wheel``: any :class:`vehicle.slaves.WheelSlave` (the FMU or the stand-in), already initialised
    at the static load ``car.static_load(wheel.hub_mass, wheel.ring_mass)``. The body starts at
    static equilibrium, the vehicle at road distance ``x0_m`` [m]. ``hold``/``substeps``: the body
    step (:class:`vehicle.quarter_car.BodyStepper`). ``progress(k)`` is called every 1000 steps.
    ``road_hold`` (``"cubic"`` or ``"quadratic"``) and ``coupling`` (``"linear"`` or ``"hold"``): the road
    and the suspension force the wheel feels inside a step (module docstring); by default cubic and linear
    when the wheel takes the input derivatives (its ``input_derivatives`` attribute: the native and the
    smeared pythonfmu FMU, the stand-in), else quadratic and hold (an FMU without z_road_dddot and
    F_susp_dot, the discrete-hinge wheel, whose rolling model steps the quadratic road and the held
    force); asking for cubic or linear with such a wheel is an input error.

    Raises :class:`MewInputError` for bad arguments, a road too short for the run, a load that does
    not match the car, or a step the wheel rejects (e.g. contact lost with a bilateral wheel, or a
    step size the FMU refuses); the message names the time and the wheel's own log.
    """
    n, dt = time_grid(duration_s, dt)
    takes = bool(getattr(wheel, "input_derivatives", False))
    road_hold = road_hold or ("cubic" if takes else "quadratic")
    coupling = coupling or ("linear" if takes else "hold")
    if not takes and (road_hold == "cubic" or coupling == "linear"):
        raise MewInputError(f"the wheel does not take z_road_dddot and F_susp_dot, so road_hold {road_hold!r} / "
                            f"coupling {coupling!r} cannot reach it; use quadratic / hold", where="wheel")
    if road_hold not in ("cubic", "quadratic"):
        raise MewInputError(f"unknown road hold {road_hold!r}; valid: cubic, quadratic", where="road_hold")
    if coupling not in ("linear", "hold"):
        raise MewInputError(f"unknown coupling {coupling!r}; valid: linear, hold", where="coupling")
    if isinstance(speed_kmh, bool) or not isinstance(speed_kmh, int | float) or not math.isfinite(speed_kmh) \
            or speed_kmh < 0:
        raise MewInputError(f"must be a finite number >= 0, got {speed_kmh!r}", where="speed_kmh")
    load = car.static_load(wheel.hub_mass, wheel.ring_mass)
    if not math.isclose(load, wheel.load_n, rel_tol=1e-6):
        raise MewInputError(f"the wheel was built for {wheel.load_n:g} N but the car puts {load:g} N on it "
                            "((m_body + m_hub + m_ring) g)", where="load_n")
    t = np.arange(n + 1) * dt
    r = road_inputs(road, speed_kmh * KMH, t, x0_m=x0_m)
    if road_hold == "cubic":
        acc, jerk = step_cubics(r.z, r.z_dot, dt)
        rz, rzd, rzdd, rzddd = r.z.tolist(), r.z_dot.tolist(), acc.tolist(), jerk.tolist()
    else:
        rz, rzd, rzdd, rzddd = r.z.tolist(), r.z_dot.tolist(), r.z_ddot.tolist(), [0.0] * (n + 1)
    rate = 1.0 / dt if coupling == "linear" else 0.0

    stepper = car.stepper(dt, hold=hold, substeps=substeps)
    step = stepper.step
    strut = car.strut_force
    m_b = car.body_mass
    f_static = car.static_suspension_force()

    Y = np.empty((n + 1, len(OUTPUTS)))
    body = np.empty((n + 1, 3))
    f_susp = np.empty(n + 1)
    do_step, outputs = wheel.do_step, wheel.outputs
    if takes:
        set_inputs = wheel.set_inputs
    else:  # a wheel with the 4 table inputs only: the derivatives (0 here) are not passed

        def set_inputs(f: float, z: float, zd: float, zdd: float, _zddd: float, _fd: float) -> None:
            wheel.set_inputs(f, z, zd, zdd)
    hub_motion = getattr(wheel, "hub_motion", None)
    if hub_motion is None:
        def hub_motion() -> tuple[float, float]:
            y = outputs()
            return float(y[I_HUB_Z]), float(y[I_HUB_V])
    zb = vb = 0.0
    y = wheel.outputs()
    zh, vh = float(y[I_HUB_Z]), float(y[I_HUB_V])
    f = strut(zb - zh, vb - vh)
    fs_prev = f_static - f  # no rate on the first step
    for k in range(n):
        # the inputs of step k, then the outputs at t_k with them: every recorded output (the
        # contact force's road feedthrough, hub_a's F_susp feedthrough) refers to the same instant
        body[k, 0] = zb
        body[k, 1] = vb
        body[k, 2] = -f / m_b
        fs = f_static - f
        f_susp[k] = fs
        set_inputs(fs, rz[k], rzd[k], rzdd[k], rzddd[k], (fs - fs_prev) * rate)
        fs_prev = fs
        Y[k] = outputs()
        try:
            do_step(k * dt, dt)
        except StepRejected as exc:
            raise MewInputError(f"{exc}; the run stops at t = {k * dt:.6g} s (try a smaller step, a smoother "
                                "road, or the unilateral wheel)", where="wheel") from None
        zh1, vh1 = hub_motion()  # at t_k + dt (no feedthrough in hub_z, hub_v)
        zb, vb = step(zb, vb, zh, vh, zh1, vh1)
        zh, vh = zh1, vh1
        f = strut(zb - zh, vb - vh)
        if progress is not None and (k + 1) % 1000 == 0:
            progress(k + 1)
    body[n] = (zb, vb, -f / m_b)
    f_susp[n] = f_static - f
    set_inputs(f_susp[n], rz[n], rzd[n], rzdd[n], rzddd[n], (f_susp[n] - fs_prev) * rate)
    Y[n] = outputs()
    if not np.all(np.isfinite(body)):
        raise MewInputError("the body motion is not finite: the step is too large for the coupling", where="step")
    return RideResult(
        t=t, body_z=body[:, 0], body_v=body[:, 1], body_a=body[:, 2],
        hub_z=Y[:, 0], hub_v=Y[:, 1], hub_a=Y[:, 2], contact_force=Y[:, I_CONTACT],
        contact_lost=Y[:, I_LOST] > 0.5, travel=body[:, 0] - Y[:, 0], f_susp=f_susp, road_z=r.z,
        w=Y[:, I_LOST + 1:], load_n=float(wheel.load_n), dt=dt,
        info={"method": "co-simulation", "speed_kmh": float(speed_kmh), "hold": hold, "road_hold": road_hold,
              "coupling": coupling},
    )
