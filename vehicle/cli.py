"""``mew ride`` and ``mew demo``: the hinge-count ride study from the command line.

``run(args)`` takes the namespace parsed by ``mew.cli.build_parser`` (``ride``: hinges, road_class,
speed_kmh, seeds, duration, step, contact (pinned | bilateral | unilateral), tread_stiffness,
wheel (native | python, :func:`choose_wheel`), workers | scheduler, out) and writes into ``--out``: ride.csv,
ride.json, summary.txt, comfort_vs_hinges.png, comfort_vs_speed.png (several speeds), psd.png, travel.png,
trace.png (vehicle/plots.py) through :mod:`mew.io.safe` (a
temporary directory moved into place at the end; a non-empty ``--out`` that is not a previous
``mew ride`` result refused before any computation unless ``--force``; the road files and the FMU
never inside what is replaced). The native wheel (default) builds one C FMU per parameter set into
a cache (``vehicle.slaves.native_wheel_fmu``); the pythonfmu FMU (``--wheel python`` or the fallback)
is ``$MEW_WHEEL_FMU`` if set, else ``dist/MEWWheel.fmu``,
built there first when missing. Bad input raises :class:`mew.errors.MewInputError` (exit 2).

``demo(args, defaults)`` builds the FMU into ``OUT/MEWWheel.fmu`` and runs the default sweep of
``mew ride`` (``defaults``: the parsed ``mew ride`` defaults, hinges 6 9 12 18, classes B and C,
40 km/h, 5 seeds, 10 s; ``--quick``: 2 seeds, 4 s) for each preset (passenger_car, special_vehicle)
into ``OUT/ride_<preset>``, all moved into ``OUT`` at the end.
"""

from __future__ import annotations

import argparse
import os
import re
import time
from collections.abc import Callable
from pathlib import Path

from mew import budget
from mew.errors import MewInputError
from mew.io.safe import check_output_dir, output_dir
from vehicle.study import NATIVE, STUDY_ROAD, make_cases, resolve_contact, run_sweep, summarize, write_outputs

DEFAULT_FMU = Path("dist/MEWWheel.fmu")


def build_fmu(path: Path) -> Path:
    """Build the wheel FMU at ``path`` with ``fmu_src.build.build_wheel_fmu`` (a missing path, or a
    previous wheel FMU: written beside and moved in, see :func:`mew.io.safe.output_files`)."""
    try:
        from fmu_src import build as fmu_build
    except ImportError as exc:  # pragma: no cover - the package ships with mew
        raise MewInputError(f"cannot build the wheel FMU ({exc})", where="fmu") from None
    if not hasattr(fmu_build, "build_wheel_fmu"):
        raise MewInputError("this checkout has no wheel FMU builder (fmu_src.build.build_wheel_fmu)", where="fmu")
    from fmu_src.cli import is_wheel_fmu
    from mew.io.safe import output_files

    with output_files([(Path(path), ".fmu")], "mew fmu build", is_own=is_wheel_fmu, option="FMU") as (tmp,):
        fmu_build.build_wheel_fmu(tmp)
    return Path(path)


def find_fmu() -> Path:
    """The wheel FMU to use: ``$MEW_WHEEL_FMU``, else ``dist/MEWWheel.fmu`` (built if missing)."""
    env = os.environ.get("MEW_WHEEL_FMU")
    if env:
        p = Path(env)
        if not p.is_file():
            raise MewInputError("no such FMU file", where=f"MEW_WHEEL_FMU={env}")
        return p
    if DEFAULT_FMU.is_file():
        return DEFAULT_FMU
    print(f"building the wheel FMU {DEFAULT_FMU} ...")
    return build_fmu(DEFAULT_FMU)


DEFAULT_CLASSES = ("B", "C")


def _car(args: argparse.Namespace | None):
    """The quarter car of the command line (body mass, spring, damper), validated."""
    from vehicle.quarter_car import QuarterCar

    if args is None:
        return QuarterCar()
    return QuarterCar(body_mass=getattr(args, "body_mass", 350.0), spring_k=getattr(args, "spring", 20e3),
                      damper_c=getattr(args, "damper", 1.5e3))


