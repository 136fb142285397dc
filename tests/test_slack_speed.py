"""The slack candidate's faster arithmetic is the same arithmetic (issue 11 point 7, DECISIONS 80).

- The conjugate-pair marching (mew.diagnose.slack_march.conjugate_half: a real system's mode pairs
  marched as their upper member with the row doubled) gives the full marching's clipped forces:
  the same slack steps and points, forces to 1e-10 of the largest (the tolerance of
  test_slack_march.py, for the same reason: the same terms summed in another order, measured ~1e-15
  on this mild case; a dropped mode, an undoubled row or a wrong partner changes the force by its own
  size). Long slack spells amplify round-off (measured 1e-11 .. 2e-6 relative after 4000-5500 slack
  steps of a null's low-pre-tension starts, for the block marching against the stepwise loop as
  well), so the strict comparison is made on the short spell.
- The pairing is checked, not assumed: a complex matrix (hysteretic damping) or inputs that are not
  conjugate give None (every mode marched).
- A run's hits marched together (Marcher.march_many: their slack steps taken as one product over
  the hits) give the step-by-step loop's forces hit by hit.
- The correction's windowed DFT (slack_march.fine_dft: one table of exponentials, shifted per chunk
  by a phase, as a real product on its (re, im) pairs) equals the rows computed afresh to 1e-12
  relative (2 ulp per exponential, the same products in another blocking; a wrong phase or chunk
  offset is an O(1) error).
"""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from mew.diagnose import slack as L
from mew.diagnose import slack_march as SM
from tests.slack_helpers import slack_case


def test_conjugate_pair_marching_equals_every_mode(monkeypatch):
    made: list = []

    def recorded(*a, **k):
        made.append(SM.Marcher(*a, **k))
        return made[-1]

    system, hits = slack_case(0.7)
    with monkeypatch.context() as mp:
        mp.setattr(L, "Marcher", recorded)
        ang, c, d, dt = L.clipped_forces(system, hits, 0.0, "radial")
    system, hits = slack_case(0.7)  # a fresh system: the marching tables are cached per system
    with monkeypatch.context() as mp:
        mp.setattr(L, "Marcher", partial(SM.Marcher, halve=False))
        ang_r, c_r, d_r, dt_r = L.clipped_forces(system, hits, 0.0, "radial")
    assert made and all(m.halved for m in made)  # the case is paired (a real system)
    np.testing.assert_array_equal(ang, ang_r)
    assert ang.size > 0 and np.min(c_r) < 0.0
    np.testing.assert_array_equal(c < 0, c_r < 0)
    assert np.max(np.abs(c - c_r)) <= 1e-10 * np.max(np.abs(c_r))
    assert np.any(d_r != 0.0)
    assert np.max(np.abs(d - d_r)) <= 1e-10 * np.max(np.abs(d_r))


def _first_order(A: np.ndarray, b: np.ndarray):
    lam, V = np.linalg.eig(A)
    return lam, V[: A.shape[0] // 2], np.linalg.solve(V, b)


def test_pairing_is_checked():
    rng = np.random.default_rng(3)
    n = 4
    K = rng.normal(size=(n, n))
    K = K @ K.T + n * np.eye(n)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -0.1 * np.eye(n)]])
    b = rng.normal(size=(2 * n, 3))
    lam, Vq, inp = _first_order(A, b)
    keep, w = SM.conjugate_half(lam, Vq, inp)
    assert keep.size == n and np.all(w == 2.0)  # underdamped: n pairs, each marched once
    # the doubled upper rows give the full real response of a real input
    y = inp[:, 0] * np.exp(lam * 0.3)
    full = np.real(Vq @ y)
    half = np.real((Vq[:, keep] * w) @ y[keep])
    assert np.max(np.abs(half - full)) <= 1e-12 * np.max(np.abs(full))
    # modes in another order (the partner found by eigenvalue and conjugate row): the same response
    perm = rng.permutation(2 * n)
    keep_p, w_p = SM.conjugate_half(lam[perm], Vq[:, perm], inp[perm])
    half_p = np.real((Vq[:, perm][:, keep_p] * w_p) @ y[perm][keep_p])
    assert np.max(np.abs(half_p - full)) <= 1e-12 * np.max(np.abs(full))
    # a complex stiffness (hysteretic damping): the modes do not pair
    Ac = A.astype(complex)
    Ac[n:, :n] = -K * (1 + 0.02j)
    assert SM.conjugate_half(*_first_order(Ac, b)) is None
    # inputs that are not conjugate (a complex force) are refused too
    assert SM.conjugate_half(lam, Vq, inp * (1 + 1e-6j)) is None


