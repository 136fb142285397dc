"""One-channel runs (roving hammer): the force channel's noise taken out of the channel noise.

With one sensor the part of the hit-to-hit scatter that comes from the force channel cannot be told
from the sensor's own noise by comparing channels, yet the diagnosis's nuisance gain takes it up, so
whitening by the whole scatter counted it twice (one-sensor roving nulls sat below their chi2 band).
:mod:`mew.io.frf` measures the force channel's additive noise on the pre-trigger, through each hit's
own window, and takes its share out (``noise_var_channel``). Checked here against a Monte Carlo of
the estimator, and multi-channel runs are checked to be unchanged bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest

from mew.io import frf as FRF
from mew.io.frf import ImpactWindow, estimate_frf
from mew.io.types import TimeData
from tests.test_io_frf import F0, _hits

FS, N = 1024.0, 1024
AMPS = np.array([1.0, 0.9, 1.1])


def _one_channel(rng, force_noise: float, resp_noise: float, channels=("s0",)) -> TimeData:
    """3 hits on the 3-mode test structure, ``channels`` kept; additive white noise on the force
    (``force_noise`` x the peak, over the whole record: the pre-trigger sees it) and on the responses
    (``resp_noise`` x each channel's RMS)."""
    td, _, _ = _hits(FS, N, AMPS)
    resp = {}
    for c in channels:
        x = td.responses[c]
        resp[c] = x + resp_noise * np.sqrt(np.mean(x[0] ** 2)) * rng.normal(size=x.shape)
    return TimeData(fs=FS, force=td.force + force_noise * F0 * rng.normal(size=td.force.shape), responses=resp,
                    quantities={c: "displacement" for c in resp})


def _mc(rng, force_noise, resp_noise, reps=150):
    """Per-line variance of each of Re H, Im H over ``reps`` records, and the means of the estimator's
    ``noise_var`` and ``noise_var_channel``."""
    Hs, nv, nc = [], [], []
    for _ in range(reps):
        est = estimate_frf(_one_channel(rng, force_noise, resp_noise), ImpactWindow())
        Hs.append(est.H[0])
        nv.append(est.noise_var[0])
        nc.append(est.noise_var_channel[0])
    H = np.array(Hs)
    var = 0.5 * (np.var(H.real, axis=0, ddof=1) + np.var(H.imag, axis=0, ddof=1))
    return est.freq, var, np.mean(nv, axis=0), np.mean(nc, axis=0)


def test_one_channel_noise_matches_monte_carlo():
    """Against 120 records each (additive white noise: 1.2 % of the peak on the force, 1 % of the
    RMS on the response): with response noise alone the channel estimate is the actual variance of H
    (median ratio over 10-250 Hz within 0.9-1.1; the Monte-Carlo variance's own error is
    sqrt(2 / 240) = 9 % per line, less in a median). The force part follows |H|^2: it dominates near
    the resonances (on ~1 line in 5 here). On the lines where it is above the response part, with
    both noises, the whole scatter ``noise_var`` counts it (median above 2 times the response part's
    variance: what the nuisance gain then takes up a second time; measured 4.7) and at most 30 % of
    that excess stays in ``noise_var_channel`` (measured 15 %: the pre-trigger's few windows make the
    force part's estimate noisy, and c / (c + p) is convex in it). With force noise alone (no channel
    noise at all, the estimator's worst case) at most 40 % of the force part stays in (measured 31 %:
    the floor and the local mean's scatter)."""
    rng = np.random.default_rng(7)
    fn, rn, reps = 0.012, 0.01, 120
    f, var_n, _, nc_n = _mc(rng, 0.0, rn, reps)
    band = (f > 10) & (f < 250)
    assert 0.9 < np.median(nc_n[band] / var_n[band]) < 1.1
    _, var_f, nv_f, nc_f = _mc(rng, fn, 0.0, reps)
    assert 0.8 < np.median(nv_f[band] / var_f[band]) < 1.25
    assert np.median(nc_f[band] / var_f[band]) < 0.4
    dom = band & (var_f > var_n)
    assert dom.sum() > 20
    _, _, nv_b, nc_b = _mc(rng, fn, rn, reps)
    over_all = np.median(nv_b[dom] / var_n[dom]) - 1.0  # the force part in the whole scatter (measured 3.7)
    over_ch = np.median(nc_b[dom] / var_n[dom]) - 1.0  # what of it stays in the channel estimate (0.54)
    assert over_all > 2.0
    assert 0.0 < over_ch < 0.3 * over_all
    assert 0.9 < np.median(nc_b[band & ~dom] / var_n[band & ~dom]) < 1.15


@pytest.mark.parametrize("tau", [None, 0.25])
def test_multi_channel_runs_unchanged(tau):
    """Two and three channels: the one-channel estimate does not touch them (every array equal bit
    for bit with it switched off); one channel with it off has no channel noise, as before."""
    rng = np.random.default_rng(2)
    for chans in (("s0", "s1"), ("s0", "s1", "s2")):
        td = _one_channel(rng, 0.004, 0.01, chans)
        on = estimate_frf(td, ImpactWindow(exp_tau_s=tau))
        try:
            FRF.ONE_CHANNEL_FORCE_NOISE = False
            off = estimate_frf(td, ImpactWindow(exp_tau_s=tau))
        finally:
            FRF.ONE_CHANNEL_FORCE_NOISE = True
        for k in ("H", "noise_var", "noise_var_channel", "noise_var_coherence", "coherence"):
            assert np.array_equal(getattr(on, k), getattr(off, k)), k
    td = _one_channel(rng, 0.004, 0.01)
    try:
        FRF.ONE_CHANNEL_FORCE_NOISE = False
        assert estimate_frf(td, ImpactWindow()).noise_var_channel is None
    finally:
        FRF.ONE_CHANNEL_FORCE_NOISE = True
    assert estimate_frf(td, ImpactWindow()).noise_var_channel is not None
