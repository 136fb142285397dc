"""The marching of one hit's tension-only clasp forces (:func:`mew.diagnose.slack.clipped_forces`),
taut stretches in blocks.

The recursion (per fine step i, complex modal state y, lam the first-order eigenvalues):
x_i = Re(C_p y_i) the clasp points' radial elongations, c_i = w min(0, T0 + kappa_r x_i) the radial
force the slack points do not carry, d_i = s v_i on the slack points (v_i = Re(C_v y_i) their tangential
displacements, s their taut tangential share: the tangential spring a slack hinge loses with its
tension, :mod:`mew.diagnose.slack`), y_(i+1) = E y_i + Gam (b_F F_i + B_p c_i + B_v d_i),
E = exp(lam dt), Gam = (E - 1) / lam. It is explicit, so it has to be stepped where some point is slack. Where every
point is taut (c_i = 0, most of the steps: the whole window of a hit that slackens nothing, the ring-
down after a slack spell) it is a linear recurrence with a known input, and B steps of it are
y_(i+b) = E^b y_i + sum_(j<b) E^(b-1-j) g F_(i+j) (g = Gam b_F): the dofs of a whole block
follow from one product, q = Re(V_q (E^b y_i)) + (h * F)(b - 1), with the dofs' discrete impulse
response h_k = Re(V_q E^k g) (a causal convolution: a Toeplitz product for short blocks, by FFT for
long ones), and the elongations x = P_w q; where the bound |x_p| <= sum_d max_p |P_w,pd| |q_d| is
already below the slack elongation T0 / kappa_r and the runaway limit, x is not formed. The block
ends at its first slack step (then stepped one by one as before) or at the quiet limit.

The same arithmetic in exact arithmetic as the step-by-step loop (:func:`march_hit_stepwise`, kept as
the reference of tests/test_slack_march.py); in floating point the elongations differ by round-off
(measured up to 1e-13 of the largest clipped force) through the other order of the sums. Written here because no library steps a
piecewise-linear (clipped) modal recursion; the per-step loop was ~70 % of a diagnosis (profiled:
a null recording's slack candidate marches ~1100 taut fine steps per hit and evaluation).

Where the marching must step (docs/DECISIONS.md 80: with the tangential gate a null's low
pre-tension starts complete slack spells of ~5000 steps instead of running away), the steps are made
cheap without changing the recursion: a real system's conjugate mode pairs are marched once
(:func:`conjugate_half`), a step's products are real products on the state's (re, im) pairs, and a
run's hits are marched together (:meth:`Marcher.march_many`: the steps of the hits in a spell as one
product over the hits). :func:`fine_dft` is the correction's DFT of the clipped forces.
"""

from __future__ import annotations

import weakref

import numpy as np
from scipy.linalg import toeplitz

from mew.errors import MewPhysicsError

#: block lengths [fine steps] of the taut marching: the first after a slack spell, the largest
BLOCK_MIN = 32
BLOCK_MAX = 1024
#: blocks up to this length take the convolution as a Toeplitz product, longer ones by FFT
DIRECT_MAX = 128
#: a hit in a slack spell keeps stepping (:meth:`Marcher.march_many`) through up to this many taut
#: steps before it goes back to blocks: the spells of a hard hit on low pre-tension are slack steps
#: with short taut gaps, where a block per gap cost more than the steps it saved (measured); a
#: stepped taut step is the reference loop's own
STEP_STAY = 16

#: force arrays whose last marching's frozen active set a Marcher keeps (:class:`Schedule`)
SCHEDULES_KEPT = 4

_RUNAWAY = "slack hinges: the hit response runs away (too many hinges slack at once)"


_FINE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def fine_forces(hits, up: int, half_step: bool = False) -> np.ndarray:
    """Every hit's force [N] band-limited to 0.45 fs and interpolated onto the grid ``up`` times finer
    (hits, up x samples); ``half_step``: at the fine steps' midpoints (i + 1/2) dt, dt = 1 / (up fs),
    the force :func:`mew.diagnose.slack.clipped_forces` marches (the exponential midpoint rule,
    :meth:`Marcher.slack_step`); cached per HitForces object (it depends on the record only, and every
    evaluation of a fit marches it)."""
    per = _per_hits(hits)
    F = per.get((up, half_step))
    if F is None:
        nf = up * hits.force.shape[1]
        spec = np.where((hits.grid <= 0.45 * hits.fs)[None, :], hits.spectrum, 0.0)
        if half_step:  # f(t + dt/2) <-> F e^(i w dt / 2)
            spec = spec * np.exp(1j * np.pi * hits.grid / (up * hits.fs))[None, :]
        F = per[(up, half_step)] = up * np.fft.irfft(spec, n=up * hits.n_fft, axis=1)[:, :nf]
    return F


def _per_hits(hits) -> dict:
    return _FINE.setdefault(hits, {})


