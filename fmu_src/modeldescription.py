"""Complete FMI 2.0 model descriptions for pythonfmu 0.7.0 slaves, from one variable table.

pythonfmu 0.7.0 writes no units, unit definitions, min/max, declared types or
ModelStructure/InitialUnknowns, so ``fmpy.validate_fmu`` rejects every FMU it builds. This module
fixes that **by subclassing** pythonfmu's writers rather than by patching the zip after the build:

* pythonfmu's builder calls ``instance.to_xml()`` on a freshly created slave and writes whatever it
  returns; overriding ``to_xml`` (and the variable's ``to_xml``) therefore puts the complete
  description into the FMU in the one place where pythonfmu itself produces it. The result is right
  whichever way the FMU is built (``fmu_src.build.build_fmu``, ``pythonfmu build`` on the command
  line, or any tool that calls ``FmuBuilder``), the GUID and the ``CoSimulation`` options stay
  pythonfmu's, and no second pass has to re-parse XML and rewrite an archive.
* The variable table (:class:`VarSpec` rows) is the single source for both the run-time registration
  (:meth:`TableSlave.register_table`) and every XML extra, so the two cannot drift apart.

Everything here is FMI plumbing; no physics.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status
from pythonfmu.variables import ScalarVariable

Causality = Literal["parameter", "calculatedParameter", "input", "output"]
Variability = Literal["fixed", "tunable", "discrete", "continuous"]
VarType = Literal["Real", "Integer", "Boolean"]

#: SI base-unit exponents of every unit a table may use (FMI 2.0 ``BaseUnit`` attributes).
UNIT_DEFINITIONS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "m/s3": {"m": 1, "s": -3},
    "N/s": {"kg": 1, "m": 1, "s": -3},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N/m2": {"kg": 1, "m": -1, "s": -2},
    "N.s/m2": {"kg": 1, "m": -1, "s": -1},
    "N.m2": {"kg": 1, "m": 3, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "kg/m3": {"kg": 1, "m": -3},
    "kg.m2": {"kg": 1, "m": 2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
}

#: Display units (FMI 2.0 ``DisplayUnit``): name -> (unit it displays, factor, offset), with
#: ``value_display = factor * value + offset``. Variables stay in SI; a tool shows these.
DISPLAY_UNITS: dict[str, tuple[str, float, float]] = {
    "km/h": ("m/s", 3.6, 0.0),
    "deg": ("rad", 180.0 / math.pi, 0.0),
}

#: Optional ``TypeDefinitions``: declared type name -> (quantity, unit). A variable that names one
#: gets ``declaredType`` and still carries its own unit (allowed by FMI 2.0, and clearer to readers).
DECLARED_TYPES: dict[str, tuple[str, str]] = {
    "Position": ("Length", "m"),
    "Velocity": ("Velocity", "m/s"),
    "Acceleration": ("Acceleration", "m/s2"),
    "Force": ("Force", "N"),
    "Mass": ("Mass", "kg"),
    "TranslationalSpringConstant": ("TranslationalSpringConstant", "N/m"),
    "TranslationalDampingConstant": ("TranslationalDampingConstant", "N.s/m"),
    "Frequency": ("Frequency", "Hz"),
}

_CAUSALITY = {
    "parameter": Fmi2Causality.parameter,
    "calculatedParameter": Fmi2Causality.calculatedParameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
}
_VARIABILITY = {
    "fixed": Fmi2Variability.fixed,
    "tunable": Fmi2Variability.tunable,
    "discrete": Fmi2Variability.discrete,
    "continuous": Fmi2Variability.continuous,
}


@dataclass(frozen=True)
class VarSpec:
    """One row of a slave's variable table.

    Attributes:
        name: FMI variable name (structured naming convention, e.g. ``z_hub``).
        causality: ``parameter``, ``input`` or ``output``.
        variability: ``fixed``/``tunable`` (parameters), ``continuous``/``discrete`` (inputs, outputs).
        unit: a key of :data:`UNIT_DEFINITIONS` (``"1"`` for dimensionless); ignored for non-Real.
        start: start value (parameters and inputs; outputs are ``initial="calculated"`` and written
            without a start value, as FMI 2.0 requires).
        min: lower bound in ``unit`` (``-inf`` for none). On parameters it is checked at
            initialisation, on outputs it is the model's validity band, checked at every step.
        max: upper bound in ``unit`` (``inf`` for none).
        description: human-readable text, including units and sign conventions.
        type: ``Real``, ``Integer`` or ``Boolean``.
        declared_type: optional key of :data:`DECLARED_TYPES`.
        display_unit: optional key of :data:`DISPLAY_UNITS` for ``unit`` (how tools show the value).
    """

    name: str
    causality: Causality
    variability: Variability
    unit: str
    start: float | int | bool
    min: float = -math.inf
    max: float = math.inf
    description: str = ""
    type: VarType = "Real"
    declared_type: str | None = None
    display_unit: str | None = None

    def __post_init__(self) -> None:
        legal = {
            "parameter": {"fixed", "tunable"},
            "calculatedParameter": {"fixed", "tunable"},
            "input": {"continuous", "discrete"},
            "output": {"continuous", "discrete"},
        }
        if self.causality not in legal:
            raise ValueError(f"variable {self.name!r}: unknown causality {self.causality!r}")
        if self.variability not in legal[self.causality]:
            raise ValueError(
                f"variable {self.name!r}: variability {self.variability!r} is not allowed for "
                f"causality {self.causality!r} (allowed: {sorted(legal[self.causality])})"
            )
        if self.type != "Real" and self.variability == "continuous":
            raise ValueError(f"variable {self.name!r}: a {self.type} cannot be continuous")
        if self.type == "Real" and self.unit not in UNIT_DEFINITIONS:
            raise ValueError(f"variable {self.name!r}: unit {self.unit!r} is not in UNIT_DEFINITIONS")
        if self.declared_type is not None and self.declared_type not in DECLARED_TYPES:
            raise ValueError(f"variable {self.name!r}: declared type {self.declared_type!r} is unknown")
        if self.display_unit is not None and DISPLAY_UNITS.get(self.display_unit, ("",))[0] != self.unit:
            raise ValueError(f"variable {self.name!r}: display unit {self.display_unit!r} does not display "
                             f"unit {self.unit!r}")
        if not self.min <= self.max:
            raise ValueError(f"variable {self.name!r}: min {self.min} > max {self.max}")
        if self.type == "Real" and self.causality not in ("output", "calculatedParameter"):
            if not math.isfinite(float(self.start)) or not self.min <= float(self.start) <= self.max:
                raise ValueError(
                    f"variable {self.name!r}: start {self.start} outside [{self.min}, {self.max}]"
                )

    @property
    def initial(self) -> str | None:
        """FMI 2.0 ``initial`` attribute: exact for parameters, calculated for outputs, none for inputs."""
        return {"parameter": "exact", "output": "calculated", "calculatedParameter": "calculated"}.get(
            self.causality)

    @property
    def unit_text(self) -> str:
        """Unit for documentation (``-`` for Integer/Boolean)."""
        return self.unit if self.type == "Real" else "-"


def _fmt(value: float) -> str:
    """FMI number text: 16 significant digits (round-trips a double)."""
    return f"{float(value):.16g}"


class SpecMixin:
    """Adds the table's extras to pythonfmu's ``<ScalarVariable>`` element."""

    spec: VarSpec

    def to_xml(self) -> Element:  # noqa: D102 - documented on the mixin
        node = super().to_xml()  # type: ignore[misc]
        spec = self.spec
        child = node[0]
        if spec.causality in ("output", "calculatedParameter"):
            child.attrib.pop("start", None)  # initial="calculated": a start value is not allowed
        elif spec.type == "Boolean":
            child.set("start", "true" if spec.start else "false")
        elif spec.type == "Integer":
            child.set("start", str(int(spec.start)))
        else:
            child.set("start", _fmt(float(spec.start)))
        if spec.type == "Real":
            if spec.declared_type is not None:
                child.set("declaredType", spec.declared_type)
            child.set("unit", spec.unit)
            if spec.display_unit is not None:
                child.set("displayUnit", spec.display_unit)
        if spec.type in ("Real", "Integer"):
            conv = _fmt if spec.type == "Real" else (lambda v: str(int(v)))
            if math.isfinite(spec.min):
                child.set("min", conv(spec.min))
            if math.isfinite(spec.max):
                child.set("max", conv(spec.max))
        return node


class SpecReal(SpecMixin, Real):
    """pythonfmu ``Real`` that writes unit, min, max and declaredType from its :class:`VarSpec`."""

    def __init__(self, spec: VarSpec, **kwargs: Any) -> None:
        self.spec = spec
        super().__init__(spec.name, **kwargs)


class SpecInteger(SpecMixin, Integer):
    """pythonfmu ``Integer`` that writes min and max from its :class:`VarSpec`."""

    def __init__(self, spec: VarSpec, **kwargs: Any) -> None:
        self.spec = spec
        super().__init__(spec.name, **kwargs)


class SpecBoolean(SpecMixin, Boolean):
    """pythonfmu ``Boolean`` built from a :class:`VarSpec`."""

    def __init__(self, spec: VarSpec, **kwargs: Any) -> None:
        self.spec = spec
        super().__init__(spec.name, **kwargs)


_SPEC_CLASSES: dict[str, type[ScalarVariable]] = {
    "Real": SpecReal,
    "Integer": SpecInteger,
    "Boolean": SpecBoolean,
}


def make_variable(spec: VarSpec, getter: Any, setter: Any) -> ScalarVariable:
    """pythonfmu variable object for ``spec`` with the given getter/setter callables."""
    initial = {"exact": Fmi2Initial.exact, "calculated": Fmi2Initial.calculated}.get(spec.initial or "")
    start = None if spec.causality in ("output", "calculatedParameter") else spec.start
    return _SPEC_CLASSES[spec.type](
        spec,
        start=start,
        causality=_CAUSALITY[spec.causality],
        variability=_VARIABILITY[spec.variability],
        initial=initial,
        description=spec.description or None,
        getter=getter,
        setter=setter,
    )


def check_table(specs: Sequence[VarSpec]) -> None:
    """Raise ``ValueError`` when variable names in a table repeat."""
    seen: set[str] = set()
    for s in specs:
        if s.name in seen:
            raise ValueError(f"variable {s.name!r} appears twice in the variable table")
        seen.add(s.name)


def complete_model_description(root: Element, specs: Iterable[VarSpec],
                               dependencies: Mapping[str, Sequence[str]] | None = None) -> Element:
    """Add UnitDefinitions, TypeDefinitions and ModelStructure (Outputs, InitialUnknowns) to pythonfmu's XML.

    ``root`` is the ``fmiModelDescription`` element written by ``Fmi2Slave.to_xml``; the variables in
    it must be in the order of ``specs`` (value reference = position). ``dependencies`` maps every
    output to the inputs it depends on directly (its feedthrough; ``()`` for none); without it the
    outputs carry no ``dependencies`` attribute (FMI 2.0: dependent on every input). Returns ``root``.
    """
    specs = list(specs)
    units = sorted({s.unit for s in specs if s.type == "Real"} | {
        DECLARED_TYPES[s.declared_type][1] for s in specs if s.declared_type
    })
    types = sorted({s.declared_type for s in specs if s.declared_type})
    # FMI 2.0 element order: CoSimulation, UnitDefinitions, TypeDefinitions, LogCategories, ...
    pos = [i for i, child in enumerate(root) if child.tag == "CoSimulation"]
    insert_at = (pos[0] + 1) if pos else 0
    if units:
        unit_defs = Element("UnitDefinitions")
        for name in units:
            unit = SubElement(unit_defs, "Unit", {"name": name})
            SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNIT_DEFINITIONS[name].items()})
            for display, (of, factor, offset) in DISPLAY_UNITS.items():
                if of == name and any(s.display_unit == display for s in specs):
                    attrs = {"name": display, "factor": _fmt(factor)}
                    if offset:
                        attrs["offset"] = _fmt(offset)
                    SubElement(unit, "DisplayUnit", attrs)
        root.insert(insert_at, unit_defs)
        insert_at += 1
    if types:
        type_defs = Element("TypeDefinitions")
        for name in types:
            quantity, unit = DECLARED_TYPES[name]
            simple = SubElement(type_defs, "SimpleType", {"name": name})
            SubElement(simple, "Real", {"quantity": quantity, "unit": unit})
        root.insert(insert_at, type_defs)

    structure = root.find("ModelStructure")
    if structure is None:
        structure = SubElement(root, "ModelStructure")
    for old in list(structure):
        structure.remove(old)
    index = {s.name: i + 1 for i, s in enumerate(specs)}
    outputs = [s for s in specs if s.causality == "output"]
    if outputs:
        node = SubElement(structure, "Outputs")
        for s in outputs:
            attrs = {"index": str(index[s.name])}
            if dependencies is not None:
                if s.name not in dependencies:
                    raise ValueError(f"output {s.name!r} has no entry in the dependency table")
                deps = dependencies[s.name]
                bad = [d for d in deps if d not in index or specs[index[d] - 1].causality != "input"]
                if bad:
                    raise ValueError(f"output {s.name!r}: dependencies {bad} are not inputs")
                attrs["dependencies"] = " ".join(str(index[d]) for d in sorted(deps, key=index.get))
            SubElement(node, "Unknown", attrs)
    initial_unknowns = [i + 1 for i, s in enumerate(specs) if s.initial == "calculated"]
    if initial_unknowns:
        node = SubElement(structure, "InitialUnknowns")
        for index in initial_unknowns:
            SubElement(node, "Unknown", {"index": str(index)})
    return root


def undeclared_feedthrough(D: Any, input_names: Sequence[str], output_names: Sequence[str],
                           dependencies: Mapping[str, Sequence[str]] | None) -> str | None:
    """Message for the first non-zero ``D[i, j]`` that ``dependencies`` does not declare, else None.

    ``D`` is a (p, m) array for ``output_names`` x ``input_names``; outputs missing from
    ``dependencies`` (and ``dependencies=None``: nothing declared) are not checked.
    """
    if dependencies is None:
        return None
    for i, out in enumerate(output_names):
        declared = dependencies.get(out)
        if declared is None:
            continue
        for j, inp in enumerate(input_names):
            if D[i][j] != 0.0 and inp not in declared:
                return (f"the model has direct feedthrough from '{inp}' to '{out}' (D = {D[i][j]:g}), which the "
                        "model description does not declare")
    return None


#: Extra references to slave-script module namespaces; see :func:`_pin_module_namespace`.
_PINNED_NAMESPACES: list[dict[str, Any]] = []


def _pin_module_namespace(module_name: str, count: int) -> None:
    """Work around a reference-count bug of pythonfmu 0.7.0's native loader.

    Every ``fmi2Instantiate`` runs ``findClass``, which calls ``Py_DECREF`` on the borrowed result of
    ``PyModule_GetDict(slave_module)``: each instantiation steals one reference from the slave
    script's module namespace. With few references (a script whose only content is a class) the
    namespace is freed after the first instance, and the second ``fmi2Instantiate`` in the process
    crashes or hangs. Holding ``count`` extra references here (a reserve when the class is created,
    one more per instance, i.e. per instantiation) keeps the namespace alive.
    """
    module = sys.modules.get(module_name)
    if module is None:
        return
    namespace = module.__dict__
    if count > 1 and any(ns is namespace for ns in _PINNED_NAMESPACES):
        return  # the reserve is taken once per module object
    _PINNED_NAMESPACES.extend([namespace] * count)


class TableSlave(Fmi2Slave):
    """``Fmi2Slave`` whose variables come from the class attribute ``VARIABLES`` (a VarSpec table).

    Subclasses call :meth:`register_table` in ``__init__`` with a getter/setter factory; ``to_xml``
    then completes pythonfmu's description from the same table. Value reference = row index.
    """

    VARIABLES: ClassVar[tuple[VarSpec, ...]] = ()
    #: Output name -> the inputs it depends on directly (None: not declared, i.e. on every input).
    OUTPUT_DEPENDENCIES: ClassVar[Mapping[str, Sequence[str]] | None] = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        _pin_module_namespace(cls.__module__, 16)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        _pin_module_namespace(type(self).__module__, 1)
        from fmu_src.lifetime import install

        # pythonfmu's exit-order defect (fmu_src.lifetime): fixed once per loaded FMU binary
        self.exit_fix = install(type(self).__name__, self.resources)
        self.log(self.exit_fix, Fmi2Status.ok)

    def register_table(self, accessors: Mapping[str, tuple[Any, Any]]) -> dict[str, int]:
        """Register every row of ``VARIABLES``; ``accessors[name] = (getter, setter)``.

        Returns the value reference of every variable by name.
        """
        check_table(self.VARIABLES)
        refs: dict[str, int] = {}
        for spec in self.VARIABLES:
            getter, setter = accessors[spec.name]
            var = make_variable(spec, getter, setter)
            self.register_variable(var, nested=False)
            refs[spec.name] = var.value_reference
        return refs

    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """pythonfmu's model description, completed from ``VARIABLES`` (see module docstring)."""
        root = super().to_xml(model_options or {})
        return complete_model_description(root, self.VARIABLES, self.OUTPUT_DEPENDENCIES)
