"""``mew fmu build [--native]`` and ``mew fmu env``.

``build --native`` writes the C FMUs of :mod:`fmu_src.native` (FMI 2.0 and 3.0; the host needs nothing);
``env`` concerns the pythonfmu FMU only.

``env`` prints the environment a non-Python FMI host (OpenModelica, Dymola, Simulink, a C master) needs
to load the wheel FMU: the FMU runs Python in-process, so the host must find libpython (preloaded,
``LD_PRELOAD`` on Linux) and this environment's packages (``PYTHONPATH`` = its site-packages), plus
the project itself when it is installed in editable mode.
"""

from __future__ import annotations

import argparse
import site
import sys
import sysconfig
from pathlib import Path

from mew.errors import MewInputError


def libpython() -> Path | None:
    """Path of the shared libpython of this interpreter, if there is one."""
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    name = sysconfig.get_config_var("LDLIBRARY") or ""
    candidates = [Path(libdir) / name] if libdir and name else []
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    candidates += [Path(libdir) / f"libpython{version}.so.1.0", Path(libdir) / f"libpython{version}.so"]
    for c in candidates:
        if c.suffix != ".a" and c.exists():
            return c
    return None


def env_lines() -> list[str]:
    """Shell lines (POSIX) that let a non-Python FMI host load the wheel FMU with this environment."""
    paths = [p for p in site.getsitepackages() if Path(p).is_dir()]
    project = Path(__file__).resolve().parent.parent
    paths.append(str(project))  # the mew and fmu_src packages (also bundled in the FMU's resources)
    lib = libpython()
    lines = [f"# Python {sys.version.split()[0]} at {sys.executable}"]
    if lib is not None:
        lines.append(f"export LD_PRELOAD={lib}")
    else:
        lines.append("# no shared libpython found for this interpreter: the host must link one itself "
                     "(a Python built with --enable-shared)")
    lines.append("export PYTHONPATH=" + ":".join(paths))
    lines.append(f"export PYTHONHOME={sys.base_prefix}")
    return lines


def is_wheel_fmu(path: Path) -> bool:
    """True when ``path`` is a wheel FMU this project built (a zip whose modelDescription.xml names
    the model MEWWheel): the only existing file ``mew fmu build`` replaces without ``--force``."""
    import zipfile

    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("modelDescription.xml")
        if info.file_size > 50_000_000:
            return False
        head = z.read(info)[:4000].decode("utf-8", "replace")
    return 'modelName="MEWWheel"' in head


def run(args: argparse.Namespace) -> int:
    if args.fmu_command == "build" and getattr(args, "native", False):
        from fmu_src.native.build import build_native_fmus, parse_parameters

        params = parse_parameters(args.param)
        out_dir = Path(args.output) if args.output is not None else Path("dist")
        step = float(getattr(args, "step_size", 1e-3))
        if not (step > 0 and step < 1.0):  # also NaN
            raise MewInputError(f"{step!r} s is not a step size in (0, 1) s", where="--step-size")
        for path in build_native_fmus(out_dir, params, force=bool(getattr(args, "force", False)), step_size=step):
            print(path)
        return 0
    if args.fmu_command == "build":
        from fmu_src.build import FmuBuildError, build_wheel_fmu
        from mew.io.safe import output_files

        if getattr(args, "param", None):
            raise MewInputError("parameters are set at run time in the pythonfmu FMU; --param needs --native",
                                where="--param")
        out = Path(args.output) if args.output is not None else Path("dist/MEWWheel.fmu")
        with output_files([(out, ".fmu")], "mew fmu build", is_own=is_wheel_fmu,
                          force=bool(getattr(args, "force", False)), option="--output") as (tmp,):
            try:
                build_wheel_fmu(tmp)
            except FmuBuildError as exc:  # pragma: no cover - the build is tested to validate
                print(f"mew: FMU build failed: {exc}", file=sys.stderr)
                return 1
        path = out
        print(path)
        return 0
    if args.fmu_command == "env":
        print("\n".join(env_lines()))
        return 0
    raise MewInputError(f"unknown fmu command {args.fmu_command!r}")  # pragma: no cover
