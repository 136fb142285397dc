"""Frequency responses: the modal-sum FRF against a time-domain simulation of a hammer hit, the
reduced state space against the full model, and the static limits of the loaded wheel with its hub.
"""

from __future__ import annotations

import numpy as np
import pytest

from mew.frf import frf
from mew.linear import PointForce, PointResponse
from mew.linear import frf as ss_frf
from mew.params import paper_wheel
from mew.reduce import full_state_space, reduce
from mew.simulate import hammer_hit, simulate
from mew.system import assemble

ANGLES12 = [float(a) for a in range(0, 360, 30)]
RADIAL_ACC12 = [PointResponse(a, "radial", "acceleration") for a in ANGLES12]


pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")


@pytest.mark.parametrize("direction", ["radial", "tangential"])
def test_frf_equals_fft_of_simulated_hammer_hit(direction):
    # the default (damped, Table 4) free wheel; 12 harmonics keep the simulation short
    s = assemble(paper_wheel(), harmonics=12)
    exc = PointForce(0.0, direction)
    outs = [
        PointResponse(a, d, q)
        for a in (0.0, 45.0, 90.0)
        for d in ("radial", "tangential")
        for q in ("displacement", "velocity", "acceleration")
    ]
    hit = hammer_hit(100.0, 1e-3, 0.005)
    fs, T = 16384.0, 2.0  # the slowest decay (n = 1, zeta 4.9 %) is down by e^-20 at 2 s
    t = np.arange(int(fs * T)) / fs
    y = simulate(s, t, [exc], outs, lambda tt: [hit(tt)], max_step=2e-4)
    f = np.fft.rfftfreq(t.size, 1 / fs)
    sel = (f >= 5.0) & (f <= 250.0)
    He = (np.fft.rfft(y, axis=1) / fs)[:, sel] / hit.spectrum(f[sel])  # exact transform of the pulse
    H = frf(s, f[sel], [exc], outs)[:, 0, :]
    peak = np.max(np.abs(H), axis=1)
    # by symmetry the cross-direction response at the drive point is identically zero
    zero = peak < 1e-9 * peak.max()
    assert zero.sum() == 3
    assert np.max(np.abs(He[zero])) < 1e-9 * peak.max()
    err = np.max(np.abs(He - H), axis=1)[~zero] / peak[~zero]
    # measured (peak-normalised): displacement ~4e-6, velocity ~2e-5, acceleration up to 5.2e-4 at
    # the drive point. The residual is the FFT of samples standing in for the continuous transform:
    # the pulse's kinks (and the acceleration's direct term D u) alias, falling as fs^-2 (1.2e-2 at
    # 4096 Hz). 1e-3 is the bound asked for.
    assert err.max() < 1e-3, dict(zip([o.label for o, z in zip(outs, zero) if not z], err))


def per_line_error(full, red, f):
    A, B, C, D = full
    Hf = ss_frf(A, B, C, D, f)
    Hr = ss_frf(red.A, red.B, red.C, red.D, f)
    return np.linalg.norm(Hr - Hf, axis=(0, 1)) / np.linalg.norm(Hf, axis=(0, 1)), Hf


def test_reduced_free_wheel_matches_full_model():
    s = assemble(paper_wheel(), harmonics=60)
    ins = [PointForce(0.0), PointForce(0.0, "tangential")]
    A, B, C, D, _, _ = full_state_space(s, ins, RADIAL_ACC12)
    red = reduce(s, ins, RADIAL_ACC12, f_max=1000.0)
    assert red.nstates < A.shape[0] / 2
    f = np.linspace(1.0, 250.0, 500)
    err, _ = per_line_error((A, B, C, D), red, f)
    # exact kept modes + static attachment modes: only the truncated modes' dynamic part is lost;
    # measured 1.7e-4 (worst near 250 Hz). 1 % as asked.
    assert err.max() < 0.01


def loaded_with_hub():
    return assemble(
        paper_wheel(),
        ["ring", "smeared_foundation", "ground_contact", "hub_mass"],
        frame="ground",
        load_n=3000.0,
        harmonics=60,
        hub_dofs=("z",),
    )


LOADED_INS = ["hub_force", "road", PointForce(90.0)]
LOADED_OUTS = ["hub_z", "hub_v", "hub_a", "contact_force"] + RADIAL_ACC12


def test_reduced_loaded_wheel_matches_full_model():
    s = loaded_with_hub()
    A, B, C, D, inn, onn = full_state_space(s, LOADED_INS, LOADED_OUTS)
    assert inn == ["F_hub", "z_road", "z_road_dot", "z_road_ddot", "F_r@90"]
    assert onn[:4] == ["hub_z", "hub_v", "hub_a", "contact_force"] and len(onn) == 16
    red = reduce(s, LOADED_INS, LOADED_OUTS, f_max=1000.0)
    assert list(red.input_labels) == inn and list(red.output_labels) == onn
    f = np.linspace(1.0, 250.0, 500)
    err, _ = per_line_error((A, B, C, D), red, f)
    # measured 3e-6 (the Craig-Bampton hub mode and the attachment modes make the low band exact)
    assert err.max() < 0.01


def road_frf(H, f):
    """Response to the road height: the three road inputs z, z', z'' combined (z'' = -w^2 z)."""
    w = 2 * np.pi * f
    return H[:, 1] + 1j * w * H[:, 2] - w**2 * H[:, 3]


@pytest.mark.parametrize("reduced", [False, True])
def test_static_limits_of_the_loaded_wheel_with_hub(reduced):
    s = loaded_with_hub()
    p = s.params
    if reduced:
        r = reduce(s, LOADED_INS, LOADED_OUTS, f_max=1000.0)
        A, B, C, D = r.A, r.B, r.C, r.D
    else:
        A, B, C, D, _, _ = full_state_space(s, LOADED_INS, LOADED_OUTS)
    f = np.array([0.01, 0.1])
    H = ss_frf(A, B, C, D, f)
    # an upward hub force is taken off the ground one for one: contact force / F_hub -> -1; the
    # deviation is (f / f_bounce)^2 ~ 1e-7 at 0.01 Hz (f_bounce ~ 33 Hz): 1e-6
    assert abs(H[3, 0, 0] + 1) < 1e-6
    assert abs(H[3, 0, 1] + 1) > 50 * abs(H[3, 0, 0] + 1)  # and it grows as f^2
    # the hub's static compliance on the wheel is positive and real (measured 3.77e-7 m/N)
    assert 1e-7 < H[0, 0, 0].real < 1e-6 and abs(H[0, 0, 0].imag) < 1e-3 * H[0, 0, 0].real
    # a slow road lifts the free hub with it: hub_z / z_road -> 1, and the contact force only
    # accelerates the whole wheel: -(m_hub + m_ring) w^2 (rigid translation), to (f/f_bounce)^2
    Hr = road_frf(H, f)
    assert abs(Hr[0, 0] - 1) < 1e-6
    m_total = p.hub_mass + p.ring_mass
    w = 2 * np.pi * f[0]
    assert Hr[3, 0] == pytest.approx(-m_total * w**2, rel=1e-5)
