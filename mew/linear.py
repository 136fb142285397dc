"""Input-output linear models of an assembled system, full or reduced, as one construction.

Coordinates: q = T p + q_road z_road, where T spans (part of) the coordinates that satisfy the contact
constraints (all of them for the full model: T = N, an orthonormal basis of the null space of H^T;
a Ritz basis for the reduced model) and q_road is the static constraint mode of the road (the
contact points rise with the road, H^T q_road = -1, at least strain energy). Projection gives

    M_p p'' + C_p p' + K_p p = T^T f - T^T M q_road z_road'' - T^T C q_road z_road' - T^T K q_road z_road

so a road input acts through its height, velocity and acceleration (the FMU takes all three); the
constraint forces drop out (T^T H = 0) and are recovered for the output by the momentum balance of the
hub (contact force = (M q'')_hub_z - F_hub) or, without a hub coordinate, by least squares on the
constraint rows. Inputs and outputs are named and carry units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from mew.errors import MewInputError
from mew.system import System

DIRECTIONS = ("radial", "tangential")
QUANTITIES = {"displacement": (0, "m"), "velocity": (1, "m/s"), "acceleration": (2, "m/s^2")}


@dataclass(frozen=True)
class PointForce:
    """A point force on the ring [N] at angle_deg (system frame), radial (outward +) or tangential."""

    angle_deg: float
    direction: str = "radial"
    name: str | None = None

    @property
    def label(self) -> str:
        return self.name or f"F_{self.direction[0]}@{self.angle_deg:g}"


@dataclass(frozen=True)
class PointResponse:
    """Ring response at angle_deg: displacement/velocity/acceleration, radial or tangential.

    ``relative``: relative to the hub (a deflection) instead of absolute.
    """

    angle_deg: float
    direction: str = "radial"
    quantity: str = "acceleration"
    relative: bool = False
    name: str | None = None

    @property
    def label(self) -> str:
        q = {"displacement": "x", "velocity": "v", "acceleration": "a"}[self.quantity]
        return self.name or f"{q}_{self.direction[0]}{'_rel' if self.relative else ''}@{self.angle_deg:g}"


HUB_FORCE = "hub_force"  # upward force on the hub [N] (needs hub coordinate z)
ROAD = "road"  # road height under the contact point, up + [m]; expands to z, z', z''
HUB_OUTPUTS = {"hub_z": (0, "m"), "hub_v": (1, "m/s"), "hub_a": (2, "m/s^2")}
CONTACT_FORCE = "contact_force"  # perturbation of the total upward contact force [N]


@dataclass
class SecondOrderModel:
    """M p'' + C p' + K p = Bu u, outputs linear in q, q', q'' and u, with q = T p + Qu u."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Bu: np.ndarray
    T: np.ndarray
    Qu: np.ndarray  # (n, n_u, 3): q, q', q'' contributions of each input (road mode)
    F: np.ndarray  # (n, n_u): full-space generalised force of each input (zero for road inputs)
    Y: list  # output rows: (kind, row vector or data)
    input_names: list[str]
    input_units: list[str]
    output_names: list[str]
    output_units: list[str]
    system: System


def _check_direction(d: str) -> None:
    if d not in DIRECTIONS:
        raise MewInputError(f"direction must be one of {DIRECTIONS}, got {d!r}")


def point_rows(system: System, angle_deg: float, direction: str, relative: bool = False) -> np.ndarray:
    """Row r with r @ q = displacement of the ring point in that direction [m]."""
    _check_direction(direction)
    pv, pw = system.basis.shapes(np.deg2rad(angle_deg), absolute=not relative)
    return (pw if direction == "radial" else pv)[0]


