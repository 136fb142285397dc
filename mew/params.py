"""Wheel parameters (SI) with validation, the paper's default wheel and hinge-count scaling.

Table 1 of the paper gives the geometry and density; the identified k_r, k_v and EI (Sec. 4.3) belong
to the 12-hinge wheel. Both foundation stiffnesses are the hinges smeared round the circumference, so
both scale with the hinge count N (per-hinge stiffness times N / (2 pi R)); EI is the ring's and does
not. Damping defaults come from the Table 4 calibration in :mod:`mew.damping`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from mew.damping import damping_for_hinges
from mew.errors import MewInputError, excerpt

PAPER_HINGES = 12


@dataclass(frozen=True)
class SensorMass:
    """A point mass fixed on the ring (an accelerometer): angle [deg, ring frame] and mass [kg]."""

    angle_deg: float
    mass: float


@dataclass(frozen=True)
class WheelParams:
    """Parameters of the ring-on-elastic-foundation wheel, SI units.

    rho [kg/m^3], h, b, R [m], EI [N m^2]; k_r, k_v [N/m^2] and c_r, c_v [N s/m^2] per unit length of ring
    for ``hinges`` hinges; ``c_r``/``c_v`` None means "calibrated on Table 4 for this hinge count".
    hub_mass [kg], hub_inertia [kg m^2] (used by the ``hub_mass`` term); sigma0 [Pa] hoop pre-stress
    (``pretension``); eta [-] structural loss factor (``hysteretic_damping``); eta_ring, eta_hinge [-]
    loss factors of the ring's bending (``ring_loss``) and of the hinges (``hinge_loss``); c_tread_r, c_tread_v
    [N s/m^2] viscous damping per length that does NOT scale with the hinge count (``tread_damping``: the
    ring's coating, not the hinges) and alpha_m [1/s] mass-proportional damping (``mass_damping``:
    :mod:`mew.terms.viscous`); hinge_width_deg [deg]
    angular width of each clasp, hinge_offset_deg [deg] angle of the first hinge (``discrete_hinges``);
    hinge_pretension [N] tension of each hinge at rest (``slack_hinges``); sensor_masses (``sensor_mass``).
    Local defects (:mod:`mew.terms.fields`), each a uniform stretch ``*_width_deg`` [deg] wide centred at
    ``*_center_deg`` [deg, ring frame]: kdef_depth [-] share of the foundation stiffness lost there
    (``foundation_defect``), eidef_depth [-] share of EI lost (``ring_defect``), mdef_mass [kg] mass
    added, spread uniformly (width 0: a point mass) (``mass_defect``).
    """

    rho: float = 2560.0
    h: float = 0.05
    b: float = 0.317
    R: float = 0.425
    EI: float = 1218.22
    k_r: float = 2.229e7
    k_v: float = -1.898e7
    c_r: float | None = None
    c_v: float | None = None
    hinges: int = PAPER_HINGES
    hub_mass: float = 20.0
    hub_inertia: float = 0.5
    sigma0: float = 0.0
    eta: float = 0.0
    eta_ring: float = 0.0
    eta_hinge: float = 0.0
    c_tread_r: float = 0.0
    c_tread_v: float = 0.0
    alpha_m: float = 0.0
    hinge_width_deg: float = 0.0
    hinge_offset_deg: float = 0.0
    hinge_pretension: float = 2000.0
    sensor_masses: tuple[SensorMass, ...] = field(default_factory=tuple)
    # --- local defects (mew.terms.fields) ---
    kdef_depth: float = 0.0
    kdef_width_deg: float = 30.0
    kdef_center_deg: float = 0.0
    eidef_depth: float = 0.0
    eidef_width_deg: float = 5.0
    eidef_center_deg: float = 0.0
    mdef_mass: float = 0.0
    mdef_width_deg: float = 0.0
    mdef_center_deg: float = 0.0

    def __post_init__(self) -> None:
        validate(self)

    # --- derived quantities ----------------------------------------------------------------------
    @property
    def A(self) -> float:
        """Ring cross-section area b*h [m^2]."""
        return self.b * self.h

    @property
    def rhoA(self) -> float:
        """Mass per unit length of ring [kg/m]."""
        return self.rho * self.A

    @property
    def ring_mass(self) -> float:
        """Ring mass 2 pi R rho A [kg]."""
        return 2 * math.pi * self.R * self.rhoA

    def damping(self) -> tuple[float, float]:
        """(c_r, c_v) [N s/m^2]: the given values, or the Table 4 law for this hinge count."""
        if self.c_r is not None and self.c_v is not None:
            return float(self.c_r), float(self.c_v)
        cr, cv = damping_for_hinges(self.hinges, paper_free_k_m)
        return (float(self.c_r) if self.c_r is not None else cr, float(self.c_v) if self.c_v is not None else cv)

    def per_hinge(self) -> tuple[float, float]:
        """Per-hinge radial and tangential stiffness [N/m]: k * 2 pi R / N."""
        s = 2 * math.pi * self.R / self.hinges
        return self.k_r * s, self.k_v * s

    def with_hinges(self, hinges: int) -> WheelParams:
        """The same wheel with another hinge count: k_r, k_v scale with N, EI does not.

        Damping given explicitly is kept per hinge too (scaled with N); None stays None (Table 4 law).
        c_tread_r, c_tread_v and alpha_m are not the hinges' and stay as they are.
        """
        _check_hinges(hinges)
        s = hinges / self.hinges
        return replace(
            self,
            hinges=int(hinges),
            k_r=self.k_r * s,
            k_v=self.k_v * s,
            c_r=None if self.c_r is None else self.c_r * s,
            c_v=None if self.c_v is None else self.c_v * s,
        )

    def undamped(self) -> WheelParams:
        """The same wheel without viscous or structural damping."""
        return replace(self, c_r=0.0, c_v=0.0, eta=0.0, eta_ring=0.0, eta_hinge=0.0, c_tread_r=0.0,
                       c_tread_v=0.0, alpha_m=0.0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (``mew.model/1`` params)."""
        d = asdict(self)
        d["sensor_masses"] = [asdict(s) for s in self.sensor_masses]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "params") -> WheelParams:
        """Build from a ``mew.model/1`` params dictionary; unknown keys and bad values are MewInputError.

        A given ``A`` must equal b*h (it is derived, not free).
        """
        if not isinstance(d, dict):
            raise MewInputError("must be an object", where=where)
        known = {f.name for f in fields(cls)}
        kw: dict[str, Any] = {}
        for k, v in d.items():
            if k == "A":
                continue
            if k not in known:
                raise MewInputError(f"unknown parameter {k!r} (known: {', '.join(sorted(known))})", where=where)
            if k == "sensor_masses":
                try:
                    v = tuple(SensorMass(float(s["angle_deg"]), float(s["mass"])) for s in v)
                except (TypeError, KeyError, ValueError) as exc:
                    raise MewInputError(
                        "must be a list of {angle_deg, mass}", where=f"{where}.sensor_masses"
                    ) from exc
            elif k == "hinges":
                if (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                        or v != int(v)):
                    raise MewInputError(f"must be a whole number, got {excerpt(v)}", where=f"{where}.hinges")
                v = int(v)
            elif v is not None:
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise MewInputError(f"must be a number, got {excerpt(v)}", where=f"{where}.{k}")
                try:
                    v = float(v)
                except OverflowError:  # an integer beyond 1.8e308
                    raise MewInputError("is beyond the range of a number", where=f"{where}.{k}") from None
            kw[k] = v
        try:
            p = cls(**kw)
            _check_ranges(p)
        except MewInputError as exc:
            raise MewInputError(str(exc), where=where) from None
        if "A" in d and d["A"] is not None and not math.isclose(float(d["A"]), p.A, rel_tol=1e-3):
            raise MewInputError(f"A = {d['A']} differs from b*h = {p.A:.6g}", where=f"{where}.A")
        return p


