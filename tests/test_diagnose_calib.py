"""The calibrated acceptance and adequacy rules (mew.diagnose.calibration)."""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

from mew.diagnose.calibration import FRF_RULES, TableNull, data_type, simulate_tables
from mew.diagnose.data import load_observations
from mew.diagnose.engine import _spec_from, diagnose
from mew.diagnose.evaluate import model_modes
from mew.diagnose.fit import FreeParam, fast_modes, fit, score
from mew.diagnose.hypotheses import baseline_free
from mew.diagnose.synth import baseline_params, perturbed_params
from mew.io import read_recording

PAPER = Path(__file__).resolve().parents[1] / "mew" / "data" / "paper"


def _layout() -> dict:
    """Two free-suspension tables (6 and 18 hinges), f and zeta of n = 1..6: 24 numbers."""
    runs = [{"id": f"free_{N}", "condition": {"hinges": N, "support": "free", "load_n": 0.0, "speed_kmh": 0.0},
             "modes": [{"n": n, "f_hz": 1.0, "zeta": 0.05} for n in range(1, 7)]} for N in (6, 18)]
    return {"schema": "mew.recording/1", "description": "null tables",
            "sensors": [{"name": "table", "node": 1, "dir": 1, "angle_deg": 0.0, "direction": "radial",
                         "quantity": "acceleration", "unit": "m/s^2"}], "runs": runs}


def _null_table(tmp_path: Path, seed: int):
    rng = np.random.default_rng(seed)
    base = _spec_from(None)
    p, _ = perturbed_params(baseline_params(base.params.hinges), rng)
    rec = simulate_tables(_layout(), replace(base, params=p), rng, tmp_path / f"rec{seed}")
    return load_observations(read_recording(rec), (5.0, 250.0))


def test_fast_modes_equal_model_modes():
    """The vectorised labelling gives the same modes (f, zeta, n, hub or not) as mew.modes, to 1e-9."""
    s0 = _spec_from(None)
    cases = [(s0, {"hinges": 12, "support": "free"}),
             (replace(s0.with_physics(add=("hysteretic_damping",)), params=replace(s0.params, eta=0.05)),
              {"hinges": 9, "support": "free"}),
             (replace(s0.with_physics(add=("hub_mass",)), hub_dofs=("x", "z"), params=replace(s0.params, hub_mass=5.0)),
              {"hinges": 12, "support": "free"}),
             (s0.with_physics(add=("ground_contact",)), {"hinges": 12, "support": "ground", "load_n": 3000.0})]
    for spec, cond in cases:
        a, b = model_modes(spec, cond, 400.0), fast_modes(spec, cond, 400.0)
        assert [(m.n, m.kind == "hub") for m in a] == [(m.n, m.kind == "hub") for m in b]
        assert np.allclose([m.f_hz for m in a], [m.f_hz for m in b], rtol=1e-9)
        assert np.allclose([m.zeta for m in a], [m.zeta for m in b], rtol=1e-9)


def test_table_bootstrap_pvalues_calibrated(tmp_path):
    """On null tables (the baseline's own form, 3 % parameter error, the assumed scatter) the bootstrap
    p-value of a candidate's held-out drop, the candidate refitted NONLINEARLY as in the engine, is
    uniform: the share below 0.25 over 24 seeds must lie in the two-sided 99.5 % binomial band of
    Bin(24, 0.25) ([1, 12]); a miscalibrated null (e.g. ignoring the refit's parameter error in the
    held-out rows, which makes p too small) puts it above. Also the adequacy flag (bootstrap 99 %
    quantile): at most 3 of 24 nulls flagged (P(X >= 4 | 24, 0.01) = 1e-4; at the 5 % the issue
    allows, P(X >= 4) = 0.03)."""
    warnings.simplefilter("ignore")
    n_seeds, q = 24, 0.25
    hyp = FreeParam("eta", 1e-4, 0.3, x0=0.01)
    small, flagged = 0, 0
    for seed in range(n_seeds):
        obs = _null_table(tmp_path, 500 + seed)
        assert data_type(obs) == "modal_table"
        s0 = _spec_from(None)
        free = baseline_free(s0)
        base = fit(s0, free, obs, part="fit", max_nfev=12)
        bh = score(base.spec, obs, "heldout")
        cs = s0.with_physics(add=("ring_loss",))
        cfree = [*free, FreeParam("eta_ring", hyp.lo, hyp.hi, x0=hyp.x0)]
        cand = fit(cs, cfree, obs, part="fit", max_nfev=12)
        ch = score(cand.spec, obs, "heldout")
        null = TableNull(base.spec, free, obs, n_boot=4000)
        p = null.drop_pvalue(cand.spec, cfree, bh["chi2"] - ch["chi2"])["p_boot"]
        small += p < q
        flagged += bh["chi2"] > null.adequacy_threshold(0.01)
    lo, hi = binom.ppf(0.0025, n_seeds, q), binom.ppf(0.9975, n_seeds, q)
    assert lo <= small <= hi, (small, lo, hi)
    assert flagged <= 3


