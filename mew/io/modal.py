"""Modal extraction from FRFs: LSCF (least-squares complex frequency) poles through sdypy-EMA,
automatic pole selection from the stabilisation diagram, mode shapes by LSFD (sdypy-EMA).

sdypy-EMA's own pole selection is interactive (``Model.select_poles`` opens a Qt/Tk chart) or
needs the approximate frequencies in advance (``select_closest_poles``); its stability test
(``stabilization._stabilization``) compares each order only with the previous one and prints a
progress bar. So the poles per model order come from ``Model.get_poles('lscf')`` and the
selection is done here:

1. keep physical poles: Im(s) > 0, Re(s) < 0, frequency inside [f_lower, f_upper];
2. a pole is *stable* at order i when a pole of order i - 1 lies within ``df_rel`` in frequency
   and ``dzeta_rel`` in damping; it *persists* over the run of consecutive stable orders ending
   there (a chain of links);
3. poles persisting over at least ``n_stable`` consecutive orders are clustered by frequency
   (single linkage, relative gap ``cluster_rel``); each cluster with poles at ``n_stable`` or more
   orders is a mode, at the median frequency and damping of its poles.

Refinement (``refine=True``, the default): LSCF is a linear least-squares estimator and is biased
by noise, mostly in damping; on 6 modes / 8 sensors with 1 % noise its damping of a pair of modes
2 % apart came out 9-12 % off even at order 60 (noise-free it is exact). So the selected poles
are polished by a nonlinear least-squares fit of the pole-residue model (residues and lower/upper
residual terms solved linearly for given poles: variable projection), weighted by 1/sqrt(noise
variance) when the FRFs carry one: the maximum-likelihood fit under Gaussian noise. Shapes are
then that fit's residues; without refinement they are the LSFD modal constants with lower and
upper residuals (sdypy-EMA ``Model.get_constants``) at the LSCF poles.

Band: sdypy-EMA's LSCF maps [0, f_upper] onto the unit circle and ``f_lower`` only drops lines.
A narrow band far from 0 Hz with strong modes below it did not stabilise (170-210 Hz with five
modes under 170 Hz: no pole stable over two orders up to order 40), so use a band that starts
near 0 Hz and exclude unwanted modes afterwards.
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from mew.errors import MewInputError
from mew.io.types import FrfData, Mode

_FORMS = {"displacement": "receptance", "velocity": "mobility", "acceleration": "accelerance"}


@dataclass
class StabilisationDiagram:
    """Poles per model order. ``orders[i]`` is the LSCF polynomial order (number of poles) of row i;
    ``poles[i]`` the physical poles [rad/s] in the band, ``f_hz[i]`` their natural frequencies
    [Hz], ``zeta[i]`` damping ratios, ``stable[i]`` True where stable in frequency and damping with
    respect to the previous order, ``persist[i]`` the number of consecutive orders (this one
    included) over which that pole has been stable."""

    orders: np.ndarray
    poles: list[np.ndarray]
    f_hz: list[np.ndarray]
    zeta: list[np.ndarray]
    stable: list[np.ndarray]
    persist: list[np.ndarray]
    f_lower: float
    f_upper: float
    df_rel: float
    dzeta_rel: float


def _freq_to_fz(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    wn = np.abs(p)
    return wn / (2 * np.pi), -p.real / wn


def _model(frf: FrfData, f_lower: float, f_upper: float, max_order: int):
    from sdypy import EMA

    freq = np.asarray(frf.freq, dtype=float)
    H = np.array(frf.H, dtype=complex)
    if H.ndim != 2 or H.shape[1] != len(freq):
        raise MewInputError(f"H has shape {H.shape}, freq has {len(freq)} lines", where="frf.H")
    if not (0 <= f_lower < f_upper <= freq[-1]):
        raise MewInputError(f"band [{f_lower}, {f_upper}] Hz is not inside (0, {freq[-1]}] Hz", where="band")
    df = np.diff(freq)
    if np.any(np.abs(df - df[0]) > 1e-6 * df[0]):
        raise MewInputError("frequency lines are not evenly spaced", where="frf.freq")
    if abs(freq[0] / df[0] - round(freq[0] / df[0])) > 1e-6:
        raise MewInputError("the frequency grid does not contain 0 Hz (freq[0] is not a multiple of the spacing)",
                            where="frf.freq")
    inband = (freq >= f_lower) & (freq <= f_upper)
    if not np.all(np.isfinite(H[:, inband])):
        raise MewInputError("FRF has NaN/inf inside the band", where="frf.H")
    # lines outside the band do not enter LSCF, but NaN there (0 Hz of an accelerance) would
    # poison its FFT sums
    H[~np.isfinite(H)] = 0.0
    quantities = set(frf.quantities) if frf.quantities else {"displacement"}
    if len(quantities) != 1:
        raise MewInputError("rows mix quantities: convert them first (mew.io.frf.frf_as_quantity)",
                            where="frf.quantities")
    form = _FORMS[quantities.pop()]
    # upper is passed one line above f_upper: Model() cuts the FRF just below 'upper'
    up = min(f_upper + df[0], freq[-1])
    return EMA.Model(frf=H, freq=freq, lower=f_lower, upper=up, pol_order_high=int(max_order), frf_form=form)


def stabilisation_diagram(frf: FrfData, f_lower: float, f_upper: float, max_order: int = 30, *,
                          df_rel: float = 0.01, dzeta_rel: float = 0.05) -> StabilisationDiagram:
    """LSCF poles for model orders 2, 4, ..., 2 max_order on the band [f_lower, f_upper] Hz, with the
    stability flags (frequency within ``df_rel``, damping within ``dzeta_rel`` of a pole of the
    previous order)."""
    model = _model(frf, f_lower, f_upper, max_order)
    return _diagram(model, f_lower, f_upper, df_rel, dzeta_rel)


def _diagram(model, f_lower: float, f_upper: float, df_rel: float, dzeta_rel: float) -> StabilisationDiagram:
    model.get_poles("lscf", show_progress=False)
    orders, poles, fs, zs, stable, persist = [], [], [], [], [], []
    prev_f = prev_z = prev_p = None
    for i, p in enumerate(model.all_poles):
        p = np.asarray(p, dtype=complex)
        p = p[np.isfinite(p) & (p.imag > 0) & (p.real < 0)]
        f, z = _freq_to_fz(p)
        keep = (f >= f_lower) & (f <= f_upper)
        p, f, z = p[keep], f[keep], z[keep]
        o = np.argsort(f)
        p, f, z = p[o], f[o], z[o]
        st = np.zeros(len(p), bool)
        ps = np.ones(len(p), int)
        if prev_f is not None and len(prev_f):
            for k in range(len(p)):
                rel_f = np.abs(prev_f - f[k]) / prev_f
                rel_z = np.abs(prev_z - z[k]) / np.maximum(prev_z, 1e-12)
                ok = (rel_f < df_rel) & (rel_z < dzeta_rel)
                if ok.any():
                    j = np.flatnonzero(ok)[np.argmin(rel_f[ok])]
                    st[k] = True
                    ps[k] = prev_p[j] + 1
        orders.append(2 * (i + 1))
        poles.append(p)
        fs.append(f)
        zs.append(z)
        stable.append(st)
        persist.append(ps)
        prev_f, prev_z, prev_p = f, z, ps
    return StabilisationDiagram(orders=np.array(orders), poles=poles, f_hz=fs, zeta=zs, stable=stable,
                                persist=persist, f_lower=f_lower, f_upper=f_upper, df_rel=df_rel,
                                dzeta_rel=dzeta_rel)


def select_stable_poles(diag: StabilisationDiagram, *, n_stable: int = 5, cluster_rel: float = 0.003
                        ) -> list[tuple[float, float, int]]:
    """Automatic pole selection: (f_hz, zeta, n_orders) per mode, sorted by frequency.

    Poles that persisted over ``n_stable`` or more consecutive orders are clustered by frequency
    (single linkage, relative gap ``cluster_rel``); a cluster spanning ``n_stable`` or more orders
    is a mode at the median frequency and damping of its poles. ``cluster_rel`` must stay below the
    relative spacing of the closest modes to be resolved (0.3 % by default: a 2 % split peak stays
    two modes)."""
    cand = []
    for i, (f, z, ps) in enumerate(zip(diag.f_hz, diag.zeta, diag.persist)):
        for k in np.flatnonzero(ps >= n_stable):
            cand.append((f[k], z[k], i))
    if not cand:
        return []
    cand.sort()
    clusters: list[list[tuple[float, float, int]]] = [[cand[0]]]
    for c in cand[1:]:
        if (c[0] - clusters[-1][-1][0]) / clusters[-1][-1][0] < cluster_rel:
            clusters[-1].append(c)
        else:
            clusters.append([c])
    modes = []
    for cl in clusters:
        orders = {c[2] for c in cl}
        if len(orders) < n_stable:
            continue
        f = float(np.median([c[0] for c in cl]))
        z = float(np.median([c[1] for c in cl]))
        modes.append((f, z, len(orders)))
    return modes


class _Poles:
    """The two attributes sdypy-EMA's get_constants reads from ``whose_poles``."""

    def __init__(self, poles: np.ndarray) -> None:
        self.all_poles = [np.asarray(poles, dtype=complex)]
        self.pole_ind = np.array([[0, i] for i in range(len(poles))], dtype=int)


