"""Monolithic reference: the body and the wheel's reduced state space as ONE linear system.

The wheel is :func:`mew.wheel.loaded_wheel` (inputs F_hub, z_road, z_road_dot, z_road_ddot; outputs
hub_z, hub_v, hub_a, contact_force, w_*: module docstring there), the body and the linear strut as in
:mod:`vehicle.quarter_car`: with ``x_w`` the wheel state, ``r = (z, z_dot, z_ddot)`` the road,

    F      = k (z_b - hub_z) + c (v_b - hub_v)      (strut tension perturbation = upward force on the hub)
    x_w'   = A x_w + B_F F + B_r r
    z_b'   = v_b,   v_b' = -F / m_b

``hub_z`` and ``hub_v`` are outputs of the wheel; any feedthrough of F into them is solved exactly
(the scalar loop ``F = a - b F``), so no iteration is needed. The closed system (state
``(x_w, z_b, v_b)``, input ``r``) is integrated exactly over each step ``dt`` on the road the co-simulated
wheel feels inside the step (the cubic piece of :func:`vehicle.road_profile.step_cubics`, or the former
quadratic with ``road_hold="quadratic"``; one ``expm``), so the two differ only by the co-simulation's
coupling error.
:func:`simulate_events_reference` is the reference that shares nothing: the continuous road and
exact contact events by an ODE solver.
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np
from scipy.linalg import expm

from mew.errors import MewInputError
from mew.params import WheelParams
from vehicle.master import KMH, RideResult, time_grid
from vehicle.quarter_car import QuarterCar
from vehicle.roads import RoadProfile, road_inputs, step_cubics

#: Outputs of :func:`quarter_car_state_space`, in order.
MONO_OUTPUTS: tuple[str, ...] = (
    "body_z", "body_v", "body_a", "hub_z", "hub_v", "hub_a", "contact_force", "travel", "strut_force",
    "w_0", "w_90", "w_180", "w_270",
)


def quarter_car_state_space(car: QuarterCar, wheel_ss) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of the coupled quarter car; input ``r = (z_road, z_road_dot, z_road_ddot)``,
    outputs :data:`MONO_OUTPUTS` (contact_force as the perturbation of the total, N).

    ``wheel_ss``: the wheel's ``control.StateSpace`` from ``loaded_wheel`` (labels used to find the
    channels). Only the linear strut is supported.
    """
    if not car.linear:
        raise MewInputError("the monolithic reference is linear: no damper curve or bump stops", where="car")
    ins, outs = list(wheel_ss.input_labels), list(wheel_ss.output_labels)
    A = np.asarray(wheel_ss.A, float)
    B = np.asarray(wheel_ss.B, float)
    C = np.asarray(wheel_ss.C, float)
    D = np.asarray(wheel_ss.D, float)
    iF = ins.index("F_hub")
    ir = [ins.index(n) for n in ("z_road", "z_road_dot", "z_road_ddot")]
    oz, ov = outs.index("hub_z"), outs.index("hub_v")
    n = A.shape[0]
    k, c, m = car.spring_k, car.damper_c, car.body_mass
    # F = k z_b + c v_b - (k C_z + c C_v) x_w - (k D_zr + c D_vr) r - (k D_zF + c D_vF) F
    alpha = 1.0 / (1.0 + k * D[oz, iF] + c * D[ov, iF])
    N = n + 2
    Fx = np.zeros(N)
    Fx[:n] = -(k * C[oz] + c * C[ov])
    Fx[n], Fx[n + 1] = k, c
    Fx *= alpha
    Fr = -alpha * (k * D[oz, ir] + c * D[ov, ir])
    Acl = np.zeros((N, N))
    Bcl = np.zeros((N, 3))
    Acl[:n, :n] = A
    Acl[:n] += np.outer(B[:, iF], Fx)
    Bcl[:n] = B[:, ir] + np.outer(B[:, iF], Fr)
    Acl[n, n + 1] = 1.0
    Acl[n + 1] = -Fx / m
    Bcl[n + 1] = -Fr / m
    rows_x, rows_r = [], []

    def wheel_out(name: str) -> None:
        j = outs.index(name)
        rows_x.append(np.concatenate([C[j], [0.0, 0.0]]) + D[j, iF] * Fx)
        rows_r.append(D[j, ir] + D[j, iF] * Fr)

    ez = np.zeros(N)
    ez[n] = 1.0
    ev = np.zeros(N)
    ev[n + 1] = 1.0
    rows_x += [ez, ev, -Fx / m]
    rows_r += [np.zeros(3), np.zeros(3), -Fr / m]
    for name in ("hub_z", "hub_v", "hub_a", "contact_force"):
        wheel_out(name)
    hz = rows_x[3].copy(), rows_r[3].copy()
    rows_x.append(ez - hz[0])
    rows_r.append(-hz[1])
    rows_x.append(Fx)
    rows_r.append(Fr)
    for name in MONO_OUTPUTS[9:]:
        wheel_out(name)
    return Acl, Bcl, np.array(rows_x), np.array(rows_r)


