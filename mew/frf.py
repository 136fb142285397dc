"""Frequency response functions at sensor and excitation angles.

``frf(system, freqs_hz, excitations, responses)`` returns H[response, excitation, frequency] in the
response's unit per newton (m/N, m/s/N or m/s^2/N) from the full (unreduced) model: one eigen-
decomposition of the first-order system, then a modal sum per frequency line (exact for a
diagonalisable system, including gyroscopic, circulatory and hysteretic terms; a direct solve per line
otherwise). Angles are in the system's frame; forces and responses are radial (outward +) or tangential.
"""

from __future__ import annotations

import numpy as np

from mew.linear import PointForce, PointResponse, build, state_space_matrices
from mew.linear import frf as ss_frf
from mew.system import System


def frf(system: System, freqs_hz, excitations, responses) -> np.ndarray:
    """H[out, in, f] for PointForce excitations and PointResponse responses (see module docstring)."""
    excitations = [e if not isinstance(e, int | float) else PointForce(float(e)) for e in excitations]
    model = build(system, excitations, responses)
    A, B, C, D = state_space_matrices(model)
    return ss_frf(A, B, C, D, np.asarray(freqs_hz, dtype=float))


def sensor_frf(system: System, freqs_hz, excitation_deg: float, sensor_deg, *, direction: str = "radial",
               excitation_direction: str = "radial", quantity: str = "acceleration") -> np.ndarray:
    """H[sensor, f]: responses at sensor_deg (list) to one force at excitation_deg [unit/N]."""
    outs = [PointResponse(float(a), direction, quantity) for a in np.atleast_1d(sensor_deg)]
    H = frf(system, freqs_hz, [PointForce(float(excitation_deg), excitation_direction)], outs)
    return H[:, 0, :]
