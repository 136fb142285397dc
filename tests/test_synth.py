"""Synthetic recordings (mew.diagnose.synth): read-back, calibration, reproducibility, exactness."""

from __future__ import annotations

import numpy as np
import pytest

from mew.diagnose import synth as S
from mew.io import estimate_frf, load_run, read_recording
from mew.linear import PointForce, PointResponse
from mew.params import WheelParams
from mew.simulate import HalfSine, simulate

FAST = {"duration": 1.5, "hits": 2, "harmonics": 12}


@pytest.fixture(scope="module")
def truth_params() -> WheelParams:
    return S.perturbed_params(S.baseline_params(12), np.random.default_rng(5))[0]


def test_recording_reads_back(tmp_path):
    path, truth = S.make_recording(tmp_path / "rec", "discrete_hinges", "milder", 1, **FAST)
    rec = read_recording(path.parent)
    assert [r.id for r in rec.runs] == ["soft", "hard"]
    assert len(rec.sensors) == 10
    angles = [s.angle_deg for s in rec.sensors]
    assert angles == list(S.DEFAULT_ANGLES_10)
    assert len(set(np.round(np.diff(angles), 3))) > 3  # not a uniform layout
    td = load_run(rec, "hard")
    assert td.fs == 2048.0 and td.force.shape == (2, 3072) and td.n_hits == 2
    assert set(td.responses) == {s.name for s in rec.sensors}
    # the hammer pushes inward (radial outward +): negative force; the anti-alias filter keeps the
    # impulse of the half-sine, 2 A T / pi
    k = int(0.05 * td.fs)  # the hits start at 50 ms; sum over +-20 samples (force noise elsewhere)
    impulse = td.force[:, k - 20 : k + 20].sum(axis=1) / td.fs
    want = [-2 * h["peak_n"] * h["pulse_s"] / np.pi for h in truth["runs"][1]["hits"]]
    assert np.allclose(impulse, want, rtol=0.01)
    assert rec.run("hard").condition["excitation_level"] == 1500.0
    assert truth["effect"] == "discrete_hinges" and truth["physics"] == ["ring", "discrete_hinges"]
    assert "truth" not in path.parent.joinpath("recording.json").read_text()


def test_noise_free_h1_is_the_truth_frf(tmp_path):
    path, truth = S.make_recording(tmp_path / "rec", None, "milder", 2, noise=0.0, force_noise=0.0, **FAST)
    rec = read_recording(path.parent)
    fr = estimate_frf(load_run(rec, "soft"))
    p = WheelParams.from_dict(truth["params"])
    H = S.grid_frf(S.truth_system(p, None, harmonics=FAST["harmonics"]), tuple(truth["sensor_angles_deg"]),
                   np.concatenate([[0.0], fr.freq]))[:, 1:]
    band = (fr.freq > 5) & (fr.freq < 360)
    err = np.abs(fr.H[:, band] - H[:, band]) / np.abs(H[:, band]).max(axis=1, keepdims=True)
    assert err.max() < 2e-3  # the force window trims a little of the anti-alias filter's ringing


def test_noise_level_relative_to_rms(tmp_path):
    kw = {**FAST, "hits": 1}
    p0, _ = S.make_recording(tmp_path / "a", None, "concealed", 4, noise=0.0, force_noise=0.0, **kw)
    p1, t1 = S.make_recording(tmp_path / "b", None, "concealed", 4, **kw)
    assert t1["noise"] == 0.03
    a = load_run(read_recording(p0.parent), "soft").responses["a04"][0]
    b = load_run(read_recording(p1.parent), "soft").responses["a04"][0]
    ratio = np.std(b - a) / np.sqrt(np.mean(a**2))
    assert ratio == pytest.approx(0.03, rel=0.1)


def test_same_seed_same_data(tmp_path):
    p1, t1 = S.make_recording(tmp_path / "a", "sensor_mass", "concealed", 7, **FAST)
    p2, t2 = S.make_recording(tmp_path / "b", "sensor_mass", "concealed", 7, **FAST)
    p3, _ = S.make_recording(tmp_path / "c", "sensor_mass", "concealed", 8, **FAST)
    assert (p1.parent / "hard.uff").read_bytes() == (p2.parent / "hard.uff").read_bytes()
    assert t1 == t2
    assert (p1.parent / "hard.uff").read_bytes() != (p3.parent / "hard.uff").read_bytes()


