"""The quarter car's body and suspension: plain Python, integrated exactly between communication steps.

Layout (heights up positive, measured from the static equilibrium):

    body  m_b  z_b            sprung mass (default 350 kg per corner)
     |  spring k, damper c    strut; optional damper curve and bump stops
    hub   (inside the wheel FMU: the unsprung mass, the MEW ring is the tyre)

Strut convention: travel ``s = z_b - z_h`` [m] (extension / rebound positive), travel rate
``v = v_b - v_h`` [m/s]; the strut force ``F(s, v)`` [N] is the perturbation of the strut's tension
about the static preload (positive pulls body and hub together). So the body obeys
``m_b z_b'' = -F`` and the hub gets the upward perturbation ``+F``; the wheel FMU's input, the
TOTAL force of the suspension on the hub positive DOWNWARD, is ``F_susp = m_b g - F``.
Static equilibrium: the wheel carries ``load_n = (m_b + m_hub + m_ring) g``.

Why the body is plain Python and not a second FMU: one fewer FMU per case (half the FMI calls and
per-step overhead), and no algebraic loop, because the wheel FMU takes a force and returns motion:
the master reads the hub's motion, evaluates the strut force from the body state (no feedthrough),
hands it to the wheel, and advances the body over the same step with the hub motion as its input.

Body integration over one communication step [t, t + dt], given the hub's motion at both ends (the
master steps the wheel first):

* linear strut (default): exact. The body is a 2-state linear system ``x' = A x + B u`` with
  ``x = (z_b, v_b)`` and the hub motion ``u = (z_h, v_h)`` as input, taken linear in time between the
  two samples (first-order hold, ``hold="foh"``) or held at its start value (``hold="zoh"``); the
  step is ``x+ = Phi x + Gamma0 u_k + Gamma1 (u_k+1 - u_k)`` from one ``expm`` of the augmented matrix,
  computed once per step size.
* nonlinear strut (damper curve or bump stops): classical RK4 on the same interpolated hub motion
  with ``substeps`` sub-steps per communication step (the force is piecewise linear, so RK4 is exact
  to O(h^4) away from the kinks and first-order across them).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from mew.errors import MewInputError

G = 9.81


def check_number(name: str, value: float, *, positive: bool = False, non_negative: bool = False) -> float:
    """``value`` as a finite float (a bool is refused), optionally > 0 or >= 0.

    Anything else raises a MewInputError naming ``name``.
    """
    if isinstance(value, bool):
        raise MewInputError(f"must be a number, got {value!r}", where=name)
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MewInputError(f"must be a number, got {value!r}", where=name) from None
    if not math.isfinite(v):
        raise MewInputError(f"must be finite, got {v}", where=name)
    if positive and v <= 0:
        raise MewInputError(f"must be positive, got {v:g}", where=name)
    if non_negative and v < 0:
        raise MewInputError(f"must be >= 0, got {v:g}", where=name)
    return v


@dataclass(frozen=True)
class DamperCurve:
    """Piecewise-linear damper force [N] against travel rate [m/s], linearly extrapolated beyond the ends.

    ``velocity`` strictly increasing [m/s] (negative = compression, positive = rebound) and ``force``
    [N] (strut tension perturbation: negative in compression, positive in rebound) must pass through
    (0, 0), so the curve dissipates energy only when it stays in the first and third quadrants.
    """

    velocity: tuple[float, ...]
    force: tuple[float, ...]
    _v: np.ndarray = field(init=False, repr=False, compare=False)
    _f: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = np.array([check_number("damper_curve.velocity", x) for x in self.velocity])
        f = np.array([check_number("damper_curve.force", x) for x in self.force])
        if v.size != f.size or v.size < 2:
            raise MewInputError(f"needs >= 2 (velocity, force) pairs of equal length, got {v.size} and {f.size}",
                                where="damper_curve")
        if np.any(np.diff(v) <= 0):
            raise MewInputError("velocities must increase strictly", where="damper_curve.velocity")
        if abs(float(np.interp(0.0, v, f))) > 1e-9 * max(1.0, float(np.abs(f).max())):
            raise MewInputError("the curve must pass through (0 m/s, 0 N)", where="damper_curve")
        if np.any(f * v < 0):
            raise MewInputError("force must have the sign of the velocity (a damper dissipates)",
                                where="damper_curve.force")
        object.__setattr__(self, "velocity", tuple(v.tolist()))
        object.__setattr__(self, "force", tuple(f.tolist()))
        object.__setattr__(self, "_v", v)
        object.__setattr__(self, "_f", f)

    @classmethod
    def asymmetric(cls, c_rebound: float = 2000.0, c_compression: float = 1000.0, knee_mps: float = 0.1,
                   c_rebound_high: float | None = None, c_compression_high: float | None = None) -> DamperCurve:
        """Two-slope curve: low-speed rates c [N s/m] up to ``knee_mps`` [m/s], then the high-speed rates
        (default: half the low-speed ones, the usual blow-off digression)."""
        cr = check_number("c_rebound", c_rebound, positive=True)
        cc = check_number("c_compression", c_compression, positive=True)
        k = check_number("knee_mps", knee_mps, positive=True)
        crh = cr / 2 if c_rebound_high is None else check_number("c_rebound_high", c_rebound_high,
                                                                  positive=True)
        cch = cc / 2 if c_compression_high is None else check_number("c_compression_high", c_compression_high,
                                                                      positive=True)
        return cls((-2 * k, -k, 0.0, k, 2 * k), (-cc * k - cch * k, -cc * k, 0.0, cr * k, cr * k + crh * k))

    def __call__(self, v: float) -> float:
        """Force [N] at travel rate ``v`` [m/s]."""
        vs, fs = self._v, self._f
        if v <= vs[0]:
            return float(fs[0] + (fs[1] - fs[0]) / (vs[1] - vs[0]) * (v - vs[0]))
        if v >= vs[-1]:
            return float(fs[-1] + (fs[-1] - fs[-2]) / (vs[-1] - vs[-2]) * (v - vs[-1]))
        return float(np.interp(v, vs, fs))


@dataclass(frozen=True)
class BumpStops:
    """Stiff springs engaging beyond a travel: ``stiffness`` [N/m] past ``compression_m`` [m] of
    compression (``s < -compression_m``) or ``rebound_m`` [m] of rebound (``s > rebound_m``)."""

    compression_m: float = 0.07
    rebound_m: float = 0.09
    stiffness: float = 5.0e5

    def __post_init__(self) -> None:
        check_number("bump_stops.compression_m", self.compression_m, positive=True)
        check_number("bump_stops.rebound_m", self.rebound_m, positive=True)
        check_number("bump_stops.stiffness", self.stiffness, positive=True)

    def __call__(self, s: float) -> float:
        """Extra strut force [N] at travel ``s`` [m] (negative when compressed onto the stop)."""
        if s < -self.compression_m:
            return self.stiffness * (s + self.compression_m)
        if s > self.rebound_m:
            return self.stiffness * (s - self.rebound_m)
        return 0.0


@dataclass(frozen=True)
class QuarterCar:
    """Body and suspension of one corner (SI): ``body_mass`` [kg], ``spring_k`` [N/m], ``damper_c``
    [N s/m] (used when ``damper_curve`` is None), optional ``damper_curve`` and ``bump_stops``."""

    body_mass: float = 350.0
    spring_k: float = 20.0e3
    damper_c: float = 1.5e3
    damper_curve: DamperCurve | None = None
    bump_stops: BumpStops | None = None

    def __post_init__(self) -> None:
        check_number("body_mass", self.body_mass, positive=True)
        check_number("spring_k", self.spring_k, positive=True)
        check_number("damper_c", self.damper_c, non_negative=True)

    @property
    def linear(self) -> bool:
        """True without damper curve and bump stops (then the exact body step and the monolithic
        reference apply)."""
        return self.damper_curve is None and self.bump_stops is None

    def strut_force(self, s: float, v: float) -> float:
        """Strut tension perturbation [N] at travel ``s`` [m] and travel rate ``v`` [m/s] (module docstring)."""
        f = self.spring_k * s
        f += self.damper_c * v if self.damper_curve is None else self.damper_curve(v)
        if self.bump_stops is not None:
            f += self.bump_stops(s)
        return f

    def static_load(self, hub_mass: float, ring_mass: float) -> float:
        """Static wheel load [N]: ``(m_b + m_hub + m_ring) g``."""
        return (self.body_mass + check_number("hub_mass", hub_mass, positive=True)
                + check_number("ring_mass", ring_mass, non_negative=True)) * G

    def static_suspension_force(self) -> float:
        """F_susp at static equilibrium [N]: the body's weight."""
        return self.body_mass * G

    def body_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear body model ``x' = A x + B u``, ``x = (z_b, v_b)``, ``u = (z_h, v_h)``."""
        m, k, c = self.body_mass, self.spring_k, self.damper_c
        A = np.array([[0.0, 1.0], [-k / m, -c / m]])
        B = np.array([[0.0, 0.0], [k / m, c / m]])
        return A, B

    def stepper(self, dt: float, *, hold: str = "foh", substeps: int = 4) -> BodyStepper:
        """The body integrator over communication steps of ``dt`` [s] (see module docstring)."""
        return BodyStepper(self, dt, hold=hold, substeps=substeps)


