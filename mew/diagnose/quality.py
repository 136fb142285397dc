"""Data-quality screen of a recording, run on the loaded data before any fit (FRF estimation included).

Per run and channel it looks for what makes a recording lie to the diagnosis, and decides per
finding: ``fail`` (the channel, or the hit, is not used: *excluded and named*), ``warning`` (used,
corrected where the correction is exact, e.g. a DC offset) or ``info``. Findings are plain data
(:class:`Finding`, the ``quality`` section of diagnosis.json), never prints.

Every threshold comes from the data's own noise, as a test at a stated false-alarm probability
``P_FALSE`` (1e-6 per test, so that the ~100 tests of a 10-channel, 3-hit, 2-run recording raise a
false alarm about once in 10^4 clean recordings). The noise is measured on the pre-trigger (every
sample before the force pulse: the force peak minus 3 pulse lengths and 8 samples); its effective
sample count allows for coloured noise through the lag-1 autocorrelation (AR(1):
m_eff = m (1 - rho) / (1 + rho)).

Time-history checks (:func:`screen_time`), per channel (the force included):

* ``constant``: a single value on every sample (a dead channel that is not all zero);
* ``quantisation``: the samples sit on a grid of step q (the LSB: the smallest difference between
  distinct values, when every difference is a whole multiple of it); fail when the pre-trigger noise
  std is below q: the noise does not dither the converter, quantisation error is then signal-dependent
  and the hit-to-hit scatter no longer measures it (q / sqrt(12) is then >= 29 % of the noise);
* ``clipping``: float data (no grid) repeat their extreme, or have max = -min, only when cut
  (so >= 2 samples exactly at the max or min, or a symmetric max and min, is clipping); quantised
  data (LSB q): a run of >= 2 samples at the extreme around which a
  parabola through the 3 samples either side peaks beyond that level by more than 2 q plus z times
  twice the pre-trigger noise (the vertex's scatter): the signal was cut below its own peak. A smooth
  peak, quantised or not, has its vertex at its top level. This catches a single short transient
  (the largest peaks of one hit clipped, one sample each);
* ``dc_offset``: the pre-trigger mean differs from zero by more than z times its standard error
  under white + flicker (1/f) noise (z = the two-sided normal quantile of ``P_FALSE``); corrected
  (that mean subtracted from the hit). The standard error (:func:`offset_se`): the noise's spectrum
  s(nu) = A + B / |nu| is fitted on the pre-trigger (and, for acceleration and force, the record's last
  quarter, where the response has died out) as for ``step`` (:mod:`mew.diagnose.flicker`); the
  pre-trigger mean of m samples has the variance sum_k s(nu_k) / N |D_m(nu_k)|^2 over the record's N
  lines nu_k = k / N, D_m the mean's transfer function (a Dirichlet kernel), s at the 0 line taken
  as at the first (1/f noise goes on below 1/N: a record cannot tell its slowest wander from an
  offset, and the flicker part of the noise has a record mean of its own). White noise (B = 0) gives
  A / m. The AR(1) count m (1 - rho) / (1 + rho) used before sees only the lag-1 correlation: on the FE
  generator's half-pink noise the pre-trigger mean wanders by several of its standard errors;
* ``step`` (acceleration and force only: a free wheel ends at rest in acceleration, not in velocity
  or displacement): the mean of the record's last quarter differs from the pre-trigger mean by more
  than z times the standard error of the difference: a level that does not come back (cable glitch);
  fail. The standard error is that of white + flicker (1/f) noise fitted on those two segments
  (:mod:`mew.diagnose.flicker`): flicker noise wanders between the start and the end of a record by
  several AR(1) standard errors (each side's std / sqrt(m_eff), used before: it refused clean FE
  recordings, whose noise is half pink);
* ``identical_hits``: two hits whose pre-trigger noise is not independent: var(x_k - x_j) over the
  pre-trigger is below the ``P_FALSE`` quantile of its F distribution under independence (a copied
  or scaled hit), or the records are equal; the later hit is dropped from the run (all channels): the
  noise model of the hit-to-hit scatter would divide by ~0;
* ``noise_only``: no coherent response to the force: the correlation between hits of the cross-spectra
  with their own force, G_k = X_k conj(F_k) over the band's lines (timing jitter and force level
  cancel), is not significantly above 0 (below z times its std under noise alone, computed from the
  same spectra); two or more hits needed; fail. A response gives ~1. (A correlation of the raw
  records aligned on the force peak was tried first: sub-sample timing jitter between hits at
  fs = 900 Hz brought real channels down to 0.1.)
* ``aliasing``: right after the hit the spectrum at 0.475-0.5 fs is above the noise (F test at
  ``P_FALSE``) and has not fallen below ``FOLD_SHARE`` of that at 0.45-0.475 fs: content reaches the
  Nyquist frequency unfiltered, so content above it folds into the record. Checked (and a fail)
  when the analysis band reaches above fs/4, where content folded from fs/2..3fs/4 lands in it;
  below, folded content lands above the band, and a lightly damped mode in the filter's transition
  band (seen with 15 % stiffness error) would be taken for aliasing;
* ``sample_rate``: the record's line spacing leaves fewer than 10 lines in the analysis band, or its
  Nyquist frequency is below the band: the time axis is not in s (refused, exit 2, with the rate that
  x1000 or /1000 would give). A Nyquist frequency inside the band is a warning (band cut).

FRF checks (:func:`screen_frf`), on the FRFs estimated from the screened time histories or read from
a file, against the baseline model AS GIVEN (no fit):

* ``noise_only`` (FRF files with several hits): the share of lines where |H|^2 / (2 noise_var)
  exceeds its 99 % null quantile (F(2, 2(n-1)) for an FRF that is noise) is not above the binomial
  ``P_FALSE`` bound of 1 %;
* ``identical_hits`` (FRF files): zero hit-to-hit scatter on most lines; the scatter is then
  discarded (the noise model falls back to line-to-line roughness), a warning;
* ``polarity`` and ``scale``: each channel's complex gain against the model, a = <H_model, H> /
  <H_model, H_model> over the band. The others' median of log|a| (and of the sign of Re a) is the
  reference; the spread of the channels is measured by their median absolute deviation (robust,
  1.4826 MAD), at least the relative error that a model error of ``MODEL_SPREAD`` would give. A
  channel whose Re a has the opposite sign to the others' (with |phase| > 90 deg from their median)
  is a polarity outlier; one whose log|a| lies more than z spreads from the reference is a scale
  outlier (the nearest unit confusion, x9.81 g vs m/s^2, x1000 mm vs m, x25.4 in vs mm, is named);
  fail. Three or more channels are needed (fewer: no neighbours to compare with).

Measured (benchmarks/quality.py): no finding on 156 clean synthetic recordings (every effect and
none, both levels, noise 0.3-9 %, half with FRF runs) nor on the paper's example; each mutation of
tests/data_mutators.py named in 5 of 5 recordings, except a short clip at 0.8 of the peak (4 of 5: when
it cuts a single sample on one side only, nothing in the record shows it). On clean recordings of the
FE generator (mew.diagnose.fe_synth: noise half pink, causal anti-alias filter; 8 recordings, 500 per-hit
step tests) no ``step`` beyond z (largest 2.2; 94 of 500 with the AR(1) standard error used before);
``dc_offset``: with the AR(1) standard error, false warnings on those recordings (flicker noise's
pre-trigger mean is off zero); with :func:`offset_se` none (benchmarks/quality.py --generator fe).

Truncation: a run with fewer hits than the other runs of the recording (a UFF cut at a dataset
boundary after a whole hit; a cut inside one is refused by the reader) is a warning.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.stats import binom, norm
from scipy.stats import f as f_dist

from mew.diagnose.flicker import fit_flicker, step_se
from mew.io.types import FrfData, TimeData

#: false-alarm probability of each single test of the screen
P_FALSE = 1e-6
#: two-sided normal quantile of P_FALSE (~4.9)
Z = float(norm.isf(P_FALSE / 2))
#: smallest pre-trigger (samples) the noise-based checks need
MIN_PRE = 16
#: smallest spread of log|a| assumed between channels (model error of the baseline as given: a few %
#: parameter error moves the peaks by about one bandwidth, which changes a channel's gain by ~30 %)
MODEL_SPREAD = 0.3
#: folding about fs/2 of a spectrum that decreases with frequency makes the last 5 % below Nyquist at
#: least as strong as the 5 % before it (ratio >= 1); an anti-alias filter makes it fall
FOLD_SHARE = 1.0
#: unit confusions named for a scale outlier: factor -> what it suggests
UNIT_FACTORS = {9.80665: "g read as m/s^2?", 1 / 9.80665: "m/s^2 read as g?", 1000.0: "mm read as m (or kN as N)?",
                1e-3: "m read as mm?", 25.4: "in read as mm?", 1 / 25.4: "mm read as in?",
                0.0254: "in read as m?", 1 / 0.0254: "m read as in?", 4.44822: "lbf read as N?"}


@dataclass
class Finding:
    """One finding: ``run`` id, ``channel`` (sensor or excitation name, ``*`` for the whole run),
    ``check``, ``severity`` (fail | warning | info), ``detail`` (measured numbers), ``action``."""

    run: str
    channel: str
    check: str
    severity: str
    detail: str
    action: str

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Screen:
    """What the screen decided for one run: findings, excluded channels, dropped hits (0-based)."""

    run: str
    findings: list[Finding] = field(default_factory=list)
    excluded: list[str] = field(default_factory=list)
    dropped_hits: list[int] = field(default_factory=list)
    run_excluded: bool = False

    def add(self, channel: str, check: str, severity: str, detail: str, action: str) -> None:
        self.findings.append(Finding(self.run, channel, check, severity, detail, action))

    def exclude(self, channel: str) -> None:
        if channel not in self.excluded:
            self.excluded.append(channel)


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------


def _pulse_len(f: np.ndarray, p: int) -> int:
    a = np.abs(f)
    thr = 0.05 * a[p]
    above = a > thr
    lo = p
    while lo > 0 and above[lo - 1]:
        lo -= 1
    hi = p
    while hi < len(a) - 1 and above[hi + 1]:
        hi += 1
    return hi - lo + 1


def pretrigger(force: np.ndarray) -> tuple[int, int]:
    """(samples before the pulse, index of the force peak) of one hit's force record."""
    p = int(np.argmax(np.abs(force)))
    return max(p - 3 * _pulse_len(force, p) - 8, 0), p


