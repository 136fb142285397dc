"""The rolling wheel with N discrete hinges: a linear parameter-varying (LPV) reduced model.

Why LPV (and not harmonic balance): the hinges pass the contact, so in the ground-fixed frame (where
the contact and the road are fixed) the wheel's matrices are periodic in the angle psi of the hinge
pattern, psi(t) = psi0 + Omega t, with the pitch 2 pi / N as period. A time-domain consumer (the FMU,
the ride study) needs states that stay continuous while psi advances and matrices it can freeze over a
sub-step; harmonic balance gives only periodic steady states. The LPV model gives both: the Floquet
analysis and the hinge-passing steady state are computed from it here (monodromy over one pitch).

Derivation (DESIGN.md sections 3-4; angles from the contact, material moving toward increasing theta):

* In the ground frame the ring harmonics rotate, q_ring = R(-n Omega t) q_ground; the axisymmetric
  part (ring, the smeared k_v, hub, rotation: gyroscopic, centrifugal, hoop tension, circulatory of the
  smeared damping) is the existing ground-frame assembly (:mod:`mew.terms.rotation`).
* The discrete hinges sit at ground angles psi(t) + 2 pi j / N. Their springs act on the material
  point's deflection: K_h(psi) = the ``discrete_hinges`` term with its hinge offset at psi. Their
  dashpots act on its material rate d/dt w(theta_j(t), t) = w_t + Omega w_theta; with w_theta = Pw L q
  (L = blockdiag(-n J) on the ring coordinates, J = [[0, -1], [1, 0]]) the hinge damping gives
  C_h(psi) q' + Omega C_h(psi) L q: a circulatory stiffness that moves with the hinges (for the smeared
  foundation it is Eq. 25's -n Omega c_n J). The discrete-minus-smeared difference of the foundation
  (dK, dC) is added to the smeared ground-frame matrices as dK + Omega dC L and dC.
  This equals the ring-frame matrices transformed by q_ring = Q(t) q_ground with Q, Q', Q'' (checked in
  tests/test_physics_rolling.py).
* Contact: pinned at the ground-fixed point theta = 0 (the paper's Eq. 60 constraint, h(0)^T q =
  -z_road), the same for every psi, so all angles share one constraint space and one Ritz basis. The
  true static contact point moves off theta = 0 as the hinges pass (by symmetry it is 0 at psi = 0 and
  half a pitch; measured at 3000 N: up to 0.18 deg for 12 hinges, 0.05 deg for 18); the effect on the
  vertical stiffness is what check (a) measures. The contact-geometry stiffness Kgeo (Eq. 55) is that of
  each node's static state (-load h' h'^T / r''(0); only the curvature r'' varies, by 7 % over a pitch
  for 12 hinges, 2.5 % for 18: a smooth, not polynomial, variation of a small term, so here the
  interpolation is close, not exact).
* States are about the pitch-mean static state q_ref (speed 0, load on the contact, hub carrying it):
  q = q_ref + T p + q_road z_road. With q_ref fixed, M q'' + D(psi) q' + S(psi) q = f gives the perturbation
  equation with the forcing g(psi) = -load (e_z + h) - S(psi) q_ref: the hinge passing as a load that
  needs no road (it vanishes, node by node, where q_ref is that angle's static state).

One common Ritz basis T: the lowest fixed-interface (hub held, contact pinned) modes of the loaded wheel
at every node angle, and the static responses at every node to the hub force, the road height and the
hinge-passing load, M-orthonormalised together (an SVD drops what is dependent). Because every matrix
of the discrete-hinge wheel is a trigonometric polynomial in N psi of degree floor(2 K / N) (harmonics
n, p couple through e^{i (n +- p) psi} with n +- p a multiple of N, K the highest harmonic), so are the
projected ones; M = 2 floor(2K/N) + 1 equally spaced nodes make **trigonometric interpolation** exact
(the default). Fewer nodes give an approximation; :attr:`RollingWheel.interpolation` says which.

Stepping (:func:`step`): exact zero-order hold per sub-step with the matrices frozen at the mid-step
angle, sub-steps at most ``max_pitch_fraction`` of the pitch period (default 1/32 of the period of the
fastest psi-harmonic in the matrices); inputs held over the step.
It is written about the moving frozen equilibrium x_qs(psi) = -A^-1 (B u + b), so that the stiff ring
modes follow the equilibrium instead of lagging it by half a sub-step (a plain frozen ZOH is only first
order for them). Checked against ``solve_ivp`` of the continuous periodic system. ``max_degree``
truncates the psi-dependence (fewer nodes) at a stated cost in accuracy.

Speed (for the FMU: fmu_src/rolling_pair.py): at a fixed spin rate and step the whole-step map depends
only on the start phase; it is computed once on a grid of phases over one pitch (fourth-order Magnus
cells) and interpolated, with the road chain and the contact events of the switched pair.

Tread spring (``tread_stiffness > 0``, the FMU's ride mode): contact and flight LPV models on one basis,
as :func:`mew.wheel.loaded_wheel` builds them for the smeared wheel, so a unilateral contact can switch
between them exactly; locating the switch inside a step is the caller's (the events routine's) job.

Not here: slack hinges, the switching itself (fmu_src/rolling_pair.py). With the
published k_v < 0 the tangential part stays smeared (docs/DECISIONS.md 4) and the wheels with 6 and 9
hinges cannot carry the load even so: 6 hinges make the ring's static stiffness indefinite (the n = 1
harmonic softens below zero through its coupling to N -+ 1), 9 leave it so soft that 3000 N deflects
the ring by over 5 % of R; :func:`rolling_wheel` refuses both (the lowest stiffness eigenvalue, the
deflection). A wheel with k_v = 0 and c_v = 0 (no negative dashpot at the hinges either: the Table 4
law's c_v < 0 below 29 hinges is a smeared fit parameter too) carries 3000 N at every hinge count.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace

import control
import numpy as np
import scipy.linalg as sla

from mew.basis import ring_field_uniform
from mew.contact import MAX_DEFLECTION_FRACTION, VERIFY_POINTS
from mew.errors import MewInputError, MewPhysicsError, MewWarning
from mew.params import WheelParams
from mew.reduce import m_orthonormalise
from mew.system import assemble, kmh_to_omega

INPUTS = ("F_hub", "z_road", "z_road_dot", "z_road_ddot")
INPUT_UNITS = ("N", "m", "m/s", "m/s^2")
DEFLECTION_ANGLES = (0.0, 90.0, 180.0, 270.0)
#: default sub-steps of :func:`step` per period of the fastest psi-harmonic kept in the matrices
SUBSTEPS_PER_HARMONIC = 32


@dataclass
class GroundMatrices:
    """Full (unreduced) ground-frame matrices at one hinge angle: M q'' + D q' + S q = f [SI]."""

    M: np.ndarray
    D: np.ndarray
    S: np.ndarray


