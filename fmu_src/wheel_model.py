"""The wheel FMU's variable table and its state-space factory (the physics comes from ``mew``).

Interface (DESIGN.md section 6; the hub is inside the FMU, so there is no algebraic loop):

inputs   F_susp [N]        force of the suspension ON the hub, positive DOWNWARD, total: at static
                           equilibrium F_susp = load_n - (hub_mass + ring_mass) g
         z_road [m], z_road_dot [m/s], z_road_ddot [m/s2]   road height, vertical velocity and
                           acceleration under the contact point, up positive (the master computes them
                           from the profile and the speed)
outputs  hub_z [m], hub_v [m/s], hub_a [m/s2]   hub vertical motion about its static equilibrium, up +
         contact_force [N] total upward force of the road on the ring (= load_n at rest)
         contact_lost      true while the wheel is off the ground (unilateral) or would pull on it
         w_0, w_90, w_180, w_270 [m]   radial ring deflection relative to the hub (outward +) at
                           ground-fixed angles from the contact point (90 = rear, 180 = top, 270 = front)

Frame: ground-fixed (the contact point and the road are fixed there; the ring turns through it at the
spin rate speed / R).

The factory builds ``mew.wheel.loaded_wheel`` (the paper's REF ring, pinned contact of Eq. 60, reduced
Craig-Bampton-style) and turns its perturbation model (input: upward hub force about equilibrium) into
the table's affine one (total downward F_susp) by a constant state shift, so the FMU starts at rest in
static equilibrium when F_susp is its static value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from fmu_src.linear_slave import DISCARD_OPTION, LinearStateSpace
from fmu_src.modeldescription import VarSpec

G = 9.81  # m/s2
INPUTS = ("F_susp", "z_road", "z_road_dot", "z_road_ddot")
#: Input derivatives (appended inputs, start 0): the road's third derivative and the rate of F_susp, which
#: extend the held inputs over a step to a cubic road and a linear suspension force (fmu_src.wheel_pair).
#: No output depends on them at the instant they are set (they act through the chain states only).
INPUT_DERIVATIVES = ("z_road_dddot", "F_susp_dot")
DEFLECTIONS = ("w_0", "w_90", "w_180", "w_270")
OUTPUTS = ("hub_z", "hub_v", "hub_a", "contact_force") + DEFLECTIONS

# static F_susp of the default wheel: 3000 N minus (20 kg hub + 108.35 kg ring) * g
_F_STATIC_DEFAULT = 3000.0 - (20.0 + 2 * math.pi * 0.425 * 2560.0 * 0.317 * 0.05) * G

WHEEL_VARIABLES: tuple[VarSpec, ...] = (
    # --- the wheel
    VarSpec("hinges", "parameter", "fixed", "1", 12, 3, 200,
            "Hinge count N; k_r, k_v (given for 12 hinges) scale with N, EI does not", type="Integer"),
    VarSpec("load_n", "parameter", "fixed", "N", 3000.0, 1.0, 6.0e4,
            "Static vertical load on the wheel (static contact force), N", declared_type="Force"),
    VarSpec("speed_kmh", "parameter", "fixed", "m/s", 0.0, 0.0, 250.0 / 3.6,
            "Rolling speed in m/s, shown in km/h (the name is kept from when the value was in km/h; "
            "spin rate = speed / R)", display_unit="km/h"),
    VarSpec("hub_mass", "parameter", "fixed", "kg", 20.0, 0.1, 1.0e3,
            "Hub mass (rigid, vertical); the ring's mass is added by the model, kg", declared_type="Mass"),
    VarSpec("n_modes", "parameter", "fixed", "1", 20, 2, 120,
            "Fixed-interface (Eq. 60, pinned contact) Arnoldi modes kept in the reduced model", type="Integer"),
    VarSpec("harmonics", "parameter", "fixed", "1", 40, 10, 120,
            "Highest ring harmonic of the full model before reduction", type="Integer"),
    VarSpec("rho", "parameter", "fixed", "kg/m3", 2560.0, 1.0, 2.0e4, "Ring density, kg/m3"),
    VarSpec("h", "parameter", "fixed", "m", 0.05, 1.0e-3, 0.5, "Ring thickness, m", declared_type="Position"),
    VarSpec("b", "parameter", "fixed", "m", 0.317, 1.0e-3, 2.0, "Ring width, m", declared_type="Position"),
    VarSpec("R", "parameter", "fixed", "m", 0.425, 0.05, 3.0, "Ring centroid radius, m", declared_type="Position"),
    VarSpec("EI", "parameter", "fixed", "N.m2", 1218.22, 1.0, 1.0e8, "Ring bending stiffness, N m2"),
    VarSpec("k_r", "parameter", "fixed", "N/m2", 2.229e7, 1.0, 1.0e11,
            "Radial foundation stiffness per unit length for 12 hinges (scaled with hinges), N/m2"),
    VarSpec("k_v", "parameter", "fixed", "N/m2", -1.898e7, -1.0e11, 1.0e11,
            "Tangential foundation stiffness per unit length for 12 hinges (scaled with hinges; the "
            "published value is negative), N/m2"),
    VarSpec("table4_damping", "parameter", "fixed", "1", True,
            description="If true, the viscous foundation damping c_r, c_v is the Table 4 calibration "
            "for the hinge count; if false the parameters c_r, c_v are used", type="Boolean"),
    VarSpec("c_r", "parameter", "fixed", "N.s/m2", 2572.0, -1.0e7, 1.0e7,
            "Radial foundation damping per unit length (used when table4_damping is false), N s/m2"),
    VarSpec("c_v", "parameter", "fixed", "N.s/m2", -936.5, -1.0e7, 1.0e7,
            "Tangential foundation damping per unit length (used when table4_damping is false), N s/m2"),
    VarSpec("discrete_hinges", "parameter", "fixed", "1", False,
            description="Model the hinges at N discrete angles instead of smeared (not while rolling: "
            "the system would be time-periodic; refused)", type="Boolean"),
    VarSpec("hinge_offset_deg", "parameter", "fixed", "rad", 0.0, -2.0 * math.pi, 2.0 * math.pi,
            "Angle of the first hinge from the contact point (discrete hinges) in rad, shown in deg (the "
            "name is kept from when the value was in deg)", display_unit="deg"),
    VarSpec("hoop_tension", "parameter", "fixed", "1", True,
            description="Include the centrifugal hoop tension rho Omega^2 R^2 when rolling", type="Boolean"),
    VarSpec("include_n0", "parameter", "fixed", "1", False,
            description="Keep the torsional n = 0 harmonic (refused when k_v < 0: that mode is unstable)",
            type="Boolean"),
    VarSpec("tread_stiffness", "parameter", "fixed", "N/m", 0.0, 0.0, 1.0e10,
            "Radial tread spring between the ring and the road (not in the paper); 0 pins the ring to the "
            "road (Eq. 60). Unilateral contact needs a positive value, N/m",
            declared_type="TranslationalSpringConstant"),
    VarSpec("tread_damping", "parameter", "fixed", "N.s/m", 0.0, 0.0, 1.0e7,
            "Radial tread dashpot in parallel with the tread spring, N s/m",
            declared_type="TranslationalDampingConstant"),
    VarSpec("unilateral", "parameter", "fixed", "1", False,
            description="On contact loss release the tread spring (the wheel flies) and engage it again on "
            "touch-down (needs tread_stiffness > 0); if false a step that would make the contact force "
            "negative is flagged by contact_lost (fmi2Discard if discard_on_contact_loss is true)", type="Boolean"),
    # --- inputs
    VarSpec("F_susp", "input", "continuous", "N", round(_F_STATIC_DEFAULT, 6), -1.0e6, 1.0e6,
            "Force of the suspension on the hub, positive downward, total (static: load_n - wheel "
            "weight), N", declared_type="Force"),
    VarSpec("z_road", "input", "continuous", "m", 0.0, -1.0, 1.0,
            "Road height under the contact point, up positive, m", declared_type="Position"),
    VarSpec("z_road_dot", "input", "continuous", "m/s", 0.0, -100.0, 100.0,
            "Vertical velocity of the road under the contact point, up positive, m/s", declared_type="Velocity"),
    VarSpec("z_road_ddot", "input", "continuous", "m/s2", 0.0, -1.0e5, 1.0e5,
            "Vertical acceleration of the road under the contact point, up positive, m/s2",
            declared_type="Acceleration"),
    # --- outputs (min/max = validity band of the linear model)
    VarSpec("hub_z", "output", "continuous", "m", 0.0, -0.3, 0.3,
            "Hub vertical displacement from its static equilibrium, up positive, m", declared_type="Position"),
    VarSpec("hub_v", "output", "continuous", "m/s", 0.0, -100.0, 100.0,
            "Hub vertical velocity, up positive, m/s", declared_type="Velocity"),
    VarSpec("hub_a", "output", "continuous", "m/s2", 0.0, -1.0e5, 1.0e5,
            "Hub vertical acceleration, up positive, m/s2", declared_type="Acceleration"),
    VarSpec("contact_force", "output", "continuous", "N", 0.0, -1.0e7, 1.0e7,
            "Total upward force of the road on the ring (load_n at rest; 0 in flight), N", declared_type="Force"),
    VarSpec("contact_lost", "output", "discrete", "1", False,
            description="True while the wheel is off the ground (unilateral) or the linear contact force "
            "would be negative", type="Boolean"),
) + tuple(
    VarSpec(name, "output", "continuous", "m", 0.0, -0.03, 0.03,
            f"Radial ring deflection relative to the hub at {name[2:]} deg (ground frame, from the contact "
            "point toward the rear), outward positive; band = the linear model's validity, m",
            declared_type="Position")
    for name in DEFLECTIONS
) + (
    # --- appended rows (value references of the rows above stay as they were)
    VarSpec(DISCARD_OPTION, "parameter", "fixed", "1", False,
            description="Bilateral contact only: if true, a step that would make the contact force negative "
            "returns fmi2Discard (pythonfmu then reports fmi2Terminated, so strict masters end the run); if "
            "false (default) the linear model goes on, contact_lost is true and a warning is logged",
            type="Boolean"),
    VarSpec("F_susp_static", "calculatedParameter", "fixed", "N", 0.0, -1.0e6, 1.0e6,
            description="Static value of the input F_susp for the chosen parameters: load_n - (hub_mass + "
            "ring mass) g, N. F_susp takes this value when the master does not set it before "
            "exitInitializationMode", declared_type="Force"),
    VarSpec("hinge_model", "parameter", "fixed", "1", 0, 0, 1,
            "0 = smeared hinges (axisymmetric foundation, the default); 1 = discrete hinges passing the "
            "contact while rolling (time-periodic LPV model of mew.rolling, hinge angle kept as a state; "
            "any contact mode; 6 and 9 published hinges are refused)", type="Integer"),
    VarSpec("hinge_phase_deg", "parameter", "fixed", "rad", 0.0, -2.0 * math.pi, 2.0 * math.pi,
            "hinge_model = 1: angle of a hinge from the contact point at the start, in rad, shown in deg "
            "(at rest the frozen model at this angle)", display_unit="deg"),
    VarSpec("z_road_dddot", "input", "continuous", "m/s3", 0.0, -1.0e8, 1.0e8,
            "Third time derivative of the road height under the contact point when it is set, up positive, "
            "m/s3: inside a step the wheel feels the cubic z + z' s + z'' s^2/2 + z''' s^3/6 of the road "
            "inputs (default 0: the quadratic)"),
    VarSpec("F_susp_dot", "input", "continuous", "N/s", 0.0, -1.0e9, 1.0e9,
            "Rate of F_susp when it is set, N/s: inside a step the wheel feels F_susp + F_susp_dot s (default "
            "0: F_susp held); it acts through a state, so no output depends on it directly"),
)

#: Direct feedthrough of every output (``ModelStructure/Outputs`` dependencies): the non-zero pattern
#: of D over the model's structural cases -- pinned contact (Eq. 60, the default), a tread spring with
#: and without dashpot, and the flying wheel (unilateral). hub_z and hub_v have none: they are states.
#: tests/test_fmu_conformance.py checks it against D (contact and flight), and the slave checks the D
#: of the contact model it builds against it at initialisation.
WHEEL_OUTPUT_DEPENDENCIES: dict[str, tuple[str, ...]] = {
    "hub_z": (),
    "hub_v": (),
    "hub_a": INPUTS,
    "contact_force": INPUTS,
    "contact_lost": INPUTS,  # the sign of contact_force
    **{name: ("z_road",) for name in DEFLECTIONS},
}


def wheel_params(params: Mapping[str, float | int | bool]):
    """mew.params.WheelParams from the FMU parameters (raises MewInputError naming a bad one)."""
    from mew.params import WheelParams

    base = WheelParams(rho=float(params["rho"]), h=float(params["h"]), b=float(params["b"]), R=float(params["R"]),
                       EI=float(params["EI"]), k_r=float(params["k_r"]), k_v=float(params["k_v"]),
                       c_r=None if params["table4_damping"] else float(params["c_r"]),
                       c_v=None if params["table4_damping"] else float(params["c_v"]), hinges=12,
                       hub_mass=float(params["hub_mass"]),
                       hinge_offset_deg=math.degrees(float(params["hinge_offset_deg"])))
    p = base.with_hinges(int(params["hinges"]))
    if not params["table4_damping"]:
        p = replace(p, c_r=float(params["c_r"]), c_v=float(params["c_v"]))  # as given, not scaled
    return p


def build_wheel(params: Mapping[str, float | int | bool]):
    """(LoadedWheel, FlightWheel or None, WheelParams) for the FMU parameters."""
    import warnings

    from mew.errors import MewWarning
    from mew.wheel import flight_wheel, loaded_wheel

    p = wheel_params(params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MewWarning)  # the notes are logged by the slave instead
        lw = loaded_wheel(p, float(params["load_n"]), speed_kmh(params), n_modes=int(params["n_modes"]),
                          harmonics=int(params["harmonics"]), hoop_tension=bool(params["hoop_tension"]),
                          foundation="discrete_hinges" if params["discrete_hinges"] else "smeared_foundation",
                          include_n0=bool(params["include_n0"]),
                          tread_stiffness=float(params["tread_stiffness"]), tread_damping=float(params["tread_damping"]))
    fw = flight_wheel(lw) if params["unilateral"] else None
    return lw, fw, p


def speed_kmh(params: Mapping[str, float | int | bool]) -> float:
    """The rolling speed in km/h from the FMU parameter ``speed_kmh`` (which is in m/s, display km/h)."""
    return float(params["speed_kmh"]) * 3.6


def static_suspension_force(load_n: float, p) -> float:
    """F_susp [N, down +] at static equilibrium: load minus the wheel's own weight (hub + ring)."""
    return float(load_n) - (p.hub_mass + p.ring_mass) * G


