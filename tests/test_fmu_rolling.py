"""The discrete-hinge rolling wheel in the FMU: fmu_src/rolling_model.py (cycled cell maps) and the
``hinge_model`` parameter of MEWWheel.

References: mew.rolling.step (its own sub-stepping, the same piecewise model when the sub-steps are
the cells), solve_ivp of the continuous periodic system, the stepper itself split at other points (the
remainders are exact, so the result must not depend on where the steps fall), mew.rolling's refusals.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmu_src.build import build_wheel_fmu
from fmu_src.rolling_model import RollingStepper
from mew.params import paper_wheel
from mew.rolling import outputs, quasi_static_state, rolling_wheel, step
from tests.fmu_helpers import Instance as FmuInstance
from tests.fmu_helpers import load_fmu

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")
LOAD = 3000.0
F_STATIC = 1000.0  # any value: F_hub = F_STATIC - F_susp
OUT = ("hub_z", "hub_v", "hub_a", "contact_force", "w_0", "w_90", "w_180", "w_270")
SMALL = {"n_modes": 12, "harmonics": 20}


@pytest.fixture(scope="module")
def small() -> tuple:
    w = rolling_wheel(paper_wheel(12), LOAD, 40.0, n_modes=6, harmonics=20, basis_tol=1e-2)
    return w, RollingStepper(w, F_STATIC)


def u_of(f_hub: float, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(stepper input [F_susp, z, zd, zdd, 1], mew.rolling input [F_hub, z, zd, zdd])."""
    return np.array([F_STATIC - f_hub, z, 0.0, 0.0, 1.0]), np.array([f_hub, z, 0.0, 0.0])


def test_cells_are_rolling_step_when_the_substeps_coincide(small: tuple) -> None:
    """Steps of whole cells from a cell boundary: the same piecewise model as mew.rolling.step with
    sub-steps of one cell, so the states agree to round-off (asserted 1e-10 relative; the maps are
    composed in another order)."""
    w, st = small
    u, uw = u_of(200.0, 1e-4)
    x0 = quasi_static_state(w, 0.0, uw)
    x, ph, xr, psi = x0.copy(), 0.0, x0.copy(), 0.0
    for _ in range(5):
        x, ph = st.advance(x, ph, u, 7 * st.tau)
        xr, psi = step(w, xr, psi, uw, 7 * st.tau, max_pitch_fraction=1.0 / st.G)
    assert np.linalg.norm(x - xr) <= 1e-10 * np.linalg.norm(xr)
    np.testing.assert_allclose(st.outputs(x, ph, u)[:3], outputs(w, xr, psi, uw)[:3], rtol=1e-9)


def test_remainders_are_exact_steps_split_anywhere_agree(small: tuple) -> None:
    """Inside a cell the model is time-invariant and the remainder is advanced exactly (modal form), so
    one step of 3 ms and steps of 1 ms, 0.37 ms, ... from an angle off the grid give the same state to
    round-off (1e-9 relative): the grid, not the communication step, defines the model."""
    w, st = small
    u, uw = u_of(-300.0, -2e-4)
    x0 = st.periodic_state(0.3 * st.tau, u_of(0.0)[0])
    ph0 = 0.3 * st.tau
    a, pa = st.advance(x0, ph0, u, 3e-3)
    b, pb = x0.copy(), ph0
    for h in (1e-3, 0.37e-3, 0.63e-3, 1e-3):
        b, pb = st.advance(b, pb, u, h)
    assert abs(pa - pb) < 1e-15
    assert np.linalg.norm(a - b) <= 1e-9 * np.linalg.norm(a - x0)


def test_one_millisecond_steps_match_solve_ivp_of_the_periodic_system(small: tuple) -> None:
    """1 ms steps (not whole cells: 9.6 cells each) against solve_ivp (DOP853, rtol 1e-10) of x' = A(psi(t))
    x + B u + b(psi(t)) over two pitch periods, from the frozen equilibrium, hub force held: outputs within
    0.5 % of their size, the tolerance of mew.rolling.step at its default sub-step
    (tests/test_physics_rolling.py; the cells are that sub-step)."""
    w, st = small
    u, uw = u_of(200.0)
    x0 = quasi_static_state(w, 0.0, uw)
    n = int(np.floor(2 * w.pitch_period / 1e-3))
    t_end = n * 1e-3

    def rhs(t, x):
        A, B, _, _, b, _ = w.matrices(w.omega * t)
        return A @ x + B @ uw + b

    ref = solve_ivp(rhs, (0, t_end), x0, method="DOP853", rtol=1e-10, atol=1e-14).y[:, -1]
    y_ref = outputs(w, ref, w.omega * t_end, uw)
    x, ph = x0.copy(), 0.0
    for _ in range(n):
        x, ph = st.advance(x, ph, u, 1e-3)
    y = st.outputs(x, ph, u)
    y_ref[3] += LOAD  # the stepper's contact force is total
    assert np.all(np.abs(y - y_ref)[:4] <= 5e-3 * np.abs(y_ref[:4])), (y[:4], y_ref[:4])


