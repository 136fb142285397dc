"""slack_hinges in free hammer tests: the term's tension-only response per recorded hit
(mew.diagnose.slack.clipped_forces / predict_slack_frf) against two independent routes.

1. The same equations integrated directly by scipy's DOP853 (rtol 1e-9) in the model's own
   coordinates: the clipped force's impulse and peak per hit, and the largest tangential force of the
   share of k_v a slack point loses (its share written here from the parameters, not the term's code). The pulse is 6 ms long so that the
   recorded samples (2048 Hz) hold it (both routes take the force band-limited to 0.45 fs).
   The marching is the exponential midpoint rule (second order: forces at the midpoint state of each
   1/16-sample step, 30 us, against a slack episode of ~5 ms): impulse and peak within 0.3 % (measured
   0.02 % and 0.005 %; the start-held forces of the first-order scheme before missed by 0.72 % and
   0.43 %, so the test fails on them), and the force history's misfit falls by more than 3 from 8 to
   16 substeps (measured 4.1; a first-order scheme halves it). The tangential force, 3 %.
2. The FE truth (curved-beam elements, tension-only clasp points integrated by DOP853, a small mesh):
   noise-free soft (200 N) and hard (1500 N) hits, 18 hinges, 250 N pre-tension. Per mode, the
   soft-to-hard frequency shift (one common-pole estimator for both) and the size of the FRF change.
   Tolerances derived in the test from the two models' all-taut disagreement r0 (the soft runs'
   relative FRF residual): the change's misfit below 3 r0 / |dH_FE| + 0.03 (model-form part, plus the
   marching's step error), every mode's shift within 0.01 bandwidths (measured 0.002 at 36 elements). The
   describing-function term this replaces fails both (misfit 0.69, n = 1 shift -0.65 against -0.004
   bandwidths), so the test can fail.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from benchmarks.slack_fe import fe_recording, physics_table
from mew.diagnose import slack as L
from mew.diagnose import synth as S
from mew.diagnose.evaluate import system_frf


def test_clipped_force_equals_direct_time_integration():
    """The modal marching against scipy's DOP853 on the same equations in the model's own coordinates,
    M q'' + C q' + K q = f_hammer(t) + sum_p pw_p c_p(q), with the same band-limited force."""
    p = S._effect_params(S.baseline_params(12), "slack_hinges", 1.0, (), 0.0)
    system = S.truth_system(p, "slack_hinges", harmonics=8)
    fs, n, amp, tau, t0 = 2048.0, 512, -3000.0, 6e-3, 0.02
    t = np.arange(n) / fs
    force = np.where((t >= t0) & (t <= t0 + tau), amp * np.sin(np.pi * (t - t0) / tau), 0.0)
    hits = L.HitForces(force[None, :], fs)
    a = L.peak_deflections(system, hits, 0.0, "radial", system_frf)[0]
    kr = L.hinge_constants(system.context())[0]
    T0 = 0.8 * kr * a.max()  # the hinges nearest the hammer go slack for ~5 ms
    system = S.truth_system(replace(p, hinge_pretension=T0), "slack_hinges", harmonics=8)
    ang, c, d, dt = L.clipped_forces(system, hits, 0.0, "radial")
    assert ang.size > 0
    up = L.SLACK_SUBSTEPS
    Fu = up * np.fft.irfft(np.where(hits.grid <= 0.45 * fs, hits.spectrum[0], 0.0), n=up * hits.n_fft)[: up * n]
    tf = np.arange(up * n) / (up * fs)
    _, pe = system.basis.shapes(np.deg2rad([0.0]), absolute=False)
    angs, wts, _ = L.clasp_points(system)
    pt, pp = system.basis.shapes(np.deg2rad(angs), absolute=False)
    M, C, K = system.M, system.C, np.real(system.K)
    Minv, nq = np.linalg.inv(M), M.shape[0]
    # a slack point also loses its share of the smeared k_v < 0: the clasp's part of R k_v int v^2 dtheta
    # (clasp width delta, Gauss weights wts summing to 1 per hinge), derived here from the parameters
    assert p.k_v < 0
    sv = p.R * p.k_v * np.deg2rad(system.params.hinge_width_deg) * wts

    def rhs(s, x):
        q, v = x[:nq], x[nq:]
        T = T0 + kr * (pp @ q)
        cc = wts * np.minimum(0.0, T)
        dd = np.where(T < 0, sv * (pt @ q), 0.0)
        return np.r_[v, Minv @ (pe[0] * np.interp(s, tf, Fu) + pp.T @ cc + pt.T @ dd - K @ q - C @ v)]

    tt = tf[tf < 0.06]
    sol = solve_ivp(rhs, (0.0, tt[-1]), np.zeros(2 * nq), method="DOP853", t_eval=tt, rtol=1e-9, atol=1e-15,
                    max_step=dt)
    c_ref = wts[:, None] * np.minimum(0.0, T0 + kr * (pp @ sol.y[:nq]))
    imp_ref = float(np.sum(c_ref) * dt)
    assert imp_ref < -0.01 * abs(amp) * tau  # the reference goes slack
    assert float(np.sum(c) * dt) == pytest.approx(imp_ref, rel=3e-3)
    assert float(c.sum(axis=1).min()) == pytest.approx(float(c_ref.sum(axis=0).min()), rel=3e-3)

    def misfit(substeps: int) -> float:  # the total clipped force's history (step i's force at (i + 1/2) dt)
        _, ck, _, dk = L.clipped_forces(system, hits, 0.0, "radial", substeps=substeps)
        tot = ck[0].sum(axis=0)
        ref = c_ref.sum(axis=0)
        return float(np.linalg.norm(np.interp(tt, (np.arange(tot.size) + 0.5) * dk, tot, left=0.0, right=0.0) - ref)
                     / np.linalg.norm(ref))

    assert misfit(8) > 3.0 * misfit(16)  # second order in the step
    # the tangential force the slack points no longer resist, s_p v_p: its largest size, same tolerance
    d_ref = np.where(T0 + kr * (pp @ sol.y[:nq]) < 0, sv[:, None] * (pt @ sol.y[:nq]), 0.0)
    assert np.max(np.abs(d_ref)) > 1e-3 * np.max(np.abs(c_ref))  # the gate does act in this hit
    assert float(np.max(np.abs(d))) == pytest.approx(float(np.max(np.abs(d_ref))), rel=0.03)


@pytest.fixture(scope="module")
def fe_shift(tmp_path_factory):
    path, truth = fe_recording(tmp_path_factory.mktemp("fe") / "rec", 0, 250.0, exact=True, n_elements=24,
                               duration=0.5, hits=1)
    return physics_table(path, truth)


def test_term_matches_fe_level_change(fe_shift):
    r0 = fe_shift["residual"]["soft_exact"]
    tol = 3 * r0 / fe_shift["change"]["fe"] + 0.03
    assert fe_shift["change"]["fe"] > 0.05  # the FE run does change with the level
    assert fe_shift["misfit"]["exact"] < tol
    assert fe_shift["misfit"]["df"] > tol  # the describing-function route fails the same check


def test_term_matches_fe_per_mode_shift(fe_shift):
    d = [abs(m["shift_exact_bw"] - m["shift_fe_bw"]) for m in fe_shift["modes"]]
    assert max(d) < 0.01
    assert max(abs(m["shift_df_bw"] - m["shift_fe_bw"]) for m in fe_shift["modes"]) > 0.01
