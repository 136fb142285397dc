"""FRF estimation from simulated hammer tests: a 3-DOF modal system hit by a half-sine force pulse,
responses computed in closed form (no time-stepping error)."""

from __future__ import annotations

import numpy as np
import pytest

from mew.errors import MewInputError
from mew.io.frf import (
    ImpactWindow,
    convert_frf,
    estimate_frf,
    force_window,
    frf_as_quantity,
    remove_window_damping,
    window_damping,
)
from mew.io.types import TimeData

F_HZ = np.array([40.0, 95.0, 160.0])
ZETA = np.array([0.02, 0.015, 0.01])
PHI = np.array([[1.0, 0.8, 0.5], [0.7, -0.6, 1.0], [0.3, 1.0, -0.9]])  # (sensors, modes), hit at sensor 0
T_HIT, T_PULSE, F0 = 0.05, 0.004, 100.0  # pulse start [s], half-sine duration [s], peak force [N]


def modal_poles_residues(f_hz, zeta, phi, phi_exc):
    """Poles [rad/s] and displacement residues of unit-modal-mass modes: H = sum A/(iw - s) + c.c."""
    w = 2 * np.pi * np.asarray(f_hz)
    wd = w * np.sqrt(1 - np.asarray(zeta) ** 2)
    s = -np.asarray(zeta) * w + 1j * wd
    return s, phi * phi_exc[None, :] / (2j * wd)[None, :]


def analytic_frf(freq, s, A, shift=0.0):
    """Receptance [m/N]; ``shift`` [1/s] moves every pole left (an exponential window exp(-t/tau), 1/tau)."""
    iw = 2j * np.pi * np.asarray(freq)[None, :, None]
    sp = s - shift
    return np.sum(A[:, None, :] / (iw - sp) + np.conj(A)[:, None, :] / (iw - np.conj(sp)), axis=2)


def halfsine_hit(t, s, A):
    """Force F0 sin(pi (t - T_HIT)/T_PULSE) on [T_HIT, T_HIT + T_PULSE] and the exact displacement
    response: x = sum_r 2 Re[A_r int e^{s_r (t - u)} f(u) du], integrated in closed form."""
    tp = t - T_HIT
    a = np.pi / T_PULSE
    T = np.clip(tp, 0.0, T_PULSE)
    f = np.where((tp >= 0) & (tp <= T_PULSE), F0 * np.sin(a * T), 0.0)
    x = np.zeros((A.shape[0], len(t)))
    for r, sr in enumerate(s):
        def part(b, sr=sr):
            return np.exp(sr * tp) * (np.exp((1j * b - sr) * T) - 1) / (1j * b - sr)
        conv = np.where(tp >= 0, F0 * (part(a) - part(-a)) / 2j, 0.0)
        x += 2 * np.real(A[:, r][:, None] * conv[None, :])
    return f, x


def _hits(fs, n, amps, noise_rel=0.0, rng=None, noise_with_hit=False):
    """Hits of amplitudes ``amps``; noise ``noise_rel`` of each channel's unit-hit RMS, or with
    ``noise_with_hit`` of each hit's own RMS (a noise that grows with the hit)."""
    s, A = modal_poles_residues(F_HZ, ZETA, PHI, PHI[0])
    t = np.arange(n) / fs
    f, x = halfsine_hit(t, s, A)
    sig = noise_rel * np.sqrt(np.mean(x ** 2, axis=1))
    scale = np.asarray(amps, float)[:, None] if noise_with_hit else 1.0
    resp = {}
    for i in range(3):
        r = np.asarray(amps)[:, None] * x[i][None, :]
        if noise_rel:
            r = r + sig[i] * scale * rng.normal(size=r.shape)
        resp[f"s{i}"] = r
    td = TimeData(fs=fs, force=np.asarray(amps)[:, None] * f[None, :], responses=resp,
                  quantities={k: "displacement" for k in resp})
    return td, s, A


