"""The discrete-hinge wheel's switched stepping (fmu_src/rolling_pair.py): phase-grid step maps, road
chain, contact events inside the step.

References that share nothing with the stepping but the LPV model itself: solve_ivp (DOP853, rtol
1e-11) of z' = Z(psi(t)) z, with its own event location (dense output) and the same switching rules
(exit resets, road chain zeroed at every communication point); and, for the interpolation, the cell
model recomputed from the very start phase (no interpolation).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmu_src.rolling_pair import RollingSwitchedPair, lpv_modes
from mew.params import paper_wheel
from mew.rolling import rolling_wheel

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")
OUT = ("hub_z", "hub_v", "hub_a", "contact_force", "w_0", "w_90", "w_180", "w_270")
FS = 1000.0  # static F_susp of the test (any value: F_hub = FS - F_susp)
H = 1e-3


@pytest.fixture(scope="module")
def uni() -> tuple:
    """12 published hinges at 40 km/h, tread 1e7 N/m and 2 kN s/m, small basis (20 harmonics, 6 modes)."""
    w = rolling_wheel(paper_wheel(12), 3000.0, 40.0, n_modes=6, harmonics=20, tread_stiffness=1e7,
                      tread_damping=2e3)
    modes, nx, bil = lpv_modes(w, FS, OUT, 2e3)
    assert not bil
    pr = RollingSwitchedPair(modes, w.psi_nodes, w.pitch, w.omega, nx, 3e-6, 192)
    pr.plan(H)
    return w, modes, nx, pr


def road(k: int, pull: float, t_on: float, t_off: float, a: float = 2e-3) -> np.ndarray:
    """u at step k: a 15 Hz road of amplitude a [m] (height, rate, acceleration at the step start) and an
    upward hub force ``pull`` [N] between t_on and t_off [s]."""
    t = k * H
    om = 2 * np.pi * 15
    f = FS - (pull if t_on <= t < t_off else 0.0)
    return np.array([f, a * np.sin(om * t), a * om * np.cos(om * t), -a * om * om * np.sin(om * t), 1.0])


def reference(pr, modes, nx, X0, u_of, n_steps, tol):
    """solve_ivp of the switched LPV system with events: per step the road chain restarts, a guard
    already < -tol with the new inputs switches at once, a crossing (direction -1) switches inside."""
    z = np.concatenate([X0, u_of(0)])
    mode, events, states = 0, [], []
    for k in range(n_steps):
        z[nx:] = u_of(k)
        z[nx - 2 : nx] = 0.0
        ta, t1 = k * H, (k + 1) * H
        if pr.guard_at(mode, ta) @ z < -tol:
            z[:nx] = modes[mode].reset @ z
            events.append((ta, mode))
            mode = 1 - mode
        while True:
            def ev(t, y, m=mode):
                return pr.guard_at(m, t) @ y
            ev.terminal, ev.direction = True, -1
            sol = solve_ivp(lambda t, y, m=mode: pr.Z_at(m, t) @ y, (ta, t1), z, method="DOP853", rtol=1e-11,
                            atol=1e-14, events=ev)
            if sol.status == 1 and sol.t_events[0][0] - ta > 1e-9:
                ta = float(sol.t_events[0][0])
                z = sol.y_events[0][0].copy()
                z[:nx] = modes[mode].reset @ z
                events.append((ta, mode))
                mode = 1 - mode
            else:
                z = sol.y[:, -1].copy()
                break
        states.append((z[:nx].copy(), mode))
    return events, states


def stepped(pr, X0, u_of, n_steps):
    x, mode, armed = np.append(X0, 0.0), 0, True
    events, states = [], []
    for k in range(n_steps):
        u = u_of(k)
        x = x.copy()
        x[pr.nx - 2 : pr.nx] = 0.0  # the road inputs were set: the chain restarts
        x, mode, armed = pr.instant(x, u, mode, armed)
        r = pr.advance(x, u, mode, armed, H)
        events += [(k * H + e.time, e.left) for e in r.events]
        x, mode, armed = r.x, r.mode, r.armed
        states.append((x[: pr.nx].copy(), mode, r.y))
    return events, states


def test_phase_grid_maps_are_the_cell_model_from_the_start_phase(uni: tuple) -> None:
    """The whole-step map interpolated (4-point Lagrange) between the grid phases against the same
    Magnus cells started at the very phase: within 1e-5 of the state (measured 3e-7; the error is
    O((grid step x the maps' phase harmonics)^4): 2-point interpolation would be ~1e-3), both modes,
    random phases and states."""
    _, _, nx, pr = uni
    rng = np.random.default_rng(1)
    pl = pr.plan(H)
    for k in (0, 1):
        for t in rng.uniform(0, pr.Tp, 3):
            z = np.concatenate([rng.normal(size=nx) * 1e-4, [800.0, 1e-4, 0.02, 1.0, 1.0]])
            j, w = pr._split(t)
            got = pr._interp(pl.full[k], j, w, z)[:nx]
            ref = (pr.direct_map(k, t, H) @ z)[:nx]
            assert np.linalg.norm(got - ref) <= 1e-5 * np.linalg.norm(ref)


def test_bilateral_steps_with_the_road_chain_match_solve_ivp(uni: tuple) -> None:
    """30 steps of 1 ms on a 0.2 mm 15 Hz road, in contact (no event; 1 mm launches the bare wheel): state
    within 2e-4 (relative, every step; measured 3e-5: the fourth-order Magnus cells of 1/192 pitch) and
    the contact force within 1e-3 of its swing of the solve_ivp reference."""
    w, modes, nx, pr = uni
    X0 = pr.periodic_state(0.0, np.array([FS, 0, 0, 0, 1.0]))

    def u_of(k):
        return road(k, 0.0, 0.0, 1.0, 2e-4)

    n = 30
    ev_ref, ref = reference(pr, modes, nx, X0, u_of, n, np.inf)
    ev, got = stepped(pr, X0, u_of, n)
    assert ev == [] and ev_ref == []
    f_ref, f = [], []
    for k, ((xr, _), (x, _, y)) in enumerate(zip(ref, got)):
        assert np.linalg.norm(x - xr) <= 2e-4 * np.linalg.norm(xr), k
        f.append(y[3])
        f_ref.append(float(np.tensordot(pr._w((k + 1) * H), modes[0].Y, axes=1)[3] @ np.r_[xr, u_of(k)]))
    assert np.abs(np.array(f) - f_ref).max() <= 1e-3 * np.ptp(f_ref)


def test_unilateral_take_off_and_touch_down_match_solve_ivp_with_events(uni: tuple) -> None:
    """The hub pulled up with 6 kN for 8 ms on the 15 Hz road: the wheel takes off and lands. Event
    times within 1 us of solve_ivp's (measured 0.3 us take-off, where the force leaves 0 slowly; 2 ns
    touch-down), the same modes, states within 2e-4 every step (measured 5e-5), contact force 0 in
    flight."""
    w, modes, nx, pr = uni
    X0 = pr.periodic_state(0.0, np.array([FS, 0, 0, 0, 1.0]))

    def u_of(k):
        return road(k, 6000.0, 0.002, 0.010)

    n = 62
    ev_ref, ref = reference(pr, modes, nx, X0, u_of, n, pr.guard_tol)
    ev, got = stepped(pr, X0, u_of, n)
    assert [m for _, m in ev] == [m for _, m in ev_ref] == [0, 1]
    for (t, _), (tr, _) in zip(ev, ev_ref):
        assert abs(t - tr) < 1e-6
    flew = 0
    for (xr, mr), (x, m, y) in zip(ref, got):
        assert m == mr
        assert np.linalg.norm(x - xr) <= 2e-4 * np.linalg.norm(xr)
        if m == 1:
            flew += 1
            assert y[3] == 0.0
    assert flew > 10