def simulate_monolithic(car: QuarterCar, params: WheelParams, road: RoadProfile, speed_kmh: float,
                        duration_s: float, dt: float = 1e-3, *, n_modes: int = 20, x0_m: float = 0.0,
                        wheel_ss=None, road_hold: str = "cubic") -> RideResult:
    """The quarter car over ``road`` at ``speed_kmh`` [km/h] for ``duration_s`` [s], sampled every ``dt``
    [s], as one linear system (module docstring). ``params``: the wheel; the static load is
    ``car.static_load(params.hub_mass, params.ring_mass)``. ``wheel_ss`` reuses a ``loaded_wheel(...).ss``
    built for that load and speed. ``road_hold``: the road inside a step, as in
    :func:`vehicle.master.cosimulate`. Returns the same :class:`RideResult` as the co-simulation."""
    from mew.wheel import loaded_wheel

    n, dt = time_grid(duration_s, dt)
    if not (isinstance(speed_kmh, int | float) and np.isfinite(speed_kmh) and speed_kmh >= 0):
        raise MewInputError(f"must be a finite number >= 0, got {speed_kmh!r}", where="speed_kmh")
    load = car.static_load(params.hub_mass, params.ring_mass)
    ss = wheel_ss if wheel_ss is not None else loaded_wheel(params, load, speed_kmh, n_modes=n_modes).ss
    A, B, C, D = quarter_car_state_space(car, ss)
    t = np.arange(n + 1) * dt
    r = road_inputs(road, speed_kmh * KMH, t, x0_m=x0_m)
    if road_hold == "cubic":
        acc, jerk = step_cubics(r.z, r.z_dot, dt)
    elif road_hold == "quadratic":
        acc, jerk = r.z_ddot, np.zeros(n + 1)
    else:
        raise MewInputError(f"unknown road hold {road_hold!r}; valid: cubic, quadratic", where="road_hold")
    R = np.column_stack([r.z, r.z_dot, acc])
    N = A.shape[0]
    # the road inside a step as the wheel FMU feels it (fmu_src.wheel_pair, road chain): z + zeta,
    # z' + zeta_v, z'' + zeta_a with zeta' = z' + zeta_v, zeta_v' = z'' + zeta_a, zeta_a' = z_dddot,
    # restarted at 0 every step; augmented state [x; zeta; zeta_v; zeta_a; z; z'; z''; z_dddot]
    M = np.zeros((N + 7, N + 7))
    M[:N, :N] = A
    M[:N, N:N + 3] = B  # the chain's part of the road seen
    M[:N, N + 3:N + 6] = B  # the held inputs' part
    M[N, N + 1] = M[N, N + 4] = 1.0
    M[N + 1, N + 2] = M[N + 1, N + 5] = 1.0
    M[N + 2, N + 6] = 1.0
    E = expm(M * dt)
    Ad, Bd = E[:N, :N], E[:N, N + 3:]
    X = np.empty((n + 1, N))
    x = np.zeros(N)
    X[0] = x
    BdR = np.column_stack([R, jerk])[:-1] @ Bd.T
    for k in range(n):
        x = Ad @ x + BdR[k]
        X[k + 1] = x
    # outputs at t_k from the state and the road at t_k (the co-simulation master records them so too)
    Y = X @ C.T + R @ D.T
    out = {name: Y[:, i] for i, name in enumerate(MONO_OUTPUTS)}
    cf = out["contact_force"] + load
    return RideResult(
        t=t, body_z=out["body_z"], body_v=out["body_v"], body_a=out["body_a"], hub_z=out["hub_z"],
        hub_v=out["hub_v"], hub_a=out["hub_a"], contact_force=cf, contact_lost=cf < 0, travel=out["travel"],
        f_susp=car.static_suspension_force() - out["strut_force"], road_z=r.z,
        w=np.column_stack([out[f"w_{a}"] for a in (0, 90, 180, 270)]), load_n=load, dt=dt,
        info={"method": "monolithic", "speed_kmh": float(speed_kmh), "n_states": N, "road_hold": road_hold},
    )


