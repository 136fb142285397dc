"""``mew fmu build --native``: write FMI 2.0 and 3.0 co-simulation FMUs of the wheel, compiled C.

For each FMI version the FMU holds ``modelDescription.xml``, ``sources/`` (the per-build ``model.h``,
the shared core ``mew_core.h``, the version's entry points ``fmi2.c`` / ``fmi3.c`` and the FMI headers
from fmpy's ``c-code`` folder, which are under the FMI standard's BSD license), ``buildDescription.xml``
(FMI 3), ``documentation/index.html`` and ``binaries/<platform>/<id>.so`` compiled here.

The binary is compiled with the system C compiler (``$CC`` or ``cc``) in one command rather than with
``fmpy.build.build_platform_binary``: the sources are one translation unit, the flags (``-O3``: no fast-math, IEEE results,
``-std=c99``, ``-fPIC``) are ours to choose, and CMake is not needed on the build machine; the tests
check that fmpy's CMake build compiles the shipped ``sources/`` too (a tool can rebuild it elsewhere).

Nothing half written: the FMUs are assembled in a temporary folder beside the targets and moved in by
atomic renames only when all of them are complete; bad parameters or a missing compiler raise
``MewInputError`` before anything is written, a compiler that fails leaves no FMU behind.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from fmu_src.native.codegen import NativeModel, model_header, native_model
from fmu_src.native.codegen_rolling import rolling_blob, rolling_header, rolling_tables
from fmu_src.native.description import build_description, documentation_html, model_description
from fmu_src.native.modal import ModalFormError
from fmu_src.wheel_model import WHEEL_VARIABLES, default_parameters
from mew.errors import MewInputError, MewPhysicsError
from mew.io.safe import output_files

HERE = Path(__file__).resolve().parent
CORE = HERE / "c"
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
           3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
CFLAGS = ("-O3", "-std=c99", "-fPIC", "-shared", "-Wall")


def fmi_headers_dir() -> Path:
    """fmpy's folder of FMI 2/3 headers."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def parse_parameters(pairs: Iterable[str]) -> dict[str, float | int | bool]:
    """``NAME=VALUE`` strings -> the full parameter dict (defaults for the rest); raises MewInputError."""
    params = {s.name: s.start for s in WHEEL_VARIABLES if s.causality == "parameter"}
    specs = {s.name: s for s in WHEEL_VARIABLES if s.causality == "parameter"}
    for item in pairs:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or name not in specs:
            known = ", ".join(specs)
            raise MewInputError(f"expected NAME=VALUE with NAME one of {known}", where=f"--param {item}")
        spec = specs[name]
        text = text.strip()
        try:
            if spec.type == "Boolean":
                if text.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(text)
                value: float | int | bool = text.lower() in ("true", "1")
            elif spec.type == "Integer":
                value = int(text)
            else:
                value = float(text)
        except ValueError:
            raise MewInputError(f"{text!r} is not a {spec.type} value", where=f"--param {name}") from None
        params[name] = value
    return params


def check_parameters(params: Mapping[str, float | int | bool]) -> None:
    """Every parameter known, finite and inside its table [min, max] (MewInputError naming the first bad one)."""
    specs = {s.name: s for s in WHEEL_VARIABLES if s.causality == "parameter"}
    for name in params:
        if name not in specs:
            raise MewInputError(f"unknown parameter (known: {', '.join(specs)})", where=f"parameter '{name}'")
    for name, spec in specs.items():
        if name not in params or spec.type == "Boolean":
            continue
        v = float(params[name])
        if not math.isfinite(v) or not spec.min <= v <= spec.max:
            unit = f" {spec.unit}" if spec.type == "Real" else ""
            raise MewInputError(f"{params[name]!r}{unit} is outside its valid range [{spec.min:g}, {spec.max:g}]{unit}",
                                where=f"parameter '{name}'")
    if params.get("unilateral") and not float(params.get("tread_stiffness", 0.0)) > 0.0:
        raise MewInputError("unilateral contact needs tread_stiffness > 0 (a pinned ring cannot take off)",
                            where="parameter 'unilateral'")


