"""The road one ride case drives on: band, contact-patch enveloping, level start and fade-in.

:func:`ride_road` is :func:`vehicle.study.case_road` with two more inputs, the road's spatial band
(``"iso"``: ISO 8608's 0.011-2.83 cycles/m sampled every 20 mm, the study's road until now, bit for
bit; ``"wheel"``: the ISO law continued to 20 cycles/m, 2.5 mm samples, so the road excites >= 100 Hz
at every speed from 20 km/h up, :data:`vehicle.iso8608.WHEEL_BAND`) and the contact-patch length
(0: point contact; otherwise the road is averaged over the patch, :func:`vehicle.enveloping.envelope`,
before it is levelled and faded in). A measured CSV profile goes through the same filter.

:func:`case_patch_length` is the patch of a study case's wheel (hinge count, car, tread), from
:func:`vehicle.enveloping.contact_patch`.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from mew.errors import MewInputError
from vehicle.enveloping import ContactPatch, contact_patch, envelope, winkler_envelope
from vehicle.iso8608 import ISO8608_BAND, WHEEL_BAND, WHEEL_DX, iso8608_road
from vehicle.road_events import read_road_csv
from vehicle.road_profile import RoadProfile, _non_negative, _positive

__all__ = ["BANDS", "DX_ISO", "case_patch_length", "ride_road", "validate_road_options"]

#: The study's ISO-band sample spacing [m] (vehicle.study.DX_ROAD).
DX_ISO = 0.02
#: Named bands: (n_min, n_max) [cycles/m] and sample spacing [m].
BANDS: dict[str, tuple[tuple[float, float], float]] = {"iso": (ISO8608_BAND, DX_ISO), "wheel": (WHEEL_BAND, WHEEL_DX)}


def _fade_in(x: np.ndarray, z: np.ndarray, ramp_m: float) -> np.ndarray:
    if ramp_m <= 0:
        return z
    s = np.clip((x - x[0]) / ramp_m, 0.0, 1.0)
    return z * (0.5 - 0.5 * np.cos(np.pi * s))


def validate_road_options(band: str, patch_length_m: float | None) -> None:
    """Raise :class:`MewInputError` for an unknown ``band`` or a patch length [m] that is not None or a
    finite number >= 0."""
    if band not in BANDS:
        raise MewInputError(f"unknown road band {band!r}; valid: {', '.join(BANDS)}", where="band")
    if patch_length_m is not None:
        _non_negative("patch_length_m", patch_length_m)


def ride_road(road_class: str, seed: int, speed_kmh: float, duration_s: float, run_in_s: float = 0.5, *,
              profile: str | Path | None = None, band: str = "iso", patch_length_m: float = 0.0,
              step_s: float | None = None, winkler: ContactPatch | None = None) -> RoadProfile:
    """The road of one case: ISO 8608 ``road_class`` and ``seed`` (or the measured CSV ``profile``),
    long enough for ``duration_s`` [s] at ``speed_kmh`` [km/h], in ``band`` ("iso" or "wheel"),
    averaged over ``patch_length_m`` [m], then shifted to start at x = 0, z = 0 and faded in with a
    half cosine over the first ``run_in_s`` [s] of travel.

    ``winkler``: a :class:`~vehicle.enveloping.ContactPatch` (its surface radius, tread stiffness and
    load): the road passes the non-linear Winkler patch (:func:`vehicle.enveloping.winkler_envelope`)
    instead of the moving average (``patch_length_m`` must then be 0).

    ``step_s`` [s], if given, is the communication step: a road exciting frequencies ``v n_max`` above
    the step's Nyquist frequency ``1 / (2 step_s)`` is refused (it would alias). For a measured
    profile ``n_max`` is the Nyquist frequency of its median spacing, ``1 / (2 dx)``.
    """
    v = _positive("speed_kmh", speed_kmh) / 3.6
    T = _positive("duration_s", duration_s)
    ramp = v * _non_negative("run_in_s", run_in_s)
    validate_road_options(band, patch_length_m)
    L = float(patch_length_m)
    if winkler is not None:
        if not isinstance(winkler, ContactPatch):
            raise MewInputError(f"must be a ContactPatch, got {type(winkler).__name__}", where="winkler")
        if L > 0:
            raise MewInputError("give either a moving-average patch length or a Winkler patch", where="patch_length_m")
        L = 8.0 * math.sqrt(2.0 * winkler.radius_m * 1.5 * winkler.load_n / winkler.tread_stiffness)  # 4a each end
    (n_min, n_max), dx = BANDS[band]
    if profile is not None:
        raw = read_road_csv(profile)
        n_max = 0.5 / raw.dx_m
        need = v * T + L
        if raw.length_m < need:
            raise MewInputError(f"the profile is {raw.length_m:g} m long; {T:g} s at {speed_kmh:g} km/h with a "
                                f"{L:g} m patch need {need:g} m", where=str(profile))
        label = f"measured profile {profile}"
    else:
        length = v * T + 4 * dx + 1.0 + L  # the patch eats L/2 at each end
        raw = iso8608_road(road_class, length_m=length, dx_m=dx, seed=seed, n_min=n_min, n_max=n_max)
        label = f"ISO 8608 {str(road_class).upper()}, seed {seed}"
    if step_s is not None:
        h = _positive("step_s", step_s)
        f = v * n_max
        if f > 0.5 / h:
            raise MewInputError(f"the road excites up to {f:.4g} Hz at {speed_kmh:g} km/h, above the Nyquist "
                                f"frequency {0.5 / h:.4g} Hz of a {h:g} s step: use a step <= {0.5 / f:.3g} s",
                                where="step")
    if winkler is not None:
        road = winkler_envelope(raw, winkler.radius_m, winkler.tread_stiffness, winkler.load_n)
        label += f", Winkler patch (rho {winkler.radius_m:.4g} m)"
    else:
        road = envelope(raw, L)
        if L > 0:
            label += f", enveloped over {L * 1e3:.4g} mm"
    x = road.x - road.x[0]
    z = _fade_in(x, road.z - road.z[0], ramp)
    return RoadProfile(x, z, label=label)


def case_patch_length(hinges: int, car, tread_stiffness: float) -> float:
    """Contact-patch length [m] of the paper's wheel with ``hinges`` hinges under ``car``
    (:class:`vehicle.quarter_car.QuarterCar`) on a tread of ``tread_stiffness`` [N/m]; 0 (a point) for a
    ring pinned to the road (``tread_stiffness`` 0, the paper's contact)."""
    from mew.params import paper_wheel

    if tread_stiffness == 0:
        return 0.0

    p = paper_wheel(hinges)
    return _patch_length(int(hinges), float(car.static_load(p.hub_mass, p.ring_mass)), float(tread_stiffness))


@functools.lru_cache(maxsize=256)
def _patch_length(hinges: int, load_n: float, tread_stiffness: float) -> float:
    """:func:`case_patch_length` by value, cached: a sweep asks for the same patch for every seed (the static
    contact solve is about a third of a native ride case's CPU time otherwise)."""
    from mew.params import paper_wheel

    patch = contact_patch(paper_wheel(hinges), load_n, tread_stiffness)
    if not math.isfinite(patch.length_m):  # pragma: no cover - surface_patch raises before
        raise MewInputError("no finite contact patch", where="tread_stiffness")
    return patch.length_m