def modes_hz(car: QuarterCar, wheel_ss) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies [Hz] and damping ratios [-] of the coupled quarter car, ascending."""
    A = quarter_car_state_space(car, wheel_ss)[0]
    ev = np.linalg.eigvals(A)
    ev = ev[ev.imag >= 0]
    order = np.argsort(np.abs(ev))
    ev = ev[order]
    return np.abs(ev) / (2 * np.pi), -ev.real / np.abs(ev)


# --------------------------------------------------------------------------------------------------
# fine-step reference with exact contact events on the continuous road
# --------------------------------------------------------------------------------------------------
#: Longest integration step of the event reference [s] (issue 10: <= 0.05 ms).
EVENT_MAX_STEP = 5e-5


def _road_ppoly(road: RoadProfile, speed_mps: float, x0_m: float):
    """The road under the contact point as one piecewise polynomial in time with values
    ``(z, z_dot, z_ddot)`` [m, m/s, m/s^2]: the profile's own interpolant (a scipy ``PPoly`` in x) with
    its breakpoints mapped to times, so it is the continuous road, not a resampling of it."""
    from scipy.interpolate import PPoly

    sp = road._interp
    if not isinstance(sp, PPoly):  # pragma: no cover - the profile interpolants are PPoly subclasses
        raise MewInputError(f"the road interpolant {type(sp).__name__} is not piecewise polynomial", where="road")
    if speed_mps <= 0:
        raise MewInputError("the event reference needs a positive speed", where="speed_kmh")
    c = np.asarray(sp.c, dtype=float)  # (k, intervals), power of (x - x_i) descending
    k = c.shape[0]
    powers = np.arange(k - 1, -1, -1)
    ct = c * (speed_mps ** powers)[:, None]  # in powers of (t - t_i)
    d1 = np.vstack([np.zeros((1, ct.shape[1])), ct[:-1] * powers[:-1, None]])
    d2 = np.vstack([np.zeros((1, ct.shape[1])), d1[:-1] * powers[:-1, None]])
    coeffs = np.stack([ct, d1, d2], axis=-1)
    return PPoly(coeffs, (np.asarray(sp.x, dtype=float) - x0_m) / speed_mps, extrapolate=False)


def _closed_loop(car: QuarterCar, ss, n_extra_inputs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The body + wheel (``ss``: inputs F_hub, z, z', z'', then ``n_extra_inputs`` constant ones) as
    ``y' = A y + B [z, z', z'', 1]`` on ``y = (x_w, z_b, v_b)``, and the row of the strut force F
    on ``[y; z, z', z'', 1]`` (F = the upward force on the hub)."""
    ins, outs = list(ss.input_labels), list(ss.output_labels)
    A, B, C, D = (np.asarray(X, dtype=float) for X in (ss.A, ss.B, ss.C, ss.D))
    oz, ov = outs.index("hub_z"), outs.index("hub_v")
    if np.any(D[[oz, ov]] != 0.0):
        raise MewInputError("the wheel's hub_z/hub_v have feedthrough: not supported here", where="wheel")
    n = A.shape[0]
    N = n + 2
    Frow = np.zeros(N + 4)
    Frow[:n] = -(car.spring_k * C[oz] + car.damper_c * C[ov])
    Frow[n], Frow[n + 1] = car.spring_k, car.damper_c
    iF = ins.index("F_hub")
    Acl = np.zeros((N, N))
    Bcl = np.zeros((N, 4))
    Acl[:n, :n] = A
    Acl[:n] += np.outer(B[:, iF], Frow[:N])
    for j, name in enumerate(("z_road", "z_road_dot", "z_road_ddot")):
        Bcl[:n, j] = B[:, ins.index(name)]
    if n_extra_inputs:
        Bcl[:n, 3] = B[:, 4:4 + n_extra_inputs].sum(axis=1)  # the caller scales the constant columns
    Acl[n, n + 1] = 1.0
    Acl[n + 1] = -Frow[:N] / car.body_mass
    return Acl, Bcl, Frow


