"""The level screen (mew.diagnose.level_screen): a model-free statistic of level dependence.

* Null distribution on synthetic linear two-level data (the same FRF in both runs, complex Gaussian
  noise of known std, a hard-run gain ratio inside the tie's prior): D / E0 has mean 1 and, with
  independent lines, per-draw spread sqrt(2 / (2 N)) (D is a chi2 with ~2N dof, N complex values).
  Over M draws the mean's sampling sd is that / sqrt(M); asserted within 4 of them (a 1-in-16 000
  false failure), and the draws' spread within 25 % of the prediction (the sd of a sample sd of M = 60
  is ~9 %: 25 % is ~2.7 of them). With variances estimated on nu dof per run, E0 carries the
  nu_e / (nu_e - 2) inflation of each whitened component (nu_e = 2 nu, Welch-Satterthwaite): the same
  assertions hold, and without the inflation the mean would be 1.09 at nu = 12, ~20 sd away.
* A gain change beyond the prior (a level effect that is a common scale) and a shifted mode in the hard
  run raise the ratio far above the null band: the statistic can fail.
* Generator recordings (synthesis + load only, no fit): a synth null is screened; the synth slack
  hinges cell (concealed, seed 1000: the candidate accepted there) passes with a wide margin.
* The report: a diagnosis of a small two-level null lists the screened candidate in
  ``verdict.level_screen`` and report.md, and does not fit it (no ``slack_hinges`` finding).
"""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from mew.diagnose import level_screen as LS


def _run(rid: str, freq: np.ndarray, H: np.ndarray, sigma: np.ndarray, nu: float, level: float):
    full = SimpleNamespace(freq=freq, H=H)
    noise = SimpleNamespace(sigma=sigma, sigma_channel=sigma, nu=nu)
    return SimpleNamespace(run_id=rid, full=full, freq=freq, noise=noise, level=level, hits=None)


def _frf(freq: np.ndarray, n_ch: int, shift: float = 0.0) -> np.ndarray:
    """A 3-mode FRF per channel (receptance-like, unit-scale), the modes' frequencies times 1 + shift
    (shift applied to the 2nd mode only)."""
    out = np.zeros((n_ch, freq.size), dtype=complex)
    for i, (fn, z) in enumerate([(40.0, 0.02), (95.0, 0.015), (160.0, 0.01)]):
        fn = fn * (1.0 + shift) if i == 1 else fn
        phi = np.cos((i + 1) * np.linspace(0, np.pi, n_ch, endpoint=False) + 0.3)
        out += phi[:, None] / (fn**2 - freq[None, :] ** 2 + 2j * z * fn * freq[None, :])
    return out * 1e4


def _draw(rng, n_ch=8, n_lines=200, nu=np.inf, gain=1.0, shift=0.0, noise=0.02):
    f = np.linspace(10.0, 220.0, n_lines)
    H = _frf(f, n_ch)
    Hh = _frf(f, n_ch, shift) * gain
    sd = noise * np.sqrt(np.mean(np.abs(H) ** 2, axis=1, keepdims=True)) * np.ones_like(f)[None, :]

    def meas(Ht):
        return Ht + sd * (rng.standard_normal(Ht.shape) + 1j * rng.standard_normal(Ht.shape))

    def est(s):  # a variance estimated with nu dof (scaled chi2), or the true one
        if not np.isfinite(nu):
            return s
        return s * np.sqrt(rng.chisquare(nu, size=s.shape) / nu)

    soft = _run("soft", f, meas(H), est(sd), nu, 200.0)
    hard = _run("hard", f, meas(Hh), est(sd), nu, 1500.0)
    return LS.level_difference(soft, hard)


@pytest.mark.parametrize("nu", [np.inf, 12.0])
def test_null_ratio_is_one_within_its_sampling_error(nu):
    rng = np.random.default_rng(11)
    M = 60
    ds = [_draw(rng, nu=nu, gain=1.0 + 0.002 * rng.standard_normal()) for _ in range(M)]
    r = np.array([d.ratio for d in ds])
    N = ds[0].values
    # per complex value q = (a^2 + b^2) / V_hat: a, b ~ N(0, V/2... ) in units of the per-component
    # variance, V_hat = V chi2_nu_e / nu_e with nu_e = 2 nu (two runs' estimates summed; none: exact)
    nu_e = 2.0 * nu
    Eq = 2.0 * (nu_e / (nu_e - 2.0) if np.isfinite(nu) else 1.0)
    Eq2 = 8.0 * (nu_e**2 / ((nu_e - 2.0) * (nu_e - 4.0)) if np.isfinite(nu) else 1.0)
    sd1 = np.sqrt((Eq2 - Eq**2) / N) / Eq  # sd of D / E0 for N independent values (sqrt(1 / N) exact)
    assert abs(r.mean() - 1.0) < 4 * sd1 / np.sqrt(M), (r.mean(), sd1)
    assert np.std(r, ddof=1) == pytest.approx(sd1, rel=0.25)
    # screened: r < (1 + S) / (1 - S) = 1.051 at S = 2.5 %, ~1.9-2.0 sd above the mean here (N = 1600):
    # ~97 % of the draws; >= 90 % fails by chance with p ~ 0.003 (binomial, 60 draws)
    assert np.mean([d.rel_bound < LS.SCREEN_REL for d in ds]) >= 0.9


