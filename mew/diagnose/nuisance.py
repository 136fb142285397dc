"""Nuisance terms of an FRF run: what the measurement chain and the model's truncation add to every
FRF, profiled out (variable projection) of every whitened residual the diagnosis judges.

Per run, fitted by linear least squares to the whitened residual (H_meas - H_model) / sigma:

* the common gain error g(f) H_model, g a complex polynomial of degree ``GAIN_DEGREE`` (3) in
  frequency, the same for every channel of the run. Force-channel noise inside the force window (and
  a hammer or amplifier calibration error) scales every FRF of a hit by the same smooth complex
  factor; with a few hits this is a handful of random numbers shared by all lines and channels, which
  no per-line noise variance describes (:mod:`mew.io.frf`, "Channel noise"). The force window is
  ~12 samples long, so this factor decorrelates over ~fs / 12 (170 Hz at 2048 Hz): a cubic follows it
  across 5-230 Hz (measured on synthetic null records with 8 channels: the exact truth's held-out
  chi2/dof 1.21 with a quadratic, 1.09 cubic, 1.08 quartic, 1.08 with no force noise at all). On the
  synthetic records (0.2 % force noise) it is 0.2-0.6 % of |H| per run, worth a chi^2/dof of up to 1
  at 1 % response noise; left in, the recalibration bends k_r, EI and the damping to follow it.
* an upper residual per channel: s^k r_c (r_c real, s = i omega (+ 1/tau under an exponential
  window), k = 0, 1, 2 for displacement, velocity, acceleration), the quasi-static response of the
  harmonics above the model's truncation (the modal-analysis "upper residual"; 20 harmonics leave
  one worth a chi^2/dof of about 0.1 against a 24-harmonic truth at 1 % noise).

* a gain error per channel (sensor): (1 + a_c) H_model,c with a_c REAL and flat in frequency, under a
  Gaussian prior of std ``CHANNEL_GAIN_PRIOR`` (2 %). Derivation: a sensor's calibration error
  multiplies its signal by a constant (the FE generator's ``gain_error``: 1 + N(0, 1 %), fixed for
  the recording); H1 = S_fx / S_ff takes it unchanged, so it is a real scale of that channel's FRF.
  A phase would need a filter that differs between channels; the acquisition's anti-alias filter is
  the same on every channel (force too), so its phase cancels in H or, if the force path differs,
  is common to all channels of the run and belongs to g(f). A flat real scale of one channel cannot
  follow physics: a stiffness, mass or damping change moves the FRF near some modes and not at
  others, a mode-shape change moves each mode's share differently; only a change that scales all
  modes of one channel alike (it does not exist on a ring: every mode's shape at one angle differs)
  looks like a gain (a local defect next to a sensor comes closest: docs/DECISIONS.md 71). Unprofiled on the FE truth, a 1 % gain error is worth ~(0.01 / noise)^2 x the
  lines of that channel: at 1 % noise, about one chi^2 per component (the FE nulls sat at a median
  4.3 times the band edge, worst on the channels with the largest gain errors). Profiled on runs
  estimated from recorded hits and on FRF files (:func:`channel_gain_prior`), not on shaker runs yet.

All are smooth across the band (a cubic g(f) over 5-230 Hz; one s^k curve and one constant per
channel), so they cannot take up what missing physics leaves: narrow features at the modes, a few
Hz wide (shifts, splits, the peak heights set by damping: a gain moves the whole FRF, off resonance
too). The parameter count ``p`` of a run is 2 (GAIN_DEGREE + 1) + 2 channels.

Degrees of freedom: a parameter under a Gaussian prior is fitted on its prior row too (a residual
coefficient / prior std appended to the objective), so it adds one residual and one parameter and
costs no degree of freedom when the prior is the true spread; when the true spread t is below the
prior's s, a well-determined coefficient leaves t^2 / s^2 in the chi2 in place of 1, so it costs up
to 1 - t^2 / s^2 (0.75 at t = 1 %, s = 2 %). The adequacy test counts n = residuals + prior rows and
p = all parameters (n - p = residuals - free parameters): the expected chi2 is overestimated by at
most 0.75 per channel, under 1e-3 of n - p for a run of 8 channels x 400 lines, against a 99 % band
half-width of ~2.6 sqrt(2 / (n - p)) ~ 0.05. The upper residuals are free: one dof each.

The common gain tied across the runs of one hammer (:class:`GainTie`): a hammer's calibration (1-3 %,
real, flat) is the same in every run hit with it, so the common gain of a later run may differ from the
first run's only by its own force-window noise, and so may each sensor's real gain (the same sensors
in every run: left per run, the 8 channel gains move together and take up a common level change
just as well). Runs share a hammer when they are recorded hits
(``o.hits``) at the same excitation point, direction and frame, under the same condition apart from
the excitation level and the same sensors (the same test hit softly and hard; the recording format
names no transducer, so a roving hammer's positions are not tied: docs/DECISIONS.md). The later run's
gain coefficients x (common and channel gains) then have the prior N(x_1, Sigma_1 + s^2 I) in place
of ``GAIN_PRIOR`` and ``CHANNEL_GAIN_PRIOR``: x_1, Sigma_1 the first run's posterior (its MAP and the
inverse information of its own fit, upper residuals profiled), s = ``TIE_PRIOR`` the deviation; the
tied run is solved through its channels' triangular factors (:func:`_solve_stacked`; the prior couples
the channel gains with the common one, so they cannot be eliminated channel by channel). Solved run
by run this is the joint least squares of both runs (gain g_1 and g_2 = g_1 + delta, delta ~ N(0, s^2)):
the first run's objective is quadratic in g_1 with minimum at g_1 and Hessian Sigma_1^-1, so the joint
minimum is the first run's minimum plus the second's with that prior (exact for the linear nuisance
model; the first run's own residual is the untied one). The prior rows are W (x - x_1), W^T W =
(Sigma_1 + s^2 I)^-1: as many rows as before, so the residual counts do not change. Size of s: the two
runs' force-window errors measured on their own force records (:func:`force_window_error`: the force
window slid over the pre-trigger noise, through the H1 average; per run 0.39-0.41 % on a harmonic-
generator null, 0.68-0.88 % on an FE null, whose coloured hammer noise is coherent over the window),
s^2 = e_1^2 + e_2^2 + ``TIE_PRIOR``^2, the floor 0.5 % for what that estimate misses (DECISIONS 54's
white-noise estimate: ~0.4 % per 2-hit run; measured fitted differences 0.7-0.8 % on the harmonic null
and up to 2.5 % on the FE null, docs/DECISIONS.md 76). Per coefficient: the factor decorrelates over
~170 Hz, so each of the cubic's coefficients carries about the rms.

Whitening: by the CHANNEL noise (``FrfObs.sigma_channel``, the hit-to-hit scatter not common to the
channels of a hit; the common part is the gain error profiled here), else by the whole scatter or
the roughness estimate (FRF files), times the square root of the pooled-variance inflation.
"""

