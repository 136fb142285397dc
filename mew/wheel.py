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
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np

from mew.errors import MewWarning
from mew.linear import HUB_FORCE, ROAD, PointForce, PointResponse, build, road_mode, state_space_matrices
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


@dataclass
class FlightWheel:
    """The same wheel off the ground (contact lost), for unilateral contact.

    ss: inputs [F_hub, F_lost] (F_lost: the static contact load no longer carried, N: the model is
    about the loaded equilibrium, so in flight F_lost = load_n); outputs [hub_z, hub_v, hub_a,
    bottom_z (height of the ring's lowest point about its loaded position, up +, m), w_<angle>].
    State maps by M-orthogonal projection of the full coordinates q (contact model: q = T_c p +
    q_road z_road; flight model: q = T_f p_f):

        x_flight  = to_flight  @ x_contact + road_to_flight  * z_road + road_rate_to_flight  * z_road_dot
        x_contact = to_contact @ x_flight  + road_to_contact * z_road + road_rate_to_contact * z_road_dot
    """

    ss: control.StateSpace
    to_flight: np.ndarray
    to_contact: np.ndarray
    road_to_flight: np.ndarray
    road_rate_to_flight: np.ndarray
    road_to_contact: np.ndarray
    road_rate_to_contact: np.ndarray


def loaded_wheel(params: WheelParams, load_n: float = 3000.0, speed_kmh: float = 0.0, *, n_modes: int = 20,
                 harmonics: int = 40, hoop_tension: bool = True,
                 deflection_angles=DEFLECTION_ANGLES) -> LoadedWheel:
    """Reduced model of the loaded wheel with a vertical hub (see module docstring).

    n_modes: fixed-interface (Eq. 60, pinned contact, hub held) Arnoldi modes kept; the hub's static
    constraint mode is added, so the model has 2 (n_modes + 1) states.
    """
    physics = ["ring", "smeared_foundation", "hub_mass", "ground_contact"]
    if speed_kmh > 0:
        physics.append("rotation")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MewWarning)
        system = assemble(params, physics, harmonics=harmonics, frame="ground", speed_kmh=speed_kmh,
                          load_n=load_n, hub_dofs=("z",), hoop_tension=hoop_tension)
    notes = list(system.notes) + [str(w.message) for w in caught if str(w.message) not in system.notes]
    outputs = ["hub_z", "hub_v", "hub_a", "contact_force"] + [
        PointResponse(a, "radial", "displacement", relative=True, name=f"w_{a:g}") for a in deflection_angles
    ]
    ss, T = reduce_with_basis(system, [HUB_FORCE, ROAD], outputs, n_modes=n_modes, f_max=None, name="mew_wheel")
    return LoadedWheel(ss, system, notes, T, road_mode(system))


def flight_wheel(loaded: LoadedWheel, *, n_modes: int = 20, deflection_angles=DEFLECTION_ANGLES) -> FlightWheel:
    """The wheel of ``loaded`` with the contact released, and the state maps between the two models.

    The flight model uses the same coordinates (perturbations about the loaded equilibrium); losing
    the contact removes the static upward contact force, which enters as a downward point force
    F_lost at the contact point (radial outward at theta = 0).
    """
    from dataclasses import replace

    sys_c = loaded.system
    sys_f = replace(sys_c, contact=None, mats=sys_c.mats.copy())
    sys_f.mats.K = sys_f.mats.K - sys_c.contact.Kgeo  # no contact, no contact-geometry stiffness
    lost = PointForce(0.0, "radial", name="F_lost")
    outputs = ["hub_z", "hub_v", "hub_a", PointResponse(0.0, "radial", "displacement", name="bottom_down")] + [
        PointResponse(a, "radial", "displacement", relative=True, name=f"w_{a:g}") for a in deflection_angles
    ]
    # flight basis = the contact model's space (so losing contact is lossless) + the road mode + the
    # free wheel's own modes; regaining contact projects onto the constraint (a plastic impact)
    from mew.reduce import _m_orthonormalise

    Tf = _m_orthonormalise(np.hstack([loaded.T, loaded.q_road[:, None],
                                      ritz_basis(sys_f, [HUB_FORCE, lost], n_modes, None)]), sys_c.M)
    model = build(sys_f, [HUB_FORCE, lost], outputs, Tf)
    A, B, C, D = state_space_matrices(model)
    C[3] *= -1.0  # bottom point height (up +) = - its radial (downward at theta = 0) displacement
    D[3] *= -1.0
    names = list(model.output_names)
    names[3] = "bottom_z"
    ss = control.ss(A, B, C, D, inputs=model.input_names, outputs=names, name="mew_wheel_flight")
    M = sys_c.M
    Tc, qr = loaded.T, loaded.q_road
    Pf = Tf.T @ M  # p_f = Tf^T M q  (Tf M-orthonormal)
    Pc = Tc.T @ M
    nc, nf = Tc.shape[1], Tf.shape[1]
    to_flight = np.zeros((2 * nf, 2 * nc))
    to_flight[:nf, :nc] = Pf @ Tc
    to_flight[nf:, nc:] = Pf @ Tc
    to_contact = np.zeros((2 * nc, 2 * nf))
    to_contact[:nc, :nf] = Pc @ Tf
    to_contact[nc:, nf:] = Pc @ Tf
    def pad(v: np.ndarray, upper: bool) -> np.ndarray:
        out = np.zeros(2 * v.size)
        if upper:
            out[: v.size] = v
        else:
            out[v.size :] = v
        return out

    return FlightWheel(ss, to_flight, to_contact, pad(Pf @ qr, True), pad(Pf @ qr, False),
                       pad(-(Pc @ qr), True), pad(-(Pc @ qr), False))