def simulate_events_reference(car: QuarterCar, params: WheelParams, road: RoadProfile, speed_kmh: float,
                              duration_s: float, dt: float = 1e-3, *, contact: str = "unilateral",
                              tread_stiffness: float = 1.0e7, tread_damping: float = 2.0e3, n_modes: int = 20,
                              x0_m: float = 0.0, max_step: float = EVENT_MAX_STEP, rtol: float = 1e-9,
                              built=None) -> RideResult:
    """The coupled quarter car and wheel on the continuous road with exact contact events: a
    reference that shares no stepping code with the co-simulation.

    The body, the linear strut and the wheel's contact (and, unilateral, flight) models of
    :func:`mew.wheel.loaded_wheel` / :func:`mew.wheel.flight_wheel` form one ODE per contact state,
    integrated by ``scipy.integrate.solve_ivp`` (DOP853, steps <= ``max_step`` [s], ``rtol``) with the
    road ``(z, z', z'')`` evaluated from the profile's interpolant at every stage (no hold, no
    sampling), and the switches located by ``solve_ivp`` events: take-off where the total contact
    force reaches 0, touch-down where the ring's contact point reaches the released tread's free end
    (its compression ``d`` relaxes off the ground as ``d' = -(k_t/c_t) d - w`` with ``w`` the damper's
    rate minus the compression's rate, the same Kelvin-Voigt tread as the FMU; ``d = 0`` without a
    damper). ``contact``: ``pinned`` (tread 0, the paper's ring), ``bilateral`` or ``unilateral``.
    Outputs are sampled every ``dt`` [s] as a :class:`RideResult` (contact force 0 in flight).
    ``built``: a ``loaded_wheel`` result for these parameters to reuse.
    """
    from scipy.integrate import solve_ivp

    from mew.wheel import loaded_wheel

    n_out, dt = time_grid(duration_s, dt)
    if contact not in ("pinned", "bilateral", "unilateral"):
        raise MewInputError(f"unknown contact mode {contact!r}", where="contact")
    if not car.linear:
        raise MewInputError("the event reference is linear: no damper curve or bump stops", where="car")
    k_t = 0.0 if contact == "pinned" else float(tread_stiffness)
    c_t = 0.0 if contact == "pinned" else float(tread_damping)
    if contact != "pinned" and k_t <= 0:
        raise MewInputError(f"{contact} contact needs tread_stiffness > 0", where="tread_stiffness")
    load = car.static_load(params.hub_mass, params.ring_mass)
    v = speed_kmh * KMH
    lw = built if built is not None else loaded_wheel(params, load, speed_kmh, n_modes=n_modes,
                                                      tread_stiffness=k_t, tread_damping=c_t)
    road_t = _road_ppoly(road, v, x0_m)
    t_out = np.arange(n_out + 1) * dt
    if not (road_t.x[0] <= 0.0 and road_t.x[-1] >= t_out[-1]):
        raise MewInputError(f"the road covers {road_t.x[0]:g}..{road_t.x[-1]:g} s of travel, the run needs "
                            f"0..{t_out[-1]:g} s", where="road")
    ssc = lw.ss
    outs_c = list(ssc.output_labels)
    n = np.asarray(ssc.A).shape[0]
    N = n + 2
    Ac, Bc, Fc = _closed_loop(car, ssc, 0)
    Cc, Dc = np.asarray(ssc.C, dtype=float), np.asarray(ssc.D, dtype=float)

    def wheel_rows(C: np.ndarray, D: np.ndarray, outs: list[str], name: str, Frow: np.ndarray,
                   const: np.ndarray | None) -> np.ndarray:
        """Row on [y; z, z', z'', 1] of a wheel output (its F_hub feedthrough through the strut)."""
        j = outs.index(name)
        r = np.zeros(N + 4)
        r[:n] = C[j]
        r += D[j, 0] * Frow
        r[N:N + 3] += D[j, 1:4]
        if const is not None:
            r[N + 3] += D[j, 4:] @ const
        return r

    # contact model: total contact force and the other outputs
    mode_rows = {}
    rows_c = {nm: wheel_rows(Cc, Dc, outs_c, nm, Fc, None) for nm in ("hub_z", "hub_v", "hub_a", "contact_force")}
    rows_c["contact_force"][N + 3] += load
    rows_c["w"] = np.array([wheel_rows(Cc, Dc, outs_c, f"w_{a}", Fc, None) for a in (0, 90, 180, 270)])
    mode_rows[0] = rows_c
    systems = {0: (np.pad(Ac, ((0, 1), (0, 1))), np.vstack([Bc, np.zeros((1, 4))]))}  # + the tread state d
    unilateral = contact == "unilateral"
    if unilateral:
        fw = lw.flight
        ssf = fw.ss
        outs_f = list(ssf.output_labels)
        Af_, Bf_, Ff = _closed_loop(car, ssf, 1)
        Bf_[:n, 3] *= load  # F_lost = load_n in flight
        Cf, Df = np.asarray(ssf.C, dtype=float), np.asarray(ssf.D, dtype=float)
        const = np.array([load])
        rows_f = {nm: wheel_rows(Cf, Df, outs_f, nm, Ff, const) for nm in ("hub_z", "hub_v", "hub_a")}
        rows_f["contact_force"] = np.zeros(N + 4)
        rows_f["w"] = np.array([wheel_rows(Cf, Df, outs_f, f"w_{a}", Ff, const) for a in (0, 90, 180, 270)])
        pen = wheel_rows(Cf, Df, outs_f, "penetration", Ff, const)
        comp = pen.copy()
        comp[N + 3] += fw.static_compression  # total tread compression c on [y; r, 1]
        mode_rows[1] = rows_f
        A1 = np.zeros((N + 1, N + 1))
        A1[:N, :N] = Af_
        B1 = np.zeros((N + 1, 4))
        B1[:N] = Bf_
        if c_t > 0:
            # d' = -(k_t/c_t) d + c' - (F_contact - k_t c) / c_t, with c' = pen' = C_pen y' + z' on the
            # continuous road (C_pen has no velocity part, so it sees only the flight model's positions)
            A1[N, N] = -k_t / c_t
            Fcon = rows_c["contact_force"]
            wrow = -(Fcon - k_t * comp) / c_t
            A1[N, :N] += wrow[:N] + comp[:N] @ Af_
            B1[N] += wrow[N:] + comp[:N] @ Bf_
            B1[N, 1] += comp[N]  # d/dt of comp's z_road term: z_road_dot
        systems[1] = (A1, B1)

    # the road polynomial of each interval, evaluated by hand (PPoly.__call__ costs ~50 us a call)
    bps = road_t.x.tolist()
    cz = road_t.c[:, :, 0].T.tolist()  # per interval: coefficients of (t - t_i)^3..^0
    last = [0]

    def road_at(t: float) -> np.ndarray:
        i = last[0]
        if not bps[i] <= t < bps[i + 1]:
            i = min(max(bisect_right(bps, t) - 1, 0), len(bps) - 2)
            last[0] = i
        s = t - bps[i]
        c3, c2, c1, c0 = cz[i][-4:] if len(cz[i]) >= 4 else [0.0] * (4 - len(cz[i])) + cz[i]
        return np.array([((c3 * s + c2) * s + c1) * s + c0, (3.0 * c3 * s + 2.0 * c2) * s + c1,
                         6.0 * c3 * s + 2.0 * c2, 1.0])

    def force(mode: int, y: np.ndarray, r: np.ndarray) -> float:
        return float(mode_rows[0]["contact_force"] @ np.concatenate([y[:N], r]))

    def gap(y: np.ndarray, r: np.ndarray) -> float:
        return float(k_t * (y[N] - comp @ np.concatenate([y[:N], r])))

    def make_fun(mode: int):
        A, B = systems[mode]

        def fun(t: float, y: np.ndarray) -> np.ndarray:
            return A @ y + B @ road_at(t)
        return fun

    def ev_takeoff(t, y):
        return force(0, y, road_at(t))

    def ev_touchdown(t, y):
        return gap(y, road_at(t))

    for ev in (ev_takeoff, ev_touchdown):
        ev.terminal, ev.direction = True, -1.0

    Y = np.zeros((n_out + 1, N + 1))
    modes = np.zeros(n_out + 1, dtype=int)
    y = np.zeros(N + 1)
    mode, t0, i_next = 0, 0.0, 0
    events: list[tuple[float, int]] = []
    atol = 1e-12
    while True:
        te = t_out[i_next:]
        with np.errstate(invalid="ignore"):  # scipy's error norm is 0/0 on a first step that is exact
            sol = solve_ivp(make_fun(mode), (t0, t_out[-1]), y, method="DOP853", t_eval=te, rtol=rtol, atol=atol,
                            max_step=max_step,
                            events=(ev_takeoff if mode == 0 else ev_touchdown) if unilateral else None)
        # solve_ivp returns plain empty lists when no t_eval point was reached before the event (two
        # events between output samples)
        t_got = np.asarray(sol.t, dtype=float)
        if not sol.success:
            raise MewInputError(f"the event reference failed at t = {t_got[-1] if t_got.size else t0:g} s: "
                                f"{sol.message}", where="reference")
        k = t_got.size
        if k:
            Y[i_next:i_next + k] = np.asarray(sol.y).T
        modes[i_next:i_next + k] = mode
        i_next += k
        if sol.status != 1:
            break
        t_ev = float(sol.t_events[0][0])
        y = np.array(sol.y_events[0][0], dtype=float)
        r = road_at(t_ev)
        if mode == 0:  # take-off: the tread is released with its present compression
            y[N] = float(comp @ np.concatenate([y[:N], r])) if c_t > 0 else 0.0
        else:
            y[N] = 0.0
        mode = 1 - mode
        events.append((t_ev, mode))
        t0 = t_ev
        if i_next > n_out or len(events) > 100_000:
            break
    R = np.array([road_at(t) for t in t_out])
    Z = np.hstack([Y[:, :N], R])
    out = {nm: np.empty(n_out + 1) for nm in ("hub_z", "hub_v", "hub_a", "contact_force")}
    W = np.empty((n_out + 1, 4))
    for md in (0, 1) if unilateral else (0,):
        sel = modes == md
        for nm in out:
            out[nm][sel] = Z[sel] @ mode_rows[md][nm]
        W[sel] = Z[sel] @ mode_rows[md]["w"].T
    F = Z @ Fc
    if unilateral:
        F[modes == 1] = Z[modes == 1] @ Ff
    body_z, body_v = Y[:, n], Y[:, n + 1]
    return RideResult(
        t=t_out, body_z=body_z, body_v=body_v, body_a=-F / car.body_mass, hub_z=out["hub_z"], hub_v=out["hub_v"],
        hub_a=out["hub_a"], contact_force=out["contact_force"], contact_lost=modes == 1,
        travel=body_z - out["hub_z"], f_susp=car.static_suspension_force() - F, road_z=R[:, 0], w=W, load_n=load,
        dt=dt, info={"method": "event reference (solve_ivp DOP853)", "speed_kmh": float(speed_kmh),
                     "contact": contact, "max_step": max_step, "rtol": rtol, "events": events},
    )