def _near_resonances(freq, zeta_eff):
    """Lines within 3 half-power half-bandwidths (3 zeta f) of each resonance."""
    return [np.abs(freq - fr) < 3 * z * fr for fr, z in zip(F_HZ, zeta_eff)]


@pytest.mark.parametrize("tau", [None, 0.2])
def test_h1_matches_analytic_frf_near_resonances(tau):
    # 2 s at 2048 Hz (df = 0.5 Hz, 3+ lines per half-power band); the slowest mode decays to 5e-5
    td, s, A = _hits(2048.0, 4096, amps=[1.0, 0.7, 1.3])
    est = estimate_frf(td, ImpactWindow(exp_tau_s=tau))
    shift = 0.0 if tau is None else 1.0 / tau
    Ht = analytic_frf(est.freq, s, A, shift=shift)  # the windowed system when tau is set
    zeta_eff = ZETA + (0 if tau is None else window_damping(F_HZ, tau))
    errs = [np.max(np.abs(est.H[:, m] - Ht[:, m]) / np.abs(Ht[:, m])) for m in _near_resonances(est.freq, zeta_eff)]
    # measured 0.29-0.51 %: the residue is aliasing of the (not band-limited) sampled half-sine pulse,
    # |F(f +- fs)| / |F(f)| ~ 0.2-0.4 % for a 4 ms pulse at 2048 Hz; the 1 % bound leaves room for it
    assert max(errs) < 0.01
    assert est.exp_tau_s == tau and est.n_hits == 3
    np.testing.assert_allclose(est.coherence, 1.0, atol=1e-9)  # noise-free: coherence 1 on every line
    assert est.freq[0] == pytest.approx(0.5)  # the 0 Hz line (destroyed by pyFRF's detrend) is dropped


def test_window_damping_and_its_removal():
    tau = 0.2
    assert window_damping(40.0, tau) == pytest.approx(1 / (0.2 * 2 * np.pi * 40.0))
    w = 2 * np.pi * F_HZ
    s = -ZETA * w + 1j * w * np.sqrt(1 - ZETA ** 2) - 1 / tau  # the windowed poles
    f_w, z_w = np.abs(s) / (2 * np.pi), -s.real / np.abs(s)
    np.testing.assert_allclose(z_w, ZETA + window_damping(F_HZ, tau), rtol=2e-3)  # small-damping form
    f0, z0 = remove_window_damping(f_w, z_w, tau)
    np.testing.assert_allclose(f0, F_HZ, rtol=1e-12)  # exact inversion
    np.testing.assert_allclose(z0, ZETA, rtol=1e-10)


@pytest.mark.parametrize("noise_with_hit", [False, True])
def test_noise_model_matches_actual_scatter(noise_with_hit):
    """40 repeats of a 6-hit test with 2 % response noise: the per-line variance the estimator
    reports against the variance actually seen across the repeats, around the noise-free estimate.
    Also with a noise that grows with the hit (pre-trigger noise scales, mew.io.frf.hit_noise_scales):
    measured 1.011 and 0.997; assuming equal noise reports 0.797 in the second case (amplitudes
    0.6-1.4), outside the +-15 % bound."""
    rng = np.random.default_rng(1)
    amps = rng.uniform(0.6, 1.4, 6)  # unequal hits: the weighted scatter formula is exercised
    tau = 0.25
    clean, _, _ = _hits(1024.0, 1024, amps)
    H0 = estimate_frf(clean, ImpactWindow(exp_tau_s=tau)).H
    Hs, V, Vc, C = [], [], [], []
    for _ in range(40):
        td, _, _ = _hits(1024.0, 1024, amps, noise_rel=0.02, rng=rng, noise_with_hit=noise_with_hit)
        est = estimate_frf(td, ImpactWindow(exp_tau_s=tau))
        Hs.append(est.H)
        V.append(est.noise_var)
        Vc.append(est.noise_var_coherence)
        C.append(est.coherence)
    Hs, V, Vc, C = map(np.array, (Hs, V, Vc, C))
    band = (est.freq > 20) & (est.freq < 250)
    actual = np.mean(np.abs(Hs - H0) ** 2, axis=0)[:, band] / 2  # per-component variance
    ratio = np.mean(V.mean(axis=0)[:, band]) / np.mean(actual)
    # measured 1.009. Each line's actual variance has 2 x 40 degrees of freedom and ~300 lines x 3
    # sensors are pooled (neighbouring lines correlated through the windows): the pooled ratio
    # scatters by a few %, so +-15 % is a safe bound that still catches a factor-2 error
    assert 0.85 < ratio < 1.15
    # the coherence form is tied to the equal-noise scatter form: (n - 1)/n of it for H1 with one
    # input, exactly; the hit noise scales move the scatter form by their weighted spread only
    # (equal hits: scales shrunk to exactly 1 in half the repeats, within 10 % in all)
    tie = np.median(Vc / (V * 5 / 6), axis=(1, 2))
    if noise_with_hit:
        assert np.all(np.abs(tie - 1) < 0.3) and np.median(tie) < 0.95
    else:
        assert np.mean(np.abs(tie - 1) < 1e-6) >= 0.4 and np.all(np.abs(tie - 1) < 0.1)
    assert C[:, :, band].mean() < 0.99  # noise lowers the coherence ...
    assert C[:, :, band].mean() > 0.8   # ... but it stays high on average


