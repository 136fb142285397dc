"""The block marching of the tension-only clasp forces (mew.diagnose.slack_march) is the step-by-step
recursion it replaced: the same slack steps and points, forces equal to round-off.

Tolerance 1e-10 of the largest clipped force: the two routes sum the same terms in another order
(a block's elongations through the dofs and an FFT convolution against a per-step modal product), so
they agree to a few 1e-14 (measured up to 1e-13 on a diagnosis's systems); a wrong block boundary,
a lost input term or a step off by one changes the force by its own size (1e-3 and more). Cases: a
hit that slackens nothing (the fast path of a null's candidate), one that slackens the hinges near
the hammer for a few ms (radial and tangential forces), and a runaway (the same error from both: with
the tangential share kept under slack points, since with the gate the same hit no longer runs away)."""

from __future__ import annotations

import numpy as np
import pytest

from mew.diagnose import slack as L
from mew.diagnose import slack_march as SM
from mew.errors import MewPhysicsError
from tests.slack_helpers import slack_case


def _both(system, hits, monkeypatch):
    fast = L.clipped_forces(system, hits, 0.0, "radial")
    with monkeypatch.context() as m:
        m.setattr(SM.Marcher, "march", lambda self, *a: SM.march_hit_stepwise(self, *a))
        ref = L.clipped_forces(system, hits, 0.0, "radial")
    return fast, ref


@pytest.mark.parametrize("share", [1.5, 0.7])
def test_block_marching_equals_stepwise(share, monkeypatch):
    system, hits = slack_case(share)
    (ang, c, d, dt), (ang_r, c_r, d_r, dt_r) = _both(system, hits, monkeypatch)
    assert dt == dt_r
    np.testing.assert_array_equal(ang, ang_r)
    if share > 1.0:  # pre-tension above every peak load: nothing slack
        assert ang.size == 0 and c.shape == (2, 0, c.shape[2])
        return
    assert ang.size > 0 and np.min(c_r) < 0.0
    np.testing.assert_array_equal(c < 0, c_r < 0)  # the same slack points at the same steps
    assert np.max(np.abs(c - c_r)) <= 1e-10 * np.max(np.abs(c_r))
    # the tangential share the slack points lose (k_v < 0: a force along v wherever a point is slack)
    assert np.any(d_r != 0.0) and np.all((d_r != 0.0) <= (c_r < 0))
    assert np.max(np.abs(d - d_r)) <= 1e-10 * np.max(np.abs(d_r))


def test_runaway_raises_on_both_routes(monkeypatch):
    # with the smeared k_v < 0 kept under slack points (the term before the tangential gate) this hit
    # runs away; with the gate (a slack hinge carries no tangential share either) it does not
    system, hits = slack_case(0.05, amp=-3e5)
    ang, c, d, dt = L.clipped_forces(system, hits, 0.0, "radial")
    assert ang.size > 0 and np.all(np.isfinite(c)) and np.any(d != 0.0)
    system, hits = slack_case(0.05, amp=-3e5)  # a fresh system: the marching tables are cached per system
    with monkeypatch.context() as m:
        m.setattr(L, "tangential_shares", lambda s: np.zeros(L.clasp_points(s)[0].size))
        with pytest.raises(MewPhysicsError, match="runs away"):
            L.clipped_forces(system, hits, 0.0, "radial")
        m.setattr(SM.Marcher, "march", lambda self, *a: SM.march_hit_stepwise(self, *a))
        system, hits = slack_case(0.05, amp=-3e5)
        with pytest.raises(MewPhysicsError, match="runs away"):
            L.clipped_forces(system, hits, 0.0, "radial")
