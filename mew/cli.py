"""The ``mew`` command: one front for the wheel model, the FMU, the ride study and the diagnosis.

Exit status 0 on success, 2 on bad input (a one-line message naming the file, field or value), 1 on an
internal failure. The upper layers (fmu_src, vehicle, diagnose) are imported inside the subcommands
that need them, so ``mew modes`` works without them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

from mew.errors import MewInputError, MewPhysicsError, MewWarning

#: highest speed any command accepts [km/h] (a wheel's critical speeds lie beyond; 1e300 overflows)
MAX_SPEED_KMH = 500.0


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own usage errors: one line, exit 2, no traceback
        print(f"mew: error: {message} (usage: {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def _positive_int(s: str) -> int:
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s[:40]!r} is not a whole number") from None
    if abs(v) > 10 ** 9:
        raise argparse.ArgumentTypeError(f"{s[:20]!r}... is too large (at most 1e9)")
    return v


def _float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{s[:40]!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{s[:40]!r} is not a finite number")
    return v


def _in_range(option: str, v: float, lo: float, hi: float, unit: str = "", *, lo_open: bool = False) -> None:
    """MewInputError naming the option and its range unless lo <= v <= hi (lo < v when lo_open)."""
    if not (lo < v <= hi if lo_open else lo <= v <= hi):
        rng = f"{lo:g} < x <= {hi:g}" if lo_open else f"{lo:g}..{hi:g}"
        raise MewInputError(f"{v:g} is outside the range {rng}{' ' + unit if unit else ''}", where=option)


def _check_hinges_option(option: str, values: list[int] | int) -> None:
    from mew.params import MAX_HINGES

    for n in values if isinstance(values, list) else [values]:
        _in_range(option, n, 3, MAX_HINGES, "hinges")


FORCE_HELP = ("replace an existing non-empty --out that is not a previous result of this command "
              "(inputs inside it are still refused)")


RIDE_LIMITS = ("limits: hinges 3..1000, --speed-kmh 0 < v <= 500, --body-mass 1..1e4 kg, --spring 1..1e8 N/m, "
               "--damper 0..1e7 N s/m, --tread-stiffness 1..1e10 N/m, road CSV <= 50 MB; the sweep is refused "
               "(exit 2) before it starts when its estimate (400 B and 2e-4 s per step and case on the pythonfmu "
               "wheel, 5e-5 s on the native one plus 3 s per native build, 200 B per 2 cm of road) exceeds 4 GB of memory (or half of the memory available) or 8 hours. A non-empty --out "
               "that is not a previous mew ride result is refused unless --force; inputs are never replaced.")
DIAGNOSE_LIMITS = ("limits: at most 200 runs, 256 sensors, 2000 mode rows per run and 5000 in all, 200 MB per data "
                   "file; refused (exit 2) before loading when the estimate (10x the data size in memory, 15 s per "
                   "data run) exceeds 4 GB (or half of the memory available) or 8 hours. recording.json: hinges "
                   "3..1000, load_n 0..1e5 N, speed_kmh 0..500, f_hz 0.01..1e5 Hz, zeta 0..1. A non-empty --out "
                   "that is not a previous diagnosis is refused unless --force; the recording and the model may "
                   "never lie inside --out.")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="mew", description="Vibration of non-pneumatic mechanical elastic wheels (MEW).")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    m = sub.add_parser("modes", help="mode table: frequencies, damping, labels (free, rotating or loaded)")
    m.add_argument("--hinges", type=_positive_int, default=12, help="hinge count (default 12)")
    m.add_argument("--load-n", type=_float, default=0.0, help="static vertical load [N] (0 = free wheel)")
    m.add_argument("--speed-kmh", type=_float, default=0.0, help="speed [km/h]")
    m.add_argument("--frame", choices=("ring", "ground"), default=None,
                   help="frame of the frequencies (default: ring when free, ground when loaded)")
    m.add_argument("--harmonics", type=_positive_int, default=None, help="highest harmonic (default 20, 60 loaded)")
    m.add_argument("--f-max", type=_float, default=250.0, help="list modes up to this frequency [Hz]")
    m.add_argument("--model", type=Path, default=None, help="model description (mew.model/1 JSON)")
    m.add_argument("--undamped", action="store_true", help="drop all damping")
    m.add_argument("--no-hoop-tension", action="store_true", help="rotation without centrifugal hoop tension")
    m.add_argument("--json", action="store_true", help="print JSON instead of a table")

    c = sub.add_parser("campbell", help="Campbell diagram of the free wheel (PNG and JSON)")
    c.add_argument("--hinges", type=_positive_int, default=12)
    c.add_argument("--frame", choices=("ring", "ground"), default="ground")
    c.add_argument("--max-speed-kmh", type=_float, default=150.0)
    c.add_argument("--no-hoop-tension", action="store_true")
    c.add_argument("--out", type=Path, default=Path("results/campbell.png"),
                   help="the PNG to write (a .png path); its JSON goes beside it (same name, .json)")
    c.add_argument("--force", action="store_true", help="replace existing files that are not a previous Campbell result")

    f = sub.add_parser("fmu", help="the wheel FMU (FMI 2.0 co-simulation)")
    fsub = f.add_subparsers(dest="fmu_command", required=True, parser_class=_Parser)
    fb = fsub.add_parser("build", help="build the wheel FMU")
    fb.add_argument("-o", "--output", type=Path, default=None,
                    help="the .fmu to write (default dist/MEWWheel.fmu); with --native a folder (default dist/)")
    fb.add_argument("--native", action="store_true",
                    help="write C FMUs (FMI 2.0 and 3.0, no Python in the host) MEWWheelNative2/3.fmu instead")
    fb.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a wheel parameter baked into the native FMU (repeatable; table names and units)")
    fb.add_argument("--step-size", type=float, default=1e-3, metavar="S",
                    help="with --native and hinge_model=1: the communication step [s] the discrete-hinge step maps "
                         "are made for (default 0.001; whole multiples run as several steps)")
    fb.add_argument("--force", action="store_true", help="replace an existing file that is not a wheel FMU")
    fsub.add_parser("env", help="print the environment lines a non-Python FMI host needs")

    r = sub.add_parser("ride", help="quarter-car ride study through the wheel FMU", epilog=RIDE_LIMITS)
    r.add_argument("--hinges", type=_positive_int, nargs="+", default=[6, 9, 12, 18])
    r.add_argument("--road-class", nargs="+", default=None,
                   help="ISO 8608 classes A-H (default B C, or none when --road-csv is given)")
    r.add_argument("--road-csv", nargs="+", type=Path, default=[],
                   help="measured road profiles (CSV: distance_m,height_m), one road each (seeds unused)")
    r.add_argument("--speed-kmh", type=_float, nargs="+", default=[40.0], help="speeds [km/h] (default 40)")
    r.add_argument("--seeds", type=_positive_int, nargs="+", default=[1, 2, 3, 4, 5], help="road seeds")
    r.add_argument("--preset", default=None,
                   help="vehicle corner preset: a name (passenger_car, special_vehicle: vehicle/presets/) or a "
                        "mew.preset/1 JSON file; sets body mass, spring, damper and tread (flags given override)")
    r.add_argument("--body-mass", type=_float, default=None,
                   help="sprung mass per corner [kg] (default 350, or the preset's)")
    r.add_argument("--spring", type=_float, default=None, help="suspension spring [N/m] (default 20000, or the preset's)")
    r.add_argument("--damper", type=_float, default=None, help="suspension damper [N s/m] (default 1500, or the preset's)")
    r.add_argument("--tread-stiffness", type=_float, default=None,
                   help="tread spring between ring and road [N/m] (default 1e7, or the preset's; the wheel may "
                        "leave the road)")
    r.add_argument("--contact", default="unilateral", metavar="pinned|bilateral|unilateral",
                   help="pinned: the paper's ring on the road (no tread); bilateral: tread spring, never leaves "
                   "the road; unilateral (default): tread spring, the wheel may fly (exact contact events)")
    r.add_argument("--hinge-model", default="smeared", choices=("smeared", "discrete"),
                   help="smeared (default): axisymmetric hinges; discrete: the hinges pass the contact while "
                   "rolling (time-periodic wheel, any --contact)")
    r.add_argument("--wheel", default=None, choices=("native", "python"),
                   help="wheel FMU: native (default when it can be built: the C FMU, one cached build per "
                   "parameter set; falls back to python, stated in summary.txt, for --hinge-model discrete or "
                   "without a C compiler) or python (the pythonfmu FMU, dist/MEWWheel.fmu)")
    r.add_argument("--duration", type=_float, default=10.0, help="simulated time per case [s]")
    r.add_argument("--step", type=_float, default=1e-3, help="communication step [s]")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_positive_int, default=None, help="local worker processes")
    g.add_argument("--scheduler", default=None, help="Dask scheduler address")
    r.add_argument("--out", type=Path, default=Path("results/ride"))
    r.add_argument("--force", action="store_true", help=FORCE_HELP)

    d = sub.add_parser("diagnose", help="model-vs-test diagnosis of a recording directory", epilog=DIAGNOSE_LIMITS)
    d.add_argument("recording", type=Path)
    d.add_argument("--model", type=Path, default=None)
    d.add_argument("--out", type=Path, default=Path("results/diagnosis"))
    d.add_argument("--force", action="store_true", help=FORCE_HELP)

    de = sub.add_parser("demo", help="the main job: build the FMU and run the hinge-count ride study")
    de.add_argument("--out", type=Path, default=Path("results"))
    de.add_argument("--force", action="store_true", help=FORCE_HELP)
    de.add_argument("--quick", action="store_true", help="a short study (fewer seeds, shorter runs)")
    return p


def cmd_modes(a: argparse.Namespace) -> int:
    from mew.model import load_model
    from mew.modes import modes, unstable_n0_frequency
    from mew.params import paper_wheel
    from mew.system import assemble

    if "--hinges" in sys.argv or a.model is None:
        _check_hinges_option("--hinges", a.hinges)
    _in_range("--speed-kmh", a.speed_kmh, 0.0, MAX_SPEED_KMH, "km/h") if a.speed_kmh >= 0 else None
    _in_range("--f-max", a.f_max, 0.0, 1e5, "Hz", lo_open=True) if a.f_max >= 0 else None
    if a.model is not None:
        md = load_model(a.model)
        params, physics = md.params, list(md.physics)
        if a.hinges != 12 or "--hinges" in sys.argv:
            params = params.with_hinges(a.hinges)
    else:
        params, physics = paper_wheel(a.hinges), ["ring", "smeared_foundation"]
    if a.undamped:
        params = params.undamped()
    for name, v in (("--load-n", a.load_n), ("--speed-kmh", a.speed_kmh), ("--f-max", a.f_max)):
        if not (v == v and abs(v) != float("inf")) or v < 0:
            raise MewInputError(f"{name} must be a finite number >= 0, got {v}")
    loaded = a.load_n > 0
    frame = a.frame or ("ground" if loaded else "ring")
    if a.speed_kmh > 0 and "rotation" not in physics:
        physics.append("rotation")
    if loaded and "ground_contact" not in physics:
        physics.append("ground_contact")
    harmonics = a.harmonics or (60 if loaded else 20)
    def solve(p, speed_kmh: float, load_n: float):
        ph = [t for t in physics if (t != "rotation" or speed_kmh > 0) and (t != "ground_contact" or load_n > 0)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MewWarning)
            sy = assemble(p, ph, harmonics=harmonics, frame=frame, speed_kmh=speed_kmh, load_n=load_n,
                          hoop_tension=not a.no_hoop_tension)
        return sy, modes(sy, f_max=a.f_max)

    try:
        system, ms = solve(params, a.speed_kmh, a.load_n)
    except MewPhysicsError as exc:
        if "unstable" not in str(exc):
            raise
        from mew.stability import instability_cause

        cause = instability_cause(params, solve, speed_kmh=a.speed_kmh, load_n=a.load_n, speed_name="--speed-kmh",
                                  load_name="--load-n")
        raise MewInputError(f"the model is unstable: {cause}; {exc}",
                            where=str(a.model) if a.model is not None else "the paper's wheel") from None
    notes = list(system.notes)
    if params.k_v < 0:
        notes.append(f"the excluded n = 0 mode would be at {unstable_n0_frequency(params).imag:.1f}j Hz (unstable)")
    if system.contact is not None:
        c = system.contact
        notes.append(f"static contact: {c.count} point(s) at {', '.join(f'{x:.2f}' for x in c.theta * 57.29577951308232)}"
                     f" deg, forces {', '.join(f'{x:.1f}' for x in c.force)} N")
    if a.speed_kmh > 0:
        notes.append("rotation " + ("with" if not a.no_hoop_tension else "without") + " centrifugal hoop tension")
    doc = {"schema": "mew.modes/1", "hinges": params.hinges, "load_n": a.load_n, "speed_kmh": a.speed_kmh,
           "frame": frame, "harmonics": harmonics, "physics": list(system.physics),
           "modes": [m.to_dict() for m in ms], "notes": notes}
    if a.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(f"MEW modes: {params.hinges} hinges, load {a.load_n:g} N, speed {a.speed_kmh:g} km/h, "
          f"{frame}-fixed frame, harmonics 1..{harmonics}")
    print(f"{'mode':<16}{'f [Hz]':>10}{'zeta [%]':>10}  frame")
    for m in ms:
        print(f"{m.label:<16}{m.f_hz:>10.2f}{100 * m.zeta:>10.2f}  {m.frame}")
    for n in notes:
        print(f"note: {n}")
    return 0


CAMPBELL_STAMP = "mew-command"  # PNG text chunk marking a Campbell plot as a mew result


def _is_campbell_result(path: Path) -> bool:
    """A previous ``mew campbell`` file: its JSON (schema mew.campbell/1) or its PNG (text chunk)."""
    if path.suffix.lower() == ".json":
        if path.stat().st_size > 10_000_000:
            return False
        return json.loads(path.read_text(encoding="utf-8")).get("schema") == "mew.campbell/1"
    from PIL import Image

    with Image.open(path) as im:
        return getattr(im, "text", {}).get(CAMPBELL_STAMP) == "mew campbell"


def cmd_campbell(a: argparse.Namespace) -> int:
    import numpy as np

    from mew.campbell import campbell, plot_campbell
    from mew.params import paper_wheel

    _check_hinges_option("--hinges", a.hinges)
    if not (0 < a.max_speed_kmh < 1000):
        raise MewInputError(f"--max-speed-kmh must be in (0, 1000), got {a.max_speed_kmh}")
    from mew.io.safe import output_files

    out = Path(a.out)
    if out.is_dir() or out.suffix.lower() != ".png" or not out.stem:
        raise MewInputError("is a directory; give the .png file to write" if out.is_dir() else
                            "must be a .png file path (the JSON is written beside it)", where=f"--out {a.out}")
    targets = [(out, ".png"), (out.with_suffix(".json"), ".json")]
    with output_files(targets, "mew campbell", is_own=_is_campbell_result, force=a.force) as (png, js):
        data = campbell(paper_wheel(a.hinges), np.linspace(0.0, a.max_speed_kmh, 31), frame=a.frame,
                        hoop_tension=not a.no_hoop_tension)
        plot_campbell(data, png, metadata={CAMPBELL_STAMP: "mew campbell"})
        doc = {"schema": "mew.campbell/1", "frame": a.frame, "hinges": a.hinges,
               "speed_kmh": data["speed_kmh"].tolist(),
               "curves_hz": {k: v.tolist() for k, v in data["curves"].items()}}
        js.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    print(f"Campbell diagram ({a.frame} frame, 0-{a.max_speed_kmh:g} km/h) written to {a.out}")
    return 0


def cmd_fmu(a: argparse.Namespace) -> int:
    from fmu_src import cli as fmu_cli

    return fmu_cli.run(a)


#: ``mew ride`` corner defaults without a preset: (attribute, QuarterCar default).
RIDE_CAR_DEFAULTS = (("body_mass", 350.0), ("spring", 20e3), ("damper", 1.5e3))


def apply_preset(a: argparse.Namespace) -> argparse.Namespace:
    """Fill the corner flags of ``mew ride`` left unset (None) from ``--preset`` or the defaults."""
    if getattr(a, "preset", None) is not None:
        from vehicle.presets import load_preset

        pr = load_preset(a.preset)  # unknown name or bad file: one-line MewInputError, exit 2
        values = {"body_mass": pr.car.body_mass, "spring": pr.car.spring_k, "damper": pr.car.damper_c}
        if a.tread_stiffness is None:
            a.tread_stiffness = pr.tread_stiffness
        a.tread_damping = pr.tread_damping  # the preset's tread dashpot goes with its tread
        a.preset_name = pr.name
    else:
        values = dict(RIDE_CAR_DEFAULTS)
    for name, _ in RIDE_CAR_DEFAULTS:
        if getattr(a, name, None) is None:
            setattr(a, name, values[name])
    return a


def cmd_ride(a: argparse.Namespace) -> int:
    from vehicle import cli as ride_cli

    return ride_cli.run(apply_preset(a))


def cmd_diagnose(a: argparse.Namespace) -> int:
    from mew.diagnose import cli as diag_cli

    return diag_cli.run(a)


def cmd_demo(a: argparse.Namespace) -> int:
    try:
        from vehicle import cli as ride_cli
    except ImportError:
        ride_cli = None
    if ride_cli is None or not hasattr(ride_cli, "demo"):
        # until the ride study exists: the mode table of the paper's wheel for 6, 9, 12, 18 hinges
        for n in (6, 9, 12, 18):
            cmd_modes(build_parser().parse_args(["modes", "--hinges", str(n)]))
            print()
        return 0
    return ride_cli.demo(a, build_parser().parse_args(["ride"]))


COMMANDS = {"modes": cmd_modes, "campbell": cmd_campbell, "fmu": cmd_fmu, "ride": cmd_ride, "diagnose": cmd_diagnose, "demo": cmd_demo}


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error, already printed on one line (2)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return COMMANDS[args.command](args)
    except (MewInputError, MewPhysicsError) as exc:
        print(f"mew: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
