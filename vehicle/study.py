"""The hinge-count ride study: quarter-car cases through the wheel FMU, metrics, sweeps, summary, files.

A case (:class:`RideCase`) is one hinge count, speed, ISO 8608 road class and road seed. Its road is
``iso8608_road(class, seed=seed)`` long enough for the run, shifted to start at height 0 and faded in
with a half-cosine over the first ``run_in_s`` seconds of travel (so the car starts at rest on a
level road instead of being kicked by a step); the metrics leave out the first ``discard_s`` seconds
(run-in and the Wk filter's transient). The same seed gives the same road for every hinge count, so
hinge counts are compared on identical roads (paired).

Metrics per case (one row of ``ride.csv`` / ``ride.json``):

awk_rms [m/s^2]     ISO 2631-1 Wk-weighted RMS body acceleration
rms [m/s^2]         unweighted RMS body acceleration
vdv [m/s^1.75]      Wk-weighted vibration dose value over the analysed span
crest_factor [-]    of the Wk-weighted body acceleration
dlc [-]             dynamic load coefficient rms(F - F_static) / F_static of the contact force
contact_loss_s [s]  time with contact force <= 0 (flight, unilateral wheel), contact_loss_events
working_space_pp [m] peak-to-peak suspension travel, travel_rms [m]
travel_max [m]      largest |strut travel| about static; rattle_used [-] the larger of compression /
                    bump-stop compression_m and extension / rebound_m (the car's bump stops, else the
                    :class:`vehicle.quarter_car.BumpStops` defaults 0.07 / 0.09 m): 1 = the stop is reached

Study defaults (issue 10; :data:`STUDY_ROAD`, used by ``mew ride``, ``mew demo`` and
benchmarks/ride_grid.py): the road band the wheel feels (``band="wheel"``, to 20 cycles/m) enveloped
over the wheel's own static contact patch (``patch_length_m=None``). A bare :class:`RideCase` keeps the
old point-contact ISO band (``band="iso", patch_length_m=0``) so the earlier benchmarks and tests
reproduce.

Sweeps run serially, on local processes (``concurrent.futures.ProcessPoolExecutor``) or on a Dask
cluster (a ``distributed.Client`` for a scheduler address or a given cluster): the FMU file is sent
to the workers as bytes, and each worker process writes and extracts its own copy once
(:func:`vehicle.slaves.extracted_fmu`), so no shared file system is needed.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mew.errors import MewInputError
from mew.params import paper_wheel
from vehicle import comfort
from vehicle.master import RideResult, cosimulate, time_grid
from vehicle.quarter_car import QuarterCar
from vehicle.ride_roads import case_patch_length, ride_road, validate_road_options
from vehicle.roads import ISO8608_GD_N0, RoadProfile, read_road_csv
from vehicle.slaves import FmuWheel, StateSpaceWheel

SCHEMA = "mew.ride/1"
#: Columns of ride.csv, in order.
COLUMNS: tuple[str, ...] = (
    "hinges", "speed_kmh", "road_class", "seed", "awk_rms", "rms", "vdv", "crest_factor", "dlc",
    "contact_loss_s", "contact_loss_events", "working_space_pp", "travel_rms", "load_n",
    "duration_s", "step_s", "wall_s", "contact", "tread_stiffness", "hinge_model",
    "tread_damping", "body_mass", "preset", "travel_max", "rattle_used", "contact_loss_share", "wheel",
)
#: Contact modes of the wheel (``--contact``): the paper's ring pinned to the road (no tread), a
#: bilateral tread spring, a unilateral tread (the wheel flies, exact events). Pinned and bilateral
#: hold in tension (the paper's linear model); ``contact_loss_s`` is then the time the contact force
#: is negative (the wheel would have left the road).
CONTACT_MODES: tuple[str, ...] = ("pinned", "bilateral", "unilateral")
#: The stand-in wheel (pure-Python state space) instead of an FMU, for tests without the FMU.
STATESPACE = "statespace"
#: Wheel FMUs a case can run on (``RideCase.wheel``, ``mew ride --wheel``): the native C FMU
#: (fmu_src/native, one cached build per parameter set, :func:`vehicle.slaves.native_wheel_fmu`) or the
#: pythonfmu FMU (the file given to :func:`run_sweep`). Both step the same exact switched pair.
WHEELS: tuple[str, ...] = ("native", "python")
#: the payload of :func:`run_sweep` when every case runs on the native FMU (no FMU file is shipped)
NATIVE = "native"
DX_ROAD = 0.02
#: Tread spring between ring and road for the ride study [N/m] and its dashpot [N s/m]: not in the
#: paper (its ring is pinned to the road), assumed for a rubber tread about 20 mm thick over a
#: 0.1 m x 0.317 m patch (E about 6 MPa); unilateral contact needs it (a pinned ring cannot land).
TREAD_STIFFNESS = 1.0e7
TREAD_DAMPING = 2.0e3
#: the study's road (module docstring): the wheel band, enveloped over the wheel's own static patch
STUDY_ROAD: dict[str, Any] = {"band": "wheel", "patch_length_m": None}


@dataclass(frozen=True)
class RideCase:
    """One quarter-car run: ``hinges``, ``speed_kmh`` [km/h] > 0, ISO 8608 ``road_class`` (A-H), road
    ``seed``; ``duration_s`` [s], communication step ``dt`` [s], ``discard_s`` [s] left out of the
    metrics, ``run_in_s`` [s] road fade-in, the ``car``, wheel ``n_modes``, ``unilateral`` wheel
    (flight on contact loss), ``keep_trace`` return the time histories.

    Contact: ``contact`` is one of :data:`CONTACT_MODES`; ``pinned`` = the paper's ring (tread 0),
    ``bilateral`` and ``unilateral`` have a tread spring (``tread_stiffness``, default
    :data:`TREAD_STIFFNESS`). Without ``contact`` it follows from ``unilateral`` (default true) and
    ``tread_stiffness`` (0 = pinned). After construction ``contact``, ``unilateral`` and
    ``tread_stiffness`` are resolved and consistent; impossible combinations raise MewInputError."""

    hinges: int
    speed_kmh: float
    road_class: str
    seed: int
    duration_s: float = 10.0
    dt: float = 1e-3
    discard_s: float = 1.0
    run_in_s: float = 0.5
    car: QuarterCar = field(default_factory=QuarterCar)
    n_modes: int = 20
    unilateral: bool | None = None
    tread_stiffness: float | None = None
    tread_damping: float = TREAD_DAMPING
    keep_trace: bool = False
    profile: str | None = None  # a measured road profile (CSV distance_m,height_m) instead of ISO 8608
    # road band and contact-patch enveloping (vehicle/ride_roads.py): band "iso" (0.011-2.83 cycles/m) or
    # "wheel" (to 20 cycles/m: >= 100 Hz from 20 km/h); patch_length_m [m] 0 = point contact, None = the
    # wheel's own static patch (vehicle.enveloping.contact_patch)
    band: str = "iso"
    patch_length_m: float | None = 0.0
    contact: str | None = None
    hinge_model: str = "smeared"  # or "discrete": the hinges pass the contact
    preset: str | None = None  # the vehicle preset the car and tread came from (recorded only)
    # the wheel FMU (WHEELS): "python" = the pythonfmu FMU given to run_sweep (the library default, so a
    # bare case runs as before); "native" = the C FMU built for the case's parameters (mew ride's default)
    wheel: str = "python"

    def __post_init__(self) -> None:
        validate_case(self)

    @property
    def label(self) -> str:
        """Short name, e.g. ``N12_C_60kmh_s1``."""
        return f"N{self.hinges}_{self.road_class}_{self.speed_kmh:g}kmh_s{self.seed}"


def resolve_contact(contact: str | None, unilateral: bool | None, tread_stiffness: float | None) -> tuple[str, bool, float]:
    """``(contact, unilateral, tread_stiffness [N/m])`` of a contact request (RideCase docstring).

    Raises :class:`MewInputError` for an unknown mode, pinned with a tread, a tread mode without one,
    or ``unilateral`` contradicting ``contact``."""
    if tread_stiffness is not None:
        t = tread_stiffness
        if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t) or t < 0:
            raise MewInputError(f"must be a finite stiffness >= 0 [N/m], got {t!r}", where="tread_stiffness")
    if contact is None:
        if unilateral is None or unilateral:
            contact = "unilateral"
        else:
            contact = "pinned" if tread_stiffness is not None and tread_stiffness == 0 else "bilateral"
    if not isinstance(contact, str) or contact not in CONTACT_MODES:
        raise MewInputError(f"unknown contact mode {contact!r}; valid: {', '.join(CONTACT_MODES)}", where="contact")
    if unilateral is not None and bool(unilateral) != (contact == "unilateral"):
        raise MewInputError(f"contact {contact!r} contradicts unilateral={unilateral!r}", where="contact")
    if contact == "pinned":
        if tread_stiffness:
            raise MewInputError(f"pinned contact (the paper's ring on the road) has no tread spring, got "
                                f"tread_stiffness {tread_stiffness:g} N/m: use bilateral or unilateral",
                                where="contact")
        return contact, False, 0.0
    k = TREAD_STIFFNESS if tread_stiffness is None else float(tread_stiffness)
    if k <= 0:
        raise MewInputError(f"{contact} contact needs a tread spring (tread_stiffness > 0), got {k:g} N/m: a "
                            "pinned ring cannot " + ("leave the road and land" if contact == "unilateral" else
                                                     "be bilateral through a tread") + "; use --contact pinned",
                            where="contact")
    return contact, contact == "unilateral", k


def validate_case(c: RideCase) -> None:
    """Raise :class:`MewInputError` naming the first bad field of ``c`` (resolves the contact fields)."""
    contact, uni, k = resolve_contact(c.contact, c.unilateral, c.tread_stiffness)
    object.__setattr__(c, "contact", contact)
    object.__setattr__(c, "unilateral", uni)
    object.__setattr__(c, "tread_stiffness", k)
    if contact == "pinned":
        object.__setattr__(c, "tread_damping", 0.0)
    if isinstance(c.hinges, bool) or not isinstance(c.hinges, int) or c.hinges < 3:
        raise MewInputError(f"must be a whole number >= 3, got {c.hinges!r}", where="hinges")
    if c.hinge_model not in ("smeared", "discrete"):
        raise MewInputError(f"must be smeared or discrete, got {c.hinge_model!r}", where="hinge_model")
    if c.wheel not in WHEELS:
        raise MewInputError(f"unknown wheel {c.wheel!r}; valid: {', '.join(WHEELS)}", where="wheel")
    if c.profile is not None:
        from pathlib import Path as _P

        prof = read_road_csv(c.profile)  # bad file: MewInputError naming the file and line
        need = c.speed_kmh / 3.6 * c.duration_s if isinstance(c.speed_kmh, int | float) else 0.0
        if prof.length_m < need:
            raise MewInputError(f"the profile is {prof.length_m:g} m long; {c.duration_s:g} s at {c.speed_kmh:g} "
                                f"km/h need {need:g} m", where=str(c.profile))
        object.__setattr__(c, "road_class", f"csv-{_P(c.profile).stem}")
    elif not isinstance(c.road_class, str) or c.road_class.upper() not in ISO8608_GD_N0:
        raise MewInputError(f"unknown ISO 8608 road class {c.road_class!r}; valid: "
                            f"{', '.join(ISO8608_GD_N0)}", where="road_class")
    if c.profile is None and c.road_class != c.road_class.upper():
        object.__setattr__(c, "road_class", c.road_class.upper())
    v = c.speed_kmh
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise MewInputError(f"must be a finite positive speed in km/h, got {v!r}", where="speed_kmh")
    if isinstance(c.seed, bool) or not isinstance(c.seed, int) or c.seed < 0:
        raise MewInputError(f"must be a whole number >= 0, got {c.seed!r}", where="seed")
    time_grid(c.duration_s, c.dt)
    if c.dt > 0.01:
        raise MewInputError(f"{c.dt:g} s is too coarse for ride comfort (Wk needs content to 80 Hz: "
                            "use a step of at most 0.01 s)", where="step")
    for name in ("discard_s", "run_in_s"):
        x = getattr(c, name)
        if not isinstance(x, int | float) or not math.isfinite(x) or x < 0:
            raise MewInputError(f"must be a finite number >= 0, got {x!r}", where=name)
    if c.discard_s >= c.duration_s - 0.5:
        raise MewInputError(f"duration {c.duration_s:g} s leaves less than 0.5 s after the {c.discard_s:g} s "
                            "run-in left out of the metrics", where="duration")
    if not isinstance(c.car, QuarterCar):
        raise MewInputError(f"must be a QuarterCar, got {type(c.car).__name__}", where="car")
    validate_road_options(c.band, c.patch_length_m)


def make_cases(hinges: Iterable[int], speeds_kmh: Iterable[float], road_classes: Iterable[str],
               seeds: Iterable[int], **common: Any) -> list[RideCase]:
    """Every combination (hinges outermost, then road class, speed, seed); ``common``: other
    :class:`RideCase` fields, and ``profiles`` (measured road CSV files, one case per hinge count and
    speed each). The first seed of every (hinges, class, speed) keeps its trace."""
    out = []
    seeds = list(seeds)
    keep = common.pop("keep_trace", None)
    profiles = list(common.pop("profiles", None) or [])
    for n in hinges:
        for rc in road_classes:
            for v in speeds_kmh:
                for i, s in enumerate(seeds):
                    out.append(RideCase(hinges=n, speed_kmh=v, road_class=rc, seed=s,
                                        keep_trace=(i == 0) if keep is None else bool(keep), **common))
        for prof in profiles:  # a measured profile is one road: no seeds
            for v in speeds_kmh:
                out.append(RideCase(hinges=n, speed_kmh=v, road_class="csv", seed=0, profile=str(prof),
                                    keep_trace=True if keep is None else bool(keep), **common))
    if not out:
        raise MewInputError("no cases: give at least one hinge count, speed, road class and seed", where="sweep")
    return out


def case_road(case: RideCase) -> RoadProfile:
    """The case's road (:func:`vehicle.ride_roads.ride_road`): ISO 8608 class and seed or the measured
    profile, in the case's band, enveloped over its patch, starting level at height 0, faded in over
    ``run_in_s``. With ``band="iso"`` and no patch this is the study's road of before, bit for bit."""
    patch = case.patch_length_m
    if patch is None:
        patch = case_patch_length(case.hinges, case.car, case.tread_stiffness)
    return ride_road(case.road_class, case.seed, case.speed_kmh, case.duration_s, case.run_in_s,
                     profile=case.profile, band=case.band, patch_length_m=patch)