def paper_wheel(hinges: int = PAPER_HINGES, **overrides: Any) -> WheelParams:
    """The paper's wheel (Table 1 and the identified k_r, k_v, EI) scaled to ``hinges`` hinges."""
    base = WheelParams(**overrides) if overrides else WheelParams()
    return base if hinges == base.hinges else base.with_hinges(hinges)


#: largest hinge count a model may have (the discrete-hinge terms and the memory scale with it)
MAX_HINGES = 1000

#: physical ranges of the parameters (inclusive), wide around the paper's wheel: a value outside is a
#: typing or unit error (mm for m, N/mm^2 for N/m^2 ...), not a wheel. Units as in WheelParams. The hub
#: may be very heavy: 1e8 kg stands for a hub held fixed (the synthetic-data calibration goes there).
RANGES: dict[str, tuple[float, float, str]] = {
    "rho": (10.0, 3e4, "kg/m^3"), "h": (1e-4, 1.0, "m"), "b": (1e-3, 5.0, "m"), "R": (0.01, 10.0, "m"),
    "EI": (1e-3, 1e10, "N m^2"), "k_r": (1.0, 1e13, "N/m^2"), "k_v": (-1e13, 1e13, "N/m^2"),
    "c_r": (-1e9, 1e9, "N s/m^2"), "c_v": (-1e9, 1e9, "N s/m^2"), "c_tread_r": (-1e9, 1e9, "N s/m^2"),
    "c_tread_v": (-1e9, 1e9, "N s/m^2"), "alpha_m": (0.0, 1e5, "1/s"), "hub_mass": (0.0, 1e9, "kg"),
    "hub_inertia": (0.0, 1e9, "kg m^2"), "sigma0": (-1e10, 1e10, "Pa"), "eta": (0.0, 1.0, "-"),
    "hinge_width_deg": (0.0, 360.0, "deg"), "hinge_offset_deg": (-3600.0, 3600.0, "deg"),
    "hinge_pretension": (0.0, 1e8, "N"),
}


