"""What a local defect does to a table of modes: first-order perturbation of the ring's split pairs.

Derivation (harmonic model, hub fixed, inextensible ring; v = a cos n theta + b sin n theta, w = -v').
A local change of the foundation over a stretch S of width w [rad], k -> k (1 - depth) there, adds to
the stiffness of the degenerate pair (a_n, b_n) the 2x2 block

    dK = -depth R [ k_r n^2 int_S (sin^2, -sin cos; -sin cos, cos^2) + k_v int_S (cos^2, sin cos; sin cos, sin^2) ]

(arguments n theta), with the pair's mass M_n = rho A (1 + n^2) pi R on both. Its trace is
-depth R (k_r n^2 + k_v) w and its eigenvalues split by depth R |k_r n^2 - k_v| |I(2n)|,
I(m) = int_S e^{i m theta} d theta, |I(2n)| = |sin(n w)| / n. Hence, to first order in depth:

* the MEAN of the pair's omega^2 moves by -depth (w / 2 pi) (k_r n^2 + k_v) / (rho A (1 + n^2)):
  exactly what a UNIFORM loss of the foundation by the angular mean depth w / 2 pi does (and likewise
  for EI and for the ring's mass: the trace of a local Gram block is the uniform one times the
  stretch's share of the circle). No table that shows one number per n that follows the pair's mean
  can see a local defect: the baseline's own k_r, k_v (EI, or all three for a mass) refit it away.
* the pair SPLITS by depth |k_r n^2 - k_v| |sin(n w)| / (n pi rho A (1 + n^2)) in omega^2: first
  order, and visible only when both modes of the pair are listed.
* the LOWEST mode (what a table of one row per harmonic lists) is mean - split / 2; for a narrow
  stretch (n w << 1) |sin(n w)| / n -> w and it is exactly a uniform loss of k_r by twice the mean
  depth with k_v unchanged (k_r n^2 > k_v): again invisible.
* what survives in the mean is second order: coupling to harmonics n +- p through I(n -+ p), size
  ~ depth^2 (the mean's departure from the uniform change, relative to the shift, halves with depth).

Checked here against the library's exact closed-form defect terms (mew.terms.fields: Gram integrals of
the basis, dense generalized eigenproblem; an independent route from the 2x2 algebra above). Measured
(README, docs/DECISIONS.md): a 30 deg foundation defect of depth 0.3 (n = 1 down 21 %) leaves, after
refitting k_r, k_v and EI to the lowest mode of each n = 1..6, a residual of 0.26 % rms (below the
tables' 1 % scatter); listing both modes of each pair leaves 7.2 % rms.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sl

from mew.params import paper_wheel
from mew.system import assemble

NS = np.arange(1, 7)
BASE = ("ring", "smeared_foundation")


def _pairs(p, physics) -> dict[int, np.ndarray]:
    """n -> the two lowest omega^2 [rad^2/s^2] labelled n (dominant harmonic by modal mass), n = 1..6."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = assemble(p, physics, harmonics=20, warn=False)
    w2, V = sl.eigh(s.mats.K, s.mats.M)
    h = s.basis.harmonics
    out: dict[int, list[float]] = {}
    for j in range(len(w2)):
        n = int(h[np.argmax(np.abs(V[:, j]) ** 2 * np.diag(s.mats.M))])
        out.setdefault(n, []).append(float(w2[j]))
    return {n: np.array(sorted(v)[:2]) for n, v in out.items() if 1 <= n <= 6}


P0 = paper_wheel(12)


@pytest.fixture(scope="module")
def base() -> dict[int, np.ndarray]:
    return _pairs(P0, BASE)


def _foundation(depth: float, width_deg: float) -> dict[int, np.ndarray]:
    return _pairs(replace(P0, kdef_depth=depth, kdef_width_deg=width_deg, kdef_center_deg=100.0),
                  (*BASE, "foundation_defect"))


