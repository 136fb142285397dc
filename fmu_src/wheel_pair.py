"""The wheel FMU's model as a switched pair (:mod:`fmu_src.switched`): contact and flight on one state.

Built from the FMU parameters (:func:`fmu_src.wheel_model.build_wheel`). State
``x = [xw; d; zeta; zeta_v; zeta_a; phi_F]``: ``xw`` the reduced wheel's states about the loaded static
equilibrium (:func:`mew.wheel.loaded_wheel`; the contact and flight models share them), ``d`` [m] the
compression of the released tread (flight only), ``zeta`` [m], ``zeta_v`` [m/s], ``zeta_a`` [m/s^2] the
road chain, ``phi_F`` [N] the force chain. Input ``u = [F_susp, z_road, z_road_dot, z_road_ddot, 1,
z_road_dddot, F_susp_dot]`` (table units; the constant 1 carries the static load and the static F_susp;
it stays at index 4 so that the input derivatives are appended after it).

Road and force chains. Over a step the inputs are held as set (their values at the instant they were set,
``s`` = time since then), and the road and the force the wheel feels inside the step are the
polynomials those values describe:

    road   z(s) = z + z' s + z'' s^2/2 + z''' s^3/6      (inputs z_road .. z_road_dddot)
    force  F(s) = F_susp + F_susp_dot s                 (inputs F_susp, F_susp_dot)

realised exactly by the linear chain states ``zeta' = z' + zeta_v``, ``zeta_v' = z'' + zeta_a``, ``zeta_a' = z'''`` and ``phi_F' = F_susp_dot``,
so the wheel sees ``z + zeta``, ``z' + zeta_v``, ``z'' + zeta_a`` and ``F_susp + phi_F``; the road
states are zeroed whenever a road input is set, ``phi_F`` whenever F_susp is set (the inputs are the
values at that instant). With ``z''' = F_susp_dot = 0`` this is the former quadratic road and held
force. The road chain is the exact solution for a cubic road (tests/test_input_chains.py: 1e-12); the
master (:mod:`vehicle.master`) passes per step the cubic Hermite piece of the road between the two
communication points (z, z' at both ends) and the suspension force extrapolated linearly from its last
two values, which makes the coupling second order. (Without a chain, class B at 60 km/h and 1 ms, the
contact force was 0.98 kN RMS off the continuous-road reference; ``road_chain=False`` gives the plain
staircase.)

mode 0, contact: ``xw' = A_c xw + B_c u_c``, ``d' = 0``; guard = total contact force ``F`` [N]
    (``load_n`` at rest; take-off when it reaches 0). Exit reset: ``d := c`` (the tread is released
    with its present compression ``c = load_n / k_t + penetration``), or ``d := 0`` without a damper.
mode 1, flight: ``xw' = A_f xw + B_f u_f``, ``d' = -(k_t / c_t) d + c' - (F - k_t c) / c_t`` (a
    massless Kelvin-Voigt tread off the ground relaxes; ``c'`` is the rate of ``c`` (ring and road),
    ``F`` the contact model's force, whose damper also sees the material's transport at the spin
    rate; without a damper ``d = 0``); guard ``k_t (d - c)`` [N] > 0 while the ring's contact point
    is above the tread's free end. Touch-down when it reaches 0; exit reset ``d := 0``. At touch-down
    the tread force is ``c_t`` times the closing speed (>= 0), at take-off 0, so with the tread
    damper neither switch chatters and neither pulls on the road.

Pinned (``tread_stiffness`` 0, the paper's ring) and bilateral wheels (``unilateral`` false) have
the contact model only (``bilateral`` true): mode 1 is the same model with the guard's sign flipped,
so the mode only tracks the sign of the contact force (``contact_lost`` while it is negative); the
FMU discards a step with an event unless ``discard_on_contact_loss`` is false.

Outputs (:data:`fmu_src.wheel_model.OUTPUTS` order) are rows on ``[x; u]`` per mode; in flight the
contact force is 0. ``contact_lost`` is ``mode == 1``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fmu_src.switched import Mode, SwitchedPair
from fmu_src.wheel_model import OUTPUTS, build_wheel, static_suspension_force

#: Arming tolerance of both guards relative to the static load (N per N).
GUARD_TOL_REL = 1e-9
CONTACT, FLIGHT = 0, 1


@dataclass
class WheelPair:
    """The switched pair and its outputs: ``pair`` (modes CONTACT, FLIGHT), ``Y`` (2, p, n + m) output
    rows per mode in :data:`OUTPUTS` order, ``x0`` the state at static equilibrium (zeros), and the
    constants it was built with (``load_n`` [N], ``f_static`` [N], ``k_t`` [N/m], ``c_t`` [N s/m],
    ``static_compression`` [m]); ``road_states`` / ``force_states``: the chain states zeroed when a road
    input / F_susp is set."""

    pair: SwitchedPair
    Y: np.ndarray
    x0: np.ndarray
    load_n: float
    f_static: float
    k_t: float
    c_t: float
    static_compression: float
    notes: list[str]
    road_states: tuple[int, ...] = ()
    bilateral: bool = False
    force_states: tuple[int, ...] = ()

    @property
    def n_states(self) -> int:
        """n (wheel states + 1)."""
        return self.pair.n

    def outputs(self, mode: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Outputs (OUTPUTS order) in ``mode`` at state x and input u (with the constant 1)."""
        n = self.pair.n
        Y = self.Y[mode]
        return Y[:, :n] @ x + Y[:, n:] @ u