#: Resource model of a ride case (mew.budget): measured on this project's 2-core machine with the wheel
#: FMU, 16 cases of 4000 steps took 4.7 s on 2 workers (1.5e-4 s per step and worker; 2e-4 used); the
#: kept time histories (time, the FMU outputs, body states, suspension force) and the comfort filters'
#: copies are about 400 bytes per step; the road synthesis (FFT over the period) and its cubic spline
#: about 200 bytes per 0.02 m road sample; a worker with the FMU loaded about 200 MB.
SECONDS_PER_STEP = 2e-4
BYTES_PER_STEP = 400.0
BYTES_PER_ROAD_SAMPLE = 200.0
WORKER_BYTES = 2e8
#: most local worker processes (each holds a Python and the FMU, about 200 MB)
MAX_WORKERS = 64
#: largest road profile CSV [bytes] (read into memory once per case)
MAX_ROAD_CSV_BYTES = 50_000_000
#: option ranges of mew ride (a value outside is a typing or unit error)
RIDE_RANGES = {"--speed-kmh": (0.0, 500.0, "km/h"), "--body-mass": (1.0, 1e4, "kg"), "--spring": (1.0, 1e8, "N/m"),
               "--damper": (0.0, 1e7, "N s/m"), "--tread-stiffness": (1.0, 1e10, "N/m")}


#: the same on the native C FMU (benchmarks/ride.py --speed: about 2e-5 s per step of a whole case,
#: master loop and metrics included; 5e-5 used), plus one build per parameter set (about 1.1 s: the
#: reduced model, its modal form and the C compile; 3 s used)
NATIVE_SECONDS_PER_STEP = 5e-5
NATIVE_BUILD_S = 3.0


def ride_estimate(n_cases: int, duration_s: float, step_s: float, max_speed_kmh: float, workers: int,
                  n_traced: int | None = None, *, wheel: str = "python", n_builds: int = 0) -> tuple[float, float]:
    """Peak memory [bytes] and wall time [s] of a sweep (upper-bound model above; ``workers`` parallel,
    ``n_traced`` cases keep their time histories: 5 arrays, 40 bytes per step, until the plots;
    ``wheel`` "native" or "python", ``n_builds`` native FMUs not yet in the cache)."""
    steps = duration_s / step_s
    road = max_speed_kmh / 3.6 * duration_s / 0.02
    par = max(1, min(workers, n_cases))
    per_case = BYTES_PER_STEP * steps + BYTES_PER_ROAD_SAMPLE * road
    kept = (n_cases if n_traced is None else n_traced) * 40.0 * steps  # traces the master keeps for the plots
    per_step = NATIVE_SECONDS_PER_STEP if wheel == "native" else SECONDS_PER_STEP
    return (par * (per_case + WORKER_BYTES) + kept,
            (n_cases * steps * per_step + n_builds * NATIVE_BUILD_S) / par)


def choose_wheel(requested: str | None, hinge_model: str | None) -> tuple[str, str]:
    """The wheel FMU of a sweep and the sentence summary.txt states about it.

    ``requested``: ``--wheel`` (None = the default: native when it can be built). The native FMU (smeared
    or discrete hinges) needs a C compiler: asked for explicitly, a missing one is a
    MewInputError naming ``--wheel`` (exit 2, nothing written); by default the sweep falls back to the
    pythonfmu FMU and says so (the result is the same model to 1e-6, only slower)."""
    from vehicle.study import WHEELS

    if requested is not None and requested not in WHEELS:
        raise MewInputError(f"unknown wheel {requested!r}; valid: {', '.join(WHEELS)}", where="--wheel")
    if requested == "python":
        return "python", "wheel: the pythonfmu wheel FMU (--wheel python)"
    why = None
    try:
        from fmu_src.native.build import find_compiler

        find_compiler()
    except MewInputError as exc:
        why = f"no C compiler for the native FMU ({str(exc).split(': ', 1)[-1][:80]})"
    if why is None:
        return "native", ("wheel: the native C wheel FMU (fmu_src/native), one cached build per parameter set"
                          + (" (--wheel native)" if requested else " (default)"))
    if requested == "native":
        raise MewInputError(f"cannot run the native wheel FMU: {why}; use --wheel python", where="--wheel")
    return "python", f"wheel: the pythonfmu wheel FMU, FALLBACK from the default native FMU ({why})"