def f_susp_static(params: Mapping[str, float | int | bool]) -> float:
    """The calculated parameter F_susp_static [N, down +]: the static F_susp for the FMU parameters."""
    return static_suspension_force(params["load_n"], wheel_params(params))


def to_table_model(ss, load_n: float, f_static: float) -> tuple[LinearStateSpace, np.ndarray]:
    """Affine table model from the perturbation model ``ss`` (see module docstring).

    Returns the LinearStateSpace and x_c, the state shift: perturbation state = table state + x_c.
    """
    A, B, C, D = (np.asarray(X, dtype=float) for X in (ss.A, ss.B, ss.C, ss.D))
    ins = list(ss.input_labels)
    outs = list(ss.output_labels)
    jf = ins.index("F_hub")
    # F_hub (up, perturbation) = f_static - F_susp
    x_c = -np.linalg.solve(A, B[:, jf] * f_static)
    Bt, Dt = B.copy(), D.copy()
    Bt[:, jf] *= -1.0
    Dt[:, jf] *= -1.0
    y0 = C @ x_c + D[:, jf] * f_static
    y0[outs.index("contact_force")] += load_n
    names = ["F_susp" if n == "F_hub" else n for n in ins]
    # the input derivatives act only through the switched pair's chain states (fmu_src.wheel_pair): the
    # table model has them as inputs with zero columns (no feedthrough)
    names += list(INPUT_DERIVATIVES)
    Bt = np.hstack([Bt, np.zeros((Bt.shape[0], len(INPUT_DERIVATIVES)))])
    Dt = np.hstack([Dt, np.zeros((Dt.shape[0], len(INPUT_DERIVATIVES)))])
    model = LinearStateSpace(A=A, B=Bt, C=C, D=Dt, input_names=tuple(names), output_names=tuple(outs), y0=y0,
                             x0=-x_c)
    return model, x_c


def wheel_state_space(params: Mapping[str, float | int | bool]) -> LinearStateSpace:
    """The factory of the table model (used by tests and by the slave through build_wheel)."""
    lw, _, p = build_wheel(params)
    return to_table_model(lw.ss, float(params["load_n"]), static_suspension_force(params["load_n"], p))[0]


def default_parameters() -> dict[str, float | int | bool]:
    """Parameter values at their table start values."""
    out = {s.name: s.start for s in WHEEL_VARIABLES if s.causality == "parameter"}
    out[DISCARD_OPTION] = bool(out[DISCARD_OPTION]) and not out["unilateral"]
    return out

