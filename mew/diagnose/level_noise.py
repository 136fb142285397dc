"""The noise of a run hit harder than another, predicted from what does not depend on the level.

Why: the noise model (:mod:`mew.diagnose.noise`) takes each line's variance from the hit-to-hit
scatter about the run's H1 average. That is the noise only if every hit's response is the same FRF
times its force. Tension-only hinges break this in hard hits (:mod:`mew.diagnose.slack`): two hits of
1420 and 1720 N slacken the hinges differently, so their FRFs differ by far more than the sensors'
noise (on the FE truth at 250 N pre-tension: the channel scatter is 4 % of |H| at the median line of
the hard run against 0.36 % in the soft run, noise 1 % of each channel's RMS in both). Counted as
noise, that difference whitens away the very level effect the diagnosis looks for.

The additive noise of a hit does not depend on what the structure does. Per line and channel, the
estimate's variance is (:mod:`mew.io.frf`, "Unequal hits")

    Var H = P(f) sum_k V_k |F_k|^2 / (sum_k |F_k|^2)^2 = P(f) A(f),

V_k the response noise variance of hit k in the time domain (from its pre-trigger, summed over the
channels: :func:`pretrigger_variance`), |F_k|^2 its windowed force spectrum and P(f) the noise's
spectral shape per unit variance, the same in every run of the same sensors (an amplifier range or a
noise proportional to the signal scales V_k, not the shape). So a run's variance follows from a
reference run's: Var_run = Var_ref A_run / A_ref (:func:`predicted_variance`). The reference is the
softest run of the same sensors, exciter and condition; its hits are the least likely to differ.

Under a linear wheel the prediction and the run's own scatter estimate the same variance (the median
ratio of the channel scatter to the prediction, measured: 0.83-1.19 on 6 FE nulls of
benchmarks/slack_fe.py, 0.74-1.10 at its concealed level, 0.85-1.08 on 19 harmonic-generator
recordings with linear hinges, 8 and 4 sensors). When the run's own
scatter exceeds the prediction by more than :data:`LEVEL_SCATTER_RATIO`, its hits differ by more than
noise: a level effect, itself evidence (the located signature 'hit-to-hit scatter above the noise
grows with excitation level', :mod:`mew.diagnose.locate`). That run is then whitened by the
prediction (both the whole and the channel variance, for every hypothesis alike so that their chi2
stay comparable): a model that predicts each hit's own response (``slack_hinges``: the H1 average of
the per-hit tension-only responses) is then compared with the data at the sensors' noise, and a
linear one is left with the level effect in its residual. Runs below the ratio keep their own
scatter: on linear nulls nothing changes (the lead's benchmark of the present code stays valid).

The ratio statistic: the median over the run's selected lines and channels of ln(own / predicted),
both pooled over the same +-k lines with the same hit count, so under the null the two have the same
dof and the log ratio is symmetric about the log of the pre-trigger ratio's error. That error: ~90
pre-trigger samples per hit and channel, 2 hits and 8 channels per run, coloured noise (half pink) at
~4 samples per independent one: a relative error of ~sqrt(2 / (2 8 90 / 4)) = 0.15 per run, ~0.21 for
the ratio of two runs; a factor 2 is 3.3 of those (the nulls above: |ln ratio| <= 0.3). Where the
hard hits slacken differently it is 3-50 (FE: 43 at 250 N seed 0, 50 and 3.3 with 12 hinges; harmonic
generator 3.1-51); where they slacken alike it stays ~1 (the test cannot see a common change).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mew.diagnose.noise import NoiseModel
from mew.io.frf import _pulse_duration, exponential_window, force_window

#: a run's hit-to-hit channel scatter is 'above the noise' beyond this median ratio to the prediction (module doc)
LEVEL_SCATTER_RATIO = 2.0
#: levels at least this far apart (ratio) for a run to be compared with the softest
LEVEL_RATIO_MIN = 1.5
#: fewest pre-trigger samples per hit for a noise variance (as mew.io.frf.hit_noise_scales)
MIN_PRETRIGGER = 16


@dataclass
class LevelScatter:
    """A run's hit-to-hit scatter against its level-independent prediction (module doc): the reference
    run, the median variance ratio over the selected lines (``ratio``), the per-line ratio (median over
    channels) at the selected lines, and whether the run is whitened by the prediction (``applied``)."""

    reference: str
    ratio: float
    line_ratio: np.ndarray
    applied: bool

    def to_dict(self) -> dict:
        return {"reference_run": self.reference, "scatter_over_noise": round(float(self.ratio), 3),
                "whitened_by_prediction": bool(self.applied)}


def pretrigger_variance(force: np.ndarray, resp: np.ndarray) -> np.ndarray | None:
    """Noise variance [response unit^2] of each hit (hits,): the responses' variance before the hit's
    pulse (force peak minus 3 pulse lengths and 8 samples), summed over the channels. ``force`` (hits,
    N), ``resp`` (hits, channels, N) as recorded. None when a pre-trigger is shorter than
    :data:`MIN_PRETRIGGER` samples or silent (noise-free data)."""
    force = np.atleast_2d(np.asarray(force, dtype=float))
    out = np.empty(force.shape[0])
    for k in range(force.shape[0]):
        p = int(np.argmax(np.abs(force[k])))
        pre = p - 3 * _pulse_duration(force[k], p) - 8
        if pre < MIN_PRETRIGGER:
            return None
        out[k] = float(np.sum(np.var(resp[k, :, :pre], axis=1)))
    if not np.all(np.isfinite(out)) or np.min(out) <= 0:
        return None
    return out


#: a line is on the FFT grid k fs / n when k is within this of an integer
GRID_TOL = 1e-9


def _fft_lines(freq: np.ndarray, n: int, fs: float) -> np.ndarray | None:
    """The indices k of ``freq`` [Hz] on the ``n``-sample record's FFT grid k fs / n (what
    :func:`mew.io.estimate_frf` returns without zero padding), or None when a line is off it. There
    sum_t x_t exp(-2 pi i f t / fs) is the FFT's line k: ``numpy.fft.rfft`` gives it for every line in
    O(n log n), the same numbers to round-off (the explicit DFT matrix (n, lines) was 5 % of a
    diagnosis with two hammer levels, profiled)."""
    k = freq * n / fs
    ki = np.rint(k)
    if k.size == 0 or np.any(np.abs(k - ki) > GRID_TOL * np.maximum(1.0, np.abs(k))) or ki.min() < 0 \
            or ki.max() > n // 2:
        return None
    return ki.astype(int)


def noise_weight(hits, freq: np.ndarray, tau_s: float | None) -> np.ndarray:
    """A(f) = sum_k V_k |F_k|^2 / (sum_k |F_k|^2)^2 at ``freq`` [Hz] (module doc), F_k the hit's force
    through the estimate's force window and exponential window (:func:`mew.io.estimate_frf`'s)."""
    n = hits.force.shape[1]
    freq = np.asarray(freq, dtype=float)
    lines = _fft_lines(freq, n, hits.fs)
    E = None
    if lines is None:  # lines off the record's FFT grid: the DFT at them
        E = np.exp(-2j * np.pi * np.outer(np.arange(n) / hits.fs, freq))
    F2 = np.empty((hits.force.shape[0], len(freq)))
    for k, f in enumerate(hits.force):
        w = force_window(f, hits.fs)
        if tau_s:
            w = w * exponential_window(n, hits.fs, tau_s, int(np.argmax(np.abs(f))) / hits.fs)
        F2[k] = np.abs(np.fft.rfft(f * w)[lines] if E is None else (f * w) @ E) ** 2
    S = np.maximum(np.sum(F2, axis=0), 1e-300)
    return np.sum(hits.pre_var[:, None] * F2, axis=0) / S**2


def predicted_variance(ref, run) -> tuple[np.ndarray, np.ndarray]:
    """(whole, channel) per-line noise variance (channels, full-band lines) of FrfObs ``run`` predicted
    from the reference run ``ref``'s pooled variances, forces and pre-trigger (module doc)."""
    f = run.full.freq
    scale = noise_weight(run.hits, f, run.exp_tau_s) / noise_weight(ref.hits, f, ref.exp_tau_s)
    return ref.noise.sigma**2 * scale[None, :], ref.noise.sigma_channel**2 * scale[None, :]