class BodyStepper:
    """Advances the body state ``(z_b, v_b)`` over one communication step given the hub motion at both ends."""

    def __init__(self, car: QuarterCar, dt: float, *, hold: str = "foh", substeps: int = 4) -> None:
        self.car = car
        self.dt = check_number("step", dt, positive=True)
        if hold not in ("foh", "zoh"):
            raise MewInputError(f"must be 'foh' or 'zoh', got {hold!r}", where="hold")
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise MewInputError(f"must be a whole number >= 1, got {substeps!r}", where="substeps")
        self.hold = hold
        self.substeps = substeps
        if car.linear:
            A, B = car.body_matrices()
            M = np.zeros((6, 6))
            M[:2, :2] = A * self.dt
            M[:2, 2:4] = B * self.dt
            M[2:4, 4:6] = np.eye(2)
            E = expm(M)
            phi, g0, g1 = E[:2, :2], E[:2, 2:4], E[:2, 4:6]
            if hold == "zoh":
                g1 = np.zeros((2, 2))
            # scalars: the per-step update is a handful of multiplications, no numpy call overhead
            self._p = tuple(float(x) for x in phi.ravel())
            self._g0 = tuple(float(x) for x in g0.ravel())
            self._g1 = tuple(float(x) for x in g1.ravel())

    def step(self, zb: float, vb: float, zh0: float, vh0: float, zh1: float, vh1: float) -> tuple[float, float]:
        """Body state [m, m/s] at the end of the step from the state at its start and the hub's
        displacement and velocity at the start (``zh0, vh0``) and the end (``zh1, vh1``)."""
        if self.car.linear:
            p, g0, g1 = self._p, self._g0, self._g1
            dz, dv = zh1 - zh0, vh1 - vh0
            return (p[0] * zb + p[1] * vb + g0[0] * zh0 + g0[1] * vh0 + g1[0] * dz + g1[1] * dv,
                    p[2] * zb + p[3] * vb + g0[2] * zh0 + g0[3] * vh0 + g1[2] * dz + g1[3] * dv)
        return self._rk4(zb, vb, zh0, vh0, zh1, vh1)

    def _rk4(self, zb: float, vb: float, zh0: float, vh0: float, zh1: float, vh1: float) -> tuple[float, float]:
        car, n = self.car, self.substeps
        h = self.dt / n
        inv_m = 1.0 / car.body_mass
        foh = self.hold == "foh"
        dz, dv = (zh1 - zh0, vh1 - vh0) if foh else (0.0, 0.0)

        def acc(tau: float, z: float, v: float) -> float:
            zh = zh0 + dz * tau
            vh = vh0 + dv * tau
            return -car.strut_force(z - zh, v - vh) * inv_m

        for i in range(n):
            t0, tm, t1 = i / n, (i + 0.5) / n, (i + 1) / n
            a1 = acc(t0, zb, vb)
            z2, v2 = zb + 0.5 * h * vb, vb + 0.5 * h * a1
            a2 = acc(tm, z2, v2)
            z3, v3 = zb + 0.5 * h * v2, vb + 0.5 * h * a2
            a3 = acc(tm, z3, v3)
            z4, v4 = zb + h * v3, vb + h * a3
            a4 = acc(t1, z4, v4)
            zb, vb = (zb + h / 6 * (vb + 2 * v2 + 2 * v3 + v4), vb + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4))
        return zb, vb


def parse_damper_table(pairs: Sequence[tuple[float, float]]) -> DamperCurve:
    """A :class:`DamperCurve` from ``(velocity [m/s], force [N])`` pairs in any order."""
    pts = sorted((float(v), float(f)) for v, f in pairs)
    return DamperCurve(tuple(p[0] for p in pts), tuple(p[1] for p in pts))
