"""Harmonic basis of the inextensible ring and the kinematics of points on it.

The ring's in-plane motion relative to the hub is written (DESIGN.md section 4) as

    v(theta) = a0/2 + sum_n (a_n cos n theta + b_n sin n theta)      tangential [m]
    w(theta) = -v'(theta) = sum_n n (a_n sin n theta - b_n cos n theta)  radial, outward [m]

with theta measured on the ring from the contact point (bottom), increasing in the direction the material
moves when the wheel rolls forward. The degrees of freedom are ordered ``[a0?] a1 b1 a2 b2 ... aK bK``
followed by the hub's rigid-body coordinates when the ``hub_mass`` term is on.

Hub coordinates (absolute, in the wheel plane): ``x`` forward [m], ``z`` up [m], ``psi`` rotation in the
direction of increasing theta [rad]. A point of the ring at theta sits at R(-sin theta, -cos theta) in
(x, z) relative to the hub, so a hub translation (X, Z) moves it radially by -X sin theta - Z cos theta
and tangentially by -X cos theta + Z sin theta (this is harmonic n = 1: a1 = -X, b1 = Z).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HUB_DOF_NAMES = ("x", "z", "psi")


@dataclass(frozen=True)
class Basis:
    """Degree-of-freedom layout: ring harmonics ``n_min..n_max`` plus optional hub coordinates.

    ``n_min`` is 0 when the torsional n = 0 harmonic is kept, else 1.
    """

    n_max: int
    include_n0: bool = False
    hub_dofs: tuple[str, ...] = ()
    R: float = 0.425

    def __post_init__(self) -> None:
        for d in self.hub_dofs:
            if d not in HUB_DOF_NAMES:
                raise ValueError(f"hub dof {d!r} is not one of {HUB_DOF_NAMES}")

    # --- layout -------------------------------------------------------------------------------
    @property
    def n_ring(self) -> int:
        """Number of ring coordinates."""
        return 2 * self.n_max + (1 if self.include_n0 else 0)

    @property
    def size(self) -> int:
        """Total number of coordinates (ring + hub)."""
        return self.n_ring + len(self.hub_dofs)

    @property
    def harmonics(self) -> np.ndarray:
        """Harmonic number of every ring coordinate (length n_ring)."""
        ns = [0] if self.include_n0 else []
        for n in range(1, self.n_max + 1):
            ns += [n, n]
        return np.asarray(ns, dtype=int)

    @property
    def is_cos(self) -> np.ndarray:
        """True for a_n (cosine in v) coordinates, False for b_n, per ring coordinate."""
        flags = [True] if self.include_n0 else []
        for _ in range(1, self.n_max + 1):
            flags += [True, False]
        return np.asarray(flags, dtype=bool)

    @property
    def names(self) -> list[str]:
        """Coordinate names: 'a0', 'a1', 'b1', ..., then 'hub_x', 'hub_z', 'hub_psi'."""
        out = []
        for n, c in zip(self.harmonics, self.is_cos):
            out.append(f"{'a' if c else 'b'}{n}")
        out += [f"hub_{d}" for d in self.hub_dofs]
        return out

    def index(self, name: str) -> int:
        """Position of a coordinate by name."""
        return self.names.index(name)

    def pair(self, n: int) -> tuple[int, int]:
        """Indices of (a_n, b_n) for n >= 1."""
        if n < 1 or n > self.n_max:
            raise ValueError(f"harmonic {n} outside 1..{self.n_max}")
        base = (1 if self.include_n0 else 0) + 2 * (n - 1)
        return base, base + 1

    # --- shape functions ----------------------------------------------------------------------
    def shapes(self, theta: np.ndarray | float, deriv: int = 0, absolute: bool = True):
        """Rows of the tangential and radial shape functions (and their theta-derivatives).

        Returns ``(Pv, Pw)``, each of shape ``(len(theta), size)``, such that the ``deriv``-th theta
        derivative of v (resp. w) at theta is ``Pv @ q`` (resp. ``Pw @ q``) [m per unit coordinate].
        With ``absolute`` the hub columns add the rigid motion of the hub (absolute displacement);
        otherwise they are zero (displacement relative to the hub).
        """
        th = np.atleast_1d(np.asarray(theta, dtype=float))
        n = self.harmonics.astype(float)
        c = self.is_cos
        nth = np.outer(th, n)
        cos_, sin_ = np.cos(nth), np.sin(nth)
        pv = _dtrig(cos_, sin_, c, n, deriv)
        pw = -_dtrig(cos_, sin_, c, n, deriv + 1)
        if self.include_n0:
            pv[:, 0] = 0.5 if deriv == 0 else 0.0
            pw[:, 0] = 0.0
        k = deriv
        hub_v = np.zeros((th.size, len(self.hub_dofs)))
        hub_w = np.zeros((th.size, len(self.hub_dofs)))
        if absolute:
            for j, d in enumerate(self.hub_dofs):
                if d == "x":  # v = -X cos th, w = -X sin th
                    hub_v[:, j] = -np.cos(th + k * np.pi / 2)
                    hub_w[:, j] = -np.sin(th + k * np.pi / 2)
                elif d == "z":  # v = Z sin th, w = -Z cos th
                    hub_v[:, j] = np.sin(th + k * np.pi / 2)
                    hub_w[:, j] = -np.cos(th + k * np.pi / 2)
                else:  # psi: v = R psi
                    hub_v[:, j] = self.R if k == 0 else 0.0
        return np.hstack([pv, hub_v]), np.hstack([pw, hub_w])

    def down_gradient(self, theta: np.ndarray | float, deriv: int = 0) -> np.ndarray:
        """Rows ``h^(k)(theta)``: the k-th theta-derivative of d r_down / d q.

        ``r_down(theta) = R cos theta + h(theta) @ q`` is the downward distance of the ring point at theta
        below the hub's rest position, linear in q: r_down = (R + w) cos theta - v sin theta. An upward
        point force F at theta has the generalised force ``-F h(theta)``.
        """
        th = np.atleast_1d(np.asarray(theta, dtype=float))
        out = np.zeros((th.size, self.size))
        # Leibniz: d^k [w cos - v sin] = sum_j C(k,j) [w^(j) cos^(k-j) - v^(j) sin^(k-j)]
        from math import comb

        for j in range(deriv + 1):
            pv, pw = self.shapes(th, j, absolute=True)
            cosd = np.cos(th + (deriv - j) * np.pi / 2)[:, None]
            sind = np.sin(th + (deriv - j) * np.pi / 2)[:, None]
            out += comb(deriv, j) * (pw * cosd - pv * sind)
        return out

    def r_down(self, theta: np.ndarray | float, q: np.ndarray, deriv: int = 0) -> np.ndarray:
        """Downward position [m] of ring points below the hub rest position (k-th theta derivative)."""
        th = np.atleast_1d(np.asarray(theta, dtype=float))
        base = self.R * np.cos(th + deriv * np.pi / 2)
        return base + self.down_gradient(th, deriv) @ q


def _dtrig(cos_: np.ndarray, sin_: np.ndarray, is_cos: np.ndarray, n: np.ndarray, k: int) -> np.ndarray:
    """k-th theta-derivative of cos(n theta) (where is_cos) or sin(n theta), from precomputed cos/sin."""
    # d^k cos = n^k cos(x + k pi/2), d^k sin = n^k sin(x + k pi/2); the shift cycles cos -> -sin -> -cos -> sin
    r = k % 4
    sign_c = (1.0, -1.0, -1.0, 1.0)[r]
    sign_s = (1.0, 1.0, -1.0, -1.0)[r]
    if r % 2 == 0:
        out = np.where(is_cos, sign_c * cos_, sign_s * sin_)
    else:
        out = np.where(is_cos, sign_c * sin_, sign_s * cos_)
    return out * n**k


def ring_field_uniform(basis: Basis, q: np.ndarray, npts: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(theta, v, w) of the ring relative to the hub on a uniform grid of ``npts`` angles, by FFT.

    Equivalent to ``basis.shapes(theta, absolute=False)`` times q, but O(npts log npts).
    """
    X = np.zeros(npts // 2 + 1, dtype=complex)
    off = 1 if basis.include_n0 else 0
    if basis.include_n0:
        X[0] = q[0] / 2
    n = np.arange(1, basis.n_max + 1)
    a = q[off : off + 2 * basis.n_max : 2]
    b = q[off + 1 : off + 2 * basis.n_max : 2]
    if basis.n_max >= npts // 2:
        raise ValueError("grid too coarse for the harmonics")
    X[n] = (a - 1j * b) / 2
    X[n] *= 2  # one-sided: Re(sum) of the positive frequencies
    Xv = X.copy()
    Xv[0] *= 2  # irfft halves nothing at k = 0; compensate the factor 2/2 above
    v = np.fft.irfft(Xv, npts) * npts / 2
    Xw = np.zeros_like(X)
    Xw[n] = -1j * n * X[n]
    w = np.fft.irfft(Xw, npts) * npts / 2
    theta = 2 * np.pi * np.arange(npts) / npts
    return theta, v, w
