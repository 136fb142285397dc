"""FMU-side stepping of the rolling wheel with discrete hinges (:mod:`mew.rolling`, the LPV model).

The FMU (``hinge_model`` = 1, :func:`rolling_pair`) steps :class:`fmu_src.rolling_pair.RollingSwitchedPair`
(road chain, unilateral contact events, phase-grid step maps); :class:`RollingStepper` below is the
earlier cell stepper (contact model only, inputs held), kept as a second, independent stepping of the
same LPV model for the tests.

The physics model is :func:`mew.rolling.rolling_wheel`; this module only makes its stepping cheap
enough for a co-simulation (pure math, no FMI). SI units, time in seconds, angles in rad.

Model stepped (the same as :func:`mew.rolling.step` whenever the sub-steps coincide): the pitch is
cut into ``G`` equal angle cells (``G = 1 / default_pitch_fraction``: 192 for 12 hinges); in cell j
(angles ``a_j .. a_j+1``) the matrix A is frozen at the cell's mid angle and the state is written
about the moving frozen equilibrium, linear in time between the cell's end values
``x_qs(a_j)``, ``x_qs(a_j+1)`` (``x_qs = -A^-1 (B u + b)`` at those angles):
``xi = x - x_qs_lin(t)``, ``xi' = A_j xi - (x_qs(a_j+1) - x_qs(a_j)) / tau`` with ``tau`` the cell's
duration. The hinge angle advances at the spin rate, so at a fixed speed the cells repeat every
pitch: the whole-cell maps ``x -> P_j x + H_j u`` are computed once (per speed) and cycled.

A communication step h from an angle inside cell j0 is: the rest of cell j0, whole cells, and the
start of the end cell. The remainders are handled exactly (not rounded to the grid): inside a cell
the model is a time-invariant linear system, advanced over the remainder s through the eigen
decomposition A_j = V diag(lam) V^-1 precomputed per cell (``xi(s) = V (e^{lam s} z + (e^{lam s} - 1)
/ lam zf)``), two complex matrix-vector products per remainder. Whole-cell runs are one real
matrix-vector product: the composed map of the ``c`` cells from cell j is cached per (j, c).
If an eigenvector basis is ill-conditioned (cond > 1e8) that cell's remainders use scipy's expm.

Inputs are held over the step (zero-order hold; no road chain here, unlike the smeared wheel's
:mod:`fmu_src.wheel_pair`). ``u = [F_susp, z_road, z_road_dot, z_road_ddot, 1]`` (the table's
inputs and the constant 1 carrying the static load): F_hub = f_static - F_susp. At rest (speed 0) the
model is the frozen one at the given hinge angle, stepped by its exact ZOH.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import expm
from threadpoolctl import threadpool_limits

if TYPE_CHECKING:  # mew (and python-control) load when a model is built: the slave script imports
    from mew.rolling import RollingWheel  # this module, and a missing package must be logged there

#: eigenvector bases with a condition number above this use expm for the remainders
COND_MAX = 1e8


@dataclass
class _Cell:
    A: np.ndarray  # (n, n) frozen at the mid angle
    P: np.ndarray  # (n, n + m) whole-cell map on [x; u]
    # remainders in modal coordinates (one of each conjugate pair; real arithmetic), or None (expm):
    S: np.ndarray | None = None  # (2k, n + m): [Re; Im] rows of V^-1 (interleaved), on [x; u] about x_qs
    SdQ: np.ndarray | None = None  # (2k, m): S (Q1 - Q0) / tau (the equilibrium's rate)
    W: np.ndarray | None = None  # (n, 2k): [Re, -Im] of c_k v_k interleaved: xi = W (z as floats)
    SQ: np.ndarray | None = None  # (2n, m): u -> [x_qs at the cell start; its rate]
    lam: np.ndarray | None = None  # (k,) kept eigenvalues


class RollingStepper:
    """Cycled sub-step maps of one :class:`mew.rolling.RollingWheel` at its speed (module docstring).

    ``wheel``: the contact model (no flight: the switching is not done here); ``f_static`` [N]: the
    static suspension force (F_hub = f_static - F_susp); ``n_cells``: angle cells per pitch (None: the
    wheel's default sub-step).
    """

    def __init__(self, wheel: RollingWheel, f_static: float, n_cells: int | None = None) -> None:
        from mew.rolling import trig_weights

        self._trig = trig_weights
        if wheel.free_hub:
            raise ValueError("RollingStepper steps the contact model only")
        self.wheel = wheel
        self.n = wheel.n_states
        self.m = 5
        nw_in = len(wheel.input_names)
        Tc = np.zeros((nw_in, self.m))
        Tc[0, 0], Tc[0, 4] = -1.0, float(f_static)
        Tc[1, 1] = Tc[2, 2] = Tc[3, 3] = 1.0
        self._Tc = Tc
        jf = wheel.output_names.index("contact_force")
        # node matrices on u = [F_susp, z, zd, zdd, 1]: B_aug = [B Tc (+ b in the 1 column)]
        self._Baug = np.einsum("kij,jl->kil", wheel.B, Tc)
        self._Baug[:, :, 4] += wheel.b
        Y = np.concatenate([wheel.C, np.einsum("kij,jl->kil", wheel.D, Tc)], axis=2)
        Y[:, :, self.n + 4] += wheel.d
        Y[:, jf, self.n + 4] += wheel.load_n  # total contact force
        self._Y = Y  # (M, p, n + m)
        self.omega = float(wheel.omega)
        self.pitch = float(wheel.pitch)
        self._cache: dict[tuple[int, int], np.ndarray] = {}
        self._zoh: dict[float, np.ndarray] = {}
        if self.omega == 0:
            self.G, self.tau = 0, math.inf
            self.cells: list[_Cell] = []
            return
        self.G = int(n_cells) if n_cells is not None else math.ceil(1.0 / wheel.default_pitch_fraction - 1e-9)
        self.tau = wheel.pitch_period / self.G
        with threadpool_limits(1):
            self._Q = [self.quasi_static(self.pitch * j / self.G) for j in range(self.G + 1)]
            self.cells = [self._cell(j) for j in range(self.G)]

    # ------------------------------------------------------------------ matrices at an angle
    def _weights(self, psi: float) -> np.ndarray:
        return self._trig(self.wheel.psi_nodes.size, (psi % self.pitch) / self.pitch)

    def A_at(self, psi: float) -> np.ndarray:
        """A at hinge angle psi [rad] (trigonometric interpolation of the nodes)."""
        return np.tensordot(self._weights(psi), self.wheel.A, axes=1)

    def quasi_static(self, psi: float) -> np.ndarray:
        """(n, m) map u -> x_qs, the frozen equilibrium at psi [rad]."""
        w = self._weights(psi)
        A = np.tensordot(w, self.wheel.A, axes=1)
        B = np.tensordot(w, self._Baug, axes=1)
        return -np.linalg.solve(A, B)

    def output_rows(self, psi: float) -> np.ndarray:
        """(p, n + m) output rows y = Y [x; u] at psi [rad] (wheel output order; contact force total)."""
        return np.tensordot(self._weights(psi), self._Y, axes=1)

    def _cell(self, j: int) -> _Cell:
        n, tau = self.n, self.tau
        A = self.A_at(self.pitch * (j + 0.5) / self.G)
        Q0, Q1 = self._Q[j], self._Q[j + 1]
        Ph = expm(A * tau)
        # int_0^tau e^{A s} ds = A^-1 (e^{A tau} - I) (A is regular: the contact model has no free mode)
        Gm = np.linalg.solve(A, Ph - np.eye(n))
        # x_end = Ph (x - Q0 u) - Gm (Q1 - Q0) u / tau + Q1 u
        H = -Ph @ Q0 - Gm @ (Q1 - Q0) / tau + Q1
        cell = _Cell(A, np.hstack([Ph, H]))
        lam, V = np.linalg.eig(A)
        n_pos, n_neg = int((lam.imag > 0).sum()), int((lam.imag < 0).sum())
        if np.linalg.cond(V) < COND_MAX and np.all(np.abs(lam) > 0) and n_pos == n_neg:
            # A is real: keep one of each conjugate pair (x = Re sum c_k v_k z_k with c = 2 for a pair,
            # 1 for a real eigenvalue): real products of half the complex size
            Vinv = np.linalg.inv(V)
            keep = lam.imag >= 0
            Vk = V[:, keep] * np.where(lam.imag[keep] > 0, 2.0, 1.0)
            k = int(keep.sum())
            S = np.empty((2 * k, n))  # rows interleaved [Re, Im] so that S @ x views as complex
            S[0::2], S[1::2] = Vinv[keep].real, Vinv[keep].imag
            W = np.empty((n, 2 * k))  # columns interleaved [Re, -Im]: x = W (w viewed as float)
            W[:, 0::2], W[:, 1::2] = Vk.real, -Vk.imag
            cell.lam = lam[keep]
            cell.S = np.ascontiguousarray(np.hstack([S, -S @ Q0]))  # on [x; u]: modal xi at the cell start
            cell.SdQ = np.ascontiguousarray(S @ (Q1 - Q0) / tau)
            cell.W = np.ascontiguousarray(W)
            cell.SQ = np.ascontiguousarray(np.vstack([Q0, (Q1 - Q0) / tau]))  # (2n, m): x_qs and its rate
        return cell

    # ------------------------------------------------------------------ stepping
    def _piece(self, j: int, k: int) -> np.ndarray:
        """Composed map on [x; u] of 2^k whole cells from cell j (cached; built by doubling)."""
        key = (j % self.G, k)
        M = self._cache.get(key)
        if M is None:
            if k == 0:
                M = self.cells[j % self.G].P
            else:
                a, b = self._piece(j, k - 1), self._piece(j + 2 ** (k - 1), k - 1)
                n = self.n
                M = np.hstack([b[:, :n] @ a[:, :n], b[:, :n] @ a[:, n:] + b[:, n:]])
            self._cache[key] = M
        return M

    def _run(self, j: int, c: int, z: np.ndarray) -> np.ndarray:
        """The state after c whole cells from cell j, from z = [x; u] (popcount(c) products)."""
        n = self.n
        k = 0
        while c:
            if c & 1:
                z[:n] = self._piece(j, k) @ z
                j += 2 ** k
            c >>= 1
            k += 1
        return z[:n].copy()

    def _partial(self, j: int, r0: float, r1: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """State at offset r1 [s] in cell j from the state x at offset r0 [s] (0 <= r0 <= r1 <= tau)."""
        if r1 <= r0:
            return x
        cell, tau = self.cells[j], self.tau
        s = r1 - r0
        if cell.S is not None:  # xi = x - x_qs_lin in modal coordinates (complex views of real arrays)
            z = np.concatenate([x, u])
            zs = (cell.SdQ @ u).view(complex)
            zx = (cell.S @ z).view(complex) - r0 * zs
            e = np.exp(cell.lam * s)
            w = e * zx - (e - 1.0) / cell.lam * zs
            q = cell.SQ @ u
            n = self.n
            return cell.W @ w.view(float) + q[:n] + r1 * q[n:]
        n = self.n
        slope = (self._Q[j + 1] - self._Q[j]) @ u / tau
        E = np.zeros((n + 1, n + 1))
        E[:n, :n] = cell.A * s
        E[:n, n] = -slope * s
        X = expm(E)
        xi = X[:n, :n] @ (x - self._Q[j] @ u - r0 * slope) + X[:n, n]
        return xi + self._Q[j] @ u + r1 * slope

    def _split(self, phase: float) -> tuple[int, float]:
        """(cell, offset [s]) of a phase [s] in [0, pitch period)."""
        f = phase / self.tau
        j = int(math.floor(f + 1e-12))
        r = max(0.0, (f - j) * self.tau)
        if j >= self.G:
            j, r = j - self.G, 0.0
        return j, r

    def advance(self, x: np.ndarray, phase: float, u: np.ndarray, h: float) -> tuple[np.ndarray, float]:
        """Advance x by h [s] from the hinge phase ``phase`` [s] (psi = omega phase) with u (m,) held.

        Returns (x_new, phase_new) with phase_new in [0, pitch period)."""
        if self.omega == 0:
            return self._frozen_step(x, u, h), 0.0
        n, tau = self.n, self.tau
        j, r = self._split(phase)
        z = np.concatenate([x, u])
        end = r + h
        if end <= tau:
            xe = self._partial(j, r, end, x, u)
        else:
            c = int(math.floor(end / tau + 1e-12)) - 1  # whole cells after cell j0
            if r > 0:  # the rest of cell j0
                z[:n] = self._partial(j, r, tau, x, u)
                j0, nc = j + 1, c
            else:
                j0, nc = j, c + 1
            xe = self._run(j0, nc, z) if nc > 0 else z[:n]
            je = (j + 1 + c) % self.G
            rem = end - (c + 1) * tau
            if rem > 1e-12 * tau:
                xe = self._partial(je, 0.0, min(rem, tau), xe, u)
        Tp = self.G * tau
        new = (phase + h) % Tp
        return xe, new

    def _frozen_step(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        M = self._zoh.get(h)
        if M is None:
            n, m = self.n, self.m
            A = np.tensordot(self._weights(self._psi0_rest), self.wheel.A, axes=1)
            B = np.tensordot(self._weights(self._psi0_rest), self._Baug, axes=1)
            E = np.zeros((n + m, n + m))
            E[:n, :n], E[:n, n:] = A * h, B * h
            with threadpool_limits(1):
                M = expm(E)[:n]
            self._zoh[h] = M
        return M @ np.concatenate([x, u])

    _psi0_rest = 0.0

    def outputs(self, x: np.ndarray, phase: float, u: np.ndarray) -> np.ndarray:
        """Outputs (wheel order; contact force total) at state x, phase [s], input u."""
        psi = self._psi0_rest if self.omega == 0 else self.omega * phase
        return self.output_rows(psi) @ np.concatenate([x, u])

    def phase_of(self, psi: float) -> float:
        """The phase [s] in [0, pitch period) of hinge angle psi [rad] (at rest: the frozen angle is set)."""
        if self.omega == 0:
            self._psi0_rest = float(psi)
            self._zoh.clear()
            return 0.0
        return (float(psi) % self.pitch) / self.omega

    def periodic_state(self, phase: float, u: np.ndarray) -> np.ndarray:
        """The hinge-passing periodic orbit's state at phase [s] for u held (at rest: the equilibrium)."""
        if self.omega == 0:
            w = self._weights(self._psi0_rest)
            A = np.tensordot(w, self.wheel.A, axes=1)
            return -np.linalg.solve(A, np.tensordot(w, self._Baug, axes=1) @ u)
        n = self.n
        M = np.hstack([np.eye(n), np.zeros((n, self.m))])
        for cell in self.cells:  # the monodromy over one pitch from phase 0
            M = np.hstack([cell.P[:, :n] @ M[:, :n], cell.P[:, :n] @ M[:, n:] + cell.P[:, n:]])
        x0 = np.linalg.solve(np.eye(n) - M[:, :n], M[:, n:] @ u)
        x, _ = self.advance(x0, 0.0, u, phase) if phase > 0 else (x0, 0.0)
        return x


# ---------------------------------------------------------------------- the FMU's view
#: hinge_model values of the FMU parameter
SMEARED, DISCRETE = 0, 1
HINGE_MODELS = {SMEARED: "smeared", DISCRETE: "discrete"}


class _FrozenSwitch:
    """At rest (speed 0) the discrete-hinge wheel is time-invariant: the frozen modes at the start angle
    as a :class:`fmu_src.switched.SwitchedPair` on X, with the (constant) phase appended to the state."""

    def __init__(self, modes, psi0: float, psi_nodes: np.ndarray, pitch: float, nx: int, tol: float) -> None:
        from fmu_src.switched import Mode, SwitchedPair
        from mew.rolling import trig_weights

        w = trig_weights(psi_nodes.size, (psi0 % pitch) / pitch)
        frozen = []
        for md in modes:
            Z = np.tensordot(w, md.Z, axes=1)
            frozen.append((Mode(md.name, Z[:nx, :nx], Z[:nx, nx:], w @ md.guard, md.reset),
                           np.tensordot(w, md.Y, axes=1)))
        self.sp = SwitchedPair(tuple(f[0] for f in frozen), guard_tol=tol, outputs=tuple(f[1] for f in frozen))
        self.nx, self.n = nx, nx + 1
        self.Z0 = np.tensordot(w, modes[0].Z, axes=1)

    def plan(self, h: float) -> None:
        self.sp.plan(h)

    def outputs(self, mode: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.sp.outputs[mode] @ np.concatenate([x[:-1], u])

    def instant(self, x, u, mode, armed):
        xx, mode, armed = self.sp.instant(x[:-1], u, mode, armed)
        return np.append(xx, x[-1]), mode, armed

    def advance(self, x, u, mode, armed, h):
        from fmu_src.rolling_pair import RollStep

        r = self.sp.advance(x[:-1], u, mode, armed, h)
        return RollStep(np.append(r.x, x[-1]), r.mode, r.armed, r.events, r.y)


@dataclass
class RollingPair:
    """What :class:`fmu_src.MEWWheel.MEWWheel` steps when ``hinge_model`` is discrete: ``pair``
    (plan / instant / advance / outputs: :class:`fmu_src.rolling_pair.RollingSwitchedPair` rolling, a
    frozen :class:`fmu_src.switched.SwitchedPair` at rest), ``x0`` = [periodic state; phase], ``table``
    the frozen model at the start angle as the table's LinearStateSpace (for the slave's bookkeeping),
    ``notes``, ``road_states`` (the road chain's state indices), ``bilateral``."""

    pair: object
    x0: np.ndarray
    table: object
    notes: list[str]
    road_states: tuple[int, ...] = ()
    bilateral: bool = True

    @property
    def n_states(self) -> int:
        return self.pair.n

    def outputs(self, mode: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.pair.outputs(mode, x, u)


def rolling_pair(params, output_names: tuple[str, ...]) -> RollingPair:
    """The discrete-hinge rolling wheel for the FMU parameters (``hinge_model`` = 1): pinned, bilateral or
    unilateral contact, road chain, contact events (:mod:`fmu_src.rolling_pair`).

    Passes on mew's refusals (6 and 9 published hinges: MewPhysicsError / MewInputError with the reason)."""
    import warnings

    from fmu_src.linear_slave import LinearStateSpace
    from fmu_src.rolling_pair import RollingSwitchedPair, lpv_modes
    from fmu_src.wheel_model import speed_kmh, static_suspension_force, wheel_params
    from fmu_src.wheel_pair import GUARD_TOL_REL
    from mew.errors import MewWarning
    from mew.rolling import rolling_wheel, trig_weights

    p = wheel_params(params)
    load = float(params["load_n"])
    c_t = float(params["tread_damping"])
    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore", MewWarning)
        # n_modes: fixed-interface modes per node of the LPV Ritz basis (before this, mew.rolling's default 12
        # was used whatever the parameter said)
        w = rolling_wheel(p, load, speed_kmh(params), n_modes=int(params["n_modes"]),
                          harmonics=int(params["harmonics"]),
                          hoop_tension=bool(params["hoop_tension"]),
                          tread_stiffness=float(params["tread_stiffness"]), tread_damping=c_t)
        f_static = static_suspension_force(load, p)
        modes, nx, bilateral = lpv_modes(w, f_static, tuple(output_names), c_t,
                                         unilateral=bool(params["unilateral"]))
        tol = GUARD_TOL_REL * load
        psi0 = float(params["hinge_phase_deg"])  # rad (display deg)
        u0 = np.array([f_static, 0.0, 0.0, 0.0, 1.0])
        n = w.n_states
        if w.omega > 0:
            G = math.ceil(1.0 / w.default_pitch_fraction - 1e-9)
            pair = RollingSwitchedPair(modes, w.psi_nodes, w.pitch, w.omega, nx, tol, G)
            ph0 = (psi0 % w.pitch) / w.omega
            X0 = pair.periodic_state(ph0, u0)
            Z = pair.Z_at(0, ph0)
            cells = f"{G} Magnus cells per pitch, phase-grid step maps"
        else:
            pair = _FrozenSwitch(modes, psi0, w.psi_nodes, w.pitch, nx, tol)
            ph0 = 0.0
            Z = pair.Z0
            X0 = np.zeros(nx)
            X0[:n] = -np.linalg.solve(Z[:n, :n], Z[:n, nx:] @ u0)
            cells = "at rest: the frozen model at the start angle, exact steps"
    x0 = np.append(X0, ph0)
    A = np.zeros((nx + 1, nx + 1))
    A[:nx, :nx] = Z[:nx, :nx]
    B = np.zeros((nx + 1, 6))  # the input derivatives (z_road_dddot, F_susp_dot): zero columns here
    B[:nx, :4] = Z[:nx, nx : nx + 4]
    wts = trig_weights(w.psi_nodes.size, ((psi0 if w.omega == 0 else w.omega * ph0) % w.pitch) / w.pitch)
    Yr = np.tensordot(wts, modes[0].Y, axes=1)
    C = np.zeros((len(output_names), nx + 1))
    C[:, :nx] = Yr[:, :nx]
    table = LinearStateSpace(A=A, B=B, C=C, D=np.hstack([Yr[:, nx : nx + 4], np.zeros((len(output_names), 2))]),
                             input_names=("F_susp", "z_road", "z_road_dot", "z_road_ddot", "z_road_dddot",
                                          "F_susp_dot"), output_names=tuple(output_names), y0=Yr[:, nx + 4], x0=x0)
    kind = "bilateral" if bilateral else "unilateral (contact events inside the step)"
    notes = list(w.notes) + [f"discrete hinges: {w.interpolation}; {cells}; {nx} states, {kind}, road chain"]
    return RollingPair(pair, x0, table, notes, (nx - 2, nx - 1), bilateral)
