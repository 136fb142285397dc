"""pythonfmu slave script of the MEW wheel FMU (``MEWWheel.fmu``, model identifier ``MEWWheel``).

The file name is the FMU's Python module name: it must stay unique among all FMUs loaded in one
process (pythonfmu 0.7.0 imports it by name, and a second FMU with the same script name would get the
first one's module). The physics comes from ``state_space_factory``; until ``mew`` provides the
reduced ring model it is the toy quarter wheel of :mod:`fmu_src.quarter_wheel`.
"""

from __future__ import annotations

from typing import ClassVar

from fmu_src.linear_slave import LinearModalSlave
from fmu_src.modeldescription import VarSpec
from fmu_src.quarter_wheel import QUARTER_WHEEL_VARIABLES, quarter_wheel_state_space


class MEWWheel(LinearModalSlave):
    """Mechanical elastic wheel, vertical in-plane dynamics, as an exact-ZOH linear state space."""

    description = (
        "Non-pneumatic mechanical elastic wheel (hub inside the FMU): vertical dynamics as a linear "
        "state space advanced exactly (zero-order hold). Heights up positive from the static "
        "equilibrium; F_contact positive in compression. Placeholder dynamics: toy quarter wheel."
    )
    author = "mew project"
    version = "0.1.0"
    license = "MIT"
    VARIABLES: ClassVar[tuple[VarSpec, ...]] = QUARTER_WHEEL_VARIABLES
    state_space_factory = staticmethod(quarter_wheel_state_space)
    contact_force_output = "F_contact"
    contact_lost_output = "contact_lost"
    doc_validity = (
        "Linear about the static equilibrium under F_static with the contact point pinned to the road. "
        "Valid while F_contact stays positive (contact_lost = 0) and every output stays inside its "
        "[min, max] band; outside it do_step returns fmi2Discard."
    )
    doc_sources = (
        "DESIGN.md section 6 (interface, reduction plan)",
        "fmu_src/quarter_wheel.py (placeholder toy dynamics until mew's reduced model is plugged in)",
    )
