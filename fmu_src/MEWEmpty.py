"""pythonfmu slave script of an empty FMU (``MEWEmpty.fmu``): the fixed per-step cost floor.

One Real input, one Real output, ``do_step`` returns True and does nothing else; get/set go through
pythonfmu's own (unoptimised) ``get_real``/``set_real``, so a master loop over it measures the cost
of fmpy + pythonfmu alone. Its model description is completed like every other FMU here, so it
passes ``fmpy.validate_fmu``.
"""

from __future__ import annotations

from typing import Any, ClassVar

from pythonfmu import DefaultExperiment

from fmu_src.modeldescription import TableSlave, VarSpec


class MEWEmpty(TableSlave):
    """Empty co-simulation slave: output ``y`` is the input ``u`` as last copied at initialisation."""

    description = "Empty FMU (one input, one output, do_step does nothing) for per-step cost benchmarks"
    author = "mew project"
    version = "0.1.0"
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=1e-3)
    VARIABLES: ClassVar[tuple[VarSpec, ...]] = (
        VarSpec("u", "input", "continuous", "1", 0.0, -1.0e300, 1.0e300, "Input, ignored, 1"),
        VarSpec("y", "output", "continuous", "1", 0.0, description="Output, the input u at initialisation, 1"),
    )
    doc_validity = "No model: the FMU does nothing."
    doc_sources = ("benchmarks/fmu_floor.py",)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_table(
            {
                "u": (lambda: self.u, lambda value: setattr(self, "u", value)),
                "y": (lambda: self.y, None),
            }
        )

    def exit_initialization_mode(self) -> None:
        """Output valid right after initialisation."""
        self.y = self.u

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Nothing to do."""
        return True