def _check_hinges(n: Any) -> None:
    if isinstance(n, bool) or not isinstance(n, int) or n < 3:
        raise MewInputError(f"hinges must be a whole number >= 3, got {n!r}")


def _check_ranges(p: WheelParams) -> None:
    """The physical ranges of a user's parameters (model files); internal constructions (a bare ring
    with k_r = 1e-300, ...) are not held to them."""
    if p.hinges > MAX_HINGES:
        raise MewInputError(f"hinges = {p.hinges} is outside the physical range 3..{MAX_HINGES}")
    for name, (lo, hi, unit) in RANGES.items():
        v = getattr(p, name)
        if v is not None and not (lo <= v <= hi):
            raise MewInputError(f"{name} = {v:g} is outside the physical range {lo:g}..{hi:g} {unit}")
    for i, s in enumerate(p.sensor_masses):
        if not (-3600.0 <= s.angle_deg <= 3600.0 and s.mass <= 1e3):
            raise MewInputError(f"sensor_masses[{i}] = {s} is outside the physical range (angle -3600..3600 deg, "
                                "mass 0..1000 kg)")


def validate(p: WheelParams) -> None:
    """Raise MewInputError naming the first bad parameter."""
    _check_hinges(p.hinges)
    for name in ("rho", "h", "b", "R", "EI"):
        v = getattr(p, name)
        if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise MewInputError(f"{name} must be a finite positive number, got {v!r}")
    for name in ("k_r", "k_v", "sigma0", "hinge_offset_deg", "c_tread_r", "c_tread_v"):
        v = getattr(p, name)
        if not isinstance(v, int | float) or not math.isfinite(v):
            raise MewInputError(f"{name} must be a finite number, got {v!r}")
    if p.k_r <= 0:
        raise MewInputError(f"k_r must be positive, got {p.k_r!r}")
    for name in ("c_r", "c_v"):
        v = getattr(p, name)
        if v is not None and (not isinstance(v, int | float) or not math.isfinite(v)):
            raise MewInputError(f"{name} must be a finite number or null, got {v!r}")
    for name in ("hub_mass", "hub_inertia", "eta", "eta_ring", "eta_hinge", "hinge_width_deg", "hinge_pretension",
                 "alpha_m"):
        v = getattr(p, name)
        if not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise MewInputError(f"{name} must be a finite number >= 0, got {v!r}")
    if p.hinge_width_deg >= 360.0 / p.hinges:
        raise MewInputError(
            f"hinge_width_deg = {p.hinge_width_deg} must be less than the hinge pitch 360/{p.hinges}"
        )
    for name in ("eta", "eta_ring", "eta_hinge"):
        if getattr(p, name) > 1:
            raise MewInputError(f"{name} (loss factor) = {getattr(p, name)} is above 1: not a structural loss factor")
    _validate_defects(p)
    for i, s in enumerate(p.sensor_masses):
        if not (math.isfinite(s.angle_deg) and math.isfinite(s.mass) and s.mass >= 0):
            raise MewInputError(f"sensor_masses[{i}] must have a finite angle and a mass >= 0, got {s}")


def _validate_defects(p: WheelParams) -> None:
    """The local-defect fields (mew.terms.fields): depths in [0, 1], widths in [0, 360] deg, mass >= 0."""
    for name in ("kdef_depth", "kdef_width_deg", "kdef_center_deg", "eidef_depth", "eidef_width_deg",
                 "eidef_center_deg", "mdef_mass", "mdef_width_deg", "mdef_center_deg"):
        v = getattr(p, name)
        if not isinstance(v, int | float) or not math.isfinite(v):
            raise MewInputError(f"{name} must be a finite number, got {v!r}")
    for name in ("kdef_depth", "eidef_depth"):
        if not 0.0 <= getattr(p, name) <= 1.0:
            raise MewInputError(f"{name} (share of stiffness lost) must be in [0, 1], got {getattr(p, name)!r}")
    for name in ("kdef_width_deg", "eidef_width_deg", "mdef_width_deg"):
        if not 0.0 <= getattr(p, name) <= 360.0:
            raise MewInputError(f"{name} must be in [0, 360] deg, got {getattr(p, name)!r}")
    if p.mdef_mass < 0:
        raise MewInputError(f"mdef_mass must be >= 0 kg, got {p.mdef_mass!r}")


def paper_free_k_m(hinges: int, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Modal stiffness [N/m^2] and mass per length [kg/m] of the paper's undamped free wheel with
    ``hinges`` hinges for harmonics ``n`` (Eq. 10): what mew.damping fits the Table 4 law with."""
    p = paper_wheel(hinges, c_r=0.0, c_v=0.0)
    k = p.EI * n**2 * (n**2 - 1) ** 2 / p.R**4 + p.k_r * n**2 + p.k_v
    m = p.rhoA * (1 + n**2)
    return k, m
