"""The diagnosis's rules per data type, measured on both generators: modal tables and FRF files.

Two data types the identification benchmark (``benchmarks/diagnose.py``: impact time histories)
never measured at size:

**Modal tables** (``--part tables``): tables of modes (f and/or zeta per harmonic n, the lowest mode
of each n below 400 Hz) drawn from a truth with the tables' stated scatter (Gaussian, 1 % on f,
10 % on zeta: ``mew.diagnose.data.TABLE_SIGMA_*``), in the layouts users have (:data:`LAYOUTS`:
the paper's free layout with its four hinge counts, damping ratios only; the same with frequencies
and damping, or frequencies only; one hinge count (12) with frequencies and damping, or frequencies
only). Truths:

* ``synth``: the harmonic model (the library's own) with k_r, k_v, EI, c_r, c_v off by U(-3 %, 3 %),
  as ``benchmarks/diagnose_calib.py``;
* ``fe``: the finite-element ring (:mod:`mew.fe`, 36 curved-beam elements) with the same kind of
  parameter error, its modes labelled by their dominant harmonic (``mew.fe.dynamics.fe_modes``);
* effects the library lacks: ``hinge_loss`` (structural damping in the hinges, sized to change a
  damping ratio by 20 %: the ``milder`` level) diagnosed with every structural-damping term removed
  from the library (``hysteretic_damping``, ``ring_loss``, ``hinge_loss``), on both generators and
  the layouts with damping; the FE's local defects (``foundation_defect``, ``crack``,
  ``lumped_mass``, sized to shift a mode by 0.5 half-power bandwidths) on the layouts with
  frequencies (no term names a stretch of the ring; the field search needs FRFs).

Every table goes through the full engine (bootstrap acceptance and adequacy, calibration.TableNull).
Per table: the verdict, ``unexplained`` and the adequacy ratio = held-out chi2 / the null's 99 %
bootstrap quantile (the flag at an allowance s is ratio > s).

**FRF files** (``--part frf``): the FRF files a lab's analyser exports, UFF 58 H1 averaged over the
hits with the coherence beside it (function types 4 and 6; no hit scatter, no exponential window),
made from the hammer time histories of either generator (``mew.diagnose.synth.make_recording``,
``mew.diagnose.fe_synth.make_fe_recording``: 1 % noise, 3 hits, force window only) by
``mew.io.estimate_frf`` and ``mew.io.write_recording``. Nulls go through the recalibrated baseline
alone (``--mode fast``, as ``benchmarks/adequacy.py``: the engine's final model when it accepts
nothing; nulls need no candidate accepted); effects the library lacks (FE defects, synth
leave-one-term-out: hysteretic damping with the loss terms removed, discrete hinges removed) through
the full engine with the field search off.

Calibration across generators: the allowance s_g = the smallest s >= 1 leaving <= 5 % of generator g's
nulls flagged, applied to the other generator's nulls and effects. Rates with two-sided 95 % Wilson
intervals (and the one-sided 95 % Clopper-Pearson upper bound for nulls).

Usage: ``python benchmarks/dtypes.py --part tables --seeds 32 --effect-seeds 10 --workers 2`` and
``--part frf --seeds 60 --effect-seeds 4``; ``--summarise FILE...`` tabulates saved results; ``--rescore FILE...`` re-runs only the saved tables
where a term was accepted or the adequacy flag set (after a change that can only refuse more or flag less:
the table nonlinear check, results/dtypes_tables_rescored.json; the adequacy null widened by nonlinear
refits) and keeps the rest; ``--add-splits`` records the
doublet tables' split noncentrality (``pair_splits``) on saved results that lack it. Writes
benchmarks/results/dtypes_<part>.json (partial results as they come: .partial.json).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import shutil
import sys
import tempfile
import time
import warnings
import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy.optimize import brentq  # noqa: E402
from scipy.stats import beta, norm  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "mew" / "data" / "paper" / "recording.json"
STRUCTURAL = ("hysteretic_damping", "ring_loss", "hinge_loss")

#: layout -> (hinge counts, rows carry f, rows carry zeta)
LAYOUTS: dict[str, tuple[tuple[int, ...], bool, bool]] = {
    "free4_zeta": ((6, 9, 12, 18), False, True),   # the paper's Table 4 layout
    "free4_f_zeta": ((6, 9, 12, 18), True, True),
    "free4_f": ((6, 9, 12, 18), True, False),
    "one12_f_zeta": ((12,), True, True),
    "one12_f": ((12,), True, False),
    # both modes of every pair listed (a lab lists a split doublet as two rows of the same n)
    "one12_pairs_f_zeta": ((12,), True, True),
}
#: layouts whose tables list two rows (the two lowest modes) per harmonic n
PAIRS = ("one12_pairs_f_zeta",)
#: table effects the library lacks: effect -> (generators, layouts' requirement, library terms removed)
TABLE_EFFECTS: dict[str, tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]] = {
    "hinge_loss": (("synth", "fe"), ("free4_zeta", "free4_f_zeta"), STRUCTURAL),
    "foundation_defect": (("fe",), ("free4_f_zeta", "one12_pairs_f_zeta"), ()),
    "crack": (("fe",), ("free4_f_zeta", "one12_pairs_f_zeta"), ()),
    "lumped_mass": (("fe",), ("free4_f_zeta", "one12_pairs_f_zeta"), ()),
}
#: effect sizes of the tables' effects: name -> (shift in half-power bandwidths, relative damping change);
#: milder = mew.diagnose.synth.LEVELS["milder"]
SIZES: dict[str, tuple[float, float]] = {"milder": (0.5, 0.2), "large": (2.0, 1.0)}
FRF_EFFECTS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("fe", "foundation_defect", ()), ("fe", "crack", ()), ("fe", "lumped_mass", ()),
    ("synth", "hysteretic_damping", STRUCTURAL), ("synth", "discrete_hinges", ("discrete_hinges",)))


# ------------------------------------------------------------------------------------------------
# modal tables
# ------------------------------------------------------------------------------------------------


def table_template(layout: str) -> dict:
    """A recording.json dict of the layout: free runs, rows n = 1..6 with the layout's columns."""
    hinges, has_f, has_z = LAYOUTS[layout]
    doc = json.loads(PAPER.read_text())
    doc["runs"] = [{"id": f"free_{h}_hinges", "condition": {"hinges": h, "support": "free", "load_n": 0.0,
                                                             "speed_kmh": 0.0},
                    "modes": [{"n": n, "f_hz": 1.0 if has_f else None, **({"zeta": 0.01} if has_z else {})}
                              for n in range(1, 7) for _ in range(2 if layout in PAIRS else 1)]} for h in hinges]
    doc["description"] = f"simulated modal tables, layout {layout}"
    return doc


