"""The tied run's structured nuisance solve (mew.diagnose.nuisance._solve_stacked: per-channel
triangular factors stacked with the tie's dense prior rows) and the structured gain covariance
(_gain_covariance_blocks) equal their dense references (_solve_dense, _gain_covariance) to round-off."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mew.diagnose import nuisance as N
from mew.diagnose.data import Channel
from mew.diagnose.noise import NoiseModel

F_HZ = np.array([40.0, 95.0, 160.0, 210.0])


def _case(rng, n_ch: int, quantities, tau):
    freq = np.sort(rng.uniform(5.0, 230.0, 150))
    s = 2j * np.pi * freq + (1.0 / tau if tau else 0.0)
    phi = rng.normal(size=(n_ch, len(F_HZ)))
    Hm = np.zeros((n_ch, len(freq)), dtype=complex)
    for k, fm in enumerate(F_HZ):
        w = 2 * np.pi * fm
        Hm += phi[:, k:k + 1] * (s ** 2 / (w ** 2 + 0.04 * w * s + s ** 2))[None, :]
    sigma = 0.01 * np.sqrt(np.mean(np.abs(Hm) ** 2, axis=1, keepdims=True)) * np.ones_like(freq)[None, :]
    H = (1.01 + 0.004j) * Hm * (1 + 0.01 * rng.normal(size=(n_ch, 1))) + sigma * (
        rng.normal(size=Hm.shape) + 1j * rng.normal(size=Hm.shape))
    ch = [Channel(f"a{i}", 30.0 * i, "radial", q, "ring") for i, q in enumerate(quantities)]
    o = SimpleNamespace(freq=freq, H=H, sigma=sigma, sigma_channel=None, channels=ch, exp_tau_s=tau, hits=3,
                        noise=NoiseModel(sigma, np.inf, "known"))
    return o, freq, Hm, sigma, (H - Hm) / sigma


@pytest.mark.parametrize("n_ch, quantities, tau", [(10, ["acceleration"] * 10, None),
                                                   (6, ["displacement", "velocity", "acceleration"] * 2, 0.4)])
def test_stacked_tied_solve_equals_the_dense_one(n_ch, quantities, tau):
    """A random tied problem: the prior rows W (x - mu) with W the upper Cholesky factor of a random
    SPD precision (couples every gain with every other, as the tie's does) of the size of the tie's
    (cov ~ (0.3-1 %)^2). Residual to 1e-10 relative, coefficients to 1e-9 of the largest, same rank:
    both are column-scaled QR least squares of a cond ~1e1-1e3 problem (round-off ~1e-14..1e-12), a
    misplaced column, a wrong scaling or a dropped prior row is wrong at 1e-4..1 (it was, while written:
    the Im columns scaled by the Re columns' norms gave 5e-4). The tie must matter (the untied solution
    differs by far more than the tolerance), else the test could not see a dropped prior."""
    rng = np.random.default_rng(11)
    o, freq, Hm, sigma, d = _case(rng, n_ch, quantities, tau)
    prior = N._prior_weights(n_ch, N.channel_gain_prior(o))
    q = prior.size
    A = rng.normal(size=(q, q))
    cov = 2e-5 * (A @ A.T) / q + 1e-5 * np.eye(q)
    W = np.linalg.cholesky(np.linalg.inv(cov)).T
    mu = 0.01 * rng.normal(size=q)
    r1, b1, k1 = N._solve_dense(o, freq, Hm, sigma, d, prior, W, W @ mu)
    r2, b2, k2 = N._solve_stacked(o, freq, Hm, sigma, d, prior, W, W @ mu)
    assert k1 == k2 == 2 * (N.GAIN_DEGREE + 1) + 2 * n_ch
    assert np.linalg.norm(r2 - r1) < 1e-10 * np.linalg.norm(r1)
    assert np.max(np.abs(b2 - b1)) < 1e-9 * np.max(np.abs(b1))
    r0, b0, _ = N._solve_dense(o, freq, Hm, sigma, d, prior)
    assert np.max(np.abs(b0 - b1)) > 1e-4 * np.max(np.abs(b1))
    # untied (diagonal prior rows) the stacked route is the dense one too
    r3, b3, _ = N._solve_stacked(o, freq, Hm, sigma, d, prior)
    assert np.linalg.norm(r3 - r0) < 1e-10 * np.linalg.norm(r0)
    assert np.max(np.abs(b3 - b0)) < 1e-9 * np.max(np.abs(b0))


def test_structured_gain_covariance_equals_the_dense_one():
    """The reference run's gain covariance from the per-channel complex inner products equals the
    dense normal-equation route to 1e-10 of its largest entry (both pinv of the same scaled matrix of
    cond ~1e2-1e6; round-off ~1e-13); diagonal entries positive (a covariance)."""
    rng = np.random.default_rng(12)
    for n_ch, quantities, tau in ((10, ["acceleration"] * 10, None), (6, ["velocity", "displacement"] * 3, 0.4)):
        o, freq, Hm, sigma, _d = _case(rng, n_ch, quantities, tau)
        prior = N._prior_weights(n_ch, N.channel_gain_prior(o))
        c1 = N._gain_covariance(o, freq, Hm, sigma, prior)
        c2 = N._gain_covariance_blocks(o, freq, Hm, sigma, prior)
        assert c2.shape == c1.shape == (prior.size, prior.size)
        assert np.max(np.abs(c2 - c1)) < 1e-10 * np.max(np.abs(c1))
        assert np.all(np.diag(c2) > 0)


def test_factored_qr_projects_as_the_dense_qr():
    """StackedQR (the analytic Jacobian's factored thin QR of the column-scaled augmented design) gives
    the dense QR's projection Q Q^T V, its R^-1 Q^T V and R^T R to 1e-10 relative (round-off of two
    orthogonal factorisations of a cond ~1e1-1e3 matrix; a row-order or transposition error is O(1)),
    with the tie's dense prior rows."""
    rng = np.random.default_rng(13)
    o, freq, Hm, sigma, _d = _case(rng, 6, ["acceleration", "velocity"] * 3, 0.4)
    prior = N._prior_weights(6, N.channel_gain_prior(o))
    q = prior.size
    A = rng.normal(size=(q, q))
    W = np.linalg.cholesky(np.linalg.inv(2e-5 * (A @ A.T) / q + 1e-5 * np.eye(q))).T
    F = N.StackedQR(o, freq, Hm, sigma, W)
    Ad = N._columns(o, freq, Hm, sigma)
    P = np.zeros((q, Ad.shape[1]))
    P[:, :q] = W
    Aa = np.vstack([Ad, P])
    dn = np.linalg.norm(Aa, axis=0)
    assert np.allclose(F.dn, dn, rtol=1e-13, atol=0)
    Q, R = np.linalg.qr(Aa / dn)
    V = rng.normal(size=(Aa.shape[0], 4))
    proj, proj_f = Q @ (Q.T @ V), F.qm(F.qt(V))
    assert np.linalg.norm(proj_f - proj) < 1e-10 * np.linalg.norm(proj)
    sol, sol_f = np.linalg.solve(R, Q.T @ V), np.linalg.solve(F.R, F.qt(V))
    assert np.linalg.norm(sol_f - sol) < 1e-10 * np.linalg.norm(sol)
    assert np.linalg.norm(F.R.T @ F.R - R.T @ R) < 1e-10 * np.linalg.norm(R.T @ R)


@pytest.mark.parametrize("n_ch, quantities, tau", [(10, ["acceleration"] * 10, None),
                                                   (6, ["displacement", "velocity", "acceleration"] * 2, 0.4)])
def test_gram_route_equals_the_dense_solve(n_ch, quantities, tau):
    """The normal-equation route (_solve_gram, what the diagnosis takes) against the dense column-scaled
    QR least squares, tied (dense prior rows) and untied, and its covariance against the dense pinv:
    residual 1e-10 relative, coefficients 1e-9 of the largest, covariance 1e-9 of its largest entry,
    the same rank. Measured 1e-15..1e-14 (residual, coefficients) and ~4e-13 (covariance: an inverse of
    a cond ~1e6 matrix). Checked while written that it fails (3 of the file's tests each) with a wrong
    sign in the right-hand side's Im pattern, a dropped prior term in the refinement's gradient, or a
    wrong sign in the common/channel coupling of the normal matrix. Not seen by it: the refinement step
    itself (on this cond ~1e2-1e3 problem the first solve is already within 1e-14)."""
    rng = np.random.default_rng(13)
    o, freq, Hm, sigma, d = _case(rng, n_ch, quantities, tau)
    prior = N._prior_weights(n_ch, N.channel_gain_prior(o))
    q = prior.size
    A = rng.normal(size=(q, q))
    cov = 2e-5 * (A @ A.T) / q + 1e-5 * np.eye(q)
    W = np.linalg.cholesky(np.linalg.inv(cov)).T
    mu = 0.01 * rng.normal(size=q)
    for args in ((W, W @ mu), ()):
        r1, b1, k1 = N._solve_dense(o, freq, Hm, sigma, d, prior, *args)
        r2, b2, k2, c2 = N._solve_gram(o, freq, Hm, sigma, d, prior, *args, covariance=not args)
        assert k1 == k2 == 2 * (N.GAIN_DEGREE + 1) + 2 * n_ch
        assert np.linalg.norm(r2 - r1) < 1e-10 * np.linalg.norm(r1)
        assert np.max(np.abs(b2 - b1)) < 1e-9 * np.max(np.abs(b1))
    c1 = N._gain_covariance(o, freq, Hm, sigma, prior)
    assert np.max(np.abs(c2 - c1)) < 1e-9 * np.max(np.abs(c1))


def test_gram_route_refuses_an_ill_conditioned_design_and_the_qr_route_decides():
    """A displacement channel (upper residual s^0 / sigma: flat) whose model FRF is a large real
    constant makes its gain column Z_c and its upper residual column collinear on the data rows; only the
    gain's prior row (1 / 2 %) tells them apart, at 1 - rho ~ (50 / |Z_c|)^2 ~ 1e-13. The normal
    equations would square that (cond(A)^2 ~ 1e13 > 1 / GRAM_COND): the Gram route must refuse (None) and
    _solve must return the QR route's solution; with a moderate constant (1 - rho ~ 1e-5) it is taken."""
    rng = np.random.default_rng(14)
    o, freq, Hm, sigma, d = _case(rng, 4, ["acceleration"] * 4, None)
    o.channels[1] = Channel("d1", 30.0, "radial", "displacement", "ring")
    prior = N._prior_weights(4, N.channel_gain_prior(o))
    m = np.ones(freq.size, dtype=bool)
    for scale, taken in ((1e7, False), (1e3, True)):
        Hm = Hm.copy()
        Hm[1] = scale * sigma[1]
        dd = (o.H - Hm) / sigma
        gram = N._solve_gram(o, freq, Hm, sigma, dd, prior)
        assert (gram is not None) == taken
        sol = N._solve(o, Hm, m)
        r_qr, b_qr, k_qr = N._solve_blocks(o, freq, Hm, sigma, dd, prior) or N._solve_dense(o, freq, Hm, sigma, dd, prior)
        assert sol[4] == k_qr
        assert np.linalg.norm(sol[1] - r_qr) < 1e-8 * np.linalg.norm(r_qr)
        if not taken:
            assert np.array_equal(sol[1], r_qr)  # the QR route itself, not an approximation of it
