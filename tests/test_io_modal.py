"""Modal extraction on FRFs synthesised from known poles: 6 modes (one pair 2 % apart, like a split
n = 5 peak), 8 sensors round the ring, 1 % complex Gaussian noise relative to each FRF's RMS."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from mew.errors import MewInputError  # noqa: E402
from mew.io.modal import (  # noqa: E402
    extract_modes,
    plot_stabilisation,
    select_stable_poles,
    stabilisation_diagram,
)
from mew.io.types import FrfData  # noqa: E402

F_HZ = np.array([48.3, 101.3, 122.2, 148.9, 187.7, 191.6])
ZETA = np.array([0.02, 0.015, 0.012, 0.01, 0.008, 0.008])


def _system():
    ang = np.deg2rad(45.0 * np.arange(8))
    n = [1, 2, 3, 4, 5]
    phi = np.array([np.cos(k * ang + 0.3 * i) for i, k in enumerate(n)] + [np.sin(5 * ang)]).T  # (8, 6)
    w = 2 * np.pi * F_HZ
    wd = w * np.sqrt(1 - ZETA ** 2)
    s = -ZETA * w + 1j * wd
    A = phi * phi[1][None, :] / (2j * wd)[None, :]  # hit at 45 deg, where every mode is excited
    return s, A


def _frf(noise_rel: float, seed: int = 3, quantity: str = "displacement") -> tuple[FrfData, np.ndarray]:
    s, A = _system()
    freq = np.arange(1, 1025) * 0.25
    iw = 2j * np.pi * freq[None, :, None]
    H = np.sum(A[:, None, :] / (iw - s) + np.conj(A)[:, None, :] / (iw - np.conj(s)), axis=2)
    k = {"displacement": 0, "velocity": 1, "acceleration": 2}[quantity]
    H = H * (2j * np.pi * freq) ** k
    rng = np.random.default_rng(seed)
    rms = np.sqrt(np.mean(np.abs(H) ** 2, axis=1, keepdims=True))
    H = H + noise_rel * rms * (rng.normal(size=H.shape) + 1j * rng.normal(size=H.shape)) / np.sqrt(2)
    return FrfData(freq=freq, H=H, sensors=tuple(f"s{i}" for i in range(8)), quantities=(quantity,) * 8), A


def _mac(a, b):
    return abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real)


@pytest.mark.parametrize("quantity, seed", [("displacement", 3), ("acceleration", 4)])
def test_modes_from_noisy_frfs(quantity, seed):
    frf, A = _frf(0.01, seed=seed, quantity=quantity)
    modes, diag = extract_modes(frf, 30.0, 230.0, max_order=25, return_diagram=True)
    assert len(modes) == 6
    f = np.array([m.f_hz for m in modes])
    z = np.array([m.zeta for m in modes])
    # measured: frequencies within 0.002 %, damping within 0.1 % (LSCF alone: 12 % on the close pair)
    np.testing.assert_allclose(f, F_HZ, rtol=1e-3)
    np.testing.assert_allclose(z, ZETA, rtol=0.05)
    for k, m in enumerate(modes):
        assert _mac(m.shape, A[:, k]) > 0.999  # shapes are the receptance residues
        assert np.vdot(A[:, k], m.shape) / np.vdot(A[:, k], A[:, k]) == pytest.approx(1.0, abs=0.02)
    assert len(diag.orders) == 25 and all(len(p) == len(fz) for p, fz in zip(diag.poles, diag.f_hz))


def test_lscf_alone_is_exact_without_noise():
    frf, _ = _frf(0.0)
    modes = extract_modes(frf, 30.0, 230.0, max_order=25, refine=False)
    np.testing.assert_allclose([m.f_hz for m in modes], F_HZ, rtol=1e-6)
    np.testing.assert_allclose([m.zeta for m in modes], ZETA, rtol=1e-4)


def test_cluster_width_decides_whether_the_close_pair_is_resolved():
    frf, _ = _frf(0.01)
    diag = stabilisation_diagram(frf, 30.0, 230.0, max_order=25)
    fine = select_stable_poles(diag)  # default 0.3 %: the 2 % pair stays two modes
    assert [round(f, 0) for f, _, _ in fine] == [48, 101, 122, 149, 188, 192]
    coarse = select_stable_poles(diag, cluster_rel=0.05)  # 5 %: the pair is one cluster
    assert len(coarse) == 5 and all(n >= 5 for _, _, n in coarse)


def test_stabilisation_plot():
    frf, _ = _frf(0.01)
    modes, diag = extract_modes(frf, 30.0, 230.0, max_order=12, return_diagram=True)
    ax = plot_stabilisation(diag, frf, modes)
    assert ax.get_xlabel() == "frequency [Hz]" and len(ax.lines) >= 2 * len(diag.orders)


def test_bad_band_is_refused():
    frf, _ = _frf(0.0)
    with pytest.raises(MewInputError, match="band"):
        extract_modes(frf, 30.0, 900.0)


@pytest.mark.parametrize("quantity", ["displacement", "acceleration"])
def test_refinement_jacobian_is_the_variable_projection_derivative(quantity):
    """The refinement's analytic Jacobian (residues and residual terms projected out, the full Golub-
    Pereyra derivative) against central differences of its own residual, away from the optimum (where
    Kaufman's approximation, which drops a term growing with the residual, would be off): 1e-6 per
    column; the differences' own truncation (steps 2e-6 and 1e-6) is ~1e-9 relative here."""
    from mew.io.modal import _fit_residues, _poles, _VarPro

    frf, _ = _frf(0.01, seed=5, quantity=quantity)
    m = (frf.freq >= 30.0) & (frf.freq <= 230.0)
    freq, H = frf.freq[m], frf.H[:, m]
    W = np.ones(H.shape) / np.sqrt(np.mean(np.abs(H) ** 2))
    k = {"displacement": 0, "acceleration": 2}[quantity]
    f0 = F_HZ * (1 + 0.004 * np.array([1, -1, 1, -1, 1, -1]))
    vp = _VarPro(freq, H, W, k, f0)
    n = len(f0)
    x = np.concatenate([np.full(n, 1e-3), np.log(ZETA * 1.3)])
    # the same residual vector as the residue fit it replaces (lstsq per row)
    ref_r = _fit_residues(freq, H, W, _poles(f0 * (1 + x[:n]), np.exp(x[n:])), k)[1]
    np.testing.assert_allclose(vp.residual(x.copy()), ref_r, atol=1e-9 * np.max(np.abs(ref_r)))
    J = vp.jacobian(x.copy())
    for j in range(2 * n):
        e = np.zeros(2 * n)
        e[j] = 1e-6
        col = (vp.residual(x + e) - vp.residual(x - e)) / 2e-6
        assert np.linalg.norm(J[:, j] - col) <= 1e-6 * np.linalg.norm(col), j


def test_refinement_same_modes_either_jacobian():
    """The analytic Jacobian changes the solver's path, not its optimum: the modes of the 2-point rule
    (the former one) within 1e-6 relative in frequency and 1e-4 in damping, shapes MAC > 0.99999."""
    frf, _ = _frf(0.01, seed=3)
    new = extract_modes(frf, 30.0, 230.0, max_order=25)
    old = extract_modes(frf, 30.0, 230.0, max_order=25, jacobian="2-point")
    assert len(new) == len(old) == 6
    for a, b in zip(new, old):
        assert a.f_hz == pytest.approx(b.f_hz, rel=1e-6)
        assert a.zeta == pytest.approx(b.zeta, rel=1e-4)
        assert _mac(a.shape, b.shape) > 0.99999
    with pytest.raises(MewInputError, match="jacobian"):
        extract_modes(frf, 30.0, 230.0, max_order=25, jacobian="3-point")


def _weighted_cost(frf, f_hz, zeta):
    """The refinement's objective (its residual norm squared, unit-RMS weights as in refine_modes)."""
    from mew.io.modal import _fit_residues, _poles

    m = (frf.freq >= 30.0) & (frf.freq <= 230.0)
    H = frf.H[:, m]
    W = np.ones(H.shape) / np.sqrt(np.mean(np.abs(H) ** 2))
    return float(np.sum(_fit_residues(frf.freq[m], H, W, _poles(np.asarray(f_hz), np.asarray(zeta)), 0)[1] ** 2))


def test_refinement_limit_stops_only_what_does_not_converge():
    """DECISIONS 97. A converging polish is bit-for-bit the unlimited one (the limit is never reached);
    one started with 7 poles where no mode is (as the selection returns on a run that is not a linear
    modal model) and given 20 evaluations stops at exactly 20, says so, and still fits better than its
    start (trust-region steps only lower the cost)."""
    from mew.io.modal import REFINE_MAX_NFEV, refine_modes

    frf, _ = _frf(0.01, seed=3)
    info: dict = {}
    lim = refine_modes(frf, 30.0, 230.0, F_HZ * 1.01, ZETA, info=info)
    free = refine_modes(frf, 30.0, 230.0, F_HZ * 1.01, ZETA, max_nfev=None)
    assert info["converged"] and info["nfev"] < REFINE_MAX_NFEV
    for a, b in zip(lim, free):
        np.testing.assert_array_equal(a, b)
    f0 = np.concatenate([F_HZ * 1.01, [60.0, 75.0, 90.0, 135.0, 165.0, 210.0, 220.0]])
    z0 = np.concatenate([ZETA, np.full(7, 0.02)])
    info = {}
    f, z, _ = refine_modes(frf, 30.0, 230.0, f0, z0, max_nfev=20, info=info)
    assert info == {"nfev": 20, "converged": False}
    assert _weighted_cost(frf, f, z) < _weighted_cost(frf, f0, z0)
    modes = extract_modes(frf, 30.0, 230.0, max_order=25)
    assert all(m.extra["refine_converged"] for m in modes)
    with pytest.raises(MewInputError, match="max_nfev"):
        refine_modes(frf, 30.0, 230.0, F_HZ, ZETA, max_nfev=0)
