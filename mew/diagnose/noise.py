"""Noise model of measured FRFs and the whitened residuals the diagnosis works on.

Per FRF line and sensor, ``sigma`` is the standard deviation of each of Re H and Im H of the
averaged estimate (so E|H_est - H|^2 = 2 sigma^2). Sources, best first:

1. ``FrfData.noise_var`` (hit-to-hit scatter, unbiased; n hits give 2(n - 1) degrees of freedom per
   line);
2. ``FrfData.noise_var_coherence`` scaled by n/(n - 1) (the coherence form is biased low by (n-1)/n,
   see :mod:`mew.io.frf`);
3. for FRFs given without either (UFF FRF files carry no noise slot), the line noise from H itself,
   :func:`difference_variance`: the m-th difference across lines (m = ``DIFF_ORDER`` = 6) has
   E|Delta^m H|^2 = 2 C(2m, m) sigma^2 for white line noise, pooled over +-``DIFF_HALF`` lines with
   the lines a resonance makes rough clipped out. What it estimates is the line-to-line
   (independent) part of the error: the response channels' noise over the force spectrum, white
   across the lines of a rectangular record, and with no resonance in it, so pooling across a
   resonance's lines pools lines of one variance. The force channel's noise through the force
   window is smooth in frequency and common to a run's channels: no line noise; the nuisance gain
   takes it (:mod:`mew.diagnose.nuisance`). The former estimate, the median of |Delta^2 H|^2 over 41
   lines / ln 2 (:func:`roughness_variance`), took H's own curvature for noise wherever a mode is a
   few lines wide: on analyser-exported nulls of both generators (1 s, 1 % noise) 3-4 times the
   true line noise near the modes (``benchmarks/frf_noise.py``; docs/DECISIONS.md 78).

Few-hits inflation: a variance estimated with nu degrees of freedom makes the whitened chi^2 of a
perfect model come out inflated by nu / (nu - 2) (the mean of 1/chi2_nu). With 3 hits nu = 4 per line,
an inflation of 2. So the per-line variances are pooled over +-k neighbouring lines (a running mean
of the variance): nu grows to 2 (n - 1) M_eff, with M_eff <= 2 k + 1 the number of INDEPENDENT lines
in the pool; :func:`expected_chi2_per_component` returns the factor that remains and the diagnosis
divides by it. Neighbouring lines are independent only for a rectangular window: the exponential
window multiplies the noise by w(t) = exp(-t / tau), so the noise spectrum at lines j and l has the
covariance W2(j - l), W2 the DFT of w^2, and |X_j|^2, |X_l|^2 the covariance |W2(j - l)|^2. The
mean of M = 2 k + 1 lines then has the variance of M_eff = M^2 W2(0)^2 / sum_{j,l} |W2(j - l)|^2
independent ones (:func:`independent_lines`). With tau = T / 4 and k = 4: M_eff = 3.0 of 9, nu = 12
for 3 hits (not 36), an inflation of 1.20 (not 1.06), measured on synthetic records.

Shaker runs (:mod:`mew.io.frf_shaker`) give ``noise_var`` from the coherence with the effective
number of averages n_d and its degrees of freedom ``noise_dof`` = 2 (n_d - 1); their segments' window
correlates neighbouring lines (Hann: 4.9 independent lines in a pool of 9), counted by
:func:`independent_lines_window`.

Two variances per line: ``sigma`` from ``noise_var`` (all the hit-to-hit scatter) and
``sigma_channel`` from ``noise_var_channel`` (the scatter not common to the channels of a hit,
:mod:`mew.io.frf`; None when the data do not give it). Every FRF residual of the diagnosis is
whitened by ``sigma_channel`` when there is one, with the common part profiled out as a nuisance
gain (:mod:`mew.diagnose.nuisance`), else by ``sigma``.

Error measure reported everywhere: the normalised squared error
``||H_meas - H_model||^2 / ||H_meas||^2`` over the lines used (0 = perfect, 1 = as bad as predicting
zero response).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np
from scipy.ndimage import binary_dilation, median_filter, uniform_filter1d

from mew.io.types import FrfData

#: default half-width (lines) of the pooling window of the variance estimate
POOL_LINES = 4
#: variance floor as a fraction of the row's median variance (no line may claim a perfect measurement)
FLOOR_REL = 0.05

ERROR_MEASURE = "normalised squared error ||H_meas - H_model||^2 / ||H_meas||^2 (0 perfect, 1 = predicting zero)"


@dataclass
class NoiseModel:
    """sigma (n_sensors, n_freq): std of Re and of Im of each line; ``nu``: degrees of freedom of
    the pooled variance estimate (inf when the noise is known); ``source``: where it came from;
    ``sigma_channel``: the same for the channel noise alone (module doc), or None."""

    sigma: np.ndarray
    nu: float
    source: str
    sigma_channel: np.ndarray | None = None

    @property
    def inflation(self) -> float:
        return expected_chi2_per_component(self.nu)


def expected_chi2_per_component(nu: float) -> float:
    """E[x^2 / s^2] for x ~ N(0, 1) and s^2 an independent variance estimate with nu dof: nu/(nu - 2)."""
    if not np.isfinite(nu):
        return 1.0
    return float(nu / (nu - 2)) if nu > 2 else 10.0


def independent_lines(k: int, tau_s: float | None, record_s: float | None) -> float:
    """Number of independent lines in a pool of 2 k + 1 neighbouring FRF lines (module doc), for an
    exponential window of time constant ``tau_s`` [s] on records of ``record_s`` [s] (the reciprocal
    of the line spacing); 2 k + 1 without a window."""
    m = 2 * int(k) + 1
    if not tau_s or not record_s or m == 1:
        return float(m)
    n = 4096
    t = np.arange(n) * (float(record_s) / n)
    w2 = np.fft.fft(np.exp(-2.0 * t / float(tau_s)))
    lags = np.arange(-(m - 1), m)
    total = float(np.sum((m - np.abs(lags)) * np.abs(w2[lags % n]) ** 2))
    return float(m * m * abs(w2[0]) ** 2 / total)


def independent_lines_window(k: int, window: str | None, n: int = 4096) -> float:
    """Independent lines in a pool of 2 k + 1 neighbouring lines of segments windowed by ``window``
    (a scipy.signal window name; None or ``boxcar``: 2 k + 1): as :func:`independent_lines`, with the
    DFT of w^2 over one segment giving the covariance of the noise spectrum at lines j and l."""
    m = 2 * int(k) + 1
    if window in (None, "boxcar") or m == 1:
        return float(m)
    from scipy.signal import get_window

    w2 = np.fft.fft(get_window(window, n) ** 2)
    lags = np.arange(-(m - 1), m)
    total = float(np.sum((m - np.abs(lags)) * np.abs(w2[lags % n]) ** 2))
    return float(m * m * abs(w2[0]) ** 2 / total)


def pool(var: np.ndarray, k: int = POOL_LINES) -> np.ndarray:
    """Running mean of a variance over +-k lines along the last axis (edges reflected)."""
    if k <= 0:
        return np.asarray(var, dtype=float)
    return uniform_filter1d(np.asarray(var, dtype=float), size=2 * k + 1, axis=-1, mode="nearest")


def roughness_variance(H: np.ndarray, window: int = 41) -> np.ndarray:
    """Per-line variance of each of Re and Im from the median over ``window`` lines of the second
    difference of H, / ln 2 / 12: the FRF-file estimate before :func:`difference_variance` (module
    doc, source 3; kept for comparison: biased high wherever a mode spans few lines)."""
    H = np.atleast_2d(H)
    d2 = np.zeros(H.shape)
    d2[:, 1:-1] = np.abs(H[:, :-2] - 2 * H[:, 1:-1] + H[:, 2:]) ** 2
    d2[:, 0], d2[:, -1] = d2[:, 1], d2[:, -2]
    med = median_filter(d2, size=(1, min(window, H.shape[1]) | 1), mode="nearest")
    return med / np.log(2.0) / 12.0



#: line-noise estimate of an FRF file (:func:`difference_variance`): order of the difference, half-width
#: of the pool [lines], clipping threshold on one line's |Delta^m H|^2 / (2 C(2m, m)) over the pooled
#: variance (the exponential tail above it has probability 1e-3), clip-and-pool passes
DIFF_ORDER = 6
DIFF_HALF = 20
DIFF_CLIP = float(np.log(1000.0))
DIFF_PASSES = 5


def difference_dof(order: int = DIFF_ORDER, half: int = DIFF_HALF) -> float:
    """Degrees of freedom of the pooled variance of :func:`difference_variance` for white line noise:
    2 M_eff, M_eff = M^2 / sum_ij rho_|i-j|^2 the independent terms among the pool's M = 2 half + 1
    neighbouring m-th differences (their correlation at lag l is rho_l = (-1)^l C(2m, m + l) / C(2m, m),
    and |.|^2 of complex Gaussians covary as |rho|^2)."""
    m, n_pool = int(order), 2 * int(half) + 1
    rho2 = np.array([(comb(2 * m, m + abs(lag)) / comb(2 * m, m)) ** 2 if abs(lag) <= m else 0.0
                     for lag in range(-(n_pool - 1), n_pool)])
    lags = np.arange(-(n_pool - 1), n_pool)
    return float(2.0 * n_pool * n_pool / np.sum((n_pool - np.abs(lags)) * rho2))


def difference_variance(H: np.ndarray, order: int = DIFF_ORDER, half: int = DIFF_HALF,
                        clip: float = DIFF_CLIP, passes: int = DIFF_PASSES) -> np.ndarray:
    """Per-line variance of each of Re and Im of an FRF's line noise from its m-th difference across
    lines (module doc, source 3). For white line noise of variance sigma^2 per component,
    E|Delta^m H|^2 = 2 C(2m, m) sigma^2, so d_j = |Delta^m H|_j^2 / (2 C(2m, m)) estimates sigma^2 at
    every line; where H itself is rough (a resonance a few lines wide) d_j is far above it. The
    variance is the mean of d over +-``half`` lines, lines with d above ``clip`` times the current
    estimate left out together with the m lines either side that share their difference (the
    estimate corrected by the exponential's truncated mean), from a running median / ln 2 start,
    ``passes`` times. The line noise of an FRF (the response channels' noise over the force
    spectrum) has no resonance in it, so pooling over a resonance's lines is pooling over lines of
    one variance; what a resonance adds to d is cut by the order (a pole at distance k lines adds
    ~ m! / k^(m+1) of its residue, against the noise's sqrt(C(2m, m))) and by the clip."""
    H = np.atleast_2d(np.asarray(H, dtype=complex))
    # an FRF too short for the order takes a lower one (the diagnosis refuses under 10 lines anyway)
    m = min(int(order), H.shape[1] - 2)
    if m < 1:
        return np.broadcast_to(np.mean(np.abs(H - H.mean(axis=1, keepdims=True)) ** 2, axis=1, keepdims=True)
                               / 2.0 + 1e-300, H.shape).copy()
    d = np.abs(np.diff(H, n=m, axis=1)) ** 2 / (2.0 * comb(2 * m, m))
    d = np.pad(d, ((0, 0), (m // 2, m - m // 2)), mode="edge")  # difference j covers lines j..j+m
    size = 2 * int(half) + 1
    var = median_filter(d, size=(1, min(size, d.shape[1]) | 1), mode="nearest") / np.log(2.0)
    trunc = 1.0 - clip * np.exp(-clip) / (1.0 - np.exp(-clip))  # E[x | x < clip] for x ~ Exp(1)
    for _ in range(int(passes)):
        bad = binary_dilation(d > clip * var, structure=np.ones((1, 2 * m + 1), dtype=bool))
        good = (~bad).astype(float)
        num = uniform_filter1d(d * good, size, axis=1, mode="nearest")
        den = uniform_filter1d(good, size, axis=1, mode="nearest")
        var = np.where(den > 0.25, num / np.maximum(den, 1e-12) / trunc, var)
    return var

def noise_model(frf: FrfData, k: int = POOL_LINES) -> NoiseModel:
    """Noise model of an FRF set (module doc): pooled per-line sigma, its dof and its source."""
    n = max(int(frf.n_hits), 1)
    df = float(np.median(np.diff(frf.freq))) if len(frf.freq) > 1 else 0.0
    m_eff = independent_lines(k, frf.exp_tau_s, 1.0 / df if df > 0 else None)
    var_ch = None
    if frf.noise_var is not None and frf.noise_dof is not None:
        # shaker run (mew.io.frf_shaker): the coherence form with the effective averages; lines of a
        # windowed segment are correlated like the exponential window's (the same count on w^2)
        m_eff = independent_lines_window(k, frf.segment_window)
        var, nu = pool(frf.noise_var, k), float(frf.noise_dof) * m_eff
        src = f"coherence of {n} {frf.segment_window or ''} segments ({frf.n_averages or n:.1f} effective averages)"
    elif frf.noise_var is not None and n > 1:
        var, nu, src = pool(frf.noise_var, k), 2.0 * (n - 1) * m_eff, f"hit-to-hit scatter ({n} hits)"
        if frf.noise_var_channel is not None:
            var_ch = pool(frf.noise_var_channel, k)
    elif frf.noise_var_coherence is not None and n > 1:
        var = pool(frf.noise_var_coherence * n / (n - 1), k)
        nu, src = 2.0 * (n - 1) * m_eff, f"coherence ({n} hits)"
    else:
        # FRF files: the line noise from H's 4th differences, pooled and clipped (difference_variance)
        var, nu = difference_variance(frf.H), difference_dof()
        src = "line-to-line roughness: 6th differences across lines (no hit scatter or coherence in the data)"
    var = np.asarray(var, dtype=float)
    floor = FLOOR_REL * np.median(var, axis=1, keepdims=True)
    var = np.maximum(var, np.maximum(floor, 1e-300))
    sig_ch = None
    if var_ch is not None:
        var_ch = np.asarray(var_ch, dtype=float)
        sig_ch = np.sqrt(np.maximum(var_ch, np.maximum(FLOOR_REL * np.median(var_ch, axis=1, keepdims=True),
                                                       1e-300)))
    return NoiseModel(np.sqrt(var), float(nu), src, sig_ch)


def whitened(H_meas: np.ndarray, H_model: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Complex whitened residual r = (H_meas - H_model) / sigma (Re and Im each ~ N(0, 1) if right)."""
    return (H_meas - H_model) / sigma


def normalised_error(H_meas: np.ndarray, H_model: np.ndarray) -> float:
    """||H_meas - H_model||^2 / ||H_meas||^2 (see ERROR_MEASURE)."""
    den = float(np.sum(np.abs(H_meas) ** 2))
    return float(np.sum(np.abs(H_meas - H_model) ** 2) / den) if den > 0 else float("nan")


def chi2_band(dof: int, level: float = 0.99) -> tuple[float, float]:
    """Two-sided sampling band of chi2/dof for a model consistent with the noise."""
    from scipy.stats import chi2

    a = (1 - level) / 2
    return float(chi2.ppf(a, dof) / dof), float(chi2.ppf(1 - a, dof) / dof)