def test_frf_rules_per_data_type():
    """Every FRF data type has its rule; the adequacy allowance never loosens below the plain band."""
    assert set(FRF_RULES) == {"time_history", "frf"}
    for r in FRF_RULES.values():
        assert r.adequacy_scale >= 1.0 and r.bic_min >= 0 and 0 <= r.min_rel_drop < 1 and r.source


@pytest.fixture(scope="module")
def paper_doc(tmp_path_factory):
    return diagnose(PAPER, plots=False)


def test_paper_accepted_terms(paper_doc):
    """The paper's tables: viscous damping that does not scale with the hinge count (``tread_damping``)
    is accepted by the bootstrap rule (p below 0.01 / candidates), held-out error 0.172 -> 0.028, ahead
    of hysteretic damping (0.077) and mass-proportional damping (0.069), which were accepted before it
    existed (this test asserted ``hysteretic_damping`` until then: changed deliberately). The model stays
    unexplained: Table 4 falls faster with the hinge count at n >= 4 than any damping whose coefficient
    does not fall with it can (test_table4_falls_faster_than_any_hinge_independent_damping), and the
    hinges' own radial damping goes to its lower bound."""
    d = paper_doc
    assert d["verdict"]["physics"] == ["tread_damping"]
    by = {f["physics"]: f for f in d["findings"]}
    td = by["tread_damping"]
    n = len([f for f in d["findings"] if "+" not in f["physics"] and f["score"].get("k") is not None])
    assert td["score"]["rule"] == "bootstrap" and td["score"]["p_value"] < 0.01 / n
    assert td["heldout_error_after"] < 0.3 * td["heldout_error_before"]
    assert td["score"]["heldout_chi2_drop"] > 10 * td["score"]["null_drop_q99"]
    for other in ("hysteretic_damping", "mass_damping", "hinge_loss", "ring_loss"):
        assert not by[other]["accepted"]
        assert by[other]["score"]["heldout_chi2_drop"] < 0.8 * td["score"]["heldout_chi2_drop"], other
    # the terms that do not change a free or loaded table stay out
    for f in d["findings"]:
        if f["physics"] in ("hub_mass", "ground_contact", "pretension"):
            assert not f["accepted"]
    fp = d["verdict"]["final_parameters"]
    assert fp["c_tread_r"] > 10 * fp["c_r"] > 0  # the radial damping is not the hinges'
    assert d["verdict"]["unexplained"] is True
    assert "bootstrap" in d["verdict"]["adequacy"]["rule"]


def test_viscous_hypotheses_need_two_hinge_counts(tmp_path):
    """tread_damping / mass_damping are offered only when damping is observed at two or more hinge
    counts (at one they are the baseline's own c_r, c_v again)."""
    import json

    from mew.diagnose.data import read_recording_tolerant
    from mew.diagnose.hypotheses import library

    s0 = _spec_from(None)
    names = {h.name for h in library(s0, load_observations(read_recording_tolerant(PAPER), (5.0, 250.0)))}
    assert {"tread_damping", "mass_damping"} <= names
    doc = json.loads((PAPER / "recording.json").read_text())
    doc["runs"] = [r for r in doc["runs"] if r["condition"]["hinges"] == 12]
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / "recording.json").write_text(json.dumps(doc))
    names = {h.name for h in library(s0, load_observations(read_recording_tolerant(tmp_path / "one"), (5.0, 250.0)))}
    assert not {"tread_damping", "mass_damping"} & names and "hysteretic_damping" in names


