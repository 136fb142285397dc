"""``ground_contact``: the static multi-point contact (Eq. 26-40) and its linearisation (Eq. 45-60).

Static problem (hub fixed, frictionless flat ground at depth d below the hub, total load F up):

    K q = f0 - sum_i F_i h(theta_i),   r(theta_i) = d,   r'(theta_i) = 0,   sum_i F_i = F,

with r(theta) = R cos theta + h(theta) q the downward position of the ring point at theta and -F h the
generalised force of an upward point force (DESIGN.md section 3 angles; the paper's phi = theta + pi/2).
A point load F [N] is used directly; the paper's F/(R b) of Eq. 29 is not dimensionally a point force
(DESIGN.md section 5) and is not used. Eq. 36 is used with its typos corrected (the harmonic n in both
products, as in Eq. 17 and 50).

Solution: the number of contact points is found, not assumed. (1) An active-set solution of the
linear complementarity problem on a fine grid of candidate angles (gap >= 0, force >= 0, one of them
zero) finds the contact set; (2) each cluster of active grid points becomes one contact point, refined
by Newton on (F_i, theta_i, d); (3) the result is verified: every F_i >= 0, no penetration anywhere on
a 0.05 deg grid round the ring, load balance to 1e-9.

Linearisation: perturbing the contact forces and angles and eliminating the angle perturbations with
the tangency condition (Eq. 55) adds the stiffness Kgeo = -sum_i F_i h'_i h'_i^T / r''(theta_i), and
leaves the constraints h(theta_i)^T dq = -z_road (Eq. 54; the contact points follow the road) with the
contact force perturbations as Lagrange multipliers. Kgeo is Eq. 60's -H2 f_c Phi^-1 H2^T. It is the
paper's first-order linearisation: it leaves out the second-order kinematics of r (which for a rigid
rotation of the ring would cancel it exactly), so Kgeo is applied to the ring's coordinates only, not to
a hub rotation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from mew.basis import ring_field_uniform
from mew.errors import MewInputError, MewPhysicsError

#: largest radial deflection, as a fraction of R, that the linear ring model is asked to hold
MAX_DEFLECTION_FRACTION = 0.05
#: points of the no-penetration check round the ring (0.05 deg)
VERIFY_POINTS = 7200


def solve_static_contact(basis, K: np.ndarray, f0: np.ndarray, load: float, *, grid_deg: float = 0.25,
                         newton_tol: float = 1e-12, max_newton: int = 50):
    """Static contact of the ring (coordinates relative to the fixed hub).

    K: ring static stiffness (n_ring x n_ring) [N/m]; f0: static generalised force [N]; load: total
    contact force [N]. Returns (theta, force, depth, q, iterations).
    """
    nr = basis.n_ring
    K = np.real(K[:nr, :nr])
    f0 = np.real(f0[:nr])
    R = basis.R
    try:
        q0 = np.linalg.solve(K, f0)
    except np.linalg.LinAlgError as exc:
        raise MewPhysicsError("the ring's static stiffness is singular: the wheel cannot carry a load") from exc
    tg = np.deg2rad(np.arange(-90.0, 90.0 + 1e-9, grid_deg))
    Hg = basis.down_gradient(tg)[:, :nr]
    KinvH = np.linalg.solve(K, Hg.T)
    Cg = Hg @ KinvH
    r0 = R * np.cos(tg) + Hg @ q0
    # Primal active set for the convex QP min 1/2 F Cg F - r0 F, F >= 0, sum F = load (its KKT
    # conditions are the contact conditions, the gap being the multiplier of F >= 0). F stays
    # feasible throughout; a step toward an equality solution with negative forces stops at the first
    # force that reaches zero (ratio test) -- jumping to it and dropping only the most negative point
    # cycles for multi-point contact of soft rings.
    active = [int(np.argmax(r0))]
    F = np.zeros(tg.size)
    F[active[0]] = load
    depth = 0.0
    for _ in range(4 * tg.size):
        A = np.array(sorted(active))
        na = A.size
        S = np.zeros((na + 1, na + 1))
        S[:na, :na] = Cg[np.ix_(A, A)]
        S[:na, na] = 1.0
        S[na, :na] = 1.0
        rhs = np.concatenate([r0[A], [load]])
        sol = np.linalg.lstsq(S, rhs, rcond=None)[0]
        FA, depth = sol[:na], sol[na]
        if FA.min() < -1e-12 * load and na > 1:
            cur = F[A]
            neg = FA < 0
            alpha = float(np.min(cur[neg] / (cur[neg] - FA[neg])))
            F[A] = cur + alpha * (FA - cur)
            drop = A[neg & (F[A] <= 1e-12 * load)]
            for i in drop if drop.size else A[[np.argmin(F[A])]]:
                active.remove(int(i))
                F[i] = 0.0
            continue
        F[:] = 0.0
        F[A] = FA
        gap = depth - r0 + Cg @ F
        worst = int(np.argmin(gap))
        if gap[worst] < -1e-13 * R and worst not in active:
            active.append(worst)
            continue
        break
    else:  # pragma: no cover - the active set always terminates for a positive definite compliance
        raise MewPhysicsError("static contact: the active-set search did not settle")
    _check_deflection(basis, np.linalg.solve(K, f0 - Hg.T @ F), load)
    # clusters of neighbouring active grid points -> contact points
    A = np.array(sorted(active))
    clusters: list[list[int]] = [[int(A[0])]]
    for a in A[1:]:
        if a - clusters[-1][-1] > 2:  # a gap of more than one grid step starts a new contact point
            clusters.append([])
        clusters[-1].append(int(a))
    th = np.array([np.sum(tg[c] * F[c]) / max(np.sum(F[c]), 1e-300) for c in clusters])
    Fi = np.array([np.sum(F[c]) for c in clusters])
    th, Fi, depth, q, it = _newton(basis, K, f0, load, th, Fi, depth, newton_tol, max_newton)
    return th, Fi, depth, q, it


def _check_deflection(basis, q_ring: np.ndarray, load: float) -> None:
    q = np.zeros(basis.size)
    q[: basis.n_ring] = q_ring
    w = ring_field_uniform(basis, q, VERIFY_POINTS)[2]
    wmax = float(np.max(np.abs(w)))
    if wmax > MAX_DEFLECTION_FRACTION * basis.R or not np.isfinite(wmax):
        raise MewInputError(
            f"load_n = {load:g} N is beyond what the linear ring model can hold: the largest radial "
            f"deflection would be {wmax * 1e3:.1f} mm, over {MAX_DEFLECTION_FRACTION:.0%} of R"
        )


def _newton(basis, K, f0, load, th, Fi, depth, tol, max_iter):
    nr = basis.n_ring
    R = basis.R
    m = th.size
    x = np.concatenate([Fi, th, [depth]])
    for it in range(1, max_iter + 1):  # noqa: B007 (it is returned)
        F, t, d = x[:m], x[m : 2 * m], x[2 * m]
        h = basis.down_gradient(t, 0)[:, :nr]
        h1 = basis.down_gradient(t, 1)[:, :nr]
        h2 = basis.down_gradient(t, 2)[:, :nr]
        q = np.linalg.solve(K, f0 - h.T @ F)
        r = R * np.cos(t) + h @ q
        r1 = -R * np.sin(t) + h1 @ q
        r2 = -R * np.cos(t) + h2 @ q
        res = np.concatenate([r - d, r1, [F.sum() - load]])
        Kh = np.linalg.solve(K, h.T)
        Kh1 = np.linalg.solve(K, h1.T)
        J = np.zeros((2 * m + 1, 2 * m + 1))
        J[:m, :m] = -h @ Kh
        J[:m, m : 2 * m] = np.diag(r1) - (h @ Kh1) * F[None, :]
        J[:m, 2 * m] = -1.0
        J[m : 2 * m, :m] = -h1 @ Kh
        J[m : 2 * m, m : 2 * m] = np.diag(r2) - (h1 @ Kh1) * F[None, :]
        J[2 * m, :m] = 1.0
        try:
            dx = np.linalg.solve(J, -res)
        except np.linalg.LinAlgError:
            dx = np.linalg.lstsq(J, -res, rcond=None)[0]
        x = x + dx
        scale = np.concatenate([np.full(m, load), np.ones(m), [R]])
        if np.max(np.abs(dx) / scale) < tol:
            break
    else:
        raise MewInputError(f"load_n = {load:g} N: the static contact did not converge (Newton, {max_iter} "
                            "iterations); the load is beyond what the solver can hold")
    F, t, d = x[:m], x[m : 2 * m], x[2 * m]
    h = basis.down_gradient(t, 0)[:, :nr]
    q = np.linalg.solve(K, f0 - h.T @ F)
    return t, F, d, q, it


@dataclass
class Contact:
    """A static contact state and its linearisation.

    theta: contact angles [rad]; force: contact forces [N] (upward on the ring); depth: downward
    position of the ground below the hub rest position [m]; q: static ring coordinates [m];
    H: (size x m) gradients h(theta_i) (upward unit force has generalised force -h); Kgeo: the
    stiffness from the contact points moving along the ring (Eq. 55 eliminated); min_gap: smallest gap
    on the verification grid [m]; iterations: Newton iterations.
    """

    theta: np.ndarray
    force: np.ndarray
    depth: float
    q: np.ndarray
    H: np.ndarray
    Kgeo: np.ndarray
    r2: np.ndarray
    min_gap: float
    load_balance_error: float
    iterations: int
    taut: np.ndarray | None = None

    @property
    def count(self) -> int:
        return int(self.theta.size)


#: recent static contact states by their exact inputs (:func:`contact_for_system`)
_CONTACTS: dict = {}
_CONTACTS_SIZE = 16


def contact_for_system(system, load: float):
    """Static contact of an assembled system (without contact) and its linearisation.

    Cached by its exact inputs (the basis, the stiffness and static force bytes, the load): a fit's
    steps in damping, loss factors or masses leave the static state as it was, and its active-set
    solve on the 0.25 deg grid was about half of a loaded run's evaluation (profiled). A fresh Contact
    (sharing the read-only arrays) is returned each time."""
    b = system.basis
    key = (b.n_max, b.include_n0, tuple(b.hub_dofs), b.R, float(load), system.mats.K.shape, system.mats.K.dtype.str,
           system.mats.K.tobytes(),
           system.mats.f0.tobytes())
    hit = _CONTACTS.get(key)
    if hit is None:
        hit = _contact_for_system(system, load)
        if len(_CONTACTS) >= _CONTACTS_SIZE:
            _CONTACTS.pop(next(iter(_CONTACTS)))
        _CONTACTS[key] = hit
    return replace(hit)


def _contact_for_system(system, load: float):
    b = system.basis
    nr = b.n_ring
    th, F, depth, q_ring, it = solve_static_contact(b, system.mats.K, system.mats.f0, load)
    # verification
    qfull = np.zeros(b.size)
    qfull[:nr] = q_ring
    tv, v, w = ring_field_uniform(b, qfull, VERIFY_POINTS)  # 0.05 deg grid round the whole ring
    gap = depth - ((b.R + w) * np.cos(tv) - v * np.sin(tv))
    min_gap = float(gap.min())
    _check_deflection(b, q_ring, load)
    if F.min() < -1e-9 * load or min_gap < -1e-9 * b.R:
        raise MewPhysicsError(
            f"static contact failed its check: min force {F.min():g} N, min gap {min_gap:g} m"
        )
    h = b.down_gradient(th, 0)
    h1 = b.down_gradient(th, 1)
    h1[:, nr:] = 0.0  # ring coordinates only (see module docstring)
    r2 = b.r_down(th, qfull, 2)
    Kgeo = -(h1.T * (F / r2)[None, :]) @ h1
    return Contact(
        theta=th, force=F, depth=float(depth), q=qfull, H=h.T.copy(), Kgeo=Kgeo, r2=r2,
        min_gap=min_gap, load_balance_error=float(abs(F.sum() - load) / load), iterations=it,
    )


def attach_contact(system, load: float, assemble: Callable):
    """Solve the static state (with the taut-hinge iteration for slack hinges) and add the constraints.

    ``assemble``: :func:`mew.system.assemble` (passed in, so that this module does not import the
    assembly that imports it), used to re-assemble the wheel with each taut/slack hinge set.
    """
    taut = None
    if "slack_hinges" in system.physics:
        from mew.terms.hinges import hinge_tensions

        taut = np.ones(system.params.hinges, dtype=bool)
        base = [t for t in system.physics if t != "ground_contact"]
        nr = system.basis.n_ring
        seen: dict[bytes, tuple[float, object, object, np.ndarray]] = {}
        for _ in range(4 * system.params.hinges):
            sys_t = assemble(system.params, base, harmonics=system.basis.n_max, include_n0=system.basis.include_n0,
                             frame=system.frame, omega=system.omega, hoop_tension=system.hoop_tension,
                             hub_dofs=system.basis.hub_dofs, taut=taut, warn=False)
            c = contact_for_system(sys_t, load)
            T = hinge_tensions(sys_t.context(), c.q)
            # violations: a taut hinge under compression, a slack hinge that would be stretched
            viol = np.where(taut, np.maximum(-T, 0.0), np.maximum(T, 0.0))
            if viol.max() <= 1e-9 * max(load, system.params.hinge_pretension, 1.0):
                break
            key = taut.tobytes()
            if key in seen:
                # a cycle: some hinge sits exactly at its slack point (T0 + kappa w = 0), where on/off
                # states cannot settle; keep the state with the smallest violation and say so
                best = min(seen.values(), key=lambda v: v[0])
                if best[0] > 1e-3 * max(load, system.params.hinge_pretension, 1.0):
                    # not a hinge at its slack point: no taut/slack set obeys the tension-only law
                    kmin = float(np.linalg.eigvalsh(np.real(best[1].mats.K[:nr, :nr]))[0])
                    why = (f"; with hinges slack the ring's static stiffness is not positive definite (lowest "
                           f"eigenvalue {kmin:.3g} N/m): the static state would be unstable"
                           + (f" (k_v = {system.params.k_v:g} N/m^2 < 0 is only held by all hinges together)"
                              if system.params.k_v < 0 else "")) if kmin <= 0 else ""
                    raise MewPhysicsError(
                        f"slack hinges at load_n = {load:g} N: no taut/slack state satisfies the tension-only "
                        f"law (smallest tension violation {best[0]:.3g} N){why}"
                    )
                _, sys_t, c, taut = best
                system.notes.append(
                    f"slack hinges: a hinge sits at its slack point (tension violation {best[0]:.3g} N kept)"
                )
                break
            seen[key] = (float(viol.max()), sys_t, c, taut.copy())
            # change one hinge at a time (the worst violation): a simultaneous update can cycle
            j = int(np.argmax(viol))
            taut = taut.copy()
            taut[j] = not taut[j]
        else:
            raise MewPhysicsError("slack hinges: the taut/slack iteration did not settle")
        system = replace(sys_t, physics=system.physics, notes=system.notes)
        c.taut = taut
    else:
        c = contact_for_system(system, load)
    mats = system.mats.copy()
    mats.K = mats.K + c.Kgeo
    return replace(system, mats=mats, contact=c)