def case_metrics(case: RideCase, r: RideResult) -> dict[str, Any]:
    """The metric row of one run (module docstring), without wall time."""
    fs = r.fs
    i0 = int(round(case.discard_s / r.dt))
    a = r.body_a
    cf = r.contact_force[i0:]
    travel = r.travel[i0:]
    loss = comfort.contact_loss_time(cf, r.dt)
    ws = comfort.working_space(travel)
    from vehicle.quarter_car import BumpStops

    stops = case.car.bump_stops or BumpStops()
    rattle = max(max(-ws.minimum, 0.0) / stops.compression_m, max(ws.maximum, 0.0) / stops.rebound_m)
    span = (r.body_a.size - i0) * r.dt
    aw_rms = comfort.weighted_rms(a, fs, "Wk", discard_s=case.discard_s)
    return {
        "hinges": case.hinges, "speed_kmh": float(case.speed_kmh), "road_class": case.road_class,
        "seed": case.seed, "awk_rms": aw_rms,
        "rms": comfort.weighted_rms(a, fs, None, discard_s=case.discard_s),
        "vdv": comfort.vdv(a, fs, "Wk", discard_s=case.discard_s),
        "crest_factor": comfort.crest_factor(a, fs, "Wk", discard_s=case.discard_s) if aw_rms > 0 else 0.0,
        "dlc": comfort.dynamic_load_coefficient(cf, r.load_n),
        "contact_loss_s": loss.seconds, "contact_loss_events": loss.n_events,
        "working_space_pp": ws.peak_to_peak, "travel_rms": ws.rms, "load_n": r.load_n,
        "duration_s": float(case.duration_s), "step_s": float(case.dt), "contact": case.contact,
        "hinge_model": case.hinge_model,
        "tread_stiffness": float(case.tread_stiffness),
        "road_band": case.band, "patch_length_m": case.patch_length_m,
        "tread_damping": float(case.tread_damping), "body_mass": float(case.car.body_mass),
        "preset": case.preset or "", "travel_max": max(-ws.minimum, ws.maximum), "rattle_used": rattle,
        "contact_loss_share": loss.seconds / span if span > 0 else 0.0, "wheel": case.wheel,
    }


