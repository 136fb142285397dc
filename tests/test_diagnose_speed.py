"""The diagnosis's fast paths give the results of the plain computations they replace.

* the block-by-block eigen-solution (:func:`mew.diagnose.evaluate.block_eig`) has the eigenvalues of
  one dense eig of the first-order matrix, to 1e-10 relative (roundoff of a 2n = 80 eigenproblem is
  ~1e-13; a coupling dropped wrongly would move a split pair by 1e-3 or more);
* the cached modal-superposition FRF (:func:`mew.diagnose.evaluate.system_frf`) equals the
  independent state-space route of :func:`mew.frf.frf` (mew/linear.py: its own A, B, C, D and its
  own eigen-solution) to 1e-8 of the FRF's peak, for every excitation point of a roving hammer
  served from one cached solution (1e-8: both routes are at ~1e-12; a wrong cached solution, e.g. a
  stale one of another excitation point or condition, is wrong at order 1);
* a loaded run's static contact is reused across steps that leave the stiffness as it was;
* the cache keys hold everything a system depends on: a changed parameter, hinge count, speed,
  load or sensor frame gives a new system; an unrelated condition field (the excitation level) does not;
* the nuisance least squares (:func:`mew.diagnose.nuisance._lstsq`) equals numpy's lstsq: residual
  to 1e-9 relative and the same numerical rank, also on a rank-deficient matrix, and (its columns
  scaled by their norms) does not depend on the columns' units;
* the one-call harmonic diagonal of :func:`mew.terms.base.harmonic_diag` is bitwise the per-n one,
  and falls back to per n for a function that branches on n;
* the mode list of a run without contact (:func:`mew.diagnose.fit._dense_eigen`) is bitwise the
  constrained route's and shares the modal prefit Jacobian's eigen-solution (solved once).

The end-to-end check (verdicts and final parameters of 10 recordings identical to the code before the
speed work, to 1e-6) is ``benchmarks/diagnose_speed.py --equality --check`` (minutes, not a test).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mew.diagnose import evaluate as E
from mew.diagnose import modal_cache as MC
from mew.diagnose.channels import Channel
from mew.diagnose.engine import _spec_from
from mew.diagnose.nuisance import _lstsq
from mew.frf import frf as reference_frf
from mew.linear import PointForce, PointResponse, first_order_matrix
from mew.terms.base import harmonic_diag

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")

FREE = {"hinges": 12, "support": "free", "load_n": 0.0, "speed_kmh": 0.0}


def _specs():
    s0 = _spec_from(None)
    hinges = replace(s0.with_physics(add=("discrete_hinges",), remove=("smeared_foundation",)),
                     params=replace(s0.params, hinge_width_deg=4.0, hinge_offset_deg=7.0))
    hyst = replace(s0.with_physics(add=("hysteretic_damping",)), params=replace(s0.params, eta=0.03))
    spin = s0.with_physics(add=("rotation",))
    loaded = s0.with_physics(add=("ground_contact",))
    return [(s0, FREE), (hinges, FREE), (hyst, dict(FREE, hinges=9)), (spin, dict(FREE, speed_kmh=40.0)),
            (loaded, dict(FREE, support="ground", load_n=3000.0))]


def _dense_eigenvalues(M, C, K):
    """One dense eig of the whole first-order matrix (the route block_eig must reproduce)."""
    return np.linalg.eigvals(first_order_matrix(M, C, K))


def _sorted(lam):
    return lam[np.lexsort((np.round(lam.real, 6), np.round(lam.imag, 6)))]


@pytest.mark.parametrize("case", range(4))
def test_block_eig_equals_dense_eig(case):
    spec, cond = _specs()[case]
    sy = E.run_system(spec, cond)
    lam, V = E.block_eig(sy.M, sy.C, sy.K)
    ref = _dense_eigenvalues(sy.M, sy.C, sy.K)
    a, b = _sorted(lam), _sorted(ref)
    assert np.max(np.abs(a - b)) < 1e-10 * np.max(np.abs(b))
    # and they are eigenpairs of A (residual of A V = V diag(lam), relative)
    n = sy.size
    A = np.zeros((2 * n, 2 * n), dtype=complex)
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -np.linalg.solve(sy.M, sy.K)
    A[n:, n:] = -np.linalg.solve(sy.M, sy.C)
    res = np.linalg.norm(A @ V - V * lam[None, :], axis=0) / (np.abs(lam) * np.linalg.norm(V, axis=0) + 1e-300)
    assert np.max(res) < 1e-9


@pytest.mark.parametrize("case", range(5))
def test_cached_frf_equals_state_space_route_at_every_roving_point(case):
    spec, cond = _specs()[case]
    f = np.linspace(5.0, 240.0, 400)
    sensors = [(3.0, "acceleration"), (118.0, "velocity"), (231.0, "displacement")]
    ch = [Channel(f"a{i}", a, "radial", q, "ring") for i, (a, q) in enumerate(sensors)]
    outs = [PointResponse(a, "radial", q) for a, q in sensors]
    sy = E.run_system(spec, cond)
    for exc in (0.0, 47.0, 101.0, 166.0, 222.0, 291.0):  # one modal solution serves every point
        assert E.run_system(spec, cond) is sy
        H = E.system_frf(sy, f, exc, "radial", ch)
        ref = reference_frf(sy, f, [PointForce(exc, "radial")], outs)[:, 0, :]
        # loaded: the reference keeps the contact constraints in its state space (~3e-9 apart)
        tol = 1e-7 if sy.contact is not None else 1e-8
        assert np.max(np.abs(H - ref)) < tol * np.max(np.abs(ref)), exc


def test_static_contact_reused_only_for_the_same_stiffness():
    """A damping step leaves the static contact as it was (reused); a stiffness step solves anew."""
    s0 = _spec_from(None).with_physics(add=("ground_contact",))
    cond = dict(FREE, support="ground", load_n=3000.0)
    a = E.run_system(s0, cond).contact
    b = E.run_system(replace(s0, params=replace(s0.params, c_r=s0.params.c_r * 1.01)), cond).contact
    c = E.run_system(replace(s0, params=replace(s0.params, k_r=s0.params.k_r * 1.01)), cond).contact
    assert a is not b and a.force is b.force  # a fresh Contact sharing the solved arrays
    assert c.force is not a.force and abs(c.depth - a.depth) > 1e-9 * abs(a.depth)


def test_cache_keys_hold_everything_a_system_depends_on():
    s0 = _spec_from(None)
    a = E.run_system(s0, FREE)
    assert E.run_system(s0, dict(FREE, excitation_level=1500.0)) is a  # not read by the assembly
    others = [E.run_system(replace(s0, params=replace(s0.params, k_r=s0.params.k_r * (1 + 1e-12))), FREE),
              E.run_system(s0, dict(FREE, hinges=9)),
              E.run_system(s0.with_physics(add=("rotation",)), dict(FREE, speed_kmh=20.0)),
              E.run_system(s0.with_physics(add=("ground_contact",)), dict(FREE, support="ground", load_n=3000.0)),
              E.run_system(s0.with_physics(add=("rotation",)), dict(FREE, speed_kmh=20.0), sensor_frame="ground")]
    assert all(o is not a for o in others)
    assert len({id(o) for o in others}) == len(others)
    assert others[0].params.k_r != a.params.k_r and others[1].params.hinges == 9
    # off, every call assembles afresh and gives the same matrices
    MC.CACHE = False
    try:
        b = E.run_system(s0, FREE)
        assert b is not a and np.array_equal(b.K, a.K) and np.array_equal(b.M, a.M)
    finally:
        MC.CACHE = True


def test_nuisance_lstsq_equals_numpy_also_rank_deficient():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(2000, 12)) * np.logspace(0, 5, 12)
    b = rng.normal(size=2000)
    for M in (A, np.column_stack([A, A[:, 3] * 2.0])):  # full rank, then one column repeated
        x, rank = _lstsq(M, b)
        xr, _res, rr, _sv = np.linalg.lstsq(M, b, rcond=None)
        assert rank == rr
        assert np.linalg.norm((b - M @ x) - (b - M @ xr)) < 1e-9 * np.linalg.norm(b - M @ xr)
    assert rank == 12  # the repeated column does not count


def test_harmonic_diag_one_call_is_the_per_n_one():
    basis = E.run_system(_spec_from(None), FREE).basis
    p = _spec_from(None).params
    fns = [lambda n: np.pi * p.R * p.EI * n * n * (n * n - 1) ** 2 / p.R ** 4,
           lambda n: np.pi * p.R * (p.k_r * n * n + p.k_v),
           lambda n: 3.0,
           lambda n: (n * n - 1) ** 2 / 7.0 if n >= 2 else 0.5]  # branches on n: per n
    for fn in fns:
        per_n = np.zeros(basis.size)
        per_n[: basis.n_ring] = [fn(int(k)) for k in basis.harmonics]
        assert np.array_equal(np.diag(harmonic_diag(basis, fn)), per_n)


def test_nuisance_lstsq_does_not_depend_on_the_columns_units():
    """The whitened nuisance columns span ~24 orders of magnitude (measured on a loaded run: column
    norms 8.7e3 .. 2.9e26, cond 8e24; scaled, cond 5e2). Unscaled, the rank test eps s_max counted 6
    of its 20 columns and dropped the rest (the upper residuals); scaled by their norms the solve is
    the same whatever the units: residual to 1e-12 relative (round-off of a cond ~1e2 problem is
    ~1e-14; a dropped column changes it at order 1), full rank, coefficients x scale equal to 1e-10."""
    rng = np.random.default_rng(11)
    B = rng.normal(size=(3000, 20))  # well-conditioned directions
    b = B @ rng.normal(size=20) + rng.normal(size=3000)
    scales = np.logspace(-2, 26, 20)
    x0, r0 = _lstsq(B, b)
    x1, r1 = _lstsq(B * scales, b)
    assert r0 == r1 == 20
    res0, res1 = b - B @ x0, b - (B * scales) @ x1
    assert np.linalg.norm(res1 - res0) < 1e-12 * np.linalg.norm(res0)
    assert np.allclose(x1 * scales, x0, rtol=1e-10, atol=0)
    # what the scaling prevents: numpy's unscaled rank test drops the small columns
    assert np.linalg.lstsq(B * scales, b, rcond=None)[2] < 20


@pytest.mark.parametrize("case", range(5))
def test_mode_list_shares_the_prefit_eigen_solution_bitwise(case):
    """fit._dense_eigen (the mode list of tables and the modal prefit) of a run without contact takes the
    prefit Jacobian's full eigen-solution (N = I: N^T X N = X and N V = V exactly) and must equal the
    constrained route N^T M N, N^T C N, N^T K N bit for bit; with contact (the loaded case) it keeps the
    null-space reduction, whose eigenvalues are those of one dense eig of the reduced matrices (1e-10)."""
    from mew.diagnose import fit as F
    from mew.modes import null_basis

    spec, cond = _specs()[case]
    system = E.run_system(spec, cond)
    N = null_basis(system)
    M, C, K = (N.T @ X @ N for X in (system.M, system.C, system.K))
    lam, V = MC.block_eig(M, C, K)
    s, Vs = F._dense_eigen(system)
    if system.contact is None:
        assert np.array_equal(s, lam) and np.array_equal(Vs, N @ V[: N.shape[1]])
        # solved once: the prefit Jacobian's lookup finds this very solution (a second solve would fail here)
        shared = MC.per_system(system, "modes_full", lambda sy: pytest.fail("the eigen-solution was not shared"))
        assert shared[0] is s
    else:
        ref = _sorted(_dense_eigenvalues(M, C, K))
        assert np.max(np.abs(_sorted(s) - ref) / np.abs(ref)) < 1e-10
