"""FRF estimation from impact (hammer) time histories, with the noise model the diagnosis needs.

Windows (applied here, before the spectra):

- force window: 1 on a span centred on each hit's force peak, raised-cosine tapers either side, 0
  elsewhere; it removes the force channel's noise between hits;
- exponential window ``exp(-(t - t_peak)/tau)`` on the responses *and* the force. Applied to both
  it is exact: ``x w = (h e^{-t/tau}) * (f w)`` for any t, so the estimate is the FRF of the system
  whose impulse response is ``h(t) e^{-t/tau}``: every pole moves left by 1/tau, which adds
  ``1/(tau omega_n)`` to each damping ratio (undo it with :func:`remove_window_damping`).

Spectra and the H1 estimator averaged over hits come from pyFRF (``pyFRF.FRF`` with
``window='none'``). Our own windows are used instead of pyFRF's because pyFRF 1.5.0's 'force'
window is a rectangle from the start of the record (no taper, the hit must be at t = 0), and its
'exponential' window multiplies the FRF by an amplitude normalisation (N / sum(w)) meant for
stationary signals, which biases an impact FRF by a constant factor (~4.6 for 'exponential:0.01').
pyFRF only accepts an integer ``sampling_freq`` and it cancels in H1 and coherence (ratios of
spectra), so 1 is passed and the frequency axis is built here. pyFRF removes each record's mean
(detrend='constant') before the FFT, so the 0 Hz line carries no information and is dropped.

Noise model (per frequency line, per sensor), for noise on the responses (H1 is then unbiased):
``noise_var`` is the variance of each of Re H and Im H of the averaged estimate, from the
hit-to-hit scatter, weighted by the force spectra (least squares over hits):

    noise_var = sum_k |X_k - H F_k|^2 / (2 (n - 1) sum_k |F_k|^2)

which is ``var_k(H_k) / (2 n)`` (complex variance of the per-hit FRFs over n, halved) when all
hits have the same force spectrum. ``noise_var_coherence`` = (1 - g^2) / (2 n g^2) |H|^2 (Bendat &
Piersol). For H1 with one input the two are tied exactly: noise_var_coherence = (n - 1)/n *
noise_var (because sum |X_k|^2 - |H|^2 sum |F_k|^2 is the same residual), i.e. the coherence form
is biased low by (n - 1)/n; the scatter form is unbiased.

Unequal hits: the scatter formula above assumes the same noise variance in every hit. With a
variance lam_k sigma^2 in hit k (:func:`hit_noise_scales`, from the pre-trigger), E sum_k |X_k -
H F_k|^2 = sigma^2 b and Var(H) = sigma^2 a, with S = sum_k |F_k|^2, a = sum_k lam_k |F_k|^2 / S^2 and
b = sum_k lam_k (1 - |F_k|^2 / S); ``noise_var`` is the residual times a / (2 b) (equal to the formula
above when every lam_k = 1).

Channel noise and the common part. Noise on the FORCE channel (and anything else every response of a
hit shares: hammer tip, force-window leakage) enters every FRF of hit k as the same relative error,
X_k - H F_k ~ gamma_k H F_k, fully correlated across channels and smooth in frequency (the force
window is a few samples long). ``noise_var`` contains it (in expectation), but with n hits it is a
handful of random numbers, not independent line noise. ``noise_var_channel`` is the scatter left
after removing, per hit and line, the weighted least-squares common part gamma_k = sum_s w_s
conj(H_s) R_k,s / (F_k sum_s w_s |H_s|^2), w_s = 1 / the channel's noise level: the independent
channel noise, each channel's share divided by 1 - h_s (h_s = w_s |H_s|^2 / sum w |H|^2, its leverage
in the common part, clipped at 0.9) so that it stays unbiased.
The diagnosis whitens its residuals by it and fits the common part as a nuisance gain
(:mod:`mew.diagnose.nuisance`).

One channel (a roving-hammer run: one sensor, one hammer position). The common part cannot be
separated from the channel noise by comparing channels, but the nuisance gain still takes it up, so
whitening by ``noise_var`` counted the force channel's noise twice (one-sensor roving nulls sat at a
held-out chi2/dof of 0.66-0.81 against bands of 0.75-0.89). What the pre-trigger tells: the force
channel's ADDITIVE noise e(t) (electronic noise of the force sensor and its amplifier), stationary over
the record, is there on its own before the hit. The hit's force error inside the force window is
E_k = DFT(w_k e), w_k the hit's window (force window times the exponential window), so its power per
line P_k(f) = E |DFT(w_k e)|^2 is measured by laying the hit's own window over noise-only stretches
of the force pre-triggers (every hit's, their common level removed and the power that removal takes
put back; half-overlapping positions): this
holds for coloured noise too (the window sees the noise's own correlation over its few samples). A
hammer's variation in the SHAPE of the hit (tip, angle, double hits) is not noise for H1: the force
is measured, so a different shape is only a different F_k; what stays unseen is a force error that
follows the pulse (a gain that varies from hit to hit), which the pre-trigger cannot show, and which
is left in the channel noise (conservative). With R_k = N_k - H E_k, the scatter's expectation is
sum_k (v_N,k + |H|^2 P_k) (1 - |F_k|^2 / S), so the force part of ``noise_var`` is
|H|^2 sum_k P_k (1 - |F_k|^2 / S) times the same factor a / (2 b) (p, per line: it follows |H|^2).
The channel part c (v_N over the force spectrum: no |H|^2 in it, smooth in frequency) is the mean of
``noise_var`` - p over ``SHARE_LINES`` lines, weighted by 1 / (c + p)^2 (iterated: a line's scatter
is proportional to its expectation) and at least ``SHARE_FLOOR`` of the local scatter, and
``noise_var_channel`` = ``noise_var`` c / (c + p) per line: unbiased when c and p are, never negative
(a per-line difference of a 2 (n - 1)-dof estimate would often be).
Runs with two or more channels are unchanged (``ONE_CHANNEL_FORCE_NOISE`` switches the one-channel
estimate off).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mew.errors import MewInputError
from mew.io.types import QUANTITY_ORDER, FrfData, TimeData

#: one-channel runs: take the force channel's noise, measured on the pre-trigger, out of the channel
#: noise (module doc, "One channel"); False leaves ``noise_var_channel`` None for them as before
ONE_CHANNEL_FORCE_NOISE = True
#: lines of the local mean of the channel part (smooth in frequency) in a one-channel run
SHARE_LINES = 41
#: smallest channel part kept, relative to the local mean of the whole scatter
SHARE_FLOOR = 0.02


@dataclass(frozen=True)
class ImpactWindow:
    """Windows for impact testing (all times in s).

    ``force_width_s``: length of the flat part of the force window, centred on the force peak;
    None: 3 times the pulse duration (where |f| > 5 % of its peak), at least 8 samples.
    ``force_taper_s``: raised-cosine taper on each side; None: a quarter of the flat width.
    ``exp_tau_s``: exponential window time constant on all channels; None: no exponential window.
    ``use_force_window``: False leaves the force as recorded.
    """

    force_width_s: float | None = None
    force_taper_s: float | None = None
    exp_tau_s: float | None = None
    use_force_window: bool = True


def _pulse_duration(f: np.ndarray, p: int) -> int:
    """Samples around peak ``p`` where |f| stays above 5 % of the peak."""
    a = np.abs(f)
    thr = 0.05 * a[p]
    lo = p
    while lo > 0 and a[lo - 1] > thr:
        lo -= 1
    hi = p
    while hi < len(a) - 1 and a[hi + 1] > thr:
        hi += 1
    return hi - lo + 1


def force_window(force: np.ndarray, fs: float, width_s: float | None = None,
                 taper_s: float | None = None) -> np.ndarray:
    """Force window for one record ``force`` (samples) at ``fs`` [Hz]: 1 on ``width_s`` [s] centred
    on the peak of |force|, raised-cosine tapers of ``taper_s`` [s] each side, 0 elsewhere."""
    n = len(force)
    p = int(np.argmax(np.abs(force)))
    w_flat = (max(3 * _pulse_duration(force, p), 8) if width_s is None else max(int(round(width_s * fs)), 1))
    n_tap = int(round(w_flat / 4)) if taper_s is None else max(int(round(taper_s * fs)), 0)
    t = np.arange(n) - p
    half = w_flat / 2.0
    w = np.zeros(n)
    w[np.abs(t) <= half] = 1.0
    if n_tap > 0:
        d = np.abs(t) - half
        m = (d > 0) & (d < n_tap)
        w[m] = 0.5 * (1.0 + np.cos(np.pi * d[m] / n_tap))
    return w


def exponential_window(n: int, fs: float, tau_s: float, t_ref_s: float) -> np.ndarray:
    """exp(-(t - t_ref)/tau) on ``n`` samples at ``fs`` [Hz] (t = 0 at the first sample)."""
    t = np.arange(n) / fs
    return np.exp(-(t - t_ref_s) / tau_s)


def window_damping(f_hz: float | np.ndarray, tau_s: float) -> float | np.ndarray:
    """Damping ratio [-] an exponential window of time constant ``tau_s`` [s] adds to a mode at
    ``f_hz`` [Hz]: 1/(tau omega_n) (small-damping form; see remove_window_damping for the exact)."""
    return 1.0 / (tau_s * 2.0 * np.pi * np.asarray(f_hz, dtype=float))


def remove_window_damping(f_hz: float | np.ndarray, zeta: float | np.ndarray, tau_s: float | None
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Undo an exponential window: the identified pole s = -zeta w + i w sqrt(1 - zeta^2) is moved
    right by 1/tau (exact: the window shifts the real part, not the damped frequency).
    Returns (f_hz, zeta) of the unwindowed system; unchanged when ``tau_s`` is None."""
    f = np.asarray(f_hz, dtype=float)
    z = np.asarray(zeta, dtype=float)
    if tau_s is None:
        return f.copy(), z.copy()
    w = 2 * np.pi * f
    sigma = z * w - 1.0 / tau_s
    wd = w * np.sqrt(np.clip(1 - z ** 2, 0.0, None))
    wn = np.hypot(sigma, wd)
    return wn / (2 * np.pi), sigma / wn


