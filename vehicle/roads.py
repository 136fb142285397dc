"""Road excitation for the quarter-car ride study: one import point for every road.

The roads live in three modules with one job each; this module re-exports their public names so
``from vehicle.roads import ...`` keeps working:

- :mod:`vehicle.road_profile`: :class:`RoadProfile` (samples + interpolant) and :func:`road_inputs`
  (height, velocity and acceleration under a contact point moving at constant speed);
- :mod:`vehicle.iso8608`: ISO 8608 random roads (class law, seeded synthesis, the wheel band to
  100 Hz), Welch PSD estimate and classification;
- :mod:`vehicle.road_events`: bumps, cleats, potholes and measured profiles from CSV.

The contact-patch enveloping filter that any of these profiles can pass through is
:mod:`vehicle.enveloping`.
"""

from __future__ import annotations

from vehicle.iso8608 import (
    ISO8608_BAND,
    ISO8608_CLASSES,
    ISO8608_GD_N0,
    ISO8608_N0,
    WHEEL_BAND,
    WHEEL_DX,
    RoadClassification,
    classify_road,
    iso8608_class_of,
    iso8608_psd,
    iso8608_road,
    road_psd,
)
from vehicle.road_events import bump, cleat, pothole, read_road_csv
from vehicle.road_profile import RoadInputs, RoadProfile, road_inputs, step_cubics

__all__ = [
    "ISO8608_BAND",
    "ISO8608_CLASSES",
    "ISO8608_GD_N0",
    "ISO8608_N0",
    "WHEEL_BAND",
    "WHEEL_DX",
    "RoadClassification",
    "RoadInputs",
    "RoadProfile",
    "bump",
    "classify_road",
    "cleat",
    "iso8608_class_of",
    "iso8608_psd",
    "iso8608_road",
    "pothole",
    "read_road_csv",
    "road_inputs",
    "step_cubics",
    "road_psd",
]
