"""What a physics term sees (the assembly context) and what it adds to (the system matrices)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from mew.basis import Basis
from mew.params import WheelParams


@dataclass
class Matrices:
    """Second-order matrices in physical units (generalised coordinates of :class:`mew.basis.Basis`).

    M mass [kg], G gyroscopic (skew) [N s/m], C viscous damping [N s/m], K stiffness incl. circulatory
    [N/m], Kh the imaginary (structural) part of a complex stiffness K + i Kh [N/m], f0 a static
    generalised force [N] (e.g. hinge pre-tension).
    """

    M: np.ndarray
    G: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Kh: np.ndarray
    f0: np.ndarray

    @classmethod
    def zeros(cls, size: int) -> Matrices:
        z = lambda: np.zeros((size, size))  # noqa: E731
        return cls(z(), z(), z(), z(), z(), np.zeros(size))

    def copy(self) -> Matrices:
        return Matrices(*(a.copy() for a in (self.M, self.G, self.C, self.K, self.Kh, self.f0)))


@dataclass
class Context:
    """Everything a term needs: parameters, layout, frame and spin rate.

    omega: spin rate [rad/s] (> 0 rolling forward); frame: 'ring' or 'ground'; hoop_tension: include
    the centrifugal hoop pre-stress sigma0 = rho Omega^2 R^2 with rotation; taut: mask of taut hinges for
    ``slack_hinges`` (None = all taut); c_r, c_v: viscous foundation damping [N s/m^2].
    """

    params: WheelParams
    basis: Basis
    frame: str = "ring"
    omega: float = 0.0
    hoop_tension: bool = True
    physics: tuple[str, ...] = ()
    taut: np.ndarray | None = None
    c_r: float = 0.0
    c_v: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def piR(self) -> float:
        return float(np.pi * self.params.R)

    def ring_slice(self) -> slice:
        return slice(0, self.basis.n_ring)

    def hinge_angles(self) -> np.ndarray:
        """Ring-frame angles of the hinges [rad]."""
        p = self.params
        return np.deg2rad(p.hinge_offset_deg) + 2 * np.pi * np.arange(p.hinges) / p.hinges


def harmonic_diag(basis: Basis, per_n) -> np.ndarray:
    """Diagonal over the ring coordinates of per_n(n) (n = 0 entries halved, as v = a0/2)."""
    n = basis.harmonics
    try:  # one call on all harmonics (the same IEEE operations as per int: exact); per n when the
        # function cannot take an array (a branch on n, math functions): per n it was 5 % of a diagnosis
        with np.errstate(all="raise"):
            vals = np.array(np.broadcast_to(np.asarray(per_n(np.asarray(n, dtype=np.int64)), dtype=float), n.shape))
    except (TypeError, ValueError, ArithmeticError):
        vals = np.array([per_n(int(k)) for k in n], dtype=float)
    if basis.include_n0:
        vals[0] *= 0.5
    d = np.zeros(basis.size)
    d[: basis.n_ring] = vals
    return np.diag(d)


def gauss_points(center: float, width: float, npts: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre points and weights (summing to 1) over [center - width/2, center + width/2]."""
    if width <= 0:
        return np.array([center]), np.array([1.0])
    x, w = _leggauss(int(npts))
    return center + 0.5 * width * x, 0.5 * w


@lru_cache(maxsize=16)
def _leggauss(npts: int) -> tuple[np.ndarray, np.ndarray]:
    """numpy's Gauss-Legendre nodes, cached (recomputed per hinge it was 15 % of a diagnosis)."""
    x, w = np.polynomial.legendre.leggauss(npts)
    x.flags.writeable = False
    w.flags.writeable = False
    return x, w
