"""``benchmarks/diagnose_rows.py`` with the CPU seconds (process time) of the stages this speed pass cut.

Each row gains ``stage_cpu_s``: the field search (``fields.search_fields``, all of its calls), its
grid's residual evaluations (``fields._resid``) and its fits (``fields._fit_scored``), the field
competition (``engine._field_competition``), the located signatures (``engine.locate``) and the
measured modes' extraction (``locate._extract``: LSCF and refinement), each with its call count
(``<stage>_n``). Wrappers around those functions, nothing else changes. Same arguments as
diagnose_rows.py, e.g. ``python benchmarks/diagnose_stages.py --cells fe:crack:concealed --seed 1000 --out X.json``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import benchmarks.diagnose_rows as DR  # noqa: E402  (sets the BLAS thread variables first)

ACC: dict[str, float] = {}


def _wrap(mod, name: str, key: str) -> None:
    f = getattr(mod, name)

    def g(*a, **k):
        c0 = time.process_time()
        try:
            return f(*a, **k)
        finally:
            ACC[key] = ACC.get(key, 0.0) + time.process_time() - c0
            ACC[key + "_n"] = ACC.get(key + "_n", 0) + 1

    setattr(mod, name, g)


def main(argv: list[str] | None = None) -> int:
    from mew.diagnose import engine as EN
    from mew.diagnose import fields as FI
    from mew.diagnose import locate as LO

    for mod, name, key in ((FI, "_resid", "field_grid_resid"), (FI, "_fit_scored", "field_fits"),
                           (FI, "search_fields", "field_search"), (EN, "_field_competition", "field_competition"),
                           (LO, "_extract", "locate_extract"), (EN, "locate", "locate")):
        _wrap(mod, name, key)
    run_cell = DR.run_cell

    def staged(cell: str, seed: int):
        ACC.clear()
        row = run_cell(cell, seed)
        row["stage_cpu_s"] = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in ACC.items()}
        return row

    DR.run_cell = staged
    return DR.main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