@dataclass
class RollingWheel:
    """The LPV reduced model of the rolling wheel with discrete hinges (see module docstring).

    x' = A(psi) x + B(psi) u + b(psi),  y = C(psi) x + D(psi) u + d(psi), x = [p, p'],
    u = [F_hub, z_road, z_road_dot, z_road_ddot] (the inputs of :func:`mew.wheel.loaded_wheel`),
    y = [hub_z, hub_v, hub_a, contact_force, w_<angle>...] about the pitch-mean static state
    (b, d: the hinge-passing load; total contact force = load_n + contact_force).

    psi_nodes [rad]: the M node angles k * pitch / M of hinge 0 (ground frame, from the contact);
    A, B, C, D, b, d: the matrices at the nodes (leading axis M); omega [rad/s]; pitch = 2 pi / N
    [rad]; T: the common Ritz basis (full coordinates); q_ref: the pitch-mean static state;
    q_road: the road's constraint mode (zero with a tread spring); degree: the matrices' trigonometric
    degree in N psi (exact);
    kept_degree: the degree the stored nodes represent ((M - 1) / 2; below ``degree`` when truncated).
    With a tread spring: ``flight`` is the same wheel with the tread released, on the same states (inputs
    + F_lost [N], the static load no longer carried, = load_n in flight; outputs with ``penetration``
    [m], the tread compression beyond its static value ``static_compression`` = load_n / k_t [m]:
    contact resumes when static_compression + penetration turns positive); ``free_hub`` marks it.
    """

    params: WheelParams
    load_n: float
    omega: float
    psi_nodes: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    b: np.ndarray
    d: np.ndarray
    T: np.ndarray
    q_ref: np.ndarray
    q_road: np.ndarray
    degree: int
    input_names: list[str]
    output_names: list[str]
    notes: list[str] = field(default_factory=list)
    truncated: bool = False
    free_hub: bool = False
    flight: RollingWheel | None = None
    static_compression: float = 0.0

    @property
    def kept_degree(self) -> int:
        return (self.psi_nodes.size - 1) // 2

    @property
    def f_fast_hz(self) -> float:
        """Highest modal frequency |lambda| / 2 pi of the frozen model over the nodes [Hz]."""
        return float(max(np.abs(np.linalg.eigvals(A)).max() for A in self.A) / (2 * np.pi))

    @property
    def default_pitch_fraction(self) -> float:
        """Default largest sub-step of :func:`step` as a fraction of the pitch period: 1/32 of the period
        of the fastest psi-harmonic kept (its accuracy: :func:`step`)."""
        return 1.0 / (SUBSTEPS_PER_HARMONIC * max(1, self.kept_degree))

    @property
    def hinges(self) -> int:
        return self.params.hinges

    @property
    def pitch(self) -> float:
        """Hinge pitch 2 pi / N [rad]."""
        return 2 * np.pi / self.params.hinges

    @property
    def n_states(self) -> int:
        return self.A.shape[1]

    @property
    def pitch_period(self) -> float:
        """Hinge-passing period 2 pi / (N Omega) [s] (inf at rest)."""
        return math.inf if self.omega == 0 else self.pitch / self.omega

    @property
    def passing_hz(self) -> float:
        """Hinge-passing frequency N Omega / (2 pi) [Hz] (ground frame)."""
        return self.params.hinges * self.omega / (2 * np.pi)

    @property
    def interpolation(self) -> str:
        m = self.psi_nodes.size
        head = f"trigonometric interpolation over one pitch from {m} equally spaced nodes "
        if self.truncated:
            return head + (f"of the matrices' Fourier series truncated at degree {self.kept_degree} in N psi "
                           f"(exact degree {self.degree}; least-squares over the pitch)")
        if m >= 2 * self.degree + 1:
            return head + f"(exact: the matrices are trigonometric polynomials of degree {self.degree} in N psi)"
        return head + (f"(approximate: the matrices have degree {self.degree} in N psi, exact needs "
                       f"{2 * self.degree + 1} nodes)")

    def weights(self, psi: float) -> np.ndarray:
        """Trigonometric-interpolation weights of the nodes at hinge angle psi [rad]."""
        return trig_weights(self.psi_nodes.size, (float(psi) % self.pitch) / self.pitch)

    def matrices(self, psi: float) -> tuple[np.ndarray, ...]:
        """(A, B, C, D, b, d) at hinge angle psi [rad] by the interpolation rule."""
        w = self.weights(psi)
        return tuple(np.tensordot(w, X, axes=1) for X in (self.A, self.B, self.C, self.D, self.b, self.d))

    def frozen_ss(self, psi: float) -> control.StateSpace:
        """The frozen-angle model at psi as a StateSpace (the offsets b, d are left out)."""
        A, B, C, D, _, _ = self.matrices(psi)
        return control.ss(A, B, C, D, inputs=self.input_names, outputs=self.output_names, name="mew_rolling")


