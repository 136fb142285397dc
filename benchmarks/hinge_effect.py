"""How much of the hinge effect on ride is stiffness/damping scaling and how much is hinges passing.

For each wheel variant (hinge count N; the published parameters, or k_v = c_v = 0 with the Table 4
c_r) and speed, three wheel FMUs ride the same quarter car on the same class-B roads (paired seeds):

* ``smeared``  hinge_model 0: the axisymmetric wheel, k_r, k_v, c_r, c_v scaled with N (the study's
  wheel so far);
* ``matched``  hinge_model 0 with k_r rescaled so that its static vertical stiffness equals the
  discrete wheel's pitch-mean stiffness (mean over one pitch of mew.rolling.static_stiffness at rest,
  pinned contact; secant on the k_r factor, to 1e-4); where lowering k_r alone makes the smeared wheel
  unstable (12 published hinges: k_v < 0), k_r and k_v are scaled together;
* ``discrete`` hinge_model 1: the hinges pass the contact (mew.rolling LPV, fmu_src/rolling_model.py).

hinge passing = discrete - matched (same mean stiffness: what only the passing adds); stiffness
mismatch = matched - smeared (the smeared law's stiffness against the discrete wheel's mean); the
scaling effect of N = smeared(N) - smeared(N_ref), N_ref the largest N of the family. Metrics: Wk RMS
body acceleration [m/s^2], dynamic load coefficient, contact-loss share (time the bilateral contact
force is negative / time), mean over the paired seeds, differences taken per seed.

Contact: ``--contacts bilateral unilateral`` (tread 1e7 N/m, 2 kN s/m; the discrete wheel's unilateral
contact is the switched LPV pair of fmu_src/rolling_pair.py, events inside the step). 6 and 9
published hinges are refused by mew.rolling (not positive definite / > 5 % R deflection) and are
listed as refused. Seed scatter: per wheel, the standard error of the seed mean of Wk RMS in % of the
mean (``se``); the paired differences have their own standard error (``+-``).

Load: the stiffness is matched at the corner load of the vehicle preset the runs use (``--preset``,
``passenger_car`` or ``special_vehicle``: ``(m_body + m_hub + m_ring) g`` of that preset, as ``mew ride``),
not at a fixed 3000 N. ``--json PATH`` writes every run and every cell (benchmarks/results/hinge_effect.json).

Full size: ``--speeds 20 40 60 80 --seeds 1 2 3 4 --duration 10`` (hours on 2 shared cores); the default
is reduced (printed in the header).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mew.errors import MewInputError, MewPhysicsError, MewWarning  # noqa: E402
from mew.params import paper_wheel  # noqa: E402
from mew.rolling import rolling_wheel, static_stiffness  # noqa: E402
from mew.wheel import loaded_wheel  # noqa: E402
from vehicle.master import cosimulate  # noqa: E402
from vehicle.presets import load_preset  # noqa: E402
from vehicle.slaves import FmuWheel  # noqa: E402
from vehicle.study import RideCase, case_metrics, case_road  # noqa: E402

WHEELS = ("smeared", "matched", "discrete")


def variant_params(n: int, kv0: bool):
    p = paper_wheel(n)
    return replace(p, k_v=0.0, c_r=p.damping()[0], c_v=0.0) if kv0 else p


def smeared_stiffness(p, load: float) -> float:
    """Static vertical stiffness [N/m] of the smeared wheel (pinned contact): F_hub / hub_z at DC."""
    lw = loaded_wheel(p, load, 0.0, n_modes=20)
    ss = lw.ss
    ins, outs = list(ss.input_labels), list(ss.output_labels)
    A, B, C, D = (np.asarray(X, dtype=float) for X in (ss.A, ss.B, ss.C, ss.D))
    i, j = ins.index("F_hub"), outs.index("hub_z")
    return float(1.0 / (C[j] @ np.linalg.solve(A, -B[:, i]) + D[j, i]))


def scaled(p, f: float, both: bool):
    """p with k_r (and k_v if ``both``) times f."""
    return replace(p, k_r=p.k_r * f, k_v=p.k_v * f if both else p.k_v)


def matched_kr_factor(p, load: float, both: bool = False) -> tuple[float, float, float]:
    """(factor on k_r (and k_v if ``both``), discrete pitch-mean stiffness, smeared stiffness) [-, N/m, N/m]."""
    w = rolling_wheel(p, load, 0.0)
    k_disc = float(np.mean([static_stiffness(w, w.pitch * k / 16) for k in range(16)]))
    k_sm = smeared_stiffness(p, load)
    f0, k0, f1 = 1.0, k_sm, k_disc / k_sm
    for _ in range(8):
        k1 = smeared_stiffness(scaled(p, f1, both), load)
        if abs(k1 / k_disc - 1) < 1e-4:
            break
        f0, k0, f1 = f1, k1, f1 + (k_disc - k1) * (f1 - f0) / (k1 - k0)
    return f1, k_disc, k_sm


def corner_load(preset, n: int) -> float:
    """Static wheel load [N] of the preset's corner on the wheel with n hinges (as ``mew ride``)."""
    p = paper_wheel(n)
    return float(preset.car.static_load(p.hub_mass, p.ring_mass))