def test_pair_mean_is_a_uniform_change_to_first_order(base):
    # the analytic first-order mean shift; its error relative to the shift must be O(depth): it halves
    # when depth halves (ratio 2 +- 10 %), and is small at depth 0.01 (<= 4 %: n = 1, whose
    # k_r + k_v nearly cancel, has the largest second-order share)
    wr = math.radians(30.0)
    rA = P0.rhoA
    pred = -wr / (2 * math.pi) * (P0.k_r * NS ** 2 + P0.k_v) / (rA * (1 + NS ** 2))
    rel = {}
    for depth in (0.02, 0.01):
        d = _foundation(depth, 30.0)
        exact = np.array([d[n].mean() - base[n].mean() for n in NS])
        rel[depth] = exact / (depth * pred) - 1.0
    assert np.all(np.abs(rel[0.01]) < 0.04), rel[0.01]
    big = np.abs(rel[0.01]) > 1e-3  # (n = 3's second order nearly cancels: 2e-4, its ratio is third order's)
    assert big.sum() >= 4
    ratio = rel[0.02][big] / rel[0.01][big]
    assert np.all((ratio > 1.8) & (ratio < 2.2)), ratio  # second-order remainder: depth^2


def test_pair_split_is_first_order_and_follows_the_2n_fourier_coefficient(base):
    # split in omega^2 = depth |k_r n^2 - k_v| |sin(n w)| / (n pi rho A (1 + n^2)); n = 1..5 at w = 30 deg
    # (sin(6 w) = 0: no first-order split at n = 6); 2 % at depth 0.01 (second order ~ 1 % there)
    wr = math.radians(30.0)
    n = NS[:5]
    pred = 0.01 * np.abs(P0.k_r * n ** 2 - P0.k_v) * np.abs(np.sin(n * wr)) / (n * math.pi * P0.rhoA * (1 + n ** 2))
    d = _foundation(0.01, 30.0)
    split = np.array([d[k][1] - d[k][0] for k in n])
    np.testing.assert_allclose(split, pred, rtol=0.02)
    # n = 6: the split is second order (quadruples when depth doubles, within 20 %)
    s6 = [(_foundation(dd, 30.0)[6][1] - _foundation(dd, 30.0)[6][0]) for dd in (0.02, 0.04)]
    assert 3.2 < s6[1] / s6[0] < 4.8


def test_narrow_defect_lowest_mode_is_a_uniform_k_r_loss(base):
    # a 4 deg stretch (n w <= 0.42 rad): the lowest mode of each n is the uniform model's with k_r lost by
    # twice the mean depth and k_v unchanged; 3 % of the shift (the sinc's departure (n w)^2 / 6 <= 3 %)
    depth, w = 0.02, 4.0
    eps = depth * w / 360.0
    d = _foundation(depth, w)
    u = _pairs(replace(P0, k_r=P0.k_r * (1 - 2 * eps)), BASE)
    for n in NS:
        shift = d[n][0] - base[n][0]
        assert abs(d[n][0] - u[n][0]) < 0.03 * abs(shift), (n, d[n][0], u[n][0], shift)


@pytest.mark.parametrize("kind", ["ring", "mass"])
def test_ei_and_mass_defects_mean_is_uniform_to_first_order(base, kind):
    # the same trace argument for a crack (EI) and a point mass: (mean - uniform) / shift halves with the size
    devs = []
    for size in (0.04, 0.02):
        if kind == "ring":
            d = _pairs(replace(P0, eidef_depth=size, eidef_width_deg=10.0, eidef_center_deg=50.0), (*BASE, "ring_defect"))
            u = _pairs(replace(P0, EI=P0.EI * (1 - size * 10.0 / 360.0)), BASE)
            ns = NS[1:]  # n = 1 has no bending energy
        else:
            m = 5 * size  # kg
            d = _pairs(replace(P0, mdef_mass=m, mdef_width_deg=0.0, mdef_center_deg=50.0), (*BASE, "mass_defect"))
            u = _pairs(replace(P0, rho=P0.rho * (1 + m / P0.ring_mass)), BASE)
            ns = NS
        devs.append(np.array([(d[n].mean() - u[n].mean()) / (d[n].mean() - base[n].mean()) for n in ns]))
    assert np.all(np.abs(devs[1]) < 0.02), devs[1]
    ratio = devs[0] / devs[1]
    assert np.all((ratio > 1.8) & (ratio < 2.2)), ratio
