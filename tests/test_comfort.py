"""Tests of vehicle.comfort: ISO 2631-1 weightings, weighted RMS, VDV, crest factor, ride metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mew.errors import MewInputError
from vehicle.comfort import (
    apply_weighting,
    contact_loss_time,
    crest_factor,
    dynamic_load_coefficient,
    psd,
    vdv,
    weighted_rms,
    weighting_filter,
    weighting_response,
    working_space,
)

# ISO 8041 Annex B (Wk at exact one-third-octave frequencies 10^(k/10)), quoted to 4 digits.
WK_ISO8041 = [
    (1.0, 0.4825),
    (2.512, 0.6335),
    (6.31, 1.054),
    (10.0, 0.9884),
    (15.85, 0.7743),
    (100.0, 0.08873),
]

# ISO 2631-1:1997 Table 3 (factors x 1000 at the nominal one-third-octave frequencies, 3 significant
# digits), as transcribed in a public ISO 2631 analysis script; every point agrees with the analog
# formula to <= 0.33 %, except Wd at 10 Hz, transcribed there as 212 where the formula gives 201.7
# (the 1/f asymptote f4^2/(f3 f) = 0.200 and the neighbours 253 at 8 Hz, 161 at 12.5 Hz say 202):
# that point is left out as a probable transcription error.
WK_TABLE3 = {
    0.1: 31.2,
    0.125: 48.6,
    0.16: 79.0,
    0.2: 121,
    0.25: 182,
    0.315: 263,
    0.4: 352,
    0.5: 418,
    0.63: 459,
    0.8: 477,
    1.0: 482,
    1.25: 484,
    1.6: 494,
    2.0: 531,
    2.5: 631,
    3.15: 804,
    4.0: 967,
    5.0: 1039,
    6.3: 1054,
    8.0: 1036,
    10.0: 988,
    12.5: 902,
    16.0: 768,
    20.0: 636,
    25.0: 513,
    31.5: 405,
    40.0: 314,
    50.0: 246,
    63.0: 186,
    80.0: 132,
}
WD_TABLE3 = {
    0.1: 62.4,
    0.125: 97.3,
    0.16: 158,
    0.2: 243,
    0.25: 365,
    0.315: 530,
    0.4: 713,
    0.5: 853,
    0.63: 944,
    0.8: 992,
    1.0: 1011,
    1.25: 1008,
    1.6: 968,
    2.0: 890,
    2.5: 776,
    3.15: 642,
    4.0: 512,
    5.0: 409,
    6.3: 323,
    8.0: 253,
    12.5: 161,
    16.0: 125,
    20.0: 100,
    25.0: 80.0,
    31.5: 63.2,
    40.0: 49.4,
    50.0: 38.8,
    63.0: 29.5,
    80.0: 21.1,
}


# --------------------------------------------------------------------------------------------------
# analog weightings
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("f, expected", WK_ISO8041)
def test_wk_against_iso8041_table(f, expected):
    # the table is printed to 4 significant digits (<= 0.1 % rounding); 0.5 % is the brief's bound
    assert weighting_response(f, "Wk", magnitude=True) == pytest.approx(expected, rel=5e-3)


@pytest.mark.parametrize("kind, table", [("Wk", WK_TABLE3), ("Wd", WD_TABLE3)])
def test_weightings_against_iso2631_table3(kind, table):
    # 3 significant digits: rounding alone is up to 0.5 / 100 = 0.5 % for the smallest mantissas
    f = np.array(list(table))
    expected = np.array(list(table.values())) / 1000.0
    np.testing.assert_allclose(weighting_response(f, kind, magnitude=True), expected, rtol=5e-3)


def test_wd_asymptotes_and_shape():
    """Wd = high-pass x low-pass x transition (no step): below f1 it rises as (f/f1)^2; between f4 and
    f2 it falls as f4^2/(f3 f) = 2/f (velocity-proportional); above f2 as 200 f2^2/f^3; at f = f1 the
    Butterworth high-pass is 1/sqrt(2). Asymptotes hold to O((f/f_corner)^2): 2 % at a decade away."""

    def wd(f):
        return weighting_response(f, "Wd", magnitude=True)

    assert wd(0.01) == pytest.approx((0.01 / 0.4) ** 2, rel=2e-2)
    assert wd(20.0) == pytest.approx(2.0 / 20.0, rel=2e-2)
    assert wd(1000.0) == pytest.approx(2.0 / 1000.0 * (100.0 / 1000.0) ** 2, rel=2e-2)
    # Wk: below f1 the upward step contributes (f5/f6)^2 = 0.5005
    assert weighting_response(0.01, "Wk", magnitude=True) == pytest.approx(
        (2.37 / 3.35) ** 2 * (0.01 / 0.4) ** 2, rel=2e-2
    )
    assert weighting_response(0.0, "Wk") == 0.0
    h = weighting_response(np.array([0.5, 5.0]), "Wd")
    assert np.iscomplexobj(h)


# --------------------------------------------------------------------------------------------------
# digital filter
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fs", [50.0, 200.0, 1000.0])
@pytest.mark.parametrize("kind", ["Wk", "Wd"])
def test_digital_filter_matches_analog(kind, fs):
    """Delay-compensated FIR response vs analog, 0.1 Hz .. fs/4: magnitude within 1 % (the spec) and
    phase within 0.01 rad (the design is exact at the FFT bins; measured error ~1e-6)."""
    filt = weighting_filter(kind, fs)
    f = np.geomspace(0.1, fs / 4, 600)
    hd = filt.frequency_response(f)
    ha = weighting_response(f, kind)
    np.testing.assert_allclose(np.abs(hd), np.abs(ha), rtol=1e-2)
    assert np.max(np.abs(np.angle(hd / ha))) < 1e-2
    assert filt.exact_up_to_hz == pytest.approx(0.4 * fs)


@pytest.mark.parametrize("kind", ["Wk", "Wd"])
@pytest.mark.parametrize("f0", [0.8, 2.0, 5.0, 12.5, 31.5, 80.0])
def test_weighted_rms_of_a_sine(kind, f0):
    """a = A sin(2 pi f0 t) over 20 s at 400 Hz; after 10 s the 0.4 Hz high-pass transient has decayed
    by exp(-1.78 * 10) = 2e-8, and 10 s holds a whole number of periods, so a_w = A |W(f0)| / sqrt(2)
    to rounding; 1 % is the spec."""
    fs, amp = 400.0, 1.7
    t = np.arange(int(20 * fs)) / fs
    a = amp * np.sin(2 * np.pi * f0 * t)
    expected = amp * weighting_response(f0, kind, magnitude=True) / math.sqrt(2)
    assert weighted_rms(a, fs, kind, discard_s=10.0) == pytest.approx(expected, rel=1e-2)


def test_vdv_of_a_sine():
    """Integral of (A sin)^4 over T whole periods is 3 A^4 T / 8, so VDV = A (3 T / 8)^(1/4).

    Unweighted: the rectangle rule is exact for cos^4 over whole periods with > 4 samples per period,
    so 1e-9. Weighted: the weighted signal is the sine times |W(f)| once the transient is gone (10 s).
    """
    fs, amp, f0 = 400.0, 2.0, 4.0
    t = np.arange(int(30 * fs)) / fs
    a = amp * np.sin(2 * np.pi * f0 * t)
    assert vdv(a, fs, kind=None) == pytest.approx(amp * (3 * 30.0 / 8) ** 0.25, rel=1e-9)
    aw = amp * weighting_response(f0, "Wk", magnitude=True)
    assert vdv(a, fs, "Wk", discard_s=10.0) == pytest.approx(aw * (3 * 20.0 / 8) ** 0.25, rel=1e-3)


def test_vdv_of_gaussian_noise():
    """White Gaussian noise of std s over T: E[a^4] = 3 s^4, so VDV = (3 T)^(1/4) s.

    Var(a^4) = E a^8 - (E a^4)^2 = (105 - 9) s^8, so the mean of a^4 over N samples has relative std
    sqrt(96/9/N) and VDV (its fourth root) a quarter of that: 0.82/sqrt(N) = 0.26 % for N = 1e5;
    4 sigma = 1 %.
    """
    rng = np.random.default_rng(1)
    fs, s, n = 100.0, 0.3, 100_000
    a = s * rng.standard_normal(n)
    assert vdv(a, fs, kind=None) == pytest.approx((3 * n / fs) ** 0.25 * s, rel=4 * 0.82 / math.sqrt(n))


def test_crest_factor():
    fs = 400.0
    t = np.arange(int(10 * fs)) / fs
    a = np.sin(2 * np.pi * 2.0 * t)
    # the samples include the crests (fs a multiple of 4 f0), so sqrt(2) to rounding
    assert crest_factor(a) == pytest.approx(math.sqrt(2), rel=1e-9)
    # weighted: still a sine once the transient is dropped; the sampled crest of the phase-shifted sine
    # misses the true crest by at most pi f0 / fs = 0.016 rad, cos(0.016) = 0.99987
    assert crest_factor(a, fs=fs, kind="Wk", discard_s=5.0) == pytest.approx(math.sqrt(2), rel=2e-4)
    square = np.sign(a + 1e-12)
    assert crest_factor(square) == pytest.approx(1.0, rel=1e-12)


def test_apply_weighting_is_linear_and_causal():
    """Start at rest: a zero lead-in gives a zero weighted lead-in, and weighting is linear.

    The delay-compensated filter matches the analog phase up to 0.4 fs, so it is band-limited and not
    strictly causal: an impulse is preceded by a precursor decaying as 1/n^3 (the Nyquist taper),
    measured 3e-6 of the peak 80 samples ahead at 200 Hz; 1e-5 at 100 samples ahead is the bound."""
    fs = 200.0
    rng = np.random.default_rng(2)
    x = np.zeros(4000)
    x[2000:] = rng.standard_normal(2000)
    y = apply_weighting(x, fs, "Wk")
    assert np.max(np.abs(y[:1900])) < 1e-5 * np.max(np.abs(y))
    y2 = apply_weighting(3.0 * x, fs, "Wk")
    np.testing.assert_allclose(y2, 3.0 * y, rtol=1e-12, atol=1e-14)
    assert y.shape == x.shape
    np.testing.assert_array_equal(apply_weighting(x, fs, None), x)


# --------------------------------------------------------------------------------------------------
# ride metrics
# --------------------------------------------------------------------------------------------------
def test_dynamic_load_coefficient():
    """F = F0 + a sin over whole periods: rms(F - F0) / F0 = a / (sqrt(2) F0) exactly."""
    t = np.arange(4000) / 400.0
    f0, a = 3000.0, 450.0
    force = f0 + a * np.sin(2 * np.pi * 5.0 * t)
    assert dynamic_load_coefficient(force, f0) == pytest.approx(a / (math.sqrt(2) * f0), rel=1e-9)


def test_contact_loss_time():
    """F = F0 (1 + 2 sin w t) <= 0 when sin <= -1/2: one third of each period, once per period.

    With 400 samples per period the count of samples in a lost arc is off by at most 1 at each end,
    so the fraction is good to 2/400 = 0.5 %.
    """
    dt = 1.0 / 4000.0
    t = np.arange(40000) * dt  # 10 s, 10 Hz -> 100 periods
    force = 1000.0 * (1.0 + 2.0 * np.sin(2 * np.pi * 10.0 * t))
    loss = contact_loss_time(force, dt)
    assert loss.fraction == pytest.approx(1 / 3, abs=2 / 400)
    assert loss.seconds == pytest.approx(10.0 / 3, abs=10.0 * 2 / 400)
    assert loss.n_events == 100
    none = contact_loss_time(np.full(10, 5.0), dt)
    assert none == (0.0, 0.0, 0)
    assert contact_loss_time(np.full(10, 5.0), dt, threshold=5.0).fraction == 1.0


def test_working_space():
    t = np.arange(4000) / 400.0
    d = 0.03 * np.sin(2 * np.pi * 1.0 * t) + 0.0  # crests sampled exactly
    ws = working_space(d)
    assert ws.peak_to_peak == pytest.approx(0.06, rel=1e-12)
    assert ws.rms == pytest.approx(0.03 / math.sqrt(2), rel=1e-9)
    assert (ws.minimum, ws.maximum) == pytest.approx((-0.03, 0.03))


def test_psd_one_sided_levels():
    """White noise of variance s^2 at fs: one-sided density 2 s^2 / fs. Welch with K ~ 2 N / nperseg
    overlapping Hann segments (variance factor ~1.06/K) and M bins averaged: relative std about
    sqrt(1.06 * 1.94 / (K M)); for N = 2^17, nperseg = 2^14 (K = 15), M = 8000 bins that is 0.4 %,
    4 sigma = 1.6 %. A sine of amplitude A integrates to A^2 / 2 (its Hann main lobe is well inside
    the band: the sum is exact up to the window's tiny leakage and the 1e-2 noise floor)."""
    rng = np.random.default_rng(3)
    fs, s, n = 500.0, 0.2, 2**17
    f, p = psd(s * rng.standard_normal(n), fs)
    band = (f > 1.0) & (f < 240.0)
    assert np.mean(p[band]) == pytest.approx(2 * s**2 / fs, rel=0.016)
    t = np.arange(n) / fs
    f, p = psd(0.5 * np.sin(2 * np.pi * 25.0 * t), fs)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(0.125, rel=1e-3)
    assert f[np.argmax(p)] == pytest.approx(25.0, abs=f[1] - f[0])


# --------------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------------
def test_bad_input():
    a = np.ones(100)
    with pytest.raises(MewInputError, match="a: sample 3 is nan"):
        weighted_rms(np.array([0.0, 1.0, 2.0, np.nan]), 100.0)
    with pytest.raises(MewInputError, match="fs: must be > 0"):
        weighted_rms(a, -100.0)
    with pytest.raises(MewInputError, match="fs"):
        vdv(a, float("nan"))
    with pytest.raises(MewInputError, match="a: is empty"):
        vdv(np.array([]), 100.0)
    with pytest.raises(MewInputError, match=r"kind: unknown weighting 'Wz'"):
        weighting_response(1.0, "Wz")
    with pytest.raises(MewInputError, match="kind"):
        weighting_filter("wk", 100.0)
    with pytest.raises(MewInputError, match="f_hz"):
        weighting_response(-1.0)
    with pytest.raises(MewInputError, match="discard_s"):
        weighted_rms(a, 100.0, discard_s=2.0)
    with pytest.raises(MewInputError, match="discard_s"):
        weighted_rms(a, 100.0, discard_s=-1.0)
    with pytest.raises(MewInputError, match="a: is identically zero"):
        crest_factor(np.zeros(10))
    with pytest.raises(MewInputError, match="fs"):
        crest_factor(a, kind="Wk")
    with pytest.raises(MewInputError, match="static_load"):
        dynamic_load_coefficient(a, 0.0)
    with pytest.raises(MewInputError, match="contact_force"):
        dynamic_load_coefficient(np.array([1.0, np.inf]), 1.0)
    with pytest.raises(MewInputError, match="dt"):
        contact_loss_time(a, -0.1)
    with pytest.raises(MewInputError, match="susp_deflection"):
        working_space(np.zeros((2, 2)))
    with pytest.raises(MewInputError, match="nperseg"):
        psd(a, 100.0, nperseg=1000)