def whiten_by_prediction(o, ref, var: tuple[np.ndarray, np.ndarray] | None = None, why: str = "") -> None:
    """Replace FrfObs ``o``'s noise model by its prediction from ``ref`` (:func:`predicted_variance`,
    or the given (whole, channel) variances): sigma, channel sigma, full-band sigma; dof of ``ref``."""
    var, var_ch = predicted_variance(ref, o) if var is None else var
    keep = np.searchsorted(o.full.freq, o.freq)
    src = (f"level-independent noise: run {ref.run_id!r}'s scatter times the force spectra and pre-trigger noise"
           + (f" ({why})" if why else ""))
    o.noise = NoiseModel(np.sqrt(var), ref.noise.nu, src, np.sqrt(var_ch))
    o.full_sigma = o.noise.sigma
    o.sigma = o.noise.sigma[:, keep]
    o.sigma_channel = o.noise.sigma_channel[:, keep]


def _eligible(o) -> bool:
    h = getattr(o, "hits", None)
    return (h is not None and getattr(h, "pre_var", None) is not None and h.force.shape[0] >= 2
            and o.noise.sigma_channel is not None and o.level is not None and o.level > 0
            and o.condition.get("support", "free") == "free")


def _group_key(o) -> tuple:
    cond = {k: v for k, v in o.condition.items() if k not in ("excitation_level", "level")}
    return (round(float(o.exc_angle_deg), 3), o.exc_direction, tuple(c.name for c in o.channels),
            tuple(sorted((k, str(v)) for k, v in cond.items())), len(o.full.freq), o.exp_tau_s)