@dataclass
class CaseResult:
    """A case, its metric row, the PSD of its body acceleration after the run-in (``psd_f`` [Hz],
    ``psd`` [(m/s^2)^2/Hz]), the PSD of its Wk-weighted body acceleration on the same frequencies
    (``wk_psd``; its integral is ``awk_rms**2``) and, if kept, its time histories (``trace``: t,
    body_a, contact_force, travel, road_z)."""

    case: RideCase
    row: dict[str, Any]
    psd_f: np.ndarray
    psd: np.ndarray
    trace: dict[str, np.ndarray] | None = None
    wk_psd: np.ndarray | None = None


_FMU_FILES: dict[str, str] = {}


def _fmu_file(data: bytes) -> str:
    """This process's copy of an FMU given as bytes (written once per content hash)."""
    key = hashlib.sha1(data).hexdigest()
    p = _FMU_FILES.get(key)
    if p is None or not Path(p).is_file():
        d = tempfile.mkdtemp(prefix=f"mew_fmu_file_{os.getpid()}_")
        p = str(Path(d) / "MEWWheel.fmu")
        Path(p).write_bytes(data)
        _FMU_FILES[key] = p
    return p


def open_wheel(case: RideCase, wheel: str | Path | bytes | None):
    """The case's wheel: for ``case.wheel == "native"`` the native C FMU of its parameters (built once
    and cached, :meth:`vehicle.slaves.NativeWheel.for_parameters`; ``wheel`` is then unused), else the
    pythonfmu FMU ``wheel`` (path or bytes) or, for :data:`STATESPACE`, the stand-in."""
    params = paper_wheel(case.hinges)
    load = case.car.static_load(params.hub_mass, params.ring_mass)
    if case.wheel == "native":
        from vehicle.slaves import NativeWheel

        return NativeWheel.for_parameters(case.hinges, load, case.speed_kmh, hub_mass=params.hub_mass,
                                          n_modes=case.n_modes, unilateral=case.unilateral,
                                          tread_stiffness=case.tread_stiffness, tread_damping=case.tread_damping,
                                          discard_on_contact_loss=False, instance_name=case.label,
                                          hinge_model=int(case.hinge_model == "discrete"), step_size=case.dt)
    if wheel is None or wheel == STATESPACE:
        if case.hinge_model != "smeared":
            raise MewInputError("the state-space stand-in has smeared hinges only", where="hinge_model")
        if case.unilateral:
            raise MewInputError("the state-space stand-in is bilateral: set unilateral=False", where="wheel")
        return StateSpaceWheel(params, load, case.speed_kmh, n_modes=case.n_modes,
                               tread_stiffness=case.tread_stiffness, tread_damping=case.tread_damping)
    path = _fmu_file(wheel) if isinstance(wheel, bytes) else Path(wheel)
    return FmuWheel(path, case.hinges, load, case.speed_kmh, hub_mass=params.hub_mass, n_modes=case.n_modes,
                    unilateral=case.unilateral, tread_stiffness=case.tread_stiffness,
                    tread_damping=case.tread_damping, discard_on_contact_loss=False, instance_name=case.label,
                    hinge_model=int(case.hinge_model == "discrete"))


