"""Sensitivity of a ride run to tiny perturbations: the divergence rate of nearby trajectories.

A unilateral wheel that leaves the road is an impact oscillator: every touch-down time depends on
the whole flight before it, so two runs on roads that differ by 1e-9 relative can drift apart
exponentially, ``d(t) ~ d0 exp(lambda t)``, until the difference is as large as the motion itself.
``lambda`` [1/s] estimated from such a pair is a finite-time estimate of the largest Lyapunov
exponent of the driven system (the two-trajectory method; no renormalisation: it is fitted while the
separation grows towards ``hi`` = 1e-2 of the motion's size, up to 16 e-foldings from 1e-9, before it
saturates; it scatters between roads and windows, so report it over several road seeds). ``lambda > 0`` means chaos: trajectory-level reproducibility is lost after
``ln(1/d0) / lambda`` seconds whatever the numerics, and only statistics (Wk RMS, DLC, contact-loss
share over a long record) can converge. ``lambda <= 0`` (contact kept, or a few flights that are
forgotten) means the run is reproduced to the perturbation's size.

The separation is measured on the state the master sees (body and hub position and velocity), each
channel scaled by its own RMS over the analysed span, so it is dimensionless and the same for the
co-simulation and for the monolithic event reference (:func:`vehicle.monolithic.simulate_events_reference`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mew.errors import MewInputError
from vehicle.master import RideResult
from vehicle.roads import RoadProfile

#: channels of a :class:`RideResult` the separation is measured on
CHANNELS: tuple[str, ...] = ("body_z", "body_v", "hub_z", "hub_v")


def perturbed_road(road: RoadProfile, rel: float, seed: int) -> RoadProfile:
    """``road`` with every height multiplied by ``1 + rel * N(0, 1)`` (independent per sample, seeded by
    ``seed``): the perturbation of issue 10 (``rel`` = 1e-9). Same distances and interpolation."""
    if not (np.isfinite(rel) and rel >= 0):
        raise MewInputError(f"must be a finite number >= 0, got {rel!r}", where="rel")
    rng = np.random.default_rng(int(seed))
    return RoadProfile(road.x, road.z * (1.0 + rel * rng.standard_normal(road.z.size)),
                       label=f"{road.label} x(1+{rel:g} N(0,1)) seed {seed}", interpolation=road.interpolation)


def separation(a: RideResult, b: RideResult, discard_s: float = 0.0) -> np.ndarray:
    """Dimensionless distance of two runs at each sample of ``a.t`` [-]: the RMS over :data:`CHANNELS`
    of ``(b - a) / rms(a)``, each channel's RMS taken after ``discard_s`` [s] (so 1 = as far apart
    as the motion is large). Both runs must share the time grid."""
    if a.t.shape != b.t.shape or not np.allclose(a.t, b.t, rtol=0, atol=1e-12):
        raise MewInputError("the two runs do not share a time grid", where="separation")
    i0 = int(round(discard_s / a.dt))
    sq = np.zeros(a.t.size)
    for name in CHANNELS:
        xa, xb = getattr(a, name), getattr(b, name)
        scale = float(np.sqrt(np.mean(xa[i0:] ** 2)))
        if scale == 0.0:
            raise MewInputError(f"channel {name} is identically zero: no motion to compare", where="separation")
        sq += ((xb - xa) / scale) ** 2
    return np.sqrt(sq / len(CHANNELS))


class Divergence(NamedTuple):
    """Fitted divergence: ``rate`` [1/s] (finite-time largest Lyapunov exponent), the fit span
    ``t0``..``t1`` [s], the separation at both ends ``d0``, ``d1`` [-] (envelopes), and whether the
    separation reached ``hi`` (``saturated``; then ``t1`` is the time it did)."""

    rate: float
    t0: float
    t1: float
    d0: float
    d1: float
    saturated: bool


def envelope(t: np.ndarray, d: np.ndarray, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Window maxima of ``d`` over consecutive windows of ``window_s`` [s] and the windows' mid times:
    the separation oscillates with the motion (zero crossings), its envelope grows smoothly."""
    dt = float(t[1] - t[0])
    k = max(1, int(round(window_s / dt)))
    n = (d.size // k) * k
    env = d[:n].reshape(-1, k).max(axis=1)
    tm = t[:n].reshape(-1, k).mean(axis=1)
    return tm, env


def divergence_rate(t: np.ndarray, d: np.ndarray, *, t_start: float = 0.5, hi: float = 1e-2,
                    window_s: float = 0.1) -> Divergence:
    """Least-squares slope of ``ln envelope(d)`` [1/s] from ``t_start`` [s] until the envelope first
    exceeds ``hi`` (or the end of the record): the exponential growth phase of two nearby
    trajectories. ``t`` [s], ``d`` [-] from :func:`separation`; ``window_s`` [s] the envelope window
    (about a body period / 10 to a few hop periods)."""
    tm, env = envelope(np.asarray(t, float), np.asarray(d, float), window_s)
    sel = tm >= t_start
    tm, env = tm[sel], env[sel]
    if tm.size < 3:
        raise MewInputError(f"record too short for a fit from {t_start:g} s in {window_s:g} s windows",
                            where="divergence_rate")
    over = np.nonzero(env > hi)[0]
    saturated = over.size > 0
    end = int(over[0]) + 1 if saturated else tm.size
    end = max(end, 3)
    tm, env = tm[:end], env[:end]
    floor = np.finfo(float).tiny
    slope = float(np.polyfit(tm, np.log(np.maximum(env, floor)), 1)[0])
    return Divergence(slope, float(tm[0]), float(tm[-1]), float(env[0]), float(env[-1]), saturated)
