"""The fit's start choice (mew.diagnose.fit._choose_start): the full search and the separable one.

Starts come in groups (a candidate's own start, then the same start with k_r, EI moved +-3 %:
engine._grid_starts). The separable rule evaluates every group's head and the stiffness variations of
the SEPARABLE_TOP best heads only. On a cost that is a sum of a start part and a stiffness part (the
separable case) it finds the full search's minimum exactly, with 1 + G + 2 (g - 1) evaluations
instead of 1 + G g; where the best group's head is not among the best two it can miss, and the
benchmark audit (benchmarks/diagnose_rows.py --audit-starts) measures how often that happens.
"""

from __future__ import annotations

import numpy as np

from mew.diagnose import fit as F


def _cands(groups: int, size: int) -> list[np.ndarray]:
    out = [np.array([-1.0, 0.0])]  # the model's own start
    for g in range(groups):
        for k in range(size):
            out.append(np.array([float(g), float(k)]))
    return out


def test_separable_choice_finds_the_minimum_of_a_separable_cost_with_fewer_evaluations(monkeypatch):
    rng = np.random.default_rng(3)
    a, b = rng.uniform(1, 2, 16), rng.uniform(0, 0.5, 5)
    a[0] = 10.0  # the own start and group 0 are poor
    calls = []

    def fun(x):
        calls.append(tuple(x))
        if x[0] < 0:
            return np.array([np.sqrt(50.0)])
        return np.array([np.sqrt(a[int(x[0])] + b[int(x[1])])])

    cands = _cands(16, 5)
    monkeypatch.setattr(F, "SEPARABLE_STARTS", False)
    full = F._choose_start(cands, fun, 5)
    n_full = len(calls)
    calls.clear()
    monkeypatch.setattr(F, "SEPARABLE_STARTS", True)
    sep = F._choose_start(cands, fun, 5)
    assert sep == full == 1 + 5 * int(np.argmin(a)) + int(np.argmin(b))
    assert n_full == 81 and len(calls) == 1 + 16 + 2 * 4


def test_separable_choice_can_miss_and_the_audit_says_so(monkeypatch):
    # group 2's head is the worst head but its third member is the best start overall
    cost = {tuple(c): 5.0 + c[0] + c[1] for c in _cands(3, 5)}
    cost[(2.0, 2.0)] = 0.1
    cost[(-1.0, 0.0)] = 50.0

    def fun(x):
        return np.array([np.sqrt(cost[tuple(x)])])

    audit: list = []
    monkeypatch.setattr(F, "START_AUDIT", audit)  # the audit evaluates (and uses) the full search
    cands = _cands(3, 5)
    full = F._choose_start(cands, fun, 5)
    assert full == 1 + 2 * 5 + 2
    assert audit[0]["full"] == full and audit[0]["separable"] != full and audit[0]["cost_ratio"] > 1
    monkeypatch.setattr(F, "START_AUDIT", None)
    monkeypatch.setattr(F, "SEPARABLE_STARTS", True)
    assert F._choose_start(cands, fun, 5) == audit[0]["separable"]