def road_mode(system: System) -> np.ndarray:
    """Static constraint mode of the road: H^T q = -1 (every contact point up by 1 m), least energy.

    The hub coordinates are held (Craig-Bampton: the hub is the other boundary coordinate), so a road
    height alone already deforms the ring and loads the hub; the road's velocity and acceleration add
    the damping and inertia of that deformation.
    """
    nr = system.basis.n_ring
    H = system.contact.H[:nr]
    n, m = H.shape
    K = np.real(system.mats.K)[:nr, :nr]
    KKT = np.zeros((n + m, n + m))
    KKT[:n, :n] = K
    KKT[:n, n:] = H
    KKT[n:, :n] = H.T
    rhs = np.concatenate([np.zeros(n), -np.ones(m)])
    try:
        sol = np.linalg.solve(KKT, rhs)
    except np.linalg.LinAlgError as exc:
        raise MewInputError("the road constraint mode is singular") from exc
    q = np.zeros(system.size)
    q[:nr] = sol[:n]
    return q


def build(system: System, inputs, outputs, T: np.ndarray | None = None) -> SecondOrderModel:
    """The projected second-order model with the given inputs/outputs (T None = full null space)."""
    n = system.size
    b = system.basis
    contact = system.contact is not None
    if T is None:
        T = sla.null_space(system.contact.H.T) if contact else np.eye(n)
    names, units, Qu = [], [], []
    f_cols, ext_cols = [], []  # projected forcing per input; external generalised force per input
    for u in inputs:
        if u == ROAD:
            if not contact:
                raise MewInputError("a road input needs the ground_contact term")
            qr = road_mode(system)
            for k, (nm, un) in enumerate((("z_road", "m"), ("z_road_dot", "m/s"), ("z_road_ddot", "m/s^2"))):
                mat = (system.K, system.C, system.M)[k]
                f_cols.append(-(mat @ qr))
                ext_cols.append(np.zeros(n))
                q3 = np.zeros((n, 3), dtype=complex if np.iscomplexobj(system.K) else float)
                q3[:, k] = qr
                Qu.append(q3)
                names.append(nm)
                units.append(un)
            continue
        if u == HUB_FORCE:
            if "z" not in b.hub_dofs:
                raise MewInputError("a hub_force input needs the hub_mass term with hub coordinate z")
            f = np.zeros(n)
            f[b.index("hub_z")] = 1.0
            names.append("F_hub")
        elif isinstance(u, PointForce):
            f = point_rows(system, u.angle_deg, u.direction, relative=False)
            names.append(u.label)
        else:
            raise MewInputError(f"unknown input {u!r}")
        units.append("N")
        f_cols.append(f.astype(complex) if np.iscomplexobj(system.K) else f)
        ext_cols.append(f)
        Qu.append(np.zeros((n, 3)))
    F = np.array(f_cols).T if f_cols else np.zeros((n, 0))
    F_ext = np.array(ext_cols).T if ext_cols else np.zeros((n, 0))
    Qu_arr = np.stack(Qu, axis=1) if Qu else np.zeros((n, 0, 3))
    Y, onames, ounits = [], [], []
    for y in outputs:
        if isinstance(y, PointResponse):
            if y.quantity not in QUANTITIES:
                raise MewInputError(f"quantity must be one of {tuple(QUANTITIES)}, got {y.quantity!r}")
            k, un = QUANTITIES[y.quantity]
            Y.append(("q", k, point_rows(system, y.angle_deg, y.direction, y.relative)))
            onames.append(y.label)
            ounits.append(un)
        elif y in HUB_OUTPUTS:
            if "z" not in b.hub_dofs:
                raise MewInputError(f"output {y!r} needs the hub_mass term with hub coordinate z")
            k, un = HUB_OUTPUTS[y]
            r = np.zeros(n)
            r[b.index("hub_z")] = 1.0
            Y.append(("q", k, r))
            onames.append(y)
            ounits.append(un)
        elif y == CONTACT_FORCE:
            if not contact:
                raise MewInputError("a contact_force output needs the ground_contact term")
            Y.append(("contact", None, None))
            onames.append(y)
            ounits.append("N")
        else:
            raise MewInputError(f"unknown output {y!r}")
    Mp = T.T @ system.M @ T
    Cp = T.T @ system.C @ T
    Kp = T.T @ system.K @ T
    Bu = T.T @ F
    return SecondOrderModel(Mp, Cp, Kp, Bu, T, Qu_arr, F_ext, Y, names, units, onames, ounits, system)


