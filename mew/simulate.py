"""Time-domain simulation of the assembled wheel (the independent route for FRFs and the FMU).

``simulate(system, t, inputs, outputs, u)`` integrates the full (unreduced, constraints eliminated)
first-order model with scipy's solve_ivp (DOP853 at tight tolerances by default) for input signals
given as callables u(t) -> array. ``hammer_hit`` is a half-sine force pulse with its exact Fourier
transform, so an FFT of a simulated hit can be held against the FRF. For tension-only hinges,
``simulate_nonlinear`` adds the hinge force law of :func:`mew.terms.hinges.hinge_forces` instead of the
linearised hinge stiffness.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from mew.errors import MewInputError
from mew.linear import build, state_space_matrices
from mew.system import System


@dataclass(frozen=True)
class HalfSine:
    """Half-sine force pulse: peak amplitude [N], duration [s], start time t0 [s]."""

    amplitude: float
    duration: float
    t0: float = 0.0

    def __call__(self, t: float) -> float:
        x = (t - self.t0) / self.duration
        return self.amplitude * np.sin(np.pi * x) if 0.0 <= x <= 1.0 else 0.0

    def spectrum(self, freqs_hz: np.ndarray) -> np.ndarray:
        """Continuous Fourier transform F(w) = int f(t) exp(-i w t) dt [N s] (exact)."""
        w = 2 * np.pi * np.asarray(freqs_hz, dtype=float)
        T, A = self.duration, self.amplitude
        a = np.pi / T
        with np.errstate(divide="ignore", invalid="ignore"):
            F = A * a * (1 + np.exp(-1j * w * T)) / (a**2 - w**2)
        sing = np.isclose(w, a)
        F[sing] = A * T / 2 * (-1j)  # limit at w = pi/T
        return F * np.exp(-1j * w * self.t0)


def hammer_hit(amplitude: float = 100.0, duration: float = 1e-3, t0: float = 0.0) -> HalfSine:
    """A hammer hit: half-sine of peak ``amplitude`` [N] lasting ``duration`` [s]."""
    if not (np.isfinite(amplitude) and np.isfinite(duration) and duration > 0):
        raise MewInputError(f"hammer hit needs a finite amplitude and duration > 0, got {amplitude}, {duration}")
    return HalfSine(float(amplitude), float(duration), float(t0))


def simulate(system: System, t: np.ndarray, inputs, outputs, u: Callable[[float], np.ndarray], *,
             rtol: float = 1e-10, atol: float = 1e-16, max_step: float | None = None) -> np.ndarray:
    """Outputs y[out, time] of the full linear model driven by u(t) (one value per input) [SI]."""
    model = build(system, inputs, outputs)
    A, B, C, D = state_space_matrices(model)
    if np.iscomplexobj(A):
        raise MewInputError("hysteretic damping has no time-domain form here: use viscous damping")
    t = np.asarray(t, dtype=float)

    def rhs(tt, x):
        return A @ x + B @ np.atleast_1d(u(tt))

    sol = solve_ivp(rhs, (t[0], t[-1]), np.zeros(A.shape[0]), method="DOP853", t_eval=t, rtol=rtol,
                    atol=atol, max_step=max_step or np.inf)
    if not sol.success:
        raise RuntimeError(f"time integration failed: {sol.message}")
    U = np.array([np.atleast_1d(u(tt)) for tt in t]).T
    return C @ sol.y + D @ U


def simulate_nonlinear(system: System, t: np.ndarray, force_rows: np.ndarray, u: Callable[[float], np.ndarray],
                       q0: np.ndarray | None = None, *, rtol: float = 1e-8, atol: float = 1e-12) -> np.ndarray:
    """q(t) of the wheel with tension-only hinges (no contact): M q'' + C_lin q' + f_hinges(q, q') = F u(t).

    ``system`` must be assembled with 'slack_hinges' (its linear hinge matrices are replaced by the
    nonlinear force law); force_rows (n x n_u) maps inputs to generalised forces.
    """
    from mew.system import assemble
    from mew.terms.hinges import hinge_forces

    if "slack_hinges" not in system.physics or system.contact is not None:
        raise MewInputError("simulate_nonlinear needs 'slack_hinges' and no ground contact")
    others = [p for p in system.physics if p not in ("slack_hinges",)] + ["discrete_hinges"]
    # the linear part without the hinges' radial springs (a k_v < 0 stays smeared, as in the hinge term)
    c_r, c_v = system.params.damping()
    kv_smeared = system.params.k_v if system.params.k_v < 0 else 0.0
    bare = assemble(system.params.__class__(**{**system.params.__dict__, "k_r": 1e-300, "k_v": kv_smeared,
                                               "c_r": 0.0, "c_v": c_v if kv_smeared else 0.0}),
                    others, harmonics=system.basis.n_max, include_n0=system.basis.include_n0,
                    hub_dofs=system.basis.hub_dofs or None, warn=False)
    M, C, K = bare.M, bare.C, np.real(bare.mats.K)
    ctx = system.context()
    Minv = np.linalg.inv(M)
    n = M.shape[0]

    def rhs(tt, x):
        q, v = x[:n], x[n:]
        f = force_rows @ np.atleast_1d(u(tt)) + hinge_forces(ctx, q, v) - C @ v - K @ q
        return np.concatenate([v, Minv @ f])

    x0 = np.zeros(2 * n) if q0 is None else np.concatenate([q0, np.zeros(n)])
    sol = solve_ivp(rhs, (t[0], t[-1]), x0, method="LSODA", t_eval=t, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"time integration failed: {sol.message}")
    return sol.y[:n]