def _poles(f: np.ndarray, z: np.ndarray) -> np.ndarray:
    w = 2 * np.pi * np.asarray(f, dtype=float)
    z = np.asarray(z, dtype=float)
    return -z * w + 1j * w * np.sqrt(1 - z ** 2)


def _basis(freq: np.ndarray, poles: np.ndarray, k: int) -> np.ndarray:
    """Real design matrix [Re; Im] (2 L, 2 m + 4) of the model
    (i w)^k [sum_r A_r/(i w - s_r) + conj(A_r)/(i w - conj s_r) - LR/w^2 + UR], unknowns
    Re A_r, Im A_r, Re LR, Im LR, Re UR, Im UR."""
    iw = 2j * np.pi * freq[:, None]
    g = iw ** k
    a = 1 / (iw - poles[None, :]) + 1 / (iw - np.conj(poles)[None, :])
    b = 1j / (iw - poles[None, :]) - 1j / (iw - np.conj(poles)[None, :])
    lr = -1 / (2 * np.pi * freq[:, None]) ** 2
    cols = [g * a, g * b, g * lr, 1j * g * lr, g * np.ones_like(lr), 1j * g * np.ones_like(lr)]
    C = np.concatenate(cols, axis=1)
    return np.concatenate([C.real, C.imag], axis=0)


