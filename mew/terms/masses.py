"""``hub_mass`` and ``sensor_mass``.

``hub_mass``: the hub as a rigid body (mass hub_mass [kg], inertia hub_inertia [kg m^2]) with the
coordinates listed in ``Basis.hub_dofs`` (x, z, psi for a freely hung wheel; z alone for the quarter
car). Its coupling to the ring is inertial (see :mod:`mew.terms.ring`); this term adds the hub's own
mass and inertia. Free, the wheel then has one zero-frequency rigid-body mode per hub coordinate and the
n = 1 relative mode rises to sqrt(k_1 (1/m_ring + 1/m_hub)) (reduced mass).

``sensor_mass``: point masses m_s on the ring at ring angles theta_s: kinetic energy
m_s (v_dot^2 + w_dot^2)/2 with absolute displacements; spinning in the ring frame they also get the
point-mass Coriolis 2 m Omega (Pv^T Pw - Pw^T Pv) and centrifugal -m Omega^2 (Pv^T Pv + Pw^T Pw) terms.
"""

from __future__ import annotations

import numpy as np

from mew.terms.base import Context, Matrices


def add_hub_mass(ctx: Context, m: Matrices) -> None:
    b, p = ctx.basis, ctx.params
    for j, d in enumerate(b.hub_dofs):
        k = b.n_ring + j
        m.M[k, k] += p.hub_inertia if d == "psi" else p.hub_mass


def add_sensor_mass(ctx: Context, m: Matrices) -> None:
    b = ctx.basis
    for s in ctx.params.sensor_masses:
        pv, pw = b.shapes(np.deg2rad(s.angle_deg), absolute=True)
        pv, pw = pv[0], pw[0]
        m.M += s.mass * (np.outer(pv, pv) + np.outer(pw, pw))
        if ctx.omega and ctx.frame == "ring":
            m.G += 2 * s.mass * ctx.omega * (np.outer(pv, pw) - np.outer(pw, pv))
            m.K -= s.mass * ctx.omega**2 * (np.outer(pv, pv) + np.outer(pw, pw))
