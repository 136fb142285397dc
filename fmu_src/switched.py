"""Exact stepping of linear and switched linear models over a communication step (pure math, no FMI).

This module is the single definition of how the wheel FMU advances its state; the native C FMU
(branch ``native``) reproduces it. Everything is in SI units, time in seconds.

Inputs are held constant over a step (zero-order hold, the project's decision): over
``[t, t + h]`` the input vector is the value set before ``do_step(t, h)``. For the wheel that is
``F_susp``, ``z_road``, ``z_road_dot`` and ``z_road_ddot``, each held on its own (they are not made
consistent with each other inside the step). With the inputs held the solution of a linear model is
exact: ``x(t + s) = Phi(s) x(t) + Gamma(s) u`` with ``expm([[A, B], [0, 0]] s) = [[Phi, Gamma], [0, I]]``
(:func:`zoh_discretise`).

Switched pair (:class:`SwitchedPair`): two linear models (modes 0 and 1) on the same state ``x`` (n)
and input ``u`` (m; an affine model carries a constant 1 as its last input). Mode k is

    x' = A_k x + B_k u,   guard g_k = G_k . [x; u]   (one row, in newtons for the wheel),

and it holds while ``g_k > 0``. When ``g_k`` reaches 0 from above on the exact solution, the state
is mapped by mode k's exit reset ``x <- R_k [x; u]`` (identity if none) and the step is finished on
the other mode. For the wheel: mode 0 = contact, ``g_0`` = total contact force (take-off when it
reaches 0); mode 1 = flight, ``g_1 = k_t (d - c)`` with ``c`` the tread compression and ``d`` the
compression of the released tread, relaxing with ``d' = -(k_t / c_t) d`` (touch-down when the ring
reaches the tread's free end; with no tread damper ``d = 0``, so touch-down is ``c -> 0``).

Algorithm of :meth:`SwitchedPair.advance` (state x, mode k, flag ``armed``, held input u, step h):

1. Sub-grid: ``K = ceil(h / substep_max)`` equal sub-steps of ``delta = h / K``;
   ``substep_max = 1 / rho`` with ``rho`` the largest eigenvalue modulus of both ``A_k`` (so
   ``rho delta <= 1`` and the degree-``TAYLOR_ORDER`` Taylor series below is exact to rounding).
   ``Phi(h)`` is one ``expm`` over h; ``Phi(i delta)``, i < K, are powers of ``Phi(delta)``.
2. At the step start, with the inputs just set: if ``g_k <= 0`` and (``armed`` or ``g_k < -tol``),
   switch at once (an event at the step start, e.g. a road step that the tread feels through its
   feedthrough). ``tol = guard_tol`` (newtons for the wheel).
3. Screening (no event in the step, the usual case: one matrix-vector product for the whole step):
   the guard at the step start and, for every sub-interval j = 1..K, the values ``g(j delta)``, ``g((j-1) delta) + delta/2 g'((j-1)
   delta)`` and ``g(j delta) - delta/2 g'(j delta)`` on the exact solution (rows precomputed from
   Phi and A). If the mode is armed and all are > 0 the step has no event: ``x <- Phi(h) [x; u]``.
   (The half-step extrapolations are below the minimum of any parabola between two samples, so a
   grazing dip between sub-points is examined rather than stepped over.)
4. Otherwise the state goes to the start of the first flagged sub-interval with ``Phi(i delta)``
   and that sub-interval is examined on the guard's Taylor polynomial ``p(s) = sum_{q <= P} s^q / q!
   G A_aug^q [x; u]`` (``A_aug = [[A, B], [0, 0]]``, P = ``TAYLOR_ORDER``): it is sampled at 8 equal
   points; the first sample interval where p turns <= 0, or where ``p'`` turns from < 0 to > 0 with
   ``p`` <= 0 at the minimum (a dip inside), holds the event, located by bracketed Newton to
   ``1e-15 delta``; the event time is the bracket end where ``p <= 0``. A touch (minimum exactly
   >= 0) is no event: grazing does not switch.
5. At an event the state is the Taylor series of the state at the event time, the exit reset of the
   mode left is applied and the other mode is entered **disarmed**: a mode's guard can fire only
   after it has been > ``tol`` since the mode was entered (so an event exactly at a step start or
   at the instant of a switch, where the new guard starts at 0, cannot chatter). If the new mode's
   guard is < -tol right after the switch (both models reject the state), the pair switches straight
   back (a bounce, with the new mode's exit reset). The rest of the sub-interval is examined on the
   new mode the same way (several events in one step), then screening resumes from the next
   sub-point. More than ``max_events`` events in one step is an error (:class:`SwitchError`).

The result depends on the step size only through the sampling of the inputs: with the same held
input, one step of h and ten of h/10 agree to rounding (tests/test_switched.py). The step matrices
are computed with one BLAS thread (threadpoolctl), so they are the same to the bit whatever thread
count the host runs; the per-step products then agree too (checked with OPENBLAS_NUM_THREADS 1, 2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from scipy.linalg import expm
from threadpoolctl import threadpool_limits

#: Degree of the Taylor polynomials used inside a sub-interval (rho delta <= 1: 1/21! ~ 2e-20).
TAYLOR_ORDER = 20
#: Samples of the guard polynomial per examined sub-interval.
POLY_SAMPLES = 8


def _as_matrix(name: str, value: Any, shape: tuple[int, int]) -> np.ndarray:
    arr = np.array(value, dtype=float, order="C", copy=True)
    if arr.ndim == 1 and shape[1] == 0:
        arr = arr.reshape(shape)
    if arr.shape != shape:
        raise ValueError(f"state space: {name} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"state space: {name} has non-finite entries")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class LinearStateSpace:
    """Continuous linear model ``x' = A x + B u``, ``y = C x + D u + y0`` (SI units throughout).

    Attributes:
        A: (n, n) system matrix, 1/s.
        B: (n, m) input matrix.
        C: (p, n) output matrix.
        D: (p, m) feedthrough matrix.
        input_names: the m input names, each a table input (order of ``u``).
        output_names: the p output names, each a table output (order of ``y``).
        y0: (p,) constant output offset in the outputs' units (default zeros).
        x0: (n,) initial state (default zeros).
        state_names: optional names of the n states (for documentation and errors).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    y0: np.ndarray | None = None
    x0: np.ndarray | None = None
    state_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        a = np.asarray(self.A, dtype=float)
        if a.ndim != 2 or a.shape[0] != a.shape[1]:
            raise ValueError(f"state space: A must be square, got shape {a.shape}")
        n, m, p = a.shape[0], len(self.input_names), len(self.output_names)
        object.__setattr__(self, "input_names", tuple(self.input_names))
        object.__setattr__(self, "output_names", tuple(self.output_names))
        object.__setattr__(self, "A", _as_matrix("A", self.A, (n, n)))
        object.__setattr__(self, "B", _as_matrix("B", self.B, (n, m)))
        object.__setattr__(self, "C", _as_matrix("C", self.C, (p, n)))
        object.__setattr__(self, "D", _as_matrix("D", self.D, (p, m)))
        y0 = np.zeros(p) if self.y0 is None else self.y0
        x0 = np.zeros(n) if self.x0 is None else self.x0
        object.__setattr__(self, "y0", _as_matrix("y0", np.reshape(y0, (p, 1)), (p, 1)).ravel())
        object.__setattr__(self, "x0", _as_matrix("x0", np.reshape(x0, (n, 1)), (n, 1)).ravel())
        if self.state_names and len(self.state_names) != n:
            raise ValueError(f"state space: {len(self.state_names)} state names for {n} states")
        for kind, names in (("input", self.input_names), ("output", self.output_names)):
            if len(set(names)) != len(names):
                raise ValueError(f"state space: repeated {kind} names {names}")

    @property
    def n_states(self) -> int:
        """Number of states n."""
        return self.A.shape[0]


