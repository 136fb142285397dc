"""Fast switched stepping of the discrete-hinge rolling wheel (:mod:`mew.rolling`): road chain, exact-enough
contact events, phase-grid step maps. Pure math, no FMI; SI units, time in seconds, angles in rad.

Model. The LPV wheel of :func:`mew.rolling.rolling_wheel` (trigonometric interpolation in the hinge
angle psi, exact) is written, per contact mode, as one homogeneous linear system on
``z = [X; u]`` with ``X = [x_w; d; zeta; zeta_v]`` and ``u = [F_susp, z_road, z_road_dot, z_road_ddot, 1]``
held over a step: ``z' = Z_k(psi(t)) z`` with ``psi = Omega t`` (Omega the spin rate). ``zeta``,
``zeta_v`` are the road chain of :mod:`fmu_src.wheel_pair` (the road seen inside a step is
``z + z' s + z'' s^2 / 2``; both zeroed when a road input is set), ``d`` the released tread's
compression (flight, tread damper); contact (mode 0) and flight (mode 1) have the guards, exit resets
and outputs of :mod:`fmu_src.wheel_pair` (take-off when the total contact force reaches 0, touch-down
when the ring reaches the tread's free end). Pinned and bilateral wheels have the contact model in
both modes, the second with the guard's sign flipped (it only tracks the sign of the force).

Cells. The pitch period ``T_p = 2 pi / (N Omega)`` is cut into ``G`` equal cells of ``tau = T_p / G``.
A cell's map is the fourth-order Magnus exponential (two Gauss points t+-, ``expm(tau / 2 (Z1 + Z2) +
sqrt(3) / 12 tau^2 [Z2, Z1])``): global error O(tau^4) for the slowly varying part; checked against
solve_ivp (tests/test_rolling_pair.py, benchmarks/rolling_speed.py).

Phase grid (the speed-up). At a fixed speed and step h the whole-step map from a start phase
``phi`` is a smooth T_p-periodic function ``M(phi)``. It is computed once, exactly for the cell model,
at the G cell boundaries ``phi_j = j tau`` (c whole cells and one remainder of ``r = h - c tau``,
a Magnus exponential from phi_j of length r), together with the guard's values and slopes at the
sub-points ``phi_j + i tau`` and ``phi_j + h`` (the screening rows of :mod:`fmu_src.switched`). A step
from any phase is then the 4-point Lagrange interpolation in phi of those rows: one matrix-vector
product of ``4 (n_X + 3 K)`` rows. Interpolation error: O((tau d/dphi)^4) of M, measured below 1e-6 of
the state (tests). For commensurate h and T_p the phases would be a finite set; they are not in
general, which is why the maps are interpolated (no rounding of the phase to the grid).

Events. If the mode is not armed or any screening value is <= 0, the step is redone sub-interval by
sub-interval (interpolated sub-interval maps); a flagged sub-interval is examined on the
frozen-coefficient model whose matrix is the sub-interval's Magnus exponent Omega_4 / L (so that, event
or not, it ends where a Magnus cell would; inside, it is the exact solution of that constant matrix:
its difference from the LPV solution is of the Magnus method's order over one cell) with the guard's
Taylor polynomial and :func:`fmu_src.switched.first_event` (the smeared pair's locator), in pieces of
at most ``1 / rho`` (rho the largest eigenvalue modulus); the mode is switched at the event, the
exit reset applied, and the sub-interval finished on the other mode (several events per step, the
arming rule and the bounce of :class:`fmu_src.switched.SwitchedPair`). Outputs refer to the end of
the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm
from threadpoolctl import threadpool_limits

from fmu_src.switched import Event, SwitchError, first_event

#: Taylor order of the frozen-coefficient solution inside an examined piece (rho s <= 1: 1/21! ~ 2e-20)
TAYLOR_ORDER = 20
SQ3 = math.sqrt(3.0)


def lagrange4(f: float) -> np.ndarray:
    """Weights of the 4-point Lagrange interpolation at f in [0, 1) from nodes -1, 0, 1, 2."""
    return np.array([-f * (f - 1) * (f - 2) / 6, (f + 1) * (f - 1) * (f - 2) / 2,
                     -(f + 1) * f * (f - 2) / 2, (f + 1) * f * (f - 1) / 6])


@dataclass
class LpvMode:
    """One contact mode as node arrays over one pitch: ``Z`` (M, n + m, n + m) the homogeneous matrix on
    [X; u] (rows of u zero), ``guard`` (M, n + m), ``Y`` (M, p, n + m) outputs, ``reset`` (n, n + m) exit
    reset (constant in psi) or None."""

    name: str
    Z: np.ndarray
    guard: np.ndarray
    Y: np.ndarray
    reset: np.ndarray | None = None


class RollStep(NamedTuple):
    """End of a step: state ``x`` ([X; phase]), ``mode``, ``armed``, ``events``, outputs ``y``."""

    x: np.ndarray
    mode: int
    armed: bool
    events: list
    y: np.ndarray


@dataclass
class _Plan:
    h: float
    c: int  # whole cells per step
    r: float  # remainder [s] (0 < r <= tau)
    lengths: np.ndarray  # sub-interval lengths [s]
    full: tuple  # per mode: (G + 3, n + p + 3 K, n + m) padded rows [M_end; Y_end M_end; screening]
    p: int  # outputs
    cellmaps: tuple  # per mode: (G + 3, n + m, n + m) padded one-cell maps
    remmaps: tuple  # per mode: (G + 3, n + m, n + m) padded remainder maps
    guards: tuple  # per mode: ((G + 3, n + m) guard rows, (G + 3, n + m) their rates) at the grid, padded


def _windows(E: np.ndarray, c: int) -> np.ndarray:
    """W[j] = E[j + c - 1] ... E[j + 1] E[j] (indices mod G) for every j: products of c consecutive maps
    of a cyclic sequence, by the block (prefix/suffix) method: about 3 products per window instead of c."""
    G, nz = E.shape[0], E.shape[1]
    if c == 0:
        return np.broadcast_to(np.eye(nz), E.shape).copy()
    Ex = E[np.arange(G + 2 * c) % G]  # the sequence extended
    nb = (G + c - 1) // c + 1  # blocks covering 0 .. G + c - 1
    suf = np.empty_like(Ex)  # suf[i] = E[block end - 1] ... E[i]
    pre = np.empty_like(Ex)  # pre[i] = E[i] ... E[block start]
    for blk in range(nb):
        b0, b1 = blk * c, min((blk + 1) * c, Ex.shape[0])
        if b0 >= b1:
            break
        suf[b1 - 1] = Ex[b1 - 1]
        for i in range(b1 - 2, b0 - 1, -1):
            suf[i] = suf[i + 1] @ Ex[i]
        pre[b0] = Ex[b0]
        for i in range(b0 + 1, b1):
            pre[i] = Ex[i] @ pre[i - 1]
    W = np.empty((G, nz, nz))
    for j in range(G):
        if j % c == 0:
            W[j] = suf[j]
        else:
            W[j] = pre[j + c - 1] @ suf[j]
    return W


class RollingSwitchedPair:
    """Two LPV modes on one state, stepped on phase-grid maps with events (module docstring).

    ``modes``: (mode 0, mode 1) on the same node angles; ``psi_nodes`` [rad] equally spaced over the
    pitch ``pitch`` [rad]; ``omega`` [rad/s] spin rate (> 0); ``n``: size of X; ``guard_tol`` [N]:
    arming tolerance; ``n_cells``: G.
    """

    def __init__(self, modes: tuple[LpvMode, LpvMode], psi_nodes: np.ndarray, pitch: float, omega: float,
                 n: int, guard_tol: float, n_cells: int, max_events: int = 64) -> None:
        from mew.rolling import trig_weights

        if not omega > 0:
            raise ValueError("RollingSwitchedPair needs a rolling wheel (omega > 0)")
        self._trig = trig_weights
        self.modes = modes
        self.M = psi_nodes.size
        self.pitch, self.omega = float(pitch), float(omega)
        self.Tp = self.pitch / self.omega
        self.G = int(n_cells)
        self.tau = self.Tp / self.G
        self.nx = int(n)  # X
        self.m = modes[0].Z.shape[1] - self.nx
        self.n = self.nx + 1  # the FMU's state: [X; phase]
        self.guard_tol = float(guard_tol)
        self.max_events = int(max_events)
        rho = 0.0
        for md in modes:
            for k in range(self.M):
                rho = max(rho, float(np.abs(np.linalg.eigvals(md.Z[k][: self.nx, : self.nx])).max()))
        self.rho = rho
        self._plans: dict[float, _Plan] = {}
        self._last: _Plan | None = None

    # ------------------------------------------------------------------ matrices at an angle
    def _w(self, t: float) -> np.ndarray:
        """Node weights at phase t [s]."""
        return self._trig(self.M, (t % self.Tp) / self.Tp)

    def Z_at(self, k: int, t: float) -> np.ndarray:
        """Mode k's homogeneous matrix at phase t [s]."""
        return np.tensordot(self._w(t), self.modes[k].Z, axes=1)

    def guard_at(self, k: int, t: float) -> np.ndarray:
        return self._w(t) @ self.modes[k].guard

    def magnus_matrix(self, k: int, t0: float, L: float) -> np.ndarray:
        """The constant matrix Omega_4 / L of mode k's fourth-order Magnus expansion over [t0, t0 + L]
        (phases in s): its exponential over L is the Magnus map; the frozen-coefficient model of an
        examined sub-interval (so that without an event it ends where the cell maps do)."""
        a = 0.5 - SQ3 / 6
        Z1, Z2 = self.Z_at(k, t0 + a * L), self.Z_at(k, t0 + (1 - a) * L)
        return 0.5 * (Z1 + Z2) + (SQ3 / 12) * L * (Z2 @ Z1 - Z1 @ Z2)

    def magnus(self, k: int, t0: float, L: float) -> np.ndarray:
        """Fourth-order Magnus map of mode k over [t0, t0 + L] (phases in s), on [X; u]."""
        return expm(L * self.magnus_matrix(k, t0, L))

    def direct_map(self, k: int, t0: float, h: float) -> np.ndarray:
        """Mode k's map over h [s] from phase t0 [s] by Magnus cells of tau starting at t0 (and one
        remainder): what the phase-grid interpolation approximates (tests)."""
        c = int(math.floor(h / self.tau * (1 + 1e-12)))
        r = h - c * self.tau
        if r <= 1e-9 * self.tau:
            c, r = c - 1, self.tau
        P = np.eye(self.nx + self.m)
        for i in range(c):
            P = self.magnus(k, t0 + i * self.tau, self.tau) @ P
        return self.magnus(k, t0 + c * self.tau, r) @ P

    def periodic_state(self, t: float, u: np.ndarray) -> np.ndarray:
        """X on the hinge-passing periodic orbit of the contact mode at phase t [s] with u held and no
        road (the road chain and d are 0): the wheel block of (I - P) X = P_u u over one pitch."""
        n = self.nx - 3
        P = np.eye(self.nx + self.m)
        with threadpool_limits(1):
            for j in range(self.G):
                P = self.magnus(0, j * self.tau, self.tau) @ P
            X = np.zeros(self.nx)
            X[:n] = np.linalg.solve(np.eye(n) - P[:n, :n], P[:n, self.nx :] @ u)
            if t > 0:
                X = (self.direct_map(0, 0.0, t) @ np.concatenate([X, u]))[: self.nx]
        return X

    # ------------------------------------------------------------------ precomputation
    def plan(self, h: float) -> _Plan:
        """The phase-grid maps for step h [s] (cached per step size to 12 digits)."""
        last = self._last
        if last is not None and last.h == h:
            return last
        key = float(f"{h:.12e}")
        pl = self._plans.get(key)
        if pl is None:
            if not (math.isfinite(key) and key > 0):
                raise ValueError(f"step size {h!r} s is not positive and finite")
            with threadpool_limits(1):
                pl = self._plan(key)
            if len(self._plans) >= 4:
                self._plans.clear()
            self._plans[key] = pl
        if pl.h == h:
            self._last = pl
        return pl

    def _plan(self, h: float) -> _Plan:
        G, tau, nx = self.G, self.tau, self.nx
        c = int(math.floor(h / tau * (1 + 1e-12)))
        r = h - c * tau
        if r <= 1e-9 * tau:  # h is a whole number of cells: the last one is the "remainder"
            c, r = c - 1, tau
        lengths = np.array([tau] * c + [r])
        K = c + 1
        grid = tau * np.arange(G)
        full, cells, rems, guards = [], [], [], []
        pad = np.r_[G - 1, np.arange(G), 0, 1]  # padded index k -> grid (k - 1) mod G
        for k in range(2):
            E = np.array([self.magnus(k, t, tau) for t in grid])  # (G, nz, nz)
            R = np.array([self.magnus(k, t, r) for t in grid]) if r != tau else E
            g = np.array([self.guard_at(k, t) for t in grid])  # (G, nz) guard at the grid phases
            gd = np.array([g[j] @ self.Z_at(k, grid[j]) for j in range(G)])  # its rate (frozen rows)
            p = self.modes[k].Y.shape[1]
            idx = np.arange(G)
            W = _windows(E, c)  # W[j]: the c whole cells from grid j
            Rj = R[(idx + c) % G]
            Pend = np.matmul(Rj, W)
            # guard value and rate at the sub-points i = 1..c and the end, as rows on z at the step start:
            # rows seeded at the sub-point and carried back through the cells (cheap: row-vector products)
            te = grid + h
            ge = np.array([self.guard_at(k, t) for t in te])
            gde = np.array([ge[j] @ self.Z_at(k, te[j]) for j in range(G)])
            seed_v = [g[(idx + i) % G] for i in range(1, c + 1)] + [np.einsum("ja,jab->jb", ge, Rj)]
            seed_d = [gd[(idx + i) % G] for i in range(1, c + 1)] + [np.einsum("ja,jab->jb", gde, Rj)]
            V = np.stack(seed_v + seed_d, axis=1)  # (G, 2K, nz): rows i = 1..K (values), then rates
            sub = np.r_[np.arange(1, K + 1), np.arange(1, K + 1)]  # sub-point of each row (K = end)
            for q in range(c, 0, -1):  # cell j + q - 1 carries the rows of sub-points >= q (end included)
                sel = sub >= q
                V[:, sel] = np.matmul(V[:, sel], E[(idx + q - 1) % G])
            vals = np.concatenate([g[:, None], V[:, :K]], axis=1)  # sub-points 0..K
            dots = np.concatenate([gd[:, None], V[:, K:]], axis=1)
            rows = np.zeros((G, nx + p + 3 * K, nx + self.m))
            for i in range(K):
                L = lengths[i]
                o = nx + p + 3 * i
                rows[:, o] = vals[:, i + 1]
                rows[:, o + 1] = vals[:, i] + 0.5 * L * dots[:, i]
                rows[:, o + 2] = vals[:, i + 1] - 0.5 * L * dots[:, i + 1]
            rows[:, :nx] = Pend[:, :nx]
            Ye = np.array([np.tensordot(self._w(t), self.modes[k].Y, axes=1) for t in te])
            rows[:, nx : nx + p] = np.matmul(Ye, Pend)
            full.append(np.ascontiguousarray(rows[pad]))
            cells.append(np.ascontiguousarray(E[pad]))
            rems.append(np.ascontiguousarray(R[pad]))
            guards.append((np.ascontiguousarray(g[pad]), np.ascontiguousarray(gd[pad])))
        return _Plan(h, c, r, lengths, tuple(full), p, tuple(cells), tuple(rems), tuple(guards))

    # ------------------------------------------------------------------ stepping
    def _split(self, t: float) -> tuple[int, list[float]]:
        f = (t % self.Tp) / self.tau
        j = min(int(f), self.G - 1)
        f -= j
        a, b, c = f + 1.0, f - 1.0, f - 2.0
        return j, [-f * b * c / 6, a * b * c / 2, -a * f * c / 2, a * f * b / 6]

    @staticmethod
    def _interp(arr: np.ndarray, j: int, w: list[float], z: np.ndarray) -> np.ndarray:
        """4-point interpolation of arr[k] @ z (arr padded: rows of grid j - 1 .. j + 2 at k = j .. j + 3)."""
        r = arr.shape[1]
        v = arr[j : j + 4].reshape(4 * r, -1) @ z
        return w[0] * v[:r] + w[1] * v[r : 2 * r] + w[2] * v[2 * r : 3 * r] + w[3] * v[3 * r :]

    def guard_value(self, k: int, x: np.ndarray, u: np.ndarray) -> float:
        """Mode k's guard at state x ([X; phase]) and input u."""
        return float(self.guard_at(k, x[-1]) @ np.concatenate([x[:-1], u]))

    def outputs(self, k: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Mode k's outputs at state x ([X; phase]) and input u."""
        Y = np.tensordot(self._w(x[-1]), self.modes[k].Y, axes=1)
        return Y @ np.concatenate([x[:-1], u])

    def instant(self, x: np.ndarray, u: np.ndarray, mode: int, armed: bool, events: list | None = None,
                time: float = 0.0) -> tuple[np.ndarray, int, bool]:
        """Switch at one instant if mode's guard is <= 0 with these inputs (as SwitchedPair.instant)."""
        g = self.guard_value(mode, x, u)
        if g <= 0.0 and (armed or g < -self.guard_tol):
            return self._switch(x, u, mode, events, time, "start")
        return x, mode, armed or g > self.guard_tol

    def _switch(self, x, u, mode, events, time, kind):
        tol = self.guard_tol
        nx = self.nx
        R = self.modes[mode].reset
        x = x.copy()
        if R is not None:
            x[:nx] = R @ np.concatenate([x[:nx], u])
        new = 1 - mode
        if events is not None:
            events.append(Event(time, mode, new, kind))
        g = self.guard_value(new, x, u)
        if g < -tol:
            R = self.modes[new].reset
            if R is not None:
                x[:nx] = R @ np.concatenate([x[:nx], u])
            if events is not None:
                events.append(Event(time, new, mode, "bounce"))
            return x, mode, self.guard_value(mode, x, u) > tol
        return x, new, g > tol

    def advance(self, x: np.ndarray, u: np.ndarray, mode: int, armed: bool, h: float) -> RollStep:
        """Advance x = [X; phase] over h [s] with u held, in ``mode`` (module docstring)."""
        pl = self.plan(h)
        nx = self.nx
        t0 = float(x[-1])
        z = np.concatenate([x[:nx], u])
        j, w = self._split(t0)
        out = self._interp(pl.full[mode], j, w, z)
        p = pl.p
        if armed and out[nx + p :].min() > 0.0:
            xe = np.empty(nx + 1)
            xe[:nx] = out[:nx]
            xe[nx] = (t0 + h) % self.Tp
            return RollStep(xe, mode, True, [], out[nx : nx + p])
        return self._advance_events(x, u, mode, armed, pl)

    def _advance_events(self, x, u, mode, armed, pl: _Plan) -> RollStep:
        nx, h = self.nx, pl.h
        t0 = float(x[-1])
        events: list[Event] = []
        x, mode, armed = self.instant(x, u, mode, armed, events, 0.0)
        z = np.concatenate([x[:nx], u])
        s = 0.0
        for i, L in enumerate(pl.lengths):
            ts = t0 + s
            maps = pl.cellmaps if i < pl.c else pl.remmaps
            j0, w0 = self._split(ts)
            j1, w1 = self._split(ts + L)
            zn = self._interp(maps[mode], j0, w0, z)
            gv, gr = pl.guards[mode]
            g0, d0 = float(w0 @ (gv[j0 : j0 + 4] @ z)), float(w0 @ (gr[j0 : j0 + 4] @ z))
            g1, d1 = float(w1 @ (gv[j1 : j1 + 4] @ zn)), float(w1 @ (gr[j1 : j1 + 4] @ zn))
            if armed and min(g0, g1, g0 + 0.5 * L * d0, g1 - 0.5 * L * d1) > 0:
                z = zn
            else:
                z, mode, armed = self._examine(z, u, mode, armed, ts, L, events, s)
            s += L
        xe = np.append(z[:nx], (t0 + h) % self.Tp)
        return RollStep(xe, mode, armed, events, self.outputs(mode, xe, u))

    def _examine(self, z, u, mode, armed, ts, L, events, s_step):
        """One sub-interval [ts, ts + L] on the frozen-coefficient model, events located and switched."""
        nx = self.nx
        n_piece = max(1, math.ceil(L * self.rho * (1 - 1e-12)))
        dl = L / n_piece
        Zf: dict[int, np.ndarray] = {}  # the modes' Magnus matrices over the sub-interval, when needed
        gf = [self.guard_at(k, ts + 0.5 * L) for k in (0, 1)]
        for p in range(n_piece):
            s0 = 0.0
            while True:
                if mode not in Zf:
                    Zf[mode] = self.magnus_matrix(mode, ts, L)
                vs = self._taylor_vectors(Zf[mode], z)
                c = [float(gf[mode] @ v) for v in vs]
                sev, armed = first_event(c, dl - s0, armed, self.guard_tol)
                if sev is None:
                    z = self._taylor_eval(vs, dl - s0)
                    break
                x_ev = self._taylor_eval(vs, sev)
                s0 += sev
                xx, mode, armed = self._switch(np.append(x_ev[:nx], ts + p * dl + s0), u, mode, events,
                                               s_step + p * dl + s0, "crossing")
                if len(events) > self.max_events:
                    raise SwitchError(f"more than {self.max_events} contact events in one step (at "
                                      f"{s_step + p * dl + s0:.6g} s into the step): chattering")
                z = np.concatenate([xx[:nx], u])
                if s0 >= dl:
                    break
        return z, mode, armed

    @staticmethod
    def _taylor_vectors(Z: np.ndarray, z: np.ndarray) -> list[np.ndarray]:
        vs = [z]
        v = z
        for q in range(1, TAYLOR_ORDER + 1):
            v = Z @ v / q
            vs.append(v)
        return vs

    @staticmethod
    def _taylor_eval(vs: list[np.ndarray], s: float) -> np.ndarray:
        acc = vs[-1]
        for v in reversed(vs[:-1]):
            acc = acc * s + v
        return acc


def lpv_modes(wheel, f_static: float, output_names: tuple[str, ...], tread_damping: float = 0.0, *,
              unilateral: bool = True) -> tuple[tuple[LpvMode, LpvMode], int, bool]:
    """The contact and flight (or, without a flight model, sign-flipped contact) modes of a
    :class:`mew.rolling.RollingWheel` for the FMU's inputs (module docstring): (modes, n_X, bilateral).

    ``f_static`` [N]: static suspension force (F_hub = f_static - F_susp); ``output_names``: the order of
    the outputs (in flight ``contact_force`` is 0); ``tread_damping`` [N s/m]: the wheel's c_t;
    ``unilateral``: use the flight model (if the wheel has one, i.e. a tread spring) or stay bilateral."""
    n = wheel.n_states
    nx, m = n + 3, 5
    i_d, iz, izv = n, n + 1, n + 2
    M = wheel.psi_nodes.size
    load = float(wheel.load_n)
    Tc = np.zeros((4, m))
    Tc[0, 0], Tc[0, 4] = -1.0, float(f_static)
    Tc[1, 1] = Tc[2, 2] = Tc[3, 3] = 1.0
    Sc = np.zeros((4, nx))
    Sc[1, iz] = Sc[2, izv] = 1.0  # the road seen: z_road + zeta, z_road_dot + zeta_v

    def homog(w, T, S, k):
        Zs = np.zeros((M, nx + m, nx + m))
        for i in range(M):
            Zs[i, :n, :n] = w.A[i]
            Zs[i, :n, :nx] += w.B[i] @ S
            Zs[i, :n, nx:] = w.B[i] @ T
            Zs[i, :n, nx + 4] += w.b[i]
        Zs[:, iz, izv] = 1.0
        Zs[:, iz, nx + 2] = 1.0
        Zs[:, izv, nx + 3] = 1.0
        return Zs

    def rows(w, T, S, names):
        idx = [list(w.output_names).index(nm) for nm in names]
        Y = np.zeros((M, len(idx), nx + m))
        for i in range(M):
            C, D = w.C[i][idx], w.D[i][idx]
            Y[i, :, :n] = C
            Y[i, :, :nx] += D @ S
            Y[i, :, nx:] = D @ T
            Y[i, :, nx + 4] += w.d[i][idx]
        return Y

    jf = list(output_names).index("contact_force")
    Zc = homog(wheel, Tc, Sc, 0)
    Yc = rows(wheel, Tc, Sc, output_names)
    Yc[:, jf, nx + 4] += load
    gc = Yc[:, jf].copy()
    fw = wheel.flight
    if fw is None or not unilateral:
        return (LpvMode("contact", Zc, gc, Yc), LpvMode("contact (force < 0)", Zc, -gc, Yc)), nx, True
    k_t = load / wheel.static_compression
    c_t = float(tread_damping)
    Tf = np.vstack([Tc, np.eye(m)[4] * load])  # F_lost = load_n in flight
    Sf = np.vstack([Sc, np.zeros((1, nx))])
    Zf = homog(fw, Tf, Sf, 1)
    fnames = tuple("penetration" if nm == "contact_force" else nm for nm in output_names)
    Yf = rows(fw, Tf, Sf, fnames)
    comp = Yf[:, jf].copy()
    comp[:, nx + 4] += wheel.static_compression  # total tread compression c [m]
    Yf[:, jf] = 0.0
    if not np.allclose(comp, comp[0], rtol=0, atol=1e-12 * np.abs(comp).max()):
        raise ValueError("the tread compression row varies with the hinge angle: the exit resets need it constant")
    if c_t > 0:
        # released tread: d' = -(k_t/c_t) d + c' - (F - k_t c) / c_t (fmu_src.wheel_pair), at every node
        for i in range(M):
            rate = comp[i, :nx] @ Zc[i, :nx]
            e = rate - (gc[i] - k_t * comp[i]) / c_t
            Zf[i, i_d] = e
            Zf[i, i_d, i_d] += -k_t / c_t
    gf = -k_t * comp
    gf[:, i_d] += k_t
    R_c = np.hstack([np.eye(nx), np.zeros((nx, m))])
    R_c[i_d] = comp[0] if c_t > 0 else 0.0
    R_f = np.hstack([np.eye(nx), np.zeros((nx, m))])
    R_f[i_d] = 0.0
    return (LpvMode("contact", Zc, gc, Yc, R_c), LpvMode("flight", Zf, gf, Yf, R_f)), nx, False