def m_eff(x: np.ndarray) -> float:
    """Effective number of independent samples of a noise record (AR(1) from the lag-1 autocorrelation)."""
    m = len(x)
    if m < 3:
        return float(m)
    d = x - x.mean()
    v = float(d @ d)
    if v <= 0:
        return float(m)
    rho = float(np.clip((d[1:] @ d[:-1]) / v, -0.99, 0.99))
    return float(np.clip(m * (1 - rho) / (1 + rho), 1.0, m))


def offset_se(x: np.ndarray, pre: int, tail: int = 0, ab: tuple[float, float] | None = None) -> float:
    """Null standard error of the pre-trigger mean ``mean(x[:pre])`` of one hit's record ``x`` (N
    samples) under white + flicker noise fitted on the pre-trigger and, when ``tail`` > 0, on the
    record's last ``tail`` samples (module doc, ``dc_offset``), or ``ab`` = (A, B) of that fit when the
    caller has it. 0 when the pre-trigger is empty."""
    n = len(x)
    if pre < 1:
        return 0.0
    if ab is None:
        ab = fit_flicker([x[:pre]] + ([x[n - tail:]] if tail >= 8 else []))
    a, b = ab
    if a <= 0 and b <= 0:
        return 0.0
    nu = np.fft.fftfreq(n)
    s = a + b / np.maximum(np.abs(nu), 1.0 / n)  # the 0 line at the first line's level (module doc)
    box = np.zeros(n)
    box[:pre] = 1.0 / pre
    d2 = np.abs(np.fft.fft(box)) ** 2  # |D_m(nu_k)|^2
    return float(math.sqrt(max(float(np.sum(s * d2)) / n, 0.0)))


