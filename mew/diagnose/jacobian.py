"""Analytic Jacobian of the fit's whitened residuals (mew.diagnose.fit) for matrix-based models.

Derivation. A run's model FRF at a line s = i w (+ 1/tau under an exponential window) is
H_k(s) = s^k R Z(s)^-1 f with Z(s) = K + s C + s^2 M (the suspended, assembled matrices of
:func:`mew.diagnose.modal_cache.suspended_matrices`; gyroscopic and circulatory terms sit in C and K,
hysteretic damping makes K complex), R the channels' point rows, f the excitation's row and k = 0, 1, 2
for displacement, velocity, acceleration. So dH_k/dp = -s^k R Z^-1 (dZ/dp) Z^-1 f. Through the modal
solution the FRF already has (first-order form, eigenvalues lam, right eigenvectors V, the positions'
rows X = V[:n], left rows Y = (V^-1)[:, n:] M^-1 so that Z(s)^-1 = X diag(1 / (s - lam)) Y):

    dH_k/dp (s) = -s^k (R X) diag(P(s)) [Y dK X + s Y dC X + s^2 Y dM X] diag(P(s)) (Y f),

P_m(s) = 1 / (s - lam_m): a double modal sum, exact for the finite model (no truncation: all 2n
modes). Y dX X keeps the block pattern of the block-by-block eigen-solution (the coupling graph of
M, C, K), so it is formed and applied block by block (a smeared model at rest: 2 x 2 blocks); a
derivative that couples two blocks is applied densely.
dM/dp, dC/dp, dK/dp come from the ASSEMBLY, never from the FRFs: for the parameters every term is
linear in (:data:`LINEAR`: stiffnesses, dampings, masses, loss factors, pre-stress) the one-sided
difference (X(p + h) - X(p)) / h against the system already assembled, which for a linear term IS
the analytic derivative (exact up to round-off, ~1e-11 relative); for the others (the clasp
geometry: hinge width and offset, spatial fields) central differences, step 1e-4 of the parameter's
scale (truncation ~1e-8 relative). An assembly costs 0.1-0.5 ms; a residual evaluation (eigen-
solution, FRFs and nuisance solve of every run) several times that.

The residual is the nuisance-profiled one (variable projection, mew.diagnose.nuisance): with the
whitened design A(p) (common and channel gains scale the model FRF; upper residuals do not depend
on p) and its prior rows W, r = P_perp [b; 0], b = (H_meas - H_model) / sigma. Golub & Pereyra
(SIAM J. Numer. Anal. 10, 1973) give dr = P_perp (db - dA beta) - (A^+)^T dA^T r; Kaufman (BIT 15,
1975) drops the second term. Here db - dA beta = -(1 + g + a_c) dH / sigma (the fitted common gain g
and channel gain a_c), and the second term is cheap (dA^T r is the gains' inner products of dH with
the residual), so it is kept: the Jacobian is the exact derivative of what the fit minimises
(tests/test_diagnose_jacobian.py: against central differences, 1e-5 per column).

The gain tie (mew.diagnose.nuisance.GainTie). A hammer's later run (2) has its gains x_2 (common cubic
and channel gains, q of them) under the prior N(mu, C), mu = M x_1, C = M Sigma_1 M^T + s^2 I, from its
reference run's (1) MAP gains x_1 and their covariance Sigma_1 = [(A_1a^T A_1a)^-1]_qq (A_1a: run 1's
design with its constant prior rows), M the carry of the cubic onto run 2's lines (not p-dependent).
Its block of the vector is [Re r_2; Im r_2; W (x_2 - mu)] with r_2 = P_perp2 t_2, t_2 = [b_2; W mu],
design A_2a = [A_2; W E] (E picks the gains; W^T W = C^-1, W = chol(C^-1)^T as the solve forms it).
Golub-Pereyra with the target and the prior rows moving: d rho_2 = P_perp2 (dt - dA beta) -
(A_2a^+)^T dA_2a^T rho_2, where the prior rows of dt - dA beta are W dmu - dW (x_2 - mu) and dA_2a^T rho_2
gains E^T dW^T rho_p (rho_p = -W (x_2 - mu), the prior rows of rho). dmu = M dx_1, dx_1 from run 1's own
projection: dbeta_1 = A_1a^+ (db_1 - dA_1 beta_1) + (A_1a^T A_1a)^-1 dA_1^T r_1 = D^-1 R^-1 y, the same
y = Q^T V + R^-T D^-1 w whose Q y the residual's derivative subtracts (no extra solve). dW from
dSigma_1 = -(X + X^T), X = S_qq (dA_1q^T A_1) S_:q (S = (A_1a^T A_1a)^-1 from that QR), then
d(C^-1) = -C^-1 M dSigma_1 M^T C^-1 and the Cholesky factor's derivative dL = L Phi(L^-1 d(C^-1) L^-T)
(Phi: lower triangle, diagonal halved), dW = dL^T. Size of the dW term: it multiplies x_2 - mu, so
|dW (x_2 - mu)| <= |dW W^-1| |W (x_2 - mu)| with |dW W^-1| ~ (1/2) lambda / (lambda + s^2) |d ln Sigma_1|
(lambda: Sigma_1's share of C; a gain's information goes as |H|^2 / sigma^2, so d ln Sigma_1 ~ -2 d ln H
weighted to the peaks, as the column itself): relative to a column ~ lambda / (lambda + s^2) x |prior
rows| / |H / sigma|, 1e-5-1e-2 for the channel gains and the cubic's upper coefficients of 40-80
lines, where lambda ~ s^2. Measured (benchmarks/tie_jacobian.py, tests/test_diagnose_jacobian.py)
2.4e-5 to 5.7e-3 per column: above the 1e-5 tolerance, so the term is included (``TIE_COVARIANCE``
False drops it). The reference's block is the untied one (its vector does not see run 2); the sum of
squares of the runs is the joint least squares (nuisance module doc), but the Jacobian is that of the
vector [run 1; run 2] the fit uses. A tied run whose reference took finite differences takes them too
(re-solved with its reference: alone it would be solved untied, mew.diagnose.fit).

Not matrix-based, hence finite differences (scipy's 2-point rule, the fit's ``diff_step``): a loaded
run (its static contact and constraint basis move with the stiffness), a free run of the tension-only
hinges under recorded hits (their time-stepped response, mew.diagnose.slack) and modal-table rows. A
model whose modal solution is ill-conditioned (the FRF's direct-solve route) also takes them.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import scipy.linalg as sla

from mew.diagnose.evaluate import _rows, _run_system, predict_frf, run_system
from mew.diagnose.modal_cache import _modal, _pole_factors, suspended_matrices
from mew.diagnose.nuisance import (
    GAIN_DEGREE,
    StackedQR,
    _gram,
    _prior_weights,
    _solve,
    _unit,
    channel_gain_prior,
    noise_sigma,
    profiles,
)

#: relative step (of the parameter's scale) of the assembly's central differences
ASSEMBLY_STEP = 1e-4
_ORDER = {"displacement": 0, "velocity": 1, "acceleration": 2}
#: False: Kaufman's approximation (the projection's second term dropped; tests show what it costs)
GOLUB_PEREYRA = True
#: False: a tied run's prior weight W is held (its derivative through the reference's Sigma_1 dropped:
#: module doc, "The gain tie"; tests measure what that costs)
TIE_COVARIANCE = True
#: Jacobian blocks taken analytically and by finite differences since import (run blocks, per kind)
BLOCKS: Counter = Counter()


def analytic_run(spec, o) -> bool:
    """Whether FrfObs ``o`` of model ``spec`` takes the analytic route (module doc): a matrix-based
    system (no contact constraints; the tension-only hit response only where its hits slacken
    nothing, :func:`mew.diagnose.slack.linear_run`) with a usable modal solution."""
    frame = o.channels[0].frame if o.channels else "ring"
    system = run_system(spec, o.condition, sensor_frame=frame)
    if system.contact is not None:
        return False
    if ("slack_hinges" in system.physics and not system.basis.hub_dofs
            and getattr(o, "hits", None) is not None):
        from mew.diagnose.slack import linear_run  # a run whose hits slacken nothing is its linear model

        if not linear_run(system, o):
            return False
    return _modal(system).lu is not None


def _left_rows(md) -> np.ndarray:
    """Y = (V^-1)[:, n:] M^-1 (2n, n) of a modal solution, kept on it."""
    Y = md.__dict__.get("_Y")
    if Y is None:
        n = md.n
        E = np.zeros((2 * n, n), dtype=md.V.dtype)
        E[n:] = np.eye(n)
        Y = md.__dict__["_Y"] = sla.lu_solve(md.lu, E, check_finite=False) @ md.Minv
    return Y


#: parameters every term's assembly is LINEAR in (the others held): their matrix derivative is the
#: exact one-sided difference (X(p + h) - X(p)) / h, against the system already assembled at p (one
#: assembly instead of two). Bilinear products (hysteretic K (1 + i eta): dK/dk_r depends on eta)
#: stay exact: the difference is taken at the current values of all the others.
LINEAR = frozenset({"k_r", "k_v", "EI", "c_r", "c_v", "eta", "eta_ring", "eta_hinge", "sigma0", "hub_mass",
                    "sensor_mass", "c_tread_r", "c_tread_v", "alpha_m"})


def matrix_derivatives(spec_at, p_phys: float, dp_dx: float, condition: dict, frame: str, step: float,
                       base=None, linear: bool = False, raw: bool = False
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """dM/dx, dC/dx, dK/dx of the suspended matrices at a condition by differences of the assembly:
    ``spec_at(p)`` is the model with the parameter at physical value p, ``step`` its physical step,
    ``dp_dx`` the fit coordinate's derivative (p for log parameters, the scale for linear ones).
    ``linear`` (the parameter is in :data:`LINEAR`) with ``base`` (the suspended (M, C, K) at p): the
    one-sided difference, exact up to round-off; else central differences. ``raw``: of the assembled
    matrices themselves (no hub suspension: what the mode list of the modal prefit is taken of).
    None when the assembly changes shape or gains contact constraints (then finite differences)."""
    points = (p_phys + step,) if linear and base is not None else (p_phys + step, p_phys - step)
    out = []
    for p in points:
        sy = _run_system(spec_at(p), condition, frame)
        if sy.contact is not None:
            return None
        out.append((sy.M, sy.C, sy.K) if raw else suspended_matrices(sy)[:3])
    lo, h = (base, step) if len(out) == 1 else (out[1], 2.0 * step)
    if any(a.shape != b.shape for a, b in zip(out[0], lo)):
        return None
    f = dp_dx / h
    return tuple((a - b) * f for a, b in zip(out[0], lo))  # type: ignore[return-value]


def _in_blocks(md) -> np.ndarray:
    """(n, n) bool: the coordinate pairs inside one block of the modal solution, kept on it."""
    mask = md.__dict__.get("_in_blocks")
    if mask is None:
        mask = np.zeros((md.n, md.n), dtype=bool)
        for idx, _cols in md.groups:
            mask[idx[:, :, None], idx[:, None, :]] = True
        md.__dict__["_in_blocks"] = mask
    return mask


#: an entry of dM, dC or dK outside the eigen-solution's blocks up to this share of its largest one
#: is round-off of the quadratures (coupling zeros come out at ~1e-17 of the diagonal) and dropped;
#: above it the parameter's derivative is applied as a dense matrix
BLOCK_TOL = 1e-10


def modal_blocks(system, dmats: list) -> tuple[list, dict] | None:
    """Y dX X of every matrix derivative (``dmats``: (dM, dC, dK) per parameter) in modal coordinates:
    block by block where the derivative keeps the eigen-solution's blocks (per block size, with
    coordinates idx (k, m) and eigen-columns cols (k, 2m): arrays (3, params, k, 2m, 2m) for dK, dC,
    dM), and as dense (3, 2n, 2n) matrices for the parameters whose derivative couples two blocks
    (the clasp offset at a symmetric position, where the model's a_n / b_p coupling vanishes and its
    derivative does not). Returns (blocks, {parameter index: dense}), or None without a usable modal
    solution."""
    md = _modal(system)
    if md.groups is None or md.lu is None:
        return None
    inside = _in_blocks(md)
    n = md.n
    X, Y = md.V[:n], _left_rows(md)
    D = np.stack([np.stack([d[2], d[1], d[0]]) for d in dmats], axis=1)  # (3, params, n, n): dK, dC, dM
    big = np.max(np.abs(D), axis=(2, 3))
    off = np.max(np.abs(D[:, :, ~inside]), axis=2) if (~inside).any() else np.zeros_like(big)
    coupling = np.flatnonzero(np.any(off > BLOCK_TOL * big, axis=0))
    dense = {int(i): (Y[None] @ D[:, i]) @ X[None] for i in coupling}
    D[:, coupling] = 0.0
    out = []
    for idx, cols in md.groups:
        Yb = Y[cols[:, :, None], idx[:, None, :]]  # (k, 2m, m)
        Xb = X[idx[:, :, None], cols[:, None, :]]  # (k, m, 2m)
        Db = D[:, :, idx[:, :, None], idx[:, None, :]]  # (3, params, k, m, m)
        out.append(Yb[None, None] @ Db @ Xb[None, None])
    return out, dense


def run_frame(system, o, freq: np.ndarray):
    """What an FRF derivative of run ``o`` needs at ``freq`` [Hz]: (modal solution, excitation row f,
    channel rows R, each channel's derivative order, the Laplace variable s [rad/s] at the lines (shifted
    by 1 / tau of the run's exponential window), the pole factors 1 / (s - lam)). Shared by
    :func:`frf_derivative` and :mod:`mew.diagnose.field_linear`."""
    md = _modal(system)
    f = _rows(system, o.exc_angle_deg, o.exc_direction)
    R = np.array([_rows(system, c.angle_deg, c.direction) for c in o.channels])
    order = np.array([_ORDER[c.quantity] for c in o.channels])
    s = 2j * np.pi * np.asarray(freq, dtype=float)
    if o.exp_tau_s:
        s = s + 1.0 / o.exp_tau_s
    return md, f, R, order, s, _pole_factors(md, s)


def frf_derivative(system, o, freq: np.ndarray, blocks: tuple[list, dict]) -> np.ndarray:
    """dH/dx (params, channels, lines) of the run's model FRF (module doc) from the modal-coordinate
    matrices of :func:`modal_blocks`."""
    md, f, R, order, s, P = run_frame(system, o, freq)
    n = md.n
    u = P * (_left_rows(md) @ f)[:, None]  # (2n, lines): Z^-1 f in modal coordinates
    spow = np.stack([np.ones_like(s), s, s * s])  # (3, lines): dK, s dC, s^2 dM
    parts, dense = blocks
    W = np.zeros((parts[0].shape[1], 2 * n, len(s)), dtype=complex)
    for (_idx, cols), Db in zip(md.groups, parts):
        ub = u[cols][None]  # (1, k, 2m, lines)
        W[:, cols] = Db[0] @ ub + (Db[1] @ ub) * spow[1] + (Db[2] @ ub) * spow[2]
    for i, Dd in dense.items():
        W[i] += Dd[0] @ u + (Dd[1] @ u) * spow[1] + (Dd[2] @ u) * spow[2]
    RX = R @ md.V[:n]
    sk = np.stack([s ** k for k in range(3)])[order]  # (channels, lines)
    return -(RX[None] @ (P[None] * W)) * sk[None]


def eigenvalue_derivatives(M: np.ndarray, C: np.ndarray, K: np.ndarray, lam: np.ndarray, V: np.ndarray,
                           modes: np.ndarray, dmats: list) -> np.ndarray | None:
    """d lam_m / dx (params, modes) of the first-order eigenvalues ``lam`` (eigenvectors ``V``) of
    M, C, K at the mode indices ``modes``: d lam_m = -y_m (dK + lam_m dC + lam_m^2 dM) x_m with x_m
    the positions of V's column m and y_m row m of (V^-1)[:, n:] M^-1 (first-order perturbation of a
    simple eigenvalue; the left rows normalise it). None when V is singular."""
    n = M.shape[0]
    try:
        E = np.zeros((2 * n, n))
        E[n:] = np.eye(n)
        Y = np.linalg.solve(V, E)[modes] @ np.linalg.inv(M)  # (modes, n)
    except np.linalg.LinAlgError:
        return None
    X = V[:n, modes]  # (n, modes)
    lm = lam[modes]
    out = np.empty((len(dmats), len(modes)), dtype=complex)
    Xt = X.T
    for i, (dM, dC, dK) in enumerate(dmats):
        # y_m D x_m for every mode: the product Y D by BLAS, then the row-wise dot with x_m (the three-operand
        # einsum looped over every (m, i, j) unoptimised: 2 % of a diagnosis, profiled)
        q = lambda D: np.sum((Y @ D) * Xt, axis=1)  # noqa: E731
        out[i] = -(q(dK) + lm * q(dC) + lm ** 2 * q(dM))
    return out


def profiled_derivative(o, Hm: np.ndarray, m: np.ndarray, dH: np.ndarray, fitted=None, tied=None
                        ) -> np.ndarray | None:
    """d(residual)/dx (k, rows) of FrfObs ``o``'s block of :func:`mew.diagnose.fit.residuals`
    ([Re r, Im r, prior rows], nuisance profiled) for model FRF derivatives ``dH`` (k, channels,
    lines) at the lines ``m``: the variable-projection derivative of Golub & Pereyra (module doc).
    ``fitted``: (profiled residual r, common gain g, prior rows) of the same point as
    :func:`mew.diagnose.fit.residuals` kept them (else the nuisance is solved again); ``tied``: the
    gain tie's prior rows and their derivatives (:func:`_tie_prior`; module doc, "The gain tie"). None
    when the nuisance design is numerically rank-deficient (then finite differences)."""
    out = _projection(o, Hm, m, dH, fitted, tied)
    return None if out is None else out[0]


def _projection(o, Hm: np.ndarray, m: np.ndarray, dH: np.ndarray, fitted=None, tied=None):
    """(d residual (k, rows), d beta (columns, k), (A, its column norms, Q, R of the column-scaled
    augmented design)) of :func:`profiled_derivative`; (d residual, None, None) for a run too small
    to profile; None when rank-deficient."""
    sig = noise_sigma(o)[:, m] * np.sqrt(o.noise.inflation)
    n_ch, L = Hm.shape
    dZ = dH / sig[None]  # (k, ch, L) whitened model derivative
    if not profiles(n_ch, L):
        return -np.concatenate([dZ.real.reshape(len(dH), -1), dZ.imag.reshape(len(dH), -1)], axis=1), None, None
    f = o.freq[m]
    x = _unit(f)
    ng = 2 * (GAIN_DEGREE + 1)
    weights = _prior_weights(n_ch, channel_gain_prior(o))
    q = weights.size
    if fitted is not None:
        r, g, prior_rows = fitted
        if tied is None:
            a = prior_rows[ng: ng + n_ch] / weights[ng:]
        else:  # prior rows W (x_2 - mu): the gains x_2 = mu + W^-1 rows
            x2 = tied[1] + sla.solve_triangular(tied[0], prior_rows, lower=False)
            a = x2[ng: ng + n_ch]
    else:
        sol = _solve(o, Hm, m)
        if sol is None:
            return None
        _d, r, beta, _w, _rank, prior_rows = sol
        g = sum((beta[2 * j] + 1j * beta[2 * j + 1]) * x ** j for j in range(GAIN_DEGREE + 1))
        a = beta[ng: ng + n_ch]
    # the thin QR of the column-scaled augmented design [A; W E] / dn in factored form (per channel,
    # then stacked: mew.diagnose.nuisance.StackedQR; the same projections as the dense QR)
    F = StackedQR(o, f, Hm, sig, np.diag(weights) if tied is None else tied[0])
    Rq, dn = F.R, F.dn
    rd = np.abs(np.diag(Rq))
    if not np.all(rd > np.finfo(float).eps * F.rows * 1e3 * max(rd.max(), 1e-300)):
        return None
    k = len(dH)
    # db - dA beta: data rows -(1 + g + a_c) dZ; prior rows 0, or, tied, W dmu - dW (x_2 - mu)
    v = -(1.0 + g[None, None, :] + a[None, :, None]) * dZ
    vp = np.zeros((k, q))
    if tied is not None:
        W, mu, dmu, dW = tied
        vp = (W @ dmu).T
        if dW is not None:
            vp -= np.einsum("kij,j->ki", dW, sla.solve_triangular(W, prior_rows, lower=False))
    V = np.concatenate([v.real.reshape(k, -1), v.imag.reshape(k, -1), vp], axis=1).T
    # dA^T rho: the gain columns' inner products of dZ with the profiled residual r (data rows), and,
    # tied, dW^T of the prior rows of rho (= -prior rows: the vector carries +W (x_2 - mu))
    w = np.zeros((Rq.shape[1], k))
    for j in range(GAIN_DEGREE + 1):
        ip = np.einsum("kcl,cl->k", np.conj(dZ * (x ** j)[None, None, :]), r)
        w[2 * j], w[2 * j + 1] = ip.real, ip.imag
    w[ng: ng + n_ch] = np.einsum("kcl,cl->ck", np.conj(dZ), r).real
    if tied is not None and tied[3] is not None:
        w[:q] -= np.einsum("kji,j->ik", tied[3], prior_rows)
    # rho = [b - A beta; prior rows of rho]: d rho = V - Q y, d beta = D^-1 R^-1 y with
    # y = Q^T V + R^-T D^-1 w (Golub-Pereyra; Kaufman: w dropped)
    # evaluated in the order of the untied derivative before the tie (first V - Q Q^T V, then the second
    # term): the same numbers to the last bit on untied runs (the located signatures of
    # tests/test_diagnose_engine.py::test_discrete_hinges_found_via_split_peak flip on round-off of the fit path)
    y = F.qt(V)
    drho = V - F.qm(y)
    if GOLUB_PEREYRA:
        y2 = sla.solve_triangular(Rq, w / dn[:, None], trans="T")
        drho = drho - F.qm(y2)
        y = y + y2
    drho[-q:] *= -1.0  # the residual vector carries -(prior rows of rho) (fit.residuals)
    dbeta = sla.solve_triangular(Rq, y) / dn[:, None]
    return drho.T, dbeta, (F.blocks, dn, Rq)


def _reference_derivative(o, Hm: np.ndarray, m: np.ndarray, dH: np.ndarray, dbeta: np.ndarray, design
                          ) -> tuple[np.ndarray, np.ndarray | None]:
    """What a tied run needs of its reference's derivative: (dx_1 (q, k), dSigma_1 (k, q, q) or None
    without ``TIE_COVARIANCE``). Sigma_1 = [(A^T A)^-1]_qq of the reference's augmented design (prior
    rows constant), so dSigma_1 = -(X + X^T), X = S_qq G S_:q, G = dA_q^T A, S = (A^T A)^-1 = D^-1 R^-1
    R^-T D^-1 from the QR the projection already made; dA_q: the gain columns with dH for H, G formed
    from the designs' complex blocks (mew.diagnose.nuisance._gram) instead of the dense columns."""
    q = _prior_weights(Hm.shape[0]).size
    dx = dbeta[:q]
    if not TIE_COVARIANCE:
        return dx, None
    X, dn, Rq = design
    sig = noise_sigma(o)[:, m] * np.sqrt(o.noise.inflation)
    f = o.freq[m]
    Ri = sla.solve_triangular(Rq, np.eye(Rq.shape[0])) / dn[:, None]
    S = Ri @ Ri.T
    dZ = dH / sig[None]  # the gain columns with dH for H: (d(Z x^j), dZ, no upper residual) per parameter
    dZx = dZ[..., None] * (_unit(f)[:, None] ** np.arange(GAIN_DEGREE + 1)[None, :])[None, None]
    G = _gram((dZx, dZ, None), X)[:, :q, :]  # (k, q, p): dA_q^T A, from the complex blocks
    X = S[:q, :q][None] @ (G @ S[:, :q][None])
    return dx, -(X + np.transpose(X, (0, 2, 1)))


