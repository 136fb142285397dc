"""The common gain tied across the runs of one hammer (mew.diagnose.nuisance.GainTie).

Two runs of one hammer (the same 2 % calibration, each with its own 0.3 % force-window factor, a cubic
in frequency), 8 channels, 1 % noise (|H| / sigma ~ 100). Asserted, against the per-run gains:
1. On a null the tie costs what a correct prior costs: the total chi2 (residuals + prior rows) rises
   by less than 40 (the tie constrains 8 coefficients: ~chi2 with 8 dof, 99.99 % below 31, plus the
   0.3 % factors' own share against the 0.5 % prior) and by under 1 % of the residual count.
2. A 3 % common level change of the hard run (what slack hinges do to a hard run, flat here) is
   absorbed by the per-run gain (chi2 up by < 3: (0.03 / 0.05)^2 = 0.36 under GAIN_PRIOR) and is
   not absorbed with the tie: up by > 20 (expected ~ (0.03 / 0.005)^2 = 36 on the real constant).
3. Runs of different excitation points are not tied; the run count of prior rows is unchanged.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from mew.diagnose import nuisance as N
from mew.diagnose.data import Channel
from mew.diagnose.noise import NoiseModel

F_HZ = np.array([40.0, 95.0, 160.0, 210.0])


def _runs(level_change: complex = 0.0, seed: int = 0, hard_angle: float = 0.0):
    rng = np.random.default_rng(seed)
    freq = np.arange(5.0, 230.0, 0.5)
    s = 2j * np.pi * freq
    phi = rng.normal(size=(8, F_HZ.size))
    Hm = sum(phi[:, k:k + 1] * (s**2 / ((2 * np.pi * f) ** 2 + 0.04 * 2 * np.pi * f * s + s**2))[None, :]
             for k, f in enumerate(F_HZ))
    sigma = 0.01 * np.sqrt(np.mean(np.abs(Hm) ** 2, axis=1, keepdims=True)) * np.ones_like(freq)[None, :]
    x = (freq - freq.mean()) / (np.ptp(freq) / 2)
    cal = 0.02
    ch = [Channel(f"a{i}", 30.0 * i, "radial", "acceleration", "ring") for i in range(8)]
    out = []
    for rid, angle, dl in (("soft", 0.0, 0.0), ("hard", hard_angle, level_change)):
        fw = sum(0.003 * (rng.normal() + 1j * rng.normal()) / np.sqrt(2) * x**j for j in range(4)) / 2
        noise = sigma * (rng.normal(size=Hm.shape) + 1j * rng.normal(size=Hm.shape))
        H = (1 + cal + fw + dl)[None, :] * Hm + noise
        out.append(SimpleNamespace(run_id=rid, freq=freq, H=H, sigma=sigma, sigma_channel=None, channels=ch,
                                   exp_tau_s=None, hits=2, noise=NoiseModel(sigma, np.inf, "known"),
                                   condition={"support": "free", "excitation_level": 200.0 if rid == "soft" else 1500.0},
                                   exc_angle_deg=angle, exc_direction="radial", exc_frame="ring"))
    return out, Hm


def _chi2(runs, Hm, tied: bool) -> tuple[float, int]:
    tie = N.GainTie(runs) if tied else None
    chi2, rows = 0.0, 0
    for o in runs:
        r, _p, _g, prior = N.whitened_residual(o, Hm, tie=tie)
        chi2 += float(np.sum(np.abs(r) ** 2) + np.sum(prior**2))
        rows += 2 * r.size + prior.size
    return chi2, rows


def test_tie_costs_a_null_what_a_correct_prior_costs():
    for seed in range(3):
        runs, Hm = _runs(seed=seed)
        c0, n0 = _chi2(runs, Hm, tied=False)
        c1, n1 = _chi2(runs, Hm, tied=True)
        assert n1 == n0
        assert -1e-6 * c0 < c1 - c0 < min(40.0, 0.01 * n0)


def test_a_common_level_change_is_no_longer_absorbed():
    runs, Hm = _runs(seed=1)
    base_free, _ = _chi2(runs, Hm, tied=False)
    base_tied, _ = _chi2(runs, Hm, tied=True)
    runs, Hm = _runs(level_change=0.03, seed=1)
    assert _chi2(runs, Hm, tied=False)[0] - base_free < 3.0
    assert _chi2(runs, Hm, tied=True)[0] - base_tied > 20.0


def test_only_runs_of_one_hammer_point_are_tied():
    runs, Hm = _runs(level_change=0.03, seed=1, hard_angle=90.0)
    assert N.GainTie(runs).group == {}
    assert _chi2(runs, Hm, tied=True) == _chi2(runs, Hm, tied=False)
    runs, _ = _runs()
    assert set(N.GainTie(runs).group) == {"soft", "hard"}


def test_tie_carries_the_reference_cubic_to_other_lines():
    """Runs select their own lines (the engine picks lines near each run's peaks): the reference's
    cubic in its variable must be the same function of frequency in the later run's variable (an exact
    re-expansion: 1e-12 of the gain), and a 3 % level change is still not absorbed there."""
    runs, Hm = _runs(level_change=0.03, seed=1)
    soft, hard = runs
    sub = (hard.freq > 30.0) & (hard.freq < 180.0)
    hard.freq, hard.H, hard.sigma = hard.freq[sub], hard.H[:, sub], hard.sigma[:, sub]
    tie = N.GainTie(runs)
    N.whitened_residual(soft, Hm, tie=tie)
    _, _, x, _ = tie._ref[tie.group["soft"]]
    mu, _cov = tie.prior(hard, hard.freq)
    xs, xh = N._unit(soft.freq), N._unit(hard.freq)
    c_s = x[0:8:2] + 1j * x[1:8:2]
    c_h = mu[0:8:2] + 1j * mu[1:8:2]
    g_ref = np.polynomial.polynomial.polyval(np.interp(hard.freq, soft.freq, xs), c_s)
    assert np.max(np.abs(np.polynomial.polynomial.polyval(xh, c_h) - g_ref)) < 1e-12 * np.max(np.abs(g_ref))
    free = sum(float(np.sum(np.abs(r) ** 2) + np.sum(p**2)) for r, _, _, p in
               (N.whitened_residual(o, Hm[:, sub] if o is hard else Hm) for o in runs))
    tie = N.GainTie(runs)
    tied = sum(float(np.sum(np.abs(r) ** 2) + np.sum(p**2)) for r, _, _, p in
               (N.whitened_residual(o, Hm[:, sub] if o is hard else Hm, tie=tie) for o in runs))
    assert tied - free > 20.0
