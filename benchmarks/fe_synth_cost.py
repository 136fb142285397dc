"""Where an FE-truth recording's synthesis spends its CPU, and whether a code change altered the recordings.

``--profile`` (default): every FE cell of the identification benchmark (``--cells``, default all effects
and the null at both levels, seed ``--seed``, as ``benchmarks/diagnose.py`` makes them: 10 sensors, 1.5 s,
3 hits) is synthesised in this process with the generator's stages wrapped by CPU timers (exclusive
time: a stage called inside another counts only once): FE assembly, eigen-solutions (the calibration's
complex modes, the modal reduction), the linear closed-form response, the tension-only integration
(its DOP853 part apart from the rest of it), the anti-alias filter, the noise, writing the recording,
and the rest (one recording is synthesised and discarded first: a process's first BLAS calls and
imports cost ~0.5-1 s once). Prints a table of CPU seconds and shares per cell and in total.

``--save DIR``: also store every recording's time histories as read back from its files (npz per cell),
``--compare DIR_A DIR_B``: the largest difference per cell between two such stores, absolute and over
the channel's noise level (``noise`` x the channel's RMS, as the generator adds it), and whether the
files are byte-identical (the UFF text). Usage, before/after a change:
``python benchmarks/fe_synth_cost.py --save /tmp/a`` (old checkout on PYTHONPATH), then ``--save /tmp/b``
(new), then ``--compare /tmp/a /tmp/b``. One process, one BLAS thread; the machine may be shared.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mew.diagnose import fe_synth as FS  # noqa: E402
from mew.diagnose import synth as S  # noqa: E402

STAGES = ("assembly", "eigen", "linear_response", "tension_only_ode", "tension_only_rest", "filter", "noise",
          "write", "other")


class _Timers:
    """Exclusive CPU seconds per stage: a stage entered inside another pauses the outer one."""

    def __init__(self) -> None:
        self.cpu = dict.fromkeys(STAGES, 0.0)
        self.stack: list[tuple[str, float]] = []

    def wrap(self, fn: Any, stage: str) -> Any:
        def inner(*a: Any, **k: Any) -> Any:
            now = time.process_time()
            if self.stack:
                outer, t = self.stack[-1]
                self.cpu[outer] += now - t
            self.stack.append((stage, now))
            try:
                return fn(*a, **k)
            finally:
                end = time.process_time()
                st, t = self.stack.pop()
                self.cpu[st] += end - t
                if self.stack:
                    self.stack[-1] = (self.stack[-1][0], end)
        return inner


def _patch(timers: _Timers) -> None:
    """Wrap the generator's stages (module attributes, so every caller sees the wrapped ones)."""
    import scipy.integrate

    from mew.fe import dynamics as DY
    from mew.fe import ring as RG

    FS.assemble_fe = timers.wrap(FS.assemble_fe, "assembly")
    RG.assemble_fe = FS.assemble_fe
    for mod in (FS, DY):
        for name in ("fe_modes", "modal_model"):
            if hasattr(mod, name):
                setattr(mod, name, timers.wrap(getattr(mod, name), "eigen"))
    FS.half_sine_response = timers.wrap(FS.half_sine_response, "linear_response")
    FS.tension_only_response = timers.wrap(FS.tension_only_response, "tension_only_rest")
    scipy.integrate.solve_ivp = timers.wrap(scipy.integrate.solve_ivp, "tension_only_ode")
    FS.sosfilt = timers.wrap(FS.sosfilt, "filter")
    FS.coloured_noise = timers.wrap(FS.coloured_noise, "noise")
    FS.write_recording = timers.wrap(FS.write_recording, "write")


def fe_cells(levels: list[str]) -> list[str]:
    return [f"fe:{e or 'none'}:{lv}" for lv in levels for e in (None, *FS.FE_EFFECTS)]


def _read_back(rec_dir: Path) -> dict[str, np.ndarray]:
    from mew.io import load_run, read_recording

    rec = read_recording(rec_dir)
    out = {}
    for r in rec.runs:
        td = load_run(rec, r)
        out[f"{r.id}/force"] = np.asarray(td.force)
        for name, v in td.responses.items():
            out[f"{r.id}/{name}"] = np.asarray(v)
    return out


