"""The recorded force's noise marched through the tension-only clip (mew.diagnose.force_noise).

A linear model's H1 prediction does not depend on the force record; the slack term's does, since it
marches the record through the concave clip. What the record's own noise put into the prediction is
measured against the truth's noise-free force (the generator's own hits), and the diagnosis's estimate
of it (re-marching the record with another draw of the noise its pre-trigger shows) must agree with it;
it must grow steeply as the wheel slackens deeper, and refuse only an unexplained model whose spread
exceeds the noise band's room (docs/DECISIONS.md 94).
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from mew.diagnose import force_noise as FN
from mew.diagnose.slack import HitForces

DUR = 1.0


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """(obs, truth spec, truth, noise-free forces per run id): a small synth slack-hinges recording
    (6 sensors, 1 s, 3 hits per run, milder level: 1 % response noise, 0.2 % force noise)."""
    from mew.diagnose import synth as S
    from mew.diagnose.data import read_recording_tolerant
    from mew.diagnose.engine import _band, _spec_from, observations_for_fit
    from mew.diagnose.evaluate import ModelSpec
    from mew.params import WheelParams

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, truth = S.make_recording(tmp_path_factory.mktemp("rec"), "slack_hinges", "milder", 1000, duration=DUR, hits=3,
                                       n_sensors=6)
        rec = read_recording_tolerant(path)
        spec0 = _spec_from(None)
        band = _band(rec, spec0, None)

        obs = observations_for_fit(rec, spec0, band)  # the observations the diagnosis fits
    spec = ModelSpec(WheelParams.from_dict(truth["params"]), tuple(truth["physics"]), spec0.options, spec0.hub_dofs)
    clean = {o.run_id: S.noise_free_forces(truth, o.run_id, o.hits.fs, o.hits.force.shape[1], DUR) for o in obs.frf}
    return obs, spec, truth, clean


def test_force_noise_sd_from_the_pre_trigger():
    """A half-sine pulse after 0.2 s of white noise of sd 3 N: the estimate within 4 of its own
    sampling sd (1 / sqrt(2 N) relative, N ~ 400 pre-trigger samples: ~3.5 %); a noise-free force: None."""
    fs, n = 2048.0, 2048
    t = np.arange(n) / fs
    pulse = np.where((t >= 0.2) & (t < 0.2012), -1500.0 * np.sin(np.pi * (t - 0.2) / 0.0012), 0.0)
    rng = np.random.default_rng(1)
    F = pulse[None, :] + rng.normal(0.0, 3.0, (3, n))
    sd = FN.force_noise_sd(HitForces(F, fs))
    n_pre = int(0.2 * fs) - 3 * 3 - 8
    assert np.all(np.abs(sd / 3.0 - 1.0) < 4.0 / np.sqrt(2 * n_pre))
    assert FN.force_noise_sd(HitForces(np.stack([pulse] * 3), fs)) is None


def test_spread_estimates_what_a_records_noise_does(case):
    """At the truth's parameters: the estimate from the record alone (8 re-marchings of the record plus
    another draw of the noise its pre-trigger shows) against what a record's noise does (8 draws of that
    noise on the truth's noise-free force, each whitened held-out change against the noise-free
    prediction). The per-draw numbers are heavy-tailed (measured 0.02-1.2 per dof here: a draw can move a
    clasp point's slack onset), so the means of 8 have a relative sd of ~0.35 each: within a factor 3
    (~2.5 sd). The record's own single draw moved this recording by 0.045 (the benchmark cell seed 1000
    concealed 0.020 against an estimate of 0.024; seed 1001 concealed 69.4 against 57.9,
    benchmarks/slack_force_noise.py). The soft run marches nothing, so only the hard run contributes."""
    from mew.diagnose.fit import residuals

    obs, spec, _, clean = case
    est = FN.marched_noise_spread(spec, obs, draws=8)
    sds = est["force_noise_sd_n"]
    obs_clean = replace(obs, frf=[replace(o, hits=o.hits.with_marched(clean[o.run_id])) for o in obs.frf])
    rc = residuals(spec, obs_clean, "heldout")[0]
    rng = np.random.default_rng(5)
    true = []
    for _ in range(8):
        frf = [replace(o, hits=o.hits.with_marched(clean[o.run_id] + rng.normal(0.0, 1.0, clean[o.run_id].shape)
                                                   * np.asarray(sds[o.run_id])[:, None])) for o in obs.frf]
        true.append(float(np.sum((residuals(spec, replace(obs, frf=frf), "heldout")[0] - rc) ** 2) / len(rc)))
    assert est["spread"] > 0
    assert 1 / 3 < est["spread"] / np.mean(true) < 3.0
    # the pre-trigger's estimate is the generator's force noise (0.2 % of each hit's peak, 1 % sampling)
    for o in obs.frf:
        assert np.allclose(sds[o.run_id], np.std(o.hits.force - clean[o.run_id], axis=1), rtol=0.25)


def test_deeper_slackening_spreads_more_and_is_refused(case):
    """Lower pre-tension, deeper slackening (the clipped share up several fold): the spread grows by
    more than 10x; an unexplained model is refused only when its spread exceeds the band's room; an
    adequate one never is; a taut wheel (T0 far above every pull) has no spread at all (linear: the
    prediction does not depend on the force record)."""
    obs, spec, truth, _ = case
    T0 = truth["params"]["hinge_pretension"]

    def at(t0):
        return replace(spec, params=replace(spec.params, hinge_pretension=t0))

    mild, deep, taut = at(T0), at(0.75 * T0), at(5.0 * T0)
    sh_mild = max(s for r in FN.clipped_impulse_shares(mild, obs) for s in r["share"])
    sh_deep = max(s for r in FN.clipped_impulse_shares(deep, obs) for s in r["share"])
    assert sh_deep > 3 * sh_mild
    s_mild = FN.marched_noise_spread(mild, obs, draws=2)["spread"]
    s_deep = FN.marched_noise_spread(deep, obs, draws=2)["spread"]
    assert s_deep > 10 * s_mild
    assert FN.marched_noise_spread(taut, obs, draws=2)["spread"] < 1e-20
    room = np.sqrt(s_mild * s_deep)  # a band edge 1 + room between the two spreads
    adq = {"unexplained": True, "band": [0.9, 1.0 + room], "chi2_per_dof": 2.0 + room}
    got = FN.near_runaway(deep, obs, adq, draws=2)
    assert got["refused"] and got["force_noise_chi2_per_dof"] == s_deep  # the same draws (seeded)
    assert not FN.near_runaway(mild, obs, adq, draws=2)["refused"]
    no = FN.near_runaway(deep, obs, dict(adq, unexplained=False))
    assert not no["refused"] and no["force_noise_chi2_per_dof"] is None  # not even computed


def test_report_warns_only_when_refused():
    """report.md's verdict warning: present for a refused model (an infinite spread, written as null in
    diagnosis.json, read as a runaway), absent otherwise."""
    from mew.diagnose.report import _near_runaway

    nr = {"refused": True, "after": "slack_hinges", "force_noise_chi2_per_dof": None, "allowance": 0.11,
          "largest_clipped_impulse_share": 14.3}
    text = " ".join(_near_runaway(nr))
    assert "cannot be trusted" in text and "ran away" in text and "14.3" in text
    assert _near_runaway(dict(nr, refused=False)) == [] and _near_runaway(None) == []