from __future__ import annotations

import math

import numpy as np

#: degree of the complex polynomial (in frequency) of the common gain error of a run
GAIN_DEGREE = 3
#: prior std of the gain coefficients (each of Re, Im), by degree: a calibration error of the
#: measurement chain of up to ~5 %, a frequency dependence of ~1 % (force noise: 0.2-0.6 %)
GAIN_PRIOR = (0.05, 0.01, 0.01, 0.01)
#: prior std of each channel's (sensor's) real gain error: twice the 1 % calibration spread of the
#: FE generator (sensors are calibrated to ~1 %; a looser prior lets a gain take up more physics)
CHANNEL_GAIN_PRIOR = 0.02
_ORDER = {"displacement": 0, "velocity": 1, "acceleration": 2}
#: floor of the prior std of each gain coefficient of a later run of a hammer about the first run's,
#: added to the two runs' measured force-window errors (module doc, :func:`force_window_error`)
TIE_PRIOR = 0.005
#: whether the diagnosis ties the common gains of a hammer's runs (GainTie); False: every run alone
GAIN_TIE = True
#: the nuisance MAP fit's route: "gram" (:func:`_solve_gram`: the normal equations from the per-channel
#: complex inner products, one refinement step; ~3x cheaper) or "qr" (the column-scaled QR routes
#: :func:`_solve_blocks` / :func:`_solve_stacked`, the route before; also taken when the Gram matrix is
#: ill-conditioned, :data:`GRAM_COND`)
ROUTE = "gram"
#: the smallest eigenvalue ratio of the column-scaled normal matrix the Gram route accepts (cond(A) < 1e5);
#: below it the QR route decides (its rank test; the normal equations square the condition number)
GRAM_COND = 1e-10


class GainTie:
    """The common gains of the runs of one hammer tied across them (module doc), for one pass over
    the runs: create one per pass (per model evaluation) over ``frf_obs`` (the FrfObs list, in the
    order the pass solves them) and give it to every :func:`whitened_residual` call of the pass. The
    first run of a group solved is its reference; a later run of the group gets its prior from the
    reference's posterior (the common gain's cubic carried over to its own lines); a run whose
    reference was not solved in this pass is solved alone. ``GAIN_TIE`` False: no groups."""

    def __init__(self, frf_obs) -> None:
        self.group: dict[str, tuple] = {}
        keys: dict[tuple, list[str]] = {}
        for o in frf_obs if GAIN_TIE else ():
            k = hammer_key(o)
            if k is not None:
                keys.setdefault(k, []).append(o.run_id)
        for k, ids in keys.items():
            if len(ids) > 1:
                for rid in ids:
                    self.group[rid] = k
        self._ref: dict[tuple, tuple] = {}  # group -> (reference run, its lines' (centre, half), x, covariance)

    def prior(self, o, f: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(mean, covariance) of the prior of run ``o``'s gain coefficients (common gain on its lines
        ``f``, then the channel gains), or None (no tie: a reference, an untied run, or a group whose
        reference was not solved in this pass): N(M x_1, M Sigma_1 M^T + s^2 I), M of :meth:`carried`."""
        c = self.carried(o, f)
        if c is None:
            return None
        _rid, M, x, cov = c
        return M @ x, M @ cov @ M.T + self.deviation(o, f) * np.eye(x.size)

    def deviation(self, o, f: np.ndarray) -> float:
        """s^2 [-] of tied run ``o`` on its lines ``f`` (module doc): both runs' force-window errors
        squared plus the ``TIE_PRIOR`` floor squared; it depends on the force records only, not on the
        model (so the analytic Jacobian takes it as a constant)."""
        e1 = self._ref[self.group[o.run_id]][4]
        e = force_window_error(o, f)
        return TIE_PRIOR**2 + (0.0 if (e is None or e1 is None) else e1**2 + e**2)

    def carried(self, o, f: np.ndarray) -> tuple[str, np.ndarray, np.ndarray, np.ndarray] | None:
        """(reference run id, M, x_1, Sigma_1) of a tied run ``o`` on its lines ``f`` (None: not tied in
        this pass): the reference's gain posterior and the map M of its coefficients onto this run's
        (what the analytic Jacobian differentiates, mew.diagnose.jacobian). The reference's cubic, in
        its own variable x_1 = (f - c_1) / h_1, is the same function in this run's x = (f - c) / h
        (x_1 = a x + b, a = h / h_1, b = (c - c_1) / h_1): its coefficients map by
        beta_k = sum_(j >= k) C(j, k) b^(j-k) a^k beta_1,j; the channel gains map to themselves."""
        k = self.group.get(o.run_id)
        ref = self._ref.get(k) if k is not None else None
        if ref is None or ref[0] == o.run_id:
            return None
        rid, (c1, h1), x, cov, _e1 = ref
        c, h = _centre_half(f)
        a, b = h / h1, (c - c1) / h1
        D = GAIN_DEGREE + 1
        T = np.zeros((D, D))
        for kk in range(D):
            for j in range(kk, D):
                T[kk, j] = math.comb(j, kk) * b ** (j - kk) * a ** kk
        M = np.eye(x.size)
        M[: 2 * D, : 2 * D] = np.kron(T, np.eye(2))
        return rid, M, x, cov

    def is_reference(self, o) -> bool:
        """Whether run ``o`` is its group's reference in this pass (its posterior was recorded)."""
        k = self.group.get(o.run_id)
        return k is not None and k in self._ref and self._ref[k][0] == o.run_id

    def wants(self, o) -> bool:
        """Whether run ``o`` would be its group's reference (none recorded yet in this pass)."""
        k = self.group.get(o.run_id)
        return k is not None and k not in self._ref

    def record(self, o, f: np.ndarray, x: np.ndarray, cov: np.ndarray) -> None:
        """Keep run ``o``'s gain posterior (MAP ``x`` and covariance of the common gain on lines ``f``
        and the channel gains) as its group's reference (if first)."""
        k = self.group.get(o.run_id)
        if k is not None:
            self._ref.setdefault(k, (o.run_id, _centre_half(f), np.array(x), np.array(cov),
                                     force_window_error(o, f)))