def trig_weights(m: int, s: float) -> np.ndarray:
    """Weights w_k of periodic trigonometric interpolation at s in [0, 1) from m (odd) nodes k/m.

    f(s) = sum_k w_k f_k is exact for trigonometric polynomials of degree <= (m - 1) / 2 (Dirichlet kernel).
    """
    x = s - np.arange(m) / m
    den = m * np.sin(np.pi * x)
    hit = np.abs(den) < 1e-12
    if hit.any():
        w = np.zeros(m)
        w[int(np.argmax(hit))] = 1.0
        return w
    return np.sin(m * np.pi * x) / den


def material_rate_operator(basis) -> np.ndarray:
    """L with w_theta = Pw L q: the theta-derivative on the ring harmonics (blocks -n J), hub columns 0."""
    L = np.zeros((basis.size, basis.size))
    J = np.array([[0.0, -1.0], [1.0, 0.0]])
    for n in range(1, basis.n_max + 1):
        i, j = basis.pair(n)
        L[i : j + 1, i : j + 1] = -n * J
    return L


class _Assembler:
    """Ground-frame matrices of the discrete-hinge wheel at any hinge angle (see module docstring)."""

    def __init__(self, params: WheelParams, omega: float, harmonics: int, hoop_tension: bool) -> None:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", MewWarning)
            phys = ["ring", "smeared_foundation", "hub_mass"] + (["rotation"] if omega > 0 else [])
            self.rolling = assemble(params, phys, harmonics=harmonics, frame="ground", omega=omega,
                                    hub_dofs=("z",), hoop_tension=hoop_tension)
            self.smeared0 = assemble(params, ["ring", "smeared_foundation", "hub_mass"], harmonics=harmonics,
                                     frame="ground", hub_dofs=("z",))
        self.notes = list(self.rolling.notes) + [str(w.message) for w in caught
                                                 if str(w.message) not in self.rolling.notes]
        self.params, self.omega, self.harmonics = params, float(omega), harmonics
        self.basis = self.rolling.basis
        self.L = material_rate_operator(self.basis)

    def foundation_difference(self, psi: float) -> tuple[np.ndarray, np.ndarray]:
        """(dK, dC): discrete hinges at hinge angle psi minus the smeared foundation [N/m, N s/m]."""
        p = replace(self.params, hinge_offset_deg=float(np.rad2deg(psi)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MewWarning)
            disc = assemble(p, ["ring", "discrete_hinges", "hub_mass"], harmonics=self.harmonics,
                            frame="ground", hub_dofs=("z",))
        for n in disc.notes:
            if n not in self.notes:
                self.notes.append(n)
        return disc.mats.K - self.smeared0.mats.K, disc.mats.C - self.smeared0.mats.C

    def at(self, psi: float, omega: float | None = None) -> GroundMatrices:
        """Full ground-frame matrices at hinge angle psi [rad] (spin rate of this assembler)."""
        dK, dC = self.foundation_difference(psi)
        r = self.rolling
        return GroundMatrices(r.M.copy(), r.C + dC, np.real(r.mats.K) + dK + self.omega * dC @ self.L)


def ground_matrices(params: WheelParams, psi: float, *, speed_kmh: float = 0.0, harmonics: int = 40,
                    hoop_tension: bool = True) -> GroundMatrices:
    """Full ground-frame matrices (hub z, ring relative to the hub) of the discrete-hinge wheel at psi [rad].

    No contact: M q'' + D q' + S q = f. See the module docstring for the derivation.
    """
    return _Assembler(params, kmh_to_omega(speed_kmh, params.R), harmonics, hoop_tension).at(psi)


def _check_inputs(params, load_n, speed_kmh, n_angles, n_modes, harmonics) -> None:
    if not isinstance(params, WheelParams):
        raise MewInputError(f"params must be WheelParams, got {type(params).__name__}")
    if isinstance(load_n, bool) or not isinstance(load_n, int | float) or not math.isfinite(load_n) or load_n <= 0:
        raise MewInputError(f"load_n must be a finite positive force [N], got {load_n!r}")
    if isinstance(speed_kmh, bool) or not isinstance(speed_kmh, int | float) or not math.isfinite(speed_kmh) \
            or speed_kmh < 0:
        raise MewInputError(f"speed_kmh must be a finite number >= 0, got {speed_kmh!r}")
    if n_angles is not None and (isinstance(n_angles, bool) or not isinstance(n_angles, int) or n_angles < 1
                                 or n_angles % 2 == 0):
        raise MewInputError(f"n_angles must be an odd whole number >= 1 (or None), got {n_angles!r}")
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 1:
        raise MewInputError(f"n_modes must be a whole number >= 1, got {n_modes!r}")
    if isinstance(harmonics, bool) or not isinstance(harmonics, int) or not 2 <= harmonics <= 200:
        raise MewInputError(f"harmonics must be a whole number in 2..200, got {harmonics!r}")


def rolling_wheel(params: WheelParams, load_n: float = 3000.0, speed_kmh: float = 0.0, *,
                  n_angles: int | None = None, n_modes: int = 12, harmonics: int = 40,
                  hoop_tension: bool = True, deflection_angles=DEFLECTION_ANGLES,
                  basis_tol: float = 1e-3, max_degree: int | None = None, tread_stiffness: float = 0.0,
                  tread_damping: float = 0.0) -> RollingWheel:
    """LPV reduced model of the wheel with ``params.hinges`` discrete hinges rolling at speed_kmh [km/h].

    load_n [N]: static load (pinned contact at the ground-fixed theta = 0); n_angles: nodes over one
    pitch (odd; None = 2 floor(2 harmonics / N) + 1, exact interpolation); n_modes: fixed-interface modes
    kept per node (the basis is their union with the static responses, see module docstring);
    harmonics: highest ring harmonic; deflection_angles [deg]: ground-fixed angles of the w_<angle>
    outputs (radial deflection relative to the hub); basis_tol: relative singular-value cut of the
    union basis; max_degree: keep the matrices' Fourier series in N psi only up to this degree (fewer
    nodes, smoother in psi, so :func:`step` needs fewer sub-steps; measured for 12 hinges at 3000 N: the
    static stiffness moves by 5e-4 at degree 3, 3 % at degree 1); tread_stiffness [N/m], tread_damping
    [N s/m]: 0 pins the ring to the road; a positive stiffness puts the radial tread spring of
    :func:`mew.wheel.loaded_wheel` between them instead and adds :attr:`RollingWheel.flight` (tread
    released, on the same states). Refused (MewPhysicsError) when the loaded wheel is statically
    unstable at any node.
    """
    if not (isinstance(tread_stiffness, int | float) and isinstance(tread_damping, int | float)
            and math.isfinite(tread_stiffness) and tread_stiffness >= 0 and math.isfinite(tread_damping)
            and tread_damping >= 0):
        raise MewInputError(f"tread_stiffness and tread_damping must be finite and >= 0, got "
                            f"{tread_stiffness!r}, {tread_damping!r}")
    _check_inputs(params, load_n, speed_kmh, n_angles, n_modes, harmonics)
    if max_degree is not None:
        if isinstance(max_degree, bool) or not isinstance(max_degree, int) or max_degree < 0:
            raise MewInputError(f"max_degree must be a whole number >= 0 (or None), got {max_degree!r}")
        if n_angles is not None:
            raise MewInputError("give n_angles or max_degree, not both")
    N = params.hinges
    degree = (2 * harmonics) // N
    m = 2 * degree + 1 if n_angles is None else n_angles
    omega = kmh_to_omega(float(speed_kmh), params.R)
    load = float(load_n)
    asm_roll = _Assembler(params, omega, harmonics, hoop_tension)
    asm0 = _Assembler(params, 0.0, harmonics, hoop_tension) if omega > 0 else asm_roll
    b = asm_roll.basis
    nr, n = b.n_ring, b.size
    iz = b.index("hub_z")
    pitch = 2 * np.pi / N
    psi = pitch * np.arange(m) / m
    h = b.down_gradient(0.0)[0]  # r_down(0) = R + h q; upward contact force lambda has generalised force -h lam
    h1 = b.down_gradient(0.0, 1)[0]
    h1[nr:] = 0.0
    # --- static states at every node (speed 0, hub held, point load at theta = 0) ---------------------
    mats0 = [asm0.at(x) for x in psi]
    q_nodes = []
    for x, g0 in zip(psi, mats0):
        Krr = g0.S[:nr, :nr]
        kmin = float(np.linalg.eigvalsh((Krr + Krr.T) / 2)[0])
        if kmin <= 0:
            raise MewPhysicsError(
                f"{N} discrete hinges (k_v = {params.k_v:g} N/m^2 kept smeared, radial part discrete): the "
                f"ring's static stiffness is not positive definite at hinge angle {np.rad2deg(x):.3g} deg "
                f"(lowest eigenvalue {kmin:.3g} N/m): the wheel is unstable; use more hinges or k_v >= 0"
            )
        q = np.zeros(n)
        q[:nr] = np.linalg.solve(Krr, -load * h[:nr])
        wmax = float(np.abs(ring_field_uniform(b, q, VERIFY_POINTS)[2]).max())
        if wmax > MAX_DEFLECTION_FRACTION * params.R:
            raise MewInputError(
                f"load_n = {load:g} N on {N} discrete hinges is beyond what the linear ring model can hold: the "
                f"largest radial deflection at hinge angle {np.rad2deg(x):.3g} deg would be {wmax * 1e3:.1f} mm, "
                f"over {MAX_DEFLECTION_FRACTION:.0%} of R (k_v = {params.k_v:g} N/m^2 nearly cancels the hinges)"
            )
        q_nodes.append(q)
    q_ref = np.mean(q_nodes, axis=0)
    # hub height from the constraint with the ground at the mean static depth: h q_ref = d0 - R; the
    # perturbation coordinates need only h q = -z_road, so the hub height of q_ref is irrelevant (0)
    Kgeos = [-(load / float(b.r_down(0.0, q, 2)[0])) * np.outer(h1, h1) for q in q_nodes]
    # --- the rolling matrices at the nodes --------------------------------------------------------------
    mats = [asm_roll.at(x) for x in psi] if omega > 0 else mats0
    ez = np.zeros(n)
    ez[iz] = 1.0
    g_nodes = [-load * (ez + h) - g.S @ q_ref for g in mats]
    notes = list(asm_roll.notes) + [x for x in asm0.notes if x not in asm_roll.notes]
    if tread_stiffness > 0:
        return _tread_lpv(params, load, omega, psi, degree, mats0, mats, Kgeos, g_nodes, q_ref, b, h, h1, ez,
                          float(tread_stiffness), float(tread_damping), n_modes, basis_tol, deflection_angles,
                          notes, max_degree)
    # --- common constraint space, road mode and Ritz basis ---------------------------------------------
    Z = sla.null_space(h[None, :])
    Zr = sla.null_space(h[None, :nr])  # hub held
    S0_mean = np.mean([g.S + kg for g, kg in zip(mats0, Kgeos)], axis=0)
    # road mode: hub held, h_r q_r = -1 with least strain energy of the pitch-mean static stiffness
    Kr = S0_mean[:nr, :nr]
    KKT = np.block([[Kr, h[:nr, None]], [h[None, :nr], np.zeros((1, 1))]])
    sol = np.linalg.solve(KKT, np.concatenate([np.zeros(nr), [-1.0]]))
    q_road = np.zeros(n)
    q_road[:nr] = sol[:nr]
    cols, statics = [], []
    Mf = mats0[0].M
    for g0, gr, gn, Kgeo in zip(mats0, mats, g_nodes, Kgeos):
        Ks = g0.S + Kgeo
        Kz = Zr.T @ Ks[:nr, :nr] @ Zr
        Mz = Zr.T @ Mf[:nr, :nr] @ Zr
        lam, V = sla.eigh((Kz + Kz.T) / 2, (Mz + Mz.T) / 2, subset_by_index=[0, min(n_modes, Kz.shape[0]) - 1])
        X = np.zeros((n, V.shape[1]))
        X[:nr] = Zr @ V
        cols.append(X)
        Kfull = Z.T @ (gr.S + Kgeo) @ Z
        loads = np.column_stack([ez, -(gr.S + Kgeo) @ q_road, gn])
        statics.append(Z @ np.linalg.solve(Kfull if omega > 0 else (Kfull + Kfull.T) / 2, Z.T @ loads))
    # the static responses exactly (to round-off), then the modes' dominant directions beyond them
    Ts = m_orthonormalise(Z @ (Z.T @ np.hstack(statics)), Mf, tol=1e-10)
    Vm = np.hstack(cols)
    Vm = Vm - Ts @ (Ts.T @ Mf @ Vm)
    Tm = m_orthonormalise(Z @ (Z.T @ Vm), Mf, tol=basis_tol)
    T = m_orthonormalise(np.hstack([Ts, Tm]), Mf, tol=1e-10)
    # --- projection at every node ----------------------------------------------------------------------
    w_rows = [b.shapes(np.deg2rad(a), absolute=False)[1][0] for a in deflection_angles]
    outs = ["hub_z", "hub_v", "hub_a", "contact_force"] + [f"w_{a:g}" for a in deflection_angles]
    As, Bs, Cs, Ds, bs, ds = [], [], [], [], [], []
    Mp = T.T @ Mf @ T
    Minv = np.linalg.inv(Mp)
    nz = T.shape[1]
    for gr, gn, Kgeo in zip(mats, g_nodes, Kgeos):
        Kt = gr.S + Kgeo
        F = np.column_stack([ez, -Kt @ q_road, -gr.D @ q_road, -Mf @ q_road])  # full-space forcing per input
        A = np.block([[np.zeros((nz, nz)), np.eye(nz)], [-Minv @ (T.T @ Kt @ T), -Minv @ (T.T @ gr.D @ T)]])
        B = np.vstack([np.zeros((nz, 4)), Minv @ (T.T @ F)])
        bb = np.concatenate([np.zeros(nz), Minv @ (T.T @ gn)])
        # q, q', q'' as maps of (x, u) and offsets
        Qx = [np.hstack([T, np.zeros_like(T)]), np.hstack([np.zeros_like(T), T]), T @ A[nz:]]
        Qu = [np.outer(q_road, [0, 1, 0, 0]), np.outer(q_road, [0, 0, 1, 0]), T @ B[nz:] + np.outer(q_road, [0, 0, 0, 1])]
        Qo = [np.zeros(n), np.zeros(n), T @ bb[nz:]]
        rows_C, rows_D, rows_d = [], [], []
        for k in range(3):
            rows_C.append(ez @ Qx[k])
            rows_D.append(ez @ Qu[k])
            rows_d.append(ez @ Qo[k])
        # contact force: hub momentum balance, lambda = e_z (M q'' + D q' + Kt q - f), with h_z = -1
        Fu = np.column_stack([ez, np.zeros((n, 3))])
        rows_C.append(ez @ (Mf @ Qx[2] + gr.D @ Qx[1] + Kt @ Qx[0]))
        rows_D.append(ez @ (Mf @ Qu[2] + gr.D @ Qu[1] + Kt @ Qu[0] - Fu))
        rows_d.append(ez @ (Mf @ Qo[2] - gn))
        for r in w_rows:
            rows_C.append(r @ Qx[0])
            rows_D.append(r @ Qu[0])
            rows_d.append(0.0)
        As.append(A)
        Bs.append(B)
        bs.append(bb)
        Cs.append(np.array(rows_C))
        Ds.append(np.array(rows_D))
        ds.append(np.array(rows_d))
    notes.append(f"{N} discrete hinges passing a contact pinned at the ground-fixed theta = 0 (LPV over one "
                 f"pitch, {m} nodes); the static contact point's own drift off theta = 0 is left out")
    arrays = [np.array(X) for X in (As, Bs, Cs, Ds, bs, ds)]
    truncated = max_degree is not None and max_degree < degree
    if truncated:
        arrays, psi = _truncate(arrays, pitch, max_degree)
        notes.append(f"hinge-angle dependence truncated at degree {max_degree} in N psi (exact: {degree})")
    return RollingWheel(params, load, omega, psi, *arrays, T, q_ref, q_road, degree, list(INPUTS), outs, notes,
                        truncated)


def _tread_lpv(params, load, omega, psi, degree, mats0, mats, Kgeos, g_nodes, q_ref, b, h, h1, ez, k_t, c_t,
               n_modes, basis_tol, deflection_angles, notes, max_degree) -> RollingWheel:
    """Contact (tread spring on) and flight (tread off) LPV models on one Ritz basis.

    As :func:`mew.wheel._tread_models` for the smeared wheel: the tread is a radial spring k_t [N/m] and
    dashpot c_t [N s/m] between the ring's ground-fixed contact point theta = 0 and the road; tread force
    perturbation k_t (h q + z_road) + c_t (h q' + Omega h' q + z_road'), the Omega h' q term because the
    material moves through the contact point; Kgeo (static preload geometry) stays in contact and goes
    in flight, where the static load is given back through the input F_lost (= load_n in flight). No
    constraint: the states are q = q_ref + T p with the hub free.
    """
    n = b.size
    N = params.hinges
    Mf = mats0[0].M
    hh, hh1 = np.outer(h, h), np.outer(h, h1)
    cols, statics = [], []
    for g0, gr, gn, kg in zip(mats0, mats, g_nodes, Kgeos):
        Kc0 = g0.S + kg + k_t * hh
        Kf0 = g0.S
        for K0 in (Kc0, Kf0):
            Ks = (K0 + K0.T) / 2
            _, V = sla.eigh(Ks, (Mf + Mf.T) / 2, subset_by_index=[0, min(n_modes, n) - 1])
            cols.append(V)
        Kc = gr.S + kg + k_t * hh + c_t * omega * hh1
        loads = np.column_stack([ez, h, gn])
        statics.append(np.linalg.solve(Kc, loads))
        # flight: free hub, K singular; a small mass shift (inertia-relief-like), as mew.reduce.ritz_basis
        statics.append(np.linalg.solve(gr.S + (2 * np.pi) ** 2 * Mf, loads))
    statics.append(ez[:, None])  # the free hub's rigid motion
    Ts = m_orthonormalise(np.hstack(statics), Mf, tol=1e-10)
    Vm = np.hstack(cols)
    Vm = Vm - Ts @ (Ts.T @ Mf @ Vm)
    T = m_orthonormalise(np.hstack([Ts, m_orthonormalise(Vm, Mf, tol=basis_tol)]), Mf, tol=1e-10)
    nz = T.shape[1]
    Mp = T.T @ Mf @ T
    Minv = np.linalg.inv(Mp)
    w_rows = [b.shapes(np.deg2rad(a), absolute=False)[1][0] for a in deflection_angles]
    wn = [f"w_{a:g}" for a in deflection_angles]
    pos = np.hstack([T, np.zeros_like(T)])
    vel = np.hstack([np.zeros_like(T), T])
    out = {}
    for name in ("contact", "flight"):
        nu = 4 if name == "contact" else 5
        arr = {k: [] for k in "ABCDbd"}
        for gr, gn, kg in zip(mats, g_nodes, Kgeos):
            if name == "contact":
                K, D = gr.S + kg + k_t * hh + c_t * omega * hh1, gr.D + c_t * hh
                F = np.column_stack([ez, -k_t * h, -c_t * h, np.zeros(n)])
            else:
                K, D = gr.S, gr.D
                F = np.column_stack([ez, np.zeros((n, 3)), h])
            A = np.block([[np.zeros((nz, nz)), np.eye(nz)], [-Minv @ (T.T @ K @ T), -Minv @ (T.T @ D @ T)]])
            B = np.vstack([np.zeros((nz, nu)), Minv @ (T.T @ F)])
            bb = np.concatenate([np.zeros(nz), Minv @ (T.T @ gn)])
            rows_C = [ez @ pos, ez @ vel, ez @ T @ A[nz:]]
            rows_D = [np.zeros(nu), np.zeros(nu), ez @ T @ B[nz:]]
            rows_d = [0.0, 0.0, float(ez @ T @ bb[nz:])]
            if name == "contact":
                rows_C.append(k_t * (h @ pos) + c_t * (h @ vel + omega * (h1 @ pos)))
                rows_D.append(np.array([0.0, k_t, c_t, 0.0]))
            else:
                rows_C.append(h @ pos)
                rows_D.append(np.array([0.0, 1.0, 0.0, 0.0, 0.0]))
            rows_d.append(0.0)
            for r in w_rows:
                rows_C.append(r @ pos)
                rows_D.append(np.zeros(nu))
                rows_d.append(0.0)
            for k, X in zip("ABCDbd", (A, B, np.array(rows_C), np.array(rows_D), bb, np.array(rows_d))):
                arr[k].append(X)
        out[name] = [np.array(arr[k]) for k in "ABCDbd"]
    truncated = max_degree is not None and max_degree < degree
    notes = notes + [f"{N} discrete hinges passing a contact through a tread spring of {k_t:g} N/m and {c_t:g} N s/m "
                     "at the ground-fixed theta = 0 (not in the paper)"]
    wheels = {}
    for name in ("flight", "contact"):
        arrays, nodes = (_truncate(out[name], 2 * np.pi / N, max_degree) if truncated else (out[name], psi))
        ins = list(INPUTS) + (["F_lost"] if name == "flight" else [])
        outs = ["hub_z", "hub_v", "hub_a", "contact_force" if name == "contact" else "penetration"] + wn
        wheels[name] = RollingWheel(params, load, omega, nodes, *arrays, T, q_ref, np.zeros(n), degree, ins, outs,
                                    list(notes), truncated, free_hub=name == "flight",
                                    flight=wheels.get("flight"), static_compression=load / k_t)
    return wheels["contact"]


def _truncate(arrays, pitch: float, d: int):
    """Fourier-truncate node arrays (leading axis: equally spaced nodes over a pitch) to degree d, resampled."""
    m = arrays[0].shape[0]
    k = np.fft.fftfreq(m, 1.0 / m)
    m2 = 2 * d + 1
    out = []
    for X in arrays:
        F = np.fft.fft(X, axis=0)
        F[np.abs(k) > d] = 0.0
        Xt = np.real(np.fft.ifft(F, axis=0))
        out.append(np.array([np.tensordot(trig_weights(m, j / m2), Xt, axes=1) for j in range(m2)]))
    return out, pitch * np.arange(m2) / m2


def static_stiffness(wheel: RollingWheel, psi: float) -> float:
    """Vertical static stiffness [N/m] of the frozen model at psi: hub force over hub rise, ground fixed."""
    A, B, C, D, _, _ = wheel.matrices(psi)
    x = -np.linalg.solve(A, B[:, 0])
    return float(1.0 / (C[0] @ x + D[0, 0]))


def _zoh(A: np.ndarray, f: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH over h of x' = A x + f with f held: (Phi, gamma) with x(h) = Phi x(0) + gamma."""
    nx = A.shape[0]
    E = np.zeros((nx + 1, nx + 1))
    E[:nx, :nx] = A * h
    E[:nx, -1] = f * h
    X = sla.expm(E)
    return X[:nx, :nx], X[:nx, -1]


def quasi_static_state(wheel: RollingWheel, psi: float, u: np.ndarray) -> np.ndarray:
    """The frozen equilibrium x_qs = -A(psi)^-1 (B(psi) u + b(psi)) at hinge angle psi [rad]."""
    A, B, _, _, b, _ = wheel.matrices(psi)
    if wheel.free_hub:  # a rigid-body mode: no equilibrium; the least-squares state (the rest is a residual)
        return -np.linalg.lstsq(A, B @ u + b, rcond=1e-10)[0]
    return -np.linalg.solve(A, B @ u + b)


def _affine_steps(wheel: RollingWheel, psi: float, u: np.ndarray, n_sub: int, hs: float):
    """(Phi, gamma): x_end = Phi x_start + gamma over n_sub sub-steps of hs [s] from psi, u held.

    Per sub-step, with x = x_qs(psi(t)) + xi: xi' = A xi - x_qs'; A frozen at the mid angle and x_qs'
    taken as the secant over the sub-step. The stiff (fast) modes then follow the moving equilibrium
    exactly instead of lagging it by half a sub-step (a plain frozen ZOH is only first order for them).
    At rest (Omega = 0) this is the exact ZOH.
    """
    W = wheel.omega
    nx = wheel.n_states
    Phi, gam = np.eye(nx), np.zeros(nx)

    def residual(p, xq):  # A x_qs + B u + b: zero unless the hub is free (flight)
        if not wheel.free_hub:
            return 0.0
        A, B, _, _, b, _ = wheel.matrices(p)
        return A @ xq + B @ u + b

    xq0 = quasi_static_state(wheel, psi, u)
    r0 = residual(psi, xq0)
    for k in range(n_sub):
        p1 = psi + W * (k + 1) * hs
        xq1 = quasi_static_state(wheel, p1, u) if W else xq0
        r1 = residual(p1, xq1) if W else r0
        A = wheel.matrices(psi + W * (k + 0.5) * hs)[0]
        P, g = _zoh(A, 0.5 * (r0 + r1) - (xq1 - xq0) / hs, hs)
        r0 = r1
        # x1 = P (x0 - xq0) + g + xq1
        Phi, gam = P @ Phi, P @ (gam - xq0) + g + xq1
        xq0 = xq1
    return Phi, gam


def _n_sub(wheel: RollingWheel, dt: float, max_pitch_fraction: float) -> int:
    if wheel.omega == 0:
        return 1
    return max(1, math.ceil(dt / (max_pitch_fraction * wheel.pitch_period) - 1e-9))


def step(wheel: RollingWheel, x: np.ndarray, psi: float, u: np.ndarray, dt: float, *,
         max_pitch_fraction: float | None = None) -> tuple[np.ndarray, float]:
    """Advance the state x by dt [s] from hinge angle psi [rad] with the inputs u held: (x_new, psi_new).

    Sub-steps of equal length, each at most ``max_pitch_fraction`` of the pitch period (None:
    :attr:`RollingWheel.default_pitch_fraction`); per sub-step an exact zero-order hold with the
    matrices frozen at the mid-step angle, written about the moving frozen equilibrium (see
    :func:`_affine_steps`). Second order once the sub-step resolves the fastest modes of the reduced
    model: frozen-matrix (Magnus-midpoint) steps are only first order for modes faster than the step.
    Their error does not grow with the step count but with the rate the matrices change (Omega): it
    stays near Omega |dA/dpsi| / (mode spacing) until the sub-step resolves them. Measured against
    solve_ivp, 12 hinges at 40 km/h (70 states, fastest mode 6.7 kHz), two pitches: state error 5 % at
    1/32 of the pitch, 1.4 % at 1/96, 1.6e-3 at 1/192 (the default), 3.3e-4 at 1/384 (contact force
    2.3 %, 0.36 %, 0.08 %); truncating the psi-dependence (``max_degree``) does not change this.
    Cost: one matrix exponential of the state size per sub-step (measured 40 ms wall per 1 ms step, 70
    states, 12 hinges at 40 km/h: far from real time; an FMU would cache the sub-step maps over an
    angle grid, see the module docstring).
    """
    if max_pitch_fraction is None:
        max_pitch_fraction = wheel.default_pitch_fraction
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise MewInputError(f"dt must be a finite positive step [s], got {dt!r}")
    if not (0 < max_pitch_fraction <= 1):
        raise MewInputError(f"max_pitch_fraction must be in (0, 1], got {max_pitch_fraction!r}")
    u = np.asarray(u, dtype=float)
    if u.shape != (len(wheel.input_names),) or not np.all(np.isfinite(u)):
        raise MewInputError(f"u must be {len(wheel.input_names)} finite inputs {wheel.input_names}, got {u!r}")
    x = np.asarray(x, dtype=float)
    if x.shape != (wheel.n_states,) or not np.all(np.isfinite(x)):
        raise MewInputError(f"x must be {wheel.n_states} finite states, got shape {x.shape}")
    n_sub = _n_sub(wheel, dt, max_pitch_fraction)
    Phi, gam = _affine_steps(wheel, float(psi), u, n_sub, dt / n_sub)
    return Phi @ x + gam, float(psi + wheel.omega * dt)


def outputs(wheel: RollingWheel, x: np.ndarray, psi: float, u: np.ndarray) -> np.ndarray:
    """Outputs y = C(psi) x + D(psi) u + d(psi) (see :class:`RollingWheel`)."""
    _, _, C, D, _, d = wheel.matrices(psi)
    return C @ x + D @ np.asarray(u, dtype=float) + d


def monodromy(wheel: RollingWheel, n_sub: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, gamma): x(t + T_p) = Phi x(t) + gamma over one pitch period T_p from psi = 0, u = 0.

    The same sub-steps as :func:`step` (n_sub per pitch; None: the default sub-step). The eigenvalues
    of Phi, the Floquet multipliers, do not depend on the start angle; gamma is the hinge-passing load's
    response.
    """
    if wheel.omega == 0:
        raise MewInputError("the monodromy over one pitch needs a rolling wheel (speed_kmh > 0)")
    if n_sub is None:
        n_sub = math.ceil(1.0 / wheel.default_pitch_fraction - 1e-9)
    return _affine_steps(wheel, 0.0, np.zeros(len(wheel.input_names)), n_sub, wheel.pitch_period / n_sub)


def floquet_exponents(wheel: RollingWheel, n_sub: int | None = None) -> np.ndarray:
    """Floquet exponents log(mu) / T_p [1/s] of the hinge-passing system (imaginary parts modulo N Omega)."""
    Phi, _ = monodromy(wheel, n_sub)
    return np.log(np.linalg.eigvals(Phi).astype(complex)) / wheel.pitch_period


def periodic_response(wheel: RollingWheel, n_points: int = 64,
                      n_sub_per_point: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Steady hinge-passing response with no road and no hub force: (psi [rad], outputs [n_points, n_out]).

    x(0) = (I - Phi)^-1 gamma (the periodic orbit; needs no multiplier at 1), then stepped over one pitch
    (n_sub_per_point sub-steps between output points; None: at least the default sub-step).
    """
    if n_sub_per_point is None:
        n_sub_per_point = max(1, math.ceil(1.0 / (wheel.default_pitch_fraction * n_points) - 1e-9))
    n_sub = n_points * n_sub_per_point
    Phi, gam = monodromy(wheel, n_sub)
    x = np.linalg.solve(np.eye(wheel.n_states) - Phi, gam)
    u = np.zeros(len(wheel.input_names))
    hs = wheel.pitch_period / n_sub
    psi, ys = [], []
    p = 0.0
    for _ in range(n_points):
        psi.append(p)
        ys.append(outputs(wheel, x, p, u))
        P, g = _affine_steps(wheel, p, u, n_sub_per_point, hs)
        x = P @ x + g
        p += wheel.omega * hs * n_sub_per_point
    return np.array(psi), np.array(ys)


__all__ = ["RollingWheel", "GroundMatrices", "rolling_wheel", "ground_matrices", "static_stiffness", "step",
           "outputs", "quasi_static_state", "monodromy", "floquet_exponents", "periodic_response", "trig_weights",
           "material_rate_operator"]