def _check_ride_options(hinges, speeds, args: argparse.Namespace | None, profiles) -> None:
    from mew.params import MAX_HINGES

    for n in hinges:
        if isinstance(n, int) and not 3 <= n <= MAX_HINGES:
            raise MewInputError(f"{n} is outside the range 3..{MAX_HINGES}", where="--hinges")
    vals = {"--speed-kmh": list(speeds)}
    if args is not None:
        vals.update({"--body-mass": [getattr(args, "body_mass", 350.0)], "--spring": [getattr(args, "spring", 2e4)],
                     "--damper": [getattr(args, "damper", 1.5e3)]})
        if getattr(args, "tread_stiffness", None) is not None:
            vals["--tread-stiffness"] = [args.tread_stiffness]
    for opt, vs in vals.items():
        lo, hi, unit = RIDE_RANGES[opt]
        for v in vs:
            open_lo = opt == "--speed-kmh"  # a speed of 0 is no ride
            if isinstance(v, int | float) and not (lo < v <= hi if open_lo else lo <= v <= hi):
                rng = f"0 < x <= {hi:g}" if open_lo else f"{lo:g}..{hi:g}"
                field = opt[2:].replace("-", "_")  # the option and the case field it sets (body_mass ...)
                raise MewInputError(f"{v:g} is outside the range {rng} {unit}",
                                    where=opt if field == "speed_kmh" else f"{opt} ({field})")
    stems: dict[str, str] = {}
    for p in profiles:
        stem = Path(p).stem
        if stem in stems:  # the road is named by its file stem (csv-<stem>): two would merge in the summary
            raise MewInputError(f"{str(p)!r} and {stems[stem]!r} have the same name {stem!r}; their results would "
                                "merge: rename one", where="--road-csv")
        stems[stem] = str(p)
    for p in profiles:
        try:
            size = os.stat(p).st_size
        except OSError:
            continue  # the reader names a missing file
        if size > MAX_ROAD_CSV_BYTES:
            raise MewInputError(f"{size / 1e6:.0f} MB, above the {MAX_ROAD_CSV_BYTES / 1e6:.0f} MB limit of a road "
                                "profile", where=str(p))


_ADDRESS = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.-]{0,252})):(\d{1,5})")


def check_scheduler(address: str) -> str:
    """A Dask scheduler address ``[tcp://]host:port`` (port 1..65535), else MewInputError naming
    ``--scheduler``; checked before anything runs (an unreachable one is named when connecting)."""
    m = _ADDRESS.fullmatch(address.strip())
    if m is None or not 1 <= int(m.group(1)) <= 65535:
        raise MewInputError("is not a scheduler address: expected [tcp://]host:port, e.g. tcp://10.0.0.5:8786",
                            where=f"--scheduler {address[:80]!r}")
    return address.strip()


def _sweep(hinges, classes, speeds, seeds, duration: float, step: float, workers: int | None,
           scheduler: str | None, out: Path, fmu: Path | Callable[[], Path], profiles=(),
           args: argparse.Namespace | None = None, force: bool = False, shown: Path | None = None) -> int:
    if classes is None:
        classes = [] if profiles else list(DEFAULT_CLASSES)
    classes = [str(c).upper() for c in classes]
    _check_ride_options(hinges, speeds, args, profiles)
    if workers is not None and not 1 <= workers <= MAX_WORKERS:
        raise MewInputError(f"{workers} is outside the range 1..{MAX_WORKERS}", where="--workers")
    if scheduler is not None:
        scheduler = check_scheduler(scheduler)
    extra = {}
    tread = getattr(args, "tread_stiffness", None) if args is not None else None
    contact = getattr(args, "contact", None) if args is not None else None
    if tread is not None:
        if not (tread > 0 and tread < float("inf")):
            raise MewInputError(f"must be a finite positive stiffness [N/m], got {tread}", where="--tread-stiffness")
        extra["tread_stiffness"] = float(tread)
    if args is not None and getattr(args, "tread_damping", None) is not None and contact != "pinned":
        extra["tread_damping"] = float(args.tread_damping)
    if args is not None and getattr(args, "preset_name", None):
        extra["preset"] = str(args.preset_name)
    if contact is not None:
        try:
            resolve_contact(contact, None, extra.get("tread_stiffness"))
        except MewInputError as exc:
            raise MewInputError(str(exc).split(": ", 1)[-1], where="--contact") from None
        extra["contact"] = contact
    hinge_model = getattr(args, "hinge_model", None) if args is not None else None
    if hinge_model not in (None, "smeared"):
        extra["hinge_model"] = hinge_model
    wheel, wheel_note = choose_wheel(getattr(args, "wheel", None) if args is not None else None, hinge_model)
    extra["wheel"] = wheel
    cases = make_cases(hinges, speeds, classes, seeds, duration_s=duration, dt=step, car=_car(args),
                       profiles=[str(p) for p in profiles], **STUDY_ROAD, **extra)  # validates first (bad CSV: exit 2, no files)
    par = workers or (1 if scheduler else max(1, min(os.cpu_count() or 1, len(cases))))
    n_builds = len({(c.hinges, c.speed_kmh, c.contact, c.tread_stiffness, c.tread_damping, c.car.body_mass)
                    for c in cases}) if wheel == "native" else 0
    mem, secs = ride_estimate(len(cases), duration, step, max(speeds), par, sum(c.keep_trace for c in cases),
                              wheel=wheel, n_builds=n_builds)
    budget.check(f"{len(cases)} cases of {duration / step:.3g} steps", mem, secs, where="mew ride",
                 hint="use fewer cases, a shorter --duration or a coarser --step (limits: mew ride --help)")
    inputs = [*profiles, os.environ.get("MEW_WHEEL_FMU") or DEFAULT_FMU, *([] if callable(fmu) else [fmu])]
    check_output_dir(out, "mew ride", force=force, inputs=inputs)  # before the FMU build and the sweep
    if wheel == "native":
        fmu = NATIVE  # every case builds (or finds in the cache) its own native FMU
    elif callable(fmu):
        fmu = fmu()
    if workers is None and scheduler is None:
        workers = max(1, min(os.cpu_count() or 1, len(cases)))
    t0 = time.perf_counter()
    results = run_sweep(cases, fmu, workers=workers, scheduler=scheduler)
    wall = time.perf_counter() - t0
    config = {"hinges": list(hinges), "road_class": classes, "road_csv": [str(p) for p in profiles],
              "speed_kmh": list(speeds), "seeds": list(seeds),
              "duration_s": duration, "step_s": step, "workers": workers, "scheduler": scheduler,
              "fmu": str(fmu), "wall_s": wall, "cases": len(cases),
              "contact": cases[0].contact, "tread_stiffness": cases[0].tread_stiffness,
              "tread_damping": cases[0].tread_damping, "preset": cases[0].preset,
              "body_mass": cases[0].car.body_mass, "spring_k": cases[0].car.spring_k, "damper_c": cases[0].car.damper_c,
              "road_band": cases[0].band, "patch_length_m": "wheel's static patch" if cases[0].patch_length_m is None
              else cases[0].patch_length_m, "wheel": wheel, "wheel_note": wheel_note,
              "hinge_model": cases[0].hinge_model}
    write_outputs(results, out, config, force=force, inputs=inputs)
    _, text = summarize([r.row for r in results])
    print(wheel_note)
    print(text)
    print(f"{len(cases)} cases in {wall:.1f} s; results in {shown or out}/ (ride.csv, ride.json, summary.txt, plots)")
    return 0