def windowed_force_dft(hits, freq: np.ndarray, tau: float | None) -> np.ndarray:
    """DFT (hits, lines) at ``freq`` [Hz] of every hit's force as the FRF estimate weighs it
    (``hits.weights_force``: under the estimate's force window, :class:`mew.diagnose.slack.HitForces`)
    and the exponential
    window exp(-(t - t_k) / tau) from its peak t_k (none when ``tau`` is None), as
    :func:`mew.diagnose.slack.clipped_correction` weighs the hits; cached per HitForces object, lines
    and window (it does not depend on the model)."""
    key = ("Fw", freq.tobytes(), tau)
    per = _per_hits(hits)
    Fw = per.get(key)
    if Fw is None:
        fs, n = hits.fs, hits.force.shape[1]
        t = np.arange(n) / fs
        E = np.exp(-2j * np.pi * np.outer(t, freq))  # (samples, lines)
        Fw = np.empty((hits.force.shape[0], len(freq)), dtype=complex)
        for k in range(hits.force.shape[0]):
            tk = np.argmax(np.abs(hits.force[k])) / fs
            w = np.exp(-(t - tk) / tau) if tau else np.ones(n)
            Fw[k] = (getattr(hits, "weights_force", hits.force)[k] * w) @ E  # the estimate's force window too
        per[key] = Fw
    return Fw


#: the largest span [fine steps] of DFT rows kept per hit and set of lines (:func:`fine_dft_rows`)
DFT_ROWS_MAX = 4096


def fine_dft_rows(hits, k: int, freq: np.ndarray, dt: float, lo: int, hi: int) -> np.ndarray:
    """exp(-2 pi i t f) (hi - lo, lines) at the fine steps t = i dt, i in [lo, hi), for hit ``k`` (the
    correction now takes :func:`fine_dft`; these rows are its test's reference):
    elementwise the same numbers as computed afresh, kept per HitForces object, hit and lines over
    the union of the spans asked for (the slack spells of a fit's evaluations overlap) up to
    ``DFT_ROWS_MAX`` rows."""
    key = ("rows", k, freq.tobytes(), dt)
    per = _per_hits(hits)
    have = per.get(key)
    if have is not None and have[0] <= lo and hi <= have[1]:
        return have[2][lo - have[0]:hi - have[0]]
    a, b = (min(lo, have[0]), max(hi, have[1])) if have is not None else (lo, hi)
    if b - a > DFT_ROWS_MAX:
        a, b = lo, hi
    rows = np.exp(-2j * np.pi * np.outer(np.arange(a, b) * dt, freq))
    if b - a <= DFT_ROWS_MAX:
        per[key] = (a, b, rows)
    return rows[lo - a:hi - a]


#: relative tolerance of the conjugate pairing (:func:`conjugate_half`): far above the inputs' round-off
#: (measured 1e-15 on a diagnosis's systems), far below any physical asymmetry
PAIR_TOL = 1e-10


def conjugate_half(lam: np.ndarray, Vq: np.ndarray, *inputs: np.ndarray, tol: float = PAIR_TOL):
    """The modes the marching needs of a real system: (indices, weights) of the upper members
    (Im lam > 0, weight 2) of its conjugate pairs and of its real modes (weight 1), or None when the
    modes do not pair (a complex stiffness: hysteretic damping).

    Why it is exact: for real M, C, K the first-order modes come in pairs lam, conj(lam) whose
    displacement rows ``Vq`` (nq, 2n) and modal inputs (``inputs``: (2n, ...) arrays, mode first) are
    conjugate, and every force the recursion applies (hammer, clipped radial and tangential) is real,
    so from rest the pair's states stay conjugate, y_conj = conj(y), and their share of a displacement
    Re(V y) + Re(conj(V) conj(y)) = Re(2 V y): the pair is marched as its upper member with its row
    doubled, at half the cost of every product. A real mode is kept as it is. Checked, not assumed:
    each upper mode's partner (the next mode, as LAPACK orders them, else the lower mode of the same
    eigenvalue with the conjugate row) must have the conjugate eigenvalue, rows and inputs to ``tol``
    relative (the modal inputs from an LU solve differ by ~1e-15: round-off)."""
    up, lo = np.flatnonzero(lam.imag > 0), np.flatnonzero(lam.imag < 0)
    if up.size != lo.size or up.size == 0:
        return None
    # LAPACK returns a real matrix's pairs next to each other (upper first); a wheel's cos / sin modes
    # share their eigenvalue, so otherwise the partner is the lower mode of that eigenvalue whose row
    # is the conjugate
    partner = up + 1
    if partner[-1] >= lam.size or np.any(lam.imag[np.minimum(partner, lam.size - 1)] >= 0):
        dl = np.abs(lam[lo][None, :] - np.conj(lam[up])[:, None]) <= tol * np.abs(lam[up])[:, None]
        dv = np.linalg.norm(Vq[:, lo][:, None, :] - np.conj(Vq[:, up])[:, :, None], axis=0)
        partner = lo[np.argmin(np.where(dl, dv, np.inf), axis=1)]
    if np.unique(partner).size != partner.size:
        return None
    if np.max(np.abs(lam[partner] - np.conj(lam[up])) / np.abs(lam[up])) > tol:
        return None
    for A in (Vq.T, *inputs):
        A = np.asarray(A)
        if np.max(np.abs(A[up] - np.conj(A[partner]))) > tol * max(float(np.max(np.abs(A))), 1e-300):
            return None
    real = np.flatnonzero(lam.imag == 0)
    return np.r_[up, real], np.r_[np.full(up.size, 2.0), np.ones(real.size)]


