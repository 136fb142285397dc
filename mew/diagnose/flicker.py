"""White + flicker (1/f) noise: its spectrum fitted on noise-only segments, and the null variance of a
difference of window means under it (the ``step`` check of :mod:`mew.diagnose.quality`).

Why not the AR(1) effective sample count: flicker noise has long memory. Its power per frequency
line grows as 1/f down to the record's first line, so the mean of a pre-trigger of ~100 samples and
that of the record's last quarter, a second later, differ by the slow wander of the noise, several
times the AR(1) standard error (measured: 5-9 of them on clean FE recordings, seed 1000, 6 sensors).
A lag-1 autocorrelation cannot see that wander; a spectral model that is fitted over a decade of
frequency and extrapolated to the record's length can.

Model (per-sample two-sided spectral density, normalised frequency nu = f / fs in (0, 1/2]):
``s(nu) = A + B / |nu|`` (A: white variance; B: flicker level). Fit: Whittle likelihood
``sum_k log s_k + I_k / s_k`` over the periodogram lines I_k = |DFT x|^2 / m (k >= 1, nu_k <= 1/4, away
from an anti-alias filter's roll-off) of every segment given, each with its own mean removed. The
variance of a weighted sum d = sum_i w_i x_i with sum_i w_i = 0 is, through the variogram
V(h) = E (x_{t+h} - x_t)^2 = 2 A + 4 B Cin(pi h) (h >= 1; Cin(x) = gamma + ln x - Ci(x)), which is
finite for flicker noise although its variance is not:
``var d = -1/2 sum_{i,j} w_i w_j V(|i - j|)``. White noise (B = 0) gives A sum w_i^2, the textbook
standard error of a difference of means. The flicker term is kept only when it improves the
likelihood significantly (``FLICKER_LR``): a B that the data do not resolve would otherwise lower the
check's power on white noise. The trade: flicker too weak to be resolved at 5 % is taken as white.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize
from scipy.signal import fftconvolve
from scipy.special import sici

#: highest normalised frequency used in the fit (fs/4: below a 0.4 fs anti-alias filter's roll-off)
NU_MAX = 0.25
#: likelihood-ratio statistic 2 (L_white - L_flicker) above which the flicker term is kept: the 5 % point of
#: its null distribution (B = 0 on the boundary: half chi2(0), half chi2(1)), so white noise keeps the
#: white standard error in 95 % of hits (an insignificant B ~ 5e-4 A, extrapolated over the record,
#: inflated it by 35 %)
FLICKER_LR = 2.71


def _lines(segments: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    nu, pw = [], []
    for x in segments:
        m = len(x)
        if m < 8:
            continue
        X = np.fft.rfft(x - x.mean())
        k = np.arange(1, (m - 1) // 2 + 1)
        k = k[k / m <= NU_MAX]
        nu.append(k / m)
        pw.append(np.abs(X[k]) ** 2 / m)
    if not nu:
        return np.empty(0), np.empty(0)
    return np.concatenate(nu), np.concatenate(pw)


def fit_flicker(segments: list[np.ndarray]) -> tuple[float, float]:
    """(A, B) of ``s(nu) = A + B / nu`` [signal units^2 per unit normalised frequency] fitted by Whittle
    likelihood on the noise-only ``segments`` (module doc). (0, 0) when no line is available."""
    nu, pw = _lines(segments)
    if len(pw) < 3 or not np.any(pw > 0):
        return 0.0, 0.0
    a0 = float(np.mean(pw))

    def nll(p: np.ndarray) -> float:
        s = np.exp(p[0]) + np.exp(p[1]) / nu
        return float(np.sum(np.log(s) + pw / s))

    a_white = float(np.mean(pw))  # the white-only fit's closed form
    best = None
    for b_share in (1e-6, 1e-2, 0.3):  # from near-white to flicker-dominated starts (the likelihood is not convex)
        r = minimize(nll, np.log([a0 * (1 - b_share), a0 * b_share * 0.1]), method="Nelder-Mead",
                     options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 2000})
        if best is None or r.fun < best.fun:
            best = r
    # the flicker term only when the data ask for it (likelihood ratio, module doc)
    if 2 * (nll(np.array([math.log(a_white), -745.0])) - best.fun) <= FLICKER_LR:
        return a_white, 0.0
    return float(np.exp(best.x[0])), float(np.exp(best.x[1]))


def variogram(h: np.ndarray, a: float, b: float) -> np.ndarray:
    """E (x_{t+h} - x_t)^2 of white (variance ``a``) + flicker (level ``b``) noise at integer lags h."""
    h = np.abs(np.asarray(h, dtype=float))
    out = np.zeros_like(h)
    pos = h > 0
    x = np.pi * h[pos]
    cin = np.euler_gamma + np.log(x) - sici(x)[1]
    out[pos] = 2 * a + 4 * b * cin
    return out


def diff_var(w: np.ndarray, a: float, b: float) -> float:
    """Variance of ``sum_i w_i x_i`` (weights summing to 0) for white + flicker noise (module doc)."""
    w = np.asarray(w, dtype=float)
    c = fftconvolve(w, w[::-1])  # c[n - 1 + h] = sum_i w_i w_{i+h}
    n = len(w)
    v = variogram(np.arange(-(n - 1), n), a, b)
    return float(max(-0.5 * float(c @ v), 0.0))


def step_se(x: np.ndarray, pre: int, tail: int, ab: tuple[float, float] | None = None) -> float:
    """Null standard error of mean(x[-tail:]) - mean(x[:pre]) for one hit's record ``x`` whose noise is
    white + flicker, fitted on those two segments (the pre-trigger and the record's end), or ``ab`` =
    (A, B) of that fit when the caller has it."""
    n = len(x)
    a, b = fit_flicker([x[:pre], x[n - tail:]]) if ab is None else ab
    w = np.zeros(n)
    w[:pre] = -1.0 / pre
    w[n - tail:] = 1.0 / tail
    return float(np.sqrt(diff_var(w, a, b)))


__all__ = ["fit_flicker", "variogram", "diff_var", "step_se", "NU_MAX", "FLICKER_LR"]
