"""Modes and hammer responses of the FE wheel (:mod:`mew.fe.ring`).

Modes: the complex eigenvalues of the first-order form of M z'' + (C + G) z' + (K + i Kh) z = 0 (dense
LAPACK), reported once with Im s > 0 (the structural loss's mirror root is dropped, as in
:mod:`mew.modes`): f = Im s / 2 pi [Hz], zeta = -Re s / |s|; labelled by the dominant harmonic of the
radial shape on a fine grid (an FFT of w(theta): the FE knows no harmonics, the label is only read off).

Hammer responses by MODAL SUPERPOSITION in the FE's own modes (not the FFT route of
:mod:`mew.diagnose.synth`): the undamped modes up to ``f_modes`` (mass-normalised Phi, Lambda)
reduce the system to eta'' + D eta' + Lambda eta = Phi^T f with D = Phi^T (C + G) Phi + the structural
loss as an equivalent viscous damping, D_jk += (Phi^T Kh Phi)_jk / sqrt(w_j w_k) (exact on each mode's
resonance: 2 zeta w = eta w). The first-order modal system is diagonalised (complex modes y' = lam y +
b f) and each complex mode's response to a half-sine pulse is integrated in closed form:

    during 0 <= t <= tau:  y = b A [a e^(lam t) - lam sin(a t) - a cos(a t)] / (lam^2 + a^2),  a = pi / tau
    after:                 y = e^(lam (t - tau)) b A a (e^(lam tau) + 1) / (lam^2 + a^2).

Tension-only hinges (:func:`tension_only_response`) are nonlinear: the same modal system plus the
correction force of every clasp point whose tension T = T0 + kappa_r w_rel has gone negative, integrated
by scipy's DOP853 (explicit Runge-Kutta 8(5,3), rtol 1e-8). What a slack point loses: a hinge is a
pin-jointed link from hub to ring, a two-force member that carries only its own axial force T. With the
ring end moved by (w outward, v tangential) relative to the hub, its length is
L' = sqrt((L + w)^2 + v^2) = L + w + v^2 / 2L + ..., so T = T0 + kappa_r w (kappa_r its axial
stiffness) and the force on the ring is -T along the link: radial -(T0 + kappa_r w), tangential
-T v / L. Taut, it adds the radial stiffness kappa_r and a tangential stiffness that exists only
through its force (T0 / L for the bare link; the model's identified share of k_v, whatever its sign,
is what the hinge's force carries tangentially); slack (T <= 0: the link folds at its pin) it carries
nothing in either direction. So a slack point's correction is min(T, 0) along its w_rel row AND
+s_p v_rel along its v_rel row (s_p its taut tangential share, ``FeSystem.hinge_kv``: the smeared k_v
over its clasp, R k_v delta w_p, when k_v < 0 stays smeared). The tangential share is held at its
taut value while taut (not scaled with T: the all-taut wheel stays the identified linear one) and
gated off while slack: with the smeared k_v < 0 kept under slack hinges the wheel had no static
equilibrium with one hinge slack (the issue's 150 N case ran away; docs/DECISIONS.md 55). The linear
viscous and loss damping stay on in slack hinges (stated simplification).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from mew.errors import MewInputError, MewPhysicsError
from mew.fe.ring import FeSystem


@dataclass
class FeMode:
    """s [rad/s], f_hz [Hz], zeta [-], dominant harmonic n of the radial shape, z-shape (complex)."""

    s: complex
    f_hz: float
    zeta: float
    n: int
    shape: np.ndarray

    @property
    def f_undamped_hz(self) -> float:
        return abs(self.s) / (2 * np.pi)


def dominant_harmonic(fe: FeSystem, z: np.ndarray, npts: int = 256) -> int:
    """Harmonic n with the largest share of |FFT(w(theta))|^2 for the z-shape (absolute w)."""
    key = ("_wgrid", npts)
    Wr = fe.cache.get(key)
    if Wr is None:
        Wr = fe.cache[key] = np.array([fe.rows(t, "radial") for t in 360.0 * np.arange(npts) / npts])
    F = np.abs(np.fft.fft(Wr @ z)) ** 2
    P = F[: npts // 2] + np.r_[0.0, F[::-1][: npts // 2 - 1]]  # harmonics n and -n together
    return int(np.argmax(P))


def fe_modes(fe: FeSystem, f_max: float | None = None, *, label: bool = True) -> list[FeMode]:
    """Modes of the FE wheel sorted by frequency (rigid modes below 1e-3 Hz dropped)."""
    n = fe.size
    K = fe.K + 1j * fe.Kh if np.any(fe.Kh) else fe.K
    Minv = np.linalg.inv(fe.M)
    A = np.zeros((2 * n, 2 * n), dtype=complex if np.iscomplexobj(K) else float)
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    A[n:, n:] = -Minv @ (fe.C + fe.G)
    s, V = sla.eig(A)
    out = []
    scale = float(np.max(np.abs(s)))
    for sj, vj in zip(s, V.T):
        if abs(sj) < 2 * np.pi * 1e-3 or sj.imag <= 0:
            continue
        if sj.real > 1e-9 * scale:
            raise MewPhysicsError(f"unstable FE mode s = {sj:.4g} rad/s")
        f = sj.imag / (2 * np.pi)
        if f_max is not None and f > f_max:
            continue
        z = vj[:n]
        out.append(FeMode(complex(sj), float(f), float(-sj.real / abs(sj)),
                          dominant_harmonic(fe, z) if label else -1, z))
    out.sort(key=lambda m: m.f_hz)
    return out


@dataclass
class ModalModel:
    """The FE wheel reduced to its undamped modes up to f_modes and diagonalised (module docstring)."""

    fe: FeSystem
    Phi: np.ndarray          # (n, m) mass-normalised real modes
    omega: np.ndarray        # (m,) undamped [rad/s]
    D: np.ndarray            # (m, m) modal damping incl. the loss's equivalent viscous part
    lam: np.ndarray          # (2m,) complex-mode eigenvalues
    X: np.ndarray            # (2m, 2m) right eigenvectors of the first-order modal system
    Xinv: np.ndarray


def modal_model(fe: FeSystem, f_modes: float) -> ModalModel:
    """Reduce to the undamped modes below ``f_modes`` [Hz] (module docstring)."""
    lam2, Phi = sla.eigh(fe.K, fe.M)
    if lam2.min() < -1e-6 * lam2.max():
        raise MewPhysicsError("the FE wheel is unstable (negative stiffness eigenvalue)")
    keep = np.sqrt(np.maximum(lam2, 0)) / (2 * np.pi) <= f_modes
    keep &= lam2 > (2 * np.pi * 1e-3) ** 2
    Phi, lam2 = Phi[:, keep], lam2[keep]
    w = np.sqrt(lam2)
    D = Phi.T @ (fe.C + fe.G) @ Phi + (Phi.T @ fe.Kh @ Phi) / np.sqrt(np.outer(w, w))
    m = w.size
    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m)
    A[m:, :m] = -np.diag(lam2)
    A[m:, m:] = -D
    lam, X = sla.eig(A)
    return ModalModel(fe, Phi, w, D, lam, X, np.linalg.inv(X))


#: columns per chunk of the evaluated record (even: OpenBLAS's zgemm takes an odd chunk's last column
#: by another kernel, so only even chunks reproduce the whole-record product bit for bit)
CHUNK = 2048


def _exp_factors(lam: np.ndarray, s: np.ndarray, block: int = 64
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(hi, lo, e0) with exp(lam s_k) = hi[:, k // block] lo[:, k % block] e0 on a uniform grid
    s_k = s_0 + k ds (as :func:`mew.fe.reference._exp_grid` forms it), or None where it takes the direct
    exponential (short or uneven grids)."""
    n = s.size
    if n < 4 * block:
        return None
    ds = (s[-1] - s[0]) / (n - 1)
    k = np.arange(n)
    if not np.allclose(s, s[0] + k * ds, rtol=0.0, atol=1e-9 * abs(ds)):
        return None
    hi = np.exp(np.outer(lam, ds * block * np.arange((n + block - 1) // block)))
    lo = np.exp(np.outer(lam, ds * np.arange(block)))
    return hi, lo, np.exp(lam * s[0])[:, None]


def half_sine_response(mm: ModalModel, t: np.ndarray, amplitude: float, tau: float, t0: float,
                       force_row: np.ndarray, out_rows: np.ndarray, quantity: str = "acceleration") -> np.ndarray:
    """Exact response (n_out, len(t)) of the modal model to a half-sine force A sin(pi (t - t0) / tau)
    [N] on 0 <= t - t0 <= tau along ``force_row`` (z-row: generalised force = F row), outputs
    ``out_rows`` @ z (displacement [m], velocity [m/s] or acceleration [m/s^2]).

    Per complex mode (lam, input b): during the pulse (a e^(lam s) - lam sin(a s) - a cos(a s)) /
    (lam^2 + a^2), after it e^(lam (s - tau)) a (e^(lam tau) + 1) / (lam^2 + a^2), s = t - t0,
    a = pi / tau; on a uniform grid the free response's e^(lam s_k) is the exact discrete-time
    propagation z^k (z = e^(lam ds)) formed as e^(lam s_0) e^(lam ds 64 i) e^(lam ds j), k = 64 i + j.
    The outputs are one (outputs x 2 modes) product with the modal samples (the output rows folded
    into the modal matrices first), taken over chunks of :data:`CHUNK` samples so that no (modes x
    record) array is formed: every element is computed by the same operations in the same order as
    :func:`mew.fe.reference._half_sine_response_whole` (the route before, which formed the whole
    record's modal samples, ~80 MB per hit at 16 x fs, and spent most of its time in memory traffic),
    so the numbers are its numbers bit for bit on this machine's OpenBLAS (tests/test_fe_time.py), ~5x cheaper."""
    m = mm.omega.size
    if quantity not in ("displacement", "velocity", "acceleration"):
        raise MewInputError(f"quantity must be displacement, velocity or acceleration, got {quantity!r}")
    pf = mm.Phi.T @ force_row
    b = mm.Xinv @ np.r_[np.zeros(m), pf]
    a = np.pi / tau
    lam = mm.lam[:, None]
    tt = (t - t0)[None, :]
    n_t = tt.shape[1]
    den = lam**2 + a * a
    on = (tt[0] >= 0) & (tt[0] <= tau)
    after = tt[0] > tau
    s_on = tt[:, on]
    y_on = (a * np.exp(lam * s_on) - lam * np.sin(a * s_on) - a * np.cos(a * s_on)) / den
    i_on, i_after = np.flatnonzero(on), np.flatnonzero(after)
    s_after = tt[0, after] - tau
    fac = _exp_factors(lam[:, 0], s_after) if i_after.size else None
    e_direct = np.exp(np.outer(lam[:, 0], s_after)) if fac is None else None
    coef = a * (np.exp(lam * tau) + 1.0) / den
    ba = b[:, None] * amplitude
    W = out_rows @ mm.Phi  # (outputs, m)
    if quantity == "displacement":
        G = W @ mm.X[:m]
    elif quantity == "velocity":
        G = W @ mm.X[m:]
    else:  # q = -omega^2 eta - D eta' + Phi^T f(t)
        G = W @ (-(mm.omega**2)[:, None] * mm.X[:m] - mm.D @ mm.X[m:])
    out = np.zeros((W.shape[0], n_t))
    first = min(i_on[0] if i_on.size else n_t, i_after[0] if i_after.size else n_t)
    for c0 in range(first - first % CHUNK, n_t, CHUNK):  # chunk edges at multiples of CHUNK
        c1 = min(c0 + CHUNK, n_t)
        y = np.zeros((lam.size, c1 - c0), dtype=complex)
        if i_on.size:  # the pulse's samples in this chunk (contiguous: slices)
            j0, j1 = max(i_on[0], c0), min(i_on[-1] + 1, c1)
            if j0 < j1:
                y[:, j0 - c0: j1 - c0] = y_on[:, j0 - i_on[0]: j1 - i_on[0]]
        if i_after.size:
            j0, j1 = max(i_after[0], c0), c1
            if j0 < j1:
                k0, k1 = j0 - i_after[0], j1 - i_after[0]  # on the free response's own grid
                if fac is None:
                    e = e_direct[:, k0:k1]
                else:  # whole 64-blocks of hi x lo, trimmed: the products reference._exp_grid forms
                    hi, lo, e0 = fac
                    b0 = k0 // 64
                    blk = (hi[:, b0: -(-k1 // 64), None] * lo[:, None, :]).reshape(lam.size, -1)
                    e = blk[:, k0 - 64 * b0: k1 - 64 * b0] * e0
                y[:, j0 - c0: j1 - c0] = e * coef
        y *= ba
        out[:, c0:c1] = np.real(G @ y)
    if quantity == "acceleration":
        out[:, on] += np.real(W @ pf)[:, None] * (amplitude * np.sin(a * s_on[0]))[None, :]
    return out


def tension_only_response(mm: ModalModel, t: np.ndarray, amplitude: float, tau: float, t0: float,
                          force_row: np.ndarray, out_rows: np.ndarray, pretension: float, kappa_r: float,
                          rtol: float = 1e-8, t_switch: float = 0.15, gate_tangential: bool = True,
                          slack_time: bool = False
                          ) -> tuple[np.ndarray, ...]:
    """Response (accelerations (n_out, len(t)) [m/s^2], min tension per hinge [N]) of the wheel with
    tension-only hinges (module docstring): T0 = pretension [N], kappa_r [N/m] per hinge; a slack clasp
    point loses its radial spring and its tangential share ``fe.hinge_kv`` (``gate_tangential=False``:
    the tangential share kept under slack points, the truth before; for comparisons only).
    ``slack_time``: also return each hinge's time slack [s] (samples of ``t`` at which any of its
    clasp points carries T < 0, times the sample step; the FE's own time history).

    Integrated up to ``t_switch`` [s] (doubled until no hinge goes slack afterwards), then continued
    as the exact free response of the linear (all taut) modal model.

    The same integrator, equations and arithmetic as
    :func:`mew.fe.reference._tension_only_response_plain` (the numbers are its numbers bit for bit,
    tests/test_fe_time.py), with less work around them: the right-hand side builds no index-trick
    arrays, allocates no zero correction while every hinge is taut and is zero at once while the wheel
    is at rest before the hit (the same values: only a zero's sign may differ, which no later sum and
    no written value keeps); the free continuation, the tensions and the outputs run over chunks of
    :data:`CHUNK` samples; the continuation's slack check runs through BLAS and falls back to the exact
    expression only where a tension lies within round-off of zero (so it decides as before); the clasp
    correction of the recorded samples is evaluated only where a clasp point is slack or within
    round-off of it (elsewhere it is exactly zero), and the force only on the pulse's samples."""
    from scipy.integrate import solve_ivp

    fe = mm.fe
    if not fe.hinge_points:
        raise MewInputError("tension-only hinges need the FE model with foundation='hinges'")
    m = mm.omega.size
    Wr = np.vstack([wr for wr, _, _ in fe.hinge_points]) @ mm.Phi        # (P, m)
    Vr = np.vstack([vr for _, vr, _ in fe.hinge_points]) @ mm.Phi
    wts = np.concatenate([w for _, _, w in fe.hinge_points])
    owner = np.concatenate([np.full(w.size, j) for j, (_, _, w) in enumerate(fe.hinge_points)])
    sv = np.concatenate(fe.hinge_kv) if (gate_tangential and fe.hinge_kv) else np.zeros(wts.size)
    gate_v = bool(np.any(sv))
    pf = mm.Phi.T @ force_row
    Om2 = mm.omega**2
    D = mm.D
    a = np.pi / tau
    zero = np.zeros(m)  # the correction while every point is taut (read only)

    def force(tt: float) -> float:
        return amplitude * np.sin(a * (tt - t0)) if t0 <= tt <= t0 + tau else 0.0

    def corr(eta: np.ndarray) -> np.ndarray:
        wr = Wr @ eta
        T = pretension + kappa_r * wr
        slack = T < 0
        if not slack.any():
            return zero
        out = Wr[slack].T @ (wts[slack] * T[slack])
        if gate_v:  # the tangential share the slack points no longer carry (module docstring)
            out += Vr[slack].T @ (sv[slack] * (Vr[slack] @ eta))
        return out

    neg_om2 = -Om2

    def rhs(tt: float, x: np.ndarray) -> np.ndarray:
        if tt < t0 and not x.any():  # at rest before the hit: the derivative is zero (to its sign)
            return np.zeros(2 * m)
        # -Om2 eta - D eta' + pf f(t) + corr(eta), left to right, in place in one output array
        out = np.empty(2 * m)
        out[:m] = x[m:]
        acc = out[m:]
        np.multiply(neg_om2, x[:m], out=acc)
        acc -= D @ x[m:]
        acc += pf * force(tt)
        acc += corr(x[:m])
        return out

    # integrate the nonlinear phase, then continue in closed form (free linear response) once every
    # hinge stays taut for the rest of the record; the switch time doubles until that holds
    t = np.asarray(t, dtype=float)
    # a runaway (too many hinges slack at once: the wheel without them has a negative stiffness) stops the run:
    # 1000 times the static deflection of the peak force is not a hammer response
    limit = 1e3 * abs(amplitude) * float(np.linalg.norm(pf / Om2))

    def runaway(tt: float, x: np.ndarray) -> float:
        return limit - float(np.linalg.norm(x[:m]))

    runaway.terminal = True  # type: ignore[attr-defined]
    max_step = min(tau / 4, 1.0 / (4 * mm.omega.max() / (2 * np.pi)))
    t_sw = min(float(t[-1]), max(t0 + tau, t_switch))
    while True:
        ins = t <= t_sw
        sol = solve_ivp(rhs, (float(t[0]), t_sw), np.zeros(2 * m), method="DOP853",
                        t_eval=np.r_[t[ins], t_sw] if t[ins][-1] < t_sw else t[ins], rtol=rtol, atol=1e-14,
                        max_step=max_step, events=runaway)
        if sol.status == 1:
            raise MewPhysicsError(f"tension-only hinges: the response runs away at t = {sol.t[-1]:.3g} s "
                                  "(too many hinges slack at once; lower the hit or raise the pre-tension)")
        if not sol.success:
            raise MewPhysicsError(f"tension-only integration failed: {sol.message}")
        n_ins = int(ins.sum())
        rest = t[~ins]
        if rest.size:
            y0 = mm.Xinv @ sol.y[:, -1]
            x = np.empty((2 * m, t.size))
            x[:, :n_ins] = sol.y[:, :n_ins]
            slack_later = False
            # the free continuation in chunks of the rest's columns (its own grid: the whole-record
            # product's per-column arithmetic, see CHUNK)
            for c0 in range(0, rest.size, CHUNK):
                c1 = min(c0 + CHUNK, rest.size)
                xl = np.real(mm.X @ (np.exp(mm.lam[:, None] * (rest[c0:c1] - t_sw)[None, :]) * y0[:, None]))
                x[:, n_ins + c0: n_ins + c1] = xl
                if t_sw < t[-1] and _goes_slack(Wr, xl[:m], pretension, kappa_r):
                    slack_later = True
                    break
            if slack_later:
                t_sw = min(2 * t_sw, float(t[-1]))
                continue
        else:
            x = sol.y[:, :n_ins]
        break
    pulse = np.flatnonzero((t >= t0) & (t <= t0 + tau))
    f = np.zeros(t.size)
    f[pulse] = [force(tt) for tt in t[pulse]]
    G = out_rows @ mm.Phi
    out = np.empty((G.shape[0], t.size))
    tmin = np.full(len(fe.hinge_points), np.inf)
    n_slack = np.zeros(len(fe.hinge_points), dtype=np.int64)
    starts = np.r_[0, np.flatnonzero(np.diff(owner)) + 1]
    for c0 in range(0, t.size, CHUNK):  # chunks of the record (no (points x record) array)
        c1 = min(c0 + CHUNK, t.size)
        eta, etad = x[:m, c0:c1], x[m:, c0:c1]
        T = pretension + kappa_r * (Wr @ eta)
        tmin = np.minimum(tmin, np.minimum.reduceat(T.min(axis=1), starts))
        if slack_time:
            n_slack += np.logical_or.reduceat(T < 0, starts, axis=0).sum(axis=1)
        C = np.zeros((m, c1 - c0))
        # corr at the samples where a point is slack or within round-off of it (T here is a matrix
        # product, corr's a vector one: they may differ in the last bits); elsewhere it is exactly 0
        near = T.min(axis=0) < _MARGIN * (abs(pretension) + float(np.abs(T - pretension).max()))
        for j in np.flatnonzero(near):
            C[:, j] = corr(x[:m, c0 + j])
        acc = -Om2[:, None] * eta - D @ etad + pf[:, None] * f[None, c0:c1] + C
        out[:, c0:c1] = G @ acc
    if slack_time:
        dt = float(np.mean(np.diff(t))) if t.size > 1 else 0.0
        return out, tmin, dt * n_slack
    return out, tmin


#: relative to the tensions' scale, a band around zero far wider than two evaluation orders' round-off
#: (~ m eps = 1e-14 of the terms' sum) in which the exact expression decides
_MARGIN = 1e-9


def _goes_slack(Wr: np.ndarray, eta: np.ndarray, pretension: float, kappa_r: float) -> bool:
    """Whether min(pretension + kappa_r Wr eta) < 0 as the plain route evaluates it (numpy's loop over a
    strided operand): decided by BLAS on a contiguous copy unless the minimum lies within
    :data:`_MARGIN` of the tensions' scale of zero, then by the plain expression itself."""
    T = pretension + kappa_r * (Wr @ np.ascontiguousarray(eta))
    low = float(T.min())
    if abs(low) > _MARGIN * (abs(pretension) + float(np.abs(T - pretension).max())):
        return low < 0
    return bool(np.min(pretension + kappa_r * (Wr @ eta)) < 0)
