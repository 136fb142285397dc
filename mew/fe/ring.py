"""Assembly of the finite-element wheel (an independent truth: see :mod:`mew.fe`).

Coordinates: the nodal (v, v', v'') of ``n_elements`` equal elements round the closed ring, ABSOLUTE
displacements (a rigid translation of the ring is v = -X cos theta + Z sin theta, w = -v'), then the
hub's rigid-body coordinates (x forward, z up [m], psi [rad], as in DESIGN.md section 3). The hinges act
on the ring's motion relative to the hub:

    v_rel = v - (-X cos theta + Z sin theta + R psi),   w_rel = w - (-X sin theta - Z cos theta).

Energies (theta-integrals by Gauss-Legendre quadrature on each element, ds = R dtheta):

    kinetic    rho A R int (v_dot^2 + w_dot^2) / 2 + point masses m (v_dot^2 + w_dot^2) / 2 + hub
    bending    EI(theta) / R^3 int (v''' + v')^2 / 2          (EI(theta): a crack lowers it locally)
    hoop       sigma0 A / R int (v'' + v)^2 / 2               (pre-stress; centrifugal with rotation)
    foundation R int (k_r(theta) w_rel^2 + k_v v_rel^2) / 2   smeared, or, for hinges,
               sum_j kappa_r w_rel(theta_j)^2 / 2 (+ kappa_v v_rel^2 / 2), kappa = k * 2 pi R / N,
               a clasp of width delta spread uniformly over it (quadrature over the clasp).

Viscous damping c_r, c_v like the springs; structural damping Kh = eta (K_bend + K_found) + eta_ring
K_bend + eta_hinge K_found. Rotation at Omega in the ring frame (hub held): Coriolis G = 2 S,
S = rho A Omega R int (Nv^T Nw - Nw^T Nv) (plus the point masses'), centrifugal softening
-rho A Omega^2 R int (Nv^T Nv + Nw^T Nw) and, with ``hoop_tension``, sigma0 += rho Omega^2 R^2.

The torsional n = 0 motion (the ring turning relative to the hub: int v_rel dtheta) is constrained
to zero, as the harmonic model excludes n = 0 (with the identified k_v < 0 it is unstable); a negative
k_v stays smeared with discrete hinges, as in :mod:`mew.terms.hinges` (a negative spring at N points
would make the ring between hinges unstable). The constraint is eliminated by a null-space basis T:
every matrix here is T^T (.) T and ``q = T z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from mew.errors import MewInputError
from mew.fe.element import DOF_PER_NODE, gauss, shape_rows
from mew.params import WheelParams

HUB_DOFS = ("x", "z", "psi")
DEFECT_KINDS = ("foundation", "crack", "mass")


@dataclass(frozen=True)
class Defect:
    """A local defect of the ring or its foundation.

    kind: 'foundation' (foundation stiffness times ``factor`` over [center - width/2, center + width/2];
    hinges whose angle lies there too), 'crack' (EI times ``factor`` over the stretch: use a few degrees),
    'mass' (a lumped mass of ``mass`` [kg] at ``center_deg``). Angles [deg] on the ring from the
    contact point.
    """

    kind: str
    center_deg: float
    width_deg: float = 0.0
    factor: float = 1.0
    mass: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in DEFECT_KINDS:
            raise MewInputError(f"defect kind must be one of {DEFECT_KINDS}, got {self.kind!r}")
        for name in ("center_deg", "width_deg", "factor", "mass"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v):
                raise MewInputError(f"defect {name} must be a finite number, got {v!r}")
        if self.kind != "mass" and not (0 < self.width_deg < 360 and 0 <= self.factor):
            raise MewInputError(f"a {self.kind} defect needs 0 < width_deg < 360 and factor >= 0, got {self}")
        if self.kind == "mass" and self.mass < 0:
            raise MewInputError(f"defect mass must be >= 0 kg, got {self.mass}")

    def covers(self, theta_rad: np.ndarray) -> np.ndarray:
        """True where theta lies in the defect's stretch."""
        d = (np.rad2deg(theta_rad) - self.center_deg + 180.0) % 360.0 - 180.0
        return np.abs(d) <= 0.5 * self.width_deg