def apply_level_noise(frf_obs: list) -> list[str]:
    """Compare every free run hit harder than the softest run of the same sensors, exciter and
    condition with its level-independent noise prediction (module doc); set ``o.level_scatter`` and,
    above :data:`LEVEL_SCATTER_RATIO`, whiten the run by the prediction. Returns notes for the report."""
    groups: dict[tuple, list] = {}
    for o in frf_obs:
        if _eligible(o):
            groups.setdefault(_group_key(o), []).append(o)
    notes = []
    for runs in groups.values():
        if len(runs) < 2:
            continue
        ref = min(runs, key=lambda o: o.level)
        for o in runs:
            if o is ref or o.level < LEVEL_RATIO_MIN * ref.level or not np.array_equal(o.full.freq, ref.full.freq):
                continue
            var, var_ch = predicted_variance(ref, o)
            keep = np.searchsorted(o.full.freq, o.freq)
            lr = np.log(o.noise.sigma_channel[:, keep] ** 2 / np.maximum(var_ch[:, keep], 1e-300))
            ratio = float(np.exp(np.median(lr)))
            applied = bool(ratio > LEVEL_SCATTER_RATIO)
            o.level_scatter = LevelScatter(ref.run_id, ratio, np.exp(np.median(lr, axis=0)), applied)
            if not applied:
                continue
            whiten_by_prediction(o, ref, (var, var_ch),
                                 f"this run's own hit-to-hit scatter is {ratio:.3g} x that: its hits differ by more than noise")
            notes.append(f"run {o.run_id!r}: hit-to-hit scatter {ratio:.3g} x the level-independent noise predicted "
                         f"from run {ref.run_id!r} (force spectra, pre-trigger): a level effect; the run is whitened "
                         f"by the prediction")
    return notes


__all__ = ["LEVEL_SCATTER_RATIO", "LevelScatter", "apply_level_noise", "noise_weight", "predicted_variance",
           "pretrigger_variance", "whiten_by_prediction"]
