"""The modal-table acceptance's two structural rules (mew.diagnose.calibration, module doc):

* a candidate the fit rows do not determine is refused whatever its held-out drop (its profiled
  information per factor-e move, ``MIN_TERM_INFORMATION``): a table of one hinge count with six
  frequencies has 3 fit rows, fitted exactly by k_r, k_v and EI, so ``hub_mass`` has information 0
  there; a loss factor on four hinge counts is determined, a light hub there is not;
* replicate tables hold out the upper row of a listed doublet, as the loader does with the measured
  table: under the null the held-out row of a degenerate pair is the larger of two draws, mean
  whitened residual +1/sqrt(pi) = +0.564, the fit row -0.564 (both nulls, the replicate tables and the
  linearised bootstrap's noise).
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from mew.diagnose.calibration import (
    MIN_TERM_INFORMATION,
    TableNull,
    replicate_tables,
    simulate_tables,
    table_blind_to_local_defects,
)
from mew.diagnose.data import load_observations
from mew.diagnose.engine import _spec_from
from mew.diagnose.fit import residuals
from mew.diagnose.hypotheses import baseline_free, library
from mew.diagnose.synth import baseline_params, perturbed_params
from mew.io import read_recording


def _doc(hinges: tuple[int, ...], zeta: bool, rows_per_n: int = 1) -> dict:
    runs = [{"id": f"free_{N}", "condition": {"hinges": N, "support": "free", "load_n": 0.0, "speed_kmh": 0.0},
             "modes": [{"n": n, "f_hz": 1.0, **({"zeta": 0.05} if zeta else {})}
                       for n in range(1, 7) for _ in range(rows_per_n)]} for N in hinges]
    return {"schema": "mew.recording/1", "description": "tables",
            "sensors": [{"name": "table", "node": 1, "dir": 1, "angle_deg": 0.0, "direction": "radial",
                         "quantity": "acceleration", "unit": "m/s^2"}], "runs": runs}


def _obs(tmp_path: Path, doc: dict, seed: int):
    rng = np.random.default_rng(seed)
    base = _spec_from(None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p, _ = perturbed_params(baseline_params(base.params.hinges), rng)
    truth = replace(base, params=p)
    rec = simulate_tables(doc, truth, rng, tmp_path / f"rec{seed}")
    return truth, load_observations(read_recording(rec), (5.0, 250.0))


def _candidate(truth, obs, name: str, **values: float):
    hyp = next(h for h in library(truth, obs) if h.name == name)
    s = hyp.apply(truth)
    return replace(s, params=replace(s.params, **values)), [*baseline_free(truth), *hyp.free]


def test_a_term_the_fit_rows_do_not_determine_is_refused(tmp_path):
    warnings.simplefilter("ignore")
    truth, obs = _obs(tmp_path, _doc((12,), zeta=False), 21)
    assert int(np.sum(~TableNull(truth, baseline_free(truth), obs, n_boot=50).held)) == 3  # 3 fit rows
    null = TableNull(truth, baseline_free(truth), obs, n_boot=500)
    cand, free = _candidate(truth, obs, "hub_mass", hub_mass=2000.0)
    out = null.drop_pvalue(cand, free, 50.0)  # any drop, however large
    # 3 fit rows, 3 stiffnesses of full rank: the hub's column is in their span (information 0 to
    # round-off: 1e-6 of the stiffnesses' singular values, which are >= 10)
    assert max(out["term_information"]) < 1e-4
    assert out["determined"] is False and out["p_boot"] == 1.0


def test_determined_and_undetermined_terms_on_four_hinge_counts(tmp_path):
    """On four hinge counts with f and zeta of n = 1..6 (fit rows n = 1, 3, 5): a loss factor of 0.05
    changes every damping ratio in a way c_r, c_v cannot (information > 3: accepted on its drop), while
    even a 20 kg hub, which raises n = 1 from 23 to 59 Hz, moves the fit rows (n = 1 only) along a
    direction k_r, k_v and EI take up on n = 1, 3, 5 (information < 1): not determined, refused."""
    warnings.simplefilter("ignore")
    truth, obs = _obs(tmp_path, _doc((6, 9, 12, 18), zeta=True), 22)
    null = TableNull(truth, baseline_free(truth), obs, n_boot=500)
    cand, free = _candidate(truth, obs, "hysteretic_damping", eta=0.05)
    out = null.drop_pvalue(cand, free, 50.0)
    assert max(out["term_information"]) > 3 * MIN_TERM_INFORMATION  # measured 7.2
    assert out["determined"] is True and out["p_boot"] < 0.01
    cand, free = _candidate(truth, obs, "hub_mass", hub_mass=20.0)
    out = null.drop_pvalue(cand, free, 50.0)
    assert max(out["term_information"]) < MIN_TERM_INFORMATION
    assert out["determined"] is False and out["p_boot"] == 1.0


def test_replicates_hold_out_the_upper_row_of_a_doublet(tmp_path):
    warnings.simplefilter("ignore")
    truth, obs = _obs(tmp_path, _doc((12,), zeta=True, rows_per_n=2), 23)
    o = obs.modal[0]
    # the loader held out the upper measured row of each n
    for n in range(1, 7):
        lo, hi = sorted((r for r in o.rows if r.n == n), key=lambda r: r.f_hz)
        assert not lo.heldout and hi.heldout
    rng = np.random.default_rng(4)
    is_f = np.concatenate([[True, False] for _ in o.rows])  # f then zeta per row
    held = np.concatenate([[r.heldout, r.heldout] for r in o.rows])
    R = np.array([residuals(truth, replicate_tables(truth, obs, rng), "all")[0] for _ in range(300)])
    # 300 x 6 pairs = 1800 values per mean; the std of one order statistic is 0.826: SE 0.019, 5 SE = 0.1
    e_max = 1 / np.sqrt(np.pi)
    assert abs(R[:, is_f & held].mean() - e_max) < 0.1
    assert abs(R[:, is_f & ~held].mean() + e_max) < 0.1
    # damping ratios follow their rows: held and fit alike (both carry the whitening's -sigma_zeta bias)
    assert abs(R[:, ~is_f & held].mean() - R[:, ~is_f & ~held].mean()) < 0.1
    # the linearised bootstrap's noise has the same order statistics (2000 replicates: SE 0.004)
    E = TableNull(truth, baseline_free(truth), obs, n_boot=2000).E
    assert abs(E[is_f & held].mean() - e_max) < 0.03
    assert abs(E[is_f & ~held].mean() + e_max) < 0.03


def test_one_mode_per_harmonic_cannot_show_a_local_defect(tmp_path):
    """The diagnosis says (cannot_tell_apart) that a table of one mode per n cannot tell a local defect
    from a uniform change (tests/test_defect_pair_mean.py), and does not say it of a table of doublets."""
    warnings.simplefilter("ignore")
    _, one = _obs(tmp_path, _doc((6, 12), zeta=True), 24)
    _, pairs = _obs(tmp_path, _doc((12,), zeta=True, rows_per_n=2), 25)
    lines = table_blind_to_local_defects(one)
    assert len(lines) == 1 and "local defect" in lines[0] and "uniform" in lines[0]
    assert table_blind_to_local_defects(pairs) == []


def test_without_linearised_spread_the_nonlinear_drops_set_a_chi2_tail(tmp_path):
    """A candidate whose linearised drops are all negative (fitted far from the null: the paper's
    tread_damping) is judged at the Bonferroni level by its nonlinear replicate drops as s chi2_k,
    s = RMS(drops) / RMS(chi2_k) = RMS / sqrt(k^2 + 2k): 19 drops of 2 with k = 2 give s = 1/sqrt(2),
    so an observed drop of 10 has p = exp(-10 / s / 2) = 8.5e-4 (accepted at alpha_lin 0.01, refused at
    5e-4) and a drop of 5, which beats all 19 replicate drops, p = 0.029: refused at 0.01."""
    from scipy.stats import chi2

    warnings.simplefilter("ignore")
    truth, obs = _obs(tmp_path, _doc((12,), zeta=True), 26)
    null = TableNull(truth, baseline_free(truth), obs, n_boot=100, refit=lambda o: 10.0)
    null.linear_drop = lambda rep, lin: -5.0  # no positive linearised drop
    lin = (None, None, np.full(100, -5.0), 2)
    s = np.sqrt(4.0 / 8.0)
    a = null.nonlinear_check(10.0, lambda o: 8.0, lin=lin, alpha_lin=0.01)
    assert abs(a["nonlinear_scale_chi2"] - s) < 1e-12
    assert abs(a["p_scaled"] - chi2.sf(10.0 / s, 2)) < 1e-15 and a["accepted"]
    assert not null.nonlinear_check(10.0, lambda o: 8.0, lin=lin, alpha_lin=0.0005)["accepted"]
    b = null.nonlinear_check(5.0, lambda o: 8.0, lin=lin, alpha_lin=0.01)
    assert b["p_nonlinear"] == 0.05 and not b["accepted"]  # beats all 19, not the tail