@dataclass(frozen=True)
class FeModel:
    """What to assemble: parameters, mesh, foundation kind, hub, spin and defects.

    foundation: 'smeared' (k_r, k_v round the ring) or 'hinges' (``params.hinges`` hinges at
    ``hinge_offset_deg + 360 j / N``, clasps ``hinge_width_deg`` wide; 0 = point hinges); hub_dofs: the
    hub's free coordinates (empty: hub held, Eq. 10); omega [rad/s] spin (ring frame, hub held);
    hoop_tension: centrifugal hoop pre-stress with spin; pretension: include ``params.sigma0``;
    sensor masses from ``params.sensor_masses``; n_elements >= 6; quad: Gauss points per element.
    """

    params: WheelParams
    n_elements: int = 48
    foundation: str = "smeared"
    hub_dofs: tuple[str, ...] = ()
    omega: float = 0.0
    hoop_tension: bool = True
    defects: tuple[Defect, ...] = ()
    quad: int = 8
    clasp_points: int = 24

    def __post_init__(self) -> None:
        if not isinstance(self.n_elements, int) or self.n_elements < 6:
            raise MewInputError(f"n_elements must be a whole number >= 6, got {self.n_elements!r}")
        if self.foundation not in ("smeared", "hinges"):
            raise MewInputError(f"foundation must be 'smeared' or 'hinges', got {self.foundation!r}")
        for d in self.hub_dofs:
            if d not in HUB_DOFS:
                raise MewInputError(f"hub dof {d!r} is not one of {HUB_DOFS}")
        if not math.isfinite(self.omega) or self.omega < 0:
            raise MewInputError(f"omega must be a finite number >= 0 rad/s, got {self.omega!r}")
        if self.omega > 0 and self.hub_dofs:
            raise MewInputError("a spinning FE wheel has its hub held (ring frame): hub_dofs must be empty")


@dataclass
class FeSystem:
    """The assembled FE wheel in reduced coordinates z (q = T z): M z'' + (C + G) z' + (K + i Kh) z = f.

    Matrices [kg, N s/m, N/m]; ``K_bend`` and ``K_found`` the parts of K (reduced) that the loss
    factors scale; ``hinge_points``: per hinge, (w_rel rows, v_rel rows, quadrature weights) in z;
    ``hinge_kv``: per hinge, the tangential stiffness [N/m] each of its clasp points carries while taut
    (its share of k_v: the discrete kappa_v w_p, or, with a smeared negative k_v, the smeared integral
    over the clasp, R k_v delta w_p; module docstring), which a slack point loses.
    """

    model: FeModel
    T: np.ndarray
    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    K: np.ndarray
    Kh: np.ndarray
    K_bend: np.ndarray
    K_found: np.ndarray
    hinge_angles: np.ndarray
    hinge_points: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    hinge_kv: list[np.ndarray] = field(default_factory=list)
    cache: dict = field(default_factory=dict)

    @property
    def size(self) -> int:
        return self.M.shape[0]

    def rows(self, theta_deg: float, direction: str = "radial", *, relative: bool = False,
             deriv: int = 0) -> np.ndarray:
        """Row r (in z) with r @ z = the ring's radial (outward) or tangential displacement [m] at
        theta_deg (absolute, or relative to the hub)."""
        full = _point_rows(self.model, np.deg2rad([theta_deg]), direction, relative)[0]
        return full @ self.T


# ------------------------------------------------------------------------------------------------


def _n_ring(model: FeModel) -> int:
    return DOF_PER_NODE * model.n_elements


