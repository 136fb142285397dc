"""The field grid's first-order columns (mew.diagnose.field_linear) and the walked grid (mew.diagnose.fields).

1. ``depth_columns``: the derivative of the fit's whitened, nuisance-profiled residual
   (:func:`mew.diagnose.fit.residuals`, the two hammer runs' gains tied) in a field's depth (or mass) at
   depth 0, for the three kinds at several centres, against Richardson-extrapolated one-sided
   differences of that vector (the depth cannot go below 0: the assembly refuses it). On the base
   models the grid runs on: smeared (block eigen-solution), with the accelerometers' masses, mass
   damping and a hysteretic loss (the columns leave the sensor masses out of the matrix difference,
   where they cancel: wrong if they did not, or if a post-term were not linear in the field's matrices),
   with the free hub (a mass defect's absolute rows). Forward differences at h and h/2 (h = 1e-4)
   combined as 2 D(h/2) - D(h): truncation O(h^2) ~ 1e-8 relative, round-off eps |r| / h ~ 1e-11, so the
   reference is good to ~1e-7 and the analytic columns (exact matrix derivative: every field term is
   linear in its depth) must match within 1e-5 per column (2-norm), as the fit's own Jacobian test
   (tests/test_diagnose_jacobian.py). It can fail: a column of the wrong kind or angle (7.5 deg off)
   differs by O(1), and dropping the Golub-Pereyra term of the projection by 0.07-0.8.
2. The walked grid finds the full grid's starts: on an FE foundation defect recording (as
   tests/test_diagnose_fields.py) the starts the fits refine (``FieldGrid.chosen``: predicted chi2,
   kind, centre, depth) are IDENTICAL to the every-angle grid's, with fewer than half the secants.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from mew.diagnose import fields as FI
from mew.diagnose import synth as S
from mew.diagnose.data import load_observations, read_recording_tolerant
from mew.diagnose.engine import _band, _spec_from
from mew.diagnose.field_linear import depth_columns, first_order_profile
from mew.diagnose.fit import residuals
from mew.params import SensorMass

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")
TOL = 1e-5
H = 1e-4


@pytest.fixture(scope="module")
def obs(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, _ = S.make_recording(tmp_path_factory.mktemp("flin") / "rec", None, "milder", 3, n_sensors=6,
                                   duration=1.0)
        rec = read_recording_tolerant(path.parent)
        return load_observations(rec, _band(rec, _spec_from(None), None))


def _bases():
    s0 = _spec_from(None)
    masses = tuple(SensorMass(a, 0.02) for a in (10.0, 70.0, 200.0))
    loaded = replace(s0.with_physics(add=("sensor_mass", "mass_damping", "hysteretic_damping")),
                     params=replace(s0.params, sensor_masses=masses, alpha_m=0.5, eta=0.02))
    return {"smeared": s0, "sensor masses, mass damping, hysteretic": loaded, "hub": s0.with_physics(add=("hub_mass",))}


COLS = [(k, c) for k in FI.KINDS for c in (37.5, 200.0)]


def _onesided(spec, obs, kind, centre, h):
    vals = {kind.center: centre}
    if kind.width is not None:
        vals[kind.width] = FI.WIDTHS[kind.name][0]

    def r(d):
        return residuals(FI._spec_with(spec, kind, {**vals, kind.depth: d}, obs.sensor_angles), obs, "fit")[0]

    r0 = r(0.0)
    return (r(h) - r0) / h


@pytest.mark.parametrize("name", list(_bases()))
def test_depth_columns_match_differences(obs, name):
    spec = _bases()[name]
    cols = [(k, c, FI.WIDTHS[k.name][0] if k.width is not None else None) for k, c in COLS]
    out = depth_columns(spec, obs, cols)
    assert out is not None, "the analytic columns must be had on a matrix-based model"
    r0, G = out
    assert np.array_equal(r0, residuals(spec, obs, "fit")[0])
    for j, (kind, centre) in enumerate(COLS):
        ref = 2 * _onesided(spec, obs, kind, centre, H / 2) - _onesided(spec, obs, kind, centre, H)
        err = np.linalg.norm(G[:, j] - ref) / np.linalg.norm(ref)
        assert np.linalg.norm(ref) > 0 and err < TOL, f"{kind.name} at {centre} deg: {err:.2g}"
    # a column is specific to its kind and angle: the neighbouring grid angle's differs by far more
    other = _onesided(spec, obs, COLS[0][0], COLS[0][1] + FI.GRID_STEP_DEG, H)
    assert np.linalg.norm(G[:, 0] - other) / np.linalg.norm(other) > 1e3 * TOL


def test_first_order_profile_is_the_clipped_gauss_newton_step():
    rng = np.random.default_rng(1)
    r0 = rng.normal(size=50)
    G = rng.normal(size=(50, 3))
    G[:, 1] = -3.0 * r0 / (r0 @ r0) ** 0.5  # a column along -r0: the step would go past the upper bound
    d, chi = first_order_profile(r0, G, (0.0, 0.1))
    for j in range(3):
        dj = float(np.clip(-(G[:, j] @ r0) / (G[:, j] @ G[:, j]), 0.0, 0.1))
        assert d[j] == pytest.approx(dj, rel=1e-12, abs=1e-15)
        assert chi[j] == pytest.approx(float(np.sum((r0 + G[:, j] * dj) ** 2)), rel=1e-12)
    assert d[1] == 0.1


def test_walked_grid_finds_the_full_grids_starts(tmp_path, monkeypatch):
    from benchmarks.defects import fe_recording
    from tests.test_diagnose_fields import F_MAX, _recalibrated

    path, _ = fe_recording(tmp_path / "rec", "foundation", "strong", seed=3, n_sensors=8, f_max=F_MAX, runs=1)
    obs_d, base, _held = _recalibrated(path)
    monkeypatch.setattr(FI, "FIRST_ORDER_GRID", False)
    full = FI.field_grid(base.spec, obs_d)
    monkeypatch.setattr(FI, "FIRST_ORDER_GRID", True)
    walked = FI.field_grid(base.spec, obs_d)

    def key(g):
        return [(c, k.name, a, d) for c, k, a, d in g.chosen()]

    assert full is not None and walked is not None and full.chosen()
    assert key(walked) == key(full)
    n_grid = len(np.arange(0.0, 360.0, FI.GRID_STEP_DEG))
    assert all(len(v) == n_grid for v in full.evaluated.values())
    assert sum(len(v) for v in walked.evaluated.values()) < 0.5 * len(FI.KINDS) * n_grid