def _tie_prior(tie, o, f: np.ndarray, ref_derivative) -> tuple:
    """(W, mu, dmu (q, k), dW (k, q, q) or None) of tied run ``o`` on its lines ``f``: W and mu exactly
    as :func:`mew.diagnose.nuisance._solve` forms them (W = chol((M Sigma_1 M^T + s^2 I)^-1)^T, mu = M x_1),
    their derivatives from the reference's (dx_1, dSigma_1): dmu = M dx_1; with C the prior covariance,
    d(C^-1) = -C^-1 M dSigma_1 M^T C^-1 and, C^-1 = L L^T, dL = L Phi(L^-1 d(C^-1) L^-T) (Phi: the lower
    triangle, diagonal halved), dW = dL^T."""
    _rid, M, _x, _cov = tie.carried(o, f)
    mu, cov = tie.prior(o, f)
    Ci = np.linalg.inv(cov)
    W = np.linalg.cholesky(Ci).T
    dx, dS = ref_derivative
    dmu = M @ dx
    if dS is None:
        return W, mu, dmu, None
    Lw = W.T
    dCi = -Ci[None] @ (M[None] @ dS @ M.T[None]) @ Ci[None]
    Li = sla.solve_triangular(Lw, np.eye(Lw.shape[0]), lower=True)
    Phi = Li[None] @ dCi @ Li.T[None]
    Phi = np.tril(Phi)
    idx = np.arange(Phi.shape[1])
    Phi[:, idx, idx] *= 0.5
    return W, mu, dmu, np.transpose(Lw[None] @ Phi, (0, 2, 1))