def lsb(x: np.ndarray) -> float:
    """The quantisation step of ``x`` (0 when its values do not sit on a grid)."""
    u = np.unique(x)
    if len(u) < 2:
        return 0.0
    d = np.diff(u)
    q = float(d.min())
    if q <= 0:
        return 0.0
    r = d / q  # on a grid every gap between distinct values is a whole number of steps
    return q if np.mean(np.abs(r - np.round(r)) < 1e-3) > 0.99 else 0.0


def _runs_at(x: np.ndarray, ext: float) -> list[tuple[int, int]]:
    """(start, end) inclusive of every run of samples equal to ``ext``."""
    at = np.abs(x - ext) <= 1e-12 * max(abs(ext), 1e-300)
    m = np.concatenate(([False], at, [False])).astype(np.int8)
    d = np.diff(m)
    return [(int(a), int(b)) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1)]


def clipped(x: np.ndarray, q: float, noise: float = 0.0) -> str:
    """Why ``x`` looks clipped (module doc), or ''.

    Float data (q = 0): continuous values do not repeat their extreme, nor does the max equal minus
    the min, so two or more samples exactly at the max (or min), or max = -min to 1e-12 (a symmetric
    clipper cut one sample each way), is clipping. Quantised data (LSB q): a run of >= 2 samples at
    the extreme around which a parabola through the 3 samples before and the 3 after peaks beyond
    the extreme by more than 2 q + Z 2 noise (``noise`` the pre-trigger std: the vertex scatters by
    about twice it): the signal was cut below its own vertex. A smooth quantised peak that sits on
    its top code has its vertex there. (Single-sample peaks of quantised data are not judged: with a
    few samples per cycle a parabola does not describe them.)"""
    n = len(x)
    hi, lo = float(x.max()), float(x.min())
    if q == 0.0 and hi > 0 > lo and abs(hi + lo) <= 1e-12 * hi:
        return f"max {hi:.6g} = -min exactly (a symmetric clipper; samples {int(np.argmax(x))} and {int(np.argmin(x))})"
    for label, sgn in (("max", 1.0), ("min", -1.0)):
        y = sgn * x
        ext = float(y.max())
        if ext == 0.0:
            continue
        runs = _runs_at(y, ext)
        count = sum(e - s + 1 for s, e in runs)
        if count < 2:
            continue
        if q == 0.0:  # continuous values do not repeat their extreme exactly
            return (f"{count} samples exactly at the {label} {sgn * ext:.4g} ({len(runs)} run(s), the first at sample "
                    f"{runs[0][0]})")
        margin = 2 * q + Z * 2 * (noise if np.isfinite(noise) else 0.0)
        for s, e in runs:
            idx = [i for i in (s - 3, s - 2, s - 1, e + 1, e + 2, e + 3) if 0 <= i < n]
            if e == s or len(idx) < 4 or min(idx) >= s or max(idx) <= e:
                continue
            t = np.asarray(idx, dtype=float)
            c2, c1, c0 = np.polyfit(t, y[idx], 2)
            if c2 >= 0:  # not a peak at all around the run: cut flat
                over = float("inf")
            else:
                tv = -c1 / (2 * c2)
                over = float(c0 + c1 * tv + c2 * tv * tv) - ext if s - 3 <= tv <= e + 3 else float("inf")
            if over > margin:
                lev = sgn * ext
                return (f"{e - s + 1} samples at the {label} {lev:.4g} from sample {s} ({len(runs)} run(s) at it): "
                        f"the signal around them peaks {over:.3g} beyond (smooth peak: < {margin:.3g})")
    return ""