def run_case(case: RideCase, wheel: str | Path | bytes | None = STATESPACE) -> CaseResult:
    """Run one case through ``wheel`` (FMU path or bytes, or :data:`STATESPACE`) and measure it.

    Raises :class:`MewInputError` (message prefixed with the case label) for a rejected step or
    bad input."""
    t0 = time.perf_counter()
    try:
        w = open_wheel(case, wheel)
        try:
            r = cosimulate(case.car, w, case_road(case), case.speed_kmh, case.duration_s, case.dt)
        finally:
            w.close()
    except MewInputError as exc:
        raise MewInputError(str(exc), where=f"case {case.label}") from None
    row = case_metrics(case, r)
    row["wall_s"] = time.perf_counter() - t0
    i0 = int(round(case.discard_s / r.dt))
    seg = min(2048, r.body_a.size - i0)
    f, p = comfort.psd(r.body_a[i0:], r.fs, nperseg=seg)
    _, pw = comfort.psd(comfort.apply_weighting(r.body_a, r.fs, "Wk")[i0:], r.fs, nperseg=seg)
    trace = None
    if case.keep_trace:
        trace = {"t": r.t, "body_a": r.body_a, "contact_force": r.contact_force, "travel": r.travel,
                 "road_z": r.road_z}
    return CaseResult(case, row, f, p, trace, pw)


