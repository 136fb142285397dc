"""Recordings (``mew.recording/1``), FRF estimation and modal extraction.

Light imports only: ``mew.io.modal`` (sdypy-EMA, matplotlib) is imported on its own.
"""

from mew.io.frf import ImpactWindow, convert_frf, estimate_frf, frf_as_quantity, remove_window_damping
from mew.io.recording import load_run, read_recording
from mew.io.types import Excitation, FrfData, Mode, Recording, Run, Sensor, TimeData
from mew.io.write import write_recording

__all__ = [
    "Excitation", "FrfData", "ImpactWindow", "Mode", "Recording", "Run", "Sensor", "TimeData",
    "convert_frf", "estimate_frf", "frf_as_quantity", "load_run", "read_recording", "remove_window_damping",
    "write_recording",
]
