"""Slack hinges in free runs: the tension-only response to every recorded hit.

Shared by the synthetic truth (:mod:`mew.diagnose.synth`) and the diagnosis (the ``slack_hinges``
hypothesis for free runs hit at different levels, :mod:`mew.diagnose.hypotheses`), so that both model
the same physics.

A hinge of the ``slack_hinges`` term is a clasp of tension-only springs (its quadrature points, weight
w_p) with pre-tension T0: taut a point carries w_p (T0 + kappa_r x_p) (x_p its radial elongation), slack
nothing. The all-taut model is linear; the tension-only wheel is that model plus the force a slack
point cannot carry, c_p = w_p min(0, T0 + kappa_r x_p) (:func:`clipped_forces`: solved together with the
recorded hammer force, stepping the model's complex modes at fs / 16). The run's H1 FRF is then the
linear one plus the clipped forces' response through the estimate's own exponential window and hit
average (:func:`clipped_correction`, :func:`predict_slack_frf`). Exact for the term's hinges up to the
step (tests/test_slack_fe.py: the clipped impulse within 0.02 % of DOP853 by the exponential midpoint
rule, and the FE truth's level change within 2-4 %).
A slack point keeps its dashpot (as the FE truth's; a 6 % share of its force at 150 Hz).

What a slack hinge loses: a hinge is a pin-jointed link from hub to ring carrying only its own axial
force T = T0 + kappa_r x; its tangential stiffness (T / L for a bare link) exists only through that
force. So a slack point loses its radial spring (c_p above) and its tangential share s_p
(:func:`tangential_shares`: w_p kappa_v, or for the identified k_v < 0, which the term keeps smeared,
the smeared integral over the clasp, w_p R k_v delta): the marching adds d_p = s_p v_p along the
point's tangential row while it is slack. Binary (the taut share is the identified one, not scaled
with T), so a hit that slackens nothing is the linear model exactly (docs/DECISIONS.md 75).

What it predicts: the hinges near the hammer go slack during and just after a hard hit, for
milliseconds; the force they cannot carry acts as a second, lagging force near the hammer, so the hard
run's FRF changes in amplitude and phase (on the FE truth, 25 % of |H| at 250 N pre-tension and 1500 N
hits) while the mode frequencies move by a few hundredths of a bandwidth. Signatures: 'response change
growing with excitation level' or 'shift growing with excitation level' (:mod:`mew.diagnose.locate`).

The describing-function route it replaces (:func:`describing_gain`, :func:`hit_gains`,
:func:`hinge_gain_system`: each hinge's spring and dashpot scaled by the first-harmonic gain of a
tension-only spring under a sinusoid of its peak deflection, 1/2 + alpha/pi + r cos(alpha)/pi with
r = x0 / a, alpha = asin r) holds the peak softening over the whole record; on the FE truth it predicted
0.65 bandwidths of n = 1 shift where the FE shows 0.004. It is kept for benchmarks/slack_fe.py's
comparison and :func:`mew.diagnose.synth.slack_system`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace

import numpy as np

from mew.diagnose.channels import Channel
from mew.diagnose.slack_march import Marcher, fine_dft, fine_forces, windowed_force_dft
from mew.linear import first_order_matrix
from mew.system import System
from mew.terms.base import gauss_points
from mew.terms.hinges import hinge_constants, hinge_rows

#: clasp width of slack hinges in free runs, as a fraction of the hinge pitch (nearly smeared when taut)
SLACK_WIDTH_SHARE = 0.999


def describing_gain(a: np.ndarray, x0: float) -> np.ndarray:
    """First-harmonic gain [-] of a tension-only spring with pre-deflection x0 [m] under amplitude a [m].

    Force max(0, k (x0 + a sin phi)); gain 1 while a <= x0, else 1/2 + alpha/pi + r cos(alpha)/pi,
    r = x0 / a, alpha = asin r.
    """
    a = np.asarray(a, dtype=float)
    g = np.ones_like(a)
    m = a > x0
    r = np.clip(x0 / np.where(m, a, 1.0), 0.0, 1.0)
    al = np.arcsin(r)
    g[m] = (0.5 + al / np.pi + r * np.cos(al) / np.pi)[m]
    return g


def hinge_contributions(system: System) -> list[tuple[np.ndarray, np.ndarray]]:
    """(K_j, C_j) that hinge j adds to a ``slack_hinges`` system (all taut minus all taut but j).

    Built from the term's own rows (:func:`mew.terms.hinges.hinge_rows`) and constants, as the term
    adds them: a negative k_v stays smeared (no tangential part per hinge)."""
    ctx = system.context()
    kr, kv, cr, cv = hinge_constants(ctx)
    if kv < 0:
        kv = cv = 0.0
    out = []
    for j in range(ctx.params.hinges):
        pv, pw, wts = hinge_rows(ctx, j)
        Sw = (pw * wts[:, None]).T @ pw
        Sv = (pv * wts[:, None]).T @ pv
        out.append((kr * Sw + kv * Sv, cr * Sw + cv * Sv))
    return out


def hinge_gain_system(system: System, gains: np.ndarray,
                      contributions: list[tuple[np.ndarray, np.ndarray]] | None = None) -> System:
    """The all-taut slack-hinge ``system`` with hinge j's spring and dashpot scaled by gains[j]
    (1 = taut, 0 = slack); ``contributions`` from :func:`hinge_contributions` (computed if None)."""
    if contributions is None:
        contributions = hinge_contributions(system)
    mats = system.mats.copy()
    for g, (Kj, Cj) in zip(np.asarray(gains, dtype=float), contributions):
        if g != 1.0:
            mats.K -= (1.0 - g) * Kj
            mats.C -= (1.0 - g) * Cj
    return replace(system, mats=mats)


def pretension_deflection(system: System) -> float:
    """x0 = T0 / kappa_r [m]: the inward deflection at which a hinge goes slack."""
    return float(system.params.hinge_pretension / hinge_constants(system.context())[0])


# ------------------------------------------------------------------------------------------------
# the diagnosis side: measured hits
# ------------------------------------------------------------------------------------------------


class HitForces:
    """The recorded force of every hit of a run: ``force`` (hits, samples) [N] at ``fs`` [Hz]; its
    spectrum on a zero-padded grid (for the hinge deflections and the clipped-force marching) and at
    given lines, both cached; ``weights_force`` the force the FRF estimate's H1 average weighs the hits
    by: ``force`` under the estimate's own force window (``window``, a :class:`mew.io.frf.ImpactWindow`
    whose force window is on: :func:`mew.io.frf.force_window` per hit), else ``force`` itself
    (``window`` None: a noise-free force, as the synthetic truths pass);
    :func:`mew.diagnose.slack_march.windowed_force_dft` takes it. ``pre_var`` (hits,) the responses'
    pre-trigger noise variance summed over the channels
    (:func:`mew.diagnose.level_noise.pretrigger_variance`), or None.

    Why the window (docs/DECISIONS.md 91): the estimate is H1 = sum_k conj(F_w,k) X_w,k / sum_k
    |F_w,k|^2 with F_w the force-windowed (and exponentially windowed) record, so the term's
    clipped-force response through the same average must weigh by the same F_w. Weighed by the raw
    record, the weights carried the transducer noise outside the pulse (~2.4 % per line on the synth
    benchmark's 0.2 % force noise, 1.5 s records) and the term's own generator's recording was
    `unexplained` at its true parameters (hard-run held-out chi2/dof 1.41; 1.14 with the window). The
    marching keeps the record as it is: windowing it moved that chi2 by 0.01 (the filter's ringing
    outside the window is part of the force, its noise there hardly moves the clipped forces)."""

    def __init__(self, force: np.ndarray, fs: float, pre_var: np.ndarray | None = None,
                 window=None) -> None:
        self.force = np.atleast_2d(np.asarray(force, dtype=float))
        self.fs = float(fs)
        self.pre_var = None if pre_var is None else np.asarray(pre_var, dtype=float)
        self.window = window
        self.weights_force = self.force
        if window is not None and getattr(window, "use_force_window", False):
            from mew.io.frf import force_window

            self.weights_force = np.stack([f * force_window(f, self.fs, window.force_width_s, window.force_taper_s)
                                           for f in self.force])
        n = self.force.shape[1]
        self.n_fft = 1 << int(np.ceil(np.log2(2 * n)))
        self.grid = np.fft.rfftfreq(self.n_fft, 1.0 / self.fs)
        self.spectrum = np.fft.rfft(self.force, n=self.n_fft, axis=1)  # DFT of the samples
        self._lines: dict = {}
        #: mew.diagnose.nuisance.force_window_error per line set (a handful per run: fit, held-out, all);
        #: its own dict, never cleared: it shared ``_lines``, which :meth:`at` clears above 16 entries
        self._window_errors: dict = {}

    def with_marched(self, force: np.ndarray) -> HitForces:
        """A copy whose marched record is ``force`` (hits, samples) [N] while the H1 weights stay this
        record's (``weights_force``, ``pre_var`` kept): what the term predicts had the force transducer's
        noise been another draw, the measured FRFs unchanged (mew.diagnose.force_noise). The nuisance's
        force-window error statistics (mew.diagnose.nuisance.force_window_error) are the record's: its
        cache is shared, so lines already seen on this record are read from it."""
        out = HitForces(force, self.fs, self.pre_var, None)
        out.window = self.window
        out.weights_force = self.weights_force
        out._window_errors = self._window_errors
        return out

    @property
    def peak_n(self) -> np.ndarray:
        return np.max(np.abs(self.force), axis=1)

    def at(self, freq: np.ndarray) -> np.ndarray:
        """DFT of every hit's force at the lines ``freq`` [Hz] (hits, lines)."""
        key = (len(freq), float(freq[0]), float(freq[-1]), float(np.sum(freq)))
        F = self._lines.get(key)
        if F is None:
            t = np.arange(self.force.shape[1]) / self.fs
            F = self.force @ np.exp(-2j * np.pi * np.outer(t, freq))
            if len(self._lines) > 16:  # the oldest line set out (not all of them)
                self._lines.pop(next(iter(self._lines)))
            self._lines[key] = F
        return F


def peak_deflections(system: System, hits: HitForces, exc_angle: float, exc_dir: str,
                     frf_fn) -> np.ndarray:
    """Peak inward radial deflection [m] (hits, hinges) of the linear all-taut ``system`` under each
    recorded hit (a free wheel without hub dofs: absolute = relative to the hub). ``frf_fn`` is
    :func:`mew.diagnose.evaluate.system_frf` (passed in to keep the import order simple)."""
    ang = np.rad2deg(system.context().hinge_angles())
    ch = [Channel(f"h{j}", float(a), "radial", "displacement", "ring") for j, a in enumerate(ang)]
    f = np.array(hits.grid, dtype=float)
    f[0] = 1e-3 * f[1]
    band = f <= 0.45 * hits.fs
    Hd = np.zeros((len(ch), len(f)), dtype=complex)
    Hd[:, band] = frf_fn(system, f[band], exc_angle, exc_dir, ch, None)
    Hd[:, 0] = Hd[:, 0].real
    out = np.empty((hits.force.shape[0], len(ch)))
    for k in range(hits.force.shape[0]):
        x = np.fft.irfft(Hd * hits.spectrum[k][None, :], n=hits.n_fft, axis=1)
        out[k] = np.clip(-x.min(axis=1), 0.0, None)
    return out


def hit_gains(system: System, hits: HitForces, exc_angle: float, exc_dir: str, frf_fn) -> np.ndarray:
    """Describing-function gains (hits, hinges) of every hinge in every recorded hit."""
    a = peak_deflections(system, hits, exc_angle, exc_dir, frf_fn)
    return describing_gain(a, pretension_deflection(system))


def predict_slack_frf(system: System, obs, freq: np.ndarray, frf_fn) -> np.ndarray:
    """The run's H1 FRF of the tension-only hinges under its recorded hits: the all-taut ``system``'s
    FRF plus the change by the force the slack clasp points do not carry (:func:`clipped_correction`,
    solved self-consistently per hit; exact for the term's tension-only hinges up to the marching
    step). Replaces the per-hit describing-function gains (:func:`hit_gains`), which held each hinge's peak softening over the whole record: on the FE
    truth they predicted 0.6 bandwidths of n = 1 shift where the FE shows 0.004 (module doc)."""
    H = frf_fn(system, freq, obs.exc_angle_deg, obs.exc_direction, obs.channels, obs.exp_tau_s)
    d = clipped_correction(system, obs, freq, frf_fn)
    return H if d is None else H + d


# ------------------------------------------------------------------------------------------------
# the clipped-force route: first order in the force a slack hinge does not carry
# ------------------------------------------------------------------------------------------------


def clasp_points(system: System) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every hinge's clasp quadrature points: angles [deg], weights [-] (summing to 1 per hinge) and
    the hinge each belongs to (as the term adds them, :func:`mew.terms.hinges.hinge_rows`)."""
    ctx = system.context()
    th = ctx.hinge_angles()
    ang, wts, owner = [], [], []
    for j in range(ctx.params.hinges):
        p, w = gauss_points(th[j], np.deg2rad(ctx.params.hinge_width_deg))
        ang.append(np.rad2deg(p))
        wts.append(w)
        owner.append(np.full(p.size, j))
    return np.concatenate(ang), np.concatenate(wts), np.concatenate(owner)


#: fine time step of the slack-hinge marching, as a fraction of the record's sample interval
SLACK_SUBSTEPS = 16
#: the marching stops once no clasp point has been slack for this long [s] (or at SLACK_MARCH_MAX_S)
SLACK_QUIET_S = 0.03
SLACK_MARCH_MAX_S = 0.3
#: the marching starts this many record samples before the hit's force peak
SLACK_LEAD_SAMPLES = 8
#: substeps of the coarse marching that ranks a fit's starts (:func:`coarse_marching`)
RANK_SUBSTEPS = 4
_SUBSTEPS = [SLACK_SUBSTEPS]  # the substeps every marching takes now (coarse_marching switches it)


@contextmanager
def coarse_marching(substeps: int = RANK_SUBSTEPS) -> Iterator[None]:
    """Every marching inside takes ``substeps`` fine steps per record sample instead of
    ``SLACK_SUBSTEPS`` (the same recursion on a coarser grid; its caches are keyed by the step, so
    nothing marched inside is reused outside). For ranking a fit's starts only: the exponential midpoint
    rule is second order, so 4 substeps misstate the clipped impulse by ~16 x the 16-substep error
    (measured 0.02 % there, docs/DECISIONS.md 82), far below the misfit differences that rank starts."""
    before = _SUBSTEPS[0]
    _SUBSTEPS[0] = int(substeps)
    try:
        yield
    finally:
        _SUBSTEPS[0] = before


def _first_order_modes(system: System) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lam, V, Vinv, Minv) of the first-order form z' = A z of M q'' + C q' + K q = Q (dense LAPACK)."""
    import scipy.linalg as sla

    lam, V = sla.eig(first_order_matrix(system.M, system.C, system.K))
    return lam, V, np.linalg.inv(V), np.linalg.inv(system.M)


def _modal_inputs(system: System, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lam, V, V^-1 [0; M^-1 F]) of the first-order form of ``system`` for the generalised forces
    ``F`` (dofs, k): the diagnosis's own modal solution of the system when it has one for these
    matrices (mew.diagnose.modal_cache, computed for the linear FRF anyway: a free wheel without hub dofs
    or contact), else :func:`_first_order_modes`."""
    import scipy.linalg as sla

    from mew.diagnose.modal_cache import _modal

    nq = system.M.shape[0]
    if not system.basis.hub_dofs and system.contact is None:
        md = _modal(system)
        if md.lu is not None and md.n == nq:
            rhs = np.zeros((2 * nq, F.shape[1]), dtype=md.V.dtype)
            rhs[nq:] = md.Minv @ F
            out = sla.lu_solve(md.lu, rhs, check_finite=False)
            if np.all(np.isfinite(out)):
                return md.lam, md.V, out
    lam, V, Vinv, Minv = _first_order_modes(system)
    return lam, V, Vinv[:, nq:] @ (Minv @ F)


def _marcher(system: System, exc_angle: float, exc_dir: str, dt: float) -> tuple[np.ndarray, Marcher]:
    """(clasp point angles [deg], the :class:`mew.diagnose.slack_march.Marcher` of ``system`` for a
    hammer at ``exc_angle`` [deg] in ``exc_dir`` and the fine step ``dt`` [s])."""
    ctx = system.context()
    ang, wts, _ = clasp_points(system)
    kr = hinge_constants(ctx)[0]
    t0 = float(system.params.hinge_pretension)
    nq = system.M.shape[0]
    pv, pw = ctx.basis.shapes(np.deg2rad(ang), absolute=False)  # (points, dofs) tangential, radial rows
    ev, ew = ctx.basis.shapes(np.deg2rad([float(exc_angle)]), absolute=False)
    erow = (ew if exc_dir == "radial" else ev)[0]
    sv = tangential_shares(system)
    P = pw.shape[0]
    gate = bool(np.any(sv))
    lam, V, inputs = _modal_inputs(system, np.column_stack([pw.T, *([pv.T] if gate else []), erow]))
    Bp, bF = inputs[:, :P], inputs[:, -1]                      # (2n, points), (2n,): modal inputs per point force, the hammer's
    Bv = inputs[:, P:2 * P] if gate else None
    # marched with the taut stretches in blocks (mew.diagnose.slack_march: the same recursion)
    return ang, Marcher(lam, V[:nq], pw, Bp, bF, wts, t0, kr, dt, pv=pv if gate else None, Bv=Bv,
                        sv=sv if gate else None)


def tangential_shares(system: System) -> np.ndarray:
    """The tangential stiffness [N/m] every clasp point (:func:`clasp_points`) carries while its hinge
    is taut and loses when slack (module doc, 'What a slack hinge loses'): w_p kappa_v for the term's
    discrete tangential springs (k_v >= 0), and for a negative k_v, which the term keeps smeared
    (:mod:`mew.terms.hinges`), the smeared integral over the clasp, w_p R k_v delta (delta the clasp
    width [rad]; a point hinge owns its pitch 2 pi / N)."""
    ctx = system.context()
    kv = hinge_constants(ctx)[1]
    _, wts, _ = clasp_points(system)
    if kv >= 0:
        return kv * wts
    p = ctx.params
    width = np.deg2rad(p.hinge_width_deg)
    return p.R * p.k_v * (width if width > 0 else 2 * np.pi / p.hinges) * wts


def clipped_forces(system: System, hits: HitForces, exc_angle: float, exc_dir: str, frf_fn=None,
                   substeps: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The force [N] that the tension-only clasp points do NOT carry in each recorded hit, solved
    self-consistently: (point angles [deg] of the points slack in some hit, radial forces (hits,
    points, fine samples up to the last slack one: zero after it), tangential forces (the same shape),
    fine step [s]) on a grid ``substeps`` times finer than the record's.

    Clasp point p (weight w_p of its hinge, :func:`clasp_points`) is a tension-only spring w_p kappa_r
    with pre-tension w_p T0; the term's all-taut ``system`` carries it as a linear spring, so the
    tension-only wheel is that linear system plus the force c_p(t) = w_p min(0, T0 + kappa_r x_p(t))
    on the ring (radial, negative = inward: the push a slack point cannot give), x_p the radial
    elongation at p; while slack it also loses its tangential share s_p (:func:`tangential_shares`),
    so the tangential force d_p(t) = s_p v_p(t) (v_p its tangential displacement) is added there.
    Marched in the system's complex modes (exact exponential step; the recorded force, band-limited
    and interpolated onto the fine steps' midpoints, and the clipped forces at the midpoint state
    predicted by a half step held over each fine step: the exponential midpoint rule, second order in
    the step, :meth:`mew.diagnose.slack_march.Marcher.slack_step`; the forces held from the step's
    start, first order, lost 5 % of the clipped impulse against the FE truth at 150 N,
    docs/DECISIONS.md 82); explicit, since the displacement responds to a force only after it. From ``SLACK_LEAD_SAMPLES`` before the hit's force peak until no point has been slack for ``SLACK_QUIET_S`` (none in that time
    after the peak: the hit is linear) or ``SLACK_MARCH_MAX_S``; a response 1000 x its peak up to
    1 ms after the force peak is a runaway
    (MewPhysicsError). ``frf_fn`` is unused (kept for the callers' uniform signature); ``substeps``
    None: ``SLACK_SUBSTEPS`` (or :func:`coarse_marching`'s)."""
    from mew.diagnose.modal_cache import per_system

    n = hits.force.shape[1]
    up = int(substeps or _SUBSTEPS[0])
    dt = 1.0 / (hits.fs * up)
    nf = up * n
    n_hits = hits.force.shape[0]
    # the modal tables, once per system (both runs of a hammer test share it; mew.diagnose.modal_cache)
    ang, marcher = per_system(system, ("slack_marcher", float(exc_angle), exc_dir, dt),
                              lambda s: _marcher(s, exc_angle, exc_dir, dt))
    quiet = int(round(SLACK_QUIET_S / dt))
    fine = fine_forces(hits, up, half_step=True)  # band-limited, at the fine steps' midpoints (cached per record)
    steps: list[list] = [[] for _ in range(n_hits)]
    specs = []
    for k in range(n_hits):
        ipk = int(np.argmax(np.abs(fine[k])))
        start = max(0, ipk - SLACK_LEAD_SAMPLES * up)
        specs.append((start, min(nf, start + int(round(SLACK_MARCH_MAX_S / dt))), ipk, quiet, int(1e-3 / dt)))
    marcher.march_many(fine, specs, steps)  # the hits' slack spells stepped together (the same recursions)
    _pulls(system)[(id(hits), float(exc_angle), exc_dir, dt)] = (hits, marcher.last_pull)
    # only the slack steps hold forces: the array ends at the last one (a full-length array of zeros
    # cost more than the marching, in page faults)
    hi = 1 + max((st[-1][0] for st in steps if st), default=-1)
    # every hit's slack steps stacked once (steps, points), then placed at once (the same numbers)
    cs = [np.array([ci for _, ci, _ in st]) if st else None for st in steps]
    active = np.zeros(ang.size, dtype=bool)
    for C in cs:
        if C is not None:
            active |= np.any(C < 0, axis=0)
    out = np.zeros((n_hits, int(active.sum()), hi))
    tan = np.zeros_like(out)
    for k, st in enumerate(steps):
        if st:
            idx = np.fromiter((i for i, _, _ in st), dtype=np.intp, count=len(st))
            out[k][:, idx] = cs[k][:, active].T
            if st[0][2] is not None:
                tan[k][:, idx] = np.array([di for _, _, di in st])[:, active].T
    return ang[active], out, tan, dt


#: a run whose hits pull no clasp point beyond this share of its pre-tension (-kappa_r x / T0) is
#: linear near the model: its Jacobian is the all-taut model's (:func:`linear_run`)
LINEAR_PULL = 0.9


def _pulls(system: System) -> dict:
    """The largest pull of every run marched on ``system`` (:func:`clipped_forces`), kept with it."""
    from mew.diagnose.modal_cache import per_system

    return per_system(system, "slack_pulls", lambda s: {})


def linear_run(system: System, obs) -> bool:
    """Whether the run ``obs`` (recorded hits) on the slack-hinge ``system`` is its all-taut linear model
    around these parameters: no clasp point of any hit pulled beyond ``LINEAR_PULL`` of the
    pre-tension at any marched step. Then nothing is slack, the prediction is the linear FRF exactly
    (:func:`predict_slack_frf`: no correction) and stays it under any parameter change that moves
    the elongations and T0 by less than the 10 % margin (a fit's difference step moves them by
    ~0.1 %), so its derivative is the linear model's (the analytic Jacobian's,
    :func:`mew.diagnose.jacobian.analytic_run`); the finite differences it replaces measured the same
    slope with their truncation error. Looked up from the run's last marching on ``system``, else
    marched."""
    key = (id(obs.hits), float(obs.exc_angle_deg), obs.exc_direction, 1.0 / (obs.hits.fs * _SUBSTEPS[0]))
    got = _pulls(system).get(key)
    if got is None or got[0] is not obs.hits:
        clipped_forces(system, obs.hits, obs.exc_angle_deg, obs.exc_direction)
        got = _pulls(system)[key]
    return bool(got[1] <= LINEAR_PULL)


def clipped_correction(system: System, obs, freq: np.ndarray, frf_fn) -> np.ndarray | None:
    """First-order change of the run's H1 FRF (channels, lines) by the clipped hinge forces
    (:func:`clipped_forces`), or None when no point goes slack.

    A slack clasp point p adds the force c_p(t) to the linear system, so every hit's response is the
    linear one plus sum_p H_cp (*) c_p. Through the same exponential window e^(-(t - t_k)/tau) (t_k the
    hit's force peak) that the FRF estimate applies to force and response, the windowed response is
    H_tau F_w + sum_p H_tau,cp C_w,p (H_tau: the FRF with s + 1/tau, C_w the DFT of the windowed c),
    and the H1 average over hits gives H_tau + sum_k conj(F_w,k) sum_p H_tau,cp C_w,pk / sum_k |F_w,k|^2.
    H_cp from the point to the channel by reciprocity (symmetric M, C, K: a free wheel at rest): the
    channel's excitation, the points' displacements, times s^order of the channel's quantity."""
    ang, c_r, c_v, dt = clipped_forces(system, obs.hits, obs.exc_angle_deg, obs.exc_direction, frf_fn)
    if ang.size == 0:
        return None
    return forces_correction(system, obs, freq, frf_fn, ang, c_r, c_v, dt)


def forces_correction(system: System, obs, freq: np.ndarray, frf_fn, ang: np.ndarray, c_r: np.ndarray,
                      c_v: np.ndarray, dt: float) -> np.ndarray:
    """The FRF change (channels, lines) of :func:`clipped_correction` for given clipped forces (as
    :func:`clipped_forces` returns them: point angles [deg], radial and tangential forces (hits,
    points, fine steps) [N], fine step [s]); linear in the forces (what the slack run's Jacobian,
    mew.diagnose.slack_jacobian, applies to the forces of its perturbed systems)."""
    hits: HitForces = obs.hits
    # the radial and (when the tangential share is gated) tangential forces as one set of point forces
    dirs = ["radial"] * ang.size
    if np.any(c_v):
        c = np.concatenate([c_r, c_v], axis=1)
        dirs += ["tangential"] * ang.size
        ang = np.r_[ang, ang]
    else:
        c = c_r
    fs = hits.fs
    tau = obs.exp_tau_s
    freq = np.asarray(freq, dtype=float)
    Fw = windowed_force_dft(hits, freq, tau)  # (hits, lines), cached per record (model-independent)
    Cw = np.zeros((c.shape[0], c.shape[1], len(freq)), dtype=complex)
    tf = (np.arange(c.shape[2]) + 0.5) * dt  # step i's forces act at its midpoint (clipped_forces)
    half = np.exp(-1j * np.pi * freq * dt)  # the DFT at i dt moved to (i + 1/2) dt
    for k in range(c.shape[0]):
        tk = np.argmax(np.abs(hits.force[k])) / fs
        on = np.flatnonzero(np.any(c[k] != 0, axis=0))
        if on.size:  # the DFT of the samples (fs) from the fine grid: a midpoint sum times dt fs
            sl = slice(on[0], on[-1] + 1)
            wf = np.exp(-(tf[sl] - tk) / tau) if tau else np.ones(sl.stop - sl.start)
            Cw[k] = fine_dft(hits, c[k][:, sl] * wf[None, :], freq, dt, sl.start) * (dt * fs * half)
    G = np.conj(Fw) / np.maximum(np.sum(np.abs(Fw) ** 2, axis=0), 1e-300)[None, :]
    Q = np.einsum("kl,kpl->pl", G, Cw)  # (points, lines): the hits' H1-weighted clipped forces per N
    pts = [Channel(f"p{j}", float(a), d, "displacement", "ring") for j, (a, d) in enumerate(zip(ang, dirs))]
    s = 2j * np.pi * freq + (1.0 / tau if tau else 0.0)
    order = {"displacement": 0, "velocity": 1, "acceleration": 2}
    out = np.empty((len(obs.channels), len(freq)), dtype=complex)
    for i, chan in enumerate(obs.channels):
        Hpc = frf_fn(system, freq, chan.angle_deg, chan.direction, pts, tau)  # (points, lines)
        out[i] = np.sum(Hpc * Q, axis=0) * s ** order[chan.quantity]
    return out


def fit_poles(freq: np.ndarray, H: np.ndarray, f0: np.ndarray, zeta0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Natural frequencies [Hz] and damping ratios [-] of the modes near ``f0`` [Hz] (start ``zeta0``)
    from FRFs H (channels, lines): one pole set common to every channel, residues per channel and
    pole, plus per-channel constant, s and 1/s^2 terms for the modes outside (linear least squares
    inside a scipy least-squares over the poles). A per-mode frequency estimator that treats a model's
    FRF and a measurement's alike (the shift tables of benchmarks/slack_fe.py and the tests)."""
    from scipy.optimize import least_squares

    f0 = np.asarray(f0, dtype=float)
    zeta0 = np.asarray(zeta0, dtype=float)
    s = 2j * np.pi * np.asarray(freq, dtype=float)
    scale = np.abs(H).max(axis=1, keepdims=True).T
    m = f0.size

    def res(x: np.ndarray) -> np.ndarray:
        fn, zn = x[:m], np.clip(x[m:], 1e-5, 0.9)
        lam = 2 * np.pi * fn * (-zn + 1j * np.sqrt(1 - zn**2))
        B = np.concatenate([1 / (s[:, None] - lam[None, :]), 1 / (s[:, None] - np.conj(lam)[None, :]),
                            np.ones((s.size, 1)), s[:, None], 1 / s[:, None] ** 2], axis=1)
        coef, *_ = np.linalg.lstsq(B, H.T, rcond=None)
        e = (B @ coef - H.T) / scale
        return np.r_[e.real.ravel(), e.imag.ravel()]

    x = least_squares(res, np.r_[f0, zeta0], x_scale=np.r_[f0 * zeta0, 0.1 * zeta0]).x
    return x[:m], x[m:]


__all__ = ["SLACK_WIDTH_SHARE", "LINEAR_PULL", "linear_run", "clasp_points", "tangential_shares", "clipped_forces", "clipped_correction", "forces_correction", "fit_poles", "describing_gain", "hinge_contributions", "hinge_gain_system",
           "pretension_deflection", "HitForces", "peak_deflections", "hit_gains", "predict_slack_frf"]