def run(fmu: Path, n: int, kv0: bool, wheel: str, kr_factor: float, speed: float, seed: int,
        duration: float, both: bool = False, contact: str = "bilateral", preset=None) -> dict:
    kw = {} if preset is None else {"car": preset.car, "tread_stiffness": preset.tread_stiffness,
                                   "tread_damping": preset.tread_damping, "preset": preset.name}
    case = RideCase(hinges=n, speed_kmh=speed, road_class="B", seed=seed, duration_s=duration,
                    contact=contact, hinge_model="discrete" if wheel == "discrete" else "smeared", **kw)
    p = variant_params(n, kv0)
    extra: dict[str, float | bool] = {}
    if kv0:
        extra.update({"k_v": 0.0, "table4_damping": False, "c_r": float(p.c_r), "c_v": 0.0})
    if wheel == "matched":
        extra["k_r"] = float(p.k_r * kr_factor * 12 / n)  # the FMU's k_r, k_v are per 12 hinges
        if both:
            extra["k_v"] = float(p.k_v * kr_factor * 12 / n)
    load = case.car.static_load(p.hub_mass, p.ring_mass)
    w = FmuWheel(fmu, n, load, speed, hub_mass=p.hub_mass, n_modes=case.n_modes, unilateral=case.unilateral,
                 tread_stiffness=case.tread_stiffness, tread_damping=case.tread_damping,
                 discard_on_contact_loss=False, instance_name=f"{wheel}{n}", hinge_model=int(wheel == "discrete"),
                 extra_params=extra)
    try:
        r = cosimulate(case.car, w, case_road(case), speed, duration, case.dt)
    finally:
        w.close()
    row = case_metrics(case, r)
    return {"awk": row["awk_rms"], "dlc": row["dlc"], "loss": row["contact_loss_share"]}