def first_order_matrix(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
    """A [1/s, 1/s^2] of z' = A z, z = [q, q'], for M q'' + C q' + K q = 0 (complex when K is: structural
    damping)."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.zeros((2 * n, 2 * n), dtype=complex if np.iscomplexobj(K) else float)
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    A[n:, n:] = -Minv @ C
    return A


def state_space_matrices(model: SecondOrderModel):
    """(A, B, C, D) of x = [p, p'] for a SecondOrderModel."""
    s = model.system
    n = model.M.shape[0]
    Minv = np.linalg.inv(model.M)
    dtype = complex if np.iscomplexobj(model.K) or np.iscomplexobj(model.Bu) else float
    A = np.zeros((2 * n, 2 * n), dtype=dtype)
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ model.K
    A[n:, n:] = -Minv @ model.C
    nu = model.Bu.shape[1]
    B = np.zeros((2 * n, nu), dtype=dtype)
    B[n:] = Minv @ model.Bu
    # q, q', q'' as linear maps of (x, u)
    T = model.T
    Qx = [np.hstack([T, np.zeros_like(T)]), np.hstack([np.zeros_like(T), T]), T @ A[n:]]
    Qb = [model.Qu[:, :, 0], model.Qu[:, :, 1], T @ B[n:] + model.Qu[:, :, 2]]
    rows_C, rows_D = [], []
    for kind, k, r in model.Y:
        if kind == "q":
            rows_C.append(r @ Qx[k])
            rows_D.append(r @ Qb[k])
        else:  # total contact force: lambda = s (M q'' + C q' + K q - f) for any row s with s H = -1
            if "z" in s.basis.hub_dofs:
                sel = np.zeros(s.size)
                sel[s.basis.index("hub_z")] = 1.0  # h_z = -1 at every contact: the hub's momentum balance
            else:
                sel = -np.linalg.pinv(s.contact.H).sum(axis=0)
            c_row = sel @ (s.M @ Qx[2] + s.C @ Qx[1] + s.K @ Qx[0])
            d_row = sel @ (s.M @ Qb[2] + s.C @ Qb[1] + s.K @ Qb[0] - model.F)
            rows_C.append(c_row)
            rows_D.append(d_row)
    C = np.array(rows_C) if rows_C else np.zeros((0, 2 * n))
    D = np.array(rows_D) if rows_D else np.zeros((0, nu))
    return A, B, C, D


def frf(A, B, C, D, freqs_hz: np.ndarray) -> np.ndarray:
    """Frequency response H[out, in, f] = C (i w I - A)^-1 B + D at freqs_hz [Hz].

    Uses one eigen-decomposition of A (O(n^3) once, then O(n) per frequency and channel) when A is
    well diagonalisable, else a direct solve per frequency.
    """
    w = 2 * np.pi * np.asarray(freqs_hz, dtype=float)
    lam, V = np.linalg.eig(A)
    cond = np.linalg.cond(V)
    if np.isfinite(cond) and cond < 1e8:
        CV = C @ V
        VB = np.linalg.solve(V, B)
        G = 1.0 / (1j * w[None, :] - lam[:, None])  # (modes, f)
        H = np.einsum("om,mf,mi->oif", CV, G, VB, optimize=True)
    else:
        n = A.shape[0]
        H = np.empty((C.shape[0], B.shape[1], w.size), dtype=complex)
        for k, wk in enumerate(w):
            H[:, :, k] = C @ np.linalg.solve(1j * wk * np.eye(n) - A, B)
    return H + D[:, :, None]