def _v_rows(model: FeModel, theta: np.ndarray, deriv: int) -> np.ndarray:
    """(len(theta), n_total) rows of the deriv-th theta-derivative of v (ring dofs only)."""
    ne = model.n_elements
    h = 2 * np.pi / ne
    th = np.mod(np.asarray(theta, dtype=float), 2 * np.pi)
    e = np.minimum((th / h).astype(int), ne - 1)
    xi = th / h - e
    n_tot = _n_ring(model) + len(model.hub_dofs)
    out = np.zeros((th.size, n_tot))
    # every point's six element dofs at once (the rows are elementwise in xi: the numbers of the
    # point-by-point loop this replaced, ~20x cheaper; assembly was ~1/5 of an FE recording's synthesis)
    loc = np.arange(3)
    dofs = np.hstack([DOF_PER_NODE * e[:, None] + loc, DOF_PER_NODE * ((e + 1) % ne)[:, None] + loc])
    out[np.arange(th.size)[:, None], dofs] = shape_rows(xi, h, deriv)
    return out


def _hub_rows(model: FeModel, theta: np.ndarray, direction: str) -> np.ndarray:
    """Rows of the hub's rigid motion at the ring point theta (radial or tangential), hub columns only."""
    n_tot = _n_ring(model) + len(model.hub_dofs)
    out = np.zeros((theta.size, n_tot))
    R = model.params.R
    for j, d in enumerate(model.hub_dofs):
        c = _n_ring(model) + j
        if direction == "tangential":
            out[:, c] = {"x": -np.cos(theta), "z": np.sin(theta), "psi": R * np.ones_like(theta)}[d]
        else:
            out[:, c] = {"x": -np.sin(theta), "z": -np.cos(theta), "psi": np.zeros_like(theta)}[d]
    return out


def _point_rows(model: FeModel, theta: np.ndarray, direction: str, relative: bool) -> np.ndarray:
    if direction == "radial":
        r = -_v_rows(model, theta, 1)
    elif direction == "tangential":
        r = _v_rows(model, theta, 0)
    else:
        raise MewInputError(f"direction must be 'radial' or 'tangential', got {direction!r}")
    if relative:
        r = r - _hub_rows(model, theta, direction)
    return r


def _quadrature(model: FeModel) -> tuple[np.ndarray, np.ndarray]:
    """Quadrature angles [rad] and weights [rad] over the whole ring."""
    ne = model.n_elements
    h = 2 * np.pi / ne
    x, w = gauss(model.quad)
    th = (np.arange(ne)[:, None] + x[None, :]).ravel() * h
    return th, np.tile(w * h, ne)


def _gram(rows: np.ndarray, weights: np.ndarray) -> np.ndarray:
    return (rows * weights[:, None]).T @ rows


