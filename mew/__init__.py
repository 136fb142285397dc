"""mew: in-plane vibration of non-pneumatic mechanical elastic wheels (ring on elastic foundation).

The public API of the wheel physics (SI units throughout; see each function's docstring):

    from mew import paper_wheel, assemble, modes, frf
    p = paper_wheel(12)                                   # Table 1 + identified k_r, k_v, EI, 12 hinges
    s = assemble(p, ["ring", "smeared_foundation", "ground_contact"], frame="ground", load_n=3000)
    for m in modes(s, f_max=250):                         # ARPACK shift-invert on the Eq. 60 pencil
        print(m.label, m.f_hz, m.zeta)

Layers above (``fmu_src``, ``vehicle``, ``mew.diagnose``) use only this API.
"""

from mew.errors import MewInputError, MewPhysicsError, MewWarning
from mew.frf import frf, sensor_frf
from mew.linear import CONTACT_FORCE, HUB_FORCE, ROAD, PointForce, PointResponse
from mew.model import ModelDescription, load_model
from mew.modes import Mode, modes
from mew.params import WheelParams, paper_wheel
from mew.system import System, assemble
from mew.terms import TERMS

# mew.reduce (the control.StateSpace reduction) is not imported here: python-control is slow to import
# and most uses (the command line, the FMU start-up path) do not need it. `from mew.reduce import reduce`.

__all__ = [
    "MewInputError", "MewPhysicsError", "MewWarning", "WheelParams", "paper_wheel", "assemble", "System",
    "TERMS", "modes", "Mode", "frf", "sensor_frf", "PointForce", "PointResponse", "HUB_FORCE", "ROAD",
    "CONTACT_FORCE", "ModelDescription", "load_model",
]
__version__ = "0.1.0"
