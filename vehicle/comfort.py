"""Ride comfort and road-holding metrics: ISO 2631-1 weightings Wk and Wd, weighted RMS, VDV and friends.

Units are SI: accelerations in m/s^2, sampling rates ``fs`` in Hz, times in s, forces in N, deflections
in m.

Frequency weightings (ISO 2631-1:1997 Annex A, ISO 8041) are products of four analog filters,
``s = j 2 pi f``, ``w_i = 2 pi f_i``, ``Q1 = 1/sqrt(2)``:

- band-limiting high-pass ``H_h = s^2 / (s^2 + s w1/Q1 + w1^2)`` (f1 = 0.4 Hz),
- band-limiting low-pass ``H_l = w2^2 / (s^2 + s w2/Q1 + w2^2)`` (f2 = 100 Hz),
- acceleration-velocity transition ``H_t = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)``,
- upward step ``H_s = (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) * (w5/w6)^2``
  (unity at high frequency, ``(f5/f6)^2`` at low frequency).

Wk (vertical, seated): f3 = f4 = 12.5 Hz, Q4 = 0.63, f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91.
Wd (horizontal): f3 = f4 = 2.0 Hz, Q4 = 0.63, no upward step. This form reproduces the tabulated
weightings of ISO 2631-1 Table 3 and ISO 8041 to their printed precision.

Digital weighting: :func:`weighting_filter` builds a linear-phase-compensated FIR filter by sampling the
*analog* complex response on a fine FFT grid, i.e. the weighting is applied in the frequency domain
(fast convolution). Why not a bilinear-transform IIR: frequency warping ``f_a = (fs/pi) tan(pi f/fs)``
bends the response by tens of percent at fs/4 (Wk at fs = 1 kHz, each section prewarped at its own
corner: 3 % low at 100 Hz, 48 % low at 250 Hz = fs/4), whereas the sampled-response FIR is exact at
every FFT bin and within 1e-5 of the analog magnitude and phase up to 0.4 fs. Above 0.4 fs the
response is tapered smoothly to zero at Nyquist (the weighting's value there is not a meaningful
target for a signal sampled at fs, and the taper keeps the impulse response compact); use fs at least
2.5 times the highest frequency that matters (ISO 2631-1 asks for content up to 80 Hz, so
fs >= 200 Hz).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy import fft as sfft
from scipy import signal

from mew.errors import MewInputError

__all__ = [
    "WEIGHTINGS",
    "ContactLoss",
    "WeightingFilter",
    "WeightingParameters",
    "WorkingSpace",
    "apply_weighting",
    "contact_loss_time",
    "crest_factor",
    "dynamic_load_coefficient",
    "psd",
    "vdv",
    "weighted_rms",
    "weighting_filter",
    "weighting_response",
    "working_space",
]


@dataclass(frozen=True)
class WeightingParameters:
    """Corner frequencies [Hz] and quality factors of an ISO 2631-1 weighting (``f5 = None``: no step)."""

    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float | None = None
    q5: float | None = None
    f6: float | None = None
    q6: float | None = None


#: ISO 2631-1:1997 Table A.2 parameters.
WEIGHTINGS: dict[str, WeightingParameters] = {
    "Wk": WeightingParameters(
        f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91
    ),
    "Wd": WeightingParameters(f1=0.4, f2=100.0, f3=2.0, f4=2.0, q4=0.63),
}
_Q1 = 1.0 / math.sqrt(2.0)
_DELAY = 256  # samples of delay that make the band-limited FIR causal; removed again on output
_TAPER_START = 0.4  # fraction of fs where the Nyquist taper begins
_DECAY = math.log(1e8)  # impulse response kept until its slowest mode has decayed by 1e8


# --------------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------------
def _kind(kind: str | None, allow_none: bool = False) -> str | None:
    if kind is None and allow_none:
        return None
    if kind not in WEIGHTINGS:
        extra = " or None (no weighting)" if allow_none else ""
        raise MewInputError(
            f"unknown weighting {kind!r}; valid: {', '.join(WEIGHTINGS)}{extra}", where="kind"
        )
    return kind


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
        raise MewInputError(f"must be a finite number, got {value!r}", where=name)
    if float(value) <= 0.0:
        raise MewInputError(f"must be > 0, got {float(value)}", where=name)
    return float(value)


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
        raise MewInputError(f"must be a finite number, got {value!r}", where=name)
    return float(value)


def _signal(name: str, a: np.ndarray) -> np.ndarray:
    try:
        x = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise MewInputError("must be a numeric array", where=name) from None
    if x.ndim != 1:
        raise MewInputError(f"must be a 1-D array, got shape {x.shape}", where=name)
    if x.size == 0:
        raise MewInputError("is empty", where=name)
    bad = np.flatnonzero(~np.isfinite(x))
    if bad.size:
        raise MewInputError(f"sample {bad[0]} is {x[bad[0]]} (NaN or infinite)", where=name)
    return x


def _discard(a: np.ndarray, fs: float, discard_s: float) -> np.ndarray:
    d = _finite("discard_s", discard_s)
    if d < 0.0:
        raise MewInputError(f"must be >= 0, got {d}", where="discard_s")
    start = int(round(d * fs))
    if start >= a.size:
        raise MewInputError(f"{d} s discards the whole signal ({a.size / fs:g} s)", where="discard_s")
    return a[start:]


# --------------------------------------------------------------------------------------------------
# analog weighting
# --------------------------------------------------------------------------------------------------
def _response(f: np.ndarray, p: WeightingParameters) -> np.ndarray:
    s = 2j * np.pi * f
    w1, w2, w3, w4 = (2.0 * np.pi * v for v in (p.f1, p.f2, p.f3, p.f4))
    h = s * s / (s * s + s * w1 / _Q1 + w1 * w1)
    h = h * w2 * w2 / (s * s + s * w2 / _Q1 + w2 * w2)
    h = h * (1.0 + s / w3) / (1.0 + s / (p.q4 * w4) + (s / w4) ** 2)
    if p.f5 is not None:
        w5, w6 = 2.0 * np.pi * p.f5, 2.0 * np.pi * p.f6
        h = (
            h
            * (1.0 + s / (p.q5 * w5) + (s / w5) ** 2)
            / (1.0 + s / (p.q6 * w6) + (s / w6) ** 2)
            * (w5 / w6) ** 2
        )
    return h


def weighting_response(f_hz: np.ndarray | float, kind: str = "Wk", magnitude: bool = False) -> np.ndarray:
    """Analog ISO 2631-1 weighting ``W(j 2 pi f)`` at frequencies ``f_hz`` [Hz] (dimensionless).

    Complex by default; ``magnitude=True`` gives ``|W|``. Frequencies must be finite and >= 0.
    """
    p = WEIGHTINGS[_kind(kind)]
    f = np.asarray(f_hz, dtype=float)
    if f.size and (not np.all(np.isfinite(f)) or np.any(f < 0.0)):
        raise MewInputError("frequencies must be finite and >= 0", where="f_hz")
    h = _response(f, p)
    return np.abs(h) if magnitude else h


def _slowest_decay(p: WeightingParameters) -> float:
    """Smallest |Re(pole)| [1/s] among the weighting's second-order sections."""
    sections = [(p.f1, _Q1), (p.f2, _Q1), (p.f4, p.q4)]
    if p.f6 is not None:
        sections.append((p.f6, p.q6))
    rates = []
    for f, q in sections:
        w = 2.0 * np.pi * f
        rates.append(w / (2.0 * q) * (1.0 - math.sqrt(max(0.0, 1.0 - 4.0 * q * q))))
    return min(rates)