def zoh_discretise(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over ``h`` seconds: ``(Ad, Bd)``.

    ``expm([[A, B], [0, 0]] * h) = [[Ad, Bd], [0, I]]``, so ``x(t+h) = Ad x(t) + Bd u`` exactly for an
    input held constant over the step.
    """
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A * h
    aug[:n, n:] = B * h
    e = expm(aug)
    return e[:n, :n].copy(), e[:n, n:].copy()


class SwitchError(RuntimeError):
    """A step of a switched pair cannot be completed (too many events: Zeno-like chattering)."""


@dataclass(frozen=True)
class Mode:
    """One model of a switched pair (module docstring): ``x' = A x + B u``, held while ``guard . [x; u] > 0``.

    Attributes:
        name: e.g. ``"contact"``.
        A: (n, n), 1/s. B: (n, m).
        guard: (n + m,) row of the switching output (the wheel: newtons).
        exit_reset: (n, n + m) map ``x <- R [x; u]`` applied when this mode is left, or None (identity).
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    guard: np.ndarray
    exit_reset: np.ndarray | None = None

    def __post_init__(self) -> None:
        a = np.asarray(self.A, dtype=float)
        if a.ndim != 2 or a.shape[0] != a.shape[1]:
            raise ValueError(f"mode {self.name}: A must be square, got shape {a.shape}")
        n = a.shape[0]
        b = np.asarray(self.B, dtype=float)
        if b.ndim != 2 or b.shape[0] != n:
            raise ValueError(f"mode {self.name}: B must have {n} rows, got shape {b.shape}")
        m = b.shape[1]
        object.__setattr__(self, "A", _as_matrix(f"{self.name}.A", a, (n, n)))
        object.__setattr__(self, "B", _as_matrix(f"{self.name}.B", b, (n, m)))
        object.__setattr__(self, "guard", _as_matrix(f"{self.name}.guard", np.reshape(self.guard, (1, n + m)),
                                                     (1, n + m)).ravel())
        if self.exit_reset is not None:
            object.__setattr__(self, "exit_reset", _as_matrix(f"{self.name}.exit_reset", self.exit_reset, (n, n + m)))


@dataclass(frozen=True)
class Event:
    """A switch inside a step: ``time`` [s] from the step start, modes left and entered, and ``kind``
    (``"start"``: at the step start with the inputs just set; ``"crossing"``: the guard reached 0
    inside the step; ``"bounce"``: straight back because the new mode's guard was < -tol)."""

    time: float
    left: int
    entered: int
    kind: str


class StepResult(NamedTuple):
    """End of a step: state ``x`` (n,), ``mode`` (0/1), ``armed`` flag, the step's ``events`` and the
    outputs ``y = Y_mode [x; u]`` of the end mode at the end state with the held input (empty without
    output rows)."""

    x: np.ndarray
    mode: int
    armed: bool
    events: list[Event]
    y: np.ndarray


@dataclass
class _ModePlan:
    full: np.ndarray  # (n + 1 + 3K, n + m): [Phi(h); guard; screening rows] at the step start
    phi: np.ndarray  # (K + 1, n, n + m): [Phi(i delta), Gamma(i delta)], i = 0..K
    screen: np.ndarray  # (3K, n + m): screening rows relative to a sub-point (module docstring)
    taylor: np.ndarray  # (P, n, n + m): A_aug^q / q! restricted to x rows, q = 1..P
    gpoly: np.ndarray  # (P + 1, n + m): guard . A_aug^q / q!, q = 0..P
    y: np.ndarray  # (p, n + m): outputs on [x; u]


@dataclass
class _Plan:
    K: int
    delta: float
    modes: tuple[_ModePlan, _ModePlan]


def _poly(c: Sequence[float], s: float) -> float:
    v = 0.0
    for a in reversed(c):
        v = v * s + a
    return v


def _dpoly(c: Sequence[float], s: float) -> float:
    v = 0.0
    for q in range(len(c) - 1, 0, -1):
        v = v * s + q * c[q]
    return v


def _ddpoly(c: Sequence[float], s: float) -> float:
    v = 0.0
    for q in range(len(c) - 1, 1, -1):
        v = v * s + q * (q - 1) * c[q]
    return v


def _refine(c: Sequence[float], lo: float, hi: float, f_lo: float, tol_s: float, deriv: bool = False) -> float:
    """Zero of p (or of p' if ``deriv``) in [lo, hi], where f(lo) = ``f_lo`` and f(hi) differ in sign.

    Bracketed Newton: a Newton step that leaves the bracket is replaced by bisection, and a step
    shorter than ``tol_s / 2`` is lengthened by ``tol_s / 2`` so that the bracket closes. Returns the
    bracket end opposite to ``lo`` once the bracket is <= ``tol_s`` (for a guard: where p <= 0)."""
    f, df = (_dpoly, _ddpoly) if deriv else (_poly, _dpoly)
    pos_lo = f_lo > 0
    s = 0.5 * (lo + hi)
    for _ in range(200):
        v = f(c, s)
        if v == 0.0:
            return s
        if (v > 0) == pos_lo:
            lo = s
        else:
            hi = s
        if hi - lo <= tol_s:
            break
        d = df(c, s)
        step = v / d if d != 0.0 else math.inf
        s_new = s - step
        if not lo < s_new < hi:
            s_new = 0.5 * (lo + hi)
        elif abs(step) < 0.5 * tol_s:
            s_new = min(max(s_new - math.copysign(0.5 * tol_s, step), lo + 0.125 * (hi - lo)),
                        hi - 0.125 * (hi - lo))
        s = s_new
    return hi


def first_event(c: Sequence[float], length: float, armed: bool, tol: float,
                samples: int = POLY_SAMPLES) -> tuple[float | None, bool]:
    """First time ``s`` in (0, ``length``] at which the guard polynomial ``p(s) = sum c[q] s^q`` reaches 0
    from above while armed (module docstring, step 4), and whether the guard is armed at the end.

    Returns ``(s, True)`` at an event (``p(s) <= 0``, to 1e-15 ``length``), else ``(None, armed)``.
    ``tol`` [guard units]: the guard arms once it exceeds ``tol``.
    """
    tol_s = 1e-15 * length
    ss = [length * i / samples for i in range(samples + 1)]
    vals = [_poly(c, s) for s in ss]
    if armed and vals[0] <= 0.0:
        return 0.0, True
    for i in range(samples):
        a, b, pa, pb = ss[i], ss[i + 1], vals[i], vals[i + 1]
        if not armed:
            if pa > tol:
                armed = True
            elif pb > tol:  # arms inside this sample interval; a crossing back before b is ignored
                armed = True
                continue
            else:
                continue
        if pb <= 0.0:
            return _refine(c, a, b, pa, tol_s), True
        da, db = _dpoly(c, a), _dpoly(c, b)
        if da < 0.0 < db:  # a minimum inside: does the guard dip to <= 0 there?
            sm = _refine(c, a, b, da, tol_s, deriv=True)
            if _poly(c, sm) <= 0.0:
                return _refine(c, a, sm, pa, tol_s), True
    return None, armed


class SwitchedPair:
    """Two linear modes on one state, switched exactly on their guards (module docstring).

    Args:
        modes: (mode 0, mode 1), same n and m.
        guard_tol: arming tolerance ``tol`` in guard units (the wheel: 1e-9 of the static load, N).
        outputs: optional (p, n + m) output rows per mode, ``y = Y_k [x; u]``, returned at the end of a step.
        substep_max: longest sub-step [s]; default ``1 / rho`` (largest eigenvalue modulus of both A).
        max_events: events allowed in one step before :class:`SwitchError`.
    """

    def __init__(self, modes: tuple[Mode, Mode], *, guard_tol: float,
                 outputs: tuple[np.ndarray, np.ndarray] | None = None, substep_max: float | None = None,
                 max_events: int = 64) -> None:
        if len(modes) != 2:
            raise ValueError("a switched pair has exactly two modes")
        (n0, m0), (n1, m1) = modes[0].B.shape, modes[1].B.shape
        if (n0, m0) != (n1, m1):
            raise ValueError(f"modes {modes[0].name} and {modes[1].name} differ in shape: {(n0, m0)} vs {(n1, m1)}")
        if not (math.isfinite(guard_tol) and guard_tol >= 0):
            raise ValueError(f"guard_tol must be finite and >= 0, got {guard_tol!r}")
        self.modes = tuple(modes)
        self.n, self.m = n0, m0
        if outputs is None:
            self.outputs: tuple[np.ndarray, np.ndarray] = (np.zeros((0, n0 + m0)), np.zeros((0, n0 + m0)))
        else:
            self.outputs = tuple(np.ascontiguousarray(np.asarray(Y, dtype=float)) for Y in outputs)
            if len(self.outputs) != 2 or any(Y.ndim != 2 or Y.shape[1] != n0 + m0 for Y in self.outputs):
                raise ValueError(f"outputs must be two (p, {n0 + m0}) arrays")
        self.p = self.outputs[0].shape[0]
        self.guard_tol = float(guard_tol)
        self.max_events = int(max_events)
        if substep_max is None:
            rho = max(float(np.max(np.abs(np.linalg.eigvals(md.A)))) if n0 else 0.0 for md in modes)
            substep_max = 1.0 / rho if rho > 0 else math.inf
        if not substep_max > 0:
            raise ValueError(f"substep_max must be > 0, got {substep_max!r}")
        self.substep_max = float(substep_max)
        self._plans: dict[float, _Plan] = {}
        self._last: tuple[float, _Plan] | None = None

    def definition(self) -> dict[str, Any]:
        """Everything that defines this pair's stepping, for a reimplementation (the native FMU):
        per mode ``A``, ``B``, ``guard``, ``exit_reset`` (None = identity) and ``outputs``; and
        ``guard_tol``, ``substep_max`` [s] (take it from here rather than recompute the eigenvalues:
        K must come out the same), ``taylor_order``, ``poly_samples``, ``max_events``."""
        return {
            "n": self.n, "m": self.m, "p": self.p, "guard_tol": self.guard_tol, "substep_max": self.substep_max,
            "taylor_order": TAYLOR_ORDER, "poly_samples": POLY_SAMPLES, "max_events": self.max_events,
            "modes": [{"name": md.name, "A": md.A, "B": md.B, "guard": md.guard, "exit_reset": md.exit_reset,
                       "outputs": self.outputs[k]} for k, md in enumerate(self.modes)],
        }

    # ------------------------------------------------------------------ precomputation
    def plan(self, h: float) -> _Plan:
        """The matrices for step ``h`` [s] (cached per step size to 12 digits)."""
        last = self._last
        if last is not None and last[0] == h:
            return last[1]
        key = float(f"{h:.12e}")
        pl = self._plans.get(key)
        if pl is None:
            if not (math.isfinite(key) and key > 0):
                raise ValueError(f"step size {h!r} s is not positive and finite")
            K = max(1, math.ceil(key / self.substep_max * (1.0 - 1e-12)))
            delta = key / K
            with threadpool_limits(1):  # the same matrices, to the bit, whatever the host's BLAS threads
                pl = _Plan(K, delta, tuple(self._mode_plan(k, K, delta) for k in (0, 1)))
            if len(self._plans) >= 16:
                self._plans.clear()
            self._plans[key] = pl
        self._last = (h, pl)
        return pl

    def _mode_plan(self, k: int, K: int, delta: float) -> _ModePlan:
        md = self.modes[k]
        n, m = self.n, self.m
        aug = np.zeros((n + m, n + m))
        aug[:n, :n] = md.A
        aug[:n, n:] = md.B
        phi = np.zeros((K + 1, n, n + m))
        phi[0, :, :n] = np.eye(n)
        e1 = expm(aug * delta)  # Phi(i delta) = Phi(delta)^i (rounding grows ~ i eps), Phi(h) by its own expm
        ei = np.eye(n + m)
        for i in range(1, K):
            ei = e1 @ ei
            phi[i] = ei[:n]
        phi[K] = expm(aug * (K * delta))[:n]
        hold = np.hstack([np.zeros((m, n)), np.eye(m)])
        g = md.guard
        # guard value and slope at i delta, as rows on [x; u] at the start
        val = np.array([g @ np.vstack([phi[i], hold]) for i in range(K + 1)])
        dot = np.array([g[:n] @ (aug[:n] @ np.vstack([phi[i], hold])) for i in range(K + 1)])
        screen = np.zeros((3 * K, n + m))
        for j in range(1, K + 1):
            screen[3 * (j - 1)] = val[j]
            screen[3 * (j - 1) + 1] = val[j - 1] + 0.5 * delta * dot[j - 1]
            screen[3 * (j - 1) + 2] = val[j] - 0.5 * delta * dot[j]
        Y = self.outputs[k]
        full = np.ascontiguousarray(np.vstack([phi[K], g[None, :], screen]))
        P = TAYLOR_ORDER
        taylor = np.zeros((P, n, n + m))
        gpoly = np.zeros((P + 1, n + m))
        gpoly[0] = g
        powq = np.eye(n + m)
        fact = 1.0
        for q in range(1, P + 1):
            powq = aug @ powq
            fact *= q
            taylor[q - 1] = powq[:n] / fact
            gpoly[q] = g @ powq / fact
        return _ModePlan(full, phi, np.ascontiguousarray(screen), taylor, gpoly, Y)

    # ------------------------------------------------------------------ stepping
    def guard_value(self, mode: int, x: np.ndarray, u: np.ndarray) -> float:
        """The guard of ``mode`` at state x and input u."""
        g = self.modes[mode].guard
        return float(g[: self.n] @ x + g[self.n :] @ u)

    def instant(self, x: np.ndarray, u: np.ndarray, mode: int, armed: bool,
                events: list[Event] | None = None, time: float = 0.0) -> tuple[np.ndarray, int, bool]:
        """Switch at one instant if the guard of ``mode`` is <= 0 with these inputs (steps 2 and 5)."""
        g = self.guard_value(mode, x, u)
        if g <= 0.0 and (armed or g < -self.guard_tol):
            return self._switch(x, u, mode, events, time, "start")
        return x, mode, armed or g > self.guard_tol

    def _switch(self, x: np.ndarray, u: np.ndarray, mode: int, events: list[Event] | None, time: float,
                kind: str) -> tuple[np.ndarray, int, bool]:
        tol = self.guard_tol
        R = self.modes[mode].exit_reset
        x = x.copy() if R is None else R @ np.concatenate([x, u])
        new = 1 - mode
        if events is not None:
            events.append(Event(time, mode, new, kind))
        g = self.guard_value(new, x, u)
        if g < -tol:  # both models reject the state: straight back
            R = self.modes[new].exit_reset
            x = x if R is None else R @ np.concatenate([x, u])
            if events is not None:
                events.append(Event(time, new, mode, "bounce"))
            return x, mode, self.guard_value(mode, x, u) > tol
        return x, new, g > tol

    def advance(self, x: np.ndarray, u: np.ndarray, mode: int, armed: bool, h: float) -> StepResult:
        """Advance ``x`` (n,) in ``mode`` over ``h`` [s] with ``u`` (m,) held (module docstring).

        Raises :class:`SwitchError` after ``max_events`` events in the step, ValueError on a bad h.
        """
        pl = self.plan(h)
        n = self.n
        z = np.concatenate([x, u])
        mp = pl.modes[mode]
        out = mp.full @ z
        if armed and out[n:].min() > 0.0:  # no event in the step (the usual case)
            x_end = out[:n]
            z[:n] = x_end
            return StepResult(x_end, mode, True, [], mp.y @ z)
        return self._advance_events(z, mode, armed, pl, h)

    @property
    def one_model(self) -> bool:
        """Whether both modes are the same model (A, B, outputs, no resets) with opposite guards: then an
        event changes no state, only the mode (the pinned/bilateral wheel's ``contact_lost`` tracking)."""
        m0, m1 = self.modes
        return (m0.exit_reset is None and m1.exit_reset is None and np.array_equal(m0.A, m1.A)
                and np.array_equal(m0.B, m1.B) and np.array_equal(m0.guard, -m1.guard)
                and np.array_equal(self.outputs[0], self.outputs[1]))

    def advance_sign(self, x: np.ndarray, u: np.ndarray, mode: int, h: float) -> StepResult:
        """Advance as :meth:`advance` without locating events, for a :attr:`one_model` pair only: the state
        over ``h`` [s] on the one model, the mode from the sign of the guard at the end of the step (the
        located instants would change no state; ``events`` is empty). Raises ValueError otherwise."""
        if not self.one_model:
            raise ValueError("advance_sign needs a pair of one model with opposite guards (one_model)")
        pl = self.plan(h)
        n = self.n
        z = np.concatenate([x, u])
        mp = pl.modes[mode]
        x_end = mp.phi[pl.K] @ z
        z[:n] = x_end
        g = self.guard_value(mode, x_end, u)
        if g <= 0.0:  # the guard changed sign over the step: the other mode, on the same state
            mode, g = 1 - mode, -g
        return StepResult(x_end, mode, g > self.guard_tol, [], pl.modes[mode].y @ z)

    def _advance_events(self, z: np.ndarray, mode: int, armed: bool, pl: _Plan, h: float) -> StepResult:
        n, K, delta = self.n, pl.K, pl.delta
        u = z[n:].copy()
        events: list[Event] = []
        x, mode, armed = self.instant(z[:n].copy(), u, mode, armed, events, 0.0)
        z[:n] = x
        i = 0  # the state is at sub-point i
        while True:
            mp = pl.modes[mode]
            j = i  # the sub-interval to examine starts at sub-point j
            if armed:
                flagged = (mp.screen[: 3 * (K - i)] @ z).reshape(-1, 3).min(axis=1) <= 0.0
                if not flagged.any():
                    x = mp.phi[K - i] @ z
                    z[:n] = x
                    return StepResult(x, mode, armed, events, mp.y @ z)
                j = i + int(np.argmax(flagged))
                if j > i:
                    z[:n] = mp.phi[j - i] @ z
            # examine [j delta, (j + 1) delta] from its start, on as many modes as it takes
            s0 = 0.0
            while True:
                mp = pl.modes[mode]
                c = (mp.gpoly @ z).tolist()
                s, armed = first_event(c, delta - s0, armed, self.guard_tol)
                if s is None:
                    z[:n] = mp.phi[1] @ z if s0 == 0.0 else self._taylor_state(mp, z, delta - s0)
                    break
                x_ev = self._taylor_state(mp, z, s)
                s0 += s
                x, mode, armed = self._switch(x_ev, u, mode, events, j * delta + s0, "crossing")
                if len(events) > self.max_events:
                    raise SwitchError(f"more than {self.max_events} contact events in one step of {h:g} s "
                                      f"(at {j * delta + s0:.6g} s into the step): chattering")
                z[:n] = x
                if s0 >= delta:
                    break
            i = j + 1
            if i >= K:
                x = z[:n].copy()
                return StepResult(x, mode, armed, events, pl.modes[mode].y @ z)

    @staticmethod
    def _taylor_state(mp: _ModePlan, z: np.ndarray, s: float) -> np.ndarray:
        """x(s) from [x; u] by the Taylor series (Horner in s)."""
        acc = mp.taylor[-1] @ z
        for q in range(mp.taylor.shape[0] - 2, -1, -1):
            acc = acc * s + mp.taylor[q] @ z
        n = mp.taylor.shape[1]
        return z[:n] + acc * s