def test_without_the_inflation_the_null_mean_would_be_off():
    rng = np.random.default_rng(12)
    nu = 12.0
    ds = [_draw(rng, nu=nu) for _ in range(20)]
    # the uninflated expectation 2N: the ratio would sit at nu_e / (nu_e - 2) = 1.09 (nu_e = 2 nu, the two
    # runs' variance estimates summed), ~20 sampling sd of a 20-draw mean (0.0045) away from 1
    raw = np.array([d.D / (2.0 * d.values) for d in ds])
    assert raw.mean() == pytest.approx(2 * nu / (2 * nu - 2), rel=0.01)
    assert abs(np.mean([d.ratio for d in ds]) - 1.0) < 0.02


def test_level_dependence_raises_the_ratio():
    rng = np.random.default_rng(13)
    # a 1 % downward shift of one mode in the hard run only (slackening hinges soften the wheel)
    d = _draw(rng, shift=-0.01)
    assert d.ratio > 1.5 and d.rel_bound > 10 * LS.SCREEN_REL and d.bic_bound > 40
    # a 5 % common scale is far outside the tie's prior (TIE_PRIOR = 0.5 % without force records)
    g = _draw(rng, gain=1.05)
    assert g.rel_bound > LS.SCREEN_REL


def test_tied_gain_takes_a_common_scale_inside_its_prior():
    """``profile_gain=False`` (the benchmark's diagnostic of what the tied gain takes): a 1 % common
    scale of the hard run (2 x the 0.5 % prior, no force records), 0.5 % noise. Without the gain the
    difference's excess over E0 is sum delta^2 |H|^2 / (2 sd^2) (the cross terms have zero mean; their
    sd and the noise's are ~2.5 % of it here: 10 % asserted); profiled, the ridge leaves
    ~delta^2 / s^2 = 4 of that ~3200 excess, so r is at the null (sampling sd ~0.025; < 1.1 asserted)."""
    rng = np.random.default_rng(14)
    f = np.linspace(10.0, 220.0, 200)
    H = _frf(f, 8)
    sd = 0.005 * np.sqrt(np.mean(np.abs(H) ** 2, axis=1, keepdims=True)) * np.ones_like(f)[None, :]

    def meas(Ht):
        return Ht + sd * (rng.standard_normal(Ht.shape) + 1j * rng.standard_normal(Ht.shape))

    delta = 0.01
    soft = _run("soft", f, meas(H), sd, np.inf, 200.0)
    hard = _run("hard", f, meas((1.0 + delta) * H), sd, np.inf, 1500.0)
    raw = LS.level_difference(soft, hard, profile_gain=False)
    tied = LS.level_difference(soft, hard)
    excess = float(np.sum(delta**2 * np.abs(H) ** 2 / (2 * sd**2)))
    assert raw.D - raw.expected == pytest.approx(excess, rel=0.1)
    assert raw.ratio > 1.8 and tied.ratio < 1.1
    # the gain it took is the scale itself: the ridge shrinks it by 1 / (1 + 1 / (s^2 I)) with the data's
    # information I ~ 3e7 per coefficient against 1 / s^2 = 4e4 (~0.1 %), its noise ~1e-4 (5 % asserted)
    assert tied.gain_change_rms == pytest.approx(delta, rel=0.05)
    assert "beyond the tie's prior" in LS.LevelScreen([tied]).to_dict()["why"]


def _screen_of(tmp_path, effect, level, seed):
    from benchmarks.level_screen import load_as_engine
    from mew.diagnose import synth as S

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, _ = S.make_recording(tmp_path / "rec", effect, level, seed, duration=1.5, hits=3)
        obs = load_as_engine(path.parent)
    return LS.level_screen(obs.frf)


def test_synth_null_is_screened(tmp_path):
    scr = _screen_of(tmp_path, None, "concealed", 1000)
    assert scr is not None and scr.screened
    assert scr.statistic < LS.SCREEN_REL
    assert all(abs(p.ratio - 1.0) < 0.1 for p in scr.pairs)


def test_synth_slack_cell_passes(tmp_path):
    scr = _screen_of(tmp_path, "slack_hinges", "concealed", 1000)
    assert scr is not None and not scr.screened
    # the candidate is accepted there (benchmarks/results/diagnose_rows_stop18.json): the bound (93 %) is far
    # above the screen
    assert scr.statistic > 20 * LS.SCREEN_REL


def test_report_lists_the_screened_candidate(tmp_path):
    from mew.diagnose import engine as EN
    from mew.diagnose import synth as S

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, _ = S.make_recording(tmp_path / "rec", None, "milder", 3, n_sensors=6, duration=1.0, hits=2)
    doc = EN.diagnose(path.parent, plots=False, out_dir=tmp_path / "out")
    ls = doc["verdict"]["level_screen"]
    assert ls["screened"] and ls["candidate"] == "slack_hinges"
    assert ls["value"] < ls["threshold"] == LS.SCREEN_REL
    assert ls["pairs"] and ls["pairs"][0]["soft_run"] != ls["pairs"][0]["hard_run"]
    assert "slack_hinges" not in [f["physics"] for f in doc["findings"]]
    assert "Not fitted: slack_hinges" in (tmp_path / "out" / "report.md").read_text()
