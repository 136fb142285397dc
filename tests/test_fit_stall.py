"""The polish's crawl stop for tension-only models (mew.diagnose.fit._Stall, DECISIONS 98)."""

from __future__ import annotations

import numpy as np
from scipy.optimize import OptimizeResult, least_squares

from mew.diagnose.fit import STALL_CHI2, STALL_ITERATIONS, _Stall


def _feed(stall: _Stall, chi2s: list[float]) -> int:
    """Calls the callback with costs chi2 / 2 in turn; the 1-based call that stopped it (0: none)."""
    for k, c in enumerate(chi2s, 1):
        try:
            stall(OptimizeResult(cost=c / 2.0))
        except StopIteration:
            return k
    return 0


def test_stops_after_n_flat_iterations_in_a_row_only():
    """The measured tail of synth slack concealed 1016's polish (chi2 per accepted iteration): the gains
    0.22, 0.45, 0.056, 0.028 stop it at the second gain below 0.1, not before; a large gain between
    two small ones resets the count."""
    assert (STALL_CHI2, STALL_ITERATIONS) == (0.1, 2)
    tail = [32464.859, 32456.811, 32456.588, 32456.143, 32456.087, 32456.059, 32456.045]
    assert _feed(_Stall(0.1, 2), tail) == 6
    assert _feed(_Stall(0.1, 2), [100.0, 99.95, 90.0, 89.95, 80.0]) == 0
    s = _Stall(0.1, 2)
    assert _feed(s, [10.0, 9.99]) == 0 and not s.stopped


def test_least_squares_halts_a_crawl():
    """A fit that crawls: a cubic residual, on which Gauss-Newton only shrinks the error by 1/3 per
    iteration, so chi2 falls by a constant factor and the relative tolerances never stop it early. The
    callback stops scipy's trf (status -2) after two iterations that each gained < 0.1, with fewer
    evaluations than the unstopped fit, and the chi2 left on the table is below the threshold (the
    later gains shrink geometrically)."""
    def fun(x):
        return np.array([0.1 * (x[0] - 1.0) ** 3, 0.2 * (x[1] + 2.0) ** 3])

    x0 = np.array([5.0, 3.0])
    full = least_squares(fun, x0, method="trf", max_nfev=500)
    s = _Stall(0.1, 2)
    cut = least_squares(fun, x0, method="trf", max_nfev=500, callback=s)
    assert s.stopped and cut.status == -2
    assert cut.nfev < full.nfev
    assert 0.0 <= 2 * (cut.cost - full.cost) < 0.1