def rolling_native_model(params: dict, step_size: float) -> NativeModel:
    """The native model with discrete hinges: the smeared model of the same parameters for the core's
    bookkeeping (compiled, unused) and the discrete-hinge tables (``nm.rolling``, codegen_rolling)."""
    from fmu_src.native.codegen import K_OUT_REAL, _token, native_variables
    from fmu_src.wheel_model import OUTPUTS

    rt = rolling_tables(params, step_size, tuple(OUTPUTS))
    nm = native_model({**params, "hinge_model": 0})
    nm.params = dict(params)
    nm.variables = native_variables(params, nm.f_static)
    if [v.name for v in nm.variables if v.kind == K_OUT_REAL] != list(OUTPUTS):  # the C output order
        raise RuntimeError("native output order differs from the rolling pair's")
    nm.token = "{" + _token(nm) + "}"
    # ModelStructure (description.dependencies) from the discrete wheel's own feedthrough: per mode the largest
    # |D| over the node angles of the output rows' input columns (pinned: it differs from the smeared wheel's)
    nm.feedthrough = tuple(np.abs(rt.arrays[8 + k][:, :, rt.nx : rt.nx + 4]).max(axis=0) for k in (0, 1))
    nm.notes = nm.notes + [f"discrete hinges: step maps for h = {rt.h:g} s, {rt.nx} states, {rt.megabytes:.0f} MB "
                           "of tables in resources/mew_rolling.bin"]
    nm.rolling = rt
    return nm


def is_native_fmu(path: Path) -> bool:
    """True when ``path`` is a native FMU this project built (its modelDescription.xml names a model
    ``MEW...Native<n>``): the only existing file ``mew fmu build --native`` replaces without force."""
    import re

    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as z:
        try:
            info = z.getinfo("modelDescription.xml")
        except KeyError:
            return False
        if info.file_size > 50_000_000:
            return False
        head = z.read(info)[:4000].decode("utf-8", "replace")
    return re.search(r'modelName="MEW[A-Za-z]*Native[23]"', head) is not None


def find_compiler() -> str:
    """Path of the C compiler (``$CC`` or ``cc``); MewInputError when there is none."""
    name = os.environ.get("CC") or "cc"
    path = shutil.which(name)
    if path is None:
        raise MewInputError(f"no C compiler found ({name!r} is not on PATH; install one, e.g. apt-get install gcc, "
                            "or set CC)", where="mew fmu build --native")
    return path