def convert_frf(H: np.ndarray, freq: np.ndarray, from_quantity: str, to_quantity: str) -> np.ndarray:
    """Convert an FRF between displacement, velocity and acceleration: multiply by (i omega)^k with
    k = order(to) - order(from), omega = 2 pi freq [rad/s]. Lines at 0 Hz become NaN when k < 0."""
    for q in (from_quantity, to_quantity):
        if q not in QUANTITY_ORDER:
            raise MewInputError(f"{q!r} is not one of {', '.join(QUANTITY_ORDER)}", where="quantity")
    k = QUANTITY_ORDER[to_quantity] - QUANTITY_ORDER[from_quantity]
    iw = 1j * 2 * np.pi * np.asarray(freq, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        fac = iw ** k
    if k < 0:
        fac = np.where(iw == 0, np.nan, fac)
    return np.asarray(H) * fac


def frf_as_quantity(frf: FrfData, quantity: str) -> FrfData:
    """The same FRFs with every row converted to ``quantity``; noise variances scale by |omega|^(2k)."""
    if not frf.quantities:
        raise MewInputError("FRF rows have no quantities to convert from", where="frf.quantities")
    H = np.empty_like(frf.H)
    nv = None if frf.noise_var is None else np.empty_like(frf.noise_var)
    nvc = None if frf.noise_var_coherence is None else np.empty_like(frf.noise_var_coherence)
    nvch = None if frf.noise_var_channel is None else np.empty_like(frf.noise_var_channel)
    for i, q in enumerate(frf.quantities):
        H[i] = convert_frf(frf.H[i], frf.freq, q, quantity)
        g = np.abs(convert_frf(np.ones(len(frf.freq)), frf.freq, q, quantity)) ** 2
        if nv is not None:
            nv[i] = frf.noise_var[i] * g
        if nvc is not None:
            nvc[i] = frf.noise_var_coherence[i] * g
        if nvch is not None:
            nvch[i] = frf.noise_var_channel[i] * g
    return FrfData(freq=frf.freq.copy(), H=H, sensors=frf.sensors, quantities=(quantity,) * len(frf.sensors),
                   coherence=None if frf.coherence is None else frf.coherence.copy(), noise_var=nv,
                   noise_var_coherence=nvc, n_hits=frf.n_hits, exp_tau_s=frf.exp_tau_s,
                   node_coords=frf.node_coords, noise_var_channel=nvch, noise_dof=frf.noise_dof,
                   segment_window=frf.segment_window, n_averages=frf.n_averages)


def _spectra(force: np.ndarray, resp: np.ndarray, fft_len: int):
    """pyFRF object for hits ``force`` (hits, N) and ``resp`` (hits, n_resp, N)."""
    import pyFRF

    # sampling_freq=1: pyFRF wants an int, and it cancels in H1 and coherence (see module doc)
    return pyFRF.FRF(sampling_freq=1, exc=force, resp=resp, exc_type="f", resp_type="d", window="none",
                     fft_len=fft_len, frf_estimator="H1")


def _channel_noise(H: np.ndarray, U_k: list, sff_k: list, noise: np.ndarray) -> np.ndarray:
    """Sum over hits of |R_k - gamma_k H F_k|^2 / (1 - h), the residual not common to the channels
    (module doc, "Channel noise"). The common part gamma_k is fitted per hit and line by least squares
    weighted by each channel's noise level (1 / the median over lines of its whole scatter, so a
    noisy channel does not steer it); h_c = w_c |H_c|^2 / sum_j w_j |H_j|^2 is channel c's leverage,
    and dividing by 1 - h_c (clipped at 0.9) keeps the sum unbiased for that channel's noise."""
    med = np.median(noise, axis=1)
    w = 1.0 / np.where(med > 0, med, np.max(med) if np.max(med) > 0 else 1.0)
    wh2 = w[:, None] * np.abs(H) ** 2
    tot = np.sum(wh2, axis=0)
    lev = wh2 / np.where(tot > 0, tot, 1.0)
    out = np.zeros(H.shape)
    for U, s_ff in zip(U_k, sff_k):
        with np.errstate(divide="ignore", invalid="ignore"):
            gam = np.sum(w[:, None] * np.conj(H) * U, axis=0) / (s_ff * tot)
        gam = np.where(np.isfinite(gam), gam, 0.0)
        out += np.abs(U - gam[None, :] * H * s_ff[None, :]) ** 2 / np.where(s_ff > 0, s_ff, 1.0)[None, :]
    return out / np.clip(1.0 - lev, 0.1, 1.0)


def _one_channel_noise(H: np.ndarray, noise: np.ndarray, F: np.ndarray, F_raw: np.ndarray, W: np.ndarray,
                       sff_k: list, sff: np.ndarray, ratio: np.ndarray, fft_len: int) -> np.ndarray | None:
    """``noise_var_channel`` of a one-channel run: ``noise`` less its force-noise part (module doc,
    "One channel"); None when the pre-trigger cannot measure the force noise."""
    from scipy.ndimage import uniform_filter1d

    P = force_noise_power(F_raw, W, fft_len)
    if P is None:
        return None
    Fw = np.fft.rfft(F - F.mean(axis=1, keepdims=True), n=fft_len, axis=1)  # as pyFRF (mean removed)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(np.abs(Fw) > 0, P / np.abs(Fw) ** 2, 0.0)  # relative force-noise power per hit and line
    resid_f = np.abs(H[0]) ** 2 * sum(rel[k] * sff_k[k] * (1.0 - sff_k[k] / sff) for k in range(F.shape[0]))
    part = resid_f * ratio / 2
    # the channel part v_N / |F|^2-like is smooth in frequency (no |H|^2 in it): its local mean over
    # SHARE_LINES lines of noise - part; the force part follows |H|^2 and is kept per line
    floor = SHARE_FLOOR * uniform_filter1d(noise[0], SHARE_LINES, mode="nearest")
    chan = np.maximum(uniform_filter1d(noise[0] - part, SHARE_LINES, mode="nearest"), floor)
    d = noise[0] - part
    for _ in range(4):
        # weighted by 1 / (c + p)^2: a line's scatter is proportional to its expected value, so the
        # lines at a resonance (large p) would otherwise swamp the mean of their neighbours
        w = (floor / np.maximum(chan + part, floor)) ** 2  # scaled: no overflow
        with np.errstate(divide="ignore", invalid="ignore"):
            c = uniform_filter1d(w * d, SHARE_LINES, mode="nearest") / uniform_filter1d(w, SHARE_LINES, mode="nearest")
        chan = np.maximum(np.where(np.isfinite(c), c, 0.0), floor)
    with np.errstate(divide="ignore", invalid="ignore"):
        keep = np.where(chan + part > 0, chan / (chan + part), 1.0)
    return (noise[0] * keep)[None, :]


def hit_noise_scales(force: np.ndarray, resp: np.ndarray, min_samples: int = 16) -> np.ndarray:
    """Relative noise variance lam_k of each hit (mean 1) from the responses' pre-trigger samples.

    ``force`` (hits, N), ``resp`` (hits, channels, N), as recorded (before any window). The
    pre-trigger of hit k is everything before its force pulse (force peak minus 3 pulse lengths and
    8 samples); its variance summed over the channels measures the noise of that hit. Hits of
    different strength often differ in noise too (an amplifier range, noise relative to the signal),
    and the H1 average weights the hits by |F_k|^2, so equal noise cannot be assumed (with +-20 %
    hit amplitudes and noise proportional to the response, assuming it under-estimates the noise of
    the average by ~14 % for amplitudes 0.8, 1.0, 1.2; 20 % for 0.6-1.4, tests/test_io_frf.py). The scales are shrunk towards 1 by the share of their spread that
    the pre-trigger's sampling error explains. All ones (equal noise) when a pre-trigger is shorter than
    ``min_samples``, silent, or the scales spread by more than 100x (the pre-trigger holds signal)."""
    n_hits = force.shape[0]
    lam = np.ones(n_hits)
    if n_hits < 2:
        return lam
    v = np.empty(n_hits)
    n_pre = np.empty(n_hits)
    for k in range(n_hits):
        p = int(np.argmax(np.abs(force[k])))
        pre = p - 3 * _pulse_duration(force[k], p) - 8
        if pre < min_samples:
            return lam
        x = resp[k, :, :pre]
        v[k] = float(np.sum(np.var(x, axis=1)))
        n_pre[k] = pre * resp.shape[1]
    if not np.all(np.isfinite(v)) or np.min(v) <= 0 or np.max(v) > 100 * np.min(v):
        return lam
    raw = v / np.mean(v)
    # shrink towards equal noise by the share of the spread that sampling alone explains (a white
    # noise variance from m samples scatters by 2 / m relative): equal hits stay at 1
    spread = float(np.var(raw, ddof=1))
    sampling = float(np.mean(2.0 / n_pre))
    shrink = max(0.0, 1.0 - sampling / spread) if spread > 0 else 0.0
    return 1.0 + shrink * (raw - 1.0)


def force_noise_power(force_raw: np.ndarray, windows: np.ndarray, fft_len: int) -> np.ndarray | None:
    """Power per line P_k(f) of the force channel's additive noise after hit k's window, from the
    pre-triggers (module doc, "One channel"). ``force_raw`` (hits, N) as recorded, ``windows`` (hits,
    N) each hit's whole window (force window times the exponential window). Returns (hits, lines) in
    the units of |rfft(w f, fft_len)|^2, or None when a pre-trigger is shorter than the window."""
    n_hits, _ = force_raw.shape
    pres, supports = [], []
    for k in range(n_hits):
        p = int(np.argmax(np.abs(force_raw[k])))
        pres.append(p - 3 * _pulse_duration(force_raw[k], p) - 8)
        nz = np.flatnonzero(windows[k] > 0)
        if nz.size == 0:
            return None
        supports.append(windows[k, nz[0]:nz[-1] + 1])
    L = max(len(w) for w in supports)
    if min(pres) < L:
        return None
    pre_all = np.concatenate([force_raw[k, :pres[k]] for k in range(n_hits)])
    level = float(np.mean(pre_all))
    var_pre = float(np.var(pre_all))
    segs = [force_raw[k, j:j + L] - level for k in range(n_hits) for j in range(0, pres[k] - L + 1, max(L // 2, 1))]
    E = np.stack(segs)
    out = np.empty((n_hits, fft_len // 2 + 1))
    for k, w in enumerate(supports):
        out[k] = np.mean(np.abs(np.fft.rfft(E[:, : len(w)] * w[None, :], n=fft_len, axis=1)) ** 2, axis=0)
        # removing the level (the mean of M pre-trigger samples) takes sigma^2 |W(f)|^2 / M out of
        # E |DFT(w (e - level))|^2 for white noise: put it back (16 % at 0 Hz for 17-sample windows
        # and M = 99; to first order for coloured noise)
        out[k] += var_pre * np.abs(np.fft.rfft(w, n=fft_len)) ** 2 / pre_all.size
    return out


def estimate_frf(data: TimeData, window: ImpactWindow | None = ImpactWindow(), n_freq: int | None = None,
                 f_max: float | None = None) -> FrfData:
    """H1 FRFs [response unit per N] of every sensor from impact time histories, averaged over hits.

    ``window``: see ImpactWindow (None: no window at all). ``n_freq``: number of lines returned
    from df to fs/2 with df = fs / (2 n_freq): records are zero-padded or cut to 2 n_freq samples
    (cutting is harmless only if the (windowed) responses have decayed); None: df = fs / N.
    ``f_max`` [Hz]: drop lines above it. The 0 Hz line is not returned (module doc). Returns
    FrfData with coherence, ``noise_var`` (hit-to-hit scatter; None for one hit),
    ``noise_var_coherence`` and ``exp_tau_s``.
    """
    if data.force is None:
        raise MewInputError("the run has no measured force: FRFs need an excitation", where="time data")
    names = list(data.responses)
    F = np.asarray(data.force, dtype=float).copy()
    X = np.stack([np.asarray(data.responses[n], dtype=float) for n in names], axis=1)  # (hits, s, N)
    n_hits, n_s, N = X.shape
    if F.shape != (n_hits, N):
        raise MewInputError(f"force has shape {F.shape}, responses ({n_hits}, {N})", where="time data")
    lam = hit_noise_scales(F, X)
    F_raw = F.copy()
    W = np.ones_like(F)  # each hit's whole window on the force
    tau = None
    if window is not None:
        tau = window.exp_tau_s
        if tau is not None and not tau > 0:
            raise MewInputError(f"{tau!r} must be > 0", where="window.exp_tau_s")
        for k in range(n_hits):
            p = int(np.argmax(np.abs(F[k])))
            if window.use_force_window:
                fw = force_window(F[k], data.fs, window.force_width_s, window.force_taper_s)
                F[k] *= fw
                W[k] *= fw
            if tau is not None:
                w = exponential_window(N, data.fs, tau, p / data.fs)
                F[k] *= w
                X[k] *= w
                W[k] *= w
    fft_len = N if n_freq is None else 2 * int(n_freq)
    if fft_len < 4:
        raise MewInputError(f"{n_freq!r} is too small", where="n_freq")
    if fft_len % 2:
        fft_len += 1  # even length so that the last line is fs/2
    frf = _spectra(F, X, fft_len)
    H = frf.get_H1()[:, 0, :]
    coh = np.real(frf.get_coherence())
    freq = np.fft.rfftfreq(fft_len, 1.0 / data.fs)
    if np.any(frf.S_FF[0, 0, 1:].real <= 0):
        raise MewInputError("the force spectrum is zero on some lines (no hit in a record?)", where="force")
    noise = noise_ch = None
    if n_hits > 1:
        resid = np.zeros((n_s, len(freq)))
        sff = np.zeros(len(freq))
        sff_k: list[np.ndarray] = []
        U_k: list[np.ndarray] = []
        for k in range(n_hits):
            fk = _spectra(F[k:k + 1], X[k:k + 1], fft_len)
            s_ff = fk.S_FF[0, 0].real
            s_fx = fk.S_FX[0]  # (s, freq): X_k conj(F_k)
            s_xx = np.real(np.einsum("iif->if", fk.S_XX))
            resid += s_xx - 2 * np.real(np.conj(H) * s_fx) + np.abs(H) ** 2 * s_ff
            sff += s_ff
            sff_k.append(s_ff)
            U_k.append(s_fx - H * s_ff[None, :])  # R_k conj(F_k), R_k = X_k - H F_k
        # unbiased for hit noise variances lam_k sigma^2 (module doc): E resid = sigma^2 b, Var H = sigma^2 a
        a = np.zeros(len(freq))
        b = np.zeros(len(freq))
        for k in range(n_hits):
            a += lam[k] * sff_k[k]
            b += lam[k] * (1.0 - sff_k[k] / sff)
        a /= sff ** 2
        ratio = a / np.where(b > 0, b, np.inf)
        noise = np.clip(resid, 0.0, None) * ratio / 2
        if n_s > 1:
            noise_ch = _channel_noise(H, U_k, sff_k, noise) * ratio / 2
        elif ONE_CHANNEL_FORCE_NOISE and window is not None and window.use_force_window:
            noise_ch = _one_channel_noise(H, noise, F, F_raw, W, sff_k, sff, ratio, fft_len)
    with np.errstate(divide="ignore", invalid="ignore"):
        g2 = np.clip(coh, 1e-300, 1.0)
        noise_coh = (1 - g2) / (2 * n_hits * g2) * np.abs(H) ** 2
    keep = freq > 0
    if f_max is not None:
        keep &= freq <= f_max
    return FrfData(freq=freq[keep], H=H[:, keep], sensors=tuple(names),
                   quantities=tuple(data.quantities.get(n, "") for n in names) if data.quantities else (),
                   coherence=coh[:, keep], noise_var=None if noise is None else noise[:, keep],
                   noise_var_coherence=noise_coh[:, keep], n_hits=n_hits, exp_tau_s=tau,
                   node_coords=data.node_coords,
                   noise_var_channel=None if noise_ch is None else noise_ch[:, keep])
