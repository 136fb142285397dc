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
from scipy.optimize import minimize_scalar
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
    likelihood on the noise-only ``segments`` (module doc). (0, 0) when no line is available.

    The likelihood is profiled in the white level: with r = B / A and g_k = 1 + r / nu_k, the A that
    minimises sum_k log(A g_k) + I_k / (A g_k) is mean_k(I_k / g_k) in closed form, which leaves
    L(r) = m log A(r) + sum_k log g_k + m in one variable, ln r. That is searched on a grid over the
    whole range where it can matter (``R_GRID``: from r far below the first line, white, to far above
    the last, flicker only), then refined by a bounded scalar minimisation in the best cell. The same
    optimum as the former Nelder-Mead in (ln A, ln B) from three starts (xatol 1e-6), more cheaply
    (that was 60 % of the data-quality screen, profiled) and without its risk of a local minimum
    between the starts."""
    nu, pw = _lines(segments)
    if len(pw) < 3 or not np.any(pw > 0):
        return 0.0, 0.0
    m = len(pw)
    a_white = float(np.mean(pw))  # the white-only fit's closed form (r = 0)
    nu_lo, nu_hi = float(np.min(nu)), float(np.max(nu))
    t = np.linspace(math.log(R_GRID[0] * nu_lo), math.log(R_GRID[1] * nu_hi), R_STEPS)
    g = 1.0 + np.exp(t)[:, None] / nu[None, :]
    L = m * np.log(np.maximum(np.mean(pw / g, axis=1), 1e-300)) + np.sum(np.log(g), axis=1) + m
    j = int(np.argmin(L))

    def prof(tt: float) -> float:
        gg = 1.0 + math.exp(tt) / nu
        return float(m * math.log(max(float(np.mean(pw / gg)), 1e-300)) + np.sum(np.log(gg)) + m)

    lo, hi = t[max(j - 1, 0)], t[min(j + 1, len(t) - 1)]
    r = minimize_scalar(prof, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
    t_best, l_best = (float(r.x), float(r.fun)) if r.fun < L[j] else (float(t[j]), float(L[j]))
    # the flicker term only when the data ask for it (likelihood ratio, module doc); L(0) = m log a_white + m
    if 2 * (m * math.log(a_white) + m - l_best) <= FLICKER_LR:
        return a_white, 0.0
    a = float(np.mean(pw / (1.0 + math.exp(t_best) / nu)))
    return a, a * math.exp(t_best)


#: the ratio r = B / A searched by :func:`fit_flicker`, as multiples of the lowest and highest line's nu:
#: from white (r far below every line) to flicker alone (far above); the grid's steps in ln r
R_GRID = (1e-6, 1e14)
R_STEPS = 201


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