def _write_fmu(nm: NativeModel, target: Path, model_identifier: str, version: int, compiler: str,
               empty: bool, work: Path) -> Path:
    """Assemble and compile one FMU in ``work``; return the finished .fmu there (moved in by the caller)."""
    with tempfile.TemporaryDirectory(prefix=f".{model_identifier}.", dir=work) as tmp:
        root = Path(tmp) / "fmu"
        src = root / "sources"
        src.mkdir(parents=True)
        header = model_header(nm, empty=empty)
        rt = getattr(nm, "rolling", None)
        if rt is not None:  # discrete hinges: sizes and types in model.h, the numbers in resources/ (codegen_rolling)
            cut = header.rindex("#endif")
            header = header[:cut] + rolling_header(rt, nm.discard_on_loss) + header[cut:]
            shutil.copy(CORE / "mew_rolling.h", src / "mew_rolling.h")
            (root / "resources").mkdir()
            (root / "resources" / "mew_rolling.bin").write_bytes(rolling_blob(rt))
        (src / "model.h").write_text(header, encoding="utf-8")
        shutil.copy(CORE / "mew_core.h", src / "mew_core.h")
        shutil.copy(CORE / f"fmi{version}.c", src / f"fmi{version}.c")
        for h in HEADERS[version]:
            shutil.copy(fmi_headers_dir() / h, src / h)
        md = model_description(nm, model_identifier, version)
        if rt is not None:  # the step the maps are for
            md = md.replace('stepSize="0.001"', f'stepSize="{rt.h!r}"')
        (root / "modelDescription.xml").write_text(md, encoding="utf-8")
        if version == 3:
            (src / "buildDescription.xml").write_text(build_description(model_identifier), encoding="utf-8")
        doc = root / "documentation"
        doc.mkdir()
        (doc / "index.html").write_text(documentation_html(nm, model_identifier, version, empty), encoding="utf-8")
        binary = root / "binaries" / PLATFORM[version] / f"{model_identifier}.so"
        binary.parent.mkdir(parents=True)
        cmd = [compiler, *CFLAGS, f"-I{src}", "-o", str(binary), str(src / f"fmi{version}.c"), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if res.returncode != 0:
            first = (res.stderr.strip().splitlines() or ["(no message)"])[0]
            raise MewInputError(f"the C compiler failed ({' '.join(cmd[:2])} ...): {first}",
                                where="mew fmu build --native")
        part = work / target.name
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            for f in sorted(root.rglob("*")):
                if f.is_file():  # the step maps are float64 (deflate gains little and costs seconds): stored
                    z.write(f, f.relative_to(root).as_posix(),
                            compress_type=zipfile.ZIP_STORED if f.suffix == ".bin" else None)
    return part


def build_native_fmus(out_dir: str | Path = Path("dist"), params: Mapping[str, float | int | bool] | None = None, *,
                      versions: Iterable[int] = (2, 3), empty: bool = False, name: str | None = None,
                      force: bool = False, step_size: float = 1e-3) -> list[Path]:
    """Build the native wheel FMUs and return their paths.

    Args:
        out_dir: folder for ``<name>2.fmu`` and ``<name>3.fmu``.
        params: wheel parameters (table names and units, as the pythonfmu FMU's); missing ones take their
            defaults. Checked against the table's ranges first (MewInputError).
        versions: FMI major versions to write (2, 3).
        empty: write the empty FMU (same interface, do-nothing step) instead, for benchmarks.
        name: model identifier stem (default ``MEWWheelNative`` or ``MEWEmptyNative``).
        force: replace existing files that are not native FMUs of this project (mew/io/safe.py).
        step_size: communication step [s] the discrete-hinge step maps are made for (``hinge_model`` = 1; steps
            that are whole multiples of it run as several; others are a Discard). Unused for smeared hinges.
    """
    full = default_parameters()
    full.update(dict(params or {}))
    check_parameters(full)
    out = Path(out_dir)
    if out.suffix == ".fmu" or (out.exists() and not out.is_dir()):
        raise MewInputError("--native writes two FMUs: give a folder", where=str(out))
    compiler = find_compiler()
    try:
        if int(full.get("hinge_model", 0)) == 1 and not empty:
            nm = rolling_native_model(full, float(step_size))
        else:
            nm = native_model(full)
    except ModalFormError as exc:  # the physics of these parameters has no reliable closed-form stepping
        raise MewPhysicsError(f"no native FMU for these parameters: {exc}") from None
    stem = name or ("MEWEmptyNative" if empty else "MEWWheelNative")
    targets = [out / f"{stem}{v}.fmu" for v in versions]
    # through mew/io/safe.py like the pythonfmu build: every target checked first (a file that is not
    # a wheel FMU of ours needs force), built in a fresh folder beside them, moved in only when all
    # are complete (a failing compiler leaves none)
    with output_files([(t, ".fmu") for t in targets], "mew fmu build --native", is_own=is_native_fmu,
                      force=force, option="--output") as tmps:
        for tmp, v in zip(tmps, versions):
            part = _write_fmu(nm, tmp, f"{stem}{v}", v, compiler, empty, tmp.parent)
            if part != tmp:
                os.replace(part, tmp)
    return targets