def test_table4_falls_faster_than_any_hinge_independent_damping():
    """Why no term explains all of Table 4: a viscous damping whose coefficient does not fall with the
    hinge count gives zeta_n(6) / zeta_n(18) <= sqrt(k_n(18) / k_n(6)), a loss factor independent of
    the count <= k_n(18) / k_n(6) (Eq. 10 stiffness, mew/terms/viscous.py). At n = 1, 2 Table 4 sits at
    the viscous bound within 1 % (1.747 vs 1.732, 1.732 vs 1.711: damping independent of the hinges);
    at n = 5, 6 it is above both bounds by more than the table's 10 % scatter can make a ratio move
    (2.00 and 2.07 against 1.67 and 1.38: sqrt(2) x 10 % = 14 %)."""
    from mew.damping import TABLE4_ZETA_PCT
    from mew.params import paper_free_k_m

    n = np.arange(1, 7, dtype=float)
    ratio = np.array(TABLE4_ZETA_PCT[6]) / np.array(TABLE4_ZETA_PCT[18])
    kr = paper_free_k_m(18, n)[0] / paper_free_k_m(6, n)[0]
    assert np.allclose(ratio[:2], np.sqrt(kr[:2]), rtol=0.015)
    assert np.all(ratio[4:] > 1.14 * np.maximum(kr[4:], np.sqrt(kr[4:])))


def _table4_fit(per_hinge: bool, physics: tuple[str, ...] = (), loss: str | None = None) -> float:
    """chi2 of the 24 Table 4 damping ratios (10 % scatter) of the REF wheel with viscous c_r, c_v
    fitted (scaled with the hinge count as the library does, or the same for every count) and
    optionally one loss factor ``loss`` of the term in ``physics``."""
    import json

    from scipy.optimize import least_squares

    from mew.diagnose.evaluate import ModelSpec

    doc = json.loads((PAPER / "recording.json").read_text())
    tab = {r["condition"]["hinges"]: np.array([m["zeta"] for m in r["modes"]])
           for r in doc["runs"] if r["condition"]["support"] == "free"}
    s0 = _spec_from(None)
    p12 = s0.params
    cr0, cv0 = p12.damping()

    def resid(x):
        out = []
        for N, z in tab.items():
            s = N / 12 if per_hinge else 1.0
            p = replace(p12.with_hinges(N), c_r=float(np.exp(x[0])) * s, c_v=x[1] * 1000 * s)
            if loss:
                p = replace(p, **{loss: float(np.exp(x[2]))})
            ms = [m for m in fast_modes(ModelSpec(p, (*s0.physics, *physics), s0.options),
                                        {"hinges": N, "support": "free"}, 400.0) if m.kind != "hub"]
            zm = np.array([min((m for m in ms if m.n == n), key=lambda m: m.f_hz).zeta for n in range(1, 7)])
            out.append((zm - z) / (0.1 * z))
        return np.concatenate(out)

    x0 = [np.log(cr0), cv0 / 1000] + ([np.log(0.02)] if loss else [])
    lb = [-np.inf, -np.inf] + ([np.log(1e-4)] if loss else [])
    ub = [np.inf, np.inf] + ([np.log(0.5)] if loss else [])
    sol = least_squares(resid, np.array(x0, float), bounds=(lb, ub), max_nfev=200)
    return float(np.sum(sol.fun ** 2))


def test_table4_trend_is_damping_that_does_not_scale_with_hinges():
    """Table 4's damping falls with n AND with the hinge count N (6 -> 18 hinges: zeta(n=1) 0.069 ->
    0.039). Viscous damping scaled per hinge (c ~ N, the library's with_hinges) gives zeta ~ N / omega,
    rising with N; a hinge loss rises with N too (foundation share of the strain energy), a ring loss
    rises with n, a loss factor is flat. A viscous c_r, c_v the SAME for every hinge count gives
    zeta ~ c / (2 rho A omega), falling with both: measured chi2 48.6 against 481 (per hinge), 323
    (+ hinge_loss), 198 (+ hysteretic) on 24 values. Asserted: the common viscous law is at least 4x
    better than every per-hinge variant (2 vs 2-3 parameters)."""
    common = _table4_fit(per_hinge=False)
    for physics, loss in (((), None), (("hinge_loss",), "eta_hinge"), (("hysteretic_damping",), "eta")):
        assert 4 * common < _table4_fit(per_hinge=True, physics=physics, loss=loss), (physics, common)
    # and it is not yet the noise (chi2 48.6 on 22 dof, p ~ 1e-3): a trend the report keeps unexplained
    assert 30 < common < 80