def _hit_coherence(X: np.ndarray, F: np.ndarray, lines: np.ndarray) -> tuple[float, float]:
    """Median over hit pairs of r = Re sum G_k conj(G_j) / sqrt(sum |G_k|^2 sum |G_j|^2) over the band
    ``lines``, G_k = X_k conj(F_k) the cross-spectrum of hit k with its own force (timing and force
    level cancel: G_k = H |F_k|^2 for a response, random phase for noise), and its std under noise
    alone, sqrt(sum |G_k G_j|^2 / 2) / sqrt(sum |G_k|^2 sum |G_j|^2)."""
    G = np.fft.rfft(X, axis=1)[:, lines] * np.conj(F[:, lines])
    rs, ss = [], []
    for k in range(len(G)):
        for j in range(k + 1, len(G)):
            den = math.sqrt(float(np.sum(np.abs(G[k]) ** 2) * np.sum(np.abs(G[j]) ** 2)))
            if den <= 0:
                rs.append(0.0)
                ss.append(1.0)
                continue
            rs.append(float(np.real(np.sum(G[k] * np.conj(G[j])))) / den)
            ss.append(math.sqrt(float(np.sum(np.abs(G[k] * G[j]) ** 2)) / 2) / den)
    return float(np.median(rs)), float(np.median(ss))


def _psd(x: np.ndarray, fs: float, lo: float, hi: float) -> tuple[float, int]:
    """Mean Hann periodogram of ``x`` over [lo, hi) fs and the number of lines averaged."""
    w = np.hanning(len(x))
    f = np.fft.rfftfreq(len(x), 1 / fs)
    sel = (f >= lo * fs) & (f < hi * fs + 1e-9)
    P = np.abs(np.fft.rfft(w * (x - x.mean()))) ** 2 / (w @ w)
    return float(np.mean(P[sel])) if sel.any() else 0.0, int(sel.sum())


