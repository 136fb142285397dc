"""The field grid's first-order profile: every (kind, centre) depth column at once, analytically.

The field search's grid (:mod:`mew.diagnose.fields`, step 1) profiles the misfit over a field's depth at
each centre angle c by one Gauss-Newton step from the current model with the secant from one trial
depth d_t: r(d) ~ r0 + (r(d_t) - r0) d / d_t, one full evaluation (assembly, a dense eigen-solution of
the coupled model, the FRFs, the nuisance solve) per angle and kind: 144 of them, ~1/3 of a search.

Here the same profile is taken with the derivative at depth 0 instead of the secant: g(c) = d r / d d
at the current model, which is axisymmetric (block-diagonal eigen-solution, already cached), for all
angles and kinds in one batch through the analytic Jacobian (:mod:`mew.diagnose.jacobian`: the modal
double sum and the variable-projection derivative of the nuisance-profiled residual). Every field term
is LINEAR in its depth (or mass): K -= d R (k_r G_w + k_v G_v) and C alike, K -= d EI / R^3 G_b,
M += m (G_v + G_w) (:mod:`mew.terms.fields`; hysteretic K (1 + i eta) and mass damping alpha_m M
are applied after them, linearly), so the matrix derivative (X(d_t) - X(0)) / d_t against the assembled
current model is exact; what differs from the secant is only the residual's curvature in the depth
between 0 and d_t. The profile is then the same formula: depth -g.r0 / g.g clipped to the kind's
bounds, predicted chi2 |r0 + g d|^2.

:mod:`mew.diagnose.fields` uses it to find WHERE the exact grid's minima are
(:func:`mew.diagnose.fields.field_grid`): the exact secant is evaluated at the first-order minima and
walked downhill on the 7.5 deg grid to a minimum of the exact profile, so the starts the fits refine
are exact grid points with their exact secant numbers. Tests: tests/test_field_linear.py (the columns
against central differences of the residual in the depth).
"""

from __future__ import annotations

import numpy as np

from mew.diagnose.evaluate import _run_system, run_system
from mew.diagnose.field_spec import spec_with as _spec_with
from mew.diagnose.fit import _one_blas_thread, _select, residuals
from mew.errors import MewInputError, MewPhysicsError


def _frf_depth_derivative(system, o, freq: np.ndarray, dmats: list) -> np.ndarray:
    """dH/dd (columns, channels, lines) of the run's model FRF for the matrix derivatives ``dmats``
    [(dM, dC, dK)] of the suspended matrices: dH = -s^k (R Z^-1) dZ (Z^-1 f), dZ = dK + s dC + s^2 dM,
    with Z(s)^-1 = X diag(1 / (s - lam)) Y from the cached modal solution (the formula of
    :func:`mew.diagnose.jacobian.frf_derivative`, applied in the n coordinates rather than the 2n modal
    ones: a field's derivative couples every block, and jacobian.py's dense route of 2n x 2n modal
    matrices per column cost ~4x the flops here, 0.4 s for 144 columns). A matrix that is zero in every
    column (a crack's dM and dC, a mass's dK) is skipped."""
    from mew.diagnose.jacobian import _left_rows, run_frame

    md, f, R, order, s, P = run_frame(system, o, freq)
    n = md.n
    X, Y = md.V[:n], _left_rows(md)
    b = X @ (P * (Y @ f)[:, None])  # (n, lines): Z^-1 f
    A = np.einsum("cm,ml,mn->lcn", R @ X, P, Y, optimize=True)  # (lines, channels, n): R Z^-1
    Zb = np.zeros((len(dmats), n, len(s)), dtype=complex)
    for j, sp in ((2, None), (1, s), (0, s * s)):  # dK, s dC, s^2 dM
        D = np.stack([d[j] for d in dmats])
        nz = np.flatnonzero(np.any(D != 0, axis=(1, 2)))
        if not nz.size:
            continue
        D = D[nz]
        # a real matrix times the complex Z^-1 f as two real products (half the flops of a complex one)
        Db = D @ b if np.iscomplexobj(D) else (D @ b.real) + 1j * (D @ b.imag)
        Zb[nz] += Db if sp is None else Db * sp
    sk = np.stack([s ** k for k in range(3)])[order]  # (channels, lines)
    return -np.einsum("lcn,knl->kcl", A, Zb, optimize=True) * sk[None]