def force_window_error(o, f: np.ndarray) -> float | None:
    """RMS over the lines ``f`` [Hz] of the relative error [-] that the force channel's noise inside
    the force window gives run ``o``'s H1 FRF: the deviation of its common gain from another run's
    (module doc), measured on the run's own force record. Per hit k, the estimate's force window
    (mew.io.frf.force_window) slid over the pre-trigger (the force before the pulse: noise only) gives
    the noise's windowed spectrum power P_k(f) (mean over positions of |DFT|^2); through the H1 average
    the run's relative variance is sum_k P_k |F_k|^2 / (sum_k |F_k|^2)^2 (F_k the windowed hit), as
    the unequal-hits formula of mew.io.frf. None without recorded hits or a pre-trigger of at least
    two window lengths. (The FE hammer's coloured force noise is coherent over the window: measured
    ~1-3 % per run there, above the white-noise estimate of DECISIONS 54.)"""
    from mew.io.frf import force_window

    hits = getattr(o, "hits", None)
    if getattr(hits, "force", None) is None:
        return None
    cache = getattr(hits, "_window_errors", None)  # HitForces' own dict for it (model-independent)
    key = f.tobytes()
    if isinstance(cache, dict) and key in cache:
        return cache[key]
    fs = hits.fs
    num = np.zeros(f.size)
    den = np.zeros(f.size)
    out: float | None = None
    for force in hits.force:
        w = force_window(force, fs)
        on = np.flatnonzero(w > 0)
        seg_w = w[on[0]:on[-1] + 1]
        L = seg_w.size
        pre = on[0] - 8
        if pre < 2 * L:
            break
        E = np.exp(-2j * np.pi * np.outer(np.arange(L) / fs, f))  # (L, lines)
        starts = np.arange(0, pre - L + 1, max(1, L // 4))
        segs = np.stack([force[j:j + L] for j in starts]) * seg_w[None, :]
        P = np.mean(np.abs(segs @ E) ** 2, axis=0)
        # the windowed hit's DFT over the window's support only (w is 0 outside it: those terms are 0)
        F = (force[on[0]:on[-1] + 1] * seg_w) @ np.exp(-2j * np.pi * np.outer(np.arange(on[0], on[-1] + 1) / fs, f))
        num += P * np.abs(F) ** 2
        den += np.abs(F) ** 2
    else:
        out = float(np.sqrt(np.mean(num / np.maximum(den, 1e-300) ** 2)))
    if isinstance(cache, dict):
        cache[key] = out
    return out


def _centre_half(f: np.ndarray) -> tuple[float, float]:
    """(centre, half-width) [Hz] of the lines: the affine map of :func:`_unit`."""
    return 0.5 * (float(f.max()) + float(f.min())), max(0.5 * float(np.ptp(f)), 1e-12)


def hammer_key(o) -> tuple | None:
    """What makes runs share a hammer (module doc): recorded hits at the same excitation point,
    direction and frame under the same condition apart from the excitation level; None for runs
    without recorded hits (FRF files, tables)."""
    if getattr(o, "hits", None) is None:
        return None
    cond = tuple(sorted((str(k), repr(v)) for k, v in (o.condition or {}).items()
                        if k not in ("excitation_level", "level")))
    return (round(float(o.exc_angle_deg), 6), o.exc_direction, o.exc_frame, cond,
            tuple(c.name for c in o.channels))


def noise_sigma(o) -> np.ndarray:
    """The per-line noise std (channels, lines) the residuals of FrfObs ``o`` are whitened by."""
    return o.sigma_channel if getattr(o, "sigma_channel", None) is not None else o.sigma


def _unit(f: np.ndarray) -> np.ndarray:
    """The lines mapped onto [-1, 1]: the variable of the gain polynomial."""
    return (f - 0.5 * (f.max() + f.min())) / max(0.5 * float(np.ptp(f)), 1e-12)


def _columns(o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray) -> np.ndarray:
    """Real design matrix (2 channels lines, p) of the whitened nuisance terms (module doc)."""
    cols: list[np.ndarray] = []
    x = _unit(f)
    for j in range(GAIN_DEGREE + 1):
        g = Hm * (x ** j)[None, :] / sig
        cols += [g, 1j * g]
    for i in range(Hm.shape[0]):  # per-channel real gains: placed right after the common gain (priors)
        e = np.zeros(Hm.shape, dtype=complex)
        e[i] = Hm[i] / sig[i]
        cols.append(e)
    s = 2j * np.pi * f + (1.0 / o.exp_tau_s if o.exp_tau_s else 0.0)
    for i, c in enumerate(o.channels):
        e = np.zeros(Hm.shape, dtype=complex)
        e[i] = s ** _ORDER.get(c.quantity, 2) / sig[i]
        cols.append(e)
    A = np.array([c.ravel() for c in cols]).T
    return np.vstack([A.real, A.imag])


def _lstsq(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """min ||A x - b|| and the numerical rank of A, as ``numpy.linalg.lstsq(A, b, rcond=None)`` (the
    minimum-norm solution on the singular values above eps max(m, n) s_max) of the COLUMN-SCALED
    matrix, through the triangular factor of the QR factorisation of [A D^-1 b] (R and Q^T b at once;
    then the SVD of the small R): ~2x faster than lstsq for these tall matrices (2 ch lines x ~20),
    and whitened_residual is called at every residual evaluation of every fit (profiled).

    Column scaling (D = the columns' 2-norms, a zero column left at 1): the whitened nuisance columns
    span ~30 orders of magnitude (a gain column ~|H| / sigma ~ 1e2, an acceleration upper residual
    (2 pi f)^2 / sigma up to ~3e26), so unscaled cond(A) is set by the units, not by the problem; the
    rank test eps s_max then judges the small columns against the largest and the solution carries
    round-off of order eps cond(A) ~ 1e-8 that differs between runs (BLAS blocking follows memory
    alignment) and between cache states, enough to move a fit's path. Scaled, cond is that of the
    columns' directions (~1e2-1e3 on the benchmark's recordings), the rank is the directions' rank,
    and x = D^-1 y is exact to ~eps cond. A scaling by powers of two would be exact in floating point;
    the 2-norm is used because it is what the conditioning depends on, and the rescaling error
    (~1 ulp per element) is far below the solution's round-off."""
    m, n = A.shape
    d = np.sqrt(np.einsum("ij,ij->j", A, A))
    d[~(d > 0.0)] = 1.0
    As = A / d
    Rb = np.linalg.qr(np.column_stack([As, b]), mode="r")
    R, c = Rb[:n, :n], Rb[:n, n]
    U, sv, Vt = np.linalg.svd(R)
    rank = int(np.sum(sv > np.finfo(float).eps * max(m, n) * (sv[0] if sv.size else 0.0)))
    y = Vt[:rank].T @ ((U[:, :rank].T @ c) / sv[:rank])
    return y / d, rank


def profiles(n_channels: int, n_lines: int) -> bool:
    """Whether a run of that size gets its nuisance terms (at least 4 residuals per parameter)."""
    return 2 * n_channels * n_lines >= 8 * (2 * (GAIN_DEGREE + 1) + 2 * n_channels)


def n_prior_rows(n_channels: int, n_lines: int) -> int:
    """Prior residuals :func:`whitened_residual` appends for a run of that size (0, or 2 (deg + 1)
    for the common gain + one per channel gain)."""
    return 2 * (GAIN_DEGREE + 1) + n_channels if profiles(n_channels, n_lines) else 0


def channel_gain_prior(o) -> float:
    """Prior std of the channel gains of FrfObs ``o``: ``CHANNEL_GAIN_PRIOR`` for runs estimated from
    recorded hits (``o.hits``) and for FRF files (``o.from_file``: an analyser's H1 carries the
    sensor's calibration error unchanged, as a run's H1 estimated here does); ~0 (the gains held at
    zero, the residual count unchanged) for shaker runs, not yet measured with them.

    The FRF-file gains were off while a free test's hub-mass fit fell to 2.3 kg (truth 15) with them
    on: not the gains' doing (the 15 kg basin fits better with them, chi2 2354 against 2929) but the
    hub-mass start chosen by one evaluation, which the gains reordered
    (:data:`mew.diagnose.hypotheses.HUB_MASS_BASINS`). What a flat real gain per sensor can mimic of a
    hub mass: the hub couples only to n = 1 (smeared foundation, uniform ring), so the hub's change
    of the FRF is dH_1(omega) cos(theta_c - theta_e) on every sensor c; a gain gives a_c H_c(omega),
    H_c the sum over all n. Equal only where n = 1 dominates H_c and dH_1 / H_1 is flat: below the
    n = 2 pair, where a free wheel's FRF is the total-mass line 1 / (m_ring + m_hub) and a change of
    the hub mass is a change of scale -dm / m_total, the same on every sensor: the common gain's
    direction (degree 0 of g(f), 5 % prior), not a per-sensor one. Above it, the n >= 2 modes are not
    moved by the hub, a gain would scale them too, and the n = 1 peak's position is no gain's."""
    if getattr(o, "hits", None) is not None or getattr(o, "from_file", False):
        return CHANNEL_GAIN_PRIOR
    return 1e-9


def _prior_weights(n_channels: int, channel_prior: float = CHANNEL_GAIN_PRIOR) -> np.ndarray:
    """1 / prior std of the prior'd coefficients, in column order: common gain (Re, Im by degree),
    then the channel gains."""
    common = np.repeat(1.0 / np.asarray(GAIN_PRIOR[: GAIN_DEGREE + 1], dtype=float), 2)
    return np.concatenate([common, np.full(n_channels, 1.0 / channel_prior)])


def _solve(o, Hm: np.ndarray, m: np.ndarray, tie: GainTie | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, np.ndarray] | None:
    """MAP fit of the nuisance terms at the lines ``m``: (d whitened raw residual (channels, lines),
    r the profiled residual (channels, lines), beta in the column order of :func:`_columns`, prior
    weights, rank, the prior rows' residuals), or None when the run is too small to profile. Solved by
    :func:`_solve_gram` (``ROUTE`` "gram": the normal equations, tied or not) unless its matrix is
    ill-conditioned; then (and with ``ROUTE`` "qr") by :func:`_solve_blocks` (the per-channel columns
    eliminated channel by channel), the dense route :func:`_solve_dense` when a channel's own columns
    are (numerically) dependent. With ``tie`` the
    common gain's prior rows are the tie's (module doc) when it has one for this run (solved by
    :func:`_solve_stacked`: the dense prior rows couple the channel gains with the common gain, so the
    channels cannot be eliminated one by one as :func:`_solve_blocks` does), and the run's posterior is
    given to it (its covariance by :func:`_gain_covariance_blocks`)."""
    sig = noise_sigma(o)[:, m] * np.sqrt(o.noise.inflation)
    d = (o.H[:, m] - Hm) / sig
    if not profiles(d.shape[0], d.shape[1]):
        return None
    f = o.freq[m]
    prior = _prior_weights(d.shape[0], channel_gain_prior(o))
    tp = tie.prior(o, f) if tie is not None else None
    if tp is not None:  # tied: the prior rows of the gains (common and channel) are W (x - mu), dense
        mu, cov = tp
        W = np.linalg.cholesky(np.linalg.inv(cov)).T  # W^T W = cov^-1
        gram = _solve_gram(o, f, Hm, sig, d, prior, W, W @ mu) if ROUTE == "gram" else None
        r, beta, rank = gram[:3] if gram is not None else _solve_stacked(o, f, Hm, sig, d, prior, W, W @ mu)
        return d, r, beta, prior, rank, W @ (beta[:prior.size] - mu)
    wants = tie is not None and tie.wants(o)
    gram = _solve_gram(o, f, Hm, sig, d, prior, covariance=wants) if ROUTE == "gram" else None
    if gram is not None:
        r, beta, rank, cov = gram
    else:
        sol = _solve_blocks(o, f, Hm, sig, d, prior)
        if sol is None:
            sol = _solve_dense(o, f, Hm, sig, d, prior)
        r, beta, rank = sol
        cov = _gain_covariance_blocks(o, f, Hm, sig, prior) if wants else None
    if wants:
        tie.record(o, f, beta[:prior.size], cov)
    return d, r, beta, prior, rank, beta[:prior.size] * prior


def _gain_covariance(o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """Posterior covariance of the prior'd coefficients (common gain, channel gains) of one run's
    nuisance fit, the upper residuals profiled: the inverse information of :func:`_columns` and the
    prior rows, that block. The dense reference of :func:`_gain_covariance_blocks` (which the tie uses)."""
    A = _columns(o, f, Hm, sig)
    d = np.sqrt(np.einsum("ij,ij->j", A, A))
    d[~(d > 0.0)] = 1.0
    As = A / d
    info = As.T @ As
    k = prior.size
    info[np.arange(k), np.arange(k)] += (prior / d[:k]) ** 2
    return (np.linalg.pinv(info) / np.outer(d, d))[:k, :k]


def _solve_dense(o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray, d: np.ndarray, prior: np.ndarray,
                 W: np.ndarray | None = None, w0: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, int]:
    """The nuisance MAP fit as one dense least squares of :func:`_columns` and the prior rows (the
    reference route of :func:`_solve_blocks`): (r profiled residual, beta, rank). ``W``, ``w0``:
    the prior rows W x - w0 of the prior'd coefficients x (common gain, channel gains; default
    diag(prior), 0)."""
    A = _columns(o, f, Hm, sig)
    P = np.zeros((prior.size, A.shape[1]))
    P[np.arange(prior.size), np.arange(prior.size)] = prior
    rhs_p = np.zeros(prior.size)
    if W is not None:
        P[:, :prior.size] = W
        rhs_p = w0
    dr = np.concatenate([d.real.ravel(), d.imag.ravel()])
    beta, rank = _lstsq(np.vstack([A, P]), np.concatenate([dr, rhs_p]))
    rr = dr - A @ beta
    return (rr[: d.size] + 1j * rr[d.size:]).reshape(d.shape), beta, int(rank)


def _solve_blocks(o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray, d: np.ndarray, prior: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, int] | None:
    """The same MAP fit as :func:`_solve_dense`, exploiting the design's structure (written here: no
    library solves a block-angular least squares): each channel's own two columns (its real gain, with
    its prior row, and its upper residual) touch only that channel's rows, so they are eliminated
    channel by channel (a batched QR of (channels, 2 lines + 1, 2) blocks; the residual of channel c
    is (I - Q_c Q_c^T)(b_c - G_c g)), leaving a least squares in the 2 (GAIN_DEGREE + 1) common-gain
    coefficients g alone (the projected rows and g's prior rows, column-scaled, :func:`_lstsq`).
    In exact arithmetic this is the dense solution; the cost per call drops from a QR of
    (2 channels lines) x (8 + 2 channels) to one of x 8 (profiled: the dense solve was ~30 % of a
    diagnosis). Returns None when a channel's block is numerically rank-deficient (the dense route
    then decides the rank)."""
    n_ch, L = d.shape
    ng = 2 * (GAIN_DEGREE + 1)
    x = _unit(f)
    Z = Hm / sig  # (ch, L) whitened model FRF: the gain columns' complex values
    # common gain columns, real rows per channel [Re; Im]: Z x^j and i Z x^j
    Zx = Z[:, :, None] * np.stack([x ** j for j in range(GAIN_DEGREE + 1)], axis=1)[None]  # (ch, L, deg+1)
    G = np.empty((n_ch, 2 * L + 1, ng))
    G[:, :L, 0::2], G[:, L:2 * L, 0::2] = Zx.real, Zx.imag
    G[:, :L, 1::2], G[:, L:2 * L, 1::2] = -Zx.imag, Zx.real
    G[:, 2 * L, :] = 0.0
    s_ = 2j * np.pi * f + (1.0 / o.exp_tau_s if o.exp_tau_s else 0.0)
    U = np.stack([s_ ** _ORDER.get(c.quantity, 2) for c in o.channels]) / sig  # (ch, L) upper residuals
    C = np.zeros((n_ch, 2 * L + 1, 2))
    C[:, :L, 0], C[:, L:2 * L, 0], C[:, 2 * L, 0] = Z.real, Z.imag, prior[ng:]
    C[:, :L, 1], C[:, L:2 * L, 1] = U.real, U.imag
    b = np.zeros((n_ch, 2 * L + 1))
    b[:, :L], b[:, L:2 * L] = d.real, d.imag
    cn = np.sqrt(np.einsum("cij,cij->cj", C, C))
    cn[~(cn > 0.0)] = 1.0
    Q, R = np.linalg.qr(C / cn[:, None, :])
    rd = np.abs(np.diagonal(R, axis1=1, axis2=2))
    if not np.all(rd > np.finfo(float).eps * (2 * L + 1) * 1e3):
        return None
    Gp = G - Q @ np.einsum("cij,cik->cjk", Q, G)
    bp = b - np.einsum("cij,cj->ci", Q, np.einsum("cij,ci->cj", Q, b))
    Ared = np.vstack([Gp.reshape(-1, ng), np.diag(prior[:ng])])
    g, rank_g = _lstsq(Ared, np.concatenate([bp.ravel(), np.zeros(ng)]))
    res = bp - Gp @ g  # (ch, 2L + 1): data rows, then the channel-gain prior row (-w a_c)
    # the channels' own coefficients: R_c (cn * [a_c, u_c]) = Q_c^T (b_c - G_c g)
    rhs = np.einsum("cij,ci->cj", Q, b - G @ g)
    loc = np.linalg.solve(R, rhs[..., None])[..., 0] / cn
    beta = np.concatenate([g, loc[:, 0], loc[:, 1]])
    r = res[:, :L] + 1j * res[:, L:2 * L]
    return r, beta, int(rank_g) + 2 * n_ch


def _design_blocks(o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The whitened design of :func:`_columns` in complex per-channel form: (Zx (channels, lines,
    deg + 1) the gain polynomial's columns Z x^j (its i Z x^j columns are i times them), Z = Hm / sig
    (channels, lines) the channel gains' columns, U (channels, lines) the upper residuals' columns)."""
    x = _unit(f)
    Z = Hm / sig
    Zx = Z[:, :, None] * (x[:, None] ** np.arange(GAIN_DEGREE + 1)[None, :])[None]
    s_ = 2j * np.pi * f + (1.0 / o.exp_tau_s if o.exp_tau_s else 0.0)
    U = np.stack([s_ ** _ORDER.get(c.quantity, 2) for c in o.channels]) / sig
    return Zx, Z, U


def _column_norms(Zx: np.ndarray, Z: np.ndarray, U: np.ndarray, Pm: np.ndarray) -> np.ndarray:
    """2-norms of the columns of the augmented design [A; P] (:func:`_columns` and the prior rows ``Pm``
    (q, q) on the prior'd coefficients) from its complex blocks (:func:`_design_blocks`), a zero
    column's set to 1: what :func:`_lstsq` scales by (a gain pair's Re and Im columns share the data
    rows' norm |Z x^j|; their prior rows may differ)."""
    ng, n_ch = 2 * Zx.shape[2], Z.shape[0]
    p = ng + 2 * n_ch
    n2 = np.empty(p)
    n2[0:ng:2] = n2[1:ng:2] = np.einsum("clj,clj->j", Zx.real, Zx.real) + np.einsum("clj,clj->j", Zx.imag, Zx.imag)
    n2[ng:ng + n_ch] = np.einsum("cl,cl->c", Z.real, Z.real) + np.einsum("cl,cl->c", Z.imag, Z.imag)
    n2[ng + n_ch:] = np.einsum("cl,cl->c", U.real, U.real) + np.einsum("cl,cl->c", U.imag, U.imag)
    n2[:Pm.shape[1]] += np.einsum("ij,ij->j", Pm, Pm)
    dn = np.sqrt(n2)
    dn[~(dn > 0.0)] = 1.0
    return dn


def _channel_blocks(Zx: np.ndarray, Z: np.ndarray, U: np.ndarray, dn: np.ndarray, extra: int = 0) -> np.ndarray:
    """Each channel's data rows of the column-scaled design, (channels, 2 lines, 2 (deg + 1) + 2 + extra):
    rows [Re; Im] of its lines, columns the common gain (Re, Im by degree), its own gain a_c and upper
    residual u_c, then ``extra`` columns left for the caller (a right-hand side)."""
    n_ch, L, D = Zx.shape
    ng = 2 * D
    B = np.empty((n_ch, 2 * L, ng + 2 + extra))
    Zg, Zi = Zx / dn[0:ng:2], Zx / dn[1:ng:2]  # a column pair's norms differ by its prior rows (tied)
    B[:, :L, 0:ng:2], B[:, L:, 0:ng:2] = Zg.real, Zg.imag
    B[:, :L, 1:ng:2], B[:, L:, 1:ng:2] = -Zi.imag, Zi.real
    Za = Z / dn[ng:ng + n_ch, None]
    Uu = U / dn[ng + n_ch:, None]
    B[:, :L, ng], B[:, L:, ng] = Za.real, Za.imag
    B[:, :L, ng + 1], B[:, L:, ng + 1] = Uu.real, Uu.imag
    return B


def _stack(Rc: np.ndarray, Pm_scaled: np.ndarray, extra: int = 0) -> np.ndarray:
    """The reduced least squares of :func:`_solve_stacked`: the channels' triangular factors ``Rc``
    (channels, k, 2 (deg + 1) + 2 + extra), k = 2 (deg + 1) + 2, each placed on the common gain's
    columns and its channel's two columns, then the scaled prior rows (q, q) on the prior'd
    coefficients: (channels k + q, p + extra)."""
    n_ch, k = Rc.shape[0], Rc.shape[1]
    ng = k - 2
    p = ng + 2 * n_ch
    q = Pm_scaled.shape[0]
    S = np.zeros((n_ch * k + q, p + extra))
    Sv = S[: n_ch * k].reshape(n_ch, k, p + extra)
    idx = np.arange(n_ch)
    Sv[:, :, :ng] = Rc[:, :, :ng]
    Sv[idx, :, ng + idx] = Rc[:, :, ng]
    Sv[idx, :, ng + n_ch + idx] = Rc[:, :, ng + 1]
    Sv[:, :, p:] = Rc[:, :, ng + 2:]
    S[n_ch * k:, :q] = Pm_scaled
    return S


def _solve_stacked(o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray, d: np.ndarray, prior: np.ndarray,
                   W: np.ndarray | None = None, w0: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """:func:`_solve_dense` (the same column-scaled least squares, arguments and returns) solved through
    the design's structure (written here: no library solves a block-angular least squares with dense
    prior rows). Every data row of channel c touches only the common gain's 2 (deg + 1) columns, that
    channel's gain a_c and its upper residual u_c, so each channel's 2 lines rows [G_c z_c U_c | b_c]
    (column-scaled by the FULL augmented matrix's column norms, as :func:`_lstsq` scales) are reduced
    to their triangular factor R_c (batched QR: an orthogonal map of the channel's rows, which leaves
    every solution and the singular values of the whole design unchanged); the channels' R_c rows and
    the prior rows (diagonal, or the tie's dense W on the prior'd coefficients) are stacked into a
    (channels (2 (deg + 1) + 2) + prior rows) x p least squares, solved as :func:`_lstsq` does (QR of
    the stacked matrix with its right-hand side, SVD of the small R, numpy's rank rule with the FULL
    row count). The profiled residual is then formed in complex arithmetic, d_c - Z_c (g(x) + a_c) -
    u_c U_c. In exact arithmetic this is the dense solution; the QR touches (2 lines) x (2 deg + 5)
    per channel instead of (2 channels lines) x p once (tested to 1e-10: tests/test_nuisance_stacked.py)."""
    n_ch, L = d.shape
    D = GAIN_DEGREE + 1
    ng = 2 * D
    q = prior.size
    p = ng + 2 * n_ch
    Zx, Z, U = _design_blocks(o, f, Hm, sig)
    Pm = np.diag(prior) if W is None else W  # prior rows on the prior'd coefficients (q, q)
    dn = _column_norms(Zx, Z, U, Pm)
    B = _channel_blocks(Zx, Z, U, dn, extra=1)
    B[:, :L, -1], B[:, L:, -1] = d.real, d.imag
    Rc = np.linalg.qr(B, mode="r")[:, : ng + 2, :]  # (channels, ng + 2, ng + 3): the rows that carry the fit
    S = _stack(Rc, Pm / dn[None, :q], extra=1)
    S[n_ch * (ng + 2):, p] = 0.0 if w0 is None else w0
    Rb = np.linalg.qr(S, mode="r")
    R, c = Rb[:p, :p], Rb[:p, p]
    Us, sv, Vt = np.linalg.svd(R)
    m_full = 2 * n_ch * L + q
    rank = int(np.sum(sv > np.finfo(float).eps * max(m_full, p) * (sv[0] if sv.size else 0.0)))
    beta = (Vt[:rank].T @ ((Us[:, :rank].T @ c) / sv[:rank])) / dn
    g = (_unit(f)[:, None] ** np.arange(D)[None, :]) @ (beta[0:ng:2] + 1j * beta[1:ng:2])
    r = d - Z * (g[None, :] + beta[ng:ng + n_ch, None]) - beta[ng + n_ch:, None] * U
    return r, beta, rank


def _normal_blocks(Yh: np.ndarray, Y: np.ndarray | None, v: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
    """Per channel c, the complex inner products of the whitened design's complex columns ``Y``
    (channels, lines, deg + 3: Z x^j, then Z, then U; :func:`_design_blocks`; ``Yh`` its conjugate
    transpose per channel) with themselves and with ``v`` (channels, lines): (G (channels, deg + 3,
    deg + 3) = Y_c^H Y_c, None when ``Y`` is None (the refinement needs only h); h (channels, deg + 3)
    = Y_c^H v_c)."""
    return (None if Y is None else Yh @ Y), (Yh @ v[:, :, None])[:, :, 0]


def _real_normal(G: np.ndarray, n_ch: int) -> np.ndarray:
    """The real normal matrix A^T A (p, p) of :func:`_columns` (common gain Re, Im by degree, channel
    gains, upper residuals) from the per-channel complex Gram blocks ``G`` of :func:`_normal_blocks`.
    The stacked [Re; Im] rows' inner product of complex columns u, v is Re(u^H v): for u = Z x^j, v =
    Z x^k and their i-multiples, [[Re G, -Im G], [Im G, Re G]] (as :func:`_gram`); a channel's own
    columns (real coefficients) touch its own rows only."""
    D = G.shape[1] - 2
    ng = 2 * D
    p = ng + 2 * n_ch
    N = np.zeros((p, p))
    Gc = G[:, :D, :D].sum(axis=0)
    N[0:ng:2, 0:ng:2] = N[1:ng:2, 1:ng:2] = Gc.real
    N[0:ng:2, 1:ng:2] = -Gc.imag
    N[1:ng:2, 0:ng:2] = Gc.imag
    idx = np.arange(n_ch)
    for k, cols in ((D, ng + idx), (D + 1, ng + n_ch + idx)):  # common rows x channel columns
        blk = G[:, :D, k].T  # (D, channels): sum over lines of conj(Z x^j) Y_k
        N[0:ng:2, cols] = blk.real
        N[1:ng:2, cols] = blk.imag  # Re((i u)^H v) = Im(u^H v)
        N[cols, 0:ng:2] = blk.real.T
        N[cols, 1:ng:2] = blk.imag.T
    ia, iu = ng + idx, ng + n_ch + idx
    N[ia, ia] = G[:, D, D].real
    N[iu, iu] = G[:, D + 1, D + 1].real
    N[ia, iu] = N[iu, ia] = G[:, D, D + 1].real
    return N


def _real_rhs(h: np.ndarray) -> np.ndarray:
    """A^T v (p,) for the whitened data v (real [Re; Im] rows) from the per-channel complex products
    ``h`` = Y_c^H v_c of :func:`_normal_blocks`: Re for a column u, Im for its i-multiple
    (Re((i u)^H v) = Im(u^H v)), Re for the channels' real coefficients."""
    D = h.shape[1] - 2
    hc = h[:, :D].sum(axis=0)
    out = np.empty(2 * D + 2 * h.shape[0])
    out[0:2 * D:2], out[1:2 * D:2] = hc.real, hc.imag
    out[2 * D:2 * D + h.shape[0]] = h[:, D].real
    out[2 * D + h.shape[0]:] = h[:, D + 1].real
    return out


def _solve_gram(o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray, d: np.ndarray, prior: np.ndarray,
                W: np.ndarray | None = None, w0: np.ndarray | None = None, *, covariance: bool = False
                ) -> tuple[np.ndarray, np.ndarray, int, np.ndarray | None] | None:
    """The MAP fit of :func:`_solve_dense` (the same least squares of :func:`_columns` with the prior
    rows: diag(``prior``), or ``W`` x - ``w0`` on the prior'd coefficients) by its normal equations:
    (r profiled residual (channels, lines), beta, rank, the prior'd coefficients' posterior covariance
    when ``covariance``, else None), or None when the column-scaled normal matrix's eigenvalue ratio is
    below :data:`GRAM_COND` (then the QR route decides, rank included).

    Why (written here: no library solves a block-angular least squares with dense prior rows): every
    data row of channel c touches the common gain's 2 (deg + 1) columns and that channel's two, so
    A^T A and A^T d are sums of per-channel complex inner products of deg + 3 columns over the lines
    (one batched complex product, :func:`_normal_blocks`), a p x p matrix (p = 2 (deg + 1) + 2 channels)
    instead of the QR of (2 channels lines) rows that was 60-75 % of a residual evaluation (profiled,
    docs/DECISIONS.md). The normal equations square the condition number: the matrix is column-scaled
    (the augmented columns' 2-norms, as :func:`_lstsq` scales: cond(A) ~1e2-1e3 on the benchmark's
    recordings), solved through its eigen-decomposition, and the solution refined by one step on the
    residual formed in complex arithmetic (the gradient A^T r - P^T (P x - w0) from the same products;
    a Newton step on the quadratic, which removes what the squared conditioning cost the first solve).
    The covariance (the reference run's, :func:`_gain_covariance_blocks`) is the same inverse,
    (A^T A + P^T P)^-1, from the same decomposition. Full rank whenever taken (the eigenvalue floor is far above the QR route's rank
    cut eps max(m, p))."""
    n_ch, L = d.shape
    D = GAIN_DEGREE + 1
    ng = 2 * D
    q = prior.size
    Zx, Z, U = _design_blocks(o, f, Hm, sig)
    Y = np.concatenate([Zx, Z[:, :, None], U[:, :, None]], axis=2)  # (ch, L, D + 2)
    Yh = np.conj(np.swapaxes(Y, 1, 2))
    G, h = _normal_blocks(Yh, Y, d)
    N = _real_normal(G, n_ch)
    b = _real_rhs(h)
    if W is None:
        N[np.arange(q), np.arange(q)] += prior ** 2
    else:
        N[:q, :q] += W.T @ W
        b[:q] += W.T @ w0
    dn = np.sqrt(np.diag(N).copy())
    dn[~(dn > 0.0)] = 1.0
    ev, V = np.linalg.eigh(N / np.outer(dn, dn))
    if not (ev[0] > GRAM_COND * ev[-1]) or not np.all(np.isfinite(ev)):
        return None

    def solve(rhs: np.ndarray) -> np.ndarray:
        return (V @ ((V.T @ (rhs / dn)) / ev)) / dn

    xpow = _unit(f)[:, None] ** np.arange(D)[None, :]

    def residual(beta: np.ndarray) -> np.ndarray:
        g = xpow @ (beta[0:ng:2] + 1j * beta[1:ng:2])
        return d - Z * (g[None, :] + beta[ng:ng + n_ch, None]) - beta[ng + n_ch:, None] * U

    beta = solve(b)
    r = residual(beta)
    grad = _real_rhs(_normal_blocks(Yh, None, r)[1])  # the Gram is the same: only Y^H r
    grad[:q] -= prior ** 2 * beta[:q] if W is None else W.T @ (W @ beta[:q] - w0)
    beta = beta + solve(grad)
    r = residual(beta)
    cov = ((V / ev) @ V.T / np.outer(dn, dn))[:q, :q] if covariance else None
    return r, beta, ng + 2 * n_ch, cov


class StackedQR:
    """The thin QR of the column-scaled augmented design [A; P] / dn of one run (:func:`_columns` and
    the prior rows ``Pm`` on the prior'd coefficients) in factored form, Q = diag(Q_c, I) Q_s (the
    channels' thin factors of :func:`_channel_blocks`, then the stacked reduced matrix's), R = R_s: the
    same Q Q^T, R^T R and R^-1 Q^T as the dense ``numpy.linalg.qr`` of that matrix (up to the signs of
    R's rows, which every product used cancels). Vectors are in the dense row order of the residual
    ([Re; Im] of the channel-major lines, then the prior rows). For the analytic Jacobian's projection
    (mew.diagnose.jacobian), which applied the dense Q of a (2 channels lines) x p matrix."""

    def __init__(self, o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray, Pm: np.ndarray) -> None:
        self.blocks = _design_blocks(o, f, Hm, sig)
        Zx, Z, U = self.blocks
        self.n_ch, self.L = Z.shape
        self.q = Pm.shape[0]
        self.dn = _column_norms(Zx, Z, U, Pm)
        self.Qc, Rc = np.linalg.qr(_channel_blocks(Zx, Z, U, self.dn))  # (ch, 2L, k), (ch, k, k)
        self.Qs, self.R = np.linalg.qr(_stack(Rc, Pm / self.dn[None, : self.q]))
        self.rows = 2 * self.n_ch * self.L + self.q

    def _split(self, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dense-order rows (rows, k) as per-channel blocks (ch, 2L, k) and the prior rows (q, k)."""
        n, L = self.n_ch, self.L
        k = V.shape[1]
        data = V[: 2 * n * L].reshape(2, n, L, k).transpose(1, 0, 2, 3).reshape(n, 2 * L, k)
        return data, V[2 * n * L:]

    def qt(self, V: np.ndarray) -> np.ndarray:
        """Q^T V (p, k) for V (rows, k) in the dense row order."""
        data, prior = self._split(V)
        t = np.concatenate([np.einsum("cij,cik->cjk", self.Qc, data).reshape(-1, V.shape[1]), prior])
        return self.Qs.T @ t

    def qm(self, y: np.ndarray) -> np.ndarray:
        """Q y (rows, k) in the dense row order for y (p, k)."""
        n, L = self.n_ch, self.L
        t = self.Qs @ y
        kc = self.Qc.shape[2]
        data = self.Qc @ t[: n * kc].reshape(n, kc, y.shape[1])  # (ch, 2L, k)
        data = data.reshape(n, 2, L, y.shape[1]).transpose(1, 0, 2, 3).reshape(2 * n * L, y.shape[1])
        return np.concatenate([data, t[n * kc:]])


def _gram(Xa: tuple, Xb: tuple) -> np.ndarray:
    """Real inner products of the design columns (:func:`_columns` order: common gain Re, Im by degree,
    channel gains, upper residuals) of two whitened designs in complex block form (:func:`_design_blocks`;
    ``Xa`` may carry a leading batch axis, its U None for designs without upper-residual columns, whose
    rows are then zero): (..., p, p). The stacked [Re; Im] rows' inner product of complex vectors u, v is
    Re(u^H v): for the pair (Z x^j, i Z x^j) against (Z' x^k, i Z' x^k), with G = sum conj(Z x^j) Z' x^k,
    [[Re G, -Im G], [Im G, Re G]]; the channel columns touch their own channel's rows only."""
    Zxa, Za, Ua = Xa
    Zxb, Zb, Ub = Xb
    D = Zxb.shape[2]
    ng, n_ch = 2 * D, Zb.shape[0]
    p = ng + 2 * n_ch
    lead = Za.shape[:-2]
    out = np.zeros((*lead, p, p))
    ia, iu = ng + np.arange(n_ch), ng + n_ch + np.arange(n_ch)

    def pair(rows_re, rows_im, cols_re, cols_im, G):  # the real 2 x 2 pattern of a complex inner product
        out[..., rows_re, cols_re] = G.real
        out[..., rows_im, cols_im] = G.real
        out[..., rows_re, cols_im] = -G.imag
        out[..., rows_im, cols_re] = G.imag

    Gc = np.einsum("...clj,clk->...jk", Zxa.conj(), Zxb)
    pair(slice(0, ng, 2), slice(1, ng, 2), slice(0, ng, 2), slice(1, ng, 2), Gc)
    for Yb, cols in ((Zb, ia), (Ub, iu)):  # common rows (a) x channel columns (b)
        blk = np.einsum("...clj,cl->...jc", Zxa.conj(), Yb)
        out[..., 0:ng:2, cols] = blk.real
        out[..., 1:ng:2, cols] = blk.imag  # Re(-i u^H v) = Im(u^H v)
    for Ya, rows in ((Za, ia), (Ua, iu)):  # channel rows (a) x common columns (b)
        if Ya is None:
            continue
        blk = np.einsum("...cl,clk->...ck", Ya.conj(), Zxb)
        out[..., rows, 0:ng:2] = blk.real
        out[..., rows, 1:ng:2] = -blk.imag  # Re(i u^H v) = -Im(u^H v)
        for Yb, cols in ((Zb, ia), (Ub, iu)):
            out[..., rows, cols] = np.einsum("...cl,cl->...c", Ya.conj(), Yb).real
    return out


def _gain_covariance_blocks(o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """:func:`_gain_covariance` (the same normal-equation matrix of the column-scaled design, its pinv)
    with A^T A formed from the per-channel complex design (:func:`_design_blocks`, :func:`_gram`)
    instead of the dense (2 channels lines) x p matrix."""
    X = _design_blocks(o, f, Hm, sig)
    info = _gram(X, X)
    d = np.sqrt(np.diag(info).copy())
    d[~(d > 0.0)] = 1.0
    info = info / np.outer(d, d)
    k = prior.size
    info[np.arange(k), np.arange(k)] += (prior / d[:k]) ** 2
    return (np.linalg.pinv(info) / np.outer(d, d))[:k, :k]


def whitened_residual(o, Hm: np.ndarray, mask: np.ndarray | None = None, *, profile: bool = True,
                      tie: GainTie | None = None) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """Whitened residual of FrfObs ``o`` against model FRFs ``Hm`` at the lines ``mask`` (all when
    None), with the nuisance terms profiled out (``profile``): a MAP estimate, the gain coefficients
    under the Gaussian prior ``GAIN_PRIOR`` (so that a gain cannot grow to take up a misfit of the
    physics), the channel gains under ``CHANNEL_GAIN_PRIOR``, the upper residuals free. Returns
    (r complex (channels, lines), p = nuisance parameters, g = the fitted common gain error at the
    lines, prior = the prior's residuals coefficient / prior std: part of the objective,
    ``n_prior_rows`` of them). ``tie``: the pass's :class:`GainTie` (the common gain of a hammer's
    later run tied to its first run's; its prior residuals are then W (g - g_1), module doc)."""
    m = np.ones(len(o.freq), dtype=bool) if mask is None else mask
    f = o.freq[m]
    sol = _solve(o, Hm, m, tie) if profile else None
    if sol is None:
        sig = noise_sigma(o)[:, m] * np.sqrt(o.noise.inflation)
        return (o.H[:, m] - Hm) / sig, 0, np.zeros(len(f), dtype=complex), np.zeros(0)
    d, r, beta, prior, rank, pres = sol
    x = _unit(f)
    g = sum((beta[2 * j] + 1j * beta[2 * j + 1]) * x ** j for j in range(GAIN_DEGREE + 1))
    return r, rank, np.asarray(g, dtype=complex), pres


def channel_gains(o, Hm: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """The fitted real gain error a_c [-] of every channel of FrfObs ``o`` (H_meas ~ (1 + g(f) + a_c)
    H_model + upper residual), zeros when the run is too small to profile."""
    m = np.ones(len(o.freq), dtype=bool) if mask is None else mask
    sol = _solve(o, Hm, m)
    if sol is None:
        return np.zeros(len(o.channels))
    k = 2 * (GAIN_DEGREE + 1)
    return np.asarray(sol[2][k: k + len(o.channels)], dtype=float)


__all__ = ["CHANNEL_GAIN_PRIOR", "GAIN_DEGREE", "GAIN_PRIOR", "GAIN_TIE", "GainTie", "TIE_PRIOR", "channel_gains",
           "force_window_error", "hammer_key", "noise_sigma", "n_prior_rows",
           "profiles", "whitened_residual"]
