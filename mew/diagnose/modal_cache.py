"""The diagnosis's caches of assembled systems and their first-order modal solutions.

Split out of :mod:`mew.diagnose.evaluate` so that :mod:`mew.diagnose.slack` (the tension-only hit
response) can reuse the modal solution that the linear FRF has already computed without importing
the module that imports it (the import graph stays acyclic, tests/test_imports.py). One job: solve
M q'' + C q' + K q = Q in first-order modes once per system, and remember it.

``CACHE`` = False makes every call assemble and solve afresh (the reference route of
tests/test_diagnose_speed.py and ``benchmarks/diagnose_speed.py --bitwise``).
"""

from __future__ import annotations

import math
import warnings
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from mew.system import System

#: the soft suspension [Hz] given to the hub dofs in the modal solution (keeps the hub's
#: rigid-body modes off zero)
SUSPENSION_HZ = 0.3
#: False: every call assembles and solves afresh (the reference route of tests/test_diagnose_speed.py)
CACHE = True

#: assembled systems and their modal solutions, most recent last (:func:`run_system`, :func:`_modal`)
_SYSTEMS: OrderedDict = OrderedDict()
_MODAL: OrderedDict = OrderedDict()
CACHE_SIZE = 24


def _remember(cache: OrderedDict, key, value):
    cache[key] = value
    if len(cache) > CACHE_SIZE:
        cache.popitem(last=False)
    return value


@dataclass
class _Modal:
    """The first-order modal solution of a system for :func:`system_frf`: the (constrained, suspended)
    M, C, K, the eigenvalues ``lam`` and eigenvectors ``V`` of A = [[0, I], [-M^-1 K, -M^-1 C]], the
    LU factors of V, M^-1 and the null-space basis T of the contact constraints (or None)."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Minv: np.ndarray
    T: np.ndarray | None
    lam: np.ndarray
    V: np.ndarray
    lu: Any  # scipy.linalg.lu_factor of V, or None when V is singular
    #: the blocks of the eigen-solution: (coordinates (k, m), their eigen-columns (k, 2m)) per block
    #: size (:func:`block_eig_groups`), or None
    groups: list | None = None

    @property
    def n(self) -> int:
        return self.M.shape[0]


def per_system(system: System, tag: str, compute):
    """``compute(system)``, cached per system object (and ``tag``) while the system is in the cache
    (the cache holds the system, so its id cannot be reused meanwhile); with CACHE off, computed."""
    if not CACHE:
        return compute(system)
    key = (id(system), tag)
    hit = _MODAL.get(key)
    if hit is not None and hit[0] is system:
        _MODAL.move_to_end(key)
        return hit[1]
    return _remember(_MODAL, key, (system, compute(system)))[1]


#: an off-diagonal entry below this share of sqrt(|X_ii X_jj|) does not couple two coordinates
#: (roundoff of the quadratures: a discrete-hinge model's exact zeros come out at ~1e-17)
COUPLING_TOL = 1e-13


def _coupled(X: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.abs(np.outer(np.diag(X), np.diag(X))))
    return np.abs(X) > COUPLING_TOL * d


def block_eig(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues lam (2n,) [rad/s] and eigenvectors V (2n, 2n) of the first-order matrix
    A = [[0, I], [-M^-1 K, -M^-1 C]], solved block by block: the coordinates split into the
    connected components of the coupling graph of M, C and K (each harmonic alone for a smeared,
    axisymmetric model at rest; the n = p mod N groups of discrete hinges) and the blocks of equal
    size are solved as one stacked ``numpy.linalg.eig``. The same eigen-solution as one dense eig of A
    (the blocks are exactly decoupled up to ``COUPLING_TOL``), for a fraction of the cost: the dense
    2n x 2n eig was half of a diagnosis (profiled). Written here because LAPACK has no block-diagonal
    driver and scipy's sparse eigensolvers want a few modes, not all."""
    lam, V, _groups = block_eig_groups(M, C, K)
    return lam, V