def aliased(X: np.ndarray, pre: np.ndarray, peak: np.ndarray, fs: float) -> str:
    """Why the records ``X`` (hits, samples) look aliased (module doc), or ''.

    Aliased: right after the hit the spectrum at 0.475-0.5 fs is above the noise (pre-trigger, or the
    record's last quarter without one; F test at ``P_FALSE``) AND it has not fallen to below
    ``FOLD_SHARE`` of that at 0.45-0.475 fs: folding makes a spectrum symmetric about fs/2 (the two
    half bands about equal), an anti-alias filter makes it fall steeply there."""
    n_hits, n = X.shape
    m = int(pre.min())
    use_tail = m < MIN_PRE  # no pre-trigger: the record's last quarter (the response has decayed) is the noise
    if use_tail:
        m = n // 4
    L = int(min(n - peak.max(), max(m, 64)))
    if L < 64 or m < MIN_PRE:
        return ""
    Ppre = Ppost = Plo = Phi = 0.0
    d_pre = d_post = d_lo = d_hi = 0
    for k in range(n_hits):
        seg = X[k, peak[k]: peak[k] + L]
        a, na = _psd(X[k, n - m:] if use_tail else X[k, :m], fs, 0.45, 0.5)
        b, nb = _psd(seg, fs, 0.45, 0.5)
        lo, nlo = _psd(seg, fs, 0.45, 0.475)
        hi, nhi = _psd(seg, fs, 0.475, 0.5)
        Ppre += a * na
        Ppost += b * nb
        Plo += lo * nlo
        Phi += hi * nhi
        d_pre, d_post, d_lo, d_hi = d_pre + na, d_post + nb, d_lo + nlo, d_hi + nhi
    if min(d_pre, d_post, d_lo, d_hi) < 2 or Ppre <= 0 or Plo <= 0:
        return ""
    Ppre, Ppost, Plo, Phi = Ppre / d_pre, Ppost / d_post, Plo / d_lo, Phi / d_hi
    lim_noise = f_dist.isf(P_FALSE, d_hi, d_pre)
    if Phi / Ppre > lim_noise and Phi > FOLD_SHARE * Plo:
        return (f"spectrum at {0.475 * fs:g}-{fs / 2:g} Hz after the hit {Phi / Ppre:.3g}x the noise (noise alone: "
                f"< {lim_noise:.3g}) and not falling towards Nyquist ({Phi / Plo:.2g}x that at {0.45 * fs:g}-"
                f"{0.475 * fs:g} Hz): content above fs/2 = {fs / 2:g} Hz folds into the record")
    return ""



# ------------------------------------------------------------------------------------------------
# time histories
# ------------------------------------------------------------------------------------------------


