"""The loaded rolling wheel as a reduced input-output model: the physics behind the wheel FMU.

:func:`loaded_wheel` builds the axisymmetric wheel (ring + smeared foundation, rotation when rolling)
pressed on flat ground by ``load_n``, with the hub as a vertical rigid body (``hub_mass``), in the
ground-fixed frame, and reduces it (:func:`mew.reduce.reduce`) to a ``control.StateSpace`` with

inputs   F_hub [N]        upward force on the hub, perturbation about static equilibrium
         z_road [m], z_road_dot [m/s], z_road_ddot [m/s^2]   road height under the contact point, up +
outputs  hub_z [m], hub_v [m/s], hub_a [m/s^2]   hub vertical motion about static equilibrium, up +
         contact_force [N]   perturbation of the total upward contact force
         w_<angle> [m]       radial ring deflection relative to the hub at ground-fixed angles (deg from
                             the contact point, increasing toward the rear/up the back)

Static equilibrium: the ground carries ``load_n``; total contact force = load_n + contact_force.

With ``tread_stiffness > 0`` the ring is not pinned: a radial tread spring joins its contact point
to the road, and :func:`flight_wheel` gives the same wheel with the tread released, on the same states
(exact switching for unilateral contact in the FMU).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np

from mew.errors import MewInputError, MewWarning
from mew.linear import HUB_FORCE, ROAD, PointForce, PointResponse, road_mode
from mew.params import WheelParams
from mew.reduce import reduce_with_basis, ritz_basis
from mew.system import System, assemble

DEFLECTION_ANGLES = (0.0, 90.0, 180.0, 270.0)


@dataclass
class LoadedWheel:
    """The reduced model and what it was built from.

    ss: the reduced loaded model (see module docstring); system: the assembled loaded system; T: its
    Ritz basis (q = T p + q_road z_road, states [p, p']); q_road: the road's constraint mode.
    """

    ss: control.StateSpace
    system: System
    notes: list[str]
    T: np.ndarray | None = None
    q_road: np.ndarray | None = None
    flight: FlightWheel | None = None


@dataclass
class FlightWheel:
    """The same wheel with the tread spring released (contact lost), on the contact model's states.

    ss: inputs [F_hub, z_road, z_road_dot, z_road_ddot, F_lost] (F_lost: the static contact load no
    longer carried, N: the model is about the loaded equilibrium, so in flight F_lost = load_n);
    outputs [hub_z, hub_v, hub_a, penetration (tread compression beyond its static value, m; contact
    resumes when the total compression load/k_t + penetration turns positive), w_<angle>]. The state is
    the contact model's, so switching between them is exact.
    """

    ss: control.StateSpace
    static_compression: float


def loaded_wheel(params: WheelParams, load_n: float = 3000.0, speed_kmh: float = 0.0, *, n_modes: int = 20,
                 harmonics: int = 40, hoop_tension: bool = True, foundation: str = "smeared_foundation",
                 include_n0: bool = False, tread_stiffness: float = 0.0, tread_damping: float = 0.0,
                 deflection_angles=DEFLECTION_ANGLES) -> LoadedWheel:
    """Reduced model of the loaded wheel with a vertical hub (see module docstring).

    n_modes: fixed-interface (Eq. 60, pinned contact, hub held) Arnoldi modes kept; the hub's static
    constraint mode is added, so the model has 2 (n_modes + 1) states at rest (a rolling wheel's
    complex mode shapes give two Ritz vectors each). foundation: 'smeared_foundation' or
    'discrete_hinges' (refused while rolling: time-periodic, see :mod:`mew.terms.rotation`).
    tread_stiffness [N/m], tread_damping [N s/m]: 0 pins the ring to the road (Eq. 60, the paper);
    a positive stiffness puts a radial tread spring between them instead (:func:`_tread_models`), which
    is what unilateral contact (:func:`flight_wheel`) needs.
    """
    if not (np.isfinite(tread_stiffness) and tread_stiffness >= 0 and np.isfinite(tread_damping)
            and tread_damping >= 0):
        raise MewInputError(f"tread_stiffness and tread_damping must be finite and >= 0, got "
                            f"{tread_stiffness!r}, {tread_damping!r}")
    from mew.errors import MewPhysicsError

    if foundation not in ("smeared_foundation", "discrete_hinges"):
        raise MewInputError(f"foundation must be 'smeared_foundation' or 'discrete_hinges', got {foundation!r}")
    if foundation == "discrete_hinges" and speed_kmh > 0:
        raise MewPhysicsError(
            "discrete hinges on a rolling wheel in contact are time-periodic (hinges pass the contact at "
            "N*Omega): no linear time-invariant model exists; use the smeared foundation when rolling"
        )
    physics = ["ring", foundation, "hub_mass", "ground_contact"]
    if speed_kmh > 0:
        physics.append("rotation")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MewWarning)
        system = assemble(params, physics, harmonics=harmonics, frame="ground", speed_kmh=speed_kmh,
                          load_n=load_n, hub_dofs=("z",), hoop_tension=hoop_tension, include_n0=include_n0)
    notes = list(system.notes) + [str(w.message) for w in caught if str(w.message) not in system.notes]
    outputs = ["hub_z", "hub_v", "hub_a", "contact_force"] + [
        PointResponse(a, "radial", "displacement", relative=True, name=f"w_{a:g}") for a in deflection_angles
    ]
    if tread_stiffness > 0:
        ss, fss, T = _tread_models(system, float(tread_stiffness), float(tread_damping), n_modes, deflection_angles)
        notes.append(f"contact through a tread spring of {tread_stiffness:g} N/m and {tread_damping:g} N s/m "
                     "(not in the paper: its ring is pinned to the road)")
        fw = FlightWheel(fss, float(load_n) / float(tread_stiffness))
        return LoadedWheel(ss, system, notes, T, None, fw)
    ss, T = reduce_with_basis(system, [HUB_FORCE, ROAD], outputs, n_modes=n_modes, f_max=None, name="mew_wheel")
    return LoadedWheel(ss, system, notes, T, road_mode(system))


def _tread_models(pinned: System, k_t: float, c_t: float, n_modes: int, deflection_angles):
    """Contact (tread spring on) and flight (off) reduced models on one Ritz basis.

    The tread is a radial spring k_t [N/m] and dashpot c_t [N s/m] between the ring's contact point
    and the road, pre-loaded by the static load; the static ring state and the contact-geometry
    stiffness Kgeo are those of the pinned solution (a single contact point at theta = 0). Penetration
    p = h(0) q + z_road (the ring point's downward displacement plus the road's rise); the tread force
    perturbation is k_t p + c_t (h q' + Omega h' q + z_road'), the last terms because the tread material
    at the contact moves through the ground-fixed point at the spin rate.
    """
    from dataclasses import replace

    from mew.reduce import m_orthonormalise

    b = pinned.basis
    th = float(pinned.contact.theta[0])
    h = b.down_gradient(th)[0]
    h1 = b.down_gradient(th, 1)[0]
    h1[b.n_ring :] = 0.0
    W = pinned.omega
    base = replace(pinned, contact=None, mats=pinned.mats.copy())  # K keeps Kgeo (static preload geometry)
    tread = replace(base, mats=base.mats.copy())
    tread.mats.K = tread.mats.K + k_t * np.outer(h, h) + c_t * W * np.outer(h, h1)
    tread.mats.C = tread.mats.C + c_t * np.outer(h, h)
    lost = PointForce(0.0, "radial", name="F_lost")
    flight = replace(base, mats=base.mats.copy())
    flight.mats.K = flight.mats.K - pinned.contact.Kgeo
    T = m_orthonormalise(np.hstack([ritz_basis(tread, [HUB_FORCE, lost], n_modes, None),
                                     ritz_basis(flight, [HUB_FORCE, lost], n_modes, None)]), pinned.M)
    nz = T.shape[1]
    iz = b.index("hub_z")
    w_rows = [b.shapes(np.deg2rad(a), absolute=False)[1][0] for a in deflection_angles]
    models = {}
    for name, s in (("contact", tread), ("flight", flight)):
        M, C, K = (T.T @ X @ T for X in (s.M, s.C, np.real(s.mats.K)))
        Minv = np.linalg.inv(M)
        F = np.zeros((b.size, 5))
        F[iz, 0] = 1.0  # F_hub
        if name == "contact":
            F[:, 1] = -k_t * h  # road height compresses the tread
            F[:, 2] = -c_t * h
        else:
            F[:, 4] = h  # F_lost: the removed upward static force, i.e. a downward force at the contact
        A = np.block([[np.zeros((nz, nz)), np.eye(nz)], [-Minv @ K, -Minv @ C]])
        B = np.vstack([np.zeros((nz, 5)), Minv @ (T.T @ F)])
        rows_C, rows_D = [], []
        pos = np.hstack([T, np.zeros_like(T)])
        vel = np.hstack([np.zeros_like(T), T])
        acc_C, acc_D = T @ A[nz:], T @ B[nz:]
        for r in (pos, vel):
            rows_C.append(r[iz])
            rows_D.append(np.zeros(5))
        rows_C.append(acc_C[iz])
        rows_D.append(acc_D[iz])
        pen_C = h @ pos
        pen_D = np.array([0.0, 1.0, 0.0, 0.0, 0.0])
        if name == "contact":
            rows_C.append(k_t * pen_C + c_t * (h @ vel + W * (h1 @ pos)))
            rows_D.append(k_t * pen_D + c_t * np.array([0.0, 0.0, 1.0, 0.0, 0.0]))
        else:
            rows_C.append(pen_C)
            rows_D.append(pen_D)
        for r in w_rows:
            rows_C.append(r @ pos)
            rows_D.append(np.zeros(5))
        wn = [f"w_{a:g}" for a in deflection_angles]
        ins = ["F_hub", "z_road", "z_road_dot", "z_road_ddot", "F_lost"]
        if name == "contact":
            Cm, Dm = np.array(rows_C), np.array(rows_D)[:, :4]
            models[name] = control.ss(A, B[:, :4], Cm, Dm, inputs=ins[:4],
                                      outputs=["hub_z", "hub_v", "hub_a", "contact_force"] + wn, name="mew_wheel")
        else:
            models[name] = control.ss(A, B, np.array(rows_C), np.array(rows_D), inputs=ins,
                                      outputs=["hub_z", "hub_v", "hub_a", "penetration"] + wn,
                                      name="mew_wheel_flight")
    return models["contact"], models["flight"], T


def flight_wheel(loaded: LoadedWheel) -> FlightWheel:
    """The flight model of a tread-contact wheel (built with ``tread_stiffness > 0``)."""
    if loaded.flight is None:
        raise MewInputError(
            "unilateral contact needs a tread spring (tread_stiffness > 0): a pinned contact point cannot "
            "release and land smoothly (every touch-down would be a rigid impact on the ring)"
        )
    return loaded.flight
