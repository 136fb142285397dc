"""The walked field grid against the full one: the same starts? how many secants? (issue 11, point 7).

For each benchmark recording (``GEN:EFFECT:LEVEL`` as benchmarks/diagnose_rows.py makes it) the diagnosis
runs up to its field competition (engine._field_competition, not run), and on the models the search runs
on there (the recalibrated baseline, and the accepted terms' model when the library accepted one) the
field grid is computed both ways: every angle's secant (``fields.FIRST_ORDER_GRID = False``, the grid
before) and the walked grid (the first-order profile of mew.diagnose.field_linear, secants only where it
has minima, walked downhill). Printed per model: the grid's CPU both ways, the secants evaluated, and
whether the starts the fits refine (``FieldGrid.chosen``: predicted chi2, kind, centre, depth, compared
exactly) and every start's aliases (the other minima of its kind within ALIAS_SHARE of its drop, as the
findings report them) are identical. Identical starts mean identical fits, findings and verdicts (the
rest of the search is the same arithmetic). One process, one BLAS thread. Usage:
``python benchmarks/field_grid_walk.py --cells fe:crack:concealed fe:lumped_mass:milder --seeds 1000 1001``
(``--json X``: the rows).
"""

from __future__ import annotations

import argparse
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
from mew.diagnose import fields as FI  # noqa: E402


class _Stop(Exception):
    pass


def field_inputs(cell: str, seed: int) -> tuple | None:
    """(baseline FitResult, accepted candidate or None, Observations) at the engine's field competition of
    the recording, None when the engine does not reach it (no term accepted on an adequate model)."""
    got: list = []
    orig = EN._field_competition

    def capture(base, base_held, final, obs, *a, **k):
        got.append((base, final, obs))
        raise _Stop

    EN._field_competition = capture
    try:
        with tempfile.TemporaryDirectory(prefix="mewwalk_") as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rec = make_cell_recording(cell, seed, Path(tmp) / "rec")
            try:
                EN.diagnose(rec, plots=False)
            except _Stop:
                pass
    finally:
        EN._field_competition = orig
    return got[0] if got else None


def _key(g) -> list:
    return [(c, k.name, a, d) for c, k, a, d in g.chosen()]


def _aliases(g) -> list:
    out = []
    for st in g.chosen():
        drop = g.chi0 - st[0]
        out.append(sorted(x[2] for x in g.starts if x[1].name == st[1].name and FI._sep(x[2], st[2]) > FI.ALIAS_SEP_DEG
                          and g.chi0 - x[0] >= FI.ALIAS_SHARE * drop))
    return out


def compare(spec, obs) -> dict[str, Any]:
    """The full and the walked grid on ``spec``: CPU, secants, identical starts and aliases."""
    was = FI.FIRST_ORDER_GRID
    try:
        FI.FIRST_ORDER_GRID = False
        c0 = time.process_time()
        full = FI.field_grid(spec, obs)
        c1 = time.process_time()
        FI.FIRST_ORDER_GRID = True
        walked = FI.field_grid(spec, obs)
        c2 = time.process_time()
    finally:
        FI.FIRST_ORDER_GRID = was
    if full is None or walked is None:
        return {"grid": None}
    return {"full_cpu_s": c1 - c0, "walked_cpu_s": c2 - c1,
            "secants_full": sum(len(v) for v in full.evaluated.values()),
            "secants_walked": sum(len(v) for v in walked.evaluated.values()),
            "starts_identical": _key(full) == _key(walked), "aliases_identical": _aliases(full) == _aliases(walked),
            "starts_full": [[c, k, a, d] for c, k, a, d in _key(full)],
            "starts_walked": [[c, k, a, d] for c, k, a, d in _key(walked)]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", nargs="+", required=True)
    ap.add_argument("--seeds", nargs="+", type=int, default=[1000])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = []
    print("| recording | model | grid CPU s full / walked | secants full / walked | starts identical | aliases identical |")
    print("|---|---|---|---|---|---|")
    for seed in args.seeds:
        for cell in args.cells:
            got = field_inputs(cell, seed)
            if got is None:
                print(f"| {cell} {seed} | (no field search) | | | | |", flush=True)
                continue
            base, final, obs = got
            for name, spec in [("baseline", base.spec)] + ([("terms", final.res.spec)] if final is not None else []):
                r = {"cell": cell, "seed": seed, "model": name, **compare(spec, obs)}
                rows.append(r)
                if r.get("grid", 1) is None:
                    continue
                print(f"| {cell} {seed} | {name} | {r['full_cpu_s']:.2f} / {r['walked_cpu_s']:.2f} | "
                      f"{r['secants_full']} / {r['secants_walked']} | {r['starts_identical']} | "
                      f"{r['aliases_identical']} |", flush=True)
                if args.json:
                    args.json.write_text(json.dumps({"schema": "mew.benchmark.field_grid_walk/1", "rows": rows},
                                                    indent=1, default=float) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