# --------------------------------------------------------------------------------------------------
# digital weighting
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class WeightingFilter:
    """FIR realisation of a weighting at sampling rate ``fs`` [Hz].

    ``taps`` is the impulse response (``taps.size`` samples, long enough for the slowest mode, the
    0.4 Hz high-pass, to decay by 1e8) carrying a pure delay of ``delay`` samples that
    :meth:`apply` removes. Its delay-compensated response equals the analog weighting up to
    ``exact_up_to_hz = 0.4 fs`` (to ~1e-5) and tapers to zero at Nyquist.
    """

    kind: str
    fs: float
    taps: np.ndarray
    delay: int
    exact_up_to_hz: float

    def apply(self, a: np.ndarray) -> np.ndarray:
        """Weighted signal, same length as ``a`` [same unit], the filter starting at rest at sample 0.

        Zero phase lag relative to the analog weighting; being band-limited the result is not strictly
        causal: an impulse is preceded by a precursor decaying as 1/n^3 (about 1e-3 of the peak 10
        samples ahead, 3e-6 at 80 samples, for fs = 200 Hz), immaterial for RMS, VDV and MTVV.
        """
        x = _signal("a", a)
        y = (
            signal.oaconvolve(x, self.taps)
            if x.size > 8 * self.taps.size
            else signal.fftconvolve(x, self.taps)
        )
        return y[self.delay : self.delay + x.size]

    def frequency_response(self, f_hz: np.ndarray | float) -> np.ndarray:
        """Complex delay-compensated response of the digital filter at ``f_hz`` [Hz] (for checks)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        _, h = signal.freqz(self.taps, worN=f, fs=self.fs)
        return h * np.exp(2j * np.pi * f * self.delay / self.fs)


@lru_cache(maxsize=32)
def _design(kind: str, fs: float) -> WeightingFilter:
    p = WEIGHTINGS[kind]
    n_ir = int(math.ceil(_DECAY / _slowest_decay(p) * fs))
    n = sfft.next_fast_len(n_ir + 2 * _DELAY, real=True)
    f = np.fft.rfftfreq(n, d=1.0 / fs)
    u = np.clip((f / fs - _TAPER_START) / (0.5 - _TAPER_START), 0.0, 1.0)
    taper = 0.5 * (1.0 + np.cos(np.pi * u))
    h = _response(f, p) * taper * np.exp(-2j * np.pi * f * _DELAY / fs)
    taps = np.fft.irfft(h, n=n)
    taps.setflags(write=False)
    return WeightingFilter(kind=kind, fs=fs, taps=taps, delay=_DELAY, exact_up_to_hz=_TAPER_START * fs)


def weighting_filter(kind: str, fs: float) -> WeightingFilter:
    """Digital ISO 2631-1 weighting ``kind`` (``"Wk"`` or ``"Wd"``) at sampling rate ``fs`` [Hz].

    See the module docstring for the design (sampled analog response, FFT convolution) and why.
    """
    return _design(_kind(kind), _positive("fs", fs))


def apply_weighting(a: np.ndarray, fs: float, kind: str | None = "Wk") -> np.ndarray:
    """Frequency-weighted acceleration [m/s^2] of ``a`` [m/s^2] sampled at ``fs`` [Hz].

    The filter starts at rest (the signal is taken as zero before its first sample), so the first few
    seconds carry the 0.4 Hz high-pass transient (time constant 0.56 s); ``kind=None`` returns a copy.
    """
    x = _signal("a", a)
    rate = _positive("fs", fs)
    k = _kind(kind, allow_none=True)
    if k is None:
        return x.copy()
    return weighting_filter(k, rate).apply(x)


def weighted_rms(a: np.ndarray, fs: float, kind: str | None = "Wk", discard_s: float = 0.0) -> float:
    """ISO 2631-1 weighted RMS acceleration ``a_w = sqrt(mean(a_w(t)^2))`` [m/s^2].

    ``a`` [m/s^2] at ``fs`` [Hz]; the first ``discard_s`` seconds of the weighted signal are left out
    (filter transient, run-in). ``kind=None`` gives the unweighted RMS.
    """
    aw = _discard(apply_weighting(a, fs, kind), float(fs), discard_s)
    return float(np.sqrt(np.mean(aw * aw)))


def vdv(a: np.ndarray, fs: float, kind: str | None = "Wk", discard_s: float = 0.0) -> float:
    """Fourth-power vibration dose value ``VDV = (integral a_w^4 dt)^(1/4)`` [m/s^1.75].

    Rectangle rule with ``dt = 1/fs`` over the weighted signal after ``discard_s`` seconds. For a sine of
    amplitude A over T seconds, VDV = A (3 T / 8)^(1/4); for Gaussian noise of RMS s, (3 T)^(1/4) s.
    """
    rate = _positive("fs", fs)
    aw = _discard(apply_weighting(a, rate, kind), rate, discard_s)
    return float(np.sum(aw**4) / rate) ** 0.25


def crest_factor(
    a: np.ndarray, fs: float | None = None, kind: str | None = None, discard_s: float = 0.0
) -> float:
    """Crest factor ``max|a| / rms(a)`` [-] (sqrt(2) for a sine, 3 to 4 for Gaussian noise).

    With ``kind`` (and then ``fs`` [Hz]) the signal is weighted first, as ISO 2631-1 defines it for
    choosing between the basic RMS method and VDV (crest factor above 9).
    """
    x = _signal("a", a)
    if kind is not None or discard_s:
        if fs is None:
            raise MewInputError("is needed to weight the signal or discard its start", where="fs")
        rate = _positive("fs", fs)
        x = _discard(apply_weighting(x, rate, kind), rate, discard_s)
    rms = float(np.sqrt(np.mean(x * x)))
    if rms == 0.0:
        raise MewInputError("is identically zero: crest factor undefined", where="a")
    return float(np.max(np.abs(x)) / rms)


# --------------------------------------------------------------------------------------------------
# road-holding and suspension metrics
# --------------------------------------------------------------------------------------------------
def dynamic_load_coefficient(contact_force: np.ndarray, static_load: float) -> float:
    """Dynamic load coefficient ``rms(F - F_static) / F_static`` [-].

    ``contact_force`` [N] is the tyre-road normal force (compression positive), ``static_load`` [N] > 0
    the static wheel load it is measured from.
    """
    f = _signal("contact_force", contact_force)
    f0 = _positive("static_load", static_load)
    return float(np.sqrt(np.mean((f - f0) ** 2)) / f0)


class ContactLoss(NamedTuple):
    """Time [s] and fraction [-] of samples with contact force at or below the threshold; loss events."""

    seconds: float
    fraction: float
    n_events: int


def contact_loss_time(contact_force: np.ndarray, dt: float, threshold: float = 0.0) -> ContactLoss:
    """Time with ``contact_force <= threshold`` [N]: ``(seconds, fraction, n_events)``.

    Each sample stands for ``dt`` [s]; ``n_events`` counts the separate runs of lost contact.
    """
    f = _signal("contact_force", contact_force)
    step = _positive("dt", dt)
    thr = _finite("threshold", threshold)
    lost = f <= thr
    n_lost = int(np.count_nonzero(lost))
    events = int(lost[0]) + int(np.count_nonzero(lost[1:] & ~lost[:-1]))
    return ContactLoss(seconds=n_lost * step, fraction=n_lost / f.size, n_events=events)


class WorkingSpace(NamedTuple):
    """Suspension travel used [m]: peak-to-peak, RMS about the static position (zero), min and max."""

    peak_to_peak: float
    rms: float
    minimum: float
    maximum: float


def working_space(susp_deflection: np.ndarray) -> WorkingSpace:
    """Suspension working space from the deflection [m] measured from the static equilibrium."""
    d = _signal("susp_deflection", susp_deflection)
    lo, hi = float(d.min()), float(d.max())
    return WorkingSpace(peak_to_peak=hi - lo, rms=float(np.sqrt(np.mean(d * d))), minimum=lo, maximum=hi)


def psd(x: np.ndarray, fs: float, nperseg: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD by Welch's method (Hann, 50 % overlap): ``(f [Hz], P [unit^2/Hz])``.

    ``sum(P) * df`` estimates the mean square of ``x``. ``nperseg`` defaults to the largest power of two
    not above an eighth of the samples (at least 256, at most the signal length).
    """
    sig = _signal("x", x)
    rate = _positive("fs", fs)
    if nperseg is None:
        seg = min(sig.size, max(256, 2 ** int(math.floor(math.log2(max(sig.size // 8, 1))))))
    else:
        if (
            isinstance(nperseg, bool)
            or not isinstance(nperseg, numbers.Integral)
            or not 2 <= nperseg <= sig.size
        ):
            raise MewInputError(f"must be an integer in [2, {sig.size}], got {nperseg!r}", where="nperseg")
        seg = int(nperseg)
    f, p = signal.welch(sig, fs=rate, window="hann", nperseg=seg, scaling="density", return_onesided=True)
    return f, p