def assemble_fe(model: FeModel) -> FeSystem:
    """Assemble the FE wheel (module docstring)."""
    p = model.params
    R, rhoA, A = p.R, p.rhoA, p.A
    c_r, c_v = p.damping()
    nr = _n_ring(model)
    n_tot = nr + len(model.hub_dofs)
    th, wq = _quadrature(model)
    V0, V1, V2, V3 = (_v_rows(model, th, d) for d in range(4))
    W = -V1
    Wrel = W - _hub_rows(model, th, "radial")
    Vrel = V0 - _hub_rows(model, th, "tangential")

    # ring inertia, bending (EI per point: cracks), hoop pre-stress
    M = rhoA * R * (_gram(V0, wq) + _gram(W, wq))
    ei = np.full(th.size, p.EI)
    kf = np.ones(th.size)
    point_masses: list[tuple[float, float]] = [(s.angle_deg, s.mass) for s in p.sensor_masses]
    for d in model.defects:
        if d.kind == "crack":
            ei[d.covers(th)] *= d.factor
        elif d.kind == "foundation":
            kf[d.covers(th)] *= d.factor
        else:
            point_masses.append((d.center_deg, d.mass))
    K_bend = _gram(V3 + V1, wq * ei / R**3)
    sigma0 = p.sigma0
    if model.omega > 0 and model.hoop_tension:
        sigma0 += p.rho * model.omega**2 * R**2
    K_hoop = _gram(V2 + V0, wq * sigma0 * A / R) if sigma0 else np.zeros((n_tot, n_tot))

    # foundation
    K_found = np.zeros((n_tot, n_tot))
    C = np.zeros((n_tot, n_tot))
    hinge_ang = np.deg2rad(p.hinge_offset_deg) + 2 * np.pi * np.arange(p.hinges) / p.hinges
    hinge_points = []
    hinge_kv: list[np.ndarray] = []
    if model.foundation == "smeared":
        K_found += R * (_gram(Wrel, wq * p.k_r * kf) + _gram(Vrel, wq * p.k_v * kf))
        C += R * (_gram(Wrel, wq * c_r * kf) + _gram(Vrel, wq * c_v * kf))
    else:
        pitch = 2 * np.pi * R / p.hinges
        kap_r, kap_v, gam_r, gam_v = p.k_r * pitch, p.k_v * pitch, c_r * pitch, c_v * pitch
        width = np.deg2rad(p.hinge_width_deg)
        # the tangential stiffness a clasp point carries while its hinge is taut, per unit weight: the
        # discrete spring kappa_v, or a smeared negative k_v's integral over the clasp (R k_v delta; a
        # point hinge owns its pitch), which stays in K_found smeared (module docstring)
        kv_share = kap_v if kap_v >= 0 else R * p.k_v * (width if width > 0 else 2 * np.pi / p.hinges)
        if kap_v < 0:  # stays smeared (module docstring)
            K_found += R * _gram(Vrel, wq * p.k_v * kf)
            C += R * _gram(Vrel, wq * c_v * kf)
            kap_v = gam_v = 0.0
        for tj in hinge_ang:
            if width > 0:
                x, w = gauss(model.clasp_points)
                pts, wts = tj + (x - 0.5) * width, w
            else:
                pts, wts = np.array([tj]), np.array([1.0])
            fac = np.ones(pts.size)
            for d in model.defects:
                if d.kind == "foundation" and d.covers(np.array([tj]))[0]:
                    fac *= d.factor
            wr = -_v_rows(model, pts, 1) - _hub_rows(model, pts, "radial")
            vr = _v_rows(model, pts, 0) - _hub_rows(model, pts, "tangential")
            K_found += kap_r * _gram(wr, wts * fac) + kap_v * _gram(vr, wts * fac)
            C += gam_r * _gram(wr, wts * fac) + gam_v * _gram(vr, wts * fac)
            hinge_points.append((wr, vr, wts * fac))
            hinge_kv.append(kv_share * wts * fac)

    # point masses (absolute motion), hub, rotation
    G = np.zeros((n_tot, n_tot))
    K_spin = np.zeros((n_tot, n_tot))
    for ang, m in point_masses:
        a = np.deg2rad([ang])
        pv, pw = _v_rows(model, a, 0), -_v_rows(model, a, 1)
        M += m * (pv.T @ pv + pw.T @ pw)
        if model.omega > 0:
            G += 2 * m * model.omega * (pv.T @ pw - pw.T @ pv)
            K_spin -= m * model.omega**2 * (pv.T @ pv + pw.T @ pw)
    for j, d in enumerate(model.hub_dofs):
        M[nr + j, nr + j] += p.hub_inertia if d == "psi" else p.hub_mass
    if model.omega > 0:
        S = rhoA * model.omega * R * ((V0 * wq[:, None]).T @ W - (W * wq[:, None]).T @ V0)
        G += 2 * S
        K_spin -= rhoA * model.omega**2 * R * (_gram(V0, wq) + _gram(W, wq))

    K = K_bend + K_found + K_hoop + K_spin
    Kh = (p.eta + p.eta_ring) * K_bend + (p.eta + p.eta_hinge) * K_found

    # the n = 0 constraint int v_rel dtheta = 0, eliminated
    c = (Vrel * wq[:, None]).sum(axis=0)
    T = sla.null_space(c[None, :])
    red = lambda X: T.T @ X @ T  # noqa: E731
    hp = [(wr @ T, vr @ T, w) for wr, vr, w in hinge_points]
    return FeSystem(model, T, red(M), red(C), red(G), red(K), red(Kh), red(K_bend), red(K_found),
                    hinge_ang, hp, hinge_kv)