def _block(spec, o, m: np.ndarray, system, dmats: list, kept, ties: dict) -> np.ndarray | None:
    """The run's (rows, columns) block of d r / d d: :func:`mew.diagnose.jacobian.frf_block_jacobian`'s
    projection (the nuisance-profiled residual's variable-projection derivative, the gain tie included)
    of the FRF derivative of :func:`_frf_depth_derivative`. None: not analytic here."""
    from mew.diagnose import jacobian as JA
    from mew.diagnose.nuisance import profiles

    if kept is None:
        return None
    Hm = kept[0]
    dH = _frf_depth_derivative(system, o, o.freq[m], dmats)
    if not np.all(np.isfinite(dH)):
        return None
    fitted = kept[1:4] if profiles(*Hm.shape) else None
    tie = kept[4] if fitted is not None and len(kept) > 4 else None
    tied = None
    if tie is not None and tie.carried(o, o.freq[m]) is not None:
        ref = ties.get(tie.carried(o, o.freq[m])[0])
        if ref is None:
            return None
        tied = JA._tie_prior(tie, o, o.freq[m], ref)
    out = JA._projection(o, Hm, m, dH, fitted, tied)
    if out is None:
        return None
    J, dbeta, design = out
    if tie is not None and dbeta is not None and tie.is_reference(o):
        ties[o.run_id] = JA._reference_derivative(o, Hm, m, dH, dbeta, design)
    return J.T


def depth_columns(spec, obs, cols: list[tuple], part: str = "fit") -> tuple[np.ndarray, np.ndarray] | None:
    """(r0, G): the whitened residual of ``spec`` on ``part`` (:func:`mew.diagnose.fit.residuals`) and
    its derivative in the depth (or mass [kg]) of each field ``cols`` = [(FieldKind, centre [deg],
    width [deg] or None)] at depth 0 on top of ``spec``, G (rows, len(cols)) [per unit depth / per kg].
    None when a run is not matrix-based (loaded, tension-only hits, tables) or its derivative cannot be
    had analytically (then the caller evaluates the secants)."""
    from mew.diagnose import jacobian as JA
    from mew.diagnose.fit import _run_rows
    from mew.diagnose.modal_cache import _modal, suspended_matrices

    if not obs.frf or obs.modal or not cols:
        return None
    angles = obs.sensor_angles
    try:
        with _one_blas_thread():
            keep: dict = {}
            r0 = residuals(spec, obs, part, keep=keep)[0]
            G = np.empty((len(r0), len(cols)))
            dmats: dict = {}
            ties: dict = {}
            for o, sl, is_frf in _run_rows(obs, part):
                if not is_frf or not JA.analytic_run(spec, o):
                    return None
                frame = o.channels[0].frame if o.channels else "ring"
                key = (repr(o.condition.get("hinges", spec.params.hinges)), repr(o.condition.get("speed_kmh", 0.0)),
                       repr(o.condition.get("load_n", 0.0)), repr(o.condition.get("support", "free")), frame)
                system = run_system(spec, o.condition, sensor_frame=frame)
                if _modal(system).lu is None:
                    return None
                if key not in dmats:
                    # the accelerometers' point masses add to M alone (and to C through mass damping,
                    # linearly): they cancel in the difference, so they are not assembled 2 x 144 times
                    # (their term is most of an assembly)
                    spec_d = spec.with_physics(remove=("sensor_mass",)) if "sensor_mass" in spec.physics else spec
                    base = suspended_matrices(_run_system(spec_d, o.condition, frame))[:3]
                    dm = []
                    for kind, centre, width in cols:
                        vals = {kind.center: float(centre)}
                        if kind.width is not None:
                            vals[kind.width] = float(width)
                        # every field term is linear in its depth: the one-sided difference at the trial
                        # depth against the assembled model is its exact matrix derivative
                        d = JA.matrix_derivatives(
                            lambda pv, kind=kind, vals=vals, sd=spec_d: _spec_with(sd, kind, {**vals, kind.depth: pv}, angles),
                            0.0, 1.0, o.condition, frame, kind.trial, base=base, linear=True)
                        if d is None:
                            return None
                        dm.append(d)
                    dmats[key] = dm
                block = _block(spec, o, _select(o, part), system, dmats[key], keep.get(o.run_id), ties)
                if block is None or block.shape != (sl.stop - sl.start, len(cols)):
                    return None
                G[sl] = block
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(G)):
        return None
    return r0, G


def first_order_profile(r0: np.ndarray, G: np.ndarray, bounds: tuple[float, float]
                        ) -> tuple[np.ndarray, np.ndarray]:
    """(depth, predicted chi2) per column of G: the grid's one-step profile over the depth with the
    derivative G (:func:`depth_columns`) in place of the secant, depth clipped to ``bounds``."""
    gg = np.einsum("ij,ij->j", G, G)
    gr = G.T @ r0
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(gg > 0, -gr / np.where(gg > 0, gg, 1.0), 0.0)
    d = np.clip(d, bounds[0], bounds[1])
    d = np.where(gg > 0, d, 0.0)
    chi = float(r0 @ r0) + 2.0 * d * gr + d * d * gg
    return d, chi


__all__ = ["depth_columns", "first_order_profile"]