def run_case_row(case: RideCase, wheel: str | Path | bytes | None = None) -> dict[str, Any]:
    """:func:`run_case`'s metric row only (a worker's small return: no PSD, no traces shipped back);
    ``wheel`` as there (unused by a native case)."""
    return run_case(case, STATESPACE if wheel is None else wheel).row


# --------------------------------------------------------------------------------------------------
# sweeps
# --------------------------------------------------------------------------------------------------
def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="case", desc="ride", leave=True)


def run_sweep(cases: Sequence[RideCase], wheel: str | Path | None = STATESPACE, *, workers: int | None = 1,
              scheduler: str | None = None, cluster: Any = None, progress: bool = True) -> list[CaseResult]:
    """Run ``cases`` and return their results in the order given.

    ``wheel``: an FMU path, or :data:`STATESPACE` (cases with ``wheel="native"`` run on their native
    FMU whatever is given; when all are native ``wheel`` may be None or :data:`NATIVE`). Parallelism: ``scheduler`` (a Dask scheduler
    address) or ``cluster`` (a ``distributed`` cluster object, e.g. ``LocalCluster``) run the cases on
    Dask; otherwise ``workers`` > 1 uses that many local processes, ``workers`` 1 or None runs here.
    ``progress`` shows a tqdm bar. The first failing case aborts the sweep with its message.
    """
    cases = list(cases)
    if not cases:
        raise MewInputError("no cases to run", where="sweep")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise MewInputError(f"must be a whole number >= 1, got {workers!r}", where="workers")
    payload: str | bytes | None
    if all(c.wheel == "native" for c in cases) and (wheel is None or wheel in (NATIVE, STATESPACE)):
        payload = NATIVE
    elif wheel is None or wheel == STATESPACE:
        payload = STATESPACE
    else:
        path = Path(wheel)
        if not path.is_file():
            raise MewInputError("no such FMU file (build it with `mew fmu build`)", where=str(path))
        payload = str(path.resolve())
    bar = _progress(len(cases), progress)
    results: list[CaseResult | None] = [None] * len(cases)
    try:
        if scheduler is not None or cluster is not None:
            _run_dask(cases, payload, results, scheduler, cluster, bar)
        elif workers is None or workers == 1 or len(cases) == 1:
            for i, c in enumerate(cases):
                results[i] = run_case(c, payload)
                if bar is not None:
                    bar.update(1)
        else:
            from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait

            with ProcessPoolExecutor(max_workers=min(workers, len(cases))) as ex:
                futs = {ex.submit(run_case, c, payload): i for i, c in enumerate(cases)}
                pending = set(futs)
                while pending:
                    done, pending = wait(pending, return_when=FIRST_EXCEPTION)
                    for fu in done:
                        exc = fu.exception()
                        if exc is not None:
                            for p in pending:
                                p.cancel()
                            raise exc
                        results[futs[fu]] = fu.result()
                        if bar is not None:
                            bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return [r for r in results if r is not None]