def test_channel_noise_excludes_what_all_channels_share():
    """Force-channel noise (inside the pulse) scales every FRF of a hit alike: it is in the hit
    scatter but not in ``noise_var_channel``; independent response noise is in both (to the
    leverage-corrected sampling error)."""
    rng = np.random.default_rng(3)
    amps = np.array([1.0, 0.9, 1.1, 1.05])
    td, _, _ = _hits(1024.0, 1024, amps)
    t = np.arange(1024) / 1024.0
    pulse = (t >= T_HIT) & (t <= T_HIT + T_PULSE)
    forced = TimeData(fs=td.fs, force=td.force + 0.01 * F0 * rng.normal(size=td.force.shape) * pulse[None, :],
                      responses=td.responses, quantities=td.quantities)
    est = estimate_frf(forced, ImpactWindow(exp_tau_s=0.25))
    band = (est.freq > 20) & (est.freq < 250)
    # common part only: the channel share is the least-squares leftover, ~1e-28 of the scatter
    assert np.max(est.noise_var_channel[:, band] / est.noise_var[:, band]) < 1e-12
    noisy, _, _ = _hits(1024.0, 1024, amps, noise_rel=0.02, rng=rng)
    est = estimate_frf(noisy, ImpactWindow(exp_tau_s=0.25))
    ratio = np.mean(est.noise_var_channel[:, band]) / np.mean(est.noise_var[:, band])
    # 3 channels: removing the common part takes one of 3 complex dof per line and hit; the
    # leverage division restores it on average; measured 0.995 (0.89 with an unweighted common part)
    assert 0.85 < ratio < 1.15


def test_hit_noise_scales_from_the_pre_trigger():
    """Noise growing with the hit is seen in the pre-trigger; equal noise stays near 1 (shrunk)."""
    from mew.io.frf import hit_noise_scales

    rng = np.random.default_rng(4)
    amps = np.array([0.6, 1.0, 1.4])
    td, _, _ = _hits(2048.0, 4096, amps, noise_rel=0.02, rng=rng, noise_with_hit=True)
    X = np.stack([td.responses[k] for k in td.responses], axis=1)
    lam = hit_noise_scales(td.force, X)
    # ~90 pre-trigger samples x 3 channels per hit: variance ratios to ~10 %
    np.testing.assert_allclose(lam, amps ** 2 / np.mean(amps ** 2), rtol=0.25)
    td, _, _ = _hits(2048.0, 4096, np.ones(3), noise_rel=0.02, rng=rng)
    X = np.stack([td.responses[k] for k in td.responses], axis=1)
    assert np.all(np.abs(hit_noise_scales(td.force, X) - 1) < 0.1)
    assert np.all(hit_noise_scales(td.force[:, 95:], X[:, :, 95:]) == 1.0)  # pre-trigger too short


