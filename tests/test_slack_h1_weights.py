"""The tension-only term's hard-run correction is the FRF estimate's own H1 of the clipped-force response.

The estimate (mew.io.frf.estimate_frf) is H1 = sum_k conj(F_w,k) X_w,k / sum_k |F_w,k|^2 with F_w the
recorded force under the force window and the exponential window; the term's correction
(mew.diagnose.slack.clipped_correction) must weigh the hits by the same F_w (docs/DECISIONS.md 91).
Here the responses are only the clipped forces' response, made by the synthetic truth's own route
(mew.diagnose.synth.slack_extra_response) from the same noisy record that the term marches, so the two
sides compute the same sums: they agree to round-off and to the response's tail beyond the record
(measured 1.7e-7 of |H|; asserted 1e-5). Weighted by the raw record (no force window) the same check is
off by the transducer noise outside the pulse (measured 1.5 %), and with the truth's clipped forces
placed at the fine steps' starts instead of their midpoints by 1.6 %: both are asserted to fail it.
"""

from __future__ import annotations

import inspect
import textwrap
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from mew.diagnose import slack as L
from mew.diagnose import synth as S
from mew.diagnose.channels import Channel
from mew.diagnose.evaluate import system_frf
from mew.io.frf import ImpactWindow, estimate_frf
from mew.io.types import TimeData
from mew.simulate import HalfSine

FS, DUR = 2048.0, 1.0
ANGLES = (0.0, 30.0, 75.0, 150.0)


@pytest.fixture(scope="module")
def case():
    """(system, noisy hits (3, samples), window, channels): a 12-hinge tension-only wheel (8 harmonics),
    three hits of ~1500 N whose hinges near the hammer go slack (T0 0.6 x the all-taut peak pull),
    0.2 % force noise as the synthetic benchmark records it."""
    n = int(FS * DUR)
    p = S._effect_params(S.baseline_params(12), "slack_hinges", 1.0, (), 0.0)
    taut = S.truth_system(p, "slack_hinges", harmonics=8)
    forces = np.stack([S.synth_hit(taut, HalfSine(-1500.0 * a, 1.2e-3, 0.05), ANGLES, FS, n, 2 * n)[0]
                       for a in (1.0, 0.9, 1.1)])
    a = L.peak_deflections(taut, L.HitForces(forces, FS), 0.0, "radial", system_frf).max()
    kr = L.hinge_constants(taut.context())[0]
    system = S.truth_system(replace(p, hinge_pretension=0.6 * kr * a), "slack_hinges", harmonics=8)
    F = forces + np.random.default_rng(3).normal(0.0, 0.002 * 1500.0, forces.shape)
    ch = [Channel(f"a{i}", x, "radial", "acceleration", "ring") for i, x in enumerate(ANGLES)]
    return system, F, ImpactWindow(exp_tau_s=DUR / 4), ch


def _misfit(case, extra_response, window) -> float:
    """|term's correction - the estimate's H1 of the clipped response| / |that H1| on 5-250 Hz."""
    system, F, w, ch = case
    n = F.shape[1]
    pieces = [extra_response(system, F[k], FS, 0.0, ANGLES, 2 * n) for k in range(F.shape[0])]
    assert min(imp for _, imp in pieces) < -0.05  # the case slackens (clipped impulse [N s])
    Y = np.stack([y for y, _ in pieces], axis=1)
    td = TimeData(fs=FS, force=F, responses={c.name: Y[i] for i, c in enumerate(ch)},
                  quantities={c.name: "acceleration" for c in ch})
    est = estimate_frf(td, w)
    sel = (est.freq >= 5.0) & (est.freq <= 250.0)
    obs = SimpleNamespace(hits=L.HitForces(F, FS, window=window), exc_angle_deg=0.0, exc_direction="radial",
                          channels=ch, exp_tau_s=w.exp_tau_s)
    d = L.clipped_correction(system, obs, est.freq[sel], system_frf)
    H = est.H[:, sel]
    return float(np.linalg.norm(d - H) / np.linalg.norm(H))


def test_correction_is_the_estimates_h1_of_the_clipped_response(case):
    assert _misfit(case, S.slack_extra_response, case[2]) < 1e-5


def test_raw_weights_miss_it(case):
    """Without the estimate's force window the check fails by the force noise outside the pulse."""
    assert _misfit(case, S.slack_extra_response, None) > 3e-3


def test_truth_at_step_starts_misses_it(case):
    """The truth's clipped forces placed at the fine steps' starts (i dt, before docs/DECISIONS.md 91)
    instead of the midpoints the marching's rule implies: a half step early, the check fails."""
    src = textwrap.dedent(inspect.getsource(S.slack_extra_response))
    mid = "tf = (np.arange(sl.start, sl.stop) + 0.5) * dt"
    assert mid in src
    ns = dict(vars(S))
    exec(src.replace(mid, "tf = np.arange(sl.start, sl.stop) * dt"), ns)  # noqa: S102 - the old placement
    assert _misfit(case, ns["slack_extra_response"], case[2]) > 3e-3