def _run_dask(cases: list[RideCase], payload: str | bytes | None, results: list, scheduler: str | None,
              cluster: Any, bar: Any) -> None:
    from distributed import Client, as_completed

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, ValueError, TypeError) as exc:  # unreachable, or an address distributed cannot parse
            raise MewInputError(f"cannot reach the Dask scheduler ({str(exc)[:80]})",
                                where=f"--scheduler {scheduler[:80]!r}") from None
    else:
        client = Client(cluster)
    try:
        data: Any = payload
        if isinstance(payload, str) and payload not in (STATESPACE, NATIVE):
            # ship the FMU itself: the workers need no shared file system
            data = client.scatter(Path(payload).read_bytes(), broadcast=True)
        futs = [client.submit(run_case, c, data, pure=False) for c in cases]
        index = {f.key: i for i, f in enumerate(futs)}
        for fu in as_completed(futs):
            if fu.status == "error":
                exc = fu.exception()
                client.cancel(futs)
                raise exc
            results[index[fu.key]] = fu.result()
            if bar is not None:
                bar.update(1)
    finally:
        client.close()


# --------------------------------------------------------------------------------------------------
# summary
# --------------------------------------------------------------------------------------------------
#: the cell of a row: everything but the hinge count and the seed
CELL_KEYS: tuple[str, ...] = ("preset", "body_mass", "contact", "tread_stiffness", "road_class", "speed_kmh")
#: per-cell means reported beside the comfort ranking (road holding, flight, suspension travel)
SIDE_METRICS: tuple[str, ...] = ("dlc", "contact_loss_share", "travel_rms", "travel_max", "rattle_used")


def cell_of(row: dict[str, Any]) -> tuple:
    """The study cell of a metric row (:data:`CELL_KEYS`; missing keys are None)."""
    return tuple(row.get(k) for k in CELL_KEYS)


def cell_label(cell: Sequence[Any]) -> str:
    """A readable cell name, e.g. ``passenger_car 350 kg, unilateral 1e7 N/m, class C, 60 km/h``."""
    d = dict(zip(CELL_KEYS, cell, strict=True))
    parts = []
    car = " ".join(x for x in (d["preset"] or "", f"{d['body_mass']:g} kg" if d["body_mass"] is not None else "") if x)
    if car:
        parts.append(car)
    if d["contact"] is not None:
        parts.append(f"{d['contact']}" + (f" tread {d['tread_stiffness']:.3g} N/m" if d["tread_stiffness"] else ""))
    parts.append(f"class {d['road_class']}, {float(d['speed_kmh']):g} km/h")
    return ", ".join(parts)


def _pairwise(by_h: dict[int, dict[int, float]], confidence: float) -> list[dict[str, Any]]:
    """Every pair (fewer, more hinges) over the common seeds: paired t and bootstrap intervals."""
    from vehicle.stats import paired_bootstrap, paired_t

    out = []
    hs = sorted(by_h)
    for i, a in enumerate(hs):
        for b in hs[i + 1:]:
            common = sorted(set(by_h[a]) & set(by_h[b]))
            e: dict[str, Any] = {"fewer": a, "more": b, "n_seeds": len(common)}
            if len(common) >= 2:
                x = [by_h[a][s] for s in common]  # x - y < 0: the fewer hinges ride better
                y = [by_h[b][s] for s in common]
                t = paired_t(x, y, confidence)
                e.update(diff_pct=t.rel_pct, ci_pct=list(t.ci_pct), p=t.p_value, verdict=t.verdict)
                if len(common) >= 3:
                    bs = paired_bootstrap(x, y, confidence)
                    e.update(bootstrap_ci_pct=list(bs.ci_pct), bootstrap_verdict=bs.verdict)
            else:
                e.update(diff_pct=None, ci_pct=None, p=None, verdict="no paired seeds")
            out.append(e)
    return out


def _rank_text(pw: list[dict[str, Any]], means: dict[int, float]) -> str:
    """``6 < 9 = 12 < 18``-style ranking from the pairwise verdicts (adjacent by mean)."""
    order = sorted(means, key=lambda h: means[h])
    look = {(e["fewer"], e["more"]): e for e in pw}
    txt = str(order[0])
    for a, b in zip(order, order[1:], strict=False):
        e = look[(min(a, b), max(a, b))]
        txt += (" ~ " if e["verdict"] in ("not distinguished", "no paired seeds") else " < ") + str(b)
    return txt


