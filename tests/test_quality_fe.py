"""The ``step`` check of the data-quality screen on noise with long memory (mew.diagnose.flicker).

The FE truth generator (mew.diagnose.fe_synth) writes noise that is half white, half pink (1/f). Its
slow wander moves the record's end away from its pre-trigger level by several AR(1) standard errors
(measured before the fix: 94 of 500 per-hit step tests beyond z = 4.9 on 8 clean FE recordings), so
the screen refused clean data. The standard error now comes from a white + flicker spectrum fitted on
the pre-trigger and the record's end; these tests check that variance against a Monte Carlo of the
process it models, that clean FE recordings pass, and that a real jump after the hit is still failed.
"""

from __future__ import annotations

import numpy as np
import pytest

from mew.diagnose import flicker as FL
from mew.diagnose import quality as Q
from mew.diagnose.engine import screen_recording
from mew.diagnose.fe_synth import make_fe_recording
from tests import data_mutators as dm

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")


def _white_flicker(rng: np.random.Generator, reps: int, n: int, a: float, b: float, over: int = 64) -> np.ndarray:
    """``reps`` windows of n samples of noise with two-sided density a + b / |nu|, synthesised on a record
    ``over`` times longer (so the 1/f power continues well below the window's first line)."""
    N = over * n
    nu = np.arange(N // 2 + 1) / N
    s = np.zeros_like(nu)
    s[1:] = a + b / nu[1:]
    Z = (rng.standard_normal((reps, len(nu))) + 1j * rng.standard_normal((reps, len(nu)))) / np.sqrt(2)
    x = np.fft.irfft(Z * np.sqrt(N * s), n=N, axis=1)
    return x[:, :n]


def test_difference_of_means_variance_matches_monte_carlo():
    """var(mean of the last quarter - mean of a 100-sample pre-trigger) from the variogram formula
    against 600 simulated records: white noise (exact: A (1/100 + 1/128)) and white + flicker, within
    20 % (the Monte Carlo variance's own relative sd is sqrt(2/600) = 6 %: about 3 of them)."""
    rng = np.random.default_rng(3)
    n, pre, tail = 512, 100, 128
    w = np.zeros(n)
    w[:pre], w[n - tail:] = -1.0 / pre, 1.0 / tail
    assert FL.diff_var(w, 2.0, 0.0) == pytest.approx(2.0 * (1 / pre + 1 / tail), rel=1e-9)
    for a, b in ((1.0, 0.0), (0.5, 0.05)):
        x = _white_flicker(rng, 600, n, a, b)
        d = x @ w
        assert np.var(d) == pytest.approx(FL.diff_var(w, a, b), rel=0.2)
    # the flicker term is what the AR(1) route missed: here it is most of the variance
    assert FL.diff_var(w, 0.5, 0.05) > 2 * FL.diff_var(w, 0.5, 0.0)


def test_flicker_fit_recovers_the_spectrum():
    """Whittle fit on a pre-trigger (100 samples) and a tail (1024) of white + flicker noise: the
    resulting step standard error within 35 % of the true one (one record: the fit's scatter), and the
    white level within 25 %; on white noise the standard error within 25 % of sigma sqrt(1/m_a + 1/m_b)."""
    rng = np.random.default_rng(5)
    n, pre, tail = 4096, 100, 1024
    w = np.zeros(n)
    w[:pre], w[n - tail:] = -1.0 / pre, 1.0 / tail
    true = np.sqrt(FL.diff_var(w, 0.5, 0.05))
    ses, As = [], []
    for x in _white_flicker(rng, 5, n, 0.5, 0.05):
        ses.append(FL.step_se(x, pre, tail))
        As.append(FL.fit_flicker([x[:pre], x[n - tail:]])[0])
    assert np.median(ses) == pytest.approx(true, rel=0.35)
    assert np.median(As) == pytest.approx(0.5, rel=0.25)
    white = rng.standard_normal((5, n))
    se_w = np.median([FL.step_se(x, pre, tail) for x in white])
    assert se_w == pytest.approx(np.sqrt(1 / pre + 1 / tail), rel=0.25)


@pytest.fixture(scope="module")
def fe_recs(tmp_path_factory):
    """Clean FE recordings (no effect or a term the screen does not see): the one reported in issue 11
    (seed 1000, 6 sensors, 2 hits of 1 s) at both levels, and a 3-hit 1.5 s one with a defect."""
    root = tmp_path_factory.mktemp("fe")
    cases = [(None, "milder", 1000, 6, 1.0, 2), (None, "concealed", 1000, 6, 1.0, 2),
             ("foundation_defect", "milder", 3, 6, 1.5, 3)]
    out = {}
    for eff, lev, seed, ns, dur, hits in cases:
        p, _ = make_fe_recording(root / f"{lev}{seed}", eff, lev, seed, n_sensors=ns, duration=dur, hits=hits)
        out[(lev, seed)] = p.parent
    return out


def test_clean_fe_recordings_pass_the_screen(fe_recs):
    """No fail finding and nothing excluded or dropped (before the fix: 'step' fails on 4 of 6
    accelerometers of seed 1000's soft run). dc_offset warnings may remain: flicker noise's pre-trigger
    mean is not zero (a correction, not a refusal)."""
    for key, d in fe_recs.items():
        obs = screen_recording(d)
        fails = [f for f in obs.quality if f["severity"] == "fail"]
        assert fails == [], (key, fails)
        assert {f["check"] for f in obs.quality} <= {"dc_offset"}, key
        r = obs.rests_on()
        assert not r["excluded_channels"] and not r["dropped_hits"] and not r["excluded_runs"], key


def _jump_after_hit(share: float):
    """A DC jump of ``share`` of the channel's peak from 20 samples after the force peak of hit 1 on."""
    def f(x, fs):
        y = x.copy()
        start = int(np.argmax(np.abs(y[0]))) + 20
        y[0, start:] += share * np.max(np.abs(y[0]))
        return y
    return f


@pytest.mark.parametrize("channel", ["force", "a03"])
def test_stepped_fe_channel_still_failed(fe_recs, tmp_path, channel):
    """A jump of 2 % of the peak right after the hit (force: ~10x its noise std; a03: the cable glitch
    of data_mutators) on a clean FE recording is a 'step' fail on that channel only."""
    src = fe_recs[("milder", 1000)]
    p = dm._rewrite(src, tmp_path / "r", dm._on_channel(channel, _jump_after_hit(0.02)))
    obs = screen_recording(p)
    steps = [f for f in obs.quality if f["check"] == "step"]
    assert steps and all(f["channel"] == channel and f["severity"] == "fail" for f in steps), obs.quality
    z = float(steps[0]["detail"].split("(")[1].split(" standard errors")[0])
    assert z > Q.Z


def test_mid_record_step_on_fe_recording_failed(fe_recs, tmp_path):
    """The data_mutators cable glitch (2 % of the peak from mid-record on, hit 1) on the FE recording."""
    p, check = dm.mutate(fe_recs[("concealed", 1000)], tmp_path / "m", "step")
    obs = screen_recording(p)
    assert [f["channel"] for f in obs.quality if f["check"] == check] == ["a03"]


def test_profiled_flicker_fit_is_the_two_parameter_optimum():
    """fit_flicker profiles the white level out and searches ln(B / A) in one variable; against the direct
    two-parameter Whittle minimisation in (ln A, ln B) (Nelder-Mead from three starts, tight tolerances:
    the former route, an independent one) on white, white + flicker and flicker-dominated records: its
    negative log-likelihood is never above the direct one's by more than 1e-6 (both are the same
    optimum), B within 1e-5 relative where the flicker term is kept, and the white / flicker decision
    (the likelihood-ratio test) the same on every record."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(11)
    n, pre, tail = 3072, 100, 768
    for a, b in ((1.0, 0.0), (0.5, 0.05), (0.5, 0.005), (0.05, 0.5)):
        for x in _white_flicker(rng, 6, n, a, b):
            segs = [x[:pre], x[n - tail:]]
            nu, pw = FL._lines(segs)

            def nll(p, nu=nu, pw=pw):
                s = np.exp(p[0]) + np.exp(p[1]) / nu
                return float(np.sum(np.log(s) + pw / s))

            a0 = float(np.mean(pw))
            direct = min((minimize(nll, np.log([a0 * (1 - sh), a0 * sh * 0.1]), method="Nelder-Mead",
                                   options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 20000})
                          for sh in (1e-6, 1e-2, 0.3)), key=lambda r: r.fun)
            white = 2 * (nll(np.array([np.log(a0), -745.0])) - direct.fun) <= FL.FLICKER_LR
            A, B = FL.fit_flicker(segs)
            assert (B == 0.0) == white, (a, b)
            if not white:
                assert nll(np.log([max(A, 1e-300), B])) <= direct.fun + 1e-6
                assert B == pytest.approx(float(np.exp(direct.x[1])), rel=1e-5)
