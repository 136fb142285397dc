"""The road profile object and the road input under a moving contact point.

Conventions: SI units, distance ``x`` [m] along the road, height ``z`` [m] up positive. The vehicle
starts at distance ``x0_m`` (0 by default) at ``t = 0`` and drives at constant speed ``V`` [m/s], so the
contact point sees ``z(V t)``, ``z_dot = V dz/dx`` and ``z_ddot = V^2 d2z/dx2`` (:func:`road_inputs`).

Every profile is a :class:`RoadProfile` (samples ``x``, ``z`` plus a smooth interpolant giving height,
slope and second derivative anywhere inside the sampled range). The road generators live in
:mod:`vehicle.iso8608` (random roads and their spectra) and :mod:`vehicle.road_events` (bumps, cleats,
potholes, measured CSV profiles); :mod:`vehicle.roads` re-exports all of them.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.interpolate import Akima1DInterpolator, CubicSpline

from mew.errors import MewInputError

__all__ = ["RoadInputs", "RoadProfile", "road_inputs", "step_cubics"]

_INTERPOLATIONS = ("cubic", "makima")

# --------------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------------
def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise MewInputError(f"must be a real number, got {value!r}", where=name)
    v = float(value)
    if not math.isfinite(v):
        raise MewInputError(f"must be finite, got {v}", where=name)
    return v


def _positive(name: str, value: float) -> float:
    v = _finite(name, value)
    if v <= 0.0:
        raise MewInputError(f"must be > 0, got {v}", where=name)
    return v


def _non_negative(name: str, value: float) -> float:
    v = _finite(name, value)
    if v < 0.0:
        raise MewInputError(f"must be >= 0, got {v}", where=name)
    return v


def _seed(value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise MewInputError(f"must be a non-negative integer, got {value!r}", where="seed")
    if int(value) < 0:
        raise MewInputError(f"must be a non-negative integer, got {int(value)}", where="seed")
    return int(value)



# --------------------------------------------------------------------------------------------------
# the profile object
# --------------------------------------------------------------------------------------------------
@dataclass(eq=False)
class RoadProfile:
    """A road: heights ``z`` [m] (up positive) sampled at strictly increasing distances ``x`` [m].

    Between samples the road is the interpolant named by ``interpolation``:

    - ``"cubic"`` (default): a not-a-knot cubic spline, C2, so height, slope and second derivative are
      continuous and finite; best for smooth data (random roads, bumps). For a sinusoid sampled with
      ``k dx`` rad per step its height error is O((k dx)^4) and its second-derivative error about
      ``(k dx)^2 / 12`` relative.
    - ``"makima"``: the modified Akima interpolant, C1, with finite piecewise-continuous second
      derivative; it does not overshoot at steps, so cleats and rectangular potholes use it.

    Outside ``[x[0], x[-1]]`` the road is not defined: asking for it raises :class:`MewInputError`.
    """

    x: np.ndarray
    z: np.ndarray
    label: str = ""
    interpolation: str = "cubic"
    _interp: CubicSpline | Akima1DInterpolator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        try:
            x = np.array(self.x, dtype=float)
            z = np.array(self.z, dtype=float)
        except (TypeError, ValueError) as exc:
            raise MewInputError(f"x and z must be numeric arrays ({exc})", where="RoadProfile") from None
        if x.ndim != 1 or z.ndim != 1:
            raise MewInputError(
                f"x and z must be 1-D, got shapes {x.shape} and {z.shape}", where="RoadProfile"
            )
        if x.size != z.size:
            raise MewInputError(f"x has {x.size} samples but z has {z.size}", where="RoadProfile")
        if x.size < 2:
            raise MewInputError(f"needs at least 2 samples, got {x.size}", where="RoadProfile")
        for name, arr in (("x", x), ("z", z)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise MewInputError(
                    f"sample {bad[0]} is {arr[bad[0]]} (not finite)", where=f"RoadProfile.{name}"
                )
        step = np.diff(x)
        bad = np.flatnonzero(step <= 0.0)
        if bad.size:
            i = bad[0] + 1
            raise MewInputError(
                f"distances must increase strictly: x[{i}] = {x[i]} after x[{i - 1}] = {x[i - 1]}",
                where="RoadProfile.x",
            )
        if self.interpolation not in _INTERPOLATIONS:
            raise MewInputError(
                f"unknown interpolation {self.interpolation!r}; valid: {', '.join(_INTERPOLATIONS)}",
                where="RoadProfile.interpolation",
            )
        x.setflags(write=False)
        z.setflags(write=False)
        self.x, self.z = x, z
        if self.interpolation == "makima" and x.size >= 3:
            self._interp = Akima1DInterpolator(x, z, method="makima")
        else:
            # two samples: the spline degenerates to the straight line through them
            self._interp = CubicSpline(x, z, bc_type="not-a-knot")

    # ----------------------------------------------------------------------------------------------
    @property
    def length_m(self) -> float:
        """Covered distance ``x[-1] - x[0]`` [m]."""
        return float(self.x[-1] - self.x[0])

    @property
    def dx_m(self) -> float:
        """Median sample spacing [m]."""
        return float(np.median(np.diff(self.x)))

    @property
    def is_uniform(self) -> bool:
        """True when the samples are equally spaced (to 1e-6 relative)."""
        step = np.diff(self.x)
        return bool(np.all(np.abs(step - step.mean()) <= 1e-6 * step.mean()))

    def _query(self, xq: np.ndarray | float, name: str = "x") -> np.ndarray:
        q = np.asarray(xq, dtype=float)
        if q.size and not np.all(np.isfinite(q)):
            raise MewInputError("distances must be finite", where=name)
        tol = 1e-9 * max(1.0, abs(self.x[0]), abs(self.x[-1]))
        if q.size and (q.min() < self.x[0] - tol or q.max() > self.x[-1] + tol):
            raise MewInputError(
                f"distances [{q.min():.6g}, {q.max():.6g}] m leave the road"
                f"{' ' + repr(self.label) if self.label else ''}, "
                f"defined on [{self.x[0]:.6g}, {self.x[-1]:.6g}] m",
                where=name,
            )
        return np.clip(q, self.x[0], self.x[-1])

    def height(self, xq: np.ndarray | float) -> np.ndarray:
        """Height z [m] at distances ``xq`` [m]."""
        return self._interp(self._query(xq))

    def slope(self, xq: np.ndarray | float) -> np.ndarray:
        """Slope dz/dx [-] at distances ``xq`` [m]."""
        return self._interp(self._query(xq), 1)

    def curvature(self, xq: np.ndarray | float) -> np.ndarray:
        """Second derivative d2z/dx2 [1/m] at ``xq`` [m] (the small-slope curvature of the road).

        The exact geometric curvature is ``z'' / (1 + z'^2)^1.5``; for roads ``z'^2 << 1``.
        """
        return self._interp(self._query(xq), 2)

    def integral_to(self, xq: np.ndarray | float) -> np.ndarray:
        """Integral of the interpolant from ``x[0]`` to ``xq`` [m], in m^2 (its exact antiderivative)."""
        anti = self.__dict__.get("_anti")
        if anti is None:
            anti = self._interp.antiderivative()
            self.__dict__["_anti"] = anti
        return anti(self._query(xq))

    def evaluate(self, xq: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(z, dz/dx, d2z/dx2)`` at distances ``xq`` [m], units m, -, 1/m."""
        q = self._query(xq)
        return self._interp(q), self._interp(q, 1), self._interp(q, 2)


class RoadInputs(NamedTuple):
    """Road input under the contact point: distance x [m], height z [m], z_dot [m/s], z_ddot [m/s^2]."""

    x: np.ndarray
    z: np.ndarray
    z_dot: np.ndarray
    z_ddot: np.ndarray


def road_inputs(profile: RoadProfile, speed_mps: float, t: np.ndarray, x0_m: float = 0.0) -> RoadInputs:
    """Road height, vertical velocity and acceleration under a contact point moving at constant speed.

    The contact point is at ``x = x0_m + speed_mps * t``; ``z_dot = V dz/dx`` [m/s] and
    ``z_ddot = V^2 d2z/dx2`` [m/s^2] come from the profile's interpolant (see :class:`RoadProfile`).
    ``t`` [s] is any array of finite times; the covered distances must lie on the profile.
    """
    if not isinstance(profile, RoadProfile):
        raise MewInputError(f"must be a RoadProfile, got {type(profile).__name__}", where="profile")
    v = _non_negative("speed_mps", speed_mps)
    x0 = _finite("x0_m", x0_m)
    tt = np.asarray(t, dtype=float)
    if tt.size == 0:
        raise MewInputError("is empty", where="t")
    if not np.all(np.isfinite(tt)):
        raise MewInputError("contains NaN or infinite times", where="t")
    x = x0 + v * tt
    xq = profile._query(x, name="t")
    z = profile._interp(xq)
    z_dot = v * profile._interp(xq, 1)
    z_ddot = v * v * profile._interp(xq, 2)
    return RoadInputs(x=x, z=z, z_dot=z_dot, z_ddot=z_ddot)



def step_cubics(z: np.ndarray, z_dot: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The road the wheel feels inside each communication step: the cubic Hermite piece through the road's
    height and velocity at both ends of the step, as its second and third derivative at the step start.

    ``z`` [m], ``z_dot`` [m/s]: the road at the ``n + 1`` communication points ``t_k = k dt`` (``dt`` [s]).
    Over step k the wheel feels ``p(s) = z_k + z'_k s + a_k s^2/2 + j_k s^3/6`` (the FMU's road chain,
    ``fmu_src.wheel_pair``) with ``p(dt) = z_{k+1}`` and ``p'(dt) = z'_{k+1}``: with
    ``D0 = z_{k+1} - z_k - z'_k dt`` and ``D1 = z'_{k+1} - z'_k``,

        j_k = (6 D1 dt - 12 D0) / dt^3,     a_k = D1 / dt - j_k dt / 2.

    So the felt road is continuous in height and velocity from step to step (no jump for the tread spring
    at a restart), exact at every communication point, and equal to the road wherever it is one cubic over
    the step (error O(dt^4) on a smooth road). Returns ``(a, j)`` [m/s^2, m/s^3], each of ``n + 1``
    values; the last pair is the end of the last piece (``a_n = a_{n-1} + j_{n-1} dt``, ``j_n = j_{n-1}``),
    for outputs read at the final instant.
    """
    z = np.asarray(z, dtype=float)
    zd = np.asarray(z_dot, dtype=float)
    if z.shape != zd.shape or z.ndim != 1 or z.size < 2:
        raise MewInputError(f"z {z.shape} and z_dot {zd.shape} must be equal 1-D arrays of >= 2 samples",
                            where="step_cubics")
    h = _non_negative("dt", dt)
    if h <= 0:
        raise MewInputError("must be > 0", where="dt")
    d0 = z[1:] - z[:-1] - zd[:-1] * h
    d1 = zd[1:] - zd[:-1]
    j = (6.0 * d1 * h - 12.0 * d0) / h**3
    a = d1 / h - 0.5 * j * h
    return np.append(a, a[-1] + j[-1] * h), np.append(j, j[-1])
