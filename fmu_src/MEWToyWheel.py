"""pythonfmu slave script of the toy quarter-wheel FMU (``MEWToyWheel.fmu``): NOT the MEW ring model.

The FMI infrastructure (``fmu_src.linear_slave``, ``fmu_src.modeldescription``, ``fmu_src.build``) is
tested and benchmarked through this FMU (``tests/test_fmu_infra.py``, ``benchmarks/fmu_floor.py``),
independently of the physics of the real wheel FMU (``MEWWheel.py``). The file name is the FMU's
Python module name and must stay unique among the FMUs loaded in one process.

The toy has a wheel-like interface and a plausible but made-up dynamics:

* the hub (mass ``m_hub``) hangs from a rigid ring (mass ``m_ring``) by the hinges, lumped into one
  spring ``k_hinge`` and damper ``c_hinge``;
* optionally ``n_ring_modes`` flexible ring modes, mode k with natural frequency ``k * f_ring1``,
  damping ratio ``zeta_ring`` and modal mass ``m_mode``, each shape normalised to a unit displacement
  of the contact point, so the contact point moves by ``z_ring + sum(q_k)``;
* the contact is a linear spring ``k_contact`` and damper ``c_contact`` between the contact point and
  the road.

Signs and reference: heights and velocities up positive, measured from the static equilibrium under
the nominal wheel load ``F_static``; ``F_susp`` is the change of the suspension force acting on the
hub, up positive (unlike the real wheel's total, downward ``F_susp``); ``F_contact`` is the total
force of the road on the wheel, positive in compression (``F_static`` plus the dynamic part), so a
negative value means the wheel would pull on the road. ``a_road`` is accepted and ignored.

State vector: ``[z_hub, z_ring, q_1..q_N, v_hub, v_ring, qdot_1..qdot_N]`` (m, m/s): 4 + 2N states.
"""


from __future__ import annotations

import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from fmu_src.linear_slave import DISCARD_OPTION, EQUILIBRIUM_OPTION, LinearModalSlave, LinearStateSpace
from fmu_src.modeldescription import VarSpec

INPUTS = ("F_susp", "z_road", "v_road", "a_road")
OUTPUTS = ("z_hub", "v_hub", "a_hub", "F_contact")

