"""The ride study over its grid (issue 10 point 5): does "fewer hinges ride better" survive?

Grid: speed (20-80 km/h) x ISO 8608 class (A-D) x vehicle preset (body mass, strut, tread damping)
x tread stiffness x contact mode (pinned | bilateral | unilateral), every hinge count on the SAME road
seeds in every cell (paired). The road is the study's (vehicle.study.STUDY_ROAD: the wheel band,
enveloped over the wheel's own static patch). Prints, per cell, the ranking of all hinge counts with
the paired-t interval of fewest-vs-most hinges, the contact-loss share, the dynamic load coefficient
and the suspension travel (RMS, max, share of the rattle space), then where the finding holds and
where it flips, and the largest seed scatter of a mean (the record length / seed count is chosen so it
is < 2 %).

    python benchmarks/ride_grid.py                      # the full grid (long: see --estimate)
    python benchmarks/ride_grid.py --reduced            # the reduced grid run in the session
    python benchmarks/ride_grid.py --estimate           # the full grid's CPU time, nothing run
    ... --out DIR                                       # also ride.csv/json, summary.txt, plots

Options narrow any axis (--speeds, --classes, --presets, --treads, --contacts, --hinges, --seeds,
--duration). ``--max-minutes`` refuses (exit 2, nothing run or written) a grid whose estimated wall
time on ``--workers`` exceeds it. Needs the wheel FMU (``$MEW_WHEEL_FMU`` or dist/MEWWheel.fmu).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from mew.errors import MewInputError
from vehicle.presets import load_preset
from vehicle.study import STUDY_ROAD, RideCase, run_case_row, run_sweep, summarize, write_outputs

FULL = {"speeds": [20.0, 40.0, 60.0, 80.0], "classes": ["A", "B", "C", "D"],
        "presets": ["passenger_car", "special_vehicle"], "treads": [1e7, 5e6],
        "contacts": ["pinned", "bilateral", "unilateral"], "hinges": [6, 9, 12, 18], "seeds": [1, 2, 3, 4, 5, 6, 7, 8],
        "duration": 30.0}
REDUCED = {"speeds": [20.0, 60.0], "classes": ["B", "C"], "presets": ["passenger_car", "special_vehicle"],
           "treads": [1e7], "contacts": ["bilateral", "unilateral"], "hinges": [6, 12, 18], "seeds": [1, 2, 3, 4],
           "duration": 6.0}
#: road classes run first (those of ``mew ride``'s default study): a run cut short has them complete
FIRST_CLASSES = ("B", "C")
#: and in them these speeds [km/h] first (the low end, where the issue saw the ranking reverse, and 60)
FIRST_SPEEDS = (20.0, 60.0)
#: CPU seconds per simulated second of one case at 1 ms, pythonfmu wheel (measured here, loaded machine,
#: 12 hinges, class C 60 km/h, 10 s: unilateral 1.7 s, bilateral 1.2 s, pinned 4.7 s of CPU)
CPU_PER_SIM_S = {"pinned": 0.47, "bilateral": 0.12, "unilateral": 0.17}
#: the same on the native C wheel (benchmarks/ride.py --speed, whole case: road, master loop, metrics;
#: 6 and 18 hinges, class C 60 km/h, 10 s: pinned 0.5-0.8 s, bilateral and unilateral 0.3 s of CPU),
#: plus one build per parameter set (about 1.1 s CPU)
NATIVE_CPU_PER_SIM_S = {"pinned": 0.07, "bilateral": 0.03, "unilateral": 0.03}
NATIVE_BUILD_CPU_S = 1.2


def grid_cases(g: dict, wheel: str = "python", keep_trace: bool = True) -> list[RideCase]:
    """The cases of grid ``g`` (pinned has no tread: one tread value for it), cell after cell: classes
    :data:`FIRST_CLASSES` at :data:`FIRST_SPEEDS` first, in them the first tread value (with pinned) for every preset, then the
    next, then the other classes likewise; within a block preset, contact, class, speed (so a partial run
    has whole cells of both cars and every contact mode); ``wheel`` of every case."""
    out = []
    for pname in g["presets"]:
        pr = load_preset(pname)  # unknown preset: MewInputError naming it
        for contact in g["contacts"]:
            treads = [0.0] if contact == "pinned" else g["treads"]
            for k in treads:
                for rc in g["classes"]:
                    for v in g["speeds"]:
                        for n in g["hinges"]:
                            for i, s in enumerate(g["seeds"]):
                                out.append(RideCase(hinges=n, speed_kmh=v, road_class=rc, seed=s,
                                                    duration_s=g["duration"], contact=contact,
                                                    tread_stiffness=None if contact == "pinned" else k,
                                                    tread_damping=pr.tread_damping, car=pr.car, preset=pr.name,
                                                    keep_trace=keep_trace and i == 0, wheel=wheel,
                                                    **STUDY_ROAD))
    # priority for a partial run: the default study's classes (B, C) before the others, and within them the
    # first tread value (and pinned) of every preset before the second, so it covers both cars and all modes
    rank = {float(k): i for i, k in enumerate(g["treads"])}
    return sorted(out, key=lambda c: (c.road_class not in FIRST_CLASSES, float(c.speed_kmh) not in FIRST_SPEEDS,
                                      0 if c.contact == "pinned" else rank[float(c.tread_stiffness)]))


def estimate_cpu_s(cases: list[RideCase]) -> float:
    """CPU seconds of the cases (:data:`CPU_PER_SIM_S` or :data:`NATIVE_CPU_PER_SIM_S` by the cases' wheel,
    at their step relative to 1 ms; native: plus one build per parameter set)."""
    cpu = sum((NATIVE_CPU_PER_SIM_S if c.wheel == "native" else CPU_PER_SIM_S)[c.contact] * c.duration_s
              * (1e-3 / c.dt) for c in cases)
    builds = {(c.hinges, c.speed_kmh, c.contact, c.tread_stiffness, c.tread_damping, c.car.body_mass)
              for c in cases if c.wheel == "native"}
    return cpu + NATIVE_BUILD_CPU_S * len(builds)


def case_key(c: RideCase) -> str:
    """The identity of a grid case in a rows file (cell, hinge count, seed, duration, step)."""
    return (f"{c.preset}|{c.contact}|{c.tread_stiffness:g}|{c.road_class}|{c.speed_kmh:g}|{c.hinges}|{c.seed}|"
            f"{c.duration_s:g}|{c.dt:g}")


def row_key(r: dict) -> str:
    """:func:`case_key` of a metric row."""
    return (f"{r['preset']}|{r['contact']}|{float(r['tread_stiffness']):g}|{r['road_class']}|{float(r['speed_kmh']):g}|"
            f"{int(r['hinges'])}|{int(r['seed'])}|{float(r['duration_s']):g}|{float(r['step_s']):g}")


def read_rows(path: Path) -> list[dict]:
    """The metric rows of a rows file (JSON lines; a torn last line from a killed run is skipped)."""
    import json

    rows = []
    if path.is_file():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                rows.append(json.loads(line))
            except ValueError:
                continue
    return rows


def failures_path(rows_path: Path) -> Path:
    """The JSON-lines file beside ``rows_path`` listing the cases the model refused (case key, message)."""
    return rows_path.with_name(rows_path.stem + ".refused.jsonl")


def run_streaming(cases: list[RideCase], rows_path: Path, workers: int) -> list[dict]:
    """Run the cases not yet in ``rows_path`` on ``workers`` processes, appending each metric row to it (one
    JSON line, flushed) as it completes, so a killed or timed-out run keeps every finished case and a
    rerun resumes; returns all rows of the grid's cases in the file."""
    import json
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    failed_path = failures_path(rows_path)
    done = {row_key(r) for r in read_rows(rows_path)} | {r["key"] for r in read_rows(failed_path)}
    todo = [c for c in cases if case_key(c) not in done]
    print(f"{len(cases) - len(todo)} cases already in {rows_path}; running {len(todo)}", flush=True)
    rows_path.parent.mkdir(parents=True, exist_ok=True)
    if rows_path.is_file() and rows_path.stat().st_size:
        with open(rows_path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            torn = fh.read(1) != b"\n"
        if torn:  # a killed run's torn last line: end it, so the next row starts a line of its own
            with open(rows_path, "a", encoding="utf-8") as fh:
                fh.write("\n")
    t0 = time.perf_counter()
    with open(rows_path, "a", encoding="utf-8") as fh, ProcessPoolExecutor(max_workers=max(1, workers)) as ex:
        it = iter(todo)
        pending = set()
        pending: dict = {}
        for c in it:  # keep the queue short: cases start in grid order, so whole cells finish first
            pending[ex.submit(run_case_row, c)] = c
            if len(pending) >= 4 * workers:
                break
        n = 0
        while pending:
            fin, _ = wait(set(pending), return_when=FIRST_COMPLETED)
            for fu in fin:
                c = pending.pop(fu)
                nxt = next(it, None)
                if nxt is not None:
                    pending[ex.submit(run_case_row, nxt)] = nxt
                try:
                    row = fu.result()
                except MewInputError as exc:  # the model refuses the case (e.g. the ring leaves its validity
                    # band on a class-D road): recorded, its cell reported as outside the model, the grid goes on
                    with open(failed_path, "a", encoding="utf-8") as ff:
                        ff.write(json.dumps({"key": case_key(c), "error": str(exc)}) + "\n")
                    print(f"  case {case_key(c)} refused: {exc}", flush=True)
                    continue
                fh.write(json.dumps({k: v for k, v in row.items() if v is None or isinstance(v, str | int | float)})
                         + "\n")
                fh.flush()
                n += 1
                if n % 50 == 0:
                    el = time.perf_counter() - t0
                    print(f"  {n}/{len(todo)} cases, {el / 60:.1f} min, {el / n:.2f} s per case", flush=True)
    keys = {case_key(c) for c in cases}
    return [r for r in read_rows(rows_path) if row_key(r) in keys]


def complete_cells(rows: list[dict], g: dict) -> list[dict]:
    """The rows of the cells that have every hinge count on every seed of the grid (a partial run's whole
    cells); a cell topped up with more seeds (:func:`top_up_cases`) keeps the extra seeds that every
    hinge count has."""
    from vehicle.study import cell_of

    by: dict[tuple, list[dict]] = {}
    for r in rows:
        by.setdefault(cell_of(r), []).append(r)
    out = []
    for rs in by.values():
        seeds = [{int(x["seed"]) for x in rs if int(x["hinges"]) == h} for h in g["hinges"]]
        common = set.intersection(*seeds)
        if set(g["seeds"]) <= common:
            out.extend(x for x in rs if int(x["seed"]) in common)
    return out


def top_up_cases(cases: list[RideCase], doc: dict, limit: float, extra_seeds: list[int]) -> list[RideCase]:
    """Cases with ``extra_seeds`` for the cells of ``doc`` (a summary) whose largest seed scatter of a mean
    Wk RMS exceeds ``limit`` [-]: the same cell, every hinge count, the new seeds (record length kept)."""
    import dataclasses

    from vehicle.study import cell_of

    over = set()
    for grp in doc["groups"]:
        if max((p["scatter_of_mean"] or 0.0) for p in grp["per_hinges"].values()) > limit:
            over.add(tuple(grp[k] for k in ("preset", "body_mass", "contact", "tread_stiffness", "road_class",
                                            "speed_kmh")))
    seen, out = set(), []
    for c in cases:
        cell = cell_of({"preset": c.preset, "body_mass": c.car.body_mass, "contact": c.contact,
                        "tread_stiffness": c.tread_stiffness, "road_class": c.road_class, "speed_kmh": c.speed_kmh})
        if cell in over and (cell, c.hinges) not in seen:
            seen.add((cell, c.hinges))
            out.extend(dataclasses.replace(c, seed=s, keep_trace=False) for s in extra_seeds)
    return out


def write_cell_results(doc: dict, g: dict, path: Path, meta: dict) -> None:
    """The per-cell summary (small: no per-case rows) as JSON ``path`` and a CSV beside it (same stem):
    one CSV row per cell and hinge count, with the fewest-vs-most-hinges paired interval."""
    import csv
    import json

    path.parent.mkdir(parents=True, exist_ok=True)
    cells = []
    for grp in doc["groups"]:
        cells.append({k: grp[k] for k in ("preset", "body_mass", "contact", "tread_stiffness", "road_class",
                                          "speed_kmh", "label", "ranking", "per_hinges", "pairwise")})
    path.write_text(json.dumps({"schema": "mew.ride_grid/1", "grid": g, **meta, "cells": cells,
                                "conclusion": {k: doc["conclusion"][k] for k in ("holds", "flips", "unresolved")}},
                               indent=1), encoding="utf-8")
    cols = ["preset", "body_mass", "contact", "tread_stiffness", "road_class", "speed_kmh", "hinges", "n_seeds",
            "awk_rms_mean", "awk_rms_std", "scatter_of_mean", "dlc", "contact_loss_share", "travel_rms",
            "travel_max_max", "rattle_used_max", "vs_most_diff_pct", "vs_most_ci_lo", "vs_most_ci_hi", "vs_most_verdict",
            "ranking"]
    with open(path.with_suffix(".csv"), "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for c in cells:
            hs = sorted(int(h) for h in c["per_hinges"])
            for h in hs:
                ph = c["per_hinges"][str(h)]
                e = next((x for x in c["pairwise"] if x["fewer"] == h and x["more"] == hs[-1]), None)
                w.writerow([c["preset"], c["body_mass"], c["contact"], c["tread_stiffness"], c["road_class"],
                            c["speed_kmh"], h, ph["n"], f"{ph['mean']:.6g}", f"{ph['std']:.6g}",
                            f"{ph['scatter_of_mean']:.4g}" if ph["scatter_of_mean"] is not None else "",
                            f"{ph['dlc']:.5g}", f"{ph['contact_loss_share']:.5g}", f"{ph['travel_rms']:.5g}",
                            f"{ph['travel_max_max']:.5g}", f"{ph['rattle_used_max']:.4g}",
                            *((f"{e['diff_pct']:.3f}", f"{e['ci_pct'][0]:.3f}", f"{e['ci_pct'][1]:.3f}", e["verdict"])
                              if e and e["ci_pct"] else ("", "", "", "")), c["ranking"]])


def table(doc: dict) -> str:
    """One line per cell: ranking, fewest-vs-most hinges interval, flight, DLC, travel."""
    head = (f"{'preset':<16}{'contact':<11}{'tread':>7} {'cl':<3}{'km/h':>5}  {'ranking (best first)':<22}"
            f"{'few-vs-most % [95 % CI]':<26}{'lost %':>12}{'DLC':>12}{'trav rms/max mm':>17}{'rattle%':>8}{'scat%':>6}")
    lines = [head, "-" * len(head)]
    for g in doc["groups"]:
        ph = g["per_hinges"]
        hs = sorted(int(h) for h in ph)
        lo, hi = str(hs[0]), str(hs[-1])
        e = next((x for x in g["pairwise"] if x["fewer"] == hs[0] and x["more"] == hs[-1]), None)
        ci = (f"{e['diff_pct']:+6.1f} [{e['ci_pct'][0]:+.1f},{e['ci_pct'][1]:+.1f}]" if e and e["ci_pct"] else "-")
        scat = max((p["scatter_of_mean"] or 0.0) for p in ph.values())
        lines.append(
            f"{g['preset'] or '-':<16}{g['contact'] or '-':<11}{(g['tread_stiffness'] or 0):>7.0e} {g['road_class']:<3}"
            f"{g['speed_kmh']:>5.0f}  {g['ranking']:<22}{ci:<26}"
            f"{100 * ph[lo]['contact_loss_share']:>5.1f}/{100 * ph[hi]['contact_loss_share']:<5.1f} "
            f"{ph[lo]['dlc']:>5.2f}/{ph[hi]['dlc']:<5.2f} "
            f"{1e3 * ph[hi]['travel_rms']:>6.1f}/{1e3 * ph[hi]['travel_max_max']:<6.1f}    "
            f"{100 * max(p['rattle_used_max'] for p in ph.values()):>6.0f}{100 * scat:>6.1f}")
    lines.append("(lost %, DLC: fewest/most hinges; travel: most hinges; rattle: largest share of the bump-stop "
                 "travel used in the cell; scat: largest seed scatter of a mean Wk RMS)")
    return "\n".join(lines)


def max_scatter(doc: dict) -> float:
    """The largest relative seed scatter of a mean Wk RMS over all cells and hinge counts [-]."""
    return max((p["scatter_of_mean"] or 0.0) for g in doc["groups"] for p in g["per_hinges"].values())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reduced", action="store_true", help="the reduced grid (module docstring)")
    ap.add_argument("--estimate", action="store_true", help="print the grid's size and CPU time only")
    for k in ("speeds", "treads"):
        ap.add_argument(f"--{k}", type=float, nargs="+")
    for k in ("classes", "presets", "contacts"):
        ap.add_argument(f"--{k}", nargs="+")
    for k in ("hinges", "seeds"):
        ap.add_argument(f"--{k}", type=int, nargs="+")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--max-minutes", type=float, default=None, help="refuse a grid estimated to take longer")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--wheel", choices=("native", "python"), default="native",
                    help="wheel FMU (default native: one cached C build per parameter set, no FMU file needed)")
    ap.add_argument("--rows", type=Path, default=None,
                    help="stream every case's metric row to this JSON-lines file as it completes (a rerun resumes "
                         "from it; a timed-out run keeps its finished cases); cases the model refuses go to "
                         "ROWS_STEM.refused.jsonl beside it")
    ap.add_argument("--results", type=Path, default=None,
                    help="write the per-cell summary of the complete cells (JSON, and CSV beside it), e.g. "
                         "benchmarks/results/ride_grid.json")
    ap.add_argument("--summarize-only", action="store_true", help="with --rows: summarise the file, run nothing")
    ap.add_argument("--top-up", type=float, default=None, metavar="PCT",
                    help="with --rows: first run --extra-seeds for the complete cells whose seed scatter of a mean "
                         "Wk RMS exceeds PCT %%")
    ap.add_argument("--extra-seeds", type=int, nargs="+", default=[9, 10, 11, 12])
    ap.add_argument("--markdown", type=Path, default=None,
                    help="print the README tables of a per-cell results JSON (e.g. benchmarks/results/ride_grid.json)")
    a = ap.parse_args(argv)
    if a.markdown is not None:
        import json

        print(markdown(json.loads(a.markdown.read_text(encoding="utf-8"))))
        return 0
    g = dict(REDUCED if a.reduced else FULL)
    for k in ("speeds", "treads", "classes", "presets", "contacts", "hinges", "seeds", "duration"):
        if getattr(a, k) is not None:
            g[k] = getattr(a, k)
    try:
        cases = grid_cases(g, a.wheel, keep_trace=a.rows is None)
        cpu = estimate_cpu_s(cases)
        wall_min = cpu / max(1, min(a.workers, os.cpu_count() or 1)) / 60
        print(f"grid: {len(cases)} cases of {g['duration']:g} s ({len(cases) // len(g['hinges']) // len(g['seeds'])} "
              f"cells x {len(g['hinges'])} hinge counts x {len(g['seeds'])} seeds); estimated {cpu / 60:.1f} CPU min, "
              f"{wall_min:.1f} min wall on {a.workers} workers (unloaded)")
        if a.estimate:
            return 0
        if a.max_minutes is not None and wall_min > a.max_minutes:
            raise MewInputError(f"the grid needs about {wall_min:.1f} min, more than the {a.max_minutes:g} min asked: "
                                "narrow an axis or shorten --duration", where="--max-minutes")
        if a.rows is not None:
            return _streamed(a, g, cases)
        fmu = Path(os.environ.get("MEW_WHEEL_FMU") or "dist/MEWWheel.fmu")
        if a.wheel == "native":
            fmu = None
        elif not fmu.is_file():
            raise MewInputError("no wheel FMU (build it with `mew fmu build`)", where=str(fmu))
        if a.out is not None:
            from mew.io.safe import check_output_dir

            check_output_dir(a.out, "mew ride", inputs=[fmu] if fmu else [])
        t0, c0 = time.perf_counter(), time.process_time()
        results = run_sweep(cases, fmu, workers=a.workers, progress=False)
        wall = time.perf_counter() - t0
        cpu_cases = sum(r.row["wall_s"] for r in results)
        doc, text = summarize([r.row for r in results])
        print(table(doc))
        print()
        print("\n".join(doc["conclusion"]["text"]))
        print(f"\nran {len(cases)} cases in {wall:.0f} s wall ({wall / 60:.1f} min) on {a.workers} workers; sum of case "
              f"wall times {cpu_cases:.0f} s; master CPU {time.process_time() - c0:.0f} s")
        print(f"largest seed scatter of a mean Wk RMS: {100 * max_scatter(doc):.2f} % (target < 2 %)")
        if a.out is not None:
            write_outputs(results, a.out, {"grid": g, "wall_s": wall, **STUDY_ROAD}, inputs=[fmu] if fmu else [])
            print(f"results in {a.out}/")
    except MewInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def markdown(results: dict) -> str:
    """README tables from a per-cell results JSON (:func:`write_cell_results`): per (preset, contact, tread)
    row and (class, speed) column, fewest vs most hinges Wk RMS difference in % of the most-hinges mean
    with its 95 % paired interval (bold: clear of 0) and the ranking; then per row the pairwise verdicts
    over all pairs and cells, contact-loss share, DLC, travel and rattle space (ranges over the cells)."""
    cells = results["cells"]
    cols = sorted({(c["road_class"], float(c["speed_kmh"])) for c in cells})
    rows = sorted({(c["preset"], c["contact"], float(c["tread_stiffness"])) for c in cells},
                  key=lambda r: (r[0], ("pinned", "bilateral", "unilateral").index(r[1]), -r[2]))
    at = {(c["preset"], c["contact"], float(c["tread_stiffness"]), c["road_class"], float(c["speed_kmh"])): c for c in cells}

    def name(r):
        return f"{r[0].replace('_', ' ')}, {r[1]}" + (f" {r[2]:.0e}" if r[2] else "")

    out = ["| preset, contact, tread N/m | " + " | ".join(f"{k} {v:g} km/h" for k, v in cols) + " |",
           "|---|" + "---|" * len(cols)]
    for r in rows:
        line = []
        for k, v in cols:
            c = at.get((*r, k, v))
            if c is None:
                line.append("-")
                continue
            hs = sorted(int(h) for h in c["per_hinges"])
            e = next(x for x in c["pairwise"] if x["fewer"] == hs[0] and x["more"] == hs[-1])
            txt = f"{e['diff_pct']:+.1f} [{e['ci_pct'][0]:+.1f}, {e['ci_pct'][1]:+.1f}]"
            line.append((f"**{txt}**" if e["verdict"] != "not distinguished" else txt) + f"<br>{c['ranking']}")
        out.append(f"| {name(r)} | " + " | ".join(line) + " |")
    out += ["", "| preset, contact, tread N/m | pairs: fewer better / more better / n.d. | off the ground, fewest / most "
            "hinges | DLC fewest / most | travel RMS mm | travel max mm | rattle space used | largest seed scatter |",
            "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cs = [c for (p_, ct, t, _, _), c in at.items() if (p_, ct, t) == r]
        pw = [e for c in cs for e in c["pairwise"]]
        n = {v: sum(e["verdict"] == v for e in pw) for v in ("lower", "higher", "not distinguished")}

        def rng(key, h=None, scale=1.0, fmt=".2f", cs=cs):
            vals = [scale * c["per_hinges"][str(h if h is not None else hh)][key] for c in cs
                    for hh in ([h] if h is not None else [int(x) for x in c["per_hinges"]])]
            return f"{min(vals):{fmt}}-{max(vals):{fmt}}"

        hs = sorted(int(h) for h in cs[0]["per_hinges"])
        scat = max(ph["scatter_of_mean"] or 0.0 for c in cs for ph in c["per_hinges"].values())
        out.append(f"| {name(r)} | {n['lower']} / {n['higher']} / {n['not distinguished']} | "
                   f"{rng('contact_loss_share', hs[0], 100, '.0f')} / {rng('contact_loss_share', hs[-1], 100, '.0f')} % | "
                   f"{rng('dlc', hs[0])} / {rng('dlc', hs[-1])} | {rng('travel_rms', None, 1e3, '.1f')} | "
                   f"{rng('travel_max_max', None, 1e3, '.1f')} | {rng('rattle_used_max', None, 100, '.0f')} % | "
                   f"{100 * scat:.2f} % |")
    return "\n".join(out)


def _streamed(a: argparse.Namespace, g: dict, cases: list[RideCase]) -> int:
    """``--rows``: run (or with ``--summarize-only`` just read) the grid through the rows file, then print
    and write the summary of its complete cells."""
    t0 = time.perf_counter()
    all_cells = len(cases) // (len(g["hinges"]) * len(g["seeds"]))
    if a.top_up is not None:
        first, _ = summarize(complete_cells(read_rows(a.rows), g))
        extra = top_up_cases(cases, first, a.top_up / 100, a.extra_seeds)
        print(f"top-up: {len(extra) // (len(g['hinges']) * len(a.extra_seeds))} cells above {a.top_up:g} % get seeds "
              f"{' '.join(map(str, a.extra_seeds))}")
        run_streaming(extra, a.rows, a.workers)
        cases = cases + extra
    if a.summarize_only or a.top_up is not None:
        import dataclasses

        # the grid's cases and, for any cell, the extra seeds any top-up has run (every seed in the file)
        have = read_rows(a.rows)
        seeds = {int(r["seed"]) for r in have} | set(a.extra_seeds)
        keys = {case_key(c) for c in cases} | {case_key(dataclasses.replace(c, seed=s)) for c in cases
                                                if c.seed == g["seeds"][0] for s in seeds}
        rows = [r for r in have if row_key(r) in keys]
    else:
        rows = run_streaming(cases, a.rows, a.workers)
    wall = time.perf_counter() - t0
    full = complete_cells(rows, g)
    if not full:
        raise MewInputError("no complete cell (every hinge count on every seed) in the rows file", where=str(a.rows))
    doc, _ = summarize(full)
    print(table(doc))
    print()
    print("\n".join(doc["conclusion"]["text"]))
    n_cells = len(doc["groups"])
    cpu_cases = sum(float(r["wall_s"]) for r in full)
    print(f"\n{len(full)} cases in {n_cells} complete cells of {all_cells} in the grid; sum of case wall times "
          f"{cpu_cases:.0f} s ({cpu_cases / max(1, len(full)):.2f} s per {g['duration']:g} s case)"
          + ("" if a.summarize_only else f"; this run {wall / 60:.1f} min wall on {a.workers} workers"))
    print(f"largest seed scatter of a mean Wk RMS: {100 * max_scatter(doc):.2f} % (target < 2 %)")
    if a.results is not None:
        write_cell_results(doc, g, a.results, {"wheel": a.wheel, "n_cases": len(full), "n_cells": n_cells,
                                               "grid_cells": all_cells, "sum_case_wall_s": cpu_cases, **STUDY_ROAD})
        print(f"per-cell results in {a.results} and {a.results.with_suffix('.csv')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
