"""The simulated null modal tables of benchmarks/dtypes.py: what the FE truth adds, and the scatter's
independence across layouts (docs/DECISIONS.md, the entry on FE seed 30013).

Three of the five FE null tables flagged ``unexplained`` in results/dtypes_tables_fresh.json were one
truth (seed 30013) on three layouts. Two facts decide why, and both are asserted here:

* the FE ring's modes of a free wheel (smeared foundation, 36 curved-beam elements) are the harmonic
  model's at the same parameters to ~5e-6 relative (n = 1..6), i.e. 5e-4 of the tables' 1 % scatter:
  no model-form error there for an adequacy allowance to carry;
* the scatter continued the truth's random stream, so every layout of one seed drew the same standard
  normals onto its rows: seed 30013's ninth draw (+3.02) sat on a fit row of each flagged table. Each
  table's scatter now has its own stream (``scatter_rng``): layouts of one truth are independent.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np

from benchmarks import dtypes as D
from mew.diagnose.data import TABLE_SIGMA_F_REL, TABLE_SIGMA_ZETA_REL

SEED = 30013


def _whitened_draws(task: dict) -> np.ndarray:
    """The standard normals of a table's scatter, recovered from its rows and the truth's modes."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        modes = D.table_modes(task)[0]
        doc, _ = D.table_doc(task)
    e = []
    for run in doc["runs"]:
        ms = modes[run["condition"]["hinges"]]
        for row in run["modes"]:
            f, z = ms[row["n"]][0]
            if row.get("f_hz") is not None:
                e.append((row["f_hz"] / f - 1.0) / TABLE_SIGMA_F_REL)
            if row.get("zeta") is not None:
                e.append((row["zeta"] / z - 1.0) / TABLE_SIGMA_ZETA_REL)
    return np.asarray(e)


def test_fe_free_table_truth_is_the_harmonic_model():
    """FE seed 30013's 12-hinge free modes against the harmonic model's at the same parameters: f and
    zeta within 1e-4 relative (measured 5e-6 on f, 3e-6 on zeta), 0.01 of the 1 % scatter: the
    flags were not model-form error (a real model-form gap of one scatter sigma, 1e-2, fails this)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base, p, _ = D._truth_params(SEED, "fe")
        fe = D._fe_modes(p, 12, None, 0.0, 0.0)
        harm = D._synth_modes(replace(base, params=p), 12)
    for n in range(1, 7):
        (f_fe, z_fe), (f_h, z_h) = fe[n][0], harm[n][0]
        assert abs(f_fe / f_h - 1.0) < 1e-4, (n, f_fe, f_h)
        assert abs(z_fe / z_h - 1.0) < 1e-4, (n, z_fe, z_h)


def test_scatter_independent_across_layouts_of_one_truth():
    """Two layouts of one FE truth with 24 rows each (frequencies only, damping only): the same truth,
    but their whitened scatter draws are uncorrelated (|r| < 0.5: 2.4 sigma of r under independence
    with 24 pairs; before the fix they were the same draws, r = 1) and each has the stated scatter
    (sample std within 0.6-1.5: the 99.9 % range of a chi with 24 dof is ~0.6-1.45)."""
    a = _whitened_draws({"generator": "fe", "layout": "free4_f", "effect": None, "seed": SEED})
    b = _whitened_draws({"generator": "fe", "layout": "free4_zeta", "effect": None, "seed": SEED})
    assert a.size == b.size == 24
    r = float(np.corrcoef(a, b)[0, 1])
    assert abs(r) < 0.5, r
    for e in (a, b):
        assert 0.6 < float(np.std(e)) < 1.5, np.std(e)
    # one task is reproducible (the same stream each time)
    again = _whitened_draws({"generator": "fe", "layout": "free4_f", "effect": None, "seed": SEED})
    assert np.array_equal(a, again)


def test_adequacy_threshold_widened_only_upwards_and_only_where_it_would_flag(tmp_path):
    """TableNull.adequacy_threshold with a refit: a measured held-out chi2 below the linearised 99 %
    point is judged by it with no refit run; above it, the threshold is s times it, s = RMS ratio of
    the refitted to the linearised held-out chi2 on the same 19 replicates (a refit giving exactly
    twice the linearised chi2 on every replicate -> s = 2 to 1e-12), never below 1 (a refit giving
    half leaves the linearised threshold); the p-value follows the widened null."""
    from mew.diagnose.calibration import NL_REPLICATES, TableNull, _heldout_chi2, simulate_tables
    from mew.diagnose.data import load_observations
    from mew.diagnose.engine import _spec_from
    from mew.diagnose.fit import residuals
    from mew.diagnose.hypotheses import baseline_free
    from mew.io import read_recording

    runs = [{"id": f"free_{N}", "condition": {"hinges": N, "support": "free", "load_n": 0.0, "speed_kmh": 0.0},
             "modes": [{"n": n, "f_hz": 1.0, "zeta": 0.05} for n in range(1, 7)]} for N in (6, 18)]
    layout = {"schema": "mew.recording/1", "description": "tables",
              "sensors": [{"name": "table", "node": 1, "dir": 1, "angle_deg": 0.0, "direction": "radial",
                           "quantity": "acceleration", "unit": "m/s^2"}], "runs": runs}
    truth = _spec_from(None)
    rec = simulate_tables(layout, truth, np.random.default_rng(7), tmp_path / "rec")
    obs = load_observations(read_recording(rec), (5.0, 250.0))
    calls = []

    def make(factor):
        def refit(o):
            calls.append(1)
            e, _, _ = residuals(truth, o, "all")
            return factor * float(_heldout_chi2(np.zeros(len(e)), null.J, e[:, None], null.held)[0][0])
        return refit

    null = TableNull(truth, baseline_free(truth), obs, n_boot=2000, refit=make(2.0))
    q = float(np.quantile(null.null_held, 0.99))
    assert null.adequacy_threshold(0.01, 0.9 * q) == q and not calls
    wide = null.adequacy_threshold(0.01, 1.5 * q)
    assert len(calls) == NL_REPLICATES
    assert abs(null.adequacy_scale - 2.0) < 1e-12 and abs(wide - 2.0 * q) < 1e-9 * q
    assert null.heldout_pvalue(1.5 * q) > 0.01  # inside the widened null's 99 %
    narrow = TableNull(truth, baseline_free(truth), obs, n_boot=2000, refit=None)
    narrow.refit = make(0.5)
    null = narrow
    assert null.adequacy_threshold(0.01, 1.5 * q) == float(np.quantile(null.null_held, 0.99))
    assert null.adequacy_scale == 1.0