def screen_time(run_id: str, data: TimeData, quantities: dict[str, str], force_name: str | None,
                band: tuple[float, float], *, label: str = "") -> tuple[TimeData, Screen]:
    """Screen one run's time histories (module doc). Returns the data with offsets corrected,
    duplicate hits dropped and failed channels removed, and the Screen. Raises MewInputError for a
    time axis that cannot be in s."""
    from mew.errors import MewInputError

    sc = Screen(run_id)
    fs = float(data.fs)
    n_hits, n = data.n_hits, data.n_samples
    df = fs / n
    lines = (min(band[1], fs / 2) - band[0]) / df
    where = label or f"run {run_id!r}"
    if fs / 2 < band[0] or lines < 10:
        alt = []
        for k, word in ((1000.0, "x1000 (time in ms?)"), (1e6, "x1e6 (time in us?)"), (1e-3, "/1000 (time in ks?)")):
            f2 = fs * k
            if f2 / 2 >= band[1] and (band[1] - band[0]) / (f2 / n) >= 10:
                alt.append(f"{word}: {f2:g} Hz")
        raise MewInputError(f"sample rate {fs:g} Hz over {n} samples (line spacing {df:g} Hz, Nyquist {fs / 2:g} Hz) "
                            f"gives {max(lines, 0):.0f} lines in the analysis band {band[0]:g}-{band[1]:g} Hz: the "
                            "time axis is not in s" + (f" ({'; '.join(alt)})" if alt else ""), where=where)
    if fs / 2 < band[1]:
        sc.add("*", "sample_rate", "warning", f"Nyquist {fs / 2:g} Hz is below the analysis band's top {band[1]:g} Hz",
               "band cut at the Nyquist frequency")
    chans: dict[str, np.ndarray] = {}
    if data.force is not None and force_name is not None:
        chans[force_name] = np.array(data.force, dtype=float)
    for name, x in data.responses.items():
        chans[name] = np.array(x, dtype=float)
    qty = dict(quantities)
    if force_name is not None:
        qty[force_name] = "force"
    pre = np.zeros(n_hits, dtype=int)
    peak = np.zeros(n_hits, dtype=int)
    if data.force is not None:
        for k in range(n_hits):
            pre[k], peak[k] = pretrigger(np.asarray(data.force[k], dtype=float))
    has_pre = bool(np.all(pre >= MIN_PRE))
    if data.force is not None and not has_pre:
        sc.add("*", "pretrigger", "info", f"pre-trigger of {int(pre.min())} samples (< {MIN_PRE})",
               "offset, step, identical-hit and aliasing checks skipped")
    dup_pairs: list[tuple[int, int, str]] = []
    Fspec = None if data.force is None else np.fft.rfft(np.asarray(data.force, dtype=float), axis=1)
    fr = np.fft.rfftfreq(n, 1 / fs)
    band_lines = (fr >= band[0]) & (fr <= min(band[1], fs / 2))
    for name, X in chans.items():
        is_force = name == force_name
        q = lsb(X)
        # constant / quantisation
        if np.ptp(X) == 0:
            sc.add(name, "constant", "fail", f"every sample is {X.flat[0]:.6g}", "excluded (dead channel)")
            sc.exclude(name)
            continue
        sig_pre = np.array([np.std(X[k, : pre[k]]) if pre[k] >= 2 else np.nan for k in range(n_hits)])
        noise = float(np.nanmedian(sig_pre)) if has_pre else float("nan")
        if q > 0:
            levels = int(round(np.ptp(X) / q)) + 1
            if has_pre and noise < q:
                sc.add(name, "quantisation", "fail", f"{levels} levels, LSB {q:.4g}, pre-trigger noise std {noise:.3g} "
                       "(< 1 LSB: the noise does not dither the converter)", "excluded")
                sc.exclude(name)
                continue
        # clipping
        clip = [(k, why) for k in range(n_hits) if (why := clipped(X[k], q, sig_pre[k]))]
        if clip:
            k, why = clip[0]
            hits = ", ".join(str(kk + 1) for kk, _ in clip)
            if is_force:
                sc.add(name, "clipping", "fail", f"hit(s) {hits}: {why}", f"hit(s) {hits} dropped")
                sc.dropped_hits.extend(kk for kk, _ in clip)
            else:
                sc.add(name, "clipping", "fail", f"hit(s) {hits}: {why}", "excluded")
                sc.exclude(name)
                continue
        if has_pre:
            # DC offset (corrected)
            offs = []
            quiet_tail = qty.get(name) in ("acceleration", "force")
            # white + flicker fit per hit on the pre-trigger (+ the quiet tail): shared with the step check
            fits = [fit_flicker([X[k, : pre[k]]] + ([X[k, n - n // 4:]] if quiet_tail and n // 4 >= 8 else []))
                    for k in range(n_hits)]
            for k in range(n_hits):
                seg = X[k, : pre[k]]
                mu = float(seg.mean())
                se = offset_se(X[k], int(pre[k]), ab=fits[k])
                if se > 0 and abs(mu) > Z * se:
                    offs.append((k, mu, abs(mu) / se))
            if offs:
                for k, mu, _z in offs:
                    X[k] -= mu
                worst = max(offs, key=lambda t: t[2])
                sc.add(name, "dc_offset", "warning", f"pre-trigger mean {worst[1]:.4g} ({worst[2]:.0f} standard errors) "
                       f"in hit(s) {', '.join(str(k + 1) for k, _, _ in offs)}", "pre-trigger mean subtracted")
            # step: tail level vs pre-trigger level (acceleration and force end at rest)
            if qty.get(name) in ("acceleration", "force"):
                steps = []
                for k in range(n_hits):
                    a, b = X[k, : pre[k]], X[k, n - n // 4:]
                    # white + flicker noise (mew.diagnose.flicker), fitted on the hit as recorded (before
                    # the offset correction: the fit removes each segment's mean, so it is the same)
                    se = step_se(X[k], int(pre[k]), n // 4, ab=fits[k] if n // 4 >= 8 else None)
                    d = float(b.mean() - a.mean())
                    if se > 0 and abs(d) > Z * se:
                        steps.append((k, d, abs(d) / se))
                if steps:
                    k, d, z = max(steps, key=lambda t: t[2])
                    j = int(np.argmax(np.abs(np.cumsum(X[k] - X[k, : pre[k]].mean() - d / 2))))
                    sc.add(name, "step", "fail", f"hit {k + 1}: the level after the response differs from the "
                           f"pre-trigger by {d:.4g} ({z:.0f} standard errors; near sample {j})", "excluded")
                    sc.exclude(name)
                    continue
            # identical hits (noise not independent)
            for k in range(n_hits):
                for j in range(k + 1, n_hits):
                    m = int(min(pre[k], pre[j]))
                    a, b = X[k, :m], X[j, :m]
                    vk, vj = a.var(), b.var()
                    me = min(m_eff(a), m_eff(b))
                    # var(a - b) / (var a + var b) ~ F(m-1, 2(m-1)) for independent noise (mean 1)
                    thr = f_dist.ppf(P_FALSE, max(me - 1, 1), max(2 * (me - 1), 1))
                    if np.array_equal(X[k], X[j]) or (vk + vj > 0 and (a - b).var() / (vk + vj) < thr):
                        dup_pairs.append((k, j, name))
        elif n_hits > 1:
            for k in range(n_hits):
                for j in range(k + 1, n_hits):
                    if np.array_equal(X[k], X[j]):
                        dup_pairs.append((k, j, name))
        # noise only: no coherent response to the force from hit to hit (cross-spectra, module doc)
        if not is_force and n_hits > 1 and data.force is not None:
            r, sr = _hit_coherence(X, Fspec, band_lines)
            if r < Z * sr:
                sc.add(name, "noise_only", "fail", f"hit-to-hit correlation of the force cross-spectra {r:.3f} (noise "
                       f"alone: 0 +- {sr:.3f}); no coherent response to the force", "excluded")
                sc.exclude(name)
                continue
        # aliasing: content at 0.45-0.5 fs that does not fall towards Nyquist, where it can fold into the band
        if not is_force and data.force is not None and band[1] > fs / 4:
            why = aliased(X, pre, peak, fs)
            if why:
                sc.add(name, "aliasing", "fail", why, "excluded (folded content in the band)")
                sc.exclude(name)
                continue
        chans[name] = X
    # duplicate hits: drop the later of each pair (all channels)
    if dup_pairs:
        by_pair: dict[tuple[int, int], list[str]] = {}
        for k, j, name in dup_pairs:
            by_pair.setdefault((k, j), []).append(name)
        for (k, j), names in sorted(by_pair.items()):
            if j in sc.dropped_hits or k in sc.dropped_hits:
                continue
            who = names[0] if len(names) == 1 else f"{len(names)} channels"
            sc.add(names[0] if len(names) == 1 else "*", "identical_hits", "fail",
                   f"hit {j + 1} repeats hit {k + 1} ({who}: their noise is not independent)",
                   f"hit {j + 1} dropped (all channels)")
            sc.dropped_hits.append(j)
    sc.dropped_hits = sorted(set(sc.dropped_hits))
    keep = [k for k in range(n_hits) if k not in sc.dropped_hits]
    if force_name is not None and force_name in sc.excluded or not keep:
        sc.run_excluded = True
        sc.add("*", "run", "fail", "the force channel (or every hit) failed", "run excluded")
        return data, sc
    resp = {nm: chans[nm][keep] for nm in data.responses if nm not in sc.excluded}
    if not resp:
        sc.run_excluded = True
        sc.add("*", "run", "fail", "every response channel failed", "run excluded")
        return data, sc
    force = None if data.force is None else (chans[force_name][keep] if force_name in chans else data.force[keep])
    out = replace(data, responses=resp, force=force,
                  quantities={k: v for k, v in data.quantities.items() if k in resp})
    return out, sc


# ------------------------------------------------------------------------------------------------
# FRFs
# ------------------------------------------------------------------------------------------------


def _nearest_factor(ratio: float, spread: float) -> str:
    best = min(UNIT_FACTORS, key=lambda f: abs(math.log(ratio / f)))
    if abs(math.log(ratio / best)) < max(3 * spread, 0.05):
        return f"; x{best:.4g}: {UNIT_FACTORS[best]}"
    return ""


def screen_frf(sc: Screen, frf: FrfData, band: tuple[float, float], H_model: np.ndarray | None,
               *, from_file: bool) -> FrfData:
    """Screen one run's FRFs (module doc); ``H_model`` (rows of ``frf``, lines of ``frf.freq`` in the
    band) is the baseline as given, or None (no model comparison). Returns the FRFs without the
    failed rows (and without a zero hit-to-hit scatter); updates ``sc``."""
    inb = (frf.freq >= band[0]) & (frf.freq <= band[1])
    if inb.sum() < 3:
        return frf
    H = frf.H[:, inb]
    names = list(frf.sensors)
    fail: list[str] = []
    if from_file and frf.noise_var is not None and frf.n_hits > 1:
        nv = frf.noise_var[:, inb]
        zero = np.mean(nv <= 1e-24 * np.maximum(np.abs(H) ** 2, 1e-300), axis=1)
        if np.any(zero > 0.5):
            sc.add("*", "identical_hits", "warning", f"zero hit-to-hit scatter on {100 * zero.max():.0f} % of the lines "
                   f"({frf.n_hits} identical FRF records)", "scatter discarded: noise from line-to-line roughness")
            frf = replace(frf, noise_var=None, noise_var_coherence=None, noise_var_channel=None, n_hits=1)
        else:
            n = frf.n_hits
            thr = f_dist.isf(0.01, 2, 2 * (n - 1))
            r = np.abs(H) ** 2 / (2 * np.maximum(nv, 1e-300))
            share = np.mean(r > thr, axis=1)
            n_l = H.shape[1]
            lim = binom.isf(P_FALSE, n_l, 0.01) / n_l
            for i, s in enumerate(share):
                if s <= lim:
                    sc.add(names[i], "noise_only", "fail", f"{100 * s:.1f} % of the lines above the noise (noise alone: "
                           f"<= {100 * lim:.1f} %)", "excluded")
                    fail.append(names[i])
    if H_model is not None and len(names) - len(fail) >= 3:
        Hm = H_model
        idx = [i for i in range(len(names)) if names[i] not in fail]
        a = np.array([np.vdot(Hm[i], H[i]) / max(np.vdot(Hm[i], Hm[i]).real, 1e-300) for i in range(len(names))])
        la = np.log(np.maximum(np.abs(a), 1e-300))
        ph = np.angle(a)
        spread = max(1.4826 * float(np.median(np.abs(la[idx] - np.median(la[idx])))), MODEL_SPREAD)
        for i in idx:
            others = [j for j in idx if j != i]
            ref = float(np.median(la[others]))
            ph_ref = float(np.angle(np.median(np.cos(ph[others])) + 1j * np.median(np.sin(ph[others]))))
            dph = abs((ph[i] - ph_ref + np.pi) % (2 * np.pi) - np.pi)
            dev = la[i] - ref
            cos_o = float(np.median(np.cos(ph[others])))
            if math.cos(ph[i]) < 0 < cos_o and dph > np.pi / 2:
                sc.add(names[i], "polarity", "fail", f"gain against the model {a[i].real:+.3g}{a[i].imag:+.3g}j, the "
                       f"other channels' median phase {math.degrees(ph_ref):.0f} deg (this one {math.degrees(ph[i]):.0f} deg)",
                       "excluded (sign flipped?)")
                fail.append(names[i])
            elif abs(dev) > Z * spread:
                ratio = math.exp(dev)
                sc.add(names[i], "scale", "fail", f"|gain| against the model {abs(a[i]):.3g}, {ratio:.3g}x the other "
                       f"channels' median (spread {spread:.2g} in log){_nearest_factor(ratio, spread)}", "excluded")
                fail.append(names[i])
    if not fail:
        return frf
    for nm in fail:
        sc.exclude(nm)
    keep = [i for i, nm in enumerate(frf.sensors) if nm not in fail]
    if not keep:
        sc.run_excluded = True
        sc.add("*", "run", "fail", "every channel failed", "run excluded")
        return frf

    def sub(a):
        return None if a is None else a[keep]

    return replace(frf, H=frf.H[keep], sensors=tuple(frf.sensors[i] for i in keep),
                   quantities=tuple(frf.quantities[i] for i in keep) if frf.quantities else (),
                   coherence=sub(frf.coherence), noise_var=sub(frf.noise_var),
                   noise_var_coherence=sub(frf.noise_var_coherence), noise_var_channel=sub(frf.noise_var_channel))


def truncation(screens: dict[str, Screen], hits: dict[str, tuple[str, int]]) -> None:
    """Warn for runs with fewer hits than the other runs of the same kind (module doc); ``hits``:
    run -> (kind: time | frf, hit or record count as read)."""
    for kind in {k for k, _ in hits.values()}:
        same = {rid: h for rid, (k, h) in hits.items() if k == kind}
        if len(same) < 2:
            continue
        most = max(same.values())
        for rid, h in same.items():
            if h >= most:
                continue
            screens[rid].add("*", "truncated", "warning", f"{h} hits, other runs have {most}: file cut short?",
                             "kept")


__all__ = ["Finding", "Screen", "P_FALSE", "Z", "screen_time", "screen_frf", "truncation", "clipped", "lsb",
           "m_eff", "pretrigger"]
