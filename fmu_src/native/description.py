"""modelDescription.xml (FMI 2.0 and 3.0) and buildDescription.xml of the native wheel FMU.

Variables: the build parameters as constants (``causality="local" variability="constant"``: their
values are baked into the binary), the table's inputs and outputs under the pythonfmu FMU's names, and
``F_susp_static``. SI units throughout, with display units (km/h for the speed, deg for the hinge
offset). ModelStructure: the exact direct feedthrough, from the D matrices of the contact model and of
the flight model (``hub_z``, ``hub_v`` and the ring deflections have none; ``dependenciesKind`` is
``fixed`` when both models have the same factor, ``discrete`` when it changes at a contact event).
"""

from __future__ import annotations

import datetime
import html
import math
from xml.etree.ElementTree import Element, SubElement, indent, tostring

import numpy as np

from fmu_src.modeldescription import DECLARED_TYPES, UNIT_DEFINITIONS
from fmu_src.native.codegen import K_INPUT, K_OUT_BOOL, K_OUT_REAL, NativeModel, NativeVariable
from fmu_src.wheel_model import OUTPUTS

VENDOR_VERSION = "0.1.0"
DESCRIPTION = (
    "Non-pneumatic mechanical elastic wheel (ring on elastic foundation, Wang et al. 2016), loaded on flat "
    "ground, hub inside: mew's reduced modal model compiled to C (no Python in the host). Inputs held over "
    "each step (zero-order hold) and advanced in closed form, any step size exact; with unilateral contact, "
    "take-off and touch-down are located inside the step on the exact solution."
)
#: display units per unit: (name, factor) with display = factor * value (FMI 2.0 and 3.0)
DISPLAY = {"m/s": ("km/h", 3.6), "rad": ("deg", 180.0 / math.pi)}


def _g(x: float) -> str:
    return repr(float(x))


def dependencies(nm: NativeModel) -> dict[str, tuple[list[int], list[str]]]:
    """Output name -> (indices into the inputs it feeds through from, kinds)."""
    out = {}
    Dc = nm.contact.D
    Df = nm.flight.D if nm.flight is not None else None
    if getattr(nm, "feedthrough", None) is not None:  # discrete hinges: their own (build.rolling_native_model)
        Dc, Df = nm.feedthrough
    scale = np.maximum(np.abs(Dc).max(axis=0), 1e-300)
    for i, name in enumerate(OUTPUTS):
        deps, kinds = [], []
        for j in range(Dc.shape[1]):
            c = Dc[i, j]
            f = Df[i, j] if Df is not None else c
            if c != 0.0 or f != 0.0:
                deps.append(j)
                kinds.append("fixed" if abs(c - f) <= 1e-12 * scale[j] else "discrete")
        out[name] = (deps, kinds)
    jf = OUTPUTS.index("contact_force")
    out["contact_lost"] = (out[OUTPUTS[jf]][0], ["dependent"] * len(out[OUTPUTS[jf]][0]))
    return out


def _units(root: Element, variables: list[NativeVariable], fmi3: bool) -> None:
    used = sorted({v.unit for v in variables if v.type == "Real"} | {DECLARED_TYPES[v.declared_type][1]
                  for v in variables if v.declared_type})
    ud = SubElement(root, "UnitDefinitions")
    for u in used:
        el = SubElement(ud, "Unit", name=u)
        base = {k: str(e) for k, e in UNIT_DEFINITIONS[u].items() if k != "factor"}
        SubElement(el, "BaseUnit", **base)
        if u in DISPLAY:
            name, factor = DISPLAY[u]
            SubElement(el, "DisplayUnit", name=name, factor=_g(factor))
    declared = sorted({v.declared_type for v in variables if v.declared_type})
    if declared:
        td = SubElement(root, "TypeDefinitions")
        for d in declared:
            quantity, unit = DECLARED_TYPES[d]
            if fmi3:
                SubElement(td, "Float64Type", name=d, quantity=quantity, unit=unit)
            else:
                st = SubElement(td, "SimpleType", name=d)
                SubElement(st, "Real", quantity=quantity, unit=unit)
    lc = SubElement(root, "LogCategories")
    for cat, desc in (("logStatusError", "errors (always reported)"),
                      ("logStatusDiscard", "discarded steps (always reported)"),
                      ("logEvents", "take-off and touch-down times (with logging on)")):
        SubElement(lc, "Category", name=cat, description=desc)
    SubElement(root, "DefaultExperiment", startTime="0", stopTime="1", stepSize="0.001")