def wheel_pair(params: Mapping[str, float | int | bool], built=None, road_chain: bool = True) -> WheelPair:
    """The unilateral wheel's switched pair for the FMU parameters (``tread_stiffness`` > 0).

    ``built``: the ``(LoadedWheel, FlightWheel, WheelParams)`` of :func:`build_wheel` for these
    parameters if already at hand (it is the expensive part)."""
    lw, fw, p = built if built is not None else build_wheel(params)
    load = float(params["load_n"])
    f_static = static_suspension_force(load, p)
    k_t, c_t = float(params["tread_stiffness"]), float(params["tread_damping"])
    Ac, Bc = np.asarray(lw.ss.A, dtype=float), np.asarray(lw.ss.B, dtype=float)
    nw = Ac.shape[0]
    i_d = nw  # released tread compression d
    # road chain (offsets of height, velocity, acceleration since the road was set) and force chain
    iz, izv, iza, iph = nw + 1, nw + 2, nw + 3, nw + 4
    n, m = (nw + 5, 7) if road_chain else (nw + 1, 5)
    # inputs of the physics models from u = [F_susp, z, zd, zdd, 1, zddd, Fd] and the chain states
    Tc = np.zeros((4, m))
    Tc[0, 0], Tc[0, 4] = -1.0, f_static  # F_hub = f_static - F_susp (up, perturbation)
    Tc[1, 1] = Tc[2, 2] = Tc[3, 3] = 1.0
    Tf = np.vstack([Tc, np.eye(m)[4] * load])  # F_lost = load_n in flight
    Sc = np.zeros((4, n))
    if road_chain:
        Sc[1, iz] = Sc[2, izv] = Sc[3, iza] = 1.0  # the road seen: z + zeta, z' + zeta_v, z'' + zeta_a
        Sc[0, iph] = -1.0  # the force seen: F_susp + phi_F
    Sf = np.vstack([Sc, np.zeros((1, n))])
    y_names = [nm for nm in OUTPUTS]
    jf = y_names.index("contact_force")

    def system(A: np.ndarray, B: np.ndarray, T: np.ndarray, S: np.ndarray, relax: float):
        A2 = np.zeros((n, n))
        A2[:nw, :nw] = A
        A2[:nw] += B @ S
        A2[i_d, i_d] = relax
        B2 = np.zeros((n, m))
        B2[:nw] = B @ T
        if road_chain:  # zeta' = zd + zeta_v, zeta_v' = zdd + zeta_a, zeta_a' = zddd, phi_F' = Fd
            A2[iz, izv] = A2[izv, iza] = 1.0
            B2[iz, 2] = B2[izv, 3] = B2[iza, 5] = B2[iph, 6] = 1.0
        return A2, B2

    def outputs(ss, names: list[str], T: np.ndarray, S: np.ndarray) -> np.ndarray:
        outs = list(ss.output_labels)
        idx = [outs.index(nm) for nm in names]
        C, D = np.asarray(ss.C, dtype=float)[idx], np.asarray(ss.D, dtype=float)[idx]
        Cx = np.zeros((len(idx), n))
        Cx[:, :nw] = C
        return np.hstack([Cx + D @ S, D @ T])

    Yc = outputs(lw.ss, y_names, Tc, Sc)
    Yc[jf, n + 4] += load
    A_c, B_c = system(Ac, Bc, Tc, Sc, 0.0)
    guard_c = Yc[jf].copy()
    tol = GUARD_TOL_REL * load
    if fw is None:  # pinned or bilateral: one model; its guard only reports where the force turns negative
        pair = SwitchedPair((Mode("contact", A_c, B_c, guard_c), Mode("contact (force < 0)", A_c, B_c, -guard_c)),
                            guard_tol=tol, outputs=(Yc, Yc))
        return WheelPair(pair, np.array([Yc, Yc]), np.zeros(n), load, f_static, k_t, c_t,
                         load / k_t if k_t > 0 else 0.0, list(lw.notes), (iz, izv, iza) if road_chain else (),
                         bilateral=True, force_states=(iph,) if road_chain else ())
    Af, Bf = np.asarray(fw.ss.A, dtype=float), np.asarray(fw.ss.B, dtype=float)
    # flight outputs: contact force 0
    Yf = outputs(fw.ss, [nm if nm != "contact_force" else "penetration" for nm in y_names], Tf, Sf)
    pen = Yf[jf].copy()  # penetration (perturbation of the tread compression), m
    Yf[jf] = 0.0
    comp = pen.copy()
    comp[n + 4] += load / k_t  # total tread compression c, m
    A_f, B_f = system(Af, Bf, Tf, Sf, -k_t / c_t if c_t > 0 else 0.0)
    if c_t > 0:
        # released tread: d' = -(k_t/c_t) d + c' - (F - k_t c) / c_t, with c' the rate of the compression
        # (ring and road) and F the contact model's force (its damper also sees the material's transport
        # at the spin rate): at take-off (F = 0, d = c) the flight guard starts with zero slope, at
        # touch-down F = c_t (c' - d') >= 0
        rate = np.r_[comp[:n] @ A_c, comp[:n] @ B_c]
        if not road_chain:
            rate[n + 1 : n + 4] = 0.0  # the held road does not move
        e = rate - (guard_c - k_t * comp) / c_t
        A_f[i_d, :] += e[:n]
        B_f[i_d, :] += e[n:]
    guard_f = -k_t * comp
    guard_f[i_d] += k_t
    R_c = np.hstack([np.eye(n), np.zeros((n, m))])
    R_c[i_d] = comp if c_t > 0 else 0.0
    R_f = np.hstack([np.eye(n), np.zeros((n, m))])
    R_f[i_d] = 0.0
    pair = SwitchedPair((Mode("contact", A_c, B_c, guard_c, R_c), Mode("flight", A_f, B_f, guard_f, R_f)),
                        guard_tol=tol, outputs=(Yc, Yf))
    return WheelPair(pair, np.array([Yc, Yf]), np.zeros(n), load, f_static, k_t, c_t, load / k_t, list(lw.notes),
                     (iz, izv, iza) if road_chain else (), force_states=(iph,) if road_chain else ())