#: The toy FMU's variable table (single source for registration, XML and documentation).
QUARTER_WHEEL_VARIABLES: tuple[VarSpec, ...] = (
    # parameters
    VarSpec("m_hub", "parameter", "fixed", "kg", 20.0, 0.1, 1.0e3,
            "Hub mass (the quarter car's unsprung mass without the ring), kg", declared_type="Mass"),
    VarSpec("m_ring", "parameter", "fixed", "kg", 10.0, 0.1, 1.0e3,
            "Ring mass moving rigidly with the contact point, kg", declared_type="Mass"),
    VarSpec("k_hinge", "parameter", "fixed", "N/m", 1.5e6, 1.0e3, 1.0e10,
            "Vertical stiffness of the hinges between hub and ring (lumped), N/m",
            declared_type="TranslationalSpringConstant"),
    VarSpec("c_hinge", "parameter", "fixed", "N.s/m", 300.0, 0.0, 1.0e6,
            "Vertical damping of the hinges between hub and ring (lumped), N s/m",
            declared_type="TranslationalDampingConstant"),
    VarSpec("k_contact", "parameter", "fixed", "N/m", 3.0e5, 1.0e3, 1.0e10,
            "Contact stiffness between the contact point and the road, N/m",
            declared_type="TranslationalSpringConstant"),
    VarSpec("c_contact", "parameter", "fixed", "N.s/m", 50.0, 0.0, 1.0e6,
            "Contact damping between the contact point and the road, N s/m",
            declared_type="TranslationalDampingConstant"),
    VarSpec("F_static", "parameter", "fixed", "N", 3000.0, 0.0, 1.0e5,
            "Static wheel load at the equilibrium the states are measured from, N", declared_type="Force"),
    VarSpec("n_ring_modes", "parameter", "fixed", "1", 0, 0, 50,
            "Number of flexible ring modes (the model has 4 + 2 n_ring_modes states)", type="Integer"),
    VarSpec("f_ring1", "parameter", "fixed", "Hz", 100.0, 1.0, 1.0e4,
            "Natural frequency of the first flexible ring mode (mode k at k f_ring1), Hz",
            declared_type="Frequency"),
    VarSpec("zeta_ring", "parameter", "fixed", "1", 0.03, 0.0, 1.0,
            "Damping ratio of the flexible ring modes, 1"),
    VarSpec("m_mode", "parameter", "fixed", "kg", 2.0, 1.0e-3, 1.0e3,
            "Modal mass of each flexible ring mode (shape: unit contact-point displacement), kg",
            declared_type="Mass"),
    VarSpec(DISCARD_OPTION, "parameter", "fixed", "1", False,
            description="If true, a step that would make F_contact negative returns fmi2Discard "
            "(the linear contact model no longer holds); if false it only sets contact_lost",
            type="Boolean"),
    VarSpec(EQUILIBRIUM_OPTION, "parameter", "fixed", "1", False,
            description="If true, the state starts at the equilibrium of the inputs set before "
            "initialisation; if false at the static equilibrium (all deviations zero)",
            type="Boolean"),
    # inputs
    VarSpec("F_susp", "input", "continuous", "N", 0.0, -1.0e5, 1.0e5,
            "Change of the suspension force on the hub from its static value, up positive, N",
            declared_type="Force"),
    VarSpec("z_road", "input", "continuous", "m", 0.0, -0.5, 0.5,
            "Road height under the contact point, up positive, m", declared_type="Position"),
    VarSpec("v_road", "input", "continuous", "m/s", 0.0, -20.0, 20.0,
            "Vertical velocity of the road under the contact point, up positive, m/s",
            declared_type="Velocity"),
    VarSpec("a_road", "input", "continuous", "m/s2", 0.0, -2.0e3, 2.0e3,
            "Vertical acceleration of the road under the contact point, up positive, m/s2 "
            "(unused by the toy quarter wheel)", declared_type="Acceleration"),
    # outputs
    VarSpec("z_hub", "output", "continuous", "m", 0.0, -1.0, 1.0,
            "Hub vertical position from the static equilibrium, up positive, m", declared_type="Position"),
    VarSpec("v_hub", "output", "continuous", "m/s", 0.0, -50.0, 50.0,
            "Hub vertical velocity, up positive, m/s", declared_type="Velocity"),
    VarSpec("a_hub", "output", "continuous", "m/s2", 0.0, -1.0e4, 1.0e4,
            "Hub vertical acceleration, up positive, m/s2", declared_type="Acceleration"),
    VarSpec("F_contact", "output", "continuous", "N", 0.0, -1.0e5, 1.0e5,
            "Total road force on the wheel, positive in compression (F_static plus the dynamic "
            "part); negative means contact lost, N", declared_type="Force"),
    VarSpec("contact_lost", "output", "discrete", "1", 0.0, 0.0, 1.0,
            "1.0 while F_contact < 0 (the wheel would pull on the road), else 0.0"),
)


def _positive(params: Mapping[str, float | int | bool], name: str) -> float:
    value = float(params[name])
    if not value > 0.0 or not math.isfinite(value):
        raise ValueError(f"parameter '{name}' = {value!r} must be positive and finite")
    return value