def summarize(rows: Sequence[dict[str, Any]], metric: str = "awk_rms",
              confidence: float = 0.95) -> tuple[dict[str, Any], str]:
    """Rank ALL hinge counts pairwise in every study cell, and say where the conclusion holds and flips.

    A cell is one (preset, body mass, contact mode, tread, road class, speed) (:data:`CELL_KEYS`).
    Per cell and hinge count: mean and sample std of ``metric`` over seeds, the relative seed scatter
    of the mean (:func:`vehicle.stats.seed_scatter`) and the means of :data:`SIDE_METRICS`. Every pair
    of hinge counts is compared on its common seeds (the same roads): mean difference in percent of
    the more-hinges mean with its paired-t interval at ``confidence`` (and a percentile bootstrap
    interval for >= 3 seeds), verdict "lower" (fewer hinges ride better), "higher" or "not
    distinguished" (interval contains 0). The overall statement counts, for the pair (fewest, most
    hinges), the cells of each verdict and names them. The legacy best / runner-up fields
    (``best_hinges``, ``runner_up``, ``paired_t_p``, ``significant``, ...) stay in each group.
    Returns (JSON-ready dict, readable text).
    """
    from scipy import stats

    from vehicle.stats import seed_scatter

    groups: dict[tuple, dict[int, dict[int, float]]] = {}
    side: dict[tuple, dict[int, dict[str, list[float]]]] = {}
    for r in rows:
        c = cell_of(r)
        g = groups.setdefault(c, {})
        g.setdefault(int(r["hinges"]), {})[int(r["seed"])] = float(r[metric])
        sd = side.setdefault(c, {}).setdefault(int(r["hinges"]), {})
        for k in SIDE_METRICS:
            if r.get(k) is not None:
                sd.setdefault(k, []).append(float(r[k]))
    out: list[dict[str, Any]] = []
    lines = [f"Ride comfort by hinge count ({metric}: Wk-weighted RMS body acceleration, m/s^2; lower is better)",
             f"pairwise: fewer vs more hinges, difference of the paired means in % of the more-hinges mean, "
             f"{100 * confidence:g} % paired-t interval over the common seeds; ranking: '<' = neighbours by mean distinguished, '~' = not"]
    key = lambda kv: tuple((x is None, str(x) if isinstance(x, str) or x is None else x) for x in kv[0])  # noqa: E731
    for cell, by_h in sorted(groups.items(), key=key):
        d = dict(zip(CELL_KEYS, cell, strict=True))
        v = float(d["speed_kmh"])
        table = {h: (float(np.mean(list(s.values()))), float(np.std(list(s.values()), ddof=1)) if len(s) > 1 else 0.0,
                     len(s)) for h, s in sorted(by_h.items())}
        ranked = sorted(table, key=lambda h: table[h][0])
        best = ranked[0]
        per = {}
        for h, (m, sdv, n) in table.items():
            ph: dict[str, Any] = {"mean": m, "std": sdv, "n": n,
                                  "scatter_of_mean": seed_scatter(list(by_h[h].values())) if n > 1 and m else None}
            ph.update({k: float(np.mean(vals)) for k, vals in side[cell][h].items()})
            ph.update({f"{k}_max": float(np.max(vals)) for k, vals in side[cell][h].items() if k in ("travel_max", "rattle_used")})
            per[str(h)] = ph
        pw = _pairwise(by_h, confidence)
        entry: dict[str, Any] = {**{k: d[k] for k in CELL_KEYS}, "speed_kmh": v, "metric": metric, "label": cell_label(cell),
                                 "per_hinges": per, "best_hinges": best, "pairwise": pw,
                                 "ranking": _rank_text(pw, {h: t[0] for h, t in table.items()}) if pw else str(best)}
        lines.append(f"{cell_label(cell)}: ranking (best first) {entry['ranking']}")
        for h, ph in per.items():
            sc = ph["scatter_of_mean"]
            lines.append(f"  N={h}: {ph['mean']:.4f} +- {ph['std']:.4f} (scatter of mean "
                         + (f"{100 * sc:.1f} %" if sc is not None else "-")
                         + (f"), DLC {ph['dlc']:.3f}" if "dlc" in ph else ")")
                         + (f", contact lost {100 * ph['contact_loss_share']:.1f} %" if "contact_loss_share" in ph else "")
                         + (f", travel RMS {1e3 * ph['travel_rms']:.1f} mm max {1e3 * ph['travel_max_max']:.1f} mm"
                            f" ({100 * ph['rattle_used_max']:.0f} % of the rattle space)" if "travel_max" in ph else ""))
        for e in pw:
            if e["ci_pct"] is not None:
                lines.append(f"    {e['fewer']} vs {e['more']}: {e['diff_pct']:+.1f} % [{e['ci_pct'][0]:+.1f}, "
                             f"{e['ci_pct'][1]:+.1f}] p = {e['p']:.2g}: {e['fewer']} hinges "
                             + {"lower": "ride better", "higher": "ride worse"}.get(e["verdict"], "not distinguished"))
        if len(ranked) == 1:
            entry.update(runner_up=None)
            lines.append(f"  only one hinge count ({best}): nothing to compare")
            out.append(entry)
            continue
        second, worst = ranked[1], ranked[-1]
        mb, sb, _ = table[best]
        m2, s2, _ = table[second]
        pooled = math.sqrt(0.5 * (sb * sb + s2 * s2))
        diff = m2 - mb
        common = sorted(set(by_h[best]) & set(by_h[second]))
        p_value = None
        if len(common) >= 2:
            dd = np.array([by_h[second][s] - by_h[best][s] for s in common])
            certain = np.std(dd) <= 1e-12 * max(abs(float(np.mean(dd))), 1e-300)
            p_value = 0.0 if certain else float(stats.ttest_rel(dd, np.zeros_like(dd)).pvalue)
        exceeds = diff > pooled if pooled > 0 else None
        significant = bool(exceeds) and p_value is not None and p_value < 0.05
        entry.update(runner_up=second, worst_hinges=worst, diff=diff, diff_pct=100 * diff / m2 if m2 else 0.0,
                     diff_to_worst_pct=100 * (table[worst][0] - mb) / table[worst][0] if table[worst][0] else 0.0,
                     pooled_std=pooled, exceeds_scatter=exceeds, paired_t_p=p_value, n_seeds=len(common),
                     significant=significant, paired_significant=p_value is not None and p_value < 0.05)
        verdict = ("exceeds" if exceeds else "does not exceed") if exceeds is not None else "cannot be compared with"
        lines.append(f"  best {best} hinges, {entry['diff_pct']:.1f} % below the runner-up ({second}); the "
                     f"difference {verdict} the seed-to-seed scatter (pooled std {pooled:.4f} m/s^2)")
        out.append(entry)
    conclusion = _conclusion(out)
    lines.append("")
    lines.extend(conclusion["text"])
    return {"metric": metric, "confidence": confidence, "groups": out, "conclusion": conclusion}, "\n".join(lines)