def fine_dft(hits, X: np.ndarray, freq: np.ndarray, dt: float, lo: int) -> np.ndarray:
    """sum_i X[:, i] exp(-2 pi i f (lo + i) dt) (rows of X, lines ``freq`` [Hz]) for real ``X`` (rows,
    steps) at the fine steps lo, lo + 1, ... of step ``dt`` [s]: the DFT rows of :func:`fine_dft_rows`
    as exp(-2 pi i f a dt) exp(-2 pi i f r dt) for chunks of ``DFT_ROWS_MAX`` steps from a (one table
    of exp(-2 pi i f r dt), r < DFT_ROWS_MAX, kept per HitForces object and lines; 2 ulp against the
    rows computed afresh, which a spell longer than the table recomputed at every evaluation), and
    the real X times the complex table as one real product on its (re, im) pairs (the same terms as
    the complex product, half its multiplications)."""
    key = ("table", freq.tobytes(), dt)
    per = _per_hits(hits)
    T = per.get(key)
    if T is None:
        T = per[key] = np.exp(-2j * np.pi * np.outer(np.arange(DFT_ROWS_MAX) * dt, freq))
    out = np.zeros((X.shape[0], freq.size), dtype=complex)
    for a in range(0, X.shape[1], DFT_ROWS_MAX):
        n = min(DFT_ROWS_MAX, X.shape[1] - a)
        part = (X[:, a:a + n] @ T[:n].view(np.float64)).view(np.complex128)
        out += part * np.exp(-2j * np.pi * freq * ((lo + a) * dt))[None, :]
    return out


