"""The nonlinear parametric bootstrap of modal-table candidates (mew.diagnose.calibration,
TableNull.nonlinear_check): replicate tables follow the tables' stated noise model, the decision is
the (1 - alpha) quantile of the replicate drops, and a real effect passes it."""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from mew.diagnose.calibration import NL_ALPHA, NL_REPLICATES, TableNull, replicate_tables, simulate_tables
from mew.diagnose.data import load_observations
from mew.diagnose.engine import _spec_from
from mew.diagnose.fit import FreeParam, fit, residuals, score
from mew.diagnose.hypotheses import baseline_free
from mew.diagnose.synth import baseline_params, perturbed_params
from mew.io import read_recording


def _layout() -> dict:
    """Two free-suspension tables (6 and 18 hinges), f and zeta of n = 1..6: 24 numbers."""
    runs = [{"id": f"free_{N}", "condition": {"hinges": N, "support": "free", "load_n": 0.0, "speed_kmh": 0.0},
             "modes": [{"n": n, "f_hz": 1.0, "zeta": 0.05} for n in range(1, 7)]} for N in (6, 18)]
    return {"schema": "mew.recording/1", "description": "tables",
            "sensors": [{"name": "table", "node": 1, "dir": 1, "angle_deg": 0.0, "direction": "radial",
                         "quantity": "acceleration", "unit": "m/s^2"}], "runs": runs}


def _tables(tmp_path: Path, seed: int, eta: float = 0.0):
    """Tables of the baseline form with 3 % parameter error (+ hysteretic damping eta when > 0)."""
    rng = np.random.default_rng(seed)
    base = _spec_from(None)
    p, _ = perturbed_params(baseline_params(base.params.hinges), rng)
    truth = replace(base, params=p)
    if eta > 0:
        truth = replace(base.with_physics(add=("hysteretic_damping",)), params=replace(p, eta=eta))
    rec = simulate_tables(_layout(), truth, rng, tmp_path / f"rec{seed}")
    return truth, load_observations(read_recording(rec), (5.0, 250.0))


def test_replicates_follow_the_stated_scatter(tmp_path):
    """The whitened residual of the null model on its own replicates is N(0, 1): over 200 replicates
    of 24 numbers (4800 values) the mean is within 4 standard errors (4 / sqrt(4800) = 0.058) of 0
    and the sum of squares within the two-sided 99.9 % chi2(4800) band (variance 0.93-1.07): a
    replicate drawn with the wrong scatter (e.g. sigma on zeta 5 % instead of 10 %: variance 0.62
    on half the rows) falls outside. Replicates are deterministic (the seed) and differ from one
    another."""
    warnings.simplefilter("ignore")
    truth, obs = _tables(tmp_path, 11)
    rng = np.random.default_rng(3)
    r = np.concatenate([residuals(truth, replicate_tables(truth, obs, rng), "all")[0] for _ in range(200)])
    assert r.size == 4800
    assert abs(r.mean()) < 4 / np.sqrt(r.size)
    ss = float(np.sum(r ** 2))
    assert chi2.ppf(0.0005, r.size) < ss < chi2.ppf(0.9995, r.size)
    a = replicate_tables(truth, obs, np.random.default_rng(5))
    b = replicate_tables(truth, obs, np.random.default_rng(5))
    assert [x.f_hz for x in a.modal[0].rows] == [x.f_hz for x in b.modal[0].rows]
    assert [x.f_hz for x in a.modal[0].rows] != [x.f_hz for x in obs.modal[0].rows]


def test_decision_is_the_replicate_quantile(tmp_path):
    """With 19 replicates and alpha 0.05 a candidate is accepted only when its drop exceeds every
    replicate drop (p = 1/20); the first replicate drop at or above it refuses it and stops (a
    candidate that finds drop 3 on every replicate is refused at an observed drop of 3 after one
    replicate and accepted at 3.01 after all 19). The null's replicate refits are shared between
    candidates (counted). The widened linearised null: scale = RMS(nonlinear) / RMS(linearised) drops
    on the same replicates, p_scaled = P(scale x linearised drop >= observed), exact counts."""
    truth, obs = _tables(tmp_path, 12)
    calls = []

    def refit_null(o):
        calls.append(1)
        return 10.0

    null = TableNull(truth, baseline_free(truth), obs, n_boot=200, refit=refit_null)
    assert NL_REPLICATES == 19 and NL_ALPHA == 0.05
    refused = null.nonlinear_check(3.0, lambda o: 7.0)
    assert not refused["accepted"] and refused["nonlinear_replicates"] == 1
    ok = null.nonlinear_check(3.01, lambda o: 7.0)
    assert ok["accepted"] and ok["nonlinear_replicates"] == 19 and abs(ok["p_nonlinear"] - 0.05) < 1e-12
    assert len(calls) == 19  # 1 + 18 more: the first replicate's null refit reused
    # a candidate whose fit fails on a replicate (inf chi2) does not count as beating the observation
    assert null.nonlinear_check(0.5, lambda o: float("inf"))["accepted"]
    # the widened linearised null: nonlinear drops 2 where the linearised ones are 1 on the same
    # replicates -> scale 2; linearised null drops uniform on [0, 3]: p_scaled = P(2 x >= observed)
    null.linear_drop = lambda rep, lin: 1.0
    lin = (None, None, np.linspace(0.0, 3.0, 1000))
    wide = null.nonlinear_check(5.0, lambda o: 8.0, lin=lin, alpha_lin=0.01)
    assert abs(wide["nonlinear_scale"] - 2.0) < 1e-12
    assert abs(wide["p_scaled"] - (1 + np.sum(lin[2] >= 2.5)) / 1001) < 1e-12 and not wide["accepted"]
    assert null.nonlinear_check(6.5, lambda o: 8.0, lin=lin, alpha_lin=0.01)["accepted"]


def test_real_effect_passes_and_its_null_drops_are_small(tmp_path):
    """Hysteretic damping eta = 0.03 (zeta up by ~0.015 on every mode: 30-60 % of the baseline's
    ratios at 10 % table scatter) is found: refitted nonlinearly on 19 replicate tables of the
    recalibrated baseline, the baseline and baseline + eta give held-out drops all below the
    measured one (accepted at p = 0.05), and the largest null drop is below a quarter of it (the
    separation is wide, so the decision does not hang on the replicate count)."""
    warnings.simplefilter("ignore")
    _, obs = _tables(tmp_path, 7, eta=0.03)
    s0 = _spec_from(None)
    free = baseline_free(s0)
    cs = s0.with_physics(add=("hysteretic_damping",))
    cfree = [*free, FreeParam("eta", 1e-4, 0.3, x0=0.01)]

    def refit_null(o):
        return score(fit(s0, free, o, part="fit", max_nfev=12).spec, o, "heldout")["chi2"]

    def refit_cand(o):
        return score(fit(cs, cfree, o, part="fit", max_nfev=12).spec, o, "heldout")["chi2"]

    base = fit(s0, free, obs, part="fit", max_nfev=12)
    drop = score(base.spec, obs, "heldout")["chi2"] - refit_cand(obs)
    res = TableNull(base.spec, free, obs, n_boot=200, refit=refit_null).nonlinear_check(drop, refit_cand)
    assert res["accepted"] and res["nonlinear_replicates"] == NL_REPLICATES
    assert res["nonlinear_drop_max"] < 0.25 * drop
