"""The T0 ladder of the free-run slack_hinges and its ranked start choice (docs/DECISIONS.md 82, 84).

A small tension-only case (12 hinges, 8 harmonics, two half-sine hits: tests/slack_helpers.slack_case)
at deep slackening (pre-tension 0.27 x the hardest hit's all-taut peak hinge load, so the hammer's
hinges pull to ~3.7 T0): its own noise-free H1 FRFs, whitened by 0.5 % of |H|, are the data, and the
misfit in T0 alone (the other parameters exact) is scanned at the hypothesis's starts. Why it is a
narrow well: the clipped forces are piecewise linear in the state with an active set that moves with
T0, so away from the truth's T0 the correction has the right size but the wrong timing, and fits worse
than none at all (measured: 1.05 x the linear model's misfit at 0.7 x t*, 2.6 x the truth's T0), with
local minima below it (0.52 at 0.15 x t*, where a fit stays). Below 0.05 of the linear model's misfit
only within ~+-10 % of the truth (measured 0.012 at 0.984 x the truth, 0.033 at 1.08): the coarse
starts (ratios 1.3-2.7) miss it, the ladder (ratio 1.1) does not.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
from scipy.optimize import least_squares

from mew.diagnose import fit as FT
from mew.diagnose import slack as L
from mew.diagnose import synth as S
from mew.diagnose.channels import Channel
from mew.diagnose.evaluate import system_frf
from mew.diagnose.hypotheses import SLACK_T0_COARSE, SLACK_T0_LADDER
from tests.slack_helpers import slack_case

SHARE = 0.27


def _case():
    truth, hits = slack_case(SHARE)
    t_star = truth.params.hinge_pretension / SHARE
    chans = [Channel(f"c{i}", a, "radial", "acceleration", "ring") for i, a in enumerate((0.0, 130.0, 250.0))]
    obs = SimpleNamespace(hits=hits, exc_angle_deg=0.0, exc_direction="radial", exp_tau_s=0.2, channels=chans)
    freq = np.linspace(20.0, 250.0, 60)
    H0 = L.predict_slack_frf(truth, obs, freq, system_frf)
    sig = 0.005 * np.abs(H0)

    def res(x: np.ndarray) -> np.ndarray:
        """Whitened residual at T0 = t* exp(x[0])."""
        s = S.truth_system(replace(truth.params, hinge_pretension=t_star * float(np.exp(x[0]))), "slack_hinges",
                           harmonics=8)
        r = (L.predict_slack_frf(s, obs, freq, system_frf) - H0) / sig
        return np.r_[r.real.ravel(), r.imag.ravel()]

    return res, float(np.sum(res(np.array([np.log(1e6)])) ** 2))


def test_coarse_starts_miss_the_narrow_well_and_the_ranked_ladder_finds_it():
    res, linear = _case()
    ex, co = {}, {}  # misfit / the linear model's, per log T0 / t*, exact and by the coarse marching

    def exact(x):
        r = res(x)
        ex[float(x[0])] = float(np.sum(r ** 2)) / linear
        return r

    def coarse(x):
        with L.coarse_marching():
            co[float(x[0])] = float(np.sum(res(x) ** 2)) / linear
        return co[float(x[0])]

    coarse4 = [np.array([np.log(f)]) for f in SLACK_T0_COARSE]
    c4 = [float(np.sum(exact(x) ** 2)) / linear for x in coarse4]
    # every coarse start fits at least 0.3 of the linear model's misfit (measured 0.52-1.05) ...
    assert min(c4) > 0.3
    # ... and a local fit from the best of them stays out of the well (a 15-evaluation fit of a 5-channel
    # variant did not move from that start: the misfit there is a local minimum)
    sol = least_squares(res, coarse4[int(np.argmin(c4))], bounds=([np.log(1e-3)], [np.log(1.5)]), max_nfev=4)
    assert 2 * sol.cost / linear > 0.3
    # the ladder's starts ranked by the coarse marching (3 of them then evaluated exactly): the start
    # chosen lies in the well, within one ladder ratio (1.1) of the truth, and is the exact search's own
    cands = [np.array([np.log(f)]) for f in SLACK_T0_COARSE + SLACK_T0_LADDER]
    i = FT._ranked_choice(cands, exact, coarse, 1)
    assert ex[float(cands[i][0])] < 0.05  # measured 0.012
    assert abs(np.exp(cands[i][0]) / SHARE - 1.0) < 0.1  # measured 0.984
    for x in cands:
        if float(x[0]) not in ex:
            exact(x)
    keys = [float(x[0]) for x in cands]
    e, c = np.array([ex[k] for k in keys]), np.array([co[k] for k in keys])
    assert i == int(np.argmin(e))
    # the coarse marching (4 substeps instead of 16, the same second-order recursion) keeps the order
    # where the choice needs it: its 3 best contain the 2 best exact ones (_ranked_choice's
    # SEPARABLE_TOP = 2), and away from the well's bottom (where the misfit is the small difference of
    # near-equal responses) it agrees with the exact misfit to 0.2 of the linear model's (measured
    # <= 0.03 from 0.22 x t* up, 0.11 at 0.165 x t*: the step error grows with the slackening)
    assert set(np.argsort(e)[:2]) <= set(np.argsort(c)[:3])
    assert np.all(np.abs(c - e)[e > 0.1] < 0.2)
    assert L._SUBSTEPS[0] == L.SLACK_SUBSTEPS  # the context restored the marching's own step