def _conclusion(groups: list[dict[str, Any]]) -> dict[str, Any]:
    """Where "fewer hinges ride better" (fewest vs most hinges of each cell) holds, flips or is unresolved."""
    bins: dict[str, list[str]] = {"lower": [], "higher": [], "not distinguished": [], "no paired seeds": []}
    for g in groups:
        pw = g.get("pairwise") or []
        if not pw:
            continue
        lo, hi = min(int(h) for h in g["per_hinges"]), max(int(h) for h in g["per_hinges"])
        e = next(x for x in pw if x["fewer"] == lo and x["more"] == hi)
        bins[e["verdict"]].append(f"{g['label']} ({e['diff_pct']:+.1f} %)" if e["diff_pct"] is not None else g["label"])
    n = sum(len(v) for v in bins.values())
    text = [f"Conclusion over {n} cells (fewest vs most hinges of each cell, {len(bins['lower'])} lower / "
            f"{len(bins['higher'])} higher / {len(bins['not distinguished'])} not distinguished):"]
    names = {"lower": "fewer hinges ride better (the finding holds)",
             "higher": "more hinges ride better (the finding flips)",
             "not distinguished": "no difference shown (interval contains 0)", "no paired seeds": "not compared"}
    for k, v in bins.items():
        if v:
            text.append(f"  {names[k]}: " + "; ".join(v))
    return {"holds": bins["lower"], "flips": bins["higher"], "unresolved": bins["not distinguished"], "text": text}


# --------------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------------
def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_outputs(results: Sequence[CaseResult], out_dir: str | Path, config: dict[str, Any] | None = None,
                  *, plots: bool = True, extra: Callable[[Path], None] | None = None, force: bool = False,
                  inputs: Sequence[str | Path] = ()) -> Path:
    """Write ride.csv, ride.json, summary.txt and the plots into ``out_dir``, safely.

    Through :func:`mew.io.safe.output_dir`: everything goes into a temporary sibling directory first,
    which replaces ``out_dir`` only when complete; on any failure it is removed and an existing
    ``out_dir`` is left untouched. A non-empty ``out_dir`` that is not a previous ``mew ride`` result
    is refused (MewInputError) unless ``force``; ``inputs`` (road files, the FMU) are never inside what
    is replaced. ``extra`` may add files to the temporary directory. Returns ``out_dir``.
    """
    from mew.io.safe import output_dir

    out = Path(out_dir)
    rows = [r.row for r in results]
    summary, text = summarize(rows)
    with output_dir(out, "mew ride", force=force, inputs=inputs) as tmp:
        with open(tmp / "ride.csv", "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=list(COLUMNS), extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow({k: (f"{v:.9g}" if isinstance(v, float) else v) for k, v in r.items()})
        cars = {json.dumps(asdict(r.case.car), sort_keys=True) for r in results}
        doc = {"schema": SCHEMA, "config": _jsonable(config or {}),
               "car": [json.loads(c) for c in sorted(cars)], "columns": list(COLUMNS),
               "units": {"awk_rms": "m/s^2", "rms": "m/s^2", "vdv": "m/s^1.75", "dlc": "1", "contact_loss_s": "s",
                         "working_space_pp": "m", "travel_rms": "m", "load_n": "N", "speed_kmh": "km/h",
                         "duration_s": "s", "step_s": "s", "wall_s": "s"},
               "cases": _jsonable(rows), "summary": _jsonable(summary)}
        (tmp / "ride.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
        note = (config or {}).get("wheel_note")  # which wheel FMU ran, and any fallback (vehicle/cli.py)
        head, _, rest = text.partition("\n")  # the note goes right under the title line
        (tmp / "summary.txt").write_text(head + "\n" + (f"{note}\n" if note else "") + rest + "\n", encoding="utf-8")
        if plots:
            from vehicle import plots as ride_plots

            ride_plots.write_all(results, tmp)
        if extra is not None:
            extra(tmp)
    return out