def _truth_params(seed: int, generator: str = "synth"):
    from mew.diagnose.engine import _spec_from
    from mew.diagnose.synth import baseline_params, perturbed_params

    rng = np.random.default_rng([seed, 4242, 0 if generator == "synth" else 1])  # independent draws per generator
    base = _spec_from(None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p, _ = perturbed_params(baseline_params(base.params.hinges), rng)
    return base, p, rng


def _synth_modes(spec, hinges: int) -> dict[int, list[tuple[float, float]]]:
    """n -> [(f [Hz], zeta)] of the harmonic model's modes below 400 Hz, lowest first."""
    from mew.diagnose.evaluate import model_modes

    cond = {"hinges": hinges, "support": "free", "load_n": 0.0, "speed_kmh": 0.0}
    out: dict[int, list[tuple[float, float]]] = {}
    for m in sorted(model_modes(spec, cond, f_max=400.0), key=lambda m: m.f_hz):
        if m.kind != "hub":
            out.setdefault(m.n, []).append((float(m.f_hz), float(m.zeta)))
    return out


def _fe_modes(params, hinges: int, effect: str | None, value: float, angle: float
              ) -> dict[int, list[tuple[float, float]]]:
    """n -> [(f [Hz], zeta)] of the FE ring's modes below 400 Hz (n: the dominant harmonic), lowest first."""
    from mew.diagnose.fe_synth import fe_model
    from mew.fe import assemble_fe
    from mew.fe.dynamics import fe_modes

    p = params.with_hinges(hinges) if hinges != params.hinges else params
    fe = assemble_fe(fe_model(p, effect, value, n_elements=36, angle=angle, offset=0.0))
    out: dict[int, list[tuple[float, float]]] = {}
    for m in fe_modes(fe, f_max=400.0):
        out.setdefault(m.n, []).append((float(m.f_hz), float(m.zeta)))
    return out


def _synth_loss_value(spec, target: float) -> float:
    """eta_hinge of the harmonic model that changes the largest damping ratio (12 hinges, n = 1..6)
    by ``target`` (relative)."""
    ref = _synth_modes(spec, 12)

    def size(log_eta: float) -> float:
        s = replace(spec.with_physics(add=("hinge_loss",)), params=replace(spec.params, eta_hinge=math.exp(log_eta)))
        m = _synth_modes(s, 12)
        return max(abs(m[n][0][1] - ref[n][0][1]) / ref[n][0][1] for n in range(1, 7) if n in m and n in ref) - target

    return math.exp(brentq(size, math.log(1e-5), math.log(0.5), xtol=1e-6))


def table_modes(task: dict[str, Any]) -> tuple[dict[int, dict[int, list[tuple[float, float]]]], float, float | None,
                                                  np.random.Generator]:
    """The truth's modes of one table task: hinge count -> n -> [(f [Hz], zeta)], lowest first; the
    effect's size parameter (0 for nulls), the FE effect's calibrated target (bandwidths or damping
    change; None otherwise) and the task's random stream after the truth's draws (the scatter is drawn from
    :func:`scatter_rng`, independent per layout)."""
    from mew.errors import MewInputError

    eff, gen = task["effect"], task["generator"]
    base, p, rng = _truth_params(task["seed"], gen)
    angle = float(rng.uniform(0.0, 360.0))
    size_bw, size_damp = SIZES[task.get("size", "milder")]
    value, target = 0.0, None
    if gen == "synth":
        spec = replace(base, params=p)
        if eff == "hinge_loss":
            value = _synth_loss_value(spec, size_damp)
            spec = replace(spec.with_physics(add=("hinge_loss",)), params=replace(p, eta_hinge=value))
        modes = {h: _synth_modes(spec, h) for h in LAYOUTS[task["layout"]][0]}
    else:
        from mew.diagnose.fe_synth import calibrate_fe

        if eff is not None:
            target = size_damp if eff == "hinge_loss" else size_bw
            try:
                value = calibrate_fe(p, eff, target, n_elements=36, angle=angle, offset=0.0, angles=())
            except MewInputError:  # a crack cannot shift a mode by 2 bandwidths: the largest it can (1)
                target = 1.0
                value = calibrate_fe(p, eff, target, n_elements=36, angle=angle, offset=0.0, angles=())
        modes = {h: _fe_modes(p, h, eff, value, angle) for h in LAYOUTS[task["layout"]][0]}
    return modes, value, target, rng


def pair_splits(modes: dict[int, dict[int, list[tuple[float, float]]]], sigma_f_rel: float,
                ns: range = range(1, 7)) -> dict[str, float]:
    """What a table of doublets (n in ``ns``) can show of the truth's splits: the largest split in units
    of the scatter of a listed split (sigma_f_rel sqrt(2) f) and its n, and the noncentrality
    lambda = sum over hinge counts and n of (split / (sigma_f_rel f))^2: the held-out chi2 excess the
    splits give when the fit rows (the lower mode of each pair) fix the baseline and the held-out rows
    (the upper ones) carry the split (a one-row scatter each)."""
    best, n_best, lam = 0.0, 0, 0.0
    for ms in modes.values():
        for n in ns:
            v = ms.get(n, [])
            if len(v) >= 2:
                f1, f2 = v[0][0], v[1][0]
                lam += ((f2 - f1) / (sigma_f_rel * f2)) ** 2
                z = abs(f2 - f1) / (sigma_f_rel * math.sqrt(2.0) * 0.5 * (f1 + f2))
                if z > best:
                    best, n_best = z, n
    return {"max_split_sigma": best, "max_split_n": n_best, "split_noncentrality": lam}


def scatter_rng(task: dict[str, Any]) -> np.random.Generator:
    """The random stream of one table's scatter: seeded by the task's seed, generator, layout, effect
    and size, so that tables of one truth (one seed and generator: the same parameter draws in every
    layout) carry independent scatter. Before, the scatter continued the truth's stream, so the six
    layouts of one seed drew the SAME standard normals onto their rows (in order): one 3-sigma draw
    (FE seed 30013's ninth) was in three of the five flagged FE nulls of results/dtypes_tables_fresh.json,
    and the 150 nulls per generator were 25 noise vectors, not 150 (docs/DECISIONS.md, the entry on it)."""
    case = f"{task['layout']}/{task['effect']}/{task.get('size', 'milder')}"
    return np.random.default_rng([task["seed"], 4243, 0 if task["generator"] == "synth" else 1,
                                  zlib.crc32(case.encode())])


def table_doc(task: dict[str, Any]) -> tuple[dict, dict[str, Any]]:
    """The recording.json dict of one table task (the truth's modes times 1 + scatter_scale sigma e,
    e from :func:`scatter_rng`) and what the task records of its truth (effect value and target, the
    doublet splits)."""
    from mew.diagnose.data import TABLE_SIGMA_F_REL, TABLE_SIGMA_ZETA_REL

    info: dict[str, Any] = {}
    modes, value, target, _ = table_modes(task)
    rng = scatter_rng(task)
    scale = float(task.get("scatter_scale", 1.0))
    if target is not None:
        info["effect_target"] = target
    info["effect_value"] = value
    if task["layout"] in PAIRS:
        info.update(pair_splits(modes, TABLE_SIGMA_F_REL))
    doc = copy.deepcopy(table_template(task["layout"]))
    for run in doc["runs"]:
        ms = modes[run["condition"]["hinges"]]
        seen: dict[int, int] = {}
        for row in run["modes"]:
            j = seen[row["n"]] = seen.get(row["n"], -1) + 1
            f, z = ms[row["n"]][min(j, len(ms[row["n"]]) - 1)]
            if row.get("f_hz") is not None:
                row["f_hz"] = round(f * (1 + scale * TABLE_SIGMA_F_REL * rng.standard_normal()), 4)
            if row.get("zeta") is not None:
                row["zeta"] = round(z * (1 + scale * TABLE_SIGMA_ZETA_REL * rng.standard_normal()), 6)
    return doc, info


def table_task(task: dict[str, Any]) -> dict[str, Any]:
    """Simulate one table recording and diagnose it (module doc)."""
    warnings.simplefilter("ignore")
    from mew.diagnose import engine as E

    out: dict[str, Any] = {**task}
    tmp = Path(tempfile.mkdtemp(prefix="mewdt_"))
    removed = set(task["removed"])
    lib0 = E.library
    E.library = lambda spec, obs, **kw: [h for h in lib0(spec, obs, **kw)  # noqa: E731 - leave-terms-out
                                         if not set(h.name.split("+")) & removed]
    try:
        doc, info = table_doc(task)
        out.update(info)
        rec = tmp / "rec"
        rec.mkdir()
        (rec / "recording.json").write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
        t0 = time.perf_counter()
        d = E.diagnose(rec, plots=False, max_nfev=12)
        out["engine_s"] = time.perf_counter() - t0
        v = d["verdict"]
        out["verdict"], out["unexplained"] = v["physics"], bool(v["unexplained"])
        out["ratio"] = float(v["heldout_chi2_per_dof"] / v["noise_band_99"][1])
    except Exception as exc:  # noqa: BLE001 - recorded per task
        out["verdict"], out["error"] = ["error"], f"{type(exc).__name__}: {exc}"
    finally:
        E.library = lib0
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def table_tasks(n_null: int, n_eff: int, first_seed: int, sizes: tuple[str, ...] = ("milder",),
                effect_first_seed: int | None = None, generators: tuple[str, ...] = ("synth", "fe"),
                scatter_scale: float = 1.0) -> list[dict]:
    e0 = first_seed + 500 if effect_first_seed is None else effect_first_seed
    cases = []
    for layout in LAYOUTS:
        for gen in generators:
            cases.append([{"part": "tables", "generator": gen, "layout": layout, "effect": None, "removed": [],
                           "seed": first_seed + i, **({"scatter_scale": scatter_scale} if scatter_scale != 1 else {})}
                          for i in range(n_null)])
        for eff, (gens, layouts, removed) in TABLE_EFFECTS.items():
            if layout not in layouts:
                continue
            for gen in (g for g in gens if g in generators):
                for size in sizes:
                    cases.append([{"part": "tables", "generator": gen, "layout": layout, "effect": eff, "size": size,
                                   "removed": list(removed), "seed": e0 + i} for i in range(n_eff)])
    return [c[i] for i in range(max(map(len, cases), default=0)) for c in cases if i < len(c)]


# ------------------------------------------------------------------------------------------------
# FRF files
# ------------------------------------------------------------------------------------------------


def export_frf_files(src_dir: Path, out_dir: Path) -> Path:
    """Rewrite a time-history recording as an analyser would export it: per run one UFF 58 file of
    H1 FRFs averaged over the hits (force window, no exponential window) with their coherence."""
    from mew.io import ImpactWindow, Run, estimate_frf, load_run, read_recording, write_recording

    rec = read_recording(src_dir)
    runs = []
    for r in rec.runs:
        td = load_run(rec, r)
        frf = estimate_frf(td, ImpactWindow(), f_max=0.4 * td.fs)
        export = replace(frf, noise_var=None, noise_var_coherence=None, noise_var_channel=None, n_hits=1)
        runs.append((Run(id=r.id, condition=dict(r.condition), excitation=r.excitation, file=f"{r.id}_frf.uff"),
                     export))
    return write_recording(out_dir, f"{rec.description} (exported as H1 FRF files with coherence)",
                           rec.sensors, runs)


def frf_task(task: dict[str, Any]) -> dict[str, Any]:
    warnings.simplefilter("ignore")
    from benchmarks.adequacy import _fast
    from mew.diagnose import engine as E
    from mew.diagnose import fe_synth as FS
    from mew.diagnose import synth as S

    removed = set(task["removed"])
    lib0 = E.library
    E.library = lambda spec, obs, **kw: [h for h in lib0(spec, obs, **kw)  # noqa: E731 - leave-terms-out
                                         if not set(h.name.split("+")) & removed]
    field0 = E._field_step
    E._field_step = lambda *a, **k: ([], None)  # the field search off: what the library alone leaves
    tmp = Path(tempfile.mkdtemp(prefix="mewdtf_"))
    out: dict[str, Any] = {**task}
    try:
        t0 = time.perf_counter()
        mk = FS.make_fe_recording if task["generator"] == "fe" else S.make_recording
        path, _ = mk(tmp / "th", task["effect"], "milder", task["seed"], duration=1.0, hits=3, n_sensors=8)
        rec = export_frf_files(path.parent, tmp / "rec")
        out["synth_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if task["mode"] == "fast":
            out.update(_fast(rec.parent))
        else:
            d = E.diagnose(rec.parent, plots=False)
            v = d["verdict"]
            out["verdict"], out["unexplained_engine"] = v["physics"], bool(v["unexplained"])
            from mew.diagnose.calibration import FRF_RULES

            out["data_type"] = v["adequacy"].get("data_type")
            scale = FRF_RULES.get(out["data_type"], FRF_RULES["frf"]).adequacy_scale
            # the plain band's edge (the verdict's band includes the data type's allowance)
            out["ratio"] = float(v["heldout_chi2_per_dof"] / (v["noise_band_99"][1] / scale))
        out["engine_s"] = time.perf_counter() - t0
        out["unexplained"] = bool(out["ratio"] > 1.0)
    except Exception as exc:  # noqa: BLE001 - recorded per task
        out["verdict"], out["error"] = ["error"], f"{type(exc).__name__}: {exc}"
    finally:
        E.library = lib0
        E._field_step = field0
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def frf_tasks(n_null: int, n_eff: int, first_seed: int, null_mode: str = "fast") -> list[dict]:
    cases = [[{"part": "frf", "generator": g, "effect": None, "removed": [], "mode": null_mode, "seed": first_seed + i}
              for i in range(n_null)] for g in ("synth", "fe")]
    cases += [[{"part": "frf", "generator": g, "effect": e, "removed": list(rm), "mode": "engine",
                "seed": first_seed + 500 + i} for i in range(n_eff)] for g, e, rm in FRF_EFFECTS]
    return [c[i] for i in range(max(map(len, cases), default=0)) for c in cases if i < len(c)]


# ------------------------------------------------------------------------------------------------
# rates
# ------------------------------------------------------------------------------------------------


def wilson(k: int, n: int, z: float = float(norm.isf(0.025))) -> tuple[float, float]:
    """Two-sided 95 % Wilson score interval of a rate seen k times in n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, c - h), min(1.0, c + h)


def upper95(k: int, n: int) -> float:
    """One-sided 95 % Clopper-Pearson upper bound."""
    return 1.0 if k >= n else float(beta.ppf(0.95, k + 1, n - k))


def allowance(ratios: list[float], rate: float = 0.05) -> float:
    """Smallest s >= 1 with at most ``rate`` of ``ratios`` above s."""
    r = np.sort(np.asarray(ratios, float))
    if r.size == 0:
        return 1.0
    k = int(np.floor(rate * r.size))
    return float(max(1.0, r[r.size - 1 - k] * 1.0001)) if k < r.size else 1.0


def _rate(sel: list[dict], s: float) -> str:
    k = sum(r["ratio"] > s for r in sel)
    lo, hi = wilson(k, len(sel))
    return f"{k}/{len(sel)} [{lo:.0%}, {hi:.0%}]"


def summarise(results: list[dict]) -> dict:
    ok = [r for r in results if "error" not in r]
    nulls = {g: [r for r in ok if r["generator"] == g and r["effect"] is None] for g in ("synth", "fe")}
    s_from = {g: allowance([r["ratio"] for r in v]) for g, v in nulls.items()}
    rows = []
    def key(r):
        return (r.get("layout", "-"), r["generator"], str(r["effect"]) + (f"/{r['size']}" if r.get("size") else ""))

    keys = sorted({key(r) for r in ok})
    groups = [(" ".join(k), [r for r in ok if key(r) == k]) for k in keys]
    groups += [(f"ALL {g} nulls", v) for g, v in nulls.items() if v]
    if all(nulls.values()):
        groups.append(("ALL nulls (both generators)", [r for v in nulls.values() for r in v]))
    pairs_eff = [r for r in ok if r["effect"] is not None and r.get("layout") in PAIRS]
    if pairs_eff:  # the doublet tables by what their splits can show (pair_splits' noncentrality)
        for lo, hi in ((0.0, 20.0), (20.0, 50.0), (50.0, math.inf)):
            sel = [r for r in pairs_eff if lo <= r.get("split_noncentrality", -1.0) < hi]
            if sel:
                groups.append((f"doublet effects, split noncentrality {lo:g}-{hi:g}", sel))
    eff = {g: [r for r in ok if r["generator"] == g and r["effect"] is not None] for g in ("synth", "fe")}
    for size in sorted({r.get("size", "-") for r in ok if r["effect"] is not None}):
        groups += [(f"ALL {g} effects {size}", [r for r in v if r.get("size", "-") == size]) for g, v in eff.items()
                   if any(r.get("size", "-") == size for r in v)]
    for name, sel in groups:
        g = sel[0]["generator"]
        other = "fe" if g == "synth" else "synth"
        is_null = sel[0]["effect"] is None
        named = sum(r["verdict"] != ["none"] for r in sel)
        ratios = np.array([r["ratio"] for r in sel])
        row = {"case": name, "n": len(sel),
               ("false_alarm" if is_null else "named_a_term"): f"{named}/{len(sel)} [{wilson(named, len(sel))[0]:.0%}, "
                                                               f"{wilson(named, len(sel))[1]:.0%}]",
               "flag_plain": _rate(sel, 1.0), f"flag_at_s_from_{other}": _rate(sel, s_from[other]),
               "ratio_median": float(np.median(ratios)), "ratio_max": float(ratios.max()),
               "ratio_min": float(ratios.min()), "engine_s_mean": float(np.mean([r["engine_s"] for r in sel]))}
        if is_null:
            k = sum((r["verdict"] != ["none"]) or r["ratio"] > 1.0 for r in sel)
            row["any_alarm_u95"] = f"{k}/{len(sel)} (95 % upper bound {upper95(k, len(sel)):.1%})"
            ka = sum(r["verdict"] != ["none"] for r in sel)
            kf = sum(r["ratio"] > 1.0 for r in sel)
            row["accepted_u95"] = f"{ka}/{len(sel)} (95 % upper bound {upper95(ka, len(sel)):.1%})"
            row["flagged_u95"] = f"{kf}/{len(sel)} (95 % upper bound {upper95(kf, len(sel)):.1%})"
        rows.append(row)
    return {"allowance_from_nulls": s_from, "rows": rows,
            "errors": [f"{r['generator']} {r['effect']} {r['seed']}: {r['error']}" for r in results if "error" in r]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=("tables", "frf"), default="tables")
    ap.add_argument("--seeds", type=int, default=4, help="nulls per generator (and layout, for tables)")
    ap.add_argument("--effect-seeds", type=int, default=2, help="recordings per effect case")
    ap.add_argument("--first-seed", type=int, default=9000)
    ap.add_argument("--effect-first-seed", type=int, default=None,
                    help="first seed of the effect tables (default first-seed + 500): the same effects on fresh nulls")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--sizes", default="milder", help="table effect sizes (comma list of SIZES' names)")
    ap.add_argument("--null-mode", choices=("fast", "engine"), default="fast",
                    help="FRF-file nulls: the recalibrated baseline only (fast) or the full engine")
    ap.add_argument("--generators", default="synth,fe", help="table truths (comma list of synth, fe)")
    ap.add_argument("--scatter-scale", type=float, default=1.0,
                    help="tables: the drawn scatter times this (0: noise-free tables, the model-form residual alone; "
                         "the tables still state the usual scatter)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--summarise", type=Path, nargs="*", default=None)
    ap.add_argument("--rescore", type=Path, nargs="*", default=None,
                    help="saved table results: re-run (full engine) only those where a term was accepted or the "
                         "adequacy flag set, keep the rest (a change to the acceptance that can only refuse more, or to "
                         "the adequacy threshold that can only raise it, leaves them as they were)")
    ap.add_argument("--add-splits", action="store_true",
                    help="with --summarise/--rescore: record pair_splits (the truth's doublet splits, table_modes of "
                         "the same task) on saved doublet-layout effect tables that lack it")
    args = ap.parse_args(argv)
    out = args.out or ROOT / "benchmarks" / "results" / f"dtypes_{args.part}.json"
    results: list[dict] = []
    t0 = time.perf_counter()
    if args.rescore:
        old = [r for f in args.rescore for r in (lambda d: d["results"] if isinstance(d, dict) else d)(
            json.loads(f.read_text()))]
        redo = [r for r in old if "error" not in r and (r["verdict"] != ["none"] or r.get("unexplained"))]
        results = [r for r in old if r not in redo]
        keys = ("part", "generator", "layout", "effect", "size", "removed", "seed")
        tasks = [{k: r[k] for k in keys if k in r} for r in redo]
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futs = {pool.submit(table_task, t): r for t, r in zip(tasks, redo)}
            for i, fu in enumerate(as_completed(futs), 1):
                r = {**fu.result(), "verdict_before": futs[fu]["verdict"], "unexplained_before": futs[fu]["unexplained"]}
                results.append(r)
                print(f"[rescore {i}/{len(tasks)} {time.perf_counter() - t0:5.0f}s] {r['generator']} {r['layout']} "
                      f"{r['effect']} seed {r['seed']}: {','.join(r['verdict_before'])} -> {','.join(r['verdict'])} "
                      f"unexplained {r['unexplained_before']} -> {r.get('unexplained')} {r.get('engine_s', 0):.0f}s "
                      f"{r.get('error', '')}", flush=True)
    elif args.summarise:
        for f in args.summarise:
            d = json.loads(f.read_text())
            results += d["results"] if isinstance(d, dict) else d
    else:
        tasks = (table_tasks(args.seeds, args.effect_seeds, args.first_seed, tuple(args.sizes.split(",")),
                             args.effect_first_seed, tuple(args.generators.split(",")), args.scatter_scale)
                 if args.part == "tables" else frf_tasks(args.seeds, args.effect_seeds, args.first_seed, args.null_mode))
        fn = table_task if args.part == "tables" else frf_task
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futs = [pool.submit(fn, t) for t in tasks]
            for i, fu in enumerate(as_completed(futs), 1):
                r = fu.result()
                results.append(r)
                out.parent.mkdir(parents=True, exist_ok=True)
                out.with_suffix(".partial.json").write_text(json.dumps(results, default=float) + "\n", encoding="utf-8")
                print(f"[{i}/{len(tasks)} {time.perf_counter() - t0:5.0f}s] {r['generator']} {r.get('layout', '')} "
                      f"{r['effect']} seed {r['seed']}: {','.join(r['verdict'])} ratio {r.get('ratio', float('nan')):.3g} "
                      f"{r.get('engine_s', 0):.0f}s {r.get('error', '')}", flush=True)
    if args.add_splits:
        from mew.diagnose.data import TABLE_SIGMA_F_REL

        for r in results:
            if r.get("layout") in PAIRS and r["effect"] is not None and "split_noncentrality" not in r:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    r.update(pair_splits(table_modes(r)[0], TABLE_SIGMA_F_REL))
    summ = summarise(results)
    doc = {"schema": "mew.benchmark.dtypes/1", "args": {k: str(v) for k, v in vars(args).items()}, **summ,
           "results": results, "elapsed_s": time.perf_counter() - t0}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=1, default=float) + "\n", encoding="utf-8")
    print("allowance s from nulls: " + ", ".join(f"{g} {v:.3g}" for g, v in summ["allowance_from_nulls"].items()))
    for row in summ["rows"]:
        print("  ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()))
    for e in summ["errors"]:
        print("error:", e)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