@pytest.mark.parametrize("lo, n", [(0, 900), (1234, 2 * SM.DFT_ROWS_MAX + 77)])
def test_windowed_dft_as_real_product(lo, n):
    # a spell inside the table and one three tables long, from a late start
    system, hits = slack_case(0.7)
    rng = np.random.default_rng(1)
    X = rng.normal(size=(5, n))
    dt = 1.0 / (16 * hits.fs)
    freq = np.linspace(5.0, 400.0, 60)
    ref = X @ np.exp(-2j * np.pi * np.outer((lo + np.arange(n)) * dt, freq))  # the rows computed afresh
    got = SM.fine_dft(hits, X, freq, dt, lo)
    assert np.max(np.abs(got - ref)) <= 1e-12 * np.max(np.abs(ref))
    short = SM.fine_dft_rows(hits, 0, freq, dt, lo, lo + min(n, 900))
    np.testing.assert_allclose(SM.fine_dft(hits, X[:, :min(n, 900)], freq, dt, lo), X[:, :min(n, 900)] @ short,
                               rtol=0, atol=1e-12 * np.max(np.abs(ref)))


@pytest.mark.parametrize("share, tol", [(0.6, 1e-10), (0.4, 1e-5)])
def test_hits_stepped_together_equal_each_alone(share, tol, monkeypatch):
    # two hits slack over the same steps (lockstep, Marcher.march_many) and a third that slackens
    # nothing, against the step-by-step reference loop hit by hit. 0.6: spells of 290 and 141 slack
    # steps, tolerance as above (measured 1e-13). 0.4: spells of 2401 and 3286 steps, where the
    # switching amplifies round-off: main's own block marching differs from the stepwise loop by
    # 6.5e-8 of the largest force there (measured), this route by the same; 1e-5 still fails a wrong
    # term (its own size, >= 1e-3)
    system, hits = slack_case(share)
    f = hits.force[0]
    hits = L.HitForces(np.stack([f, 0.9 * np.roll(f, 3), 0.01 * f]), hits.fs)
    ang, c, d, dt = L.clipped_forces(system, hits, 0.0, "radial")
    system, _ = slack_case(share)
    with monkeypatch.context() as mp:
        mp.setattr(SM.Marcher, "march", lambda self, *a: SM.march_hit_stepwise(self, *a))
        ang_r, c_r, d_r, _ = L.clipped_forces(system, hits, 0.0, "radial")
    np.testing.assert_array_equal(ang, ang_r)
    slack_steps = (c_r < 0).any(axis=1).sum(axis=1)
    assert slack_steps[0] > 100 and slack_steps[1] > 100 and slack_steps[2] == 0
    np.testing.assert_array_equal(c < 0, c_r < 0)
    assert np.max(np.abs(c - c_r)) <= tol * np.max(np.abs(c_r))
    assert np.max(np.abs(d - d_r)) <= tol * np.max(np.abs(d_r))


def test_pull_bounds_the_elongations_of_a_taut_run():
    # the largest pull -kr x / T0 the marching reports (mew.diagnose.slack.linear_run's measure) is an
    # upper bound of the step-by-step loop's own elongations, below 1 where nothing slackens, and
    # infinite once a point was slack
    for share, taut in ((1.5, True), (0.7, False)):
        system, hits = slack_case(share)
        ang, c, d, dt = L.clipped_forces(system, hits, 0.0, "radial")
        m = L._marcher(system, 0.0, "radial", dt)[1]
        if not taut:
            assert ang.size > 0 and not L.linear_run(system, _Run(hits))
            continue
        fine = SM.fine_forces(hits, L.SLACK_SUBSTEPS)
        true = 0.0
        for k in range(fine.shape[0]):
            Fu = fine[k]
            ipk = int(np.argmax(np.abs(Fu)))
            start = max(0, ipk - L.SLACK_LEAD_SAMPLES * L.SLACK_SUBSTEPS)
            y = np.zeros(m.E.size, dtype=complex)
            for i in range(start, min(Fu.size, start + int(round(L.SLACK_QUIET_S / dt)) + ipk - start + 2)):
                true = max(true, float(np.max(-m.kr * np.real(m.Cp @ y))) / m.t0)
                y = m.E * y + m.Gam * (m.bF * Fu[i])
        got = L._pulls(system)[(id(hits), 0.0, "radial", dt)][1]
        assert ang.size == 0 and 0.3 < true <= got * (1 + 1e-12) and got < 1.0
        assert L.linear_run(system, _Run(hits)) == (got <= L.LINEAR_PULL)


class _Run:
    """The parts of a run linear_run reads."""

    def __init__(self, hits) -> None:
        self.hits, self.exc_angle_deg, self.exc_direction = hits, 0.0, "radial"
