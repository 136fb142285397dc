"""fmu_src.switched: exact events of a switched pair of linear models, against closed forms.

The 1-DOF bouncing mass: a mass m dropped from height H onto a tread spring k (unilateral, no
damper), gravity g. Flight z'' = -g, contact z'' = -g - (k/m) z (z: height of the tread's free end,
up +, 0 at touch-down). Touch-down at sqrt(2H/g) with speed v1 = sqrt(2gH); the contact lasts
(2 pi + 2 phi) / w with w = sqrt(k/m), phi = atan2(-v1/w, m g/k); the flight after it is 2 v1 / g.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_src.switched import Mode, SwitchedPair, SwitchError, first_event

M, K, G, H = 10.0, 1.0e5, 9.81, 0.01
W = math.sqrt(K / M)
V1 = math.sqrt(2 * G * H)
T1 = math.sqrt(2 * H / G)
TAU = (2 * math.pi + 2 * math.atan2(-V1 / W, M * G / K)) / W
T2 = T1 + TAU
T3 = T2 + 2 * V1 / G


def bouncer(damping: float = 0.0) -> SwitchedPair:
    """Contact (mode 0, guard: tread force -k z - c v) and flight (mode 1) on x = [z, v, d], input
    u = [1] (gravity). d: compression of the released tread, relaxing as d' = -(k/c) d from its value
    at take-off (reset d := -z); flight holds while the free end is above the ground, k (d + z) > 0.
    Without a damper d = 0 (the flight guard is k z)."""
    B = np.array([[0.0], [-G], [0.0]])
    relax = -K / damping if damping > 0 else 0.0
    contact = Mode("contact", np.array([[0.0, 1.0, 0.0], [-K / M, -damping / M, 0.0], [0.0, 0.0, 0.0]]), B,
                   guard=np.array([-K, -damping, 0.0, 0.0]),
                   exit_reset=np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [-1.0 if damping > 0 else 0.0, 0, 0, 0]]))
    flight = Mode("flight", np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, relax]]), B,
                  guard=np.array([K, 0.0, K, 0.0]), exit_reset=np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 0, 0]]))
    return SwitchedPair((contact, flight), guard_tol=1e-9 * M * G)


def run(pair: SwitchedPair, h: float, t_end: float, x0=(H, 0.0, 0.0), mode: int = 1):
    x, armed, events = np.array(x0, dtype=float), True, []
    states = []
    for s in range(round(t_end / h)):
        r = pair.advance(x, np.array([1.0]), mode, armed, h)
        events += [(s * h + e.time, e.left, e.entered, e.kind) for e in r.events]
        x, mode, armed = r.x, r.mode, r.armed
        states.append(x)
    return events, np.array(states), mode


@pytest.mark.parametrize("h", [1e-3, 1e-4, 3.7e-3])
def test_event_times_match_the_closed_form(h):
    """Touch-down, take-off and the next touch-down within 1e-14 s of the closed form (the root is
    located to 1e-15 of a sub-step; 1e-14 s leaves room for the rounding of t = s h + tau)."""
    events, _, _ = run(bouncer(), h, 0.2)
    assert [(e[1], e[2]) for e in events[:3]] == [(1, 0), (0, 1), (1, 0)]
    for got, want in zip([e[0] for e in events[:3]], (T1, T2, T3)):
        assert abs(got - want) < 1e-14


def test_several_events_in_one_step():
    """A 0.2 s step holds touch-down, take-off and the second touch-down (and more): the end state
    equals the one of 2000 steps of 0.1 ms (same held input) to 1e-9 relative."""
    pair = bouncer()
    events, _, _ = run(pair, 0.2, 0.2)
    assert len(events) >= 3
    assert all(abs(a[0] - b) < 1e-12 for a, b in zip(events, (T1, T2, T3)))
    r_big = pair.advance(np.array([H, 0.0, 0.0]), np.array([1.0]), 1, True, 0.2)
    _, fine, mode = run(pair, 1e-4, 0.2)
    assert r_big.mode == mode
    scale = np.array([H, V1, H])
    assert np.max(np.abs(r_big.x - fine[-1]) / scale) < 1e-9


def test_step_size_independence_on_held_inputs():
    """1 ms and 0.1 ms steps of the damped bouncer (tread damper 50 N s/m) agree at every 1 ms
    sample to 1e-9 relative: the switched solution depends on the step only through the inputs."""
    pair = bouncer(damping=50.0)
    _, a, _ = run(pair, 1e-3, 0.3)
    _, b, _ = run(pair, 1e-4, 0.3)
    scale = np.array([H, V1, H])
    assert np.max(np.abs(a - b[9::10]) / scale) < 1e-9


def test_state_continuous_at_the_switch():
    """Over a 1e-9 s interval around the take-off, position and velocity move by O(1e-9 s * rate)
    only: no jump (no reset in this pair)."""
    pair = bouncer()
    r = pair.advance(np.array([H, 0.0, 0.0]), np.array([1.0]), 1, True, T2 - 0.5e-9)
    assert r.mode == 0
    r2 = pair.advance(r.x, np.array([1.0]), r.mode, r.armed, 1e-9)
    assert r2.mode == 1 and len(r2.events) == 1
    assert abs(r2.x[0] - r.x[0]) < 2e-9 * V1 and abs(r2.x[1] - r.x[1]) < 1e-9 * (K / M * 1e-3 + G)


def test_event_at_step_start_and_grazing_do_not_chatter():
    """A state resting exactly at z = 0 moving up (take-off at the step start) switches once; a
    trajectory that only touches the ground (apex at z = 0 from below in flight) does not switch."""
    pair = bouncer()
    r = pair.advance(np.array([0.0, 0.5, 0.0]), np.array([1.0]), 0, True, 1e-3)
    assert [e.kind for e in r.events] == ["start"] and r.mode == 1
    touch = [4.3e-4 ** 2 + 1e-18, -8.6e-4, 1.0]  # p(s) = (s - 0.43 ms)^2 + 1e-18 only grazes 0: no event
    assert first_event(touch, 1e-3, armed=True, tol=1e-9) == (None, True)
    dip = [0.9e-12, -2e-6, 1.0]  # p dips below 0 between roots at 0.68 and 1.32 us: the first is the event
    s, _ = first_event(dip, 1e-3, armed=True, tol=0.0)
    roots = np.sort(np.roots(dip[::-1]).real)
    assert s is not None and abs(s - roots[0]) < 1e-17


def test_too_many_events_is_an_error():
    """An oscillator switched at every zero crossing (both modes the same 1 kHz oscillator) has 200
    events in a 0.1 s step: beyond max_events it raises SwitchError instead of running on."""
    w = 2 * math.pi * 1000.0
    A = np.array([[0.0, 1.0], [-w * w, 0.0]])
    B = np.zeros((2, 1))
    pair = SwitchedPair((Mode("up", A, B, guard=np.array([1.0, 0.0, 0.0])),
                         Mode("down", A, B, guard=np.array([-1.0, 0.0, 0.0]))), guard_tol=0.0, max_events=64)
    r = pair.advance(np.array([1.0, 0.0]), np.array([0.0]), 0, True, 1.05e-3)
    assert [round(e.time * 4000) for e in r.events] == [1, 3]  # crossings at 1/4 and 3/4 of the period
    with pytest.raises(SwitchError):
        pair.advance(np.array([1.0, 0.0]), np.array([0.0]), 0, True, 0.1)


def test_definition_rebuilds_the_same_stepping():
    """definition() holds everything the stepping depends on: a pair rebuilt from it steps the
    bouncer identically (bit for bit), events included."""
    pair = bouncer(damping=50.0)
    d = pair.definition()
    modes = tuple(Mode(md["name"], md["A"], md["B"], md["guard"], md["exit_reset"]) for md in d["modes"])
    twin = SwitchedPair(modes, guard_tol=d["guard_tol"], substep_max=d["substep_max"], max_events=d["max_events"])
    a = pair.advance(np.array([H, 0.0, 0.0]), np.array([1.0]), 1, True, 0.2)
    b = twin.advance(np.array([H, 0.0, 0.0]), np.array([1.0]), 1, True, 0.2)
    assert a.events == b.events and len(a.events) >= 3
    np.testing.assert_array_equal(a.x, b.x)


def test_one_model_pair_advance_sign_equals_the_searched_step():
    """A pair of ONE model (a damped oscillator, 10 Hz, driven at 13 Hz, guard: its position) with opposite
    guards, as the pinned/bilateral wheel: advance_sign (no event search, the mode from the end-of-step sign
    of the guard) gives the searched advance's state to 1e-12 relative (a step split at a located instant
    only rounds differently) and the same mode after every step, at 2.3 ms steps (single sign changes inside
    steps) and 50 ms steps (longer than half a period: the sign changes and changes back inside one step);
    a pair with resets or different models is refused."""
    wn, zeta = 2 * math.pi * 10.0, 0.02
    A = np.array([[0.0, 1.0], [-wn ** 2, -2 * zeta * wn]])
    B = np.array([[0.0], [1.0]])
    g = np.array([1.0, 0.0, 0.0])
    pair = SwitchedPair((Mode("up", A, B, g), Mode("down", A, B, -g)), guard_tol=1e-12,
                        outputs=(np.array([[1.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]])))
    assert pair.one_model and not bouncer().one_model
    x, mode, armed, t = np.array([1e-3, 0.0]), 0, True, 0.0
    changes = twice = 0
    for h, n in ((2.3e-3, 400), (0.05, 40)):
        for _ in range(n):
            u = np.array([50.0 * math.sin(2 * math.pi * 13.0 * t)])
            r = pair.advance(x, u, mode, armed, h)
            q = pair.advance_sign(x, u, mode, h)
            assert np.abs(q.x - r.x).max() <= 1e-12 * np.abs(r.x).max(), (h, t)
            assert q.mode == r.mode and q.y[0] == q.x[0] and not q.events, (h, t)
            assert (q.mode == 1) == (q.x[0] < 0.0), (h, t)  # the end-of-step sign of the guard
            changes += r.mode != mode
            twice += len(r.events) >= 2 and r.mode == mode
            x, mode, armed, t = r.x, r.mode, r.armed, t + h
    assert changes >= 20 and twice >= 1, (changes, twice)  # measured 50 and 2: sign changes, also twice in a step
    with pytest.raises(ValueError, match="one_model"):
        bouncer().advance_sign(np.array([H, 0.0, 0.0]), np.array([1.0]), 1, 1e-3)