def block_eig_groups(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
    """:func:`block_eig` and its blocks: per block size, the coordinates (k, m) of its k blocks and
    their eigen-columns (k, 2m) in V (V is zero outside them: what the analytic Jacobian's double
    modal sum exploits, mew.diagnose.jacobian)."""
    n = M.shape[0]
    lam = np.empty(2 * n, dtype=complex)
    V = np.zeros((2 * n, 2 * n), dtype=complex)
    groups = []
    col = 0
    for idx in _components(_coupled(M) | _coupled(C) | _coupled(K)):  # (k, m): k blocks of m coordinates
        k, m = idx.shape
        Mb, Cb, Kb = (X[idx[:, :, None], idx[:, None, :]] for X in (M, C, K))
        Minv = np.linalg.inv(Mb)
        A = np.zeros((k, 2 * m, 2 * m), dtype=complex if np.iscomplexobj(Kb) or np.iscomplexobj(Cb) else float)
        A[:, :m, m:] = np.eye(m)
        A[:, m:, :m] = -Minv @ Kb
        A[:, m:, m:] = -Minv @ Cb
        lb, Vb = np.linalg.eig(A)
        rows = np.concatenate([idx, n + idx], axis=1)  # (k, 2m) state rows of each block
        cols = col + np.arange(2 * m * k).reshape(k, 2 * m)
        V[rows[:, :, None], cols[:, None, :]] = Vb
        lam[cols] = lb
        groups.append((idx, cols))
        col += 2 * m * k
    return lam, V, groups


def _components(B: np.ndarray) -> list[np.ndarray]:
    """Connected components of the symmetric boolean coupling matrix ``B``, grouped by size: a list of
    (k, m) index arrays (k components of m coordinates each, every row sorted). Reachability by
    repeated squaring (log2 n boolean products of an n x n matrix; n <= ~200 here)."""
    n = B.shape[0]
    Bs = B | B.T
    np.fill_diagonal(Bs, False)
    if not Bs.any():  # diagonal (a smeared model at rest): every coordinate alone
        return [np.arange(n)[:, None]]
    Rc = (Bs | np.eye(n, dtype=bool)).astype(float)
    for _ in range(int(np.ceil(np.log2(max(n, 2)))) + 1):
        R2 = ((Rc @ Rc) > 0).astype(float)  # float: BLAS (an integer product is not)
        if np.array_equal(R2, Rc):
            break
        Rc = R2
    label = np.argmax(Rc > 0, axis=1)  # the smallest coordinate of each one's component
    groups: dict[int, list[np.ndarray]] = {}
    for lab in np.unique(label):
        members = np.flatnonzero(label == lab)
        groups.setdefault(len(members), []).append(members)
    return [np.array(groups[m]) for m in sorted(groups)]


def _modal(system: System) -> _Modal:
    """The modal solution of ``system`` (:func:`per_system`)."""
    return per_system(system, "frf", _modal_solution)


def suspended_matrices(system: System) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """The M, C, K [kg, N s/m, N/m per coordinate] that the modal solution is taken of: the hub dofs on
    their soft suspension (``SUSPENSION_HZ``), and with contact constraints reduced to their null space
    T (returned, else None). Also what the analytic Jacobian differentiates (mew.diagnose.jacobian)."""
    import scipy.linalg as sla

    M, C, K = system.M, system.C, system.K
    K = np.array(K, copy=True)
    if system.basis.hub_dofs:
        m_tot = system.params.ring_mass + system.params.hub_mass
        ks = m_tot * (2 * math.pi * SUSPENSION_HZ) ** 2
        for d in system.basis.hub_dofs:
            k = system.basis.index(f"hub_{d}")
            K[k, k] += ks if d != "psi" else system.params.hub_inertia * (2 * math.pi * SUSPENSION_HZ) ** 2
    T = sla.null_space(system.contact.H.T) if system.contact is not None else None
    if T is not None:
        M, C, K = T.T @ M @ T, T.T @ C @ T, T.T @ K @ T
    return M, C, K, T


def _modal_solution(system: System) -> _Modal:
    import scipy.linalg as sla

    M, C, K, T = suspended_matrices(system)
    Minv = np.linalg.inv(M)
    lam, V, groups = block_eig_groups(M, C, K)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a singular V is handled (lu None: the direct solve)
        try:
            lu = sla.lu_factor(V, check_finite=False)
            lu = lu if np.all(np.abs(np.diag(lu[0])) > 0) else None
        except (ValueError, np.linalg.LinAlgError):
            lu = None
    return _Modal(M, C, K, Minv, T, lam, V, lu, groups)


def _pole_factors(md: _Modal, s: np.ndarray) -> np.ndarray:
    """1 / (s - lam_m) (2n, lines) of a modal solution at the Laplace points ``s``, kept on the
    solution for the last two line sets (a slack run's correction asks for the same lines once per
    channel, after the linear FRF): the same numbers as computed afresh. Callers must not modify it."""
    cache = md.__dict__.setdefault("_poles", {})
    key = s.tobytes()
    P = cache.get(key)
    if P is None:
        if len(cache) >= 2:  # the fit lines and the held-out lines
            cache.pop(next(iter(cache)))
        P = cache[key] = 1.0 / (s[None, :] - md.lam[:, None])
    return P