def test_periodic_state_repeats_after_a_pitch_and_carries_the_load(small: tuple) -> None:
    """The hinge-passing orbit: one pitch period later the state is the same (1e-9 relative), and the
    contact force's mean over the pitch is the static load (the hinge-passing load has no mean
    vertical part beyond the static load: asserted within 1 % of the load; its swing must be
    visible, > 1 N)."""
    w, st = small
    u = u_of(0.0)[0]
    x0 = st.periodic_state(0.0, u)
    x, ph, f = x0.copy(), 0.0, []
    for _ in range(st.G):
        x, ph = st.advance(x, ph, u, st.tau)
        f.append(st.outputs(x, ph, u)[3])
    assert np.linalg.norm(x - x0) <= 1e-9 * np.linalg.norm(x0)
    assert abs(np.mean(f) / LOAD - 1) < 1e-2
    assert np.ptp(f) > 1.0


# ---------------------------------------------------------------------- the FMU parameter
@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> tuple:
    return load_fmu(build_wheel_fmu(tmp_path_factory.mktemp("rolling") / "MEWWheel.fmu"))


class Instance(FmuInstance):
    output_names = OUT
    default_params = SMALL


def test_fmu_discrete_at_rest_is_the_frozen_model_at_its_phase(wheel: tuple) -> None:
    """At speed 0, hinge_model = 1 at phase psi is the frozen discrete-hinge model of mew.rolling at that
    angle: 200 steps of 1 ms after a 500 N hub force step agree with scipy's cont2discrete (ZOH) of
    mew.rolling's frozen matrices (offsets b, d as a constant input) within 1e-6 of each output's swing
    (round-off of two exact discretisations); hub_z and contact_force are about the pitch-mean static
    state, so the two phases start apart (the hinge angle matters at rest: > 1 % of the swing)."""
    from scipy.signal import cont2discrete

    from fmu_src.wheel_model import default_parameters, f_susp_static

    starts = []
    for psi in (0.0, np.pi / 12):
        prm = {"hinge_model": 1, "hinge_phase_deg": psi}
        inst = Instance(wheel, f"rest{psi}", params=prm)
        fs = f_susp_static(default_parameters() | SMALL | prm)
        y0 = inst.outputs()
        got = np.array([inst.step(1e-3, {"F_susp": fs - 500.0}) for _ in range(200)])
        inst.close()
        w = rolling_wheel(paper_wheel(12), LOAD, 0.0, harmonics=20)
        A, B, C, D, b, d = w.matrices(psi)
        Bd = np.column_stack([B[:, 0], b])
        Ad, Bq, *_ = cont2discrete((A, Bd, C, np.zeros((C.shape[0], 2))), 1e-3, method="zoh")
        x = quasi_static_state(w, psi, np.zeros(4))
        ref = []
        for _ in range(200):
            x = Ad @ x + Bq @ np.array([500.0, 1.0])
            ref.append(C @ x + D[:, 0] * 500.0 + d)
        ref = np.array(ref)
        ref[:, 3] += LOAD
        swing = np.ptp(ref, axis=0)
        for j in (0, 1, 3):
            assert np.abs(got[:, j] - ref[:, j]).max() <= 1e-6 * swing[j], (psi, OUT[j])
        starts.append((y0, swing))
    assert abs(starts[0][0][0] - starts[1][0][0]) > 1e-2 * starts[0][1][0]


def test_fmu_discrete_rolling_carries_the_load_with_hinge_passing(wheel: tuple) -> None:
    """Rolling at 40 km/h on a flat road with the static suspension force, starting on the periodic
    orbit: the contact force oscillates at the hinge-passing frequency about the load (mean within 1 %,
    swing > 1 N), where the smeared wheel (hinge_model 0) stays at the load within 1e-6 N."""
    prm = {"hinge_model": 1, "speed_kmh": 40.0 / 3.6}
    inst = Instance(wheel, "roll", params=prm)
    f = np.array([inst.step(1e-3)[3] for _ in range(60)])
    inst.close()
    assert abs(f.mean() / LOAD - 1) < 1e-2
    assert np.ptp(f) > 1.0
    sm = Instance(wheel, "smeared", params={"speed_kmh": 40.0 / 3.6})
    fs = np.array([sm.step(1e-3)[3] for _ in range(20)])
    sm.close()
    assert np.abs(fs - LOAD).max() < 1e-6


@pytest.mark.parametrize("prm, word", [({"hinges": 6}, "not positive definite"),
                                       ({"hinges": 9}, "beyond what the linear ring model can hold")])
def test_fmu_discrete_refusals_name_the_reason(wheel: tuple, prm: dict, word: str) -> None:
    """6 published hinges (the ring's static stiffness indefinite) and 9 (over 5 % of R deflection) are
    refused at initialisation with the reason in the log (unilateral contact no longer is:
    tests/test_rolling_pair.py)."""
    from fmpy.fmi1 import FMICallException

    inst = Instance(wheel, "bad", params={"hinge_model": 1, "speed_kmh": 10.0} | prm, init=False)
    with pytest.raises(FMICallException):
        inst.fmu.exitInitializationMode()
    assert word in inst.log_text()
    inst.fmu.freeInstance()