class Marcher:
    """The hit-independent tables of one system's marching: ``lam`` (2n,) first-order eigenvalues
    [1/s], ``Vq`` (nq, 2n) their displacement rows, ``pw`` (points, nq) the clasp points' radial rows,
    ``Bp`` (2n, points) and ``bF`` (2n,) the modal inputs of a unit point force and of the hammer,
    ``wts`` (points,) the clasp weights, ``t0`` [N] the pre-tension, ``kr`` [N/m] the hinge stiffness,
    ``dt`` [s] the fine step; ``pv`` (points, nq), ``Bv`` (2n, points), ``sv`` (points,) [N/m]: the
    points' tangential rows, the modal inputs of a unit tangential point force and the tangential
    stiffness each point carries while taut (None or all zero: no tangential gate); ``halve``: march
    a real system's conjugate pairs as one mode each (:func:`conjugate_half`, exact up to round-off;
    False: every mode, the reference of tests/test_slack_march.py)."""

    def __init__(self, lam, Vq, pw, Bp, bF, wts, t0: float, kr: float, dt: float, block_max: int = BLOCK_MAX,
                 pv=None, Bv=None, sv=None, halve: bool = True) -> None:
        self.gate_v = sv is not None and bool(np.any(sv))
        half = conjugate_half(lam, Vq, Bp, bF, *([Bv] if self.gate_v else [])) if halve else None
        if half is not None:  # the upper members of the conjugate pairs only, their displacement rows doubled
            keep, w = half
            lam, Vq, Bp, bF = lam[keep], Vq[:, keep] * w[None, :], Bp[keep], bF[keep]
            Bv = Bv[keep] if self.gate_v else Bv
        self.halved = half is not None
        #: the last marching's frozen active set per force array (id(Fu) -> :class:`Schedule`), kept once
        #: ``record`` is set (mew.diagnose.slack_jacobian sets it; off, the marching keeps no masks: a
        #: deep-slackening start ranking marches ~2e5 slack steps, two mask arrays each; with masks
        #: always kept the FE slack recordings, whose fits take no slack Jacobian, measured 11.6 -> 14.1
        #: and 21.9 -> 26.6 s CPU on the same path, suspected to be this, not measured apart)
        self.schedules: dict[int, Schedule] = {}
        self.record = False
        self.last_pull = np.inf  # set by every marching (_lockstep)
        self.Cv = pv @ Vq if self.gate_v else None
        self.Bv, self.sv = (Bv, sv) if self.gate_v else (None, None)
        self.E = np.exp(lam * dt)
        self.Gam = np.where(np.abs(lam * dt) > 1e-12, (self.E - 1.0) / np.where(lam == 0, 1.0, lam), dt)
        self.Eh = np.exp(0.5 * lam * dt)  # the half step of slack_step's predictor
        self.Gh = np.where(np.abs(lam * dt) > 2e-12, (self.Eh - 1.0) / np.where(lam == 0, 1.0, lam), 0.5 * dt)
        self.Cp = pw @ Vq
        self.a = np.max(np.abs(pw), axis=0)  # (nq,): the largest |radial row| of every dof over the points
        self.Vq, self.pw, self.Bp, self.bF, self.wts = Vq, pw, Bp, bF, wts
        self.t0, self.kr, self.dt = float(t0), float(kr), float(dt)
        self.g = self.Gam * bF
        self.block_max = int(block_max)
        # E^b, b = 0..block_max, as E^(32 i) E^j (two short exponentials and a product: 2 ulp)
        b = np.arange(self.block_max + 1)
        hi_, lo_ = np.exp(np.outer(lam * dt, 32.0 * np.arange(b[-1] // 32 + 1))), np.exp(np.outer(lam * dt, b[:32]))
        self.P = (hi_[:, :, None] * lo_[:, None, :]).reshape(lam.size, -1)[:, : b.size]
        self.Pg = self.P * self.g[:, None]
        self.h = (Vq @ self.Pg[:, :self.block_max]).real  # (nq, block_max): h_k
        self._nfft = 2 * self.block_max
        self._Hf = None  # rfft of h on 2 block_max points (the FFT route of long blocks), when first needed
        # the slack steps' products in real arithmetic on the state's (re, im) pairs (y.view(float)):
        # Re(C y) = [Re C, -Im C] (re, im) and [Re B; Im B] f for a real f, the radial and tangential
        # rows (and inputs) stacked, so that a step is two real matrix-vector products (the same terms)
        rows = np.vstack([self.Cp, self.Cv]) if self.gate_v else self.Cp
        self._Cx = np.empty((rows.shape[0], 2 * lam.size))
        self._Cx[:, 0::2], self._Cx[:, 1::2] = rows.real, -rows.imag
        ins = np.hstack([Bp, self.Bv]) if self.gate_v else Bp
        self._Bx = np.empty((2 * lam.size, ins.shape[1]))
        self._Bx[0::2], self._Bx[1::2] = ins.real, ins.imag
        self._np = pw.shape[0]

    def slack_step(self, y: np.ndarray, ci: np.ndarray, F: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """One step from state ``y`` with some point slack (``ci``: the start's clipped forces), F [N] the
        hammer force at the step's midpoint: the exponential MIDPOINT rule (second order in dt).
        Predictor: the half step y_h = E_h y + Gam_h (b_F F + B_p c_i + B_v d_i) with the start's
        forces; the clipped forces c_h, d_h at y_h (the midpoint's elongations); corrector
        y_(i+1) = E y + Gam (b_F F + B_p c_h + B_v d_h). Returns (y_(i+1), c_h, d_h): the forces that
        act over the step, i.e. at its midpoint (i + 1/2) dt. The forces held from the step's start
        (first order) lagged the lost springs' feedback by half a step: against the FE truth at 150 N
        (18 hinges, 1437 N hit) that took 5 % off the clipped impulse at 16 substeps (docs/DECISIONS.md
        82). :meth:`_steps` does the same per row of its hits."""
        di = self._tangential(y, ci)
        u = self.bF * F + self.Bp @ ci + (self.Bv @ di if di is not None else 0.0)
        yh = self.Eh * y + self.Gh * u
        ch = self.wts * np.minimum(0.0, self.t0 + self.kr * np.real(self.Cp @ yh))
        dh = self._tangential(yh, ch)
        y1 = self.E * y + self.Gam * (self.bF * F + self.Bp @ ch + (self.Bv @ dh if dh is not None else 0.0))
        return y1, ch, dh

    def _tangential(self, y: np.ndarray, ci: np.ndarray) -> np.ndarray | None:
        """The tangential force [N] the slack points (ci != 0) no longer resist, s_p v_p (None: no gate):
        the taut model carries -s_p v_p there, the slack hinge nothing."""
        if not self.gate_v:
            return None
        return np.where(ci != 0.0, self.sv * np.real(self.Cv @ y), 0.0)

    def _block(self, y: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Elongations (points, len(F)) of the taut steps from state ``y`` under the forces ``F``."""
        return self.pw @ self._dofs(y, F)

    def _dofs(self, y: np.ndarray, F: np.ndarray) -> np.ndarray:
        """The dofs (nq, len(F)) of the taut steps from state ``y`` under the forces ``F``."""
        n = F.size
        # the free response of the state (none from rest: the first block of a hit)
        q = (self.Vq @ (self.P[:, :n] * y[:, None])).real if y.any() else np.zeros((self.Vq.shape[0], n))
        if 1 < n <= DIRECT_MAX:  # q[:, b] += sum_(j<b) h[:, b-1-j] F[j] as a product with a Toeplitz matrix
            q += self.h[:, :n - 1] @ toeplitz(np.zeros(n - 1), np.r_[0.0, F[:n - 1]])
        elif n > 1:  # the same causal convolution by FFT (h's transform kept; no wrap: 2 block_max points)
            if self._Hf is None:
                self._Hf = np.fft.rfft(self.h, self._nfft, axis=1)
            conv = np.fft.irfft(self._Hf * np.fft.rfft(F[:n - 1], self._nfft)[None, :], self._nfft, axis=1)
            q[:, 1:] += conv[:, :n - 1]
        return q

    def _advance(self, y: np.ndarray, F: np.ndarray) -> np.ndarray:
        """The state after len(F) taut steps from ``y``."""
        e = F.size
        return self.P[:, e] * y + self.Pg[:, e - 1::-1] @ F if e else y

    def march(self, Fu: np.ndarray, start: int, stop: int, ipk: int, quiet: int, m1: int,
              out: list) -> tuple[int, int]:
        """March one hit from ``start`` to ``stop`` (fine steps) under the fine-grid force ``Fu`` [N]:
        every slack step's (index, clipped radial forces (points,), tangential forces (points,) or None)
        appended to ``out``; stops once no point
        has been slack for ``quiet`` steps after the last slack step (or ``ipk``, the force peak); the
        largest |x| up to ``ipk + m1`` sets the runaway scale, a later |x| of 1000 x it raises
        MewPhysicsError (as :func:`march_hit_stepwise`). Returns the range [first, last + 1) of the
        slack steps ((0, 0): none)."""
        return self._lockstep([_Hit(Fu, start, stop, ipk, quiet, m1, out, self.E.size, self.block_max)])[0]

    def march_many(self, Fu: np.ndarray, specs: list[tuple[int, int, int, int, int]],
                   outs: list[list]) -> list[tuple[int, int]]:
        """:meth:`march` for every hit k of a run at once (``Fu[k]``, ``specs[k]`` = (start, stop, ipk,
        quiet, m1), ``outs[k]``): each hit's taut stretches in its own blocks, and the slack steps of
        the hits that are in a slack spell at the same time taken together, one step of each as one
        product over the hits (the per-step cost is mostly the fixed cost of a product, not its size:
        measured ~30 us a step for one hit of a null's candidate). Each hit's recursion is its own,
        so the forces are :meth:`march`'s up to the products' summation order. A per-hit ``march``
        replaced on the class (tests/test_slack_march.py's stepwise reference) is called hit by hit."""
        if type(self).march is not _MARCH_ONE:
            self.last_pull = np.inf  # not measured: never taken for linear
            self.schedules.pop(id(Fu), None)
            return [self.march(Fu[k], *specs[k], outs[k]) for k in range(len(specs))]
        hits = [_Hit(Fu[k], *specs[k], outs[k], self.E.size, self.block_max) for k in range(len(specs))]
        spans = self._lockstep(hits)
        if self.record:
            if len(self.schedules) >= SCHEDULES_KEPT:  # the oldest out (a system marches a hammer test's 2 runs)
                self.schedules.pop(next(iter(self.schedules)))
            self.schedules[id(Fu)] = Schedule(Fu, [s[0] for s in specs], [h.masks for h in hits])
        return spans

    def _lockstep(self, hits: list) -> list[tuple[int, int]]:
        """Every hit's taut blocks (:meth:`_blocks`), then one step of all the hits that step
        (:meth:`_steps`), until each is done. Leaves ``last_pull``: the largest -kappa_r x / T0 of any
        clasp point at any marched step of these hits (an upper bound where a block's bound stood in
        for the elongations; inf once a point was slack): below 1 no point came near slack."""
        while True:
            for h in hits:
                if not h.done and not h.stepping:
                    self._blocks(h)
            act = [h for h in hits if not h.done and h.stepping]
            if not act:
                self.last_pull = max(h.pull if h.first < 0 and self.kr > 0 and self.t0 > 0 else np.inf
                                     for h in hits)
                return [(h.first, h.last + 1) if h.first >= 0 else (0, 0) for h in hits]
            self._steps(act)

    def _steps(self, hs: list) -> None:
        """Step the hits ``hs`` together, as the reference loop steps each, until one of them has taken
        ``STEP_STAY`` taut steps since its last slack one (back to its blocks) or is done; the products in real arithmetic on the states'
        (re, im) pairs (_Cx, _Bx), one row per hit."""
        E, Gam, bF, wts, t0, kr = self.E, self.Gam, self.bF, self.wts, self.t0, self.kr
        CxT, BxT, npt, gate, sv = self._Cx.T, self._Bx.T, self._np, self.gate_v, self.sv
        rec = self.record
        Y = np.array([h.y for h in hs])  # (hits, modes)
        idx = np.array([h.i for h in hs])
        early_to = np.array([h.ipk + h.m1 for h in hs])
        scale = np.array([h.scale for h in hs])
        try:
            while True:
                xv = Y.view(np.float64) @ CxT
                x = xv[:, :npt]
                ax = np.max(np.abs(x), axis=1)
                early = idx <= early_to
                scale = np.where(early, np.maximum(scale, ax), scale)
                if not np.all(early | (ax < 1e3 * scale)):
                    raise MewPhysicsError(_RUNAWAY)
                ci = wts * np.minimum(0.0, t0 + kr * x)
                slack = ci.any(axis=1)
                F = np.array([h.Fu[i] for h, i in zip(hs, idx)])
                m0 = ci != 0.0 if rec else None  # the step's start mask (mew.diagnose.slack_jacobian's frozen set)
                if slack.any():  # the exponential midpoint rule (slack_step), per row
                    if gate:
                        di = np.where(ci != 0.0, sv * xv[:, npt:], 0.0)
                        f = np.concatenate([ci, di], axis=1) @ BxT
                    else:
                        di, f = None, ci @ BxT
                    Yh = self.Eh * Y + self.Gh * (bF * F[:, None] + f.view(np.complex128))
                    xh = Yh.view(np.float64) @ CxT
                    ch = wts * np.minimum(0.0, t0 + kr * xh[:, :npt])
                    if gate:
                        dh = np.where(ch != 0.0, sv * xh[:, npt:], 0.0)
                        fh = np.concatenate([ch, dh], axis=1) @ BxT
                    else:
                        dh, fh = None, ch @ BxT
                    Ys = E * Y + Gam * (bF * F[:, None] + fh.view(np.complex128))
                    Y = np.where(slack[:, None], Ys, E * Y + Gam * (bF * F[:, None]))
                    ci, di = ch, dh
                else:
                    Y = E * Y + Gam * (bF * F[:, None])
                leave = False
                for k, h in enumerate(hs):
                    i = int(idx[k])
                    if slack[k]:
                        h.last = i
                        h.first = i if h.first < 0 else h.first
                        h.out.append((i, ci[k], di[k] if di is not None else None))
                        if rec:
                            h.masks.append((i, m0[k], ci[k] != 0.0))
                    elif i - h.last > h.quiet:
                        h.done = leave = True
                    elif i - h.last >= STEP_STAY:
                        h.stepping, leave = False, True
                    if i + 1 >= h.stop:
                        h.done = leave = True
                idx = idx + 1
                if leave:
                    return
        finally:
            for k, h in enumerate(hs):
                h.y, h.i, h.scale = Y[k], int(idx[k]), float(scale[k])

    def _blocks(self, h) -> None:
        """March hit ``h`` through taut blocks until its next slack step (``h.stepping``) or its end
        (``h.done``)."""
        t0, kr, wts = self.t0, self.kr, self.wts
        Fu, stop, ipk, quiet, m1 = h.Fu, h.stop, h.ipk, h.quiet, h.m1
        y, i, B, last, scale = h.y, h.i, h.B, h.last, h.scale
        try:
            while i < stop:
                n = min(B, stop - i, self.block_max, max(last + quiet + 2 - i, 1))  # no step past the quiet limit
                q = self._dofs(y, Fu[i:i + n])
                xmin = xmax = None
                bounded = False
                ne = min(max(ipk + m1 - i + 1, 0), n)  # the block's steps that set the runaway scale
                if kr > 0 and n > ne:
                    # |x_p| <= sum_d max_p |pw_pd| |q_d| (with a margin far above round-off): where that is
                    # below the slack elongation T0 / kr and below the runaway limit, no point is slack
                    # and none runs away, and the points' elongations need not be formed
                    xe = self.pw @ q[:, :ne]
                    sc = max(scale, float(np.max(np.abs(xe)))) if ne else scale
                    bound = (self.a @ np.abs(q[:, ne:])) * (1.0 + 1e-9)
                    if np.all(kr * bound < t0) and np.all(bound < 1e3 * sc):
                        bounded = True
                        xmin = np.concatenate([xe.min(axis=0), np.full(n - ne, np.inf)])
                        xmax = np.concatenate([xe.max(axis=0), np.zeros(n - ne)])
                if xmin is None:
                    x = self.pw @ q
                    xmin, xmax = x.min(axis=0), x.max(axis=0)
                # some point slack at a step: t0 + kr x < 0 at the smallest x (rounding is monotone; kr > 0)
                slack = np.flatnonzero(t0 + kr * xmin < 0.0) if kr > 0 else \
                    np.flatnonzero(np.any(wts[:, None] * np.minimum(0.0, t0 + kr * x) != 0.0, axis=0))
                b_s = int(slack[0]) if slack.size else n  # first slack step of the block (n: none)
                b_q = max(last + quiet + 1 - i, 0)  # the quiet limit: the loop ends at this taut step
                end = min(b_s, n)
                quit_here = b_q < end
                checked = b_q + 1 if quit_here else end  # steps whose elongations the loop looks at
                if checked and h.first < 0 and kr > 0:  # the largest pull -kr x / T0 so far
                    if bounded:  # formed for the first ne steps, bounded by |x| <= bound after them
                        k = min(checked, ne)
                        pull = max(-kr * float(np.min(xmin[:k])) if k else 0.0,
                                   kr * float(np.max(bound[:checked - ne])) if checked > ne else 0.0)
                    else:
                        pull = -kr * float(np.min(xmin[:checked]))
                    h.pull = max(h.pull, pull / t0)
                if checked:
                    ax = np.maximum(xmax[:checked], -xmin[:checked])  # max |x| per step
                    steps = i + np.arange(checked)
                    early = steps <= ipk + m1
                    if np.any(early):
                        scale = max(scale, float(np.max(ax[early])))
                    if not np.all(ax[~early] < 1e3 * scale):
                        raise MewPhysicsError(_RUNAWAY)
                if quit_here:
                    break
                if end == 0:  # slack at once: step it
                    h.stepping = True
                    return
                y = self._advance(y, Fu[i:i + end])
                i += end
                if b_s < n:
                    h.stepping, B = True, BLOCK_MIN
                    return
                B = min(2 * B, self.block_max)
            h.done = True
        finally:
            h.y, h.i, h.B, h.scale = y, i, B, scale


_MARCH_ONE = Marcher.march


class Schedule:
    """The frozen active set of one marching of a run's hits (:meth:`Marcher.march_many`): ``Fu`` the
    fine force array (hits, steps) [N] it marched (held, so that its id is not reused), ``starts``
    every hit's first step and ``masks`` per hit, per slack step, (index, start mask, midpoint mask):
    the clasp points that the step's start state and its predicted midpoint state found slack
    (``(points,)`` bool; :meth:`Marcher.slack_step`)."""

    def __init__(self, Fu: np.ndarray, starts: list[int], masks: list[list]) -> None:
        self.Fu, self.starts, self.masks = Fu, [int(s) for s in starts], masks


#: the spell-boundary impulse's clip rate |dg/dt| is floored at this share of the largest rate of the
#: step's boundaries (a grazing point, |dg/dt| -> 0, has an unbounded boundary sensitivity)
BOUNDARY_RATE_FLOOR = 1e-3


def _boundaries(idx: np.ndarray, mh: np.ndarray) -> np.ndarray:
    """(steps, points) how many ends of a point's slack run (midpoint mask ``mh`` over consecutive
    slack steps ``idx``) fall at each step: 1 at a run's first and at its last step, 2 for a run of
    one step."""
    contig = np.r_[False, np.diff(idx) == 1]  # step j follows step j - 1 directly
    prev = np.zeros_like(mh)
    prev[1:] = mh[:-1] & contig[1:, None]
    nxt = np.zeros_like(mh)
    nxt[:-1] = mh[1:] & contig[1:, None]
    return (mh & ~prev).astype(float) + (mh & ~nxt).astype(float)


def replay_frozen(marchers: list[Marcher], t0s: np.ndarray, sched: Schedule, boundary: bool = True
                  ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
    """The clipped forces of the systems ``marchers`` (S of them: the same clasp points, mode count
    and tangential gate) with pre-tensions ``t0s`` (S,) [N] under the active set of ``sched`` held
    FROZEN: at every slack step of the schedule the recursion of :meth:`Marcher.slack_step` with
    w_p min(0, T0 + kappa_r x_p) replaced by w_p m_p (T0 + kappa_r x_p) (m the schedule's start or
    midpoint mask, and the tangential share s_p v_p on the same points), every other step taut. With
    the masks fixed the recursion is linear in the state and affine in T0 (and in the hammer force);
    for the marcher that made ``sched`` it is the marching itself (the same slack steps and points;
    the forces equal to round-off: the taut gaps are advanced as one product, :meth:`_advance`,
    where the marching stepped up to ``STEP_STAY`` of them). All S systems are stepped together, one
    batched product per step (the per-step cost is the products' fixed cost, not their size), so the
    S - 1 perturbed systems of a Jacobian (mew.diagnose.slack_jacobian) cost about one marching.
    ``boundary`` (with the tangential gate): at each end of a point's slack run (its first and last
    step in the midpoint masks) the perturbed members get the spell-boundary impulse of the binary
    gate, -s_p v_p (g_p' - g_p) / |dg_p / dt| over the step (g = T0 + kappa_r x at the midpoint, ' the
    member, the rate from the nominal's start and midpoint; mew.diagnose.slack_jacobian, "The kink"):
    to first order the tangential share a moved boundary switches on or off; False: the frozen set
    alone (the exact derivative where no point crosses the clip). Returns per hit (slack step indices (steps,), radial forces (S, steps, points) [N], tangential
    forces (S, steps, points) [N] or None without the gate)."""
    m0 = marchers[0]
    S, modes, npt, gate = len(marchers), m0.E.size, m0._np, m0.gate_v
    if any(m.E.size != modes or m._np != npt or m.gate_v != gate for m in marchers):
        raise ValueError("replay_frozen: the systems' modes or clasp points differ")
    E = np.stack([m.E for m in marchers])
    Gam = np.stack([m.Gam for m in marchers])
    Eh = np.stack([m.Eh for m in marchers])
    Gh = np.stack([m.Gh for m in marchers])
    bF = np.stack([m.bF for m in marchers])
    CxT = np.stack([m._Cx.T for m in marchers])  # (S, 2 modes, rows)
    BxT = np.stack([m._Bx.T for m in marchers])  # (S, inputs, 2 modes)
    kr = np.array([m.kr for m in marchers])[:, None]
    t0 = np.asarray(t0s, dtype=float)[:, None]
    wts = m0.wts
    sv = np.stack([m.sv for m in marchers]) if gate else None

    out = []
    for k, steps in enumerate(sched.masks):
        Fu = sched.Fu[k]
        Y = np.zeros((S, modes), dtype=complex)
        i = sched.starts[k]
        idx = np.fromiter((s[0] for s in steps), dtype=np.intp, count=len(steps))
        C = np.zeros((S, len(steps), npt))
        D = np.zeros_like(C) if gate else None
        if not steps:
            out.append((idx, C, D))
            continue
        MS = np.array([s[1] for s in steps], dtype=bool).reshape(len(steps), npt)
        MH = np.array([s[2] for s in steps], dtype=bool).reshape(len(steps), npt)
        # only the points this hit ever finds slack are formed (the others' masks are zero throughout)
        act = np.flatnonzero(MS.any(axis=0) | MH.any(axis=0))
        na = act.size
        sel = np.r_[act, npt + act] if gate else act
        CxT_a = np.ascontiguousarray(CxT[:, :, sel])
        BxT_a = np.ascontiguousarray(BxT[:, sel, :])
        w_a, sv_a = wts[act], (sv[:, act] if gate else None)
        MS, MH = MS[:, act], MH[:, act]
        nb = _boundaries(idx, MH) if gate and boundary else None

        def rows(Yc: np.ndarray, CxT_a=CxT_a) -> np.ndarray:  # Re(C y) per system at the hit's points
            return np.matmul(Yc.view(np.float64)[:, None, :], CxT_a)[:, 0, :]

        def inputs(c: np.ndarray, d: np.ndarray | None, BxT_a=BxT_a) -> np.ndarray:  # B [c; d] per system
            f = c if d is None else np.concatenate([c, d], axis=1)
            return np.ascontiguousarray(np.matmul(f[:, None, :], BxT_a)[:, 0, :]).view(np.complex128)

        for j, i_s in enumerate(idx):
            ms, mh = MS[j], MH[j]
            e = i_s - i
            if e == 1:
                Y = E * Y + Gam * (bF * Fu[i])
            elif e > 1:  # a taut gap: each system's exact block advance (chunks of its table)
                for s, m in enumerate(marchers):
                    y, a = Y[s], i
                    while a < i_s:
                        b = min(a + m.block_max, i_s)
                        y = m._advance(y, Fu[a:b])
                        a = b
                    Y[s] = y
            xv = rows(Y)
            ci = w_a * ms * (t0 + kr * xv[:, :na])
            di = ms * sv_a * xv[:, na:] if gate else None
            F = Fu[i_s]
            Yh = Eh * Y + Gh * (bF * F + inputs(ci, di))
            xh = rows(Yh)
            gh = t0 + kr * xh[:, :na]
            ch = w_a * mh * gh
            dh = mh * sv_a * xh[:, na:] if gate else None
            if nb is not None and nb[j].any():  # the gate's moving spell boundaries (docstring)
                g0 = t0[0] + kr[0] * xv[0, :na]
                rate = np.abs(gh[0] - g0) / (0.5 * m0.dt)
                rate = np.maximum(rate, BOUNDARY_RATE_FLOOR * max(float(np.max(rate[nb[j] > 0])), 1e-300))
                dh = dh - nb[j] * sv_a[0] * xh[0, na:] * (gh - gh[0]) / (rate * m0.dt)
            Y = E * Y + Gam * (bF * F + inputs(ch, dh))
            C[:, j, act] = ch
            if gate:
                D[:, j, act] = dh
            i = i_s + 1
        out.append((idx, C, D))
    return out


class _Hit:
    """One hit's marching state (:meth:`Marcher.march_many`): its force, range and limits, the state
    ``y`` at step ``i``, block length ``B``, the last / first slack step, the runaway scale."""

    def __init__(self, Fu, start, stop, ipk, quiet, m1, out, modes: int, block: int) -> None:
        self.Fu, self.stop, self.ipk, self.quiet, self.m1, self.out = Fu, int(stop), int(ipk), int(quiet), int(m1), out
        self.y = np.zeros(modes, dtype=complex)
        self.i, self.B, self.last, self.first, self.scale = int(start), int(block), int(ipk), -1, 0.0
        self.stepping = False
        self.done = self.i >= self.stop
        self.pull = 0.0  # the largest -kr x / T0 of any point while none has been slack (bounded above)
        self.masks: list = []  # per slack step (index, start mask, midpoint mask) (points,) bool


def march_hit_stepwise(m: Marcher, Fu: np.ndarray, start: int, stop: int, ipk: int, quiet: int, m1: int,
                       out: list) -> tuple[int, int]:
    """The step-by-step loop :meth:`Marcher.march` replaces (the reference of its test); returns
    the same span."""
    E, Gam, bF, Cp, wts, t0, kr = m.E, m.Gam, m.bF, m.Cp, m.wts, m.t0, m.kr
    y = np.zeros(E.size, dtype=complex)
    last, scale, first = ipk, 0.0, -1
    for i in range(start, stop):
        x = np.real(Cp @ y)
        if i <= ipk + m1:
            scale = max(scale, float(np.max(np.abs(x))))
        elif not np.all(np.abs(x) < 1e3 * scale):
            raise MewPhysicsError(_RUNAWAY)
        ci = wts * np.minimum(0.0, t0 + kr * x)
        if ci.any():
            last = i
            first = i if first < 0 else first
            y, ch, dh = m.slack_step(y, ci, Fu[i])
            out.append((i, ch, dh))
        else:
            if i - last > quiet:
                break
            y = E * y + Gam * (bF * Fu[i])
    return (first, last + 1) if first >= 0 else (0, 0)


__all__ = ["BLOCK_MAX", "BLOCK_MIN", "Marcher", "Schedule", "conjugate_half", "replay_frozen", "fine_dft", "fine_dft_rows", "fine_forces", "march_hit_stepwise",
           "windowed_force_dft"]