def test_single_hit_has_no_scatter_noise_estimate():
    td, _, _ = _hits(1024.0, 1024, amps=[1.0])
    est = estimate_frf(td, ImpactWindow(exp_tau_s=0.3), n_freq=256, f_max=300.0)
    assert est.noise_var is None and est.n_hits == 1
    assert est.freq[-1] <= 300.0 and est.freq[1] - est.freq[0] == pytest.approx(1024.0 / 512)


def test_force_window_shape():
    fs = 2048.0
    t = np.arange(512) / fs
    f = np.where((t > 0.05) & (t < 0.054), np.sin(np.pi * (t - 0.05) / 0.004), 0.0) + 0.01
    w = force_window(f, fs, width_s=0.01, taper_s=0.002)
    p = int(np.argmax(f))
    assert w[p] == 1.0 and w[0] == 0.0 and w[-1] == 0.0
    n_half = int(0.005 * fs)
    assert np.all(w[p - n_half + 1:p + n_half] == 1.0)
    ramp = w[p + n_half + 1:p + n_half + int(0.002 * fs)]
    assert np.all(np.diff(ramp) < 0) and 0 < ramp.min() < ramp.max() < 1  # cosine taper


def test_quantity_conversion():
    freq = np.array([0.0, 10.0, 100.0])
    H = np.array([1.0 + 0j, 2.0, 3.0])
    acc = convert_frf(H, freq, "displacement", "acceleration")
    np.testing.assert_allclose(acc, H * (2j * np.pi * freq) ** 2)
    back = convert_frf(acc, freq, "acceleration", "displacement")
    assert np.isnan(back[0]) and np.allclose(back[1:], H[1:])
    td, _, _ = _hits(1024.0, 1024, amps=[1.0, 1.1])
    est = estimate_frf(td, ImpactWindow(exp_tau_s=0.3))
    vel = frf_as_quantity(est, "velocity")
    w = 2 * np.pi * est.freq
    np.testing.assert_allclose(vel.H, est.H * 1j * w)
    np.testing.assert_allclose(vel.noise_var, est.noise_var * w ** 2)
    with pytest.raises(MewInputError, match="'jerk' is not one of"):
        convert_frf(H, freq, "jerk", "velocity")


def test_no_force_is_refused():
    td, _, _ = _hits(1024.0, 256, amps=[1.0])
    td.force = None
    with pytest.raises(MewInputError, match="no measured force"):
        estimate_frf(td)


def test_hammer_to_modes_with_window_correction():
    """Time histories -> H1 with an exponential window -> LSCF modes -> window damping removed:
    the true modal parameters come back."""
    from mew.io.modal import extract_modes

    rng = np.random.default_rng(7)
    tau = 0.2  # adds 1/(tau w): 0.020, 0.0084, 0.0050 to zeta = 0.02, 0.015, 0.01
    td, _, _ = _hits(1024.0, 2048, amps=[1.0, 0.8, 1.2, 0.9], noise_rel=0.005, rng=rng)
    frf = estimate_frf(td, ImpactWindow(exp_tau_s=tau))
    modes = extract_modes(frf, 20.0, 250.0, max_order=15)
    assert len(modes) == 3
    f_w = np.array([m.f_hz for m in modes])
    z_w = np.array([m.zeta for m in modes])
    np.testing.assert_allclose(z_w, ZETA + window_damping(F_HZ, tau), rtol=0.05)  # the windowed system
    f0, z0 = remove_window_damping(f_w, z_w, frf.exp_tau_s)
    np.testing.assert_allclose(f0, F_HZ, rtol=1e-3)
    # 5 % of the true damping: the window doubled mode 1's damping, so this asks for 2.5 % on the
    # windowed value there, well above the scatter left by 0.5 % noise over 4 hits
    np.testing.assert_allclose(z0, ZETA, rtol=0.05)