def _attrs(v: NativeVariable) -> dict[str, str]:
    a: dict[str, str] = {}
    if v.type == "Real":
        if v.declared_type:
            a["declaredType"] = v.declared_type
        a["unit"] = v.unit
        if v.display_unit:
            a["displayUnit"] = v.display_unit
        if math.isfinite(v.min):
            a["min"] = _g(v.min)
        if math.isfinite(v.max):
            a["max"] = _g(v.max)
    elif v.type == "Integer":
        if math.isfinite(v.min):
            a["min"] = str(int(v.min))
        if math.isfinite(v.max):
            a["max"] = str(int(v.max))
    if v.start is not None:
        if v.type == "Boolean":
            a["start"] = "true" if v.start else "false"
        elif v.type == "Integer":
            a["start"] = str(int(v.start))
        else:
            a["start"] = _g(v.start)
    return a


def model_description(nm: NativeModel, model_identifier: str, fmi_version: int) -> str:
    """The modelDescription.xml text for FMI ``fmi_version`` (2 or 3)."""
    fmi3 = fmi_version == 3
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    root = Element("fmiModelDescription", fmiVersion="3.0" if fmi3 else "2.0", modelName=model_identifier,
                   description=DESCRIPTION, author="mew project", version=VENDOR_VERSION,
                   generationTool="mew fmu build --native", generationDateAndTime=now,
                   variableNamingConvention="structured")
    root.set("instantiationToken" if fmi3 else "guid", nm.token)
    if fmi3:
        SubElement(root, "CoSimulation", modelIdentifier=model_identifier, canHandleVariableCommunicationStepSize="true",
                   canGetAndSetFMUState="true", canSerializeFMUState="true", providesDirectionalDerivatives="false",
                   providesAdjointDerivatives="false", hasEventMode="false", providesIntermediateUpdate="false",
                   canReturnEarlyAfterIntermediateUpdate="false", fixedInternalStep="false")
    else:
        cs = SubElement(root, "CoSimulation", modelIdentifier=model_identifier,
                        canHandleVariableCommunicationStepSize="true", canInterpolateInputs="false",
                        maxOutputDerivativeOrder="0", canRunAsynchronuously="false",
                        canBeInstantiatedOnlyOncePerProcess="false", canNotUseMemoryManagementFunctions="true",
                        canGetAndSetFMUstate="true", canSerializeFMUstate="true",
                        providesDirectionalDerivative="false")
        sf = SubElement(cs, "SourceFiles")
        SubElement(sf, "File", name="fmi2.c")
    _units(root, nm.variables, fmi3)
    mv = SubElement(root, "ModelVariables")
    if fmi3:
        SubElement(mv, "Float64", name="time", valueReference="0", causality="independent", variability="continuous",
                   description="Simulation time")
    index_of: dict[str, int] = {}
    for i, v in enumerate(nm.variables, start=1):
        index_of[v.name] = i
        base = {"name": v.name, "valueReference": str(v.vr), "description": v.description, "causality": v.causality,
                "variability": v.variability}
        if v.causality == "local":
            base["initial"] = "exact"
        if fmi3:
            tag = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}[v.type]
            SubElement(mv, tag, **base, **_attrs(v))
        else:
            sv = SubElement(mv, "ScalarVariable", **base)
            SubElement(sv, v.type, **_attrs(v))
    inputs = [v for v in nm.variables if v.kind == K_INPUT]
    outputs = [v for v in nm.variables if v.kind in (K_OUT_REAL, K_OUT_BOOL)]
    deps = dependencies(nm)
    ms = SubElement(root, "ModelStructure")

    def ref(j: int) -> str:
        return str(inputs[j].vr) if fmi3 else str(index_of[inputs[j].name])

    if fmi3:
        for v in outputs:
            d, kinds = deps[v.name]
            SubElement(ms, "Output", valueReference=str(v.vr), dependencies=" ".join(ref(j) for j in d),
                       dependenciesKind=" ".join(kinds))
        for v in outputs:  # at initialisation the state is fixed: the same feedthrough (kind: dependent)
            SubElement(ms, "InitialUnknown", valueReference=str(v.vr),
                       dependencies=" ".join(ref(j) for j in deps[v.name][0]))
    else:
        so = SubElement(ms, "Outputs")
        for v in outputs:
            d, kinds = deps[v.name]
            SubElement(so, "Unknown", index=str(index_of[v.name]), dependencies=" ".join(ref(j) for j in d),
                       dependenciesKind=" ".join(kinds))
        si = SubElement(ms, "InitialUnknowns")
        for v in outputs:
            SubElement(si, "Unknown", index=str(index_of[v.name]), dependencies=" ".join(ref(j) for j in deps[v.name][0]))
    indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def build_description(model_identifier: str) -> str:
    """buildDescription.xml (FMI 3.0): one C99 source file; everything else is included from sources/."""
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    bc = SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier,
                    description="C99 with the C maths library (-lm); no other dependency")
    fs = SubElement(bc, "SourceFileSet", language="C99")
    SubElement(fs, "SourceFile", name="fmi3.c")
    SubElement(bc, "Library", name="m")
    indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode") + "\n"


