"""Physics of the hinges as N springs at their own angles (``discrete_hinges``) and tension-only
(``slack_hinges``): the symmetry rules of the split, the radial-node member, the smeared limit, the
taut/slack state under load and the nonlinear force law.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla

from mew.errors import MewPhysicsError
from mew.linear import PointForce, PointResponse, point_rows
from mew.modes import modes
from mew.params import paper_wheel
from mew.simulate import hammer_hit, simulate, simulate_nonlinear
from mew.system import assemble
from mew.terms.hinges import hinge_constants, hinge_forces, hinge_tensions

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")


def bare_ring_hz(p, n):
    """EI only: omega^2 = EI n^2 (n^2-1)^2 / (R^4 rho A (1+n^2))."""
    return np.sqrt(p.EI * n**2 * (n**2 - 1) ** 2 / (p.R**4 * p.rhoA * (1 + n**2))) / (2 * np.pi)


def radial_only(N, width=0.0, kv=0.0):
    # k_v = 0: radial-only hinges (WheelParams needs k_r > 0; k_v may be 0). With the published
    # k_v < 0 at N = 6 or 9 the discrete wheel is unstable (n = 1 softens below zero through its
    # coupling to N -+ 1), so the symmetry tests use k_v >= 0.
    return replace(paper_wheel().undamped(), hinges=N, hinge_width_deg=width, k_v=kv)


@pytest.mark.parametrize("width", [0.0, 5.0])
@pytest.mark.parametrize("N", [6, 9, 12])
@pytest.mark.parametrize("kv", [0.0, 5.0e6])
def test_pair_splits_exactly_when_N_divides_2n(N, width, kv):
    """Hinges at theta_j = 2 pi j / N couple harmonics n, p only when n +- p is a multiple of N, and the
    wheel is symmetric about theta = 0, so within each class {p = +-n mod N} the a- (w ~ sin) and b-
    (w ~ cos) coordinates decouple. For 2n != 0 mod N the two blocks are congruent (a degenerate
    pair, a 2-D representation of the dihedral group); for N | 2n they are not (1-D ones): a split.
    The split is measured member by member inside the class, so coupling shifts do not enter.
    """
    H = 30
    s = assemble(radial_only(N, width, kv), ["ring", "discrete_hinges"], harmonics=H)
    K, M, b = np.real(s.K), s.M, s.basis
    harm = b.harmonics
    # coupling rule: K[i, j] = 0 unless harm_i +- harm_j = 0 mod N (and a-b blocks zero)
    scale = np.abs(K).max()
    ok = ((harm[:, None] - harm[None, :]) % N == 0) | ((harm[:, None] + harm[None, :]) % N == 0)
    same_kind = b.is_cos[:, None] == b.is_cos[None, :]
    # round-off of the quadrature sums: ~1e-16 * scale; 1e-12 flags any leak between classes
    assert np.abs(K[~(ok & same_kind)]).max() <= 1e-12 * scale
    assert np.abs(K[ok & same_kind & (harm[:, None] != harm[None, :])]).max() > 1e-6 * scale
    a_idx = {int(n): b.pair(int(n))[0] for n in range(1, H + 1)}
    b_idx = {int(n): b.pair(int(n))[1] for n in range(1, H + 1)}
    for n in range(1, 13):
        cls = [p for p in range(1, H + 1) if (p - n) % N == 0 or (p + n) % N == 0]
        j = cls.index(n)  # class members are ordered by harmonic (and by frequency)
        fa = np.sqrt(
            sla.eigh(
                K[np.ix_([a_idx[p] for p in cls], [a_idx[p] for p in cls])],
                M[np.ix_([a_idx[p] for p in cls], [a_idx[p] for p in cls])],
                eigvals_only=True,
            )
        )
        fb = np.sqrt(
            sla.eigh(
                K[np.ix_([b_idx[p] for p in cls], [b_idx[p] for p in cls])],
                M[np.ix_([b_idx[p] for p in cls], [b_idx[p] for p in cls])],
                eigvals_only=True,
            )
        )
        split = abs(fa[j] - fb[j]) / fa[j]
        if (2 * n) % N == 0:
            # measured: 0.024 (N = 12, n = 12) .. 3.0 (N = 6, n = 3); 1e-6 as asked
            assert split > 1e-6, (N, n, split)
        else:
            # exact degeneracy up to the eigen-solver's round-off (~1e-15)
            assert split < 1e-9, (N, n, split)
    # the product's own modes are the union of the class spectra
    f = np.array([m.f_hz for m in modes(s, method="dense")])
    lam = sla.eigh(K, M, eigvals_only=True)
    np.testing.assert_allclose(f, np.sqrt(lam) / (2 * np.pi), rtol=1e-9)


@pytest.mark.parametrize("N", [6, 9, 12])
def test_radial_node_member_is_the_bare_ring(N):
    # point hinges, radial only: for N | 2n the member w ~ sin n theta vanishes at every hinge
    # (sin(2 pi n j / N) = 0), and so does every harmonic it couples to: it is the bare ring
    p = radial_only(N)
    s = assemble(p, ["ring", "discrete_hinges"], harmonics=30)
    ms = modes(s, method="dense")
    th = s.context().hinge_angles()
    pw_h = s.basis.shapes(th)[1]
    pw_ring = s.basis.shapes(np.linspace(0, 2 * np.pi, 360, endpoint=False))[1]
    for n in [n for n in range(1, 13) if (2 * n) % N == 0]:
        ref = bare_ring_hz(p, n)
        m = min(ms, key=lambda m: abs(m.f_hz - ref))
        # the hinges do no work on that mode: only round-off separates it from the bare ring
        assert m.f_hz == pytest.approx(ref, rel=1e-9)
        assert m.n == n
        assert np.max(np.abs(pw_h @ m.shape)) <= 1e-9 * np.max(np.abs(pw_ring @ m.shape))
        # its partner (radial antinodes at the hinges) is stiffer
        partner = [x for x in ms if x.n == n and x is not m]
        assert len(partner) == 1 and partner[0].f_hz > ref * (1 + 1e-3)


def test_discrete_hinges_tend_to_the_smeared_foundation():
    # the same smeared k_r, k_v (WheelParams(hinges=N) with k unchanged) carried by N = 12..96 hinges;
    # harmonics N + 20 keep the first coupling (p = N -+ n) of the low modes
    p0 = paper_wheel().undamped()
    diffs = []
    for N in (12, 24, 48, 96):
        p = replace(p0, hinges=N)
        H = N + 20
        fs = [
            m.f_hz
            for m in modes(assemble(p, ["ring", "smeared_foundation"], harmonics=H), method="dense")[:6]
        ]
        fd = [
            m.f_hz for m in modes(assemble(p, ["ring", "discrete_hinges"], harmonics=H), method="dense")[:6]
        ]
        diffs.append(float(np.max(np.abs(np.array(fd) / np.array(fs) - 1))))
    # measured: 0.255, 0.0126, 7.6e-4, 4.7e-5 (n = 1 worst): falls as N^-4 (ratio ~16 per doubling)
    assert all(b < a / 8 for a, b in zip(diffs, diffs[1:])), diffs
    assert diffs[2] < 1e-3 and diffs[3] < 1e-4, diffs


# --- slack hinges -----------------------------------------------------------------------------------


@pytest.mark.parametrize("kv", [paper_wheel().k_v, 2.0e6])
def test_all_taut_slack_hinges_equal_discrete_hinges(kv):
    p = replace(paper_wheel(), k_v=kv, hinge_width_deg=4.0)
    a = assemble(p, ["ring", "slack_hinges"], harmonics=30)
    d = assemble(p, ["ring", "discrete_hinges"], harmonics=30)
    # the same code path with every hinge taut: identical to round-off (1e-12 relative)
    for x, y in ((a.M, d.M), (a.C, d.C), (np.real(a.K), np.real(d.K))):
        assert np.abs(x - y).max() <= 1e-12 * np.abs(y).max()
    assert not np.any(a.mats.f0)  # the rest state is an equilibrium: no static force when all taut
    fa = [m.s for m in modes(a, method="dense")]
    fd = [m.s for m in modes(d, method="dense")]
    np.testing.assert_allclose(fa, fd, rtol=1e-12)


def loaded(p, physics, load=3000.0, H=40):
    return assemble(p, ["ring", physics, "ground_contact"], frame="ground", load_n=load, harmonics=H)


def test_low_pretension_hinges_near_contact_go_slack_and_soften_the_loaded_wheel():
    # radial-only tension links (k_v = 0): see test_published_kv_has_no_slack_state for k_v < 0
    p = replace(paper_wheel().undamped(), k_v=0.0)
    taut = loaded(p, "discrete_hinges")
    f_taut = np.array([m.f_hz for m in modes(taut, method="dense")[:10]])
    low = loaded(replace(p, hinge_pretension=100.0), "slack_hinges")
    c = low.contact
    th = np.rad2deg(low.context().hinge_angles())
    # measured: hinges at 0 and +-30 deg slack, all others taut
    assert not c.taut[0]
    np.testing.assert_array_equal(np.flatnonzero(~c.taut), [0, 1, 11])
    np.testing.assert_allclose(th[[0, 1, 11]], [0.0, 30.0, 330.0], atol=1e-12)
    # consistent with the tension-only law: taut ones pulled (T > 0), slack ones would be pushed
    T = hinge_tensions(low.context(), c.q)
    assert np.all(T[c.taut] > 0) and np.all(T[~c.taut] <= 0)
    f_low = np.array([m.f_hz for m in modes(low, method="dense")[:10]])
    # fewer springs: the loaded frequencies drop (measured 80.7 -> 42.3, 85.6 -> 65.1, ...,
    # 120.2 -> 115.3 Hz for the first six). Removing springs alone can only lower every sorted
    # eigenvalue; the static state (hence Kgeo) differs too, which moves the 10th up by 0.008 Hz.
    assert np.all(f_low[:6] < 0.99 * f_taut[:6])
    assert np.all(f_low <= f_taut * (1 + 1e-3))
    assert f_low[0] < 0.6 * f_taut[0]
    # the slack hinges' lost pull (+T0 outward) and missing springs let the bottom rise more
    assert c.depth < taut.contact.depth
    # a large pretension keeps every hinge taut: then it is discrete_hinges exactly
    high = loaded(replace(p, hinge_pretension=1e6), "slack_hinges")
    assert high.contact.taut.all()
    np.testing.assert_allclose(
        [m.s for m in modes(high, method="dense")[:10]],
        [m.s for m in modes(taut, method="dense")[:10]],
        rtol=1e-12,
    )


def test_published_kv_has_no_slack_state():
    # With the published k_v < 0 (kept smeared) one slack hinge makes the ring's static stiffness
    # indefinite (its n = 1 stiffness pi R (k_r + k_v) is below one hinge's radial stiffness): no
    # taut/slack state obeys the tension-only law, and mew refuses instead of returning one.
    p = replace(paper_wheel().undamped(), hinge_pretension=100.0)
    with pytest.raises(MewPhysicsError, match="no taut/slack state"):
        loaded(p, "slack_hinges")


def hinge_matrices(p, H):
    """Point-hinge stiffness and damping built by hand from the shape functions."""
    s = assemble(p, ["ring", "slack_hinges"], harmonics=H)
    kr, kv, cr, cv = hinge_constants(s.context())
    pv, pw = s.basis.shapes(s.context().hinge_angles(), absolute=False)
    Kh = kr * pw.T @ pw + kv * pv.T @ pv
    Ch = cr * pw.T @ pw + cv * pv.T @ pv
    return s, Kh, Ch, pv, pw


def test_hinge_force_law_is_linear_while_taut_and_zero_for_a_pushed_in_hinge():
    p = replace(paper_wheel(), k_v=2.0e6, c_r=400.0, c_v=150.0, hinge_pretension=2000.0)
    H = 14  # >= N: the hinges' rest pull loads harmonics N, 2N (a rest-state error would show)
    s, Kh, Ch, pv, pw = hinge_matrices(p, H)
    kr = hinge_constants(s.context())[0]
    rng = np.random.default_rng(1)
    # small motion: every hinge stretched by << T0/kappa_r = 0.4 mm
    q = rng.normal(size=s.size) * 1e-7
    qd = rng.normal(size=s.size) * 1e-5
    assert np.all(hinge_tensions(s.context(), q) > 0)
    f = hinge_forces(s.context(), q, qd)
    # relative to the rest state the taut law is the linear spring-dashpot: round-off only
    ref = -(Kh @ q + Ch @ qd)
    assert np.abs(f - ref).max() <= 1e-12 * np.abs(ref).max()
    assert np.abs(hinge_forces(s.context(), np.zeros(s.size), np.zeros(s.size))).max() == 0.0
    # push the ring up by Z = 3 T0 / kappa_r relative to the hub (b1 = Z: w = -Z cos theta): the
    # hinges within 70 deg of the bottom are pushed in beyond their pre-tension and go slack
    Z = 3 * p.hinge_pretension / kr
    q = np.zeros(s.size)
    q[s.basis.pair(1)[1]] = Z
    T = hinge_tensions(s.context(), q)
    slack = T <= 0
    np.testing.assert_array_equal(np.flatnonzero(slack), [0, 1, 2, 10, 11])
    f = hinge_forces(s.context(), q, np.zeros(s.size))
    # absolute hinge force = relative force + the rest pull -T0 pw of every hinge; a slack hinge's
    # absolute force is zero, a taut one's -T pw - kappa_v v pv
    absolute = f - p.hinge_pretension * pw.sum(axis=0)
    kv = hinge_constants(s.context())[1]
    taut_only = sum(-(T[j] * pw[j] + kv * (pv[j] @ q) * pv[j]) for j in np.flatnonzero(~slack))
    assert np.abs(absolute - taut_only).max() <= 1e-9 * np.abs(taut_only).max()


def test_small_hit_nonlinear_simulation_equals_linear():
    # 6 point hinges (the nonlinear force law is a Python loop over hinges: keep it short)
    p = replace(paper_wheel(), k_v=2.0e6, c_r=500.0, c_v=200.0, hinge_pretension=2000.0, hinges=6)
    H = 8  # >= N
    sl = assemble(p, ["ring", "slack_hinges"], harmonics=H)
    dl = assemble(p, ["ring", "discrete_hinges"], harmonics=H)
    hit = hammer_hit(10.0, 1e-3, 0.0)
    t = np.linspace(0.0, 0.02, 81)
    rows = point_rows(sl, 0.0, "radial")[:, None]
    q = simulate_nonlinear(sl, t, rows, lambda tt: [hit(tt)], rtol=1e-9, atol=1e-15)
    T = np.array([hinge_tensions(sl.context(), q[:, k]) for k in range(t.size)])
    assert T.min() > 0.9 * p.hinge_pretension  # stays taut: the linear model must hold
    angles = [0.0, 45.0, 90.0, 180.0]
    y = simulate(
        dl,
        t,
        [PointForce(0.0)],
        [PointResponse(a, "radial", "displacement") for a in angles],
        lambda tt: [hit(tt)],
    )
    yn = sl.basis.shapes(np.deg2rad(angles))[1] @ q
    # two integrators (LSODA at rtol 1e-9, DOP853 at 1e-10) on the same linear dynamics: measured
    # 5.5e-9 of the peak; 1e-6 leaves integrator headroom and still catches any force-law error
    assert np.abs(yn - y).max() <= 1e-6 * np.abs(y).max()
