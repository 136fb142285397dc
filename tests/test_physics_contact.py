"""Physics of the loaded wheel (term ``ground_contact``): static contact (Eq. 26-40), loaded modes (Eq. 60).

The static solution is checked against its own defining conditions on an independent fine grid
(equilibrium, no penetration, tangency, load balance); the loaded eigenvalues are checked against
Eq. 60 solved literally (contact-angle perturbations kept as unknowns) and against Arnoldi.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from mew.basis import ring_field_uniform
from mew.contact import MAX_DEFLECTION_FRACTION
from mew.modes import modes
from mew.params import paper_wheel
from mew.system import assemble
from tests.physics_helpers import eq10_hz

PHYS = ["ring", "smeared_foundation", "ground_contact"]
H = 60
#: DESIGN.md section 5: pinned-contact modes of the published wheel [Hz]
PINNED_HZ = [48.3, 101.3, 122.2, 148.9, 187.7, 239.2]


pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")


def loaded(p, load):
    return assemble(p, PHYS, frame="ground", load_n=load, harmonics=H)


def check_static(s, load):
    """The static contact's defining conditions, evaluated independently of the solver's checks."""
    c, b = s.contact, s.basis
    nr = b.n_ring
    assert c.count >= 1
    # unilateral: every contact pushes (>= 0; a zero-force point would not be a contact point)
    assert np.all(c.force > 0)
    # load balance, own sum: Newton converges to 1e-12 in the step, so 1e-9 has room
    assert abs(c.force.sum() - load) / load < 1e-9
    assert c.load_balance_error < 1e-9
    # the solver's own verification grid (0.05 deg): no penetration beyond round-off (r ~ 0.4 m,
    # eps * R ~ 1e-16 m; 1e-12 m would be a real overlap)
    assert c.min_gap >= -1e-12
    # equilibrium K q = f0 - sum F_i h(theta_i) (ring rows; relative to the load's generalised force)
    h = b.down_gradient(c.theta)[:, :nr]
    res = np.real(s.mats.K - c.Kgeo)[:nr, :nr] @ c.q[:nr] - (s.mats.f0[:nr] - h.T @ c.force)
    assert np.linalg.norm(res) <= 1e-9 * np.linalg.norm(h.T @ c.force)
    # the contact points are on the ground and tangent to it (Eq. 30, 32): r = d, r' = 0
    np.testing.assert_allclose(b.r_down(c.theta, c.q), c.depth, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.r_down(c.theta, c.q, 1), 0.0, atol=1e-12)
    # ... and the ring is convex there (a maximum of r, not a saddle): r'' < 0
    assert np.all(b.r_down(c.theta, c.q, 2) < 0)
    # own fine grid: 0.001 deg within +-15 deg of the bottom, 0.02 deg elsewhere
    near = np.deg2rad(np.arange(-15.0, 15.0, 0.001))
    far = np.deg2rad(np.arange(15.0, 345.0, 0.02))
    r_near, r_far = b.r_down(near, c.q), b.r_down(far, c.q)
    # no point of the ring below the ground: max r_down = depth, to 1e-12 m (the grid can only
    # miss the exact contact angle by 0.0005 deg, where r - d ~ |r''| dtheta^2 / 2 ~ 3e-11 m ... for
    # a single point at theta = 0 the grid hits it exactly)
    assert r_near.max() <= c.depth + 1e-12 and r_far.max() <= c.depth + 1e-12
    # every local maximum of r that touches the ground (within 1e-10 m) sits at a contact angle
    touching = near[r_near > c.depth - 1e-10]
    for t in touching:
        assert np.min(np.abs(t - c.theta)) < np.deg2rad(0.01)
    # the linear model's limit: largest radial deflection under 5 % of R (own FFT evaluation)
    _, _, w = ring_field_uniform(b, c.q, 8192)
    assert np.max(np.abs(w)) < MAX_DEFLECTION_FRACTION * b.R
    return r_near, near


@pytest.mark.parametrize("load", [1000.0, 3000.0, 6000.0])
def test_static_contact_published_wheel_is_a_single_point(load):
    p = paper_wheel()
    s = loaded(p, load)
    c = s.contact
    r, th = check_static(s, load)
    # DESIGN.md section 5: a single point at every load, at theta = 0 (Omega = 0, symmetric)
    assert c.count == 1
    assert abs(c.theta[0]) < 1e-9
    assert c.force[0] == pytest.approx(load, rel=1e-12)
    # own grid includes theta = 0 exactly: its maximum is the contact depth, at the contact angle
    assert r.max() == pytest.approx(c.depth, abs=1e-12)
    assert abs(th[np.argmax(r)] - c.theta[0]) <= np.deg2rad(0.001)
    # the bottom is pushed toward the hub: depth < R, by a deflection that grows with the load
    assert 0 < p.R - c.depth < 0.01 * p.R


@pytest.mark.parametrize(
    ("ei", "load", "count"),
    [
        (20.0, 10000.0, 2),  # soft ring: it flattens at the bottom and lifts off between two points
        (1.0, 10000.0, 4),  # softer still: four points (the paper's count, with a 1000x softer EI)
    ],
)
def test_multi_point_contact_of_a_soft_ring(ei, load, count):
    # Found by experiment (see the report): with the published k_r, EI = 20 N m^2 at 10 kN gives two
    # points at +-2.21 deg, EI = 1 N m^2 four at +-1.66, +-5.26 deg; both within the 5 % deflection limit.
    p = paper_wheel(EI=ei)
    s = loaded(p, load)
    c = s.contact
    check_static(s, load)
    assert c.count == count
    order = np.argsort(c.theta)
    th, F = c.theta[order], c.force[order]
    # symmetric about the bottom (the problem is; Newton to 1e-12): angles and forces mirror
    np.testing.assert_allclose(th, -th[::-1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(F, F[::-1], rtol=1e-9)
    # between neighbouring contact points the ring lifts off (gap > 0 at the midpoint)
    mids = 0.5 * (th[1:] + th[:-1])
    assert np.all(s.basis.r_down(mids, c.q) < c.depth - 1e-9)


def eq60_eigenvalues(s, w0=2 * np.pi * 100.0):
    """Eq. 60 literally: unknowns [Q, Q', F_c, phi_c] (phi_c the contact-angle perturbations kept),

        M Q'' + C Q' + K Q + H1 F_c + H2 f_c phi_c = 0,   H1^T Q = 0,   H2^T Q + Phi phi_c = 0,

    (Eq. 54, 55; H1 = h(theta_i), H2 = h'(theta_i), Phi = diag r''(theta_i), K without Kgeo), solved
    with scipy.linalg.eig(A, E). Time is scaled by w0 and the stiffness by w0^2 m: unscaled, QZ on
    this index-3 pencil lost 3 digits on the damped wheel (and varied between runs).
    """
    c, b = s.contact, s.basis
    n, m = b.size, c.count
    K0 = np.real(s.mats.K) - c.Kgeo  # mew's Kgeo is what is checked: take it out
    H1 = b.down_gradient(c.theta, 0).T
    H2 = b.down_gradient(c.theta, 1).T
    Phi = np.diag(b.r_down(c.theta, c.q, 2))
    mref = float(np.mean(np.diag(s.M)))
    kref = w0**2 * mref
    N = 2 * n + 2 * m
    A = np.zeros((N, N))
    E = np.zeros((N, N))
    A[:n, n : 2 * n] = np.eye(n)
    A[n : 2 * n, :n] = -K0 / kref
    A[n : 2 * n, n : 2 * n] = -s.C / (w0 * mref)
    A[n : 2 * n, 2 * n : 2 * n + m] = -H1
    A[n : 2 * n, 2 * n + m :] = -H2 @ np.diag(c.force) / kref
    A[2 * n : 2 * n + m, :n] = H1.T
    A[2 * n + m :, :n] = H2.T
    A[2 * n + m :, 2 * n + m :] = Phi
    E[:n, :n] = np.eye(n)
    E[n : 2 * n, n : 2 * n] = s.M / mref
    with np.errstate(invalid="ignore"):  # the constraints' infinite eigenvalues
        lam = sla.eig(A, E, right=False) * w0
    lam = lam[np.isfinite(lam) & (lam.imag > 0) & (np.abs(lam) < 1e7)]
    return lam[np.argsort(lam.imag)]


@pytest.mark.parametrize(
    ("params", "load"),
    [
        (paper_wheel(), 3000.0),
        (paper_wheel().undamped(), 3000.0),
        (paper_wheel(EI=20.0), 10000.0),  # two contact points off theta = 0: h', r'' not trivial
    ],
    ids=["published-damped", "published-undamped", "two-point"],
)
def test_loaded_modes_equal_eq60_with_contact_angles_as_unknowns(params, load):
    s = loaded(params, load)
    ms = modes(s, method="dense")
    sm = np.array([m.s for m in ms])
    low = sm[sm.imag / (2 * np.pi) < 250.0]
    assert low.size >= 12
    ref = eq60_eigenvalues(s)
    # two routes to the same eigenvalues (null space + Kgeo vs the full pencil): measured 3e-9
    # (published) and 6e-11 (two-point); 1e-6 as asked, far below any modelling change of Kgeo
    np.testing.assert_allclose(ref[: low.size], low, rtol=1e-6)


def test_loaded_modes_arnoldi_equals_dense():
    s = loaded(paper_wheel(), 3000.0)
    md = modes(s, method="dense")[:12]
    ma = modes(s, method="arnoldi", k=12)
    assert len(ma) == 12
    # ARPACK at tol 1e-13 vs LAPACK: measured 3e-9 relative; 1e-6 as asked
    np.testing.assert_allclose([m.s for m in ma], [m.s for m in md], rtol=1e-6)


def test_loaded_spectrum_is_pinned_modes_plus_free_antisymmetric_members():
    p = paper_wheel().undamped()
    f = np.array([m.f_hz for m in modes(loaded(p, 3000.0), method="dense")])
    f = f[f < 250.0]
    assert f.size == 12
    # DESIGN.md section 5 (quoted to 0.1 Hz): the pinned-contact modes, within 0.2 Hz
    for target in PINNED_HZ:
        assert np.min(np.abs(f - target)) < 0.2, target
    # the other six are the members with a radial node at the contact (w ~ sin n theta), which the
    # contact cannot hold: Eq. 10 raised slightly by Kgeo (stiffening: r'' < 0), by < 1 Hz here
    pinned = np.array([np.argmin(np.abs(f - t)) for t in PINNED_HZ])
    free = np.delete(f, pinned)
    d = free - eq10_hz(p, np.arange(1, 7))
    assert np.all(d >= -1e-9) and np.all(d < 1.0)


def test_loaded_frequencies_barely_move_with_load():
    p = paper_wheel().undamped()
    loads = [500.0, 1000.0, 3000.0, 6000.0]
    F = np.array([[m.f_hz for m in modes(loaded(p, L), method="dense")[:12]] for L in loads])
    shift = F[-1] - F[0]
    # measured over 500..6000 N (Hz): 0, 0, 0.057, 0, 0.169, 0, 0.305, 0, 0.424, 0, 0.508, 0 -- the
    # pinned modes do not move at all (1e-6 Hz: round-off), the free members rise through Kgeo ~ F
    assert np.all(np.diff(F, axis=0) >= -1e-6)  # Kgeo is positive semi-definite: never softer
    # DESIGN.md's "under 0.3 Hz over 0-6000 N" holds for the first six modes (< 125 Hz) only;
    # n = 4, 5, 6 free members move 0.30, 0.42, 0.51 Hz
    assert np.max(np.abs(shift[:6])) < 0.3
    assert np.max(np.abs(shift)) < 0.6
    # the pinned modes (odd positions) do not depend on the load
    assert np.max(np.abs(shift[1::2])) < 1e-6