def _fit_residues(freq: np.ndarray, H: np.ndarray, W: np.ndarray, poles: np.ndarray, k: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Residues (rows, m) for given poles and the weighted residual vector."""
    P = _basis(freq, poles, k)
    m = len(poles)
    res, A = [], np.empty((H.shape[0], m), complex)
    for i in range(H.shape[0]):
        w = np.concatenate([W[i], W[i]])
        y = np.concatenate([H[i].real, H[i].imag])
        c, *_ = np.linalg.lstsq(P * w[:, None], y * w, rcond=None)
        A[i] = c[:m] + 1j * c[m:2 * m]
        res.append((y - P @ c) * w)
    return A, np.concatenate(res)


def _one_blas_thread():
    """Many small least-squares solves run ~10x slower with a multi-threaded BLAS (measured 27 ms
    against 2 ms per evaluation on 2 cores): limit it to one thread when threadpoolctl is there."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: only a speed-up
        return nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


class _VarPro:
    """The refinement's weighted residual and its exact Jacobian over the poles' parameters, residues
    and residual terms eliminated (variable projection; Golub & Pereyra 1973, the full derivative, not
    Kaufman's approximation). All rows at once: the design matrix is shared and only the rows'
    weights differ, so one stacked QR per evaluation. Written here (not scipy's or sdypy's) because
    neither has a variable-projection Jacobian; the 2-point differences it replaces cost one
    residual evaluation per parameter (2 per mode) at every iteration (DECISIONS, speed fifth pass).

    Parameters x = [relative frequency changes (n), log damping ratios (n)] about ``f0`` [Hz]."""

    def __init__(self, freq: np.ndarray, H: np.ndarray, W: np.ndarray, k: int, f0: np.ndarray) -> None:
        self.freq, self.k, self.f0 = freq, k, f0
        self.w = np.concatenate([W, W], axis=1)  # (rows, 2 L): Re and Im parts share a line's weight
        self.yw = np.concatenate([H.real, H.imag], axis=1) * self.w
        self._x: np.ndarray | None = None

    def _solve(self, x: np.ndarray) -> None:
        if self._x is not None and np.array_equal(x, self._x):
            return
        n = len(self.f0)
        f, z = self.f0 * (1 + x[:n]), np.exp(x[n:])
        s = _poles(f, z)
        P = _basis(self.freq, s, self.k)
        Pw = self.w[:, :, None] * P[None]
        Q, R = np.linalg.qr(Pw)
        qy = np.einsum("rlp,rl->rp", Q, self.yw)
        self._x, self._s, self._f, self._z = np.array(x, copy=True), s, f, z
        self._Q, self._R = Q, R
        self._c = np.linalg.solve(R, qy[:, :, None])[:, :, 0]  # (rows, 2 m + 4)
        self._r = self.yw - np.einsum("rlp,rp->rl", Q, qy)

    def residual(self, x: np.ndarray) -> np.ndarray:
        """Weighted residuals [Re; Im] of every row, concatenated (the :func:`_fit_residues` vector)."""
        self._solve(x)
        return self._r.ravel()

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """d residual / d x (rows x 2 L, 2 n): -(P_perp dP c + P^+^T dP^T r) per row."""
        self._solve(x)
        n = len(self.f0)
        s, f, z = self._s, self._f, self._z
        w = 2 * np.pi * f
        # d s / d x: the frequency's relative change (s scales with w) and the log damping
        ds = np.concatenate([s / w * 2 * np.pi * self.f0, (-w - 1j * w * z / np.sqrt(1 - z ** 2)) * z])
        mode = np.concatenate([np.arange(n), np.arange(n)])
        iw = 2j * np.pi * self.freq[:, None]
        g = iw ** self.k
        q1 = g / (iw - s[None, :]) ** 2
        q2 = g / (iw - np.conj(s)[None, :]) ** 2
        qa, qb = q1[:, mode], q2[:, mode]
        da = ds[None, :] * qa + np.conj(ds)[None, :] * qb  # (L, 2 n): the 'a' column of each parameter's mode
        db = 1j * ds[None, :] * qa - 1j * np.conj(ds)[None, :] * qb
        Da = np.concatenate([da.real, da.imag], axis=0)  # (2 L, 2 n)
        Db = np.concatenate([db.real, db.imag], axis=0)
        c, r, Q, R = self._c, self._r, self._Q, self._R
        wa, wb = self.w[:, :, None] * Da[None], self.w[:, :, None] * Db[None]  # (rows, 2 L, 2 n)
        D = wa * c[:, None, mode] + wb * c[:, None, n + mode]
        E = np.zeros((len(c), R.shape[1], 2 * n))
        cols = np.arange(2 * n)
        E[:, mode, cols] = np.einsum("rlj,rl->rj", wa, r)
        E[:, n + mode, cols] = np.einsum("rlj,rl->rj", wb, r)
        J = D - Q @ (np.swapaxes(Q, 1, 2) @ D) + Q @ np.linalg.solve(np.swapaxes(R, 1, 2), E)
        return -J.reshape(-1, 2 * n)


#: evaluations the refinement may spend before it stops where it is (see :func:`refine_modes`)
REFINE_MAX_NFEV = 500


def refine_modes(frf: FrfData, f_lower: float, f_upper: float, f_hz: np.ndarray, zeta: np.ndarray, *,
                 jacobian: str = "analytic", max_nfev: int | None = REFINE_MAX_NFEV,
                 info: dict | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nonlinear least-squares polish of poles (f_hz [Hz], zeta [-]) on [f_lower, f_upper] Hz, all
    rows at once, residues by variable projection; weights 1/sqrt(noise_var) if the FRFs have it.
    ``jacobian``: "analytic" (the variable-projection derivative, :class:`_VarPro`) or "2-point"
    (scipy's differences, step 1e-7: the former rule, kept to compare against). Returns (f_hz, zeta,
    residues (rows, modes)).

    ``max_nfev``: the refinement stops after this many residual evaluations and returns its last
    iterate (trust-region steps only ever lower the cost, so that iterate fits better than the start);
    None is scipy's own limit (100 x parameters). Why a limit: on the hard-hit run of a recording with
    slackening hinges, the run is not a linear modal model, the selection returns 15 poles and the
    polish crawled through scipy's 3000 evaluations at the tolerances below, 52 s of a 78 s diagnosis
    (DECISIONS 97). Runs that converge need 5 to ~400 evaluations (the slowest seen: 385, a
    pretension recording with 6 modes), so 500 leaves every converging run's arithmetic unchanged.
    ``info`` (optional dict) receives ``nfev`` and ``converged`` (False when the limit stopped it)."""
    if jacobian not in ("analytic", "2-point"):
        raise MewInputError(f"jacobian must be 'analytic' or '2-point', got {jacobian!r}", where="jacobian")
    if max_nfev is not None and (not isinstance(max_nfev, (int, np.integer)) or max_nfev < 1):
        raise MewInputError(f"max_nfev must be a positive integer or None, got {max_nfev!r}", where="max_nfev")
    m = (frf.freq >= f_lower) & (frf.freq <= f_upper)
    freq = np.asarray(frf.freq[m], dtype=float)
    H = np.asarray(frf.H[:, m], dtype=complex)
    if frf.noise_var is not None and np.all(np.asarray(frf.noise_var)[:, m] > 0):
        W = 1 / np.sqrt(np.asarray(frf.noise_var)[:, m])
    else:
        W = np.ones(H.shape)
    W = W / np.sqrt(np.mean(np.abs(W * H) ** 2))  # weighted data of unit RMS: the solver's tolerances are absolute
    q = frf.quantities[0] if frf.quantities else "displacement"
    k = {"displacement": 0, "velocity": 1, "acceleration": 2}[q]
    f0 = np.asarray(f_hz, dtype=float)
    z0 = np.asarray(zeta, dtype=float)
    n = len(f0)
    # parameters: relative frequency change and log damping (both O(1) steps)
    x0 = np.concatenate([np.zeros(n), np.log(z0)])

    def unpack(x):
        return f0 * (1 + x[:n]), np.exp(x[n:])

    def fun(x):
        f, z = unpack(x)
        return _fit_residues(freq, H, W, _poles(f, z), k)[1]

    lo = np.concatenate([np.full(n, -0.05), np.full(n, np.log(1e-5))])
    hi = np.concatenate([np.full(n, 0.05), np.full(n, np.log(0.5))])
    with _one_blas_thread():
        if jacobian == "analytic":
            vp = _VarPro(freq, H, W, k, f0)
            sol = least_squares(vp.residual, np.clip(x0, lo, hi), jac=vp.jacobian, bounds=(lo, hi), method="trf",
                                x_scale=1.0, xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev)
        else:
            sol = least_squares(fun, np.clip(x0, lo, hi), bounds=(lo, hi), method="trf", x_scale=1.0,
                                diff_step=1e-7, xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev)
    if info is not None:
        info["nfev"], info["converged"] = int(sol.nfev), bool(sol.status > 0)
    f, z = unpack(sol.x)
    A, _ = _fit_residues(freq, H, W, _poles(f, z), k)
    return f, z, A


def extract_modes(frf: FrfData, f_lower: float, f_upper: float, max_order: int = 30, *, df_rel: float = 0.01,
                  dzeta_rel: float = 0.05, n_stable: int = 5, cluster_rel: float = 0.003, refine: bool = True,
                  return_diagram: bool = False, jacobian: str = "analytic"
                  ) -> list[Mode] | tuple[list[Mode], StabilisationDiagram]:
    """Modes in [f_lower, f_upper] Hz: LSCF poles, automatic stable-pole selection (see
    select_stable_poles), LSFD residues as shapes (one complex value per FRF row, the receptance
    residue in response-displacement unit per N times rad/s whatever the FRF quantity).

    The damping returned is that of the FRFs as given: if they were estimated with an exponential
    window, correct it with mew.io.frf.remove_window_damping(f, zeta, frf.exp_tau_s). ``jacobian``: the
    refinement's (:func:`refine_modes`)."""
    model = _model(frf, f_lower, f_upper, max_order)
    diag = _diagram(model, f_lower, f_upper, df_rel, dzeta_rel)
    sel = select_stable_poles(diag, n_stable=n_stable, cluster_rel=cluster_rel)
    modes: list[Mode] = []
    if sel:
        f = np.array([s[0] for s in sel])
        z = np.array([s[1] for s in sel])
        refined: dict = {}
        if refine:
            f, z, A = refine_modes(frf, f_lower, f_upper, f, z, jacobian=jacobian, info=refined)
        else:
            _, A = model.get_constants(method="lsfd", whose_poles=_Poles(_poles(f, z)), f_lower=f_lower,
                                       f_upper=f_upper, upper_r=True, lower_r=True)
        for k, (fk, zk, nk) in enumerate(zip(f, z, [s[2] for s in sel])):
            modes.append(Mode(f_hz=float(fk), zeta=float(zk), shape=np.asarray(A[:, k]),
                              extra={"n_orders": nk, "f_lscf_hz": sel[k][0], "zeta_lscf": sel[k][1],
                                     **{f"refine_{key}": v for key, v in refined.items()}}))
    return (modes, diag) if return_diagram else modes


def plot_stabilisation(diag: StabilisationDiagram, frf: FrfData | None = None, modes: list[Mode] | None = None,
                       ax=None):
    """Stabilisation chart (matplotlib): poles per order (stable filled, others hollow), the sum of
    |H| over rows on a log scale behind it if ``frf`` is given, selected ``modes`` as vertical lines.
    Returns the Axes."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(9, 5))
    for o, f, st in zip(diag.orders, diag.f_hz, diag.stable):
        ax.plot(f[~st], np.full((~st).sum(), o), "o", mfc="none", mec="0.6", ms=4)
        ax.plot(f[st], np.full(st.sum(), o), "o", color="tab:green", ms=4)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("model order")
    ax.set_xlim(diag.f_lower, diag.f_upper)
    if frf is not None:
        ax2 = ax.twinx()
        m = (frf.freq >= diag.f_lower) & (frf.freq <= diag.f_upper)
        ax2.semilogy(frf.freq[m], np.sum(np.abs(frf.H[:, m]), axis=0), color="tab:blue", lw=1)
        ax2.set_ylabel("sum |H|")
    for md in modes or []:
        ax.axvline(md.f_hz, color="tab:red", lw=0.8, ls="--")
    ax.set_title(f"stabilisation: df < {diag.df_rel:.0%}, dzeta < {diag.dzeta_rel:.0%}")
    return ax
