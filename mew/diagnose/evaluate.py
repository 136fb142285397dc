"""The model side of the diagnosis: a model (parameters + physics terms) evaluated at a run's condition.

The same :class:`ModelSpec` is assembled per run: the run's hinge count (k_r, k_v and given damping
scale with N, :meth:`mew.params.WheelParams.with_hinges`), its speed (only when the model has the
``rotation`` term: a model without it ignores the speed, which is how a missing rotation shows),
its load (only with ``ground_contact``, only on ``support: ground`` runs) and the hub (``hub_mass``
only on ``support: free`` runs). FRFs come from one eigendecomposition of the first-order system per
run and evaluation (a few ms for 20 harmonics); a free hub gets a soft suspension (0.3 Hz bounce,
like the bungee cords of a free-suspension test) so that its rigid-body modes are not defective.
An exponential window on the measured FRFs is applied to the model too (evaluated at s = i w + 1/tau).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mew.diagnose import modal_cache as _mc
from mew.diagnose.modal_cache import (  # noqa: F401  (block_eig, per_system, SUSPENSION_HZ: also imported from here by fit.py and tests)
    _SYSTEMS,
    SUSPENSION_HZ,
    _Modal,
    _modal,
    _pole_factors,
    _remember,
    block_eig,
    per_system,
)
from mew.errors import MewWarning
from mew.linear import point_rows
from mew.params import SensorMass, WheelParams
from mew.system import System, assemble

#: parameters that are not WheelParams fields
PSEUDO = ("sensor_mass",)
HARMONICS = 20
HARMONICS_CONTACT = 40


@dataclass(frozen=True)
class ModelSpec:
    """A model: parameters (for ``params.hinges`` hinges), physics terms and assembly options."""

    params: WheelParams
    physics: tuple[str, ...]
    options: dict[str, Any] = field(default_factory=dict)
    hub_dofs: tuple[str, ...] | None = None

    def with_physics(self, add=(), remove=()) -> ModelSpec:
        ph = [t for t in self.physics if t not in remove]
        for t in add:
            if t not in ph:
                ph.append(t)
        return replace(self, physics=tuple(ph))


def get_value(spec: ModelSpec, name: str) -> float:
    p = spec.params
    if name == "sensor_mass":
        return float(p.sensor_masses[0].mass) if p.sensor_masses else 0.0
    if name.startswith("sensor_mass:"):
        return float(spec.options.get("_sensor_mass", {}).get(name.split(":", 1)[1], 0.0))
    if name in ("c_r", "c_v"):
        return float(p.damping()[0 if name == "c_r" else 1])
    return float(getattr(p, name))


def with_values(spec: ModelSpec, values: dict[str, float], sensor_angles: dict[str, float]) -> ModelSpec:
    """The spec with parameter values set (WheelParams fields, ``sensor_mass`` = one mass at every
    sensor angle, ``sensor_mass:<sensor>`` = one sensor's mass)."""
    kw: dict[str, Any] = {}
    p = spec.params
    c_r, c_v = p.damping()
    kw["c_r"], kw["c_v"] = c_r, c_v  # explicit: the Table 4 law would not follow a fit
    per_sensor = dict(spec.options.get("_sensor_mass", {}))
    common = None
    for k, v in values.items():
        if k == "sensor_mass":
            common = float(v)
        elif k.startswith("sensor_mass:"):
            per_sensor[k.split(":", 1)[1]] = float(v)
        elif k == "hinges":
            kw[k] = int(round(v))
        else:
            kw[k] = float(v)
    opts = dict(spec.options)
    if common is not None or per_sensor:
        masses = []
        for name, ang in sensor_angles.items():
            m = per_sensor.get(name, common if common is not None else 0.0)
            masses.append(SensorMass(float(ang), float(m)))
        kw["sensor_masses"] = tuple(masses)
        opts["_sensor_mass"] = per_sensor
    return replace(spec, params=replace(p, **kw), options=opts)


def run_params(spec: ModelSpec, condition: dict) -> WheelParams:
    N = int(condition.get("hinges", spec.params.hinges))
    p = spec.params
    if p.c_r is None or p.c_v is None:
        c_r, c_v = p.damping()
        p = replace(p, c_r=c_r, c_v=c_v)
    if N != p.hinges:
        p = p.with_hinges(N)
        if p.hinge_width_deg >= 360.0 / N:
            p = replace(p, hinge_width_deg=0.5 * 360.0 / N)
    return p


def _spec_key(spec: ModelSpec, condition: dict, sensor_frame: str) -> tuple:
    """Everything :func:`run_system` reads, exactly (float reprs round-trip): the spec and the
    condition's hinges, speed, load and support (not e.g. its excitation level)."""
    cond = (repr(condition.get("hinges", spec.params.hinges)), repr(condition.get("speed_kmh", 0.0)),
            repr(condition.get("load_n", 0.0)), repr(condition.get("support", "free")))
    return (repr(spec.params), spec.physics, repr(sorted(spec.options.items())), spec.hub_dofs, cond, sensor_frame)


def run_system(spec: ModelSpec, condition: dict, *, sensor_frame: str = "ring") -> System:
    """Assemble ``spec`` at a run's condition (module doc). The system is cached by the exact spec,
    condition and frame: runs that share a condition (the soft and hard runs of a hammer test, every
    position of a roving hammer) and the scores of a fitted model reuse one assembly and one modal
    solution (:func:`_modal`). Callers must not modify the returned system in place."""
    if not _mc.CACHE:
        return _run_system(spec, condition, sensor_frame)
    key = _spec_key(spec, condition, sensor_frame)
    hit = _SYSTEMS.get(key)
    if hit is not None:
        _SYSTEMS.move_to_end(key)
        return hit
    return _remember(_SYSTEMS, key, _run_system(spec, condition, sensor_frame))


def _run_system(spec: ModelSpec, condition: dict, sensor_frame: str) -> System:
    p = run_params(spec, condition)
    physics = list(spec.physics)
    speed = float(condition.get("speed_kmh", 0.0) or 0.0)
    load = float(condition.get("load_n", 0.0) or 0.0)
    support = condition.get("support", "free")
    if "rotation" not in physics or speed <= 0:
        speed = 0.0
        physics = [t for t in physics if t != "rotation"]
    contact = "ground_contact" in physics and support == "ground" and load > 0
    if not contact:
        physics = [t for t in physics if t != "ground_contact"]
        load = 0.0
    if "hub_mass" in physics and support != "free":
        physics = [t for t in physics if t != "hub_mass"]
    frame = "ground" if (contact or (speed > 0 and sensor_frame == "ground")) else "ring"
    if "hub_mass" in physics and speed > 0 and frame == "ring":
        frame = "ground" if sensor_frame == "ground" else frame
        if frame == "ring":
            physics = [t for t in physics if t != "hub_mass"]
    if "slack_hinges" in physics and speed > 0 and frame == "ground":
        physics = [t if t != "slack_hinges" else "discrete_hinges" for t in physics]
    harmonics = int(spec.options.get("harmonics", HARMONICS_CONTACT if contact else HARMONICS))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MewWarning)
        return assemble(p, physics, harmonics=harmonics, frame=frame, speed_kmh=speed, load_n=load,
                        hoop_tension=bool(spec.options.get("hoop_tension", True)),
                        hub_dofs=spec.hub_dofs, warn=False)


