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

from mew.errors import MewWarning
from mew.linear import HUB_FORCE, ROAD, PointResponse
from mew.params import WheelParams
from mew.reduce import reduce
from mew.system import System, assemble

DEFLECTION_ANGLES = (0.0, 90.0, 180.0, 270.0)


@dataclass
class LoadedWheel:
    """The reduced model and what it was built from."""

    ss: control.StateSpace
    system: System
    notes: list[str]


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
    ss = reduce(system, [HUB_FORCE, ROAD], outputs, n_modes=n_modes, f_max=None, name="mew_wheel")
    return LoadedWheel(ss, system, notes)
