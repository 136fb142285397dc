"""Does the recording show a level dependence at all? A model-free screen before the tension-only fit.

Why: the free-run ``slack_hinges`` candidate (:func:`mew.diagnose.hypotheses._free_slack`) is the
diagnosis's largest single cost (its round-1 fit ~10-15 s CPU with the 16-start T0 ladder, more in
later rounds), and it is fitted on every recording with free runs at two levels, nulls included.
What any level-dependent term can explain is bounded by what the data say differs between the levels,
and that can be computed from the data alone, before any fit (docs/DECISIONS.md, the level screen).

The statistic. A linear wheel gives the same FRF at every hit level: the soft run's H1 estimate
H_s and the hard run's H_h of the same sensors, exciter and condition estimate one H, each with its
own noise (std sigma_s, sigma_h of Re and of Im, :mod:`mew.diagnose.noise`; the hard run's from
:mod:`mew.diagnose.level_noise`'s prediction when its own scatter is above it). What may
legitimately differ between the two runs is what the nuisance model lets differ between runs of one
hammer (:mod:`mew.diagnose.nuisance`): the common gain g(f), a complex cubic in frequency, tied to
the other run's within the force-window noise of both (``GainTie.deviation``: s^2 = e_s^2 + e_h^2 +
TIE_PRIOR^2 per coefficient). The channel gains (the same sensors) and the upper residuals (the same
out-of-band modes of a linear wheel) are the same in both runs and cancel in the difference. So

    D = min_c  sum_lines,channels |H_h - (1 + c(f)) H_s|^2 / (sigma_h^2 + sigma_s^2) / 2-per-component
               + sum_j |c_j|^2 / s^2,

over the lines either run selected (fit and held-out blocks alike). Under a linear wheel each
component of the difference is N(0, sigma_h^2 + sigma_s^2) whitened by an estimated variance with
nu_eff dof (Welch-Satterthwaite of the two runs' pooled dof, with each channel's median variance
share), so E[D] = E0 = sum 2 nu_eff / (nu_eff - 2)
over the (complex) values, less the 8 real gain coefficients and plus their 8 prior rows (which cancel).
``ratio`` r = D / E0 is ~1 on a linear wheel (its sampling spread ~sqrt(2 c / (2 N)) for N complex
values and a line-correlation factor c ~ 3-5 of the exponential window; calibrated on both generators'
nulls in the DECISIONS entry).

What it bounds. Write the two runs' whitened residuals of any model in sum and difference
coordinates u = (r_s + r_h) / sqrt 2, d = (r_h - r_s) / sqrt 2 (equal noise; the weighted form is
the same with sigma_h, sigma_s). A linear model predicts d = 0, so its chi2 is |u|^2 + D. A
level-dependent term adds a hard-run change delta: its chi2 is |u - delta'|^2 + |d - delta'|^2
(delta' = delta / sqrt 2), and its gain over the linear model with the same common part is
2 Re<delta', u + d> - 2 |delta'|^2 <= |u + d|^2 / 2. Of that, what is evidence of a level
dependence comes from d: at most D - E0 (the noise in d is fitted by no model), the rest is a
one-run share of a level-independent misfit |u|^2 / 2, which a level-independent term takes in both
runs, twice (so a level term winning on it alone is a false identification, and never the best
candidate where the library has the linear term). With the linear model at the noise in the common
part, its held-out chi2 is >= D + E0 (the held-out half of both), so the relative held-out drop a level
term can bring from the level dependence is at most

    rel_bound = (D - E0) / (D + E0) = (r - 1) / (r + 1),

and its BIC drop (engine: n ln(chi2_b / chi2_c) / c - k ln(n / c), n the fit part's real residuals of
both runs, here the same count split in half) at most (n / c) ln((r + 1) / 2) - k ln(n / c), c the
correlation factor estimated from the whitened difference's own lag correlations. Both floors are
needed for acceptance (held-out relative drop 5 %, BIC drop 40: ``FRF_RULES``), so the candidate cannot
be accepted on level evidence when either bound is below its floor; it is screened (not fitted, and
listed in ``verdict.level_screen``) when ``rel_bound`` is below :data:`SCREEN_REL` (calibrated on both
generators' nulls and slack recordings with what the candidate reached there: DECISIONS). Runs at one
level, or no pair of runs that share sensors, exciter and condition: no statistic, nothing screened.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mew.diagnose.level_noise import LEVEL_RATIO_MIN, _eligible, _group_key
from mew.diagnose.nuisance import GAIN_DEGREE, TIE_PRIOR, _unit, force_window_error

#: the free-run slack candidate is not fitted when the held-out relative drop its level dependence can
#: bring (``rel_bound``, module doc) is below this: half the time-history floor (5 %), so a level term
#: cannot come within 2x of it on level evidence; set on both generators' nulls, effects and slack
#: recordings (docs/DECISIONS.md, the level screen)
SCREEN_REL = 0.025
#: parameters of the free-run slack candidate (T0, hinge offset): k of the BIC bound
SLACK_K = 2
#: lags of the whitened difference's autocorrelation summed for the correlation factor c
CORR_LAGS = 6


@dataclass
class LevelDifference:
    """One soft/hard pair of runs (module doc): ``D`` the whitened difference with the gain ratio
    profiled, ``expected`` its null mean E0, ``ratio`` D / E0, ``values`` the complex values compared,
    ``c`` the correlation factor, and the bounds on the relative held-out drop and the BIC drop a
    level-dependent term can bring from the difference."""

    soft: str
    hard: str
    level_ratio: float
    D: float
    expected: float
    values: int
    c: float
    #: the tied gain ratio's profiled coefficients (real, imaginary per power of the unit frequency,
    #: ``nuisance._unit``) and its prior sd s per coefficient; for diagnostics (benchmarks/slack_fe.py)
    gain_coef: np.ndarray | None = None
    gain_prior_sd: float | None = None
    #: the compared lines [Hz]
    freq: np.ndarray | None = None

    @property
    def gain_change_rms(self) -> float:
        """RMS over the compared lines of |c(f)|: how far the hard run's common gain moved from the
        soft run's (relative); a tension-only hinge near the hammer shows as such a change (its clipped
        force acts nearly at the hammer, a short pulse: H_hard ~ H (1 + dF / F), docs/DECISIONS.md)."""
        return float("nan") if self.freq is None else self.gain_rms(self.freq)

    def gain_rms(self, freq: np.ndarray) -> float:
        """RMS over ``freq`` [Hz] of |c(f)|, the profiled hard/soft gain change (relative)."""
        if self.gain_coef is None:
            return float("nan")
        x = _unit(np.asarray(freq, dtype=float))
        c = sum((self.gain_coef[2 * j] + 1j * self.gain_coef[2 * j + 1]) * x ** j
                for j in range(self.gain_coef.size // 2))
        return float(np.sqrt(np.mean(np.abs(c) ** 2)))

    @property
    def ratio(self) -> float:
        return self.D / max(self.expected, 1e-300)

    @property
    def rel_bound(self) -> float:
        r = self.ratio
        return (r - 1.0) / (r + 1.0)

    @property
    def bic_bound(self) -> float:
        n = 2.0 * self.values  # real residuals of the two runs' fit halves: 2 runs x N / 2 x 2 components
        neff = max(n / self.c, 2.0)
        return neff * math.log(max((self.ratio + 1.0) / 2.0, 1e-300)) - SLACK_K * math.log(neff)

    def to_dict(self) -> dict:
        return {"soft_run": self.soft, "hard_run": self.hard, "level_ratio": round(self.level_ratio, 3),
                "whitened_difference": round(self.D, 2), "expected_if_linear": round(self.expected, 2),
                "ratio": round(self.ratio, 4), "values": int(self.values), "correlation_factor": round(self.c, 3),
                "heldout_drop_bound": round(self.rel_bound, 5), "bic_drop_bound": round(self.bic_bound, 2),
                "gain_change_rms": round(self.gain_change_rms, 5),
                "gain_prior_sd": None if self.gain_prior_sd is None else round(self.gain_prior_sd, 5)}


@dataclass
class LevelScreen:
    """The screen's decision: every compared pair, the largest ``rel_bound`` over them (``statistic``),
    the ``threshold`` and whether the free-run slack candidate is screened (not fitted)."""

    pairs: list[LevelDifference] = field(default_factory=list)
    threshold: float = SCREEN_REL

    @property
    def statistic(self) -> float:
        return max((p.rel_bound for p in self.pairs), default=float("nan"))

    @property
    def screened(self) -> bool:
        return bool(self.pairs) and self.statistic < self.threshold

    def to_dict(self) -> dict:
        top = max(self.pairs, key=lambda p: p.rel_bound, default=None)
        g = ""
        if top is not None and math.isfinite(top.gain_change_rms) and top.gain_prior_sd is not None:
            big = top.gain_change_rms > top.gain_prior_sd
            g = (f" (the hard run's common gain moved by {100 * top.gain_change_rms:.2g} % rms, "
                 f"{'beyond' if big else 'within'} the tie's prior of {100 * top.gain_prior_sd:.2g} % per "
                 f"coefficient" + ("; a level change of that form, e.g. a slack hinge near the hammer, is not "
                                   "told from the hammer's calibration)" if big else ")"))
        return {"candidate": "slack_hinges", "statistic": "heldout_drop_bound", "value": round(self.statistic, 5),
                "threshold": self.threshold, "screened": self.screened,
                "why": (f"the soft and hard runs' FRFs differ by no more than noise and the tied gain allow{g}: any "
                        f"level-dependent term can bring at most {100 * self.statistic:.2g} % held-out drop from "
                        f"the level dependence (floor 5 %, screen below {100 * self.threshold:g} %): not fitted"
                        if self.screened else
                        f"the runs differ beyond noise (held-out drop bound {100 * self.statistic:.3g} % >= "
                        f"{100 * self.threshold:g} %): fitted"),
                "pairs": [p.to_dict() for p in self.pairs]}


def _correlation(z: np.ndarray) -> float:
    """Correlation factor c = 1 + 2 sum_k rho_k (k = 1..CORR_LAGS, clipped at 0) of the whitened
    difference ``z`` (channels, lines) along adjacent lines (its real and imaginary parts pooled)."""
    x = np.concatenate([z.real, z.imag], axis=0)
    x = x - np.mean(x, axis=1, keepdims=True)
    v = float(np.mean(x * x))
    if not v > 0 or x.shape[1] <= CORR_LAGS + 1:
        return 1.0
    rho = [float(np.mean(x[:, k:] * x[:, :-k])) / v for k in range(1, CORR_LAGS + 1)]
    return max(1.0, 1.0 + 2.0 * sum(max(r, 0.0) for r in rho))


def level_difference(soft, hard, *, profile_gain: bool = True,
                     gain_prior_sd: float | None = None) -> LevelDifference | None:
    """The whitened difference of two FrfObs runs of the same sensors and frequency grid (module doc),
    on the lines either selected; None when they cannot be compared (other grids, too few lines).
    ``profile_gain=False``: D without the tied gain ratio (c = 0; E0 then counts the gain's 8 real
    coefficients too, a 0.1 % share: kept the same for comparison), to measure how much of a level
    change the tied gain takes (benchmarks/slack_fe.py); ``gain_prior_sd``: the tie's prior sd s per
    coefficient instead of the runs' force-window noise (a what-if of a better-known hammer gain)."""
    if not np.array_equal(soft.full.freq, hard.full.freq) or soft.full.H.shape != hard.full.H.shape:
        return None
    f_all = hard.full.freq
    mask = np.isin(f_all, hard.freq) | np.isin(f_all, soft.freq)
    if mask.sum() < 2 * (GAIN_DEGREE + 1) + 2:
        return None
    f = f_all[mask]
    Hs, Hh = soft.full.H[:, mask], hard.full.H[:, mask]

    def sig(o):
        s = o.noise.sigma_channel if o.noise.sigma_channel is not None else o.noise.sigma
        return s[:, mask]

    vs, vh = sig(soft) ** 2, sig(hard) ** 2
    var = np.maximum(vs + vh, 1e-300)
    w = 1.0 / np.sqrt(var)
    b = (Hh - Hs) * w
    x = _unit(f)
    cols = []
    for j in range(GAIN_DEGREE + 1):
        g = Hs * (x ** j)[None, :] * w
        cols += [g, 1j * g]
    A = np.array([c.ravel() for c in cols]).T
    A = np.vstack([A.real, A.imag])
    y = np.concatenate([b.ravel().real, b.ravel().imag])
    es, eh = force_window_error(soft, f), force_window_error(hard, f)
    s2 = TIE_PRIOR ** 2 + (0.0 if es is None or eh is None else es ** 2 + eh ** 2)
    if gain_prior_sd is not None:
        s2 = float(gain_prior_sd) ** 2
    p = A.shape[1]
    # ridge least squares: the tied gain's prior rows c_j / s (nuisance.GainTie)
    Aa = np.vstack([A, np.eye(p) / math.sqrt(s2)])
    ya = np.concatenate([y, np.zeros(p)])
    coef = np.linalg.lstsq(Aa, ya, rcond=None)[0] if profile_gain else np.zeros(p)
    r = ya - Aa @ coef
    D = float(r @ r)
    # E0: 2 components per value, each inflated by nu_eff / (nu_eff - 2) (Welch-Satterthwaite with each
    # channel's median variance share: the shares of two estimated variances scatter line by line, and
    # Welch on the estimates themselves would understate nu_eff; the share is systematic, set by the
    # two runs' force levels)
    nus, nuh = float(soft.noise.nu), float(hard.noise.nu)
    w_s = np.median(vs / var, axis=1, keepdims=True)
    inv = (w_s ** 2 / nus if np.isfinite(nus) else 0.0) + ((1.0 - w_s) ** 2 / nuh if np.isfinite(nuh) else 0.0)
    with np.errstate(divide="ignore"):
        nu_eff = np.where(inv > 0, 1.0 / np.maximum(inv, 1e-300), np.inf)
    infl = np.where(nu_eff > 2.0, 1.0 + 2.0 / np.maximum(nu_eff - 2.0, 1e-12), 10.0)  # as noise.expected_chi2_...
    infl = np.broadcast_to(infl, var.shape)
    E0 = float(2.0 * np.sum(infl))  # the gain's p coefficients and its p prior rows cancel
    nb = y.size // 2
    z = (r[:nb] + 1j * r[nb:2 * nb]).reshape(b.shape)
    lvl = (hard.level or 0.0) / max(soft.level or 0.0, 1e-300)
    return LevelDifference(soft.run_id, hard.run_id, float(lvl), D, E0, int(b.size), _correlation(z),
                           gain_coef=coef, gain_prior_sd=math.sqrt(s2), freq=f)


def level_screen(frf_obs: list, threshold: float | None = None) -> LevelScreen | None:
    """Every free run hit at least :data:`LEVEL_RATIO_MIN` x harder than the softest run of the same
    sensors, exciter and condition, compared with it (:func:`level_difference`); None when there is
    no such pair (the candidate is then fitted or not offered as before)."""
    groups: dict[tuple, list] = {}
    for o in frf_obs:
        if _eligible(o):
            groups.setdefault(_group_key(o), []).append(o)
    pairs = []
    for runs in groups.values():
        if len(runs) < 2:
            continue
        ref = min(runs, key=lambda o: o.level)
        for o in runs:
            if o is ref or o.level < LEVEL_RATIO_MIN * ref.level:
                continue
            d = level_difference(ref, o)
            if d is not None:
                pairs.append(d)
    if not pairs:
        return None
    return LevelScreen(pairs, SCREEN_REL if threshold is None else float(threshold))


__all__ = ["SCREEN_REL", "LevelDifference", "LevelScreen", "level_difference", "level_screen"]
