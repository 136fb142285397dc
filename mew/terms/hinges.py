"""``discrete_hinges`` and ``slack_hinges``: the N hinges as springs at their own angles.

Each hinge j at ring angle theta_j = offset + 2 pi j / N joins the hub to the ring with a radial spring
kappa_r and a tangential spring kappa_v [N/m], and dashpots gamma_r, gamma_v [N s/m]: the smeared
values times the hinge pitch 2 pi R / N, so that the two models carry the same total stiffness. A
clasp of angular width delta spreads the spring uniformly over [theta_j - delta/2, theta_j + delta/2]
(Gauss-Legendre quadrature of the shape functions over the width: exact to machine precision for the
harmonics used, since delta < 2 pi / N). Zero width is a point hinge.

Because the hinges sit at N angles, harmonics n and p couple when n +- p is a multiple of N, and the
degenerate pair of harmonic n splits when N divides 2n.

``slack_hinges``: the same hinges, tension-only with a pre-tension T0 [N] each: hinge j carries tension
T_j = T0 + kappa_r w(theta_j) (w is its elongation) and goes slack (carries nothing, radial or
tangential) when T_j <= 0. Linearised about a static state, only the taut hinges contribute stiffness
(``Context.taut``); all taut it equals ``discrete_hinges``. :func:`hinge_forces` is the nonlinear force
law for time-domain runs.
"""

from __future__ import annotations

import numpy as np

from mew.terms.base import Context, Matrices, gauss_points

KV_NOTE = ("k_v < 0 is kept smeared in the discrete-hinge model (a negative spring at N points is "
           "unstable); the hinges' radial stiffness is discrete")


def hinge_rows(ctx: Context, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quadrature points' (Pv, Pw) rows (relative to hub) and weights for hinge j."""
    th = ctx.hinge_angles()[j]
    pts, wts = gauss_points(th, np.deg2rad(ctx.params.hinge_width_deg))
    pv, pw = ctx.basis.shapes(pts, absolute=False)
    return pv, pw, wts


def hinge_constants(ctx: Context) -> tuple[float, float, float, float]:
    """Per-hinge (kappa_r, kappa_v [N/m], gamma_r, gamma_v [N s/m])."""
    pitch = 2 * np.pi * ctx.params.R / ctx.params.hinges
    return ctx.params.k_r * pitch, ctx.params.k_v * pitch, ctx.c_r * pitch, ctx.c_v * pitch


def _add(ctx: Context, m: Matrices, mask: np.ndarray | None) -> None:
    kr, kv, cr, cv = hinge_constants(ctx)
    if kv < 0:
        # A negative tangential stiffness (the published k_v) cannot be a spring at N points: it makes
        # the ring's local deformation between hinges unstable. It is a smeared fit parameter, so it
        # stays smeared here (and so does c_v) and only the radial part is discrete.
        from mew.terms.base import harmonic_diag

        m.K += harmonic_diag(ctx.basis, lambda n: ctx.piR * ctx.params.k_v)
        m.C += harmonic_diag(ctx.basis, lambda n: ctx.piR * ctx.c_v)
        kv = cv = 0.0
        if KV_NOTE not in ctx.notes:
            ctx.notes.append(KV_NOTE)
    # every taut hinge's quadrature points at once: one shape evaluation and one product (the sum over
    # hinges of their outer products; per hinge it was ~10 % of a diagnosis, profiled)
    js = [j for j in range(ctx.params.hinges) if mask is None or mask[j]]
    if not js:
        return
    th = ctx.hinge_angles()
    pts_w = [gauss_points(th[j], np.deg2rad(ctx.params.hinge_width_deg)) for j in js]
    pts = np.concatenate([p for p, _ in pts_w])
    wts = np.concatenate([w for _, w in pts_w])
    pv, pw = ctx.basis.shapes(pts, absolute=False)
    Sw = (pw * wts[:, None]).T @ pw
    Sv = (pv * wts[:, None]).T @ pv
    m.K += kr * Sw + kv * Sv
    m.C += cr * Sw + cv * Sv


def add_discrete_hinges(ctx: Context, m: Matrices) -> None:
    _add(ctx, m, None)


def add_slack_hinges(ctx: Context, m: Matrices) -> None:
    """Taut hinges' springs; a slack hinge's lost pre-tension as the static force f0.

    At rest every hinge pulls the ring inward with T0, balanced by the ring's hoop compression (the
    reference state is an equilibrium). A hinge that goes slack stops pulling: relative to the
    reference that is an outward force T0 at the hinge.
    """
    mask = ctx.taut if ctx.taut is not None else np.ones(ctx.params.hinges, dtype=bool)
    _add(ctx, m, mask)
    T0 = ctx.params.hinge_pretension
    for j in range(ctx.params.hinges):
        if not mask[j]:
            _, pw, wts = hinge_rows(ctx, j)
            m.f0 += T0 * (wts @ pw)


def hinge_tensions(ctx: Context, q: np.ndarray) -> np.ndarray:
    """Tension T0 + kappa_r w(theta_j) of every hinge [N] for ring coordinates q (relative to hub)."""
    kr = hinge_constants(ctx)[0]
    out = np.empty(ctx.params.hinges)
    for j in range(ctx.params.hinges):
        _, pw, wts = hinge_rows(ctx, j)
        out[j] = ctx.params.hinge_pretension + kr * float(wts @ (pw @ q))
    return out


def hinge_forces(ctx: Context, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
    """Nonlinear generalised force [N] of tension-only hinges (large amplitude, time domain).

    Radial: -max(0, T0 + kappa_r w + gamma_r w_dot) (a hinge cannot push); tangential spring and dashpot
    only while the hinge is taut. As in :func:`add_slack_hinges`, the force is relative to the rest state,
    where every hinge's pull T0 is balanced by the ring's hoop compression: a taut hinge adds
    -(kappa_r w + gamma_r w_dot), a slack one gives back its lost pull, +T0 outward. (So q = 0 is at rest
    and, all hinges taut, the law is exactly the linear discrete_hinges force.)
    """
    kr, kv, cr, cv = hinge_constants(ctx)
    if kv < 0:  # smeared tangential part, as in the linear term
        kv = cv = 0.0
    T0 = ctx.params.hinge_pretension
    f = np.zeros_like(q)
    for j in range(ctx.params.hinges):
        pv, pw, wts = hinge_rows(ctx, j)
        for pvk, pwk, wk in zip(pv, pw, wts):
            w, wd = pwk @ q, pwk @ qdot
            tension = T0 + kr * w + cr * wd
            if tension > 0:
                v, vd = pvk @ q, pvk @ qdot
                f -= wk * ((tension - T0) * pwk + (kv * v + cv * vd) * pvk)
            else:
                f += wk * T0 * pwk
    return f
