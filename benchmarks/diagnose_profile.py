"""Where a diagnosis spends its CPU: per stage and per candidate fit (process-time counters, no cProfile).

For each benchmark recording (``GEN:EFFECT:LEVEL`` as benchmarks/diagnose_rows.py makes it: 10 sensors,
2 runs, 3 hits, 1.5 s) the diagnosis runs once with counters wrapped round its stages (load, the
recalibration, locate, round 1's candidates, later rounds, the field competition) and round every
candidate fit (:func:`mew.diagnose.engine._fit_hyp`): its starts (the hypothesis's own times the 5
stiffness variations, and its basins), residual evaluations (:data:`mew.diagnose.fit.EVALUATIONS`),
the Jacobian blocks taken analytically or by finite differences (:data:`mew.diagnose.jacobian.BLOCKS`),
the share of its CPU spent in the nuisance solve (:func:`mew.diagnose.nuisance._solve`) and its CPU
seconds. One process, one BLAS thread; the first recording of a process also pays the imports
(run a warm-up cell first with ``--warm``). Usage:
``python benchmarks/diagnose_profile.py --cells synth:none:concealed fe:pretension:concealed --warm``
(``--json X``: the rows as JSON). ``--fields``: the field competition's own table as well (issue 11 point 7):
its grid, the field screen, the stage-A fits (the field's 2-3 parameters) and stage-B fits (with the
baseline's k_r, k_v, EI, c_r, c_v), each with its residual evaluations (those of the 2-point Jacobians
apart: evaluations - the fit's nfev) and CPU, and what every evaluation inside the competition spends
its CPU on (assembly, eigen-solution, the rest of the modal FRF, the nuisance solve).
"""

from __future__ import annotations

import argparse
import functools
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

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "benchmarks"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from diagnose_rows import make_cell_recording  # noqa: E402

from mew.diagnose import engine as EN  # noqa: E402
from mew.diagnose import fit as F  # noqa: E402
from mew.diagnose import jacobian as JA  # noqa: E402
from mew.diagnose import nuisance as NU  # noqa: E402

#: CPU seconds per stage of the recording being diagnosed, and the nuisance solve's running total
STAGE: dict[str, float] = {}
NUIS = [0.0]
FITS: list[dict[str, Any]] = []
#: the field competition's counters (``--fields``): per stage [CPU s, evaluations, calls, Jacobian evaluations]
#: and, inside the competition, the CPU of every evaluation's parts
FIELD: dict[str, list[float]] = {}
IN_FIELDS = [False]


def _timed(mod, name: str, key: str | None) -> None:
    """Wrap ``mod.name`` so that its CPU seconds add to STAGE[key] (None: to the nuisance total NUIS)."""
    f = getattr(mod, name)

    @functools.wraps(f)
    def g(*a, **k):
        c0 = time.process_time()
        try:
            return f(*a, **k)
        finally:
            if key is None:
                NUIS[0] += time.process_time() - c0
            else:
                STAGE[key] = STAGE.get(key, 0.0) + time.process_time() - c0

    setattr(mod, name, g)


def _install() -> None:
    _timed(EN, "observations_for_fit", "load")
    _timed(EN, "_locate_or_note", "locate")
    _timed(EN, "_round_one", "round 1")
    _timed(EN, "_field_competition", "fields")
    _timed(NU, "_solve", None)
    fit_hyp = EN._fit_hyp

    @functools.wraps(fit_hyp)
    def counted(spec, hyp, obs, *a, **k):
        c0, e0, n0, b0 = time.process_time(), F.EVALUATIONS, NUIS[0], dict(JA.BLOCKS)
        out = fit_hyp(spec, hyp, obs, *a, **k)
        blocks = {key: JA.BLOCKS[key] - b0.get(key, 0) for key in JA.BLOCKS if JA.BLOCKS[key] != b0.get(key, 0)}
        cpu = time.process_time() - c0
        FITS.append({"candidate": hyp.name, "starts": max(len(hyp.starts), 1) * len(EN.GRID),
                     "basins": hyp.basins if len(hyp.starts) > 1 and obs.frf else 1,
                     "evaluations": F.EVALUATIONS - e0,
                     "jacobian_analytic": sum(v for key, v in blocks.items() if key == "analytic"),
                     "jacobian_prefit": blocks.get("prefit analytic", 0),
                     "jacobian_fd": sum(v for key, v in blocks.items() if key.startswith("finite")),
                     "jacobian_slack": blocks.get("slack frozen-set", 0),
                     "nuisance_share": (NUIS[0] - n0) / cpu if cpu > 0 else 0.0, "cpu_s": cpu})
        return out

    EN._fit_hyp = counted


def _field_timed(mod, name: str, key) -> None:
    """Wrap ``mod.name``: inside the field competition its CPU s, evaluations and calls add to FIELD[key]
    (``key(args, result)`` when callable: the stage named from the call)."""
    f = getattr(mod, name)

    @functools.wraps(f)
    def g(*a, **k):
        if not IN_FIELDS[0]:
            return f(*a, **k)
        c0, e0 = time.process_time(), F.EVALUATIONS
        out = f(*a, **k)
        name_k = key(a, out) if callable(key) else key
        s = FIELD.setdefault(name_k, [0.0, 0, 0, 0])
        s[0] += time.process_time() - c0
        s[1] += F.EVALUATIONS - e0
        s[2] += 1
        if name_k.startswith("stage"):  # evaluations beyond least_squares' own nfev: its 2-point Jacobians
            s[3] += F.EVALUATIONS - e0 - 1 - int(getattr(out[0], "nfev", 0))
        return out

    setattr(mod, name, g)


