"""The round-1 screen's evidence: per recording, candidate and round of unscreened round logs, the fits'
cost and tests against the nested candidates' linearised tests (mew.diagnose.score_screen).

Reads rows of ``benchmarks/diagnose_rows.py --round-log --no-round-screen`` and prints (markdown):

* per candidate fit: round, residual evaluations, CPU s, held-out relative drop and BIC drop of its
  test; for the nested candidates of round 1 the linearised relative drop and BIC drop;
* per data set: the ratio nonlinear / linearised of the tests in floor units, f = min(rel / rel_floor,
  bic / bic_floor) (f >= 1 on both counts is needed for acceptance), over every nested round-1 fit with
  a positive linearised f; and for shares 0.05-0.5, how many fits a screen at that share would skip,
  their CPU, and the largest nonlinear f among them (< 1: none of them could have been accepted; the
  margin is 1 / that).

Usage: ``python benchmarks/round_screen.py ROWS.json [ROWS.json ...] [--rel-floor 0.05 --bic-floor 40]``
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

NESTED = ("hysteretic_damping", "ring_loss", "hinge_loss", "sensor_mass", "pretension", "hub_mass")


def floor_units(rel: float | None, bic: float | None, rel_floor: float, bic_floor: float) -> float:
    """min(rel / rel_floor, bic / bic_floor): the test's distance to acceptance in floor units."""
    if rel is None or bic is None:
        return float("nan")
    return min(rel / rel_floor, bic / bic_floor)


def entries(rows: list[dict[str, Any]], rel_floor: float, bic_floor: float) -> list[dict[str, Any]]:
    """One entry per candidate test of the round logs, with its cost and (round 1, nested) its
    linearised test."""
    out = []
    for row in rows:
        log = row.get("round_log") or []
        lin = {e["linearised"]: e for e in log if "linearised" in e}
        cost = {(e["cost"], e["round_index"]): e for e in log if "cost" in e}
        base_un = next((e["baseline_unexplained"] for e in log if "baseline_unexplained" in e), None)
        for e in log:
            if "round" not in e or "candidate" not in e:
                continue
            name, k = e["candidate"], e["round"]
            c = cost.get((name, k), {})
            li = lin.get(name) if k == 0 else None
            out.append({"cell": row["cell"], "seed": row["seed"], "candidate": name, "round": k,
                        "evaluations": c.get("evaluations"), "cpu_s": c.get("cpu_s"),
                        "rel": e.get("relative_drop"), "bic": e.get("bic_drop"), "accepted": e.get("accepted"),
                        "lin_rel": None if li is None or li.get("failed") else li["relative_drop"],
                        "lin_bic": None if li is None or li.get("failed") else li["bic_drop"],
                        "lin_cpu_s": None if li is None else li.get("cpu_s"),
                        "lin_evaluations": None if li is None else li.get("evaluations"),
                        "f_nl": floor_units(e.get("relative_drop"), e.get("bic_drop"), rel_floor, bic_floor),
                        "f_lin": (floor_units(li["relative_drop"], li["bic_drop"], rel_floor, bic_floor)
                                  if li is not None and not li.get("failed") else float("nan")),
                        "unexplained_baseline": base_un})
    return out


def _g(v, fmt=".3g") -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("rows", nargs="+", type=Path)
    ap.add_argument("--rel-floor", type=float, default=0.05)
    ap.add_argument("--bic-floor", type=float, default=40.0)
    ap.add_argument("--fits", action="store_true", help="print every fit's row (else the nested round-1 ones)")
    args = ap.parse_args(argv)
    rows = [r for p in args.rows for r in json.loads(p.read_text())["rows"]]
    es = entries(rows, args.rel_floor, args.bic_floor)
    print("| recording | baseline unexplained | candidate | round | evaluations | CPU s | rel drop | BIC drop | "
          "lin rel | lin BIC | lin CPU s | f nl | f lin |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for e in es:
        if not args.fits and not (e["round"] == 0 and e["candidate"] in NESTED):
            continue
        print(f"| {e['cell'].split(':concealed')[0]} {e['seed']} | {_g(e['unexplained_baseline'], '')} | "
              f"{e['candidate']} | {e['round'] + 1} | "
              f"{_g(e['evaluations'], 'd')} | {_g(e['cpu_s'], '.2f')} | {_g(e['rel'], '.4f')} | {_g(e['bic'], '.1f')} | "
              f"{_g(e['lin_rel'], '.4f')} | {_g(e['lin_bic'], '.1f')} | {_g(e['lin_cpu_s'], '.3f')} | "
              f"{_g(e['f_nl'], '.3f')} | {_g(e['f_lin'], '.3f')} |")
    nested = [e for e in es if e["round"] == 0 and e["candidate"] in NESTED and not math.isnan(e["f_lin"])]
    print()
    for gen in ("synth", "fe"):
        g = [e for e in nested if e["cell"].startswith(gen + ":")]
        pos = [e for e in g if e["f_lin"] > 0.05 and not math.isnan(e["f_nl"])]
        diff = max(((e["f_nl"] - e["f_lin"], e["cell"], e["candidate"]) for e in g if not math.isnan(e["f_nl"])),
                   default=None)
        if diff:
            print(f"{gen}: largest f_nl - f_lin {diff[0]:.3g} ({diff[1]} {diff[2]})")
        ratios = sorted((e["f_nl"] / e["f_lin"], e["cell"], e["candidate"]) for e in pos)
        print(f"{gen}: {len(g)} nested round-1 fits; ratio f_nl / f_lin over the {len(pos)} with f_lin > 0.05: "
              + (f"max {ratios[-1][0]:.3g} ({ratios[-1][1]} {ratios[-1][2]}), median "
                 f"{ratios[len(ratios) // 2][0]:.3g}" if ratios else "none"))
        for rel_or_bic in ("rel", "bic"):
            fl = args.rel_floor if rel_or_bic == "rel" else args.bic_floor
            pr = [(e[rel_or_bic] / e["lin_" + rel_or_bic], e["cell"], e["candidate"]) for e in g
                  if e["lin_" + rel_or_bic] is not None and e["lin_" + rel_or_bic] > 0.05 * fl
                  and e[rel_or_bic] is not None]
            if pr:
                top = max(pr)
                print(f"  {rel_or_bic}: nonlinear / linearised over {len(pr)} with a positive linearised value: "
                      f"max {top[0]:.3g} ({top[1]} {top[2]}; linearised values above 0.05 of the floor)")
    print("\n| share | generator | fits skipped | their CPU s | largest f_nl of a skipped fit | accepted among them |")
    print("|---|---|---|---|---|---|")
    for share in (0.05, 0.1, 0.2, 0.3, 0.5):
        for gen in ("synth", "fe"):
            sk = [e for e in nested if e["cell"].startswith(gen + ":") and e["f_lin"] < share]
            top = max((e["f_nl"] for e in sk if not math.isnan(e["f_nl"])), default=float("nan"))
            print(f"| {share:g} | {gen} | {len(sk)} of {sum(1 for e in nested if e['cell'].startswith(gen + ':'))} | "
                  f"{sum(e['cpu_s'] or 0 for e in sk):.1f} | {_g(top, '.3f')} | "
                  f"{sum(1 for e in sk if e['accepted'])} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