def test_fmu_discrete_state_round_trip_keeps_the_hinge_phase(wheel: tuple) -> None:
    """get/setFMUstate and (de)serialisation reproduce the later steps bit for bit: the hinge phase is part
    of the state (10 steps of 1 ms at 40 km/h, half a pitch: a wrong phase would change the contact force)."""
    from tests.fmu_helpers import assert_state_round_trip

    prm = {"hinge_model": 1, "speed_kmh": 40.0 / 3.6}
    inst = Instance(wheel, "state", params=prm)
    for _ in range(7):
        inst.step(1e-3)

    def run(i):
        return np.array([i.step(1e-3) for _ in range(10)])

    assert_state_round_trip(inst, run, lambda: Instance(wheel, "state2", params=prm))


class LostInstance(FmuInstance):
    output_names = OUT + ("contact_lost",)
    default_params = SMALL


def test_fmu_discrete_unilateral_flies_and_lands(wheel: tuple) -> None:
    """hinge_model = 1 with unilateral contact (tread 1e7 N/m, 2 kN s/m) at 40 km/h: the hub pulled up by
    6 kN for 8 ms leaves the ground (contact_lost 1, contact force exactly 0 in flight, no fmi2Discard)
    and lands again (contact_lost 0, force > 0; the bare wheel, no body on it, bounces on); the same run as a bilateral wheel never flies and its
    force goes negative instead (what unilateral contact must change)."""
    from fmu_src.wheel_model import default_parameters, f_susp_static

    res = {}
    for uni in (True, False):
        prm = {"hinge_model": 1, "speed_kmh": 40.0 / 3.6, "unilateral": uni, "tread_stiffness": 1e7,
               "tread_damping": 2e3, "discard_on_contact_loss": False}
        fs = f_susp_static(default_parameters() | SMALL | prm)
        inst = LostInstance(wheel, f"uni{uni}", params=prm)
        ys = np.array([inst.step(1e-3, {"F_susp": fs - (6000.0 if 2 <= k < 10 else 0.0)}) for k in range(70)])
        inst.close()
        res[uni] = ys
    f, lost = res[True][:, 3], res[True][:, -1]
    assert lost[0] == 0.0 and np.any(np.diff(lost) == 1.0) and np.any(np.diff(lost) == -1.0)  # off, then on
    assert np.all(f[lost == 1.0] == 0.0) and np.all(f[lost == 0.0] > 0.0)
    assert res[False][:, 3].min() < -100.0 and np.all(res[False][:, -1] == (res[False][:, 3] < 0))


def test_ride_case_accepts_discrete_hinges_with_unilateral_contact() -> None:
    """RideCase no longer refuses hinge_model discrete with (the default) unilateral contact."""
    from vehicle.study import RideCase

    c = RideCase(hinges=12, speed_kmh=40.0, road_class="B", seed=1, duration_s=3.0, hinge_model="discrete")
    assert c.unilateral and c.hinge_model == "discrete"


def test_discrete_hinges_honour_n_modes_and_keep_their_statics() -> None:
    """n_modes reaches mew.rolling for hinge_model = 1 (it was ignored: always 12): it sets the modes per node
    of the Ritz basis, so the state count; the node statics are in the basis whatever n_modes, so the static
    hub deflection and contact force at rest must not move (1e-8: the basis is orthonormalised to 1e-10)."""
    from fmu_src.rolling_model import rolling_pair
    from fmu_src.wheel_model import OUTPUTS, default_parameters, static_suspension_force, wheel_params

    base = default_parameters()
    base.update(hinges=12, load_n=LOAD, speed_kmh=0.0, hinge_model=1, harmonics=20, tread_stiffness=1e7,
                tread_damping=2e3, unilateral=True)
    got = {}
    for nm in (2, 12):
        prm = {**base, "n_modes": nm}
        rp = rolling_pair(prm, tuple(OUTPUTS))
        w = rolling_wheel(wheel_params(prm), LOAD, 0.0, n_modes=nm, harmonics=20, tread_stiffness=1e7,
                          tread_damping=2e3)
        assert rp.n_states == w.n_states + 4  # + released tread, road chain (2), hinge phase
        u = np.array([static_suspension_force(LOAD, wheel_params(prm)), 0.0, 0.0, 0.0, 1.0])
        y = rp.outputs(0, rp.x0, u)
        got[nm] = (rp.n_states, y[OUTPUTS.index("hub_z")], y[OUTPUTS.index("contact_force")])
    assert got[2][0] < got[12][0]
    assert got[2][1] == pytest.approx(got[12][1], rel=1e-8)
    assert got[12][2] == pytest.approx(LOAD, rel=1e-9)
