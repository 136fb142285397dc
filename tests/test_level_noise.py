"""The level-independent noise of a hard run (mew.diagnose.level_noise) against the present estimate.

1. Linear nulls of both generators (synth: harmonic truth, white noise; FE: curved-beam truth,
   coloured noise, 1 % sensor gain errors), 8 sensors, 2 hits per run: the hard run's exact residual
   (the noisy estimate minus the noise-free one of the same seed, the same windows) whitened as the
   adequacy test does (nuisance profiled, lag-correlation-corrected dof) has chi2/dof below the upper
   edge of its 99 % band (the side the adequacy flag tests) both with the run's own hit-to-hit scatter
   (the present estimate) and with the prediction from the soft run (measured: synth inside the band;
   FE 0.84 and 0.78 against a band 0.84-1.17: both over-estimate the FE noise slightly), and the two
   chi2 agree within 25 % (the chi2 ratio is ~ the inverse of the detection ratio, which spans
   0.83-1.19 on the FE nulls, at most 19 % off; the prediction carries the pre-trigger's sampling error,
   ~0.2 relative for two runs of 2 x 8 x ~90 samples of half-pink noise: module doc; the detection ratio
   measured 0.83-1.19 on 6 FE nulls and 0.85-1.08 on 19 harmonic-generator ones). The detection ratio stays below LEVEL_SCATTER_RATIO, so nothing is
   replaced on a null.
2. A tension-only FE recording (250 N pre-tension, 200 / 1500 N hits, its hardest hit slackens the
   hinges): the hard run's channel scatter is far above the prediction (ratio > 10; measured 43), the
   run is whitened by the prediction and its noise source says so (on the nulls above the same ratio
   is ~1, so the check can fail).
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

from mew.diagnose.data import load_observations, read_recording_tolerant
from mew.diagnose.fit import lag_correlation_factor
from mew.diagnose.level_noise import LEVEL_SCATTER_RATIO, predicted_variance, whiten_by_prediction
from mew.diagnose.noise import chi2_band
from mew.diagnose.nuisance import whitened_residual


def _obs(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_observations(read_recording_tolerant(path.parent), (5.0, 250.0))


def _chi2(o, H_true) -> tuple[float, tuple[float, float]]:
    """chi2/dof of the exact residual after the nuisance profiling and its 99 % band (as adequacy)."""
    r, k, _g, prior = whitened_residual(o, H_true)
    chi2 = float(np.sum(np.abs(r) ** 2) + np.sum(prior**2))
    dof = 2 * r.size + prior.size - k
    c = lag_correlation_factor([(r, o.freq, float(np.median(np.diff(o.freq))))])
    return chi2 / dof, chi2_band(max(int(dof / c), 1), 0.99)


def _pair(tmp_path, make):
    noisy, clean = _obs(make(tmp_path / "noisy", True)), _obs(make(tmp_path / "clean", False))
    return {o.run_id: o for o in noisy.frf}, {o.run_id: o for o in clean.frf}


def _synth(out, noisy):
    from mew.diagnose.synth import make_recording

    kw = {} if noisy else {"noise": 0.0, "force_noise": 0.0}
    return make_recording(out, None, "milder", 3, n_sensors=8, duration=1.0, hits=2, **kw)[0]


def _fe(out, noisy):
    from mew.diagnose.fe_synth import make_fe_recording

    kw = {} if noisy else {"noise": 0.0, "force_noise": 0.0}
    return make_fe_recording(out, None, "milder", 0, n_sensors=8, duration=1.0, hits=2, n_elements=24,
                             soft_n=200.0, **kw)[0]


@pytest.mark.parametrize("make", [_synth, _fe], ids=["synth", "fe"])
def test_prediction_agrees_with_scatter_on_linear_null(tmp_path, make):
    runs, clean = _pair(tmp_path, make)
    hard, soft = runs["hard"], runs["soft"]
    assert hard.level_scatter is not None and not hard.level_scatter.applied
    assert hard.level_scatter.ratio < LEVEL_SCATTER_RATIO
    assert np.array_equal(clean["hard"].full.freq, hard.full.freq)
    H_true = clean["hard"].full.H[:, np.searchsorted(clean["hard"].full.freq, hard.freq)]
    present, band = _chi2(hard, H_true)
    pred = copy.copy(hard)
    whiten_by_prediction(pred, soft)
    new, band_new = _chi2(pred, H_true)
    # the adequacy flag's side of the band; below it both over-estimate the noise a little (FE: 0.84 and 0.78
    # against a lower edge of 0.84, synth inside the band), which flags nothing
    assert present < band[1] and new < band_new[1]
    assert new > 0.5 * band_new[0]
    assert new == pytest.approx(present, rel=0.25)
    _, var_ch = predicted_variance(soft, hard)
    keep = np.searchsorted(hard.full.freq, hard.freq)
    ratio = np.exp(np.median(np.log(hard.sigma_channel**2 / var_ch[:, keep])))
    assert ratio == pytest.approx(hard.level_scatter.ratio, rel=1e-9)


def test_slack_recording_scatter_above_prediction(tmp_path):
    from benchmarks.slack_fe import fe_recording

    path, truth = fe_recording(tmp_path / "rec", 0, 250.0, n_elements=24)
    assert min(h["min_hinge_tension_n"] for r in truth["runs"] for h in r["hits"]) < 0  # it does slacken
    runs = {o.run_id: o for o in _obs(path).frf}
    ls = runs["hard"].level_scatter
    assert ls is not None and ls.applied and ls.ratio > 10.0
    assert "level-independent" in runs["hard"].noise.source
    assert runs["soft"].level_scatter is None  # the reference keeps its own scatter


def test_noise_weight_by_fft_equals_the_dft_at_the_lines():
    """noise_weight's force spectra by numpy's FFT (lines on the record's grid k fs / n, as estimate_frf
    returns them) against the explicit DFT sum_t x_t exp(-2 pi i f t / fs) at the same lines (the route
    it keeps for lines off the grid): equal to 1e-9 relative (both are the same sum; the DFT's own
    round-off in exp of arguments up to 2 pi n is ~1e-11). Off the grid (half a line) the DFT route is
    taken and the weight differs from the on-grid one by far more, so the comparison can fail."""
    from types import SimpleNamespace

    from mew.diagnose import level_noise as LN

    rng = np.random.default_rng(7)
    fs, n = 2048.0, 3072
    force = 0.01 * rng.standard_normal((3, n))
    for k in range(3):
        force[k, 200 + 9 * k: 211 + 9 * k] += np.hanning(11) * (100.0 + 60.0 * k)
    hits = SimpleNamespace(force=force, fs=fs, pre_var=np.array([1.0, 2.0, 1.5]))
    freq = np.fft.rfftfreq(n, 1 / fs)[1:700]
    assert LN._fft_lines(freq, n, fs) is not None and LN._fft_lines(freq + 0.5 * fs / n, n, fs) is None
    t = np.arange(n) / fs
    E = np.exp(-2j * np.pi * np.outer(t, freq))
    F2 = []
    for f in force:
        w = LN.force_window(f, fs) * LN.exponential_window(n, fs, 0.375, int(np.argmax(np.abs(f))) / fs)
        F2.append(np.abs((f * w) @ E) ** 2)
    F2 = np.array(F2)
    dft = np.sum(hits.pre_var[:, None] * F2, axis=0) / np.sum(F2, axis=0) ** 2
    fft = LN.noise_weight(hits, freq, 0.375)
    assert np.max(np.abs(fft / dft - 1)) < 1e-9
    off = LN.noise_weight(hits, freq + 0.5 * fs / n, 0.375)
    assert np.max(np.abs(off / dft - 1)) > 1e-3