def _digest(rec_dir: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(rec_dir.iterdir()):
        if p.suffix == ".uff":
            h.update(p.read_bytes())
    return h.hexdigest()


def profile(cells: list[str], seed: int, save: Path | None, warmup: bool = True,
            test_kind: str = "impact") -> list[dict[str, Any]]:
    timers = _Timers()
    _patch(timers)
    if warmup:  # a process's first BLAS products and imports cost ~0.5-1 s once: not the first cell's
        with tempfile.TemporaryDirectory(prefix="mewfecost_") as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            FS.make_fe_recording(Path(tmp) / "rec", None, "milder", seed + 7, duration=1.5, hits=3)
        timers.cpu = dict.fromkeys(STAGES, 0.0)
    rows = []
    for cell in cells:
        _, eff, level = cell.split(":")
        effect = None if eff == "none" else eff
        before = dict(timers.cpu)
        c0 = time.process_time()
        with tempfile.TemporaryDirectory(prefix="mewfecost_") as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            wrapped = timers.wrap(FS.make_fe_recording, "other")
            path, truth = wrapped(Path(tmp) / "rec", effect, level, seed, duration=1.5, hits=3,
                                  test_kind=test_kind)
            total = time.process_time() - c0
            if save is not None:
                save.mkdir(parents=True, exist_ok=True)
                data = _read_back(path.parent)
                np.savez(save / f"{cell.replace(':', '_')}_{seed}.npz", **data)
                (save / f"{cell.replace(':', '_')}_{seed}.json").write_text(json.dumps(
                    {"sha256": _digest(path.parent), "noise": truth["noise"], "value": truth["value"]}))
        row = {"cell": cell, "seed": seed, "cpu_s": total, "load_avg": os.getloadavg()[0],
               **{k: timers.cpu[k] - before[k] for k in STAGES}}
        rows.append(row)
        print(f"{cell}: {total:.2f} s CPU " + " ".join(f"{k} {row[k]:.2f}" for k in STAGES), flush=True)
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    head = "| cell | CPU s | " + " | ".join(STAGES) + " |"
    lines = [head, "|---|---|" + "---|" * len(STAGES)]
    for r in rows:
        lines.append(f"| {r['cell']} | {r['cpu_s']:.2f} | " + " | ".join(f"{r[k]:.2f}" for k in STAGES) + " |")
    tot = sum(r["cpu_s"] for r in rows)
    lines.append(f"| all {len(rows)} | {tot:.1f} | " + " | ".join(
        f"{sum(r[k] for r in rows):.1f} ({100 * sum(r[k] for r in rows) / tot:.0f} %)" for k in STAGES) + " |")
    return "\n".join(lines)


def compare(a: Path, b: Path) -> int:
    worst = 0.0
    n_diff = 0
    for fa in sorted(a.glob("*.npz")):
        fb = b / fa.name
        if not fb.exists():
            print(f"{fa.stem}: missing in {b}")
            continue
        ja, jb = (json.loads(p.with_suffix(".json").read_text()) for p in (fa, fb))
        da, db = np.load(fa), np.load(fb)
        dmax, ratio = 0.0, 0.0
        for k in da.files:
            d = np.abs(da[k] - db[k])
            # the channel's noise level: noise x its RMS (responses), force_noise x the peak (force)
            lvl = (0.002 * np.max(np.abs(da[k]), axis=-1) if k.endswith("/force")
                   else ja["noise"] * np.sqrt(np.mean(da[k] ** 2, axis=-1)))
            dmax = max(dmax, float(d.max()))
            ratio = max(ratio, float(np.max(d.max(axis=-1) / lvl)))
        same = ja["sha256"] == jb["sha256"]
        n_diff += not same
        worst = max(worst, ratio)
        print(f"{fa.stem}: files {'byte-identical' if same else 'DIFFER'}; max |diff| {dmax:.3g}, "
              f"over the noise level {ratio:.3g}; calibrated value {ja['value']!r} vs {jb['value']!r}")
    print(f"{n_diff} recordings differ; largest difference over the noise level {worst:.3g}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", nargs="*", default=None, help="fe:EFFECT:LEVEL cells (default: all FE cells)")
    ap.add_argument("--levels", nargs="*", default=list(S.LEVELS))
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--save", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    ap.add_argument("--compare", type=Path, nargs=2, default=None)
    ap.add_argument("--test-kind", default="impact", choices=FS.FE_TEST_KINDS)
    ap.add_argument("--no-warmup", action="store_true", help="do not synthesise (and discard) one recording first")
    args = ap.parse_args(argv)
    if args.compare:
        return compare(*args.compare)
    rows = profile(args.cells or fe_cells(args.levels), args.seed, args.save, not args.no_warmup, args.test_kind)
    print(table(rows))
    if args.out:
        args.out.write_text(json.dumps({"schema": "mew.benchmark.fe_synth_cost/1", "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