def run(args: argparse.Namespace) -> int:
    """``mew ride`` (module docstring)."""
    return _sweep(args.hinges, args.road_class, args.speed_kmh, args.seeds, args.duration, args.step,
                  args.workers, args.scheduler, Path(args.out), find_fmu, getattr(args, "road_csv", ()), args,
                  force=bool(getattr(args, "force", False)))


#: the presets ``mew demo`` runs, each into OUT/ride_<name>
DEMO_PRESETS = ("passenger_car", "special_vehicle")


def preset_args(name: str, defaults: argparse.Namespace) -> argparse.Namespace:
    """The ``mew ride`` namespace of a preset (corner, tread stiffness and damping from its JSON)."""
    from vehicle.presets import load_preset

    pr = load_preset(name)  # unknown name: one-line MewInputError naming it
    ns = argparse.Namespace(**vars(defaults))
    ns.body_mass, ns.spring, ns.damper = pr.car.body_mass, pr.car.spring_k, pr.car.damper_c
    ns.tread_stiffness, ns.tread_damping, ns.preset_name = pr.tread_stiffness, pr.tread_damping, pr.name
    return ns


def demo(args: argparse.Namespace, defaults: argparse.Namespace) -> int:
    """``mew demo``: build the FMU into OUT, run the default hinge-count study for both presets
    (:data:`DEMO_PRESETS`) into OUT/ride_<preset>; ``--quick``: 2 seeds, 4 s.

    ``defaults`` are the parsed defaults of ``mew ride`` (passed by :mod:`mew.cli`, the one source of
    them; this module does not import the command line above it)."""
    out = Path(args.out)
    quick = bool(getattr(args, "quick", False))
    seeds = [1, 2] if quick else defaults.seeds
    duration = 4.0 if quick else defaults.duration
    presets = [preset_args(p, defaults) for p in DEMO_PRESETS]  # all checked before anything is written
    with output_dir(out, "mew demo", force=bool(getattr(args, "force", False))) as tmp:
        fmu = build_fmu(tmp / "MEWWheel.fmu")
        print(f"built the wheel FMU (moved to {out / 'MEWWheel.fmu'} at the end)")
        for ns in presets:
            print(f"--- preset {ns.preset_name} ---")
            rc = _sweep(defaults.hinges, defaults.road_class, defaults.speed_kmh, seeds, duration, defaults.step,
                        None, None, tmp / f"ride_{ns.preset_name}", fmu, args=ns,
                        shown=out / f"ride_{ns.preset_name}")
            if rc:
                return rc
    print(f"demo results in {out}/ (MEWWheel.fmu, " + ", ".join(f"ride_{p}/" for p in DEMO_PRESETS) + ")")
    return 0