_ROWS: dict = {}


def _rows(system: System, angle: float, direction: str) -> np.ndarray:
    b = system.basis
    key = (b.n_max, b.include_n0, tuple(b.hub_dofs), round(float(angle), 9), direction, b.R)
    r = _ROWS.get(key)
    if r is None:
        if len(_ROWS) > 20000:
            _ROWS.clear()
        r = point_rows(system, float(angle), direction, relative=False)
        _ROWS[key] = r
    return r


def system_frf(system: System, freq: np.ndarray, exc_angle: float, exc_dir: str, channels,
               tau_s: float | None = None) -> np.ndarray:
    """H (channels, freq) of ``system``: response quantity per N at the channels' angles.

    Modal superposition on the first-order eigen-solution (:func:`_modal`, one per system, shared by
    every excitation point and channel set): H = sum_m (R V_m) (V^-1 B)_m / (s - lam_m), evaluated as
    (channels x 2n) @ (2n x lines); a direct solve per line when V is ill-conditioned."""
    import scipy.linalg as sla

    md = _modal(system)
    n, M, C, K = md.n, md.M, md.C, md.K
    f = _rows(system, exc_angle, exc_dir)
    R = np.array([_rows(system, c.angle_deg, c.direction) for c in channels])
    order = np.array([{"displacement": 0, "velocity": 1, "acceleration": 2}[c.quantity] for c in channels])
    if md.T is not None:
        f = md.T.T @ f
        R = R @ md.T
    B = np.zeros(2 * n, dtype=complex if np.iscomplexobj(K) else float)
    B[n:] = md.Minv @ f
    s = 2j * np.pi * np.asarray(freq, dtype=float)
    if tau_s:
        s = s + 1.0 / tau_s
    ok = md.lu is not None
    if ok:
        VB = sla.lu_solve(md.lu, B, check_finite=False)
        ok = bool(np.all(np.isfinite(VB)) and np.max(np.abs(VB)) * np.max(np.abs(md.V))
                  < 1e8 * (np.max(np.abs(B)) + 1e-300))
    H = np.empty((len(channels), len(s)), dtype=complex)
    if ok:
        P = _pole_factors(md, s)  # (2n, lines)
        for k in (0, 1, 2):
            m = order == k
            if not np.any(m):
                continue
            W = (R[m] @ md.V[:n] if k == 0 else R[m] @ md.V[n:]) * VB[None, :]
            H[m] = W @ P if k < 2 else (W @ P) * s[None, :]
        return H
    Z = K[None] + s[:, None, None] * C[None] + (s ** 2)[:, None, None] * M[None]
    q = np.linalg.solve(Z, np.broadcast_to(f.astype(complex)[None, :, None], (len(s), n, 1)))[..., 0].T
    for k in (0, 1, 2):
        m = order == k
        if np.any(m):
            H[m] = R[m] @ q * (s ** k)[None, :]
    return H