def _rel(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Mean and standard error [%] of the paired relative differences (a - b) / b over the seeds."""
    with np.errstate(divide="ignore", invalid="ignore"):
        d = (a - b) / b * 100
    se = float(np.std(d, ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan")
    return float(np.mean(d)), se


def _cells(per: dict) -> list[str]:
    cells = []
    for m in ("awk", "dlc", "loss"):
        sm, ma, di = (np.array([r[m] for r in per[wn]]) for wn in WHEELS)
        pas, pse = _rel(di, ma)
        stf, sse = _rel(ma, sm)
        txt = (f"{m} {sm.mean():.4g} | {ma.mean():.4g} | {di.mean():.4g} | {pas:+.1f}+-{pse:.1f}% | "
               f"{stf:+.1f}+-{sse:.1f}%")
        if m == "awk" and sm.size > 1:
            scat = [np.std(x, ddof=1) / np.sqrt(x.size) / x.mean() * 100 for x in (sm, ma, di)]
            txt += " (se " + "/".join(f"{c:.1f}" for c in scat) + "%)"
        cells.append(txt)
    return cells


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=float, nargs="+", default=[40.0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--published", type=int, nargs="*", default=[12, 18])
    ap.add_argument("--kv0", type=int, nargs="*", default=[6, 9, 12, 18])
    ap.add_argument("--contacts", nargs="+", default=["bilateral", "unilateral"],
                    choices=("bilateral", "unilateral"))
    ap.add_argument("--preset", default="passenger_car",
                    help="vehicle preset: car, tread, corner load (default the study's car, 4693 N)")
    ap.add_argument("--json", type=Path, default=None, help="write runs and cells to this JSON file")
    ap.add_argument("--summarize", type=Path, nargs="+", default=None,
                    help="print the README tables from these result files (no runs)")
    a = ap.parse_args(argv)
    if a.summarize:
        for path in a.summarize:
            print(summary_tables(json.loads(path.read_text(encoding="utf-8"))))
        return 0
    preset = load_preset(a.preset)
    from vehicle.cli import find_fmu

    fmu = find_fmu()
    warnings.simplefilter("ignore", MewWarning)
    print(f"# hinge effect, preset {preset.name}, class B, {'/'.join(a.contacts)} tread {preset.tread_stiffness:g} N/m "
          f"{preset.tread_damping:g} N s/m, 1 ms, {a.duration:g} s per run, seeds {a.seeds} (reduced unless "
          "--speeds 20 40 60 80 --seeds 1 2 3 4 --duration 10)")
    print("# columns per metric: smeared | matched | discrete | passing = (discrete - matched) / matched +- its "
          "standard error | stiffness = (matched - smeared) / smeared +- se; awk also: se of the seed mean of each "
          "wheel in % (scatter)")
    t0 = time.perf_counter()
    results: dict[tuple, dict] = {}
    meta: dict[tuple, dict] = {}
    for kv0, ns in ((False, a.published), (True, a.kv0)):
        fam = "k_v=c_v=0" if kv0 else "published"
        for n in ns:
            p = variant_params(n, kv0)
            load = corner_load(preset, n)
            try:
                rolling_wheel(p, load, 0.0, n_modes=4, harmonics=20, basis_tol=1e-2)
            except (MewInputError, MewPhysicsError) as exc:
                print(f"{fam:10s} N={n:2d}: discrete refused ({str(exc)[:110]})")
                continue
            try:
                fac, k_d, k_s = matched_kr_factor(p, load)
                print(f"{fam:10s} N={n:2d}: at {load:.0f} N discrete pitch-mean stiffness {k_d:.4g} N/m, smeared "
                      f"{k_s:.4g} N/m, k_r factor of the matched wheel {fac:.4f}")
                both = False
            except (MewInputError, MewPhysicsError) as exc:  # lowering k_r alone can destabilise (k_v < 0)
                both = True
                print(f"{fam:10s} N={n:2d}: no stiffness-matched smeared wheel by k_r alone ({str(exc)[:70]}); "
                      "scaling k_r and k_v together")
                try:
                    fac, k_d, k_s = matched_kr_factor(p, load, both=True)
                    print(f"{fam:10s} N={n:2d}: discrete pitch-mean stiffness {k_d:.4g} N/m, smeared {k_s:.4g} "
                          f"N/m, k_r and k_v factor of the matched wheel {fac:.4f}")
                except (MewInputError, MewPhysicsError) as exc2:
                    fac = None
                    print(f"{fam:10s} N={n:2d}: no stiffness-matched smeared wheel ({str(exc2)[:90]})")
            for contact in a.contacts:
                for v in a.speeds:
                    per = {wname: [] for wname in WHEELS}
                    try:
                        for s in a.seeds:
                            for wname in WHEELS:
                                if wname == "matched" and fac is None:
                                    per[wname].append({"awk": np.nan, "dlc": np.nan, "loss": np.nan})
                                    continue
                                per[wname].append(run(fmu, n, kv0, wname, fac, v, s, a.duration, both, contact, preset))
                    except (MewInputError, MewPhysicsError) as exc:
                        print(f"  {contact:10s} {v:4g} km/h: failed ({str(exc)[:140]})")
                        continue
                    results[(fam, n, v, contact)] = per
                    meta[(fam, n)] = {"load_n": load, "k_discrete": k_d if fac is not None else None,
                                      "k_smeared": k_s if fac is not None else None, "factor": fac, "both": both}
                    print(f"  {contact:10s} {v:4g} km/h  " + "   ".join(_cells(per)), flush=True)
                    if a.json is not None:  # after every cell: a run cut short keeps what it has
                        write_json(a, preset, results, meta, time.perf_counter() - t0)
    print("# the hinge-count effect within a family, against its largest N (paired, Wk RMS):")
    for fam, contact in ((f, c) for f in ("published", "k_v=c_v=0") for c in a.contacts):
        keys = [k for k in results if k[0] == fam and k[3] == contact]
        for v in a.speeds:
            ks = sorted(k for k in keys if k[2] == v)
            if len(ks) < 2:
                continue
            ref = results[ks[-1]]
            for k in ks[:-1]:
                cur = results[k]
                sc = np.mean([(c["awk"] - r["awk"]) / r["awk"] for c, r in zip(cur["smeared"], ref["smeared"])]) * 100
                pa_c = np.mean([(c["awk"] - m["awk"]) for c, m in zip(cur["discrete"], cur["matched"])])
                pa_r = np.mean([(c["awk"] - m["awk"]) for c, m in zip(ref["discrete"], ref["matched"])])
                dd = np.mean([(c["awk"] - r["awk"]) / r["awk"] for c, r in zip(cur["discrete"], ref["discrete"])]) * 100
                print(f"{fam:10s} {contact:10s} {v:4g} km/h N={k[1]} vs N={ks[-1][1]}: smeared (scaling) {sc:+.1f}%, discrete "
                      f"{dd:+.1f}%, hinge-passing part of Wk RMS {pa_c:+.4f} vs {pa_r:+.4f} m/s^2")
    wall = time.perf_counter() - t0
    print(f"# wall {wall:.0f} s")
    if a.json is not None:
        write_json(a, preset, results, meta, wall)
    return 0


def _cell_summary(per: dict) -> dict:
    out = {}
    for m in ("awk", "dlc", "loss"):
        sm, ma, di = (np.array([r[m] for r in per[wn]], dtype=float) for wn in WHEELS)
        pas, pse = _rel(di, ma)
        stf, sse = _rel(ma, sm)
        tot, tse = _rel(di, sm)
        out[m] = {"mean": {wn: float(x.mean()) for wn, x in zip(WHEELS, (sm, ma, di))},
                  "passing_pct": pas, "passing_se_pct": pse, "stiffness_pct": stf, "stiffness_se_pct": sse,
                  "discrete_vs_smeared_pct": tot, "discrete_vs_smeared_se_pct": tse,
                  "seed_se_pct": {wn: (float(np.std(x, ddof=1) / np.sqrt(x.size) / x.mean() * 100) if x.size > 1
                                       else None) for wn, x in zip(WHEELS, (sm, ma, di))}}
    return out


def summary_tables(doc: dict) -> str:
    """Markdown: per wheel and contact, at each speed, Wk RMS change stiffness (matched vs smeared) / passing
    (discrete vs matched) +- se [%], off-ground share smeared / discrete, seed scatter (largest se of a mean);
    then the hinge-count effect within each family (fewest vs most hinges), smeared against discrete."""
    cells = {(c["family"], c["hinges"], c["contact"], c["speed_kmh"]): c for c in doc["cells"]}
    speeds = sorted({k[3] for k in cells})
    lines = [f"preset {doc['preset']}, {len(doc['seeds'])} seeds x {doc['duration_s']:g} s"
             + (" (reduced)" if doc.get("reduced") else ""),
             "| wheel | contact | " + " | ".join(f"{v:g} km/h: stiffness / passing % (off ground)" for v in speeds)
             + " | seed se % |", "|---|---|" + "---|" * len(speeds) + "---|"]
    for fam, n, contact in sorted({k[:3] for k in cells}, key=lambda k: (k[0] != "published", k[1], k[2])):
        row, se = [], 0.0
        for v in speeds:
            c = cells.get((fam, n, contact, v))
            if c is None:
                row.append("-")
                continue
            a, loss = c["summary"]["awk"], c["summary"]["loss"]["mean"]
            row.append(f"{a['stiffness_pct']:+.1f} ± {a['stiffness_se_pct']:.1f} / {a['passing_pct']:+.1f} ± "
                       f"{a['passing_se_pct']:.1f} ({100 * loss['smeared']:.0f} / {100 * loss['discrete']:.0f} %)")
            se = max([se] + [x for x in a["seed_se_pct"].values() if x is not None and math.isfinite(x)])
        name = f"{n} {'published' if fam == 'published' else 'k_v = c_v = 0'}"
        lines.append(f"| {name} | {contact} | " + " | ".join(row) + f" | {se:.1f} |")
    lines += ["", "hinge-count effect (Wk RMS, fewest vs most hinges of a family, paired over seeds): smeared "
              "(scaling only) / discrete (scaling + passing)"]
    for fam in ("published", "k_v=c_v=0"):
        for contact in ("bilateral", "unilateral"):
            ns = sorted({k[1] for k in cells if k[0] == fam and k[2] == contact})
            if len(ns) < 2:
                continue
            for v in speeds:
                ref = cells.get((fam, ns[-1], contact, v))
                if ref is None:
                    continue
                parts = []
                for n in ns[:-1]:
                    cur = cells.get((fam, n, contact, v))
                    if cur is None:
                        continue
                    rel = {}
                    for wn in ("smeared", "discrete"):
                        d = [(c["awk"] - r["awk"]) / r["awk"] * 100 for c, r in zip(cur["runs"][wn], ref["runs"][wn])]
                        rel[wn] = (float(np.mean(d)), float(np.std(d, ddof=1) / np.sqrt(len(d))) if len(d) > 1
                                   else float("nan"))
                    parts.append(f"{n} vs {ns[-1]}: {rel['smeared'][0]:+.1f} ± {rel['smeared'][1]:.1f} / "
                                 f"{rel['discrete'][0]:+.1f} ± {rel['discrete'][1]:.1f} %")
                lines.append(f"  {fam} {contact} {v:g} km/h: " + "; ".join(parts))
    return "\n".join(lines)


def write_json(a, preset, results: dict, meta: dict, wall: float) -> None:
    """Every run and the per-cell summary (paired over seeds) to ``a.json``."""
    cells = []
    for (fam, n, v, contact), per in results.items():
        cells.append({"family": fam, "hinges": n, "speed_kmh": v, "contact": contact, **meta[(fam, n)],
                      "runs": per, "summary": _cell_summary(per)})
    doc = {"what": "benchmarks/hinge_effect.py: smeared vs stiffness-matched smeared vs discrete hinges, class B",
           "preset": preset.name, "tread_stiffness": preset.tread_stiffness, "tread_damping": preset.tread_damping,
           "seeds": a.seeds, "duration_s": a.duration, "dt_s": 1e-3, "speeds_kmh": a.speeds,
           "reduced": not (a.duration >= 10 and len(a.seeds) >= 4), "wall_s": wall, "cells": cells}
    a.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.json.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1, default=float), encoding="utf-8")
    tmp.replace(a.json)


if __name__ == "__main__":
    raise SystemExit(main())
