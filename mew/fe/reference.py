"""The FE wheel's hammer-response routes as they were before their cheaper evaluation in
:mod:`mew.fe.dynamics`: kept only as the references its tests compare with (tests/test_fe_time.py).

* :func:`_half_sine_response_plain`: every mode's pulse and free response at every sample, then the
  modal coordinates, then the outputs (the first version);
* :func:`_half_sine_response_whole`: each branch on its own samples, the output rows folded into the
  modal matrices, the whole record's modal samples at once (the route before the chunks);
* :func:`_tension_only_response_plain`: the clasp correction evaluated at every sample, the switch's
  check and the free continuation as whole-record arrays.
"""

from __future__ import annotations

import numpy as np

from mew.errors import MewInputError, MewPhysicsError
from mew.fe.dynamics import ModalModel


def _exp_grid(lam: np.ndarray, s: np.ndarray, block: int = 64) -> np.ndarray:
    """exp(lam s) (modes, samples) for the times ``s`` [s]; on a uniform grid s_0 + k ds as
    exp(lam s_0) exp(lam ds block i) exp(lam ds j) (k = block i + j: three short exponentials and two
    products, a few ulp from the direct exponential, ~10x cheaper for 16 x fs records), else directly."""
    n = s.size
    if n < 4 * block:
        return np.exp(np.outer(lam, s))
    ds = (s[-1] - s[0]) / (n - 1)
    k = np.arange(n)
    if not np.allclose(s, s[0] + k * ds, rtol=0.0, atol=1e-9 * abs(ds)):
        return np.exp(np.outer(lam, s))
    hi = np.exp(np.outer(lam, ds * block * np.arange((n + block - 1) // block)))
    lo = np.exp(np.outer(lam, ds * np.arange(block)))
    out = (hi[:, :, None] * lo[:, None, :]).reshape(lam.size, -1)[:, :n]
    return out * np.exp(lam * s[0])[:, None]


def _half_sine_response_whole(mm: ModalModel, t: np.ndarray, amplitude: float, tau: float, t0: float,
                       force_row: np.ndarray, out_rows: np.ndarray, quantity: str = "acceleration") -> np.ndarray:
    """:func:`mew.fe.dynamics.half_sine_response` as it was before its chunked evaluation (the whole
    record's modal samples formed at once): the reference of its bit-for-bit test."""
    m = mm.omega.size
    if quantity not in ("displacement", "velocity", "acceleration"):
        raise MewInputError(f"quantity must be displacement, velocity or acceleration, got {quantity!r}")
    pf = mm.Phi.T @ force_row
    b = mm.Xinv @ np.r_[np.zeros(m), pf]
    a = np.pi / tau
    lam = mm.lam[:, None]
    tt = (t - t0)[None, :]
    den = lam**2 + a * a
    on = (tt[0] >= 0) & (tt[0] <= tau)
    after = tt[0] > tau
    y = np.zeros((lam.size, tt.shape[1]), dtype=complex)
    s_on = tt[:, on]
    y[:, on] = (a * np.exp(lam * s_on) - lam * np.sin(a * s_on) - a * np.cos(a * s_on)) / den
    y[:, after] = _exp_grid(lam[:, 0], tt[0, after] - tau) * (a * (np.exp(lam * tau) + 1.0) / den)
    y *= b[:, None] * amplitude
    W = out_rows @ mm.Phi  # (outputs, m)
    if quantity == "displacement":
        G = W @ mm.X[:m]
    elif quantity == "velocity":
        G = W @ mm.X[m:]
    else:  # q = -omega^2 eta - D eta' + Phi^T f(t)
        G = W @ (-(mm.omega**2)[:, None] * mm.X[:m] - mm.D @ mm.X[m:])
    out = np.real(G @ y)
    if quantity == "acceleration":
        f = np.zeros(tt.shape[1])
        f[on] = amplitude * np.sin(a * s_on[0])
        out += np.real(W @ pf)[:, None] * f[None, :]
    return out


def _half_sine_response_plain(mm: ModalModel, t: np.ndarray, amplitude: float, tau: float, t0: float,
                       force_row: np.ndarray, out_rows: np.ndarray, quantity: str = "acceleration") -> np.ndarray:
    """:func:`mew.fe.dynamics.half_sine_response` as first written (every mode's pulse and free
    response at every sample, then the modal coordinates, then the outputs): the reference of its test."""
    m = mm.omega.size
    b = mm.Xinv @ np.r_[np.zeros(m), mm.Phi.T @ force_row]
    a = np.pi / tau
    lam = mm.lam[:, None]
    tt = (t - t0)[None, :]
    den = lam**2 + a * a
    during = (a * np.exp(lam * np.clip(tt, 0, tau)) - lam * np.sin(a * np.clip(tt, 0, tau))
              - a * np.cos(a * np.clip(tt, 0, tau))) / den
    after = np.exp(lam * np.clip(tt - tau, 0, None)) * a * (np.exp(lam * tau) + 1.0) / den
    y = np.where(tt < 0, 0.0, np.where(tt <= tau, during, after)) * (b[:, None] * amplitude)
    x = mm.X @ y  # [eta; eta_dot]
    eta, etad = x[:m], x[m:]
    if quantity == "displacement":
        q = eta
    elif quantity == "velocity":
        q = etad
    elif quantity == "acceleration":
        f = np.where((tt >= 0) & (tt <= tau), amplitude * np.sin(a * np.clip(tt, 0, tau)), 0.0)
        q = -(mm.omega**2)[:, None] * eta - mm.D @ etad + (mm.Phi.T @ force_row)[:, None] * f
    else:
        raise MewInputError(f"quantity must be displacement, velocity or acceleration, got {quantity!r}")
    return np.real(out_rows @ mm.Phi @ q)


def _tension_only_response_plain(mm: ModalModel, t: np.ndarray, amplitude: float, tau: float, t0: float,
                          force_row: np.ndarray, out_rows: np.ndarray, pretension: float, kappa_r: float,
                          rtol: float = 1e-8, t_switch: float = 0.15, gate_tangential: bool = True
                          ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mew.fe.dynamics.tension_only_response` as first written (the clasp correction evaluated
    at every sample, the switch's check and the free continuation as whole-record arrays): the reference of its
    bit-for-bit test."""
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
    a = np.pi / tau

    def force(tt: float) -> float:
        return amplitude * np.sin(a * (tt - t0)) if t0 <= tt <= t0 + tau else 0.0

    def corr(eta: np.ndarray) -> np.ndarray:
        wr = Wr @ eta
        T = pretension + kappa_r * wr
        slack = T < 0
        if not slack.any():
            return np.zeros(m)
        out = Wr[slack].T @ (wts[slack] * T[slack])
        if gate_v:  # the tangential share the slack points no longer carry (module docstring)
            out += Vr[slack].T @ (sv[slack] * (Vr[slack] @ eta))
        return out

    def rhs(tt: float, x: np.ndarray) -> np.ndarray:
        eta, etad = x[:m], x[m:]
        acc = -Om2 * eta - mm.D @ etad + pf * force(tt) + corr(eta)
        return np.r_[etad, acc]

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
        x_nl = sol.y[:, : int(ins.sum())]
        rest = t[~ins]
        if rest.size:
            y0 = mm.Xinv @ sol.y[:, -1]
            x_lin = np.real(mm.X @ (np.exp(mm.lam[:, None] * (rest - t_sw)[None, :]) * y0[:, None]))
            if np.min(pretension + kappa_r * (Wr @ x_lin[:m])) < 0 and t_sw < t[-1]:
                t_sw = min(2 * t_sw, float(t[-1]))
                continue
            x = np.hstack([x_nl, x_lin])
        else:
            x = x_nl
        break
    eta, etad = x[:m], x[m:]
    f = np.array([force(tt) for tt in t])
    acc = -Om2[:, None] * eta - mm.D @ etad + pf[:, None] * f[None, :] + np.array([corr(e) for e in eta.T]).T
    T = pretension + kappa_r * (Wr @ eta)
    tmin = np.array([T[owner == j].min() for j in range(len(fe.hinge_points))])
    return out_rows @ mm.Phi @ acc, tmin
