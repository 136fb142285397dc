"""Physics terms: each adds to the system matrices; names are the vocabulary used everywhere.

The registry maps a term name to its function and fixes the order of assembly (rotation last: it
transforms what the others built; hysteretic damping after the elastic terms it scales, mass damping after every mass).
"""

from __future__ import annotations

from collections.abc import Callable

from mew.terms.base import Context, Matrices
from mew.terms.fields import add_foundation_defect, add_mass_defect, add_ring_defect
from mew.terms.foundation import add_hysteretic, add_smeared_foundation
from mew.terms.hinges import add_discrete_hinges, add_slack_hinges
from mew.terms.masses import add_hub_mass, add_sensor_mass
from mew.terms.ring import add_pretension, add_ring
from mew.terms.rotation import add_rotation_ring_frame
from mew.terms.structural import add_hinge_loss, add_ring_loss
from mew.terms.viscous import add_mass_damping, add_tread_damping

TermFn = Callable[[Context, Matrices], None]

#: name -> (function, one-line description); dict order is assembly order.
TERMS: dict[str, tuple[TermFn | None, str]] = {
    "ring": (add_ring, "ring inertia rho A (1+n^2) and bending EI n^2 (n^2-1)^2 / R^4 (Eq. 7-10)"),
    "smeared_foundation": (add_smeared_foundation, "hinges smeared: k_r n^2 + k_v, c_r n^2 + c_v (Eq. 21-22)"),
    "discrete_hinges": (add_discrete_hinges, "N hinges of finite width at stated angles (not in paper)"),
    "slack_hinges": (add_slack_hinges, "tension-only pre-tensioned hinges; slack ones carry nothing"),
    "foundation_defect": (add_foundation_defect, "a stretch of foundation with stiffness k (1 - kdef_depth) (local field)"),
    "ring_defect": (add_ring_defect, "a stretch of ring with bending stiffness EI (1 - eidef_depth): a crack (local field)"),
    "hysteretic_damping": (add_hysteretic, "structural damping: complex stiffness, loss factor eta"),
    "ring_loss": (add_ring_loss, "structural damping of the ring's bending only, loss factor eta_ring"),
    "hinge_loss": (add_hinge_loss, "structural damping of the hinges (foundation) only, loss factor eta_hinge"),
    "tread_damping": (add_tread_damping, "viscous damping c_tread_r n^2 + c_tread_v not scaled with the hinge count (coating)"),
    "pretension": (add_pretension, "hoop pre-stress sigma0 A (n^2-1)^2 / R^2 (Eq. 7)"),
    "hub_mass": (add_hub_mass, "hub as a free rigid body (not in paper)"),
    "sensor_mass": (add_sensor_mass, "point masses of accelerometers (not in paper)"),
    "mass_defect": (add_mass_defect, "mass mdef_mass spread over a stretch of ring, or a point mass (local field)"),
    "mass_damping": (add_mass_damping, "mass-proportional viscous damping alpha_m M (air): after every mass term"),
    "rotation": (add_rotation_ring_frame, "Coriolis, centrifugal, hoop tension; ring or ground frame (Eq. 20-25)"),
    "ground_contact": (None, "static multi-point contact and linearised constraints (Eq. 26-60)"),
}

FOUNDATIONS = ("smeared_foundation", "discrete_hinges", "slack_hinges")
#: the local spatial-field terms (mew.terms.fields): not axisymmetric
FIELD_TERMS = ("foundation_defect", "ring_defect", "mass_defect")

__all__ = ["TERMS", "FOUNDATIONS", "FIELD_TERMS", "Context", "Matrices"]
