"""Nuisance terms of an FRF run (mew.diagnose.nuisance) and the pooled-dof count (mew.diagnose.noise):
a common gain error and upper residuals are profiled out exactly, a shifted mode is not."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from mew.diagnose.data import Channel
from mew.diagnose.noise import NoiseModel, expected_chi2_per_component, independent_lines
from mew.diagnose.nuisance import CHANNEL_GAIN_PRIOR, GAIN_DEGREE, channel_gains, whitened_residual

F_HZ = np.array([40.0, 95.0, 160.0, 210.0])
ZETA = 0.02


def _modal(freq, f_modes, phi):
    s = 2j * np.pi * freq
    H = np.zeros((phi.shape[0], len(freq)), dtype=complex)
    for k, fm in enumerate(f_modes):
        w = 2 * np.pi * fm
        H += phi[:, k:k + 1] * (s ** 2 / (w ** 2 + 2 * ZETA * w * s + s ** 2))[None, :]  # accelerance
    return H


def _obs(H, sigma):
    freq = np.arange(5.0, 230.0, 0.5)
    ch = [Channel(f"a{i}", 30.0 * i, "radial", "acceleration", "ring") for i in range(H.shape[0])]
    return SimpleNamespace(freq=freq, H=H, sigma=sigma, sigma_channel=None, channels=ch, exp_tau_s=None, hits=3,
                           noise=NoiseModel(sigma, np.inf, "known"))


def test_gain_error_and_upper_residual_are_profiled_out_a_shift_is_not():
    rng = np.random.default_rng(0)
    freq = np.arange(5.0, 230.0, 0.5)
    phi = rng.normal(size=(8, len(F_HZ)))
    Hm = _modal(freq, F_HZ, phi)
    x = (freq - freq.mean()) / (np.ptp(freq) / 2)
    gain = 0.004 + 0.003j - 0.002 * x + 0.001j * x ** 2  # 0.2-0.5 %: force-channel noise in a run
    s = 2j * np.pi * freq
    upper = rng.normal(size=(8, 1)) * 1e-6 * s[None, :] ** 2  # truncated harmonics' static response
    sigma = 0.01 * np.sqrt(np.mean(np.abs(Hm) ** 2, axis=1, keepdims=True)) * np.ones_like(freq)[None, :]
    noise = sigma * (rng.normal(size=Hm.shape) + 1j * rng.normal(size=Hm.shape))
    a_true = 0.01 * rng.normal(size=8)  # sensor calibration errors: real, flat, 1 % (the FE generator's)
    o = _obs((1 + gain)[None, :] * (1 + a_true)[:, None] * Hm + upper + noise, sigma)
    r_plain, p0, _, _ = whitened_residual(o, Hm, profile=False)
    r, p, g, prior = whitened_residual(o, Hm)
    n = 2 * r.size
    # common gain (Re, Im per degree) + one real gain and one upper residual per channel (changed
    # deliberately with the channel gains: was 2 (deg + 1) + 8)
    assert p0 == 0 and p == 2 * (GAIN_DEGREE + 1) + 2 * 8
    # the channel gains are recovered to ~0.1 %: what the common gain's real part leaves, the
    # (1 + g)(1 + a) cross term and the noise (|H| / sigma ~ 100 over 450 lines: std ~ 3e-4)
    a_fit = channel_gains(o, Hm)
    a_rel = a_true - a_true.mean()
    assert np.max(np.abs((a_fit - a_fit.mean()) - a_rel)) < 1.5e-3
    # without the nuisance: chi2/dof far above 1; with it: noise (chi2 of n - p dof: +-3 sigma is
    # +-3 sqrt(2 / n) ~ 0.04)
    assert np.sum(np.abs(r_plain) ** 2) / n > 3
    assert abs(np.sum(np.abs(r) ** 2) / (n - p) - 1) < 0.05
    # the gain error itself is recovered only roughly: below the first mode an accelerance is
    # ~ s^2 / omega_n^2, collinear with the upper residuals (measured: mean error 0.08 of |gain|)
    assert np.mean(np.abs(g - gain)) < 0.3 * np.mean(np.abs(gain))
    # a mode 0.5 half-power bandwidths off (the benchmark's milder shift) stays visible
    shifted = _modal(freq, F_HZ * np.array([1, 1 + ZETA, 1, 1]), phi)
    o2 = _obs(shifted + noise, sigma)
    r2, p2, _, _ = whitened_residual(o2, Hm)
    assert np.sum(np.abs(r2) ** 2) / (n - p2) > 1.5


def test_a_channel_gain_cannot_take_up_one_mode_changed_at_one_sensor():
    """A mode-shape change (one mode's share at one sensor up 10 %: what a local defect or a mass
    does) is not flat across the modes, so the channel's real gain leaves it: its chi2 stays far
    above the noise. A flat 3 % scale of that channel (a gain error beyond the prior) is taken up."""
    rng = np.random.default_rng(3)
    freq = np.arange(5.0, 230.0, 0.5)
    phi = rng.normal(size=(8, len(F_HZ)))
    Hm = _modal(freq, F_HZ, phi)
    sigma = 0.01 * np.sqrt(np.mean(np.abs(Hm) ** 2, axis=1, keepdims=True)) * np.ones_like(freq)[None, :]
    noise = sigma * (rng.normal(size=Hm.shape) + 1j * rng.normal(size=Hm.shape))
    phi2 = phi.copy()
    phi2[3, 1] *= 1.10
    o = _obs(_modal(freq, F_HZ, phi2) + noise, sigma)
    r, p, _, _ = whitened_residual(o, Hm)
    chi2_ch3 = np.sum(np.abs(r[3]) ** 2) / (2 * r.shape[1])
    assert chi2_ch3 > 3.0  # a white-noise channel: 1 +- 0.15 (3 sigma over 900 components)
    scaled = Hm.copy()
    scaled[3] *= 1.0 + 1.5 * CHANNEL_GAIN_PRIOR
    o2 = _obs(scaled + noise, sigma)
    r2, p2, _, _ = whitened_residual(o2, Hm)
    assert abs(np.sum(np.abs(r2) ** 2) / (2 * r2.size - p2) - 1) < 0.06
    # the scale is shared between the common gain's real part and the channel's own gain (their
    # priors split it ~1:7 here); the channel's gain relative to the others recovers it
    a = channel_gains(o2, Hm)
    assert abs(a[3] - np.mean(np.delete(a, 3)) - 1.5 * CHANNEL_GAIN_PRIOR) < 1.5e-3


def test_independent_lines_of_an_exponentially_windowed_pool():
    # no window: the 2k+1 lines of the pool are independent
    assert independent_lines(4, None, 1.5) == 9
    # a window much longer than the record changes nothing
    assert abs(independent_lines(4, 1e6, 1.5) - 9) < 1e-3
    # tau = T / 4 (the diagnosis's window): 3.0 of 9, so 3 hits give nu = 12, an inflation of 1.2
    m = independent_lines(4, 1.5 / 4, 1.5)
    assert 2.9 < m < 3.2
    assert abs(expected_chi2_per_component(2 * 2 * m) - 1.2) < 0.02
    # monotone: a shorter window correlates more lines
    assert independent_lines(4, 1.5 / 8, 1.5) < m < independent_lines(4, 1.5 / 2, 1.5)


def _observations(effect, seed):
    import tempfile
    import warnings

    from mew.diagnose import synth as S
    from mew.diagnose.data import load_observations, read_recording_tolerant
    from mew.diagnose.engine import _band, _spec_from
    from mew.diagnose.evaluate import ModelSpec, model_modes
    from mew.params import WheelParams

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = tempfile.mkdtemp()
        path, truth = S.make_recording(d, effect, "milder", seed, duration=1.5, n_sensors=8)
        rec = read_recording_tolerant(path)
        spec0 = _spec_from(None)
        band = _band(rec, spec0, None)

        def peaks_for(run):
            return [(m.f_hz, max(m.zeta, 0.01) * m.f_hz) for m in model_modes(spec0, run.condition, f_max=band[1] * 1.1)
                    if m.kind != "hub"]

        obs = load_observations(rec, band, peaks_for)
    truth_spec = ModelSpec(WheelParams.from_dict(truth["params"]), tuple(truth["physics"]), spec0.options,
                           spec0.hub_dofs)
    return obs, spec0, truth_spec


def test_adequacy_is_calibrated_on_the_truth_and_sees_what_is_missing():
    """Time-history recordings from the benchmark's generator (3 hits, 1 % response noise, 0.2 %
    force noise, a 24-harmonic truth against 20-harmonic models): the exact truth is adequate; the
    REF baseline fitted to a recording with hysteretic damping (a 20 % damping-pattern change) is not.
    Measured: truth chi2/dof 0.95-1.09 against an upper band edge of ~1.12; the recalibrated
    baseline on the hysteretic recording ~2."""
    from mew.diagnose.adequacy import adequacy
    from mew.diagnose.engine import _grid_starts
    from mew.diagnose.fit import fit
    from mew.diagnose.hypotheses import baseline_free

    obs, spec0, truth = _observations(None, 1001)
    a = adequacy(truth, obs)
    assert not a["unexplained"] and 0.85 < a["chi2_per_dof"] < a["band"][1]
    assert a["noise"] == "channel noise" and max(a["gain_error"].values()) > 1e-3  # the force noise, profiled
    obs, spec0, truth = _observations("hysteretic_damping", 1000)
    assert not adequacy(truth, obs)["unexplained"]
    base = fit(spec0, baseline_free(spec0), obs, part="fit", max_nfev=24, starts=_grid_starts(spec0, []))
    assert adequacy(base.spec, obs)["unexplained"]


def test_fe_null_sits_in_the_noise_band_once_sensor_gains_are_profiled(monkeypatch):
    """A null recording of the independent FE generator (8 sensors, 1 s, 3 hits, 1 % coloured noise,
    1 % sensor gain errors): the recalibrated baseline's held-out chi2/dof is inside the plain 99 %
    band with the channel gains profiled, and 2.7 times its edge without them (measured; the FE
    nulls of benchmarks/adequacy.py: see the README). The fitted gains follow the generator's own
    (relative to their mean, the common part being the run's gain) to 0.2 %: a fraction of their 1 %
    spread, above the noise limit (1 % noise over ~400 lines: ~0.05 %) by what the recalibrated
    harmonic model leaves of the FE truth's mode shapes."""
    import tempfile
    import warnings

    from mew.diagnose import fe_synth as FS
    from mew.diagnose import nuisance
    from mew.diagnose.adequacy import adequacy
    from mew.diagnose.data import load_observations, read_recording_tolerant
    from mew.diagnose.engine import _band, _grid_starts, _spec_from, baseline_frf
    from mew.diagnose.evaluate import model_modes, predict_frf
    from mew.diagnose.fit import fit
    from mew.diagnose.hypotheses import baseline_free

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, truth = FS.make_fe_recording(tempfile.mkdtemp(), None, "milder", 5000, duration=1.0, n_sensors=8)
        rec = read_recording_tolerant(path)
        spec0 = _spec_from(None)
        band = _band(rec, spec0, None)
        peaks = lambda run: [(m.f_hz, max(m.zeta, 0.01) * m.f_hz)  # noqa: E731
                             for m in model_modes(spec0, run.condition, f_max=band[1] * 1.1) if m.kind != "hub"]
        obs = load_observations(rec, band, peaks, model_frf_for=baseline_frf(rec, spec0))
        base = fit(spec0, baseline_free(spec0), obs, part="fit", max_nfev=24, starts=_grid_starts(spec0, []))
    a = adequacy(base.spec, obs)
    assert not a["unexplained"] and a["chi2_per_dof"] < a["band"][1]
    true = np.asarray(truth["sensor_gains"]) - 1.0
    for o in obs.frf:  # the channels the data-quality screen kept (sensor a01 is truth index 0)
        g = channel_gains(o, predict_frf(base.spec, o))
        t = true[[int(c.name[1:]) - 1 for c in o.channels]]
        assert np.max(np.abs((g - g.mean()) - (t - t.mean()))) < 2e-3
    monkeypatch.setattr(nuisance, "CHANNEL_GAIN_PRIOR", 1e-9)
    a0 = adequacy(base.spec, obs)
    assert a0["unexplained"] and a0["chi2_per_dof"] > 2 * a0["band"][1]


def test_block_elimination_equals_the_dense_least_squares():
    """mew.diagnose.nuisance._solve_blocks (each channel's own columns eliminated channel by channel)
    gives the dense solve's profiled residual to 1e-12 relative and its coefficients to 1e-9 (both
    are column-scaled least squares of a cond ~1e2-1e3 problem: round-off ~1e-14 and ~1e-12; a wrong
    projection or a misplaced column is wrong at order 1), and the same rank; with displacement and
    velocity channels (other upper-residual powers), an exponential window, and the channel gains held
    at zero (runs with neither hits nor a file, i.e. shaker runs: prior 1e-9)."""
    from mew.diagnose import nuisance as N

    rng = np.random.default_rng(4)
    freq = np.arange(5.0, 230.0, 0.5)
    phi = rng.normal(size=(6, len(F_HZ)))
    Hm = _modal(freq, F_HZ, phi)
    sigma = 0.01 * np.sqrt(np.mean(np.abs(Hm) ** 2, axis=1, keepdims=True)) * np.ones_like(freq)[None, :]
    H = (1.003 + 0.002j) * Hm + sigma * (rng.normal(size=Hm.shape) + 1j * rng.normal(size=Hm.shape))
    for tau, quantities, hits in ((None, ["acceleration"] * 6, 3), (0.4, ["displacement", "velocity"] * 3, 3),
                                  (None, ["acceleration"] * 6, None)):
        o = _obs(H, sigma)
        o.exp_tau_s, o.hits = tau, hits
        o.channels = [Channel(f"a{i}", 30.0 * i, "radial", q, "ring") for i, q in enumerate(quantities)]
        d = (o.H - Hm) / sigma
        prior = N._prior_weights(6, N.channel_gain_prior(o))
        r1, b1, k1 = N._solve_dense(o, freq, Hm, sigma, d, prior)
        r2, b2, k2 = N._solve_blocks(o, freq, Hm, sigma, d, prior)
        assert k1 == k2 == 2 * (GAIN_DEGREE + 1) + 12
        assert np.linalg.norm(r2 - r1) < 1e-12 * np.linalg.norm(r1)
        assert np.max(np.abs(b2 - b1)) < 1e-9 * np.max(np.abs(b1))
