"""The small tension-only case shared by tests/test_slack_march.py and tests/test_slack_speed.py."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mew.diagnose import slack as L
from mew.diagnose import synth as S
from mew.diagnose.evaluate import system_frf


def slack_case(share: float, amp: float = -3000.0):
    """(system, hits): a 12-hinge slack_hinges truth (8 harmonics) and two half-sine hits (1.2 ms, peak
    ``amp`` [N] and half of it), its pre-tension ``share`` x the largest all-taut hinge load of the hits
    (below 1: some hinge goes slack)."""
    p = S._effect_params(S.baseline_params(12), "slack_hinges", 1.0, (), 0.0)
    system = S.truth_system(p, "slack_hinges", harmonics=8)
    fs, n, tau, t0 = 2048.0, 768, 1.2e-3, 0.02
    t = np.arange(n) / fs
    force = np.where((t >= t0) & (t <= t0 + tau), amp * np.sin(np.pi * (t - t0) / tau), 0.0)
    hits = L.HitForces(np.stack([force, 0.5 * np.roll(force, 100)]), fs)
    a = L.peak_deflections(system, hits, 0.0, "radial", system_frf)[0]
    kr = L.hinge_constants(system.context())[0]
    return S.truth_system(replace(p, hinge_pretension=share * kr * a.max()), "slack_hinges", harmonics=8), hits
