"""slack_hinges in free runs hit at different levels (mew.diagnose.slack: the equivalent linearisation
shared with the synthetic truth), a heavy free hub, text excitation levels."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mew.diagnose import slack as L
from mew.diagnose import synth as S
from mew.diagnose.data import excitation_level
from mew.diagnose.engine import diagnose
from mew.diagnose.evaluate import ModelSpec, system_frf
from mew.errors import MewInputError
from tests.test_diagnose_engine import FREE, SMEARED, _run, truth_params


def test_direct_hinge_contributions_equal_assembly_differences():
    p = S._effect_params(S.baseline_params(12), "slack_hinges", 500.0, (), 0.0)
    system = S.truth_system(p, "slack_hinges", harmonics=8)
    n = p.hinges
    for j in (0, 5):
        mask = np.ones(n, dtype=bool)
        mask[j] = False
        other = S._assemble(p, system.physics, 8, taut=mask)
        Kj, Cj = L.hinge_contributions(system)[j]
        assert np.allclose(Kj, system.mats.K - other.mats.K, rtol=0, atol=1e-9 * np.abs(Kj).max())
        assert np.allclose(Cj, system.mats.C - other.mats.C, rtol=0, atol=1e-9 * np.abs(Cj).max() + 1e-12)


def test_measured_hit_deflections_match_the_synthetic_truth():
    """The diagnosis's deflections from a recorded force equal the truth's from the half-sine."""
    p = S._effect_params(S.baseline_params(12), "slack_hinges", 500.0, (), 0.0)
    system = S.truth_system(p, "slack_hinges", harmonics=8)
    fs, n = 2048.0, 2048
    hit = S.HalfSine(-1500.0, 1.2e-3, 0.05)
    force = np.array([hit(t) for t in np.arange(n) / fs])
    hits = L.HitForces(force[None, :], fs)
    a_diag = L.peak_deflections(system, hits, 0.0, "radial", system_frf)[0]
    a_truth = S.hinge_peak_deflection(system, hit, fs, hits.n_fft)
    assert np.allclose(a_diag, a_truth, rtol=0.03, atol=0.01 * a_truth.max())


def test_slack_hinges_found_via_excitation_level(tmp_path):
    path, truth = S.make_recording(tmp_path / "rec", "slack_hinges", "milder", 7, duration=1.0, hits=2,
                                   harmonics=12, n_sensors=6)
    doc = diagnose(path.parent, plots=False, f_max=200.0)
    assert doc["verdict"]["physics"][0] == "slack_hinges"
    f = next(f for f in doc["findings"] if f["physics"] == "slack_hinges")
    t0 = truth["calibration"]["value"]
    assert f["parameters"]["hinge_pretension"] == pytest.approx(t0, rel=0.3)
    # the exact tension-only response changes the hard runs' amplitude and phase near the modes more
    # than their frequencies (mew.diagnose.slack): a shift or a response change growing with the level
    assert any("growing with excitation level" in m["signature"] for m in doc["mismatch"])
    # its two hard hits slacken differently (hit-to-hit scatter 3.1 x the level-independent noise,
    # mew.diagnose.level_noise): the hard run is whitened by that prediction, the soft run by its own scatter
    src = {n["run"]: n["source"] for n in doc["noise"]}
    assert "level-independent noise" in src["hard"] and "level-independent" not in src["soft"]


def test_heavy_hub_found(tmp_path):
    """A heavy free hub (thousands of kg: n = 1 moves by a fraction of a bandwidth) is found and weighed."""
    truth = ModelSpec(replace(truth_params(), hub_mass=2000.0), SMEARED + ("hub_mass",), hub_dofs=("x", "z"))
    doc = _run(tmp_path, truth, [("r1", FREE)], noise_rel=0.01)
    assert doc["verdict"]["physics"][0] == "hub_mass"
    f = next(f for f in doc["findings"] if f["physics"] == "hub_mass")
    assert f["parameters"]["hub_mass"] == pytest.approx(2000.0, rel=0.3)


def test_text_excitation_levels_are_ordinal():
    assert excitation_level({"excitation_level": "soft"}) < excitation_level({"excitation_level": "hard"})
    assert excitation_level({"level": "Medium"}) == 2.0
    assert excitation_level({"excitation_level": "whack"}) is None
    assert excitation_level({"excitation_level": 300}) == 300.0
    assert excitation_level({"excitation_level": "hard"}, measured=812.0) == 812.0


def test_runaway_slack_truth_is_refused_with_its_reason(tmp_path, monkeypatch):
    """A hit +20 % over the nominal one the pre-tension is sized on ran away in the harmonic truth while
    slack hinges kept their share of the smeared k_v < 0 (seed 2 at 8 sensors, 1 s, 2 hits: the hard
    run's first hit); the generator refuses such a recording with the hit, its size and the reason,
    writing nothing to diagnose. With the tangential gate (a slack hinge carries nothing) the same
    recording is generated (deliberate change: this test asserted the refusal on the default physics;
    the refusal is now asserted with the gate switched off, the physics before)."""
    from mew.diagnose import slack as L

    with monkeypatch.context() as m:
        m.setattr(L, "tangential_shares", lambda s: np.zeros(L.clasp_points(s)[0].size))
        with pytest.raises(MewInputError, match=S.NOT_GENERATED + r": hit \d of run 'hard' .* runs away in the truth"):
            S.make_recording(tmp_path / "rec", "slack_hinges", "milder", 2, n_sensors=8, duration=1.0, hits=2)
    assert not (tmp_path / "rec" / "recording.json").exists()
    path, truth = S.make_recording(tmp_path / "rec2", "slack_hinges", "milder", 2, n_sensors=8, duration=1.0, hits=2)
    assert path.exists()