def documentation_html(nm: NativeModel, model_identifier: str, fmi_version: int, empty: bool = False) -> str:
    """documentation/index.html: what the FMU is, the parameters it was built for, its variables, use."""
    esc = html.escape
    rows = "".join(
        "<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in (
            v.vr, v.name, v.causality, v.variability, v.type, v.unit if v.type == "Real" else "",
            v.display_unit or "", "" if v.start is None else v.start,
            _g(v.min) if v.type == "Real" and math.isfinite(v.min) else "",
            _g(v.max) if v.type == "Real" and math.isfinite(v.max) else "", v.description)) + "</tr>"
        for v in nm.variables)
    kind = "empty FMU (same interface, do-nothing step: the cost floor of benchmarks)" if empty else "wheel model"
    flight = ("unilateral contact: the wheel flies when the contact force falls to zero and lands when the tread "
              "compression reaches zero, both located inside the step" if not nm.bilateral else
              ("bilateral contact: a step in which the contact force would fall to zero returns Discard"
               if nm.discard_on_loss else "bilateral contact: the linear contact holds in tension, contact_lost is "
               "true while the contact force is negative") + "; road chain: inside a step the road advances as "
              "z + z' s + z'' s^2/2 + z''' s^3/6 (z''' = z_road_dddot) with the held road inputs, restarted "
              "whenever a road input is set; F_susp advances as F_susp + F_susp_dot s, restarted when F_susp is "
              "set (the discrete-hinge build ignores z_road_dddot and F_susp_dot)")
    notes = "".join(f"<li>{esc(n)}</li>" for n in nm.notes)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{esc(model_identifier)}</title></head><body>
<h1>{esc(model_identifier)} (FMI {fmi_version}.0 co-simulation, {esc(kind)})</h1>
<p>{esc(DESCRIPTION)}</p>
<p>Built for the parameters listed below as constants ({nm.n_states} states; {esc(flight)}). The static
suspension force for these parameters is <code>F_susp_static</code> = {nm.f_static:.6f} N, also the start
value of the input <code>F_susp</code>: at that input and zero road the wheel stays at rest.</p>
<p>Errors: a call in the wrong state, an unknown value reference, setting a constant or an output, or an
initial input outside its range returns Error with a logged message. A step whose inputs are not finite
or outside their range, or whose outputs would leave their validity band, returns Discard and commits
nothing: <code>fmi2LastSuccessfulTime</code> (FMI 3: <code>lastSuccessfulTime</code>) is its start and the
master may retry.</p>
<h2>Use</h2>
<p>No environment variables, no Python: any FMI {fmi_version}.0 importer loads
<code>binaries/</code> directly; <code>sources/</code> rebuild it elsewhere (one C99 file,
<code>-lm</code>).</p>
<h2>Variables</h2>
<table border="1"><tr><th>vr</th><th>name</th><th>causality</th><th>variability</th><th>type</th><th>unit</th>
<th>display unit</th><th>value/start</th><th>min</th><th>max</th><th>description</th></tr>
{rows}
</table>
<h2>Model notes</h2><ul>{notes}</ul>
<h2>Sources</h2><ul><li>Q. Wang, Y. Zhao, F. Lin, H. Fu, X. Du, Research on vibration characteristics and its
key influencing factors of new mechanical elastic wheel, J. Vibroengineering 18(8), 2016</li>
<li>mew: mew.wheel.loaded_wheel / flight_wheel, fmu_src.wheel_model, fmu_src.native</li></ul>
</body></html>
"""