def predict_frf(spec: ModelSpec, obs, freq: np.ndarray | None = None) -> np.ndarray:
    """Model FRFs at an FrfObs's channels and lines (or ``freq``)."""
    frame = obs.channels[0].frame if obs.channels else "ring"
    system = run_system(spec, obs.condition, sensor_frame=frame)
    if ("slack_hinges" in system.physics and system.contact is None and not system.basis.hub_dofs
            and getattr(obs, "hits", None) is not None):
        # free run of recorded hits: equivalent linearisation per hit (mew.diagnose.slack)
        from mew.diagnose.slack import predict_slack_frf

        return predict_slack_frf(system, obs, obs.freq if freq is None else np.asarray(freq, float), system_frf)
    return system_frf(system, obs.freq if freq is None else freq, obs.exc_angle_deg, obs.exc_direction,
                      obs.channels, obs.exp_tau_s)


def model_modes(spec: ModelSpec, condition: dict, f_max: float = 300.0):
    """Modes of the model at a condition (dense eigen-solution, rigid and hub modes dropped)."""
    from mew.modes import modes

    system = run_system(spec, condition)
    ms = modes(system, method="dense", include_rigid=False)
    return [m for m in ms if m.f_hz <= f_max and m.kind not in ("rigid",)]


def pair_rows(rows, ms) -> list:
    """For each tabulated row the model mode it compares with: same n (nearest in frequency when the
    row has one), else the nearest in frequency; None when nothing pairs."""
    out = []
    for r in rows:
        cand = [m for m in ms if r.n is not None and m.n == r.n and m.kind != "hub"]
        if not cand:
            cand = [m for m in ms if m.kind != "hub"] if r.f_hz is not None else []
        if not cand:
            out.append(None)
            continue
        if r.f_hz is not None:
            out.append(min(cand, key=lambda m: abs(m.f_hz - r.f_hz)))
        else:
            out.append(min(cand, key=lambda m: m.f_hz))
    return out


def predict_modal(spec: ModelSpec, obs) -> list:
    fmax = max([r.f_hz for r in obs.rows if r.f_hz is not None] + [250.0]) * 1.5
    return pair_rows(obs.rows, model_modes(spec, obs.condition, f_max=fmax))
