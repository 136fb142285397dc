"""Physics of the spinning wheel (term ``rotation``): ring-fixed and ground-fixed frames, Eq. 13.

References are the closed forms derived in the docstring of mew/terms/rotation.py (re-derived in the
comments here); the smeared wheel is diagonal in n, so they are exact for the truncated model too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from mew.modes import eigenvalues, modes
from mew.params import paper_wheel
from mew.system import assemble, kmh_to_omega
from tests.physics_helpers import eq10_omega

PHYS = ["ring", "smeared_foundation", "rotation"]
SPEEDS = [30.0, 80.0, 150.0]
NS = np.arange(1, 9)


pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")


def ring_frame_closed_form(p, W, hoop):
    """(forward, backward) ring-frame frequencies [rad/s] of n = 1..8.

    Per harmonic, m a'' + g b' + k a = 0, m b'' - g a' + k b = 0 with m = rho A (1+n^2),
    g = -4 rho A n W, k = k_n - rho A W^2 (n^2+1) (+ rho A W^2 (n^2-1)^2 with hoop tension). A wave
    a = cos wt, b = s sin wt (s = +1 travels toward +theta, with the spin) needs k - m w^2 + s g w = 0:
    w = sqrt(k/m + (g/2m)^2) + s g/(2m), g/(2m) = -2 n W/(n^2+1): the forward wave is the lower one.
    """
    n = NS.astype(float)
    wn = eq10_omega(p, n)
    if hoop:
        r = np.sqrt(wn**2 + W**2 * n**2 * (n**2 - 1) ** 2 / (n**2 + 1) ** 2)
    else:
        r = np.sqrt(wn**2 + W**2 * (4 * n**2 / (n**2 + 1) ** 2 - 1))
    c = 2 * n * W / (n**2 + 1)
    return r - c, r + c


def pairs(ms, n):
    sel = sorted((m for m in ms if m.n == n), key=lambda m: m.f_hz)
    assert len(sel) == 2, f"n={n}: {len(sel)} modes"
    return sel


@pytest.mark.parametrize("hoop", [True, False])
@pytest.mark.parametrize("speed", SPEEDS)
def test_ring_and_ground_frame_frequencies(speed, hoop):
    p = paper_wheel().undamped()
    W = kmh_to_omega(speed, p.R)
    assert W == pytest.approx(speed / 3.6 / p.R, rel=1e-15)
    fwd, bwd = ring_frame_closed_form(p, W, hoop)
    mr = modes(assemble(p, PHYS, harmonics=10, omega=W, hoop_tension=hoop), method="dense")
    mg = modes(assemble(p, PHYS, harmonics=10, omega=W, hoop_tension=hoop, frame="ground"), method="dense")
    for i, n in enumerate(NS):
        lo, hi = pairs(mr, n)
        # closed form vs numerical eigenvalues of the same diagonal-in-n model: only round-off
        # (~1e-14) differs; 1e-8 relative leaves room and still catches a wrong factor in any term
        assert lo.f_hz * 2 * np.pi == pytest.approx(fwd[i], rel=1e-8)
        assert hi.f_hz * 2 * np.pi == pytest.approx(bwd[i], rel=1e-8)
        assert (lo.kind, hi.kind) == ("forward", "backward")
        # Bryan: split / (2 n W) = 2 / (n^2 + 1) in the ring frame (difference of ~1e3 rad/s numbers,
        # split >= 1.5 rad/s here: round-off in the ratio <= 1e-12)
        assert (hi.f_hz - lo.f_hz) * 2 * np.pi / (2 * n * W) == pytest.approx(2 / (n**2 + 1), rel=1e-8)
        # ground frame: an exact change of variables, q_ring = Rot(-n W t) q_ground, so a wave
        # travelling with the spin gains n W and one against it loses n W
        g = pairs(mg, n)
        ref = sorted([fwd[i] + n * W, bwd[i] - n * W])
        np.testing.assert_allclose([m.f_hz * 2 * np.pi for m in g], ref, rtol=1e-8)
        split_g = (g[1].f_hz - g[0].f_hz) * 2 * np.pi / (2 * n * W)
        assert split_g == pytest.approx((n**2 - 1) / (n**2 + 1), rel=1e-8, abs=1e-12)
        if n >= 2:
            assert (g[0].kind, g[1].kind) == ("backward", "forward")


@pytest.mark.parametrize("hoop", [True, False])
def test_damped_eigenvalues_map_by_n_omega_between_frames(hoop):
    """With foundation damping the ground frame has the circulatory tau_n = n W c_n (Eq. 25).

    An eigen-solution exp(s t) (a, b) of harmonic n in the ring frame with (a, b) ~ (1, -i s_dir)
    (circular, since every 2x2 block commutes with J) is v = Re[exp(s t - i s_dir n theta)]; with
    theta = theta_g - W t that is exp((s + i s_dir n W) t) in the ground frame: s_g = s + i s_dir n W,
    s_dir = -sign Im(conj(a) b). Damping does not change that (it is a change of variables).
    """
    p = paper_wheel()  # Table 4 damping
    assert p.damping()[0] > 0
    W = kmh_to_omega(80.0, p.R)
    H = 10
    sr = assemble(p, PHYS, harmonics=H, omega=W, hoop_tension=hoop)
    sg = assemble(p, PHYS, harmonics=H, omega=W, hoop_tension=hoop, frame="ground")
    lr, Vr = eigenvalues(sr, "dense")
    lg, Vg = eigenvalues(sg, "dense")
    harm = sr.basis.harmonics
    assert np.all(lr.real < 0)
    for n in range(1, H + 1):
        i, j = sr.basis.pair(n)
        in_n = [k for k in range(lr.size) if np.argmax(np.bincount(harm, np.abs(Vr[:, k]) ** 2)) == n]
        pred = []
        for k in in_n:
            a, b = Vr[i, k], Vr[j, k]
            s_dir = -np.sign(np.imag(np.conj(a) * b))
            assert s_dir != 0
            pred.append(lr[k] + 1j * s_dir * n * W)
        got = [lg[k] for k in range(lg.size) if np.argmax(np.bincount(harm, np.abs(Vg[:, k]) ** 2)) == n]
        assert len(pred) == len(got) == 4
        # pair them up by distance (n = 1 has equal ground-frame frequencies, different decay rates)
        pred, got = np.array(pred), np.array(got)
        rows, cols = linear_sum_assignment(np.abs(got[:, None] - pred[None, :]))
        got, pred = got[rows], pred[cols]
        # two independent eigen-solves of 2H x 2H damped gyroscopic-circulatory systems: round-off
        # ~1e-13 relative to |s|; 1e-7 as asked (the damping shift itself is ~3e-2 |s|)
        np.testing.assert_allclose(got, pred, rtol=1e-7, atol=0)


def test_eq13_read_in_rad_per_s_is_the_hoop_tension_ring_frame_result():
    p = paper_wheel().undamped()
    for speed in SPEEDS:
        W = kmh_to_omega(speed, p.R)
        mr = modes(assemble(p, PHYS, harmonics=10, omega=W, hoop_tension=True), method="dense")
        for n in range(2, 9):  # Eq. 13 is stated for n > 1
            wn = eq10_omega(p, n)
            c = 2 * W * n / (n**2 + 1)
            S = math.sqrt(W**2 * n**2 * (n**2 - 1) ** 2 / (n**2 + 1) ** 2 + wn**2)
            eq13 = sorted(abs(x) for x in (c + S, c - S))  # the +- roots, as positive frequencies
            got = [m.f_hz * 2 * np.pi for m in pairs(mr, n)]
            np.testing.assert_allclose(got, eq13, rtol=1e-8)
            # as printed (f_n in Hz next to W in rad/s) it is not the same thing: off by > 1 %
            Sh = math.sqrt(W**2 * n**2 * (n**2 - 1) ** 2 / (n**2 + 1) ** 2 + (wn / (2 * np.pi)) ** 2)
            printed = sorted(abs(x) for x in (c + Sh, c - Sh))
            assert abs(printed[1] / (got[1] / (2 * np.pi)) - 1) > 0.01