def tie_reference(o, kept) -> str | None:
    """The run id whose gain posterior ties run ``o``'s prior at this point (``kept``: its entry of
    :func:`mew.diagnose.fit.residuals`' ``keep``), or None: what a finite-difference column of a tied
    run must re-solve with it (alone, the run would be solved untied)."""
    if kept is None or len(kept) < 6 or kept[4] is None:
        return None
    c = kept[4].carried(o, kept[5])
    return None if c is None else c[0]


def frf_block_jacobian(spec, o, m: np.ndarray, blocks: list, kept=None, ties: dict | None = None
                       ) -> np.ndarray | None:
    """The analytic Jacobian block (rows, params) of one FRF run from its system's
    :func:`modal_blocks`; ``kept``: (model FRF, profiled residual, common gain, prior rows, the pass's
    GainTie, lines [Hz]) of this point from :func:`mew.diagnose.fit.residuals` (else recomputed, untied).
    ``ties``: one dict per Jacobian, in which a tie's reference leaves its gains' derivative for the
    runs tied to it (the reference comes first in the pass). None: take finite differences."""
    frame = o.channels[0].frame if o.channels else "ring"
    system = run_system(spec, o.condition, sensor_frame=frame)
    Hm = kept[0] if kept is not None else predict_frf(spec, o, o.freq[m])
    return derivative_block(o, m, Hm, frf_derivative(system, o, o.freq[m], blocks), kept, ties)


