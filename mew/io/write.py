"""Write ``mew.recording/1`` directories: ``recording.json`` plus UFF 58 (ASCII) or CSV data files.

Only ASCII dataset 58 is written: pyuff 2.5.8's binary (58b) writer lost the first record and
wrote sets it could not read back (DESIGN.md section 9). Reading 58b from other systems works.

What the formats keep (the round-trip precision the tests check):
- UFF 58 ASCII: values as E20.12 (pyuff always writes double precision, ~12 significant digits);
  the abscissa start and increment as E13.5 (6 significant digits), so a sample rate or line
  spacing that is not a short decimal comes back rounded to 6 digits.
- CSV: every value with 17 significant digits (exact for float64).
- Noise variance of FRFs has no UFF slot and is not written; coherence is (function type 6).
- pyuff's ``write_sets`` replaces NaN by 0 and inf by +-1.8e308 without a word (np.nan_to_num), so
  non-finite data is refused here.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mew.errors import MewInputError
from mew.io.recording import CSV_SUFFIXES, SCHEMA, UFF_SUFFIXES
from mew.io.types import Excitation, FrfData, Mode, Recording, Run, Sensor, TimeData

#: UFF ordinate specific data types
_SPEC = {"displacement": 8, "velocity": 11, "acceleration": 12, "force": 13}


def _sensor_json(s: Sensor) -> dict[str, Any]:
    return {"name": s.name, "node": s.node, "dir": s.dir, "angle_deg": s.angle_deg, "direction": s.direction,
            "quantity": s.quantity, "unit": s.unit, "frame": s.frame}


def _exc_json(e: Excitation) -> dict[str, Any]:
    d = {"name": e.name, "node": e.node, "dir": e.dir, "angle_deg": e.angle_deg, "direction": e.direction,
         "unit": e.unit, "frame": e.frame}
    if e.signal != "impact":  # the default is left out: hammer recordings stay as they were
        d["signal"] = e.signal
    return d


def _mode_json(m: Mode) -> dict[str, Any]:
    d: dict[str, Any] = {}
    if m.n is not None:
        d["n"] = m.n
    d["f_hz"] = float(m.f_hz)
    if m.zeta is not None:
        d["zeta"] = float(m.zeta)
    d.update(m.extra)
    return d


def recording_to_json(rec: Recording) -> dict[str, Any]:
    """The ``recording.json`` document of a Recording."""
    runs = []
    for r in rec.runs:
        d: dict[str, Any] = {"id": r.id, "condition": dict(r.condition)}
        if r.excitation is not None:
            d["excitation"] = _exc_json(r.excitation)
        if r.file is not None:
            d["file"] = r.file
        if r.modes is not None:
            d["modes"] = [_mode_json(m) for m in r.modes]
        d.update(r.extra)
        runs.append(d)
    return {"schema": SCHEMA, "description": rec.description,
            "sensors": [_sensor_json(s) for s in rec.sensors], "runs": runs}


def _write_sets(path: Path, sets: list[dict]) -> None:
    import pyuff

    if path.exists():
        path.unlink()
    uff = pyuff.UFF(str(path))
    # pyuff re-reads and re-scans the whole file after every set it appends (UFF.refresh, its in-memory
    # index of sets: quadratic in the sets, ~half of writing a 66-set recording); the bytes it writes
    # do not depend on it (tests/test_io_write_fast.py), and nothing here reads that index
    uff.refresh = lambda: True
    uff.write_sets(sets, mode="add")


def _coords_set(coords: dict[int, tuple[float, float, float]]) -> dict:
    import pyuff

    nodes = np.array(sorted(coords), dtype=int)  # prepare_2411 wants integer arrays
    xyz = np.array([coords[n] for n in nodes], dtype=float)
    zeros = np.zeros(len(nodes), dtype=int)
    return pyuff.prepare_2411(node_nums=nodes, def_cs=zeros, disp_cs=zeros, color=zeros + 1,
                              x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], return_full_dict=True)


def _rec58(*, func_type: int, name: str, node: int, dir_: int, ref: Excitation | None, x0: float, dx: float,
           data: np.ndarray, abscissa_type: int, abscissa_lab: str, abscissa_unit: str, ord_type: int,
           ord_unit: str, denom_type: int, denom_unit: str, id1: str) -> dict:
    n = len(data)
    if not np.all(np.isfinite(data)):
        # pyuff's write_sets would silently write NaN as 0 (np.nan_to_num): refuse instead
        raise MewInputError(f"{int(np.sum(~np.isfinite(data)))} NaN/inf values cannot be written to UFF",
                            where=f"channel {name!r}")
    return {
        "type": 58, "binary": 0, "func_type": func_type, "id1": id1[:80], "rsp_ent_name": name[:10],
        "rsp_node": int(node), "rsp_dir": int(dir_),
        "ref_ent_name": (ref.name[:10] if ref is not None else "NONE"),
        "ref_node": int(ref.node) if ref is not None else 0, "ref_dir": int(ref.dir) if ref is not None else 0,
        "x": x0 + dx * np.arange(n), "data": data,
        # even spacing with an explicit increment: without these pyuff writes uneven abscissae
        "abscissa_spacing": 1, "abscissa_min": float(x0), "abscissa_inc": float(dx),
        "abscissa_spec_data_type": abscissa_type, "abscissa_axis_lab": abscissa_lab,
        "abscissa_axis_units_lab": abscissa_unit,
        "ordinate_spec_data_type": ord_type, "ordinate_axis_units_lab": ord_unit[:20],
        "orddenom_spec_data_type": denom_type, "orddenom_axis_units_lab": denom_unit,
    }


def write_uff_time(path: str | Path, data: TimeData, sensors: Sequence[Sensor],
                   excitation: Excitation | None) -> Path:
    """Write time histories as UFF 58 ASCII, function type 1: for every hit the force record (if
    any) then one record per sensor. Node coordinates (``data.node_coords``) go to dataset 2411."""
    path = Path(path)
    dt = 1.0 / data.fs
    sets: list[dict] = []
    if data.node_coords:
        sets.append(_coords_set(data.node_coords))
    for k in range(data.n_hits):
        if excitation is not None:
            if data.force is None:
                raise MewInputError("an excitation is given but the data has no force", where=str(path))
            sets.append(_rec58(func_type=1, name=excitation.name, node=excitation.node, dir_=excitation.dir,
                               ref=None, x0=data.t0, dx=dt, data=np.asarray(data.force[k], float),
                               abscissa_type=17, abscissa_lab="Time", abscissa_unit="s",
                               ord_type=_SPEC["force"], ord_unit=excitation.unit, denom_type=0,
                               denom_unit="NONE", id1=f"{excitation.name} hit {k + 1}"))
        for s in sensors:
            sets.append(_rec58(func_type=1, name=s.name, node=s.node, dir_=s.dir, ref=None, x0=data.t0, dx=dt,
                               data=np.asarray(data.responses[s.name][k], float), abscissa_type=17,
                               abscissa_lab="Time", abscissa_unit="s", ord_type=_SPEC[s.quantity],
                               ord_unit=s.unit, denom_type=0, denom_unit="NONE", id1=f"{s.name} hit {k + 1}"))
    _write_sets(path, sets)
    return path


def write_uff_frf(path: str | Path, data: FrfData, sensors: Sequence[Sensor], excitation: Excitation) -> Path:
    """Write FRFs as UFF 58 ASCII, function type 4 (reference = the excitation), plus coherence
    records (function type 6) when ``data.coherence`` is set. ``data.freq`` must be evenly spaced."""
    path = Path(path)
    f = np.asarray(data.freq, float)
    df = float(f[1] - f[0])
    if np.any(np.abs(np.diff(f) - df) > 1e-9 * max(abs(df), 1e-300)):
        raise MewInputError("frequency axis is not evenly spaced", where=str(path))
    sets: list[dict] = []
    if data.node_coords:
        sets.append(_coords_set(data.node_coords))
    by_name = {s.name: s for s in sensors}
    for row, name in enumerate(data.sensors):
        s = by_name[name]
        sets.append(_rec58(func_type=4, name=s.name, node=s.node, dir_=s.dir, ref=excitation, x0=f[0], dx=df,
                           data=np.asarray(data.H[row], complex), abscissa_type=18, abscissa_lab="Frequency",
                           abscissa_unit="Hz", ord_type=_SPEC[s.quantity], ord_unit=s.unit,
                           denom_type=_SPEC["force"], denom_unit=excitation.unit, id1=f"{s.name}/{excitation.name}"))
        if data.coherence is not None:
            sets.append(_rec58(func_type=6, name=s.name, node=s.node, dir_=s.dir, ref=excitation, x0=f[0], dx=df,
                               data=np.asarray(data.coherence[row], float), abscissa_type=18,
                               abscissa_lab="Frequency", abscissa_unit="Hz", ord_type=0, ord_unit="NONE",
                               denom_type=0, denom_unit="NONE", id1=f"coherence {s.name}/{excitation.name}"))
    _write_sets(path, sets)
    return path


def write_csv_time(path: str | Path, data: TimeData, sensors: Sequence[Sensor],
                   excitation: Excitation | None) -> Path:
    """Write a single-hit time history as CSV: ``time_s,<excitation>,<sensors...>``."""
    path = Path(path)
    if data.n_hits != 1:
        raise MewInputError(f"CSV holds one hit, the data has {data.n_hits}", where=str(path))
    cols = [data.time]
    header = ["time_s"]
    if excitation is not None:
        header.append(excitation.name)
        cols.append(np.asarray(data.force[0], float))
    for s in sensors:
        header.append(s.name)
        cols.append(np.asarray(data.responses[s.name][0], float))
    table = np.column_stack(cols)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows([[f"{v:.17g}" for v in row] for row in table])
    return path


def write_recording(directory: str | Path, description: str, sensors: Sequence[Sensor],
                    runs: Sequence[tuple[Run, TimeData | FrfData | None]]) -> Path:
    """Write a recording directory. Each run is ``(Run, data)``: the Run's ``file`` suffix picks the
    format (.uff/.unv: UFF 58 ASCII of time data or FRFs; .csv: time data), or the Run carries
    ``modes`` and data is None. Returns the path of ``recording.json``."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    sensors = list(sensors)
    for run, data in runs:
        if run.modes is not None:
            continue
        if run.file is None:
            raise MewInputError("needs a file or modes", where=f"run {run.id!r}")
        p = d / run.file
        suffix = p.suffix.lower()
        if isinstance(data, FrfData):
            if suffix not in UFF_SUFFIXES:
                raise MewInputError("FRFs are written as UFF (.uff/.unv)", where=f"run {run.id!r}: file")
            if run.excitation is None:
                raise MewInputError("FRFs need an excitation (their reference)", where=f"run {run.id!r}")
            write_uff_frf(p, data, sensors, run.excitation)
        elif isinstance(data, TimeData):
            if suffix in UFF_SUFFIXES:
                write_uff_time(p, data, sensors, run.excitation)
            elif suffix in CSV_SUFFIXES:
                write_csv_time(p, data, sensors, run.excitation)
            else:
                raise MewInputError(f"unknown format {suffix!r}", where=f"run {run.id!r}: file")
        else:
            raise MewInputError("no data given for a file run", where=f"run {run.id!r}")
    rec = Recording(description=description, sensors=sensors, runs=[r for r, _ in runs], path=d)
    jf = d / "recording.json"
    jf.write_text(json.dumps(recording_to_json(rec), indent=2) + "\n", encoding="utf-8")
    return jf
