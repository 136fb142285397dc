"""The line noise of an FRF file (no hits, no coherence) estimated from H alone (mew.diagnose.noise,
``difference_variance``), held against the known noise of a synthetic FRF: a rational H (11 modes,
16 sensors, 1 Hz lines to 1200 Hz, half-power widths down to 1.1 lines, a doublet 1.5 lines apart,
peak SNR ~2000: harsher than the generators' 300-1000 at 1 % noise) plus white complex noise
whose level varies smoothly with f (it has no resonance in it, as an FRF's line noise has none).

What is asserted is the chi2 per component of the exact noise whitened by the estimate, divided by
the few-dof inflation nu / (nu - 2) the diagnosis divides by: 1 when the estimate is right. Its
sampling error over L lines is sqrt((1 + 2 M / nu) / L) (the exponential |e|^2 / 2 sigma^2: 1 / L;
the estimate's own error, relative variance 2 / nu per line, shared by the M = 41 lines of a pool:
2 M / (nu L)); the tests allow 3 of them (0.8 % over 19 200 lines, 1.6 % near the peaks). The
previous estimator (the median of second differences, ``roughness_variance``) fails the near-peak
check by far (measured 0.66 at this SNR, 0.004 at a peak SNR of 6e4), so the check can fail.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks, peak_widths

from mew.diagnose import noise as N

MODES = ((40.0, 0.008), (71.0, 0.01), (72.5, 0.01), (118.0, 0.012), (175.0, 0.015), (236.0, 0.015),
         (300.0, 0.02), (302.0, 0.02), (420.0, 0.02), (600.0, 0.025), (800.0, 0.03))


def _rational_frf(n_sensors: int = 16, n_lines: int = 1200) -> tuple[np.ndarray, np.ndarray]:
    f = np.arange(1.0, n_lines + 1.0)
    ang = np.linspace(0.0, 2 * np.pi, n_sensors, endpoint=False)
    H = np.zeros((n_sensors, n_lines), dtype=complex)
    for j, (f0, z) in enumerate(MODES):
        res = np.cos((j + 1) * ang + 0.3 * j)[:, None] * (1 + 0.2j * j)
        H += res * f0 ** 2 / (f0 ** 2 - f ** 2 + 2j * z * f0 * f)
    return f, H


def _near_peaks(H: np.ndarray) -> np.ndarray:
    p = np.sum(np.abs(H) ** 2, axis=0)
    pk, _ = find_peaks(np.log(p), prominence=0.5)
    w = peak_widths(p, pk, rel_height=0.5)[0]
    idx = np.arange(H.shape[1])
    near = np.zeros(H.shape[1], dtype=bool)
    for k, wk in zip(pk, w):
        near |= np.abs(idx - k) <= max(1.5 * wk, 2.0)
    return near


def test_difference_variance_matches_the_known_noise_within_its_sampling_error():
    f, H = _rational_frf()
    sigma = 0.03 * (1.0 + f / 600.0)
    rng = np.random.default_rng(20261215)
    e = sigma * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape))
    nu = N.difference_dof()
    infl = N.expected_chi2_per_component(nu)
    near = _near_peaks(H)
    m_pool = 2 * N.DIFF_HALF + 1
    new, old = N.difference_variance(H + e), N.roughness_variance(H + e)
    for sel in (np.ones(H.shape[1], dtype=bool), near):
        n_lines = int(sel.sum()) * H.shape[0]
        err = np.sqrt((1.0 + 2.0 * m_pool / nu) / n_lines)
        z = float(np.mean(np.abs(e[:, sel]) ** 2 / (2.0 * new[:, sel]))) / infl
        assert abs(z - 1.0) < 3.0 * err, (z, err)  # measured 1.008 (all), 1.000 (near the peaks)
    # the second-difference median sees H's own curvature near the peaks (measured 0.66 here)
    z_old = float(np.mean(np.abs(e[:, near]) ** 2 / (2.0 * old[:, near]))) / infl
    assert z_old < 0.8


def test_degrees_of_freedom_are_those_of_the_pooled_differences():
    """On white noise the estimate's variance across lines is 2 / nu (sigma = 1): measured within 10 %
    (about 2 900 independent pools in 200 x 600 interior lines: a sampling error of ~3 %)."""
    rng = np.random.default_rng(7)
    e = rng.standard_normal((200, 800)) + 1j * rng.standard_normal((200, 800))
    v = N.difference_variance(e)[:, 100:700]
    assert abs(float(np.mean(v)) - 1.0) < 0.02  # unbiased (the clip's truncation corrected)
    assert abs(float(np.var(v)) * N.difference_dof() / 2.0 - 1.0) < 0.10


def test_a_few_outlier_lines_do_not_raise_the_estimate():
    """40 lines 30 sigma off (a glitch, a spike; 16 rows of 2000 lines, >= 100 lines apart): the
    estimate within +-25 lines of them stays at the truth within 12 % (3 times its sampling error:
    relative variance 2 / nu per line, ~50 independent pools), not raised: the clip takes each spike
    out with the m lines either side that share its difference. Unclipped, a spike's 6th differences
    add 900 C(12, 6) / (2 C(12, 6)) = 450 sigma^2 to a pool of 41 lines (measured: 1.03 with the clip,
    10.5 without)."""
    rng = np.random.default_rng(3)
    e = rng.standard_normal((16, 2000)) + 1j * rng.standard_normal((16, 2000))
    rows, cols = np.arange(40) % 16, 100 + 180 * (np.arange(40) // 16) + 37 * (np.arange(40) % 5)
    e[rows, cols] += 30.0
    v = N.difference_variance(e)
    near = np.concatenate([v[r, c - 25:c + 26] for r, c in zip(rows, cols)])
    assert abs(float(np.mean(near)) - 1.0) < 0.12