@pytest.mark.parametrize("effect", S.EFFECTS)
@pytest.mark.parametrize("level", list(S.LEVELS))
def test_calibrated_size_equals_target(effect, level, truth_params):
    """The calibrated split/shift is the level's number of bandwidths (damping: relative change)."""
    target = S.LEVELS[level][1] if S.METRIC[effect] == "damping" else S.LEVELS[level][0]
    hard = HalfSine(-1500.0, 1.2e-3, 0.05)
    angles = S.sensor_angles(10)
    v, c = S.calibrate(truth_params, effect, target, angles=angles, harmonics=12, offset_deg=4.0,
                       hard_hit=hard, n_fft=8192)
    if effect == "slack_hinges":
        # sized by the share of the hard hit's impulse the slack clasp points cannot carry (deliberate
        # change: was the describing-function shift, which the exact response does not show);
        # re-measured on a freshly assembled system (the marching itself is checked against DOP853
        # in tests/test_slack_fe.py)
        from mew.diagnose.slack import HitForces, clipped_forces

        share = S.level_share(target)
        assert c["achieved"] == pytest.approx(share, rel=0.02)
        p = S._effect_params(truth_params, effect, v, angles, 0.0)
        sysv = S.truth_system(p, effect, harmonics=12)
        f = np.fft.rfftfreq(8192, 1.0 / 2048.0)
        force = np.fft.irfft(S.antialias(f, 2048.0) * hard.spectrum(f) * 2048.0, n=8192)[:1024]
        _, cl, _, dt = clipped_forces(sysv, HitForces(force[None, :], 2048.0), 0.0, "radial")
        assert float(np.sum(cl) * dt) / float(np.sum(force) / 2048.0) == pytest.approx(share, rel=0.02)
        return
    assert c["achieved"] == pytest.approx(target, rel=0.02)
    # independent re-measurement from freshly assembled systems
    if effect == "rotation":
        ref = S.truth_system(truth_params, effect, harmonics=12, speed_kmh=0.0)
        eff = S.truth_system(truth_params, effect, harmonics=12, speed_kmh=v)
    else:
        ref = S.truth_system(truth_params, None, harmonics=12)
        eff = S.truth_system(S._effect_params(truth_params, effect, v, angles, 4.0), effect, harmonics=12)
    size, _ = S.effect_size(ref, eff, S.METRIC[effect])
    assert size == pytest.approx(target, rel=0.02)
    # the parameter is the one that matters: a doubled effect parameter gives a clearly larger size
    if effect in ("hysteretic_damping", "sensor_mass", "pretension"):
        eff2 = S.truth_system(S._effect_params(truth_params, effect, 2 * v, angles, 4.0), effect, harmonics=12)
        assert S.effect_size(ref, eff2, S.METRIC[effect])[0] > 1.8 * target


def test_effect_only_where_stated(tmp_path):
    _, t = S.make_recording(tmp_path / "rot", "rotation", "milder", 3, **FAST)
    on = {r["id"]: r["effect_on"] for r in t["runs"]}
    assert on == {"rest": False, "speed_half": True, "speed_full": True}
    assert t["runs"][2]["speed_kmh"] == pytest.approx(t["calibration"]["value"])
    _, t = S.make_recording(tmp_path / "slack", "slack_hinges", "milder", 3, **FAST)
    soft, hard = t["runs"]
    # the slack truth is the tension-only response per hit (mew.diagnose.slack): no clipped force in
    # the soft hits, some in every hard one (was: describing-function gains 1 / < 1)
    assert all(h["clipped_impulse_ns"] == 0.0 for h in soft["hits"])
    assert all(h["clipped_impulse_ns"] < 0.0 for h in hard["hits"])


def test_hinge_gains_match_taut_mask(truth_params):
    """Gain 0 on a hinge is the same system as assembling slack_hinges with that hinge slack."""
    p = S._effect_params(truth_params, "slack_hinges", 500.0, (), 0.0)
    taut = S.truth_system(p, "slack_hinges", harmonics=8)
    mask = np.ones(12, dtype=bool)
    mask[[0, 5]] = False
    ref = S._assemble(p, ("ring", "slack_hinges"), 8, taut=mask)
    got = S.hinge_gain_system(taut, mask.astype(float))
    assert np.allclose(got.mats.K, ref.mats.K, rtol=1e-12, atol=1e-6)
    assert np.allclose(got.mats.C, ref.mats.C, rtol=1e-12, atol=1e-9)


def test_describing_gain_against_quadrature():
    x0 = 1.0
    for a in (0.5, 1.0, 1.5, 3.0, 50.0):
        phi = np.linspace(0, 2 * np.pi, 200001)[:-1]
        force = np.maximum(0.0, x0 + a * np.sin(phi))
        b1 = 2 * np.mean(force * np.sin(phi))  # first Fourier sine coefficient
        assert S.describing_gain(np.array([a]), x0)[0] == pytest.approx(b1 / a, rel=1e-6)


def test_fft_synthesis_matches_time_integration(truth_params):
    """y = IRFFT(H F) is exact: against solve_ivp (DOP853, rtol 1e-10) within 1e-6 of the peak.

    Displacement, no anti-alias filter, sampled fast enough that the continuous response has no
    content above Nyquist worth 1e-6 (an accelerometer's would: direct feedthrough of the pulse).
    """
    system = S.truth_system(truth_params, None, harmonics=3)
    fs, dur = 32768.0, 1.0
    n = int(fs * dur)
    hit = HalfSine(-100.0, 2e-3, 0.01)
    angles = (3.0, 77.0, 196.0)
    _, y = S.synth_hit(system, hit, angles, fs, n, S._n_fft(fs, dur), quantity="displacement", filtered=False)
    t = np.arange(n) / fs
    ys = simulate(system, t, [PointForce(0.0)], [PointResponse(a, "radial", "displacement") for a in angles],
                  lambda tt: np.array([hit(tt)]), max_step=2e-4)
    assert np.abs(y - ys).max() / np.abs(ys).max() < 1e-6


def test_undecayed_record_is_refused(truth_params):
    system = S.truth_system(truth_params, None, harmonics=4)
    with pytest.raises(Exception, match="decayed"):
        S.synth_hit(system, HalfSine(-100.0, 1e-3, 0.01), (3.0,), 2048.0, 256, 1024)


def test_bad_arguments(tmp_path):
    with pytest.raises(Exception, match="unknown effect"):
        S.make_recording(tmp_path, "ghost", "milder", 0)
    with pytest.raises(Exception, match="level"):
        S.make_recording(tmp_path, None, "hidden", 0)