def derivative_block(o, m: np.ndarray, Hm: np.ndarray, dH: np.ndarray, kept=None, ties: dict | None = None
                     ) -> np.ndarray | None:
    """The Jacobian block (rows, params) of FrfObs ``o``'s profiled residual from its model FRF ``Hm``
    and model FRF derivatives ``dH`` (params, channels, lines) at the lines ``m`` (``kept``, ``ties``:
    as :func:`frf_block_jacobian`, which takes dH from the modal blocks; the slack run's Jacobian,
    mew.diagnose.slack_jacobian, from its frozen-set marching). None: take finite differences."""
    if not np.all(np.isfinite(dH)):
        return None
    fitted = None if kept is None or not profiles(*Hm.shape) else kept[1:4]
    tie = kept[4] if fitted is not None and len(kept) > 4 else None
    tied = None
    if tie is not None and tie.carried(o, o.freq[m]) is not None:
        ref = (ties or {}).get(tie.carried(o, o.freq[m])[0])
        if ref is None:  # the reference's derivative is not known (it took differences)
            return None
        tied = _tie_prior(tie, o, o.freq[m], ref)
    out = _projection(o, Hm, m, dH, fitted, tied)
    if out is None:
        return None
    J, dbeta, design = out
    if ties is not None and tie is not None and dbeta is not None and tie.is_reference(o):
        ties[o.run_id] = _reference_derivative(o, Hm, m, dH, dbeta, design)
    return J.T


__all__ = ["ASSEMBLY_STEP", "analytic_run", "derivative_block", "eigenvalue_derivatives", "frf_block_jacobian", "frf_derivative",
           "matrix_derivatives", "modal_blocks", "profiled_derivative", "tie_reference"]