def quarter_wheel_state_space(params: Mapping[str, float | int | bool]) -> LinearStateSpace:
    """Toy quarter-wheel state space from the parameters of :data:`QUARTER_WHEEL_VARIABLES` (SI)."""
    m_h = _positive(params, "m_hub")
    m_r = _positive(params, "m_ring")
    k_h = float(params["k_hinge"])
    c_h = float(params["c_hinge"])
    k_c = float(params["k_contact"])
    c_c = float(params["c_contact"])
    n_modes = int(params.get("n_ring_modes", 0))
    f1 = _positive(params, "f_ring1") if n_modes else 1.0
    zeta = float(params.get("zeta_ring", 0.0))
    mu = _positive(params, "m_mode") if n_modes else 1.0

    nq = 2 + n_modes  # positions: z_hub, z_ring, q_1..q_N
    iq_h, iq_r = 0, 1
    M = np.diag([m_h, m_r] + [mu] * n_modes)
    K = np.zeros((nq, nq))
    Cd = np.zeros((nq, nq))
    # hinge between hub and ring
    for mat, k in ((K, k_h), (Cd, c_h)):
        mat[np.ix_([iq_h, iq_r], [iq_h, iq_r])] += k * np.array([[1.0, -1.0], [-1.0, 1.0]])
    # contact point displacement g . q, with g = [0, 1, 1, ..., 1]
    g = np.zeros(nq)
    g[iq_r] = 1.0
    g[2:] = 1.0
    K += k_c * np.outer(g, g)
    Cd += c_c * np.outer(g, g)
    for k in range(n_modes):
        w = 2.0 * math.pi * f1 * (k + 1)
        K[2 + k, 2 + k] += mu * w * w
        Cd[2 + k, 2 + k] += 2.0 * zeta * mu * w
    # generalised forces: F_susp on the hub; road through the contact spring/damper on g
    Fu = np.zeros((nq, 4))
    Fu[iq_h, 0] = 1.0
    Fu[:, 1] = k_c * g
    Fu[:, 2] = c_c * g
    Minv = np.diag(1.0 / np.diag(M))
    n = 2 * nq
    A = np.zeros((n, n))
    A[:nq, nq:] = np.eye(nq)
    A[nq:, :nq] = -Minv @ K
    A[nq:, nq:] = -Minv @ Cd
    B = np.zeros((n, 4))
    B[nq:, :] = Minv @ Fu
    C = np.zeros((4, n))
    D = np.zeros((4, 4))
    C[0, iq_h] = 1.0  # z_hub
    C[1, nq + iq_h] = 1.0  # v_hub
    C[2, :] = A[nq + iq_h, :]  # a_hub
    D[2, :] = B[nq + iq_h, :]
    C[3, :nq] = -k_c * g  # F_contact = F_static + k_c (z_road - g.q) + c_c (v_road - g.qdot)
    C[3, nq:] = -c_c * g
    D[3, 1] = k_c
    D[3, 2] = c_c
    y0 = np.array([0.0, 0.0, 0.0, float(params["F_static"])])
    names = ["z_hub", "z_ring"] + [f"q_{k + 1}" for k in range(n_modes)]
    return LinearStateSpace(
        A=A, B=B, C=C, D=D, input_names=INPUTS, output_names=OUTPUTS, y0=y0,
        state_names=tuple(names + [f"d({s})/dt" for s in names]),
    )


class MEWToyWheel(LinearModalSlave):
    """Toy quarter wheel (hub, rigid ring, lumped hinges, optional ring modes, linear contact spring)."""

    description = (
        "Toy quarter wheel for testing the FMU layer (NOT the MEW ring model): hub, rigid ring and "
        "optional flexible ring modes on a linear contact spring, advanced exactly (zero-order hold). "
        "Heights up positive from the static equilibrium; F_susp up positive, change from static; "
        "F_contact positive in compression."
    )
    author = "mew project"
    version = "0.1.0"
    license = "MIT"
    VARIABLES: ClassVar[tuple[VarSpec, ...]] = QUARTER_WHEEL_VARIABLES
    state_space_factory = staticmethod(quarter_wheel_state_space)
    contact_force_output = "F_contact"
    contact_lost_output = "contact_lost"
    doc_validity = (
        "Made-up dynamics, linear about the static equilibrium under F_static with the contact point "
        "pinned to the road. Valid while F_contact stays positive (contact_lost = 0) and every output "
        "stays inside its [min, max] band; outside it do_step returns fmi2Discard."
    )
    doc_sources = ("fmu_src/MEWToyWheel.py (toy dynamics for the infrastructure tests and benchmarks)",)