def _install_fields() -> None:
    """The field competition's counters (``--fields``)."""
    from mew.diagnose import evaluate as EV
    from mew.diagnose import field_screen as FSC
    from mew.diagnose import fields as FI
    from mew.diagnose import modal_cache as MC

    comp = EN._field_competition

    @functools.wraps(comp)
    def inside(*a, **k):
        IN_FIELDS[0] = True
        try:
            return comp(*a, **k)
        finally:
            IN_FIELDS[0] = False

    EN._field_competition = inside
    _field_timed(FI, "_grid_search", "grid")
    _field_timed(FSC, "field_screen", "screen")
    _field_timed(FI, "_fit_scored", lambda a, out: "stage B" if len(a[1]) > 3 else "stage A")
    _field_timed(FI, "_held_chi2", "scores, kinds")
    _field_timed(FI, "_n_max", "scores, kinds")
    _field_timed(EV, "run_system", "eval: assembly")
    _field_timed(MC, "_modal_solution", "eval: eigen-solution")
    _field_timed(F, "predict_frf", "eval: modal FRF (incl. assembly, eigen)")
    _field_timed(F, "whitened_residual", "eval: nuisance")


def field_table(row: dict[str, Any]) -> str:
    """The field competition's counters as markdown."""
    fs = row.get("field_stages") or {}
    lines = ["", "| field competition | CPU s | evaluations | of them 2-point Jacobian | calls | ms per evaluation |",
             "|---|---|---|---|---|---|"]
    for k, (cpu, ev, calls, jev) in fs.items():
        per = f"{1e3 * cpu / ev:.1f}" if ev and not k.startswith("eval") else (f"{1e3 * cpu / calls:.2f} per call"
                                                                               if k.startswith("eval") else "")
        lines.append(f"| {k} | {cpu:.2f} | {ev} | {jev if k.startswith('stage') else ''} | {calls} | {per} |")
    return "\n".join(lines)


def profile_cell(cell: str, seed: int) -> dict[str, Any]:
    """Synthesise and diagnose one cell with the counters on; its stages and candidate fits."""
    STAGE.clear()
    FITS.clear()
    FIELD.clear()
    NUIS[0] = 0.0
    with tempfile.TemporaryDirectory(prefix="mewprof_") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c0 = time.process_time()
        rec = make_cell_recording(cell, seed, Path(tmp) / "rec")
        c1 = time.process_time()
        doc = EN.diagnose(rec, plots=False)
        c2 = time.process_time()
    total = c2 - c1
    named = sum(STAGE.values())
    v = doc["verdict"]
    return {"cell": cell, "seed": seed, "synth_cpu_s": c1 - c0, "diagnosis_cpu_s": total,
            "stages_cpu_s": {**STAGE, "recalibrate and the rest": total - named},
            "nuisance_share": NUIS[0] / total if total > 0 else 0.0, "fits": list(FITS),
            "physics": v["physics"], "unexplained": v["unexplained"],
            "field_stages": {k: list(x) for k, x in FIELD.items()}}


def table(row: dict[str, Any]) -> str:
    """The row as markdown: the stages, then every candidate fit."""
    st = row["stages_cpu_s"]
    lines = [f"### {row['cell']} seed {row['seed']}: {row['physics']}"
             + (" unexplained" if row["unexplained"] else "")
             + f" — synthesis {row['synth_cpu_s']:.2f} s, diagnosis {row['diagnosis_cpu_s']:.2f} s CPU, "
               f"nuisance {100 * row['nuisance_share']:.0f} %",
             "", "| stage | CPU s |", "|---|---|"]
    lines += [f"| {k} | {v:.2f} |" for k, v in st.items()]
    lines += ["", "| candidate fit | starts x basins | evaluations | Jacobian analytic / prefit / slack frozen-set / FD "
              "| nuisance | CPU s |", "|---|---|---|---|---|---|"]
    lines += [f"| {f['candidate']} | {f['starts']} x {f['basins']} | {f['evaluations']} | {f['jacobian_analytic']} / "
              f"{f['jacobian_prefit']} / {f.get('jacobian_slack', 0)} / {f['jacobian_fd']} | "
              f"{100 * f['nuisance_share']:.0f} % | {f['cpu_s']:.2f} |"
              for f in row["fits"]]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", nargs="+", required=True)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--warm", action="store_true", help="diagnose synth:none:concealed first, unreported (imports)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--fields", action="store_true", help="the field competition's stages and evaluations too")
    ap.add_argument("--slack-tangent", action="store_true",
                    help="the slack run's Jacobian from one frozen-set marching (mew.diagnose.slack_jacobian."
                         "SLACK_TANGENT; default off: 2-point differences of the full marching)")
    args = ap.parse_args(argv)
    if args.slack_tangent:
        from mew.diagnose import slack_jacobian as SJ

        SJ.SLACK_TANGENT = True
    _install()
    if args.fields:
        _install_fields()
    if args.warm:
        profile_cell("synth:none:concealed", args.seed)
    rows = []
    for cell in args.cells:
        rows.append(profile_cell(cell, args.seed))
        print(table(rows[-1]) + (field_table(rows[-1]) if args.fields else "") + "\n", flush=True)
        if args.json:
            args.json.write_text(json.dumps({"schema": "mew.benchmark.diagnose_profile/1", "rows": rows}, indent=1,
                                            default=float) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
