"""``ring_loss`` and ``hinge_loss``: structural damping where it sits, one loss factor each.

``hysteretic_damping`` scales the whole elastic stiffness by one loss factor eta (zeta = eta / 2 for
every mode). A real wheel loses energy in two places with different loss factors: the rubber-coated
ring in bending (eta_ring) and the hinges (eta_hinge, the foundation). Each is a complex stiffness on
its own part of K:

    ring_loss:   Kh += eta_ring  * K_bend        K_bend  = pi R EI n^2 (n^2 - 1)^2 / R^4 per harmonic
    hinge_loss:  Kh += eta_hinge * K_found       K_found = the active foundation's stiffness (smeared
                                                 k_r n^2 + k_v, or the discrete / slack hinges' springs)

Modal damping (first order in the loss factors, for a mode q_n of the undamped problem):

    eta_n  = (eta_ring q^T K_bend q + eta_hinge q^T K_found q) / (q^T K q)
    zeta_n = sin(atan(eta_n) / 2) ~ eta_n / 2

(the root of s^2 = -w^2 (1 + i eta_n) with Im s > 0; exact for a single uniform harmonic). For the
paper's wheel the foundation carries ~98 % of K at n = 2 and ~32 % at n = 6, so hinge loss gives a
damping ratio falling with n, ring loss one rising with n. Frequency-domain (FRFs) and eigenvalues only,
like ``hysteretic_damping``: a time-domain run needs an equivalent viscous damping.
"""

from __future__ import annotations

import numpy as np

from mew.terms.base import Context, Matrices, harmonic_diag
from mew.terms.fields import add_foundation_defect as _add_foundation_defect
from mew.terms.fields import add_ring_defect as _add_ring_defect
from mew.terms.foundation import add_smeared_foundation
from mew.terms.hinges import add_discrete_hinges, add_slack_hinges

#: the terms that make up the foundation's stiffness (one of them is active), imported directly (not
#: through the mew.terms registry, which imports this module)
_FOUNDATION_TERMS = (("smeared_foundation", add_smeared_foundation), ("discrete_hinges", add_discrete_hinges),
                     ("slack_hinges", add_slack_hinges))


def bending_stiffness(ctx: Context) -> np.ndarray:
    """The ring's bending stiffness matrix [N/m] (the ``ring`` term's K, without pretension)."""
    p = ctx.params
    K = harmonic_diag(ctx.basis, lambda n: ctx.piR * p.EI * n * n * (n * n - 1) ** 2 / p.R**4)
    if "ring_defect" in ctx.physics:  # the crack's share (mew.terms.fields)
        part = Matrices.zeros(ctx.basis.size)
        _add_ring_defect(ctx, part)
        K = K + part.K
    return K


def foundation_stiffness(ctx: Context) -> np.ndarray:
    """The active foundation's stiffness matrix [N/m], assembled on its own (smeared or hinges)."""
    part = Matrices.zeros(ctx.basis.size)
    notes = list(ctx.notes)
    for name, add in _FOUNDATION_TERMS:
        if name in ctx.physics:
            add(ctx, part)
    if "foundation_defect" in ctx.physics:  # the damaged stretch's share (mew.terms.fields)
        _add_foundation_defect(ctx, part)
    ctx.notes[:] = notes  # assembling again must not repeat a term's notes
    return part.K


def add_ring_loss(ctx: Context, m: Matrices) -> None:
    """Kh += eta_ring K_bend."""
    if ctx.params.eta_ring:
        m.Kh += ctx.params.eta_ring * bending_stiffness(ctx)


def add_hinge_loss(ctx: Context, m: Matrices) -> None:
    """Kh += eta_hinge K_found."""
    if ctx.params.eta_hinge:
        m.Kh += ctx.params.eta_hinge * foundation_stiffness(ctx)


def modal_loss_zeta(eta_ring: float, eta_hinge: float, k_bend: float, k_found: float) -> float:
    """Damping ratio [-] of a mode with bending and foundation stiffness k_bend, k_found [N/m].

    zeta = sin(atan(eta_n) / 2), eta_n = (eta_ring k_bend + eta_hinge k_found) / (k_bend + k_found).
    """
    eta_n = (eta_ring * k_bend + eta_hinge * k_found) / (k_bend + k_found)
    return float(np.sin(np.arctan(eta_n) / 2))
