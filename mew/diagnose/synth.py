"""Synthetic hammer-test recordings from a TRUTH model with one physics effect switched on.

The proof of the diagnosis (DESIGN.md section 8) needs data generated from a model the diagnosis is
not told about. :func:`make_recording` writes a ``mew.recording/1`` directory (UFF 58 ASCII time
histories, function type 1: the force and every accelerometer, several hits of varying amplitude per
run; optionally FRF runs, function type 4) and returns the truth as a dictionary (which the recording
itself does not contain).

Truth model
-----------
The baseline is the paper's REF wheel (``paper_wheel(hinges)``, ring + smeared foundation, Table 4
damping). The truth differs from it by

* parameter error: k_r, k_v, EI, c_r, c_v each off by a seeded random factor 1 + U(-e, e), e = 3 %
  by default (recalibration is supposed to absorb this: it is not missing physics);
* at most one effect (``EFFECTS``), whose strength is CALIBRATED per seed on the truth's own
  parameters so that its visible size equals the concealment level (``LEVELS``):

  ============================  ==================================  ====================================
  effect                        calibrated parameter                size measured as
  ============================  ==================================  ====================================
  ``hysteretic_damping``        loss factor eta                     largest relative change of a damping
                                                                    ratio (damping pattern), in band
  ``discrete_hinges``           clasp width hinge_width_deg (the    largest split of a mode pair, in
                                narrower the clasp, the larger the  half-power bandwidths 2 zeta f
                                n = N/2 split); random offset
  ``sensor_mass``               mass of each accelerometer [kg]     largest shift of a mode [bandwidths]
  ``hub_mass``                  hub mass [kg] (free hub x, z)       largest shift of a mode [bandwidths]
  ``rotation``                  speed of the fastest run [km/h]     largest forward/backward split
  ``pretension``                hoop pre-stress sigma0 [Pa]         largest shift of a mode [bandwidths]
  ``slack_hinges``              hinge pre-tension T0 [N]            share of the nominal hard hit's
                                                                    impulse the slack points cannot
                                                                    carry (SLACK_IMPULSE_SHARE)
  ============================  ==================================  ====================================

  "In band" means every non-rigid mode up to ``f_band`` (230 Hz: n = 1..6 of the 12-hinge wheel, the
  modes of the paper's Table 4, clear of n = 7 near 257 Hz for any parameter error; modes above
  the band may show the effect more strongly). The size is measured
  between the truth with and without the effect (modes from :func:`mew.modes.modes`, matched in
  frequency order), bandwidths those of the mode without it; the parameter is solved by brentq.

Where the effect shows: rotation only in the runs at speed (a run at rest and two at half and full
calibrated speed, sensors and hammer ring-fixed, ring-frame physics); slack hinges only in the hard
hits (the soft hits are checked to leave every hinge taut); every other effect in all runs (two runs
at rest, soft and hard hits: the same linear truth, different force levels).

Slack hinges: the TENSION-ONLY RESPONSE per hit (:mod:`mew.diagnose.slack`, shared with the
diagnosis). The truth is ``slack_hinges`` with clasps of 0.999 times the hinge pitch (so that, all
taut, it is the smeared foundation to within 0.01 bandwidths) and a hinge at the hammer (0 deg). Each
hit's response is the linear all-taut one plus the response to the force the slack clasp points do
not carry, solved self-consistently in time (:func:`mew.diagnose.slack.clipped_forces`, from the
anti-alias-filtered force as the diagnosis sees it). The pre-tension is SIZED by the share of the
nominal hard hit's impulse that the slack points cannot carry (:data:`SLACK_IMPULSE_SHARE`), not by a
mode shift: the exact response moves the modes by hundredths of a bandwidth.

Time histories (exact for a linear truth)
-----------------------------------------
The hammer is a half-sine (:func:`mew.simulate.hammer_hit`, radial, inward, at 0 deg). Responses are
computed EXACTLY in the frequency domain on a zero-padded grid (FFT length >= 2x the record):
y = IRFFT(G H F), with F the half-sine's exact continuous spectrum and H the FRF of the truth
(:func:`mew.frf.frf`, radial acceleration per N). G is the anti-alias filter of the acquisition, the
same for the force channel (recorded force = IRFFT(G F)): zero phase, 1 up to ``0.2 fs``, raised
cosine down to 1e-6 at fs/2, so the H1 FRF of noise-free data is H itself and the filtered force
stays a few samples long. The part of the padded response after the record must be below 1e-4 of its
peak (the response decays within the record; otherwise the call is refused), so the wrap-around of
the circular convolution is negligible (checked against :func:`mew.simulate.simulate` in the tests).

Noise: Gaussian, independent per channel and hit, standard deviation ``noise`` times the RMS of that
channel's noise-free response over the record (1 % milder, 3 % concealed), plus force noise of
``force_noise`` (0.2 %) of the hit's peak force.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import brentq

# the slack-hinge physics shared with the diagnosis's slack_hinges hypothesis (re-exported here)
from mew.diagnose.slack import (  # noqa: E402,F401
    SLACK_WIDTH_SHARE,
    describing_gain,
    hinge_contributions,
    hinge_gain_system,
)
from mew.errors import MewInputError, MewPhysicsError
from mew.frf import frf
from mew.io.types import Excitation, FrfData, Run, Sensor, TimeData
from mew.io.write import write_recording
from mew.linear import PointForce, PointResponse
from mew.modes import Mode, modes
from mew.params import SensorMass, WheelParams, paper_wheel
from mew.simulate import HalfSine
from mew.system import System, assemble
from mew.terms.hinges import hinge_constants

#: effects the generator can switch on (names are the physics-term vocabulary)
EFFECTS: tuple[str, ...] = ("hysteretic_damping", "discrete_hinges", "sensor_mass", "hub_mass", "rotation",
                            "pretension", "slack_hinges")

#: concealment level -> (split/shift in half-power bandwidths, relative damping-pattern change, noise)
LEVELS: dict[str, tuple[float, float, float]] = {
    "milder": (0.5, 0.20, 0.01),
    "concealed": (0.25, 0.10, 0.03),
}

#: how each effect's size is measured (see module docstring)
METRIC: dict[str, str] = {
    "hysteretic_damping": "damping", "discrete_hinges": "split", "sensor_mass": "shift",
    "hub_mass": "shift", "rotation": "split", "pretension": "shift", "slack_hinges": "shift",
}

BASE_PHYSICS: tuple[str, ...] = ("ring", "smeared_foundation")
#: recalibrated parameters (the ones the truth gets wrong on purpose)
ERROR_PARAMS: tuple[str, ...] = ("k_r", "k_v", "EI", "c_r", "c_v")
#: the default sensor layout: 10 radial accelerometers at irregular ring angles [deg]
DEFAULT_ANGLES_10: tuple[float, ...] = (3.0, 41.0, 77.0, 118.0, 152.0, 196.0, 231.0, 262.0, 301.0, 337.0)
HAMMER_DEG = 0.0
EXC_NODE = 100
#: how a recording is measured (``make_recording(test_kind=...)``): hammer hits at 0 deg (``impact``),
#: a shaker at 0 deg (one long record per run), a roving hammer (one fixed sensor at 0 deg, the
#: hammer at the layout's angles, one run per position) or hammer hits at several excitation points
#: (``multi_point``: every sensor of the layout, the hammer at ``MULTI_POINT_DEG``, one run per point)
TEST_KINDS: tuple[str, ...] = ("impact", "burst_random", "random", "sine_sweep", "roving_hammer", "multi_point")
#: the excitation points [deg] of a ``multi_point`` test (irregular: no pair 180 deg apart, none on
#: a 30 deg hinge pitch multiple of another)
MULTI_POINT_DEG: tuple[float, ...] = (0.0, 137.0, 251.0)
SHAKER_KINDS: tuple[str, ...] = ("burst_random", "random", "sine_sweep")
#: default record length of a shaker run [s] (random: 15 Hann segments of 4 s at 50 % overlap)
SHAKER_RECORD_S = 32.0
#: burst random: period [s] and share of it the force is on; sine sweep: the same, and the swept band
#: (start [Hz], end as a share of fs: 0.4 fs, inside the flat part of nothing but the anti-alias taper)
BURST_PERIOD_S, BURST_ON = 4.0, 0.5
SWEEP_PERIOD_S, SWEEP_ON = 8.0, 0.75
SWEEP_HZ = (3.0, 0.4)
#: the shaker's RMS force as a share of the run's nominal peak hammer force
SHAKER_RMS_SHARE = 0.1
#: harmonics of the truth: more than the diagnosis's models (20). A truth truncated below the model
#: (16 was used at first) lacks the residual flexibility of n = 17..20 and leaves an off-resonance
#: misfit no physics term explains (held-out chi2/dof of the exact truth parameters 1.5 instead of 1.1,
#: and small loss factors 'explaining' it); the real wheel is the untruncated limit.
TRUTH_HARMONICS = 24


@dataclass(frozen=True)
class RunPlan:
    """One run to synthesise: id, speed [km/h], nominal peak force [N], and whether the effect is on."""

    id: str
    speed_kmh: float
    amplitude_n: float
    effect_on: bool
    level: str  # "soft" | "hard"


# ------------------------------------------------------------------------------------------------
# layout, parameters
# ------------------------------------------------------------------------------------------------


def excitation_layout(test_kind: str, angles: tuple[float, ...], positions: tuple[float, ...] | None = None
                      ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(sensor angles, hammer positions) [deg] of a test kind (``TEST_KINDS``) for the layout ``angles``:
    ``roving_hammer``: one sensor at ``HAMMER_DEG``, the hammer at ``positions`` (default the layout's
    angles); ``multi_point``: the layout's sensors, the hammer at ``positions`` (default
    ``MULTI_POINT_DEG``); otherwise the layout and one excitation at ``HAMMER_DEG``."""
    if positions is not None:
        positions = tuple(float(a) for a in positions)
        if not positions or not all(math.isfinite(a) for a in positions):
            raise MewInputError(f"positions must be finite angles in deg, got {positions!r}")
    if test_kind == "roving_hammer":
        return (HAMMER_DEG,), positions or tuple(angles)
    if test_kind == "multi_point":
        return tuple(angles), positions or MULTI_POINT_DEG
    if positions is not None and positions != (HAMMER_DEG,):
        raise MewInputError(f"positions are for roving_hammer and multi_point tests, not {test_kind!r}")
    return tuple(angles), (HAMMER_DEG,)


def position_run_id(plan_id: str, j: int, n_positions: int) -> str:
    """Run id of hammer position ``j`` (0-based) of a plan: the plan's id, with ``_pNN`` when several."""
    return plan_id if n_positions == 1 else f"{plan_id}_p{j + 1:02d}"


def sensor_angles(n_sensors: int = 10) -> tuple[float, ...]:
    """Irregular (not uniformly symmetric) ring angles [deg] for ``n_sensors`` radial accelerometers.

    10 sensors: ``DEFAULT_ANGLES_10``; otherwise a deterministic jittered layout
    360 (k + 0.3 sin(2.1 k + 0.7)) / n + 3 deg.
    """
    if not isinstance(n_sensors, int) or not 3 <= n_sensors <= 32:
        raise MewInputError(f"n_sensors must be a whole number in 3..32, got {n_sensors!r}")
    if n_sensors == 10:
        return DEFAULT_ANGLES_10
    k = np.arange(n_sensors)
    a = 360.0 * (k + 0.3 * np.sin(2.1 * k + 0.7)) / n_sensors + 3.0
    return tuple(float(round(x % 360.0, 1)) for x in a)


def baseline_params(hinges: int = 12) -> WheelParams:
    """The diagnosis's baseline: the paper's REF wheel for ``hinges`` hinges, damping made explicit."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = paper_wheel(hinges)
        c_r, c_v = p.damping()
    return replace(p, c_r=c_r, c_v=c_v)


def perturbed_params(base: WheelParams, rng: np.random.Generator, rel: float = 0.03
                     ) -> tuple[WheelParams, dict[str, float]]:
    """The truth's parameters: k_r, k_v, EI, c_r, c_v times 1 + U(-rel, rel) (seeded)."""
    err = {k: float(rng.uniform(-rel, rel)) for k in ERROR_PARAMS}
    return replace(base, **{k: getattr(base, k) * (1.0 + e) for k, e in err.items()}), err


# ------------------------------------------------------------------------------------------------
# truth systems
# ------------------------------------------------------------------------------------------------


def _assemble(params: WheelParams, physics, harmonics: int, **kw: Any) -> System:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return assemble(params, tuple(physics), harmonics=harmonics, warn=False, **kw)


def truth_physics(effect: str | None) -> tuple[str, ...]:
    """Physics list of the truth model for an effect (None: the baseline's)."""
    if effect is None:
        return BASE_PHYSICS
    if effect in ("discrete_hinges", "slack_hinges"):
        return ("ring", effect)
    if effect not in EFFECTS:
        raise MewInputError(f"unknown effect {effect!r} (known: {', '.join(EFFECTS)}, or None)")
    return (*BASE_PHYSICS, effect)


def _effect_params(params: WheelParams, effect: str | None, value: float, angles: tuple[float, ...],
                   offset_deg: float) -> WheelParams:
    """params with the effect's calibrated parameter set to ``value``."""
    pitch = 360.0 / params.hinges
    if effect == "hysteretic_damping":
        return replace(params, eta=value)
    if effect == "discrete_hinges":
        return replace(params, hinge_width_deg=value, hinge_offset_deg=offset_deg)
    if effect == "sensor_mass":
        return replace(params, sensor_masses=tuple(SensorMass(a, value) for a in angles))
    if effect == "hub_mass":
        return replace(params, hub_mass=value)
    if effect == "pretension":
        return replace(params, sigma0=value)
    if effect == "slack_hinges":
        return replace(params, hinge_pretension=value, hinge_width_deg=SLACK_WIDTH_SHARE * pitch,
                       hinge_offset_deg=0.0)
    return params


def truth_system(params: WheelParams, effect: str | None, *, harmonics: int = 16, speed_kmh: float = 0.0
                 ) -> System:
    """The linear truth system (slack hinges: all taut; see :func:`slack_system` for a hit)."""
    physics = truth_physics(effect)
    kw: dict[str, Any] = {}
    if effect == "hub_mass":
        kw["hub_dofs"] = ("x", "z")
    if effect == "rotation":
        kw["speed_kmh"] = speed_kmh
        kw["frame"] = "ring"
    return _assemble(params, physics, harmonics, **kw)


def hinge_peak_deflection(system: System, hit: HalfSine, fs: float, n_fft: int) -> np.ndarray:
    """Peak inward deflection [m] (max of -w_rel over time, >= 0) at every hinge for one hit."""
    ctx = system.context()
    ang = np.rad2deg(ctx.hinge_angles())
    outs = [PointResponse(float(a), "radial", "displacement", relative=True) for a in ang]
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    f[0] = 1e-3 * f[1]
    H = frf(system, f, [PointForce(HAMMER_DEG, "radial")], outs)[:, 0, :]
    x = np.fft.irfft(H * hit.spectrum(f)[None, :] * fs, n=n_fft, axis=1)
    return np.clip(-x.min(axis=1), 0.0, None)


def _point_frf(system: System, freq: np.ndarray, exc_angle: float, exc_dir: str, channels,
               tau_s: float | None = None) -> np.ndarray:
    """The truth's FRF (channels, lines) in the form :mod:`mew.diagnose.slack` takes (mew.frf.frf)."""
    if tau_s:
        raise MewInputError("the synthetic truth has no exponential window")
    outs = [PointResponse(float(c.angle_deg), c.direction, c.quantity) for c in channels]
    return frf(system, np.asarray(freq, dtype=float), [PointForce(float(exc_angle), exc_dir)], outs)[:, 0, :]


def slack_extra_response(system: System, force: np.ndarray, fs: float, exc_deg: float,
                         angles: tuple[float, ...], n_fft: int) -> tuple[np.ndarray, float]:
    """What the slack clasp points add to one hit's radial accelerations (sensors, samples) [m/s^2],
    and the clipped impulse [N s] (0: all taut). The clipped forces
    (:func:`mew.diagnose.slack.clipped_forces`) from the noise-free recorded ``force`` samples; their
    response by reciprocity (the points' displacement under a force at each sensor, times (2 pi i f)^2),
    through the acquisition's anti-alias filter."""
    from mew.diagnose.channels import Channel
    from mew.diagnose.slack import HitForces, clipped_forces

    n = force.size
    ang, c_r, c_v, dt = clipped_forces(system, HitForces(force[None, :], fs), exc_deg, "radial", _point_frf)
    if ang.size == 0:
        return np.zeros((len(angles), n)), 0.0
    impulse = float(np.sum(c_r) * dt)
    dirs = ["radial"] * ang.size
    c = c_r
    if np.any(c_v):  # the tangential share the slack points lose (mew.diagnose.slack.tangential_shares)
        c, dirs, ang = np.concatenate([c_r, c_v], axis=1), dirs + ["tangential"] * ang.size, np.r_[ang, ang]
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    on = np.flatnonzero(np.any(c[0] != 0, axis=0))
    sl = slice(on[0], on[-1] + 1)
    # step i's forces act at its midpoint (i + 1/2) dt (the exponential midpoint rule of the marching,
    # as mew.diagnose.slack.clipped_correction places them; at i dt the truth was a half fine step early:
    # 1.6 % of the correction's H1 at 250 Hz, docs/DECISIONS.md 91)
    tf = (np.arange(sl.start, sl.stop) + 0.5) * dt
    C = (c[0][:, sl] @ np.exp(-2j * np.pi * np.outer(tf, f))) * (dt * fs)  # (points, lines): DFT at fs
    pts = [Channel(f"p{j}", float(a), d, "displacement", "ring") for j, (a, d) in enumerate(zip(ang, dirs))]
    ff = np.array(f)
    ff[0] = 1e-3 * ff[1]
    Y = np.empty((len(angles), f.size), dtype=complex)
    for i, a in enumerate(angles):
        Y[i] = np.sum(_point_frf(system, ff, float(a), "radial", pts) * C, axis=0) * (2j * np.pi * ff) ** 2
    y = np.fft.irfft(Y * antialias(f, fs)[None, :], n=n_fft, axis=1)[:, :n]
    return y, impulse


def slack_system(system: System, hit: HalfSine, fs: float, n_fft: int,
                 contributions: list[tuple[np.ndarray, np.ndarray]] | None = None) -> tuple[System, np.ndarray]:
    """Equivalent linearisation of the (all-taut) slack-hinge truth for one hit: (system, hinge gains)."""
    a = hinge_peak_deflection(system, hit, fs, n_fft)
    kr = hinge_constants(system.context())[0]
    g = describing_gain(a, system.params.hinge_pretension / kr)
    return hinge_gain_system(system, g, contributions), g


# ------------------------------------------------------------------------------------------------
# effect size
# ------------------------------------------------------------------------------------------------


def _band_modes(system: System, f_max: float) -> list[Mode]:
    return [m for m in modes(system, method="dense") if m.kind != "rigid" and 0 < m.f_hz <= f_max]


def effect_size(ref: System, eff: System, metric: str, f_band: float = 230.0) -> tuple[float, dict[str, Any]]:
    """Size of an effect (see module docstring) and where: (value, {mode, f_hz, bandwidth_hz}).

    ``split``: largest (f_hi - f_lo) / (2 zeta f) over the mode pairs of the axisymmetric ``ref``;
    ``shift``: largest |f_eff - f_ref| / (2 zeta f) over modes matched in frequency order;
    ``damping``: largest |zeta_eff - zeta_ref| / zeta_ref. Bandwidths are those of ``ref``.
    """
    mr = _band_modes(ref, f_band)
    me = _band_modes(eff, 1.3 * f_band)
    if len(me) < len(mr):
        raise MewInputError(f"effect moved modes out of the band: {len(me)} modes vs {len(mr)}")
    me = me[: len(mr)]
    fr = np.array([m.f_hz for m in mr])
    fe = np.array([m.f_hz for m in me])
    zr = np.array([m.zeta for m in mr])
    ze = np.array([m.zeta for m in me])
    bw = 2 * zr * np.array([m.f_undamped_hz for m in mr])
    if metric == "split":
        if len(mr) % 2:
            raise MewInputError("split metric needs mode pairs in the reference")
        s = (fe[1::2] - fe[0::2]) / (0.5 * (bw[0::2] + bw[1::2]))
        k = int(np.argmax(np.abs(s)))
        i = 2 * k
        return float(abs(s[k])), {"mode": mr[i].label.split()[0], "f_hz": float(fr[i]),
                                  "bandwidth_hz": float(0.5 * (bw[i] + bw[i + 1]))}
    if metric == "shift":
        s = np.abs(fe - fr) / bw
    elif metric == "damping":
        s = np.abs(ze - zr) / zr
    else:
        raise ValueError(f"unknown metric {metric!r}")
    i = int(np.argmax(s))
    return float(s[i]), {"mode": mr[i].label, "f_hz": float(fr[i]), "bandwidth_hz": float(bw[i])}


def _n_fft(fs: float, duration: float) -> int:
    n = int(round(fs * duration))
    return 1 << int(math.ceil(math.log2(2 * n)))


#: slack_hinges size: the share of the nominal hard hit's impulse that the slack clasp points cannot
#: carry (the exact tension-only response, :func:`mew.diagnose.slack.clipped_forces`), per level's
#: shift target (LEVELS: 0.5 milder, 0.25 concealed). A frequency shift is no size for it: the exact
#: response moves the modes by hundredths of a bandwidth while it changes the hard run's FRF by tens of
#: percent. Milder 0.2: near the engine test's recording under the old describing-function sizing
#: (seed 7: 0.11 / 0.21 per hit; at 0.15 slack_hinges was still named, but no mode's misfit passed the
#: locator's significance, so no signature); the concealed level's 3x noise asks for a larger one.
SLACK_IMPULSE_SHARE = {0.5: 0.2, 0.25: 0.4}
#: how a slack_hinges recording that cannot be generated is refused (a hit of +20 % over the nominal one
#: the pre-tension is sized on can run away in the truth, e.g. seed 1001 concealed): benchmarks count it
#: as not generated
NOT_GENERATED = "slack_hinges recording not generated"


def level_share(target: float) -> float:
    """The clipped-impulse share for a level's shift target (:data:`SLACK_IMPULSE_SHARE`)."""
    for k, v in SLACK_IMPULSE_SHARE.items():
        if abs(k - target) < 1e-9:
            return v
    raise MewInputError(f"no slack_hinges size for the shift target {target}")


def _calibrate_slack(params: WheelParams, angles: tuple[float, ...], harmonics: int, hard_hit: HalfSine | None,
                     fs: float, n_fft: int, share: float) -> tuple[float, dict[str, Any]]:
    """The pre-tension [N] whose nominal hard hit loses ``share`` of its impulse to slack clasp points
    (brentq on log T0 between 0.3 and 1 x the hit's peak hinge load, all taut)."""
    from mew.diagnose.slack import HitForces, clipped_forces

    if hard_hit is None:
        raise MewInputError("slack_hinges calibration needs the hard hit")
    taut = truth_system(_effect_params(params, "slack_hinges", 1.0, angles, 0.0), "slack_hinges", harmonics=harmonics)
    a = hinge_peak_deflection(taut, hard_hit, fs, n_fft)
    kr = hinge_constants(taut.context())[0]
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    n = int(round(0.5 * fs))
    force = np.fft.irfft(antialias(f, fs) * hard_hit.spectrum(f) * fs, n=n_fft)[:n]
    hits = HitForces(force[None, :], fs)
    impulse = float(np.sum(force) / fs)

    def lost(T0: float) -> float:
        sysT = replace(taut, params=replace(taut.params, hinge_pretension=T0))
        try:
            _, c, _, dt = clipped_forces(sysT, hits, HAMMER_DEG, "radial")
        except MewPhysicsError:  # runaway: more than everything
            return 1.0
        return float(np.sum(c) * dt) / impulse if c.size else 0.0

    lo, hi = 0.3 * kr * a.max(), kr * a.max()
    if not lost(lo) > share > lost(hi):
        raise MewInputError(f"cannot size slack_hinges to an impulse share of {share}: "
                            f"{lost(lo):.3g} .. {lost(hi):.3g} over T0 in [{lo:.3g}, {hi:.3g}] N")
    v = math.exp(brentq(lambda x: lost(math.exp(x)) - share, math.log(lo), math.log(hi), xtol=1e-6))
    return v, {"metric": "clipped_impulse_share", "target": share, "achieved": lost(v),
               "parameter": "hinge_pretension", "value": v}


def calibrate(params: WheelParams, effect: str, target: float, *, angles: tuple[float, ...],
              harmonics: int = 16, f_band: float = 230.0, offset_deg: float = 0.0,
              hard_hit: HalfSine | None = None, fs: float = 2048.0, n_fft: int = 16384
              ) -> tuple[float, dict[str, Any]]:
    """Solve the effect's parameter so that its size equals ``target`` (brentq, log-parameter).

    Returns (parameter value, {metric, target, achieved, mode, f_hz, bandwidth_hz, parameter}).
    ``hard_hit``: the nominal hard hit (slack hinges only).
    """
    metric = METRIC[effect]
    pitch = 360.0 / params.hinges
    if effect == "slack_hinges":
        return _calibrate_slack(params, angles, harmonics, hard_hit, fs, n_fft, level_share(target))
    if effect == "rotation":
        ref = truth_system(params, effect, harmonics=harmonics, speed_kmh=0.0)

        def build(v: float) -> System:
            return truth_system(params, effect, harmonics=harmonics, speed_kmh=v)

        lo, hi, name = 1e-3, 200.0, "speed_kmh"
    else:
        ref = truth_system(params, None, harmonics=harmonics)

        def build(v: float) -> System:
            return truth_system(_effect_params(params, effect, v, angles, offset_deg), effect,
                                harmonics=harmonics)

        lo, hi, name = {
            "hysteretic_damping": (1e-6, 0.5, "eta"),
            "discrete_hinges": (0.6 * pitch, 0.99999 * pitch, "hinge_width_deg"),
            "sensor_mass": (1e-6, 50.0, "sensor_mass_kg"),
            "hub_mass": (0.5, 1e8, "hub_mass"),
            "pretension": (1.0, 1e7, "sigma0"),
        }[effect]

    def g(logv: float) -> float:
        try:
            return effect_size(ref, build(math.exp(logv)), metric, f_band)[0] - target
        except (MewInputError, MewPhysicsError):  # modes left the band or went unstable: too strong
            return 1e3

    a_, b_ = math.log(lo), math.log(hi)
    ga, gb = g(a_), g(b_)
    if ga * gb > 0:
        raise MewInputError(f"cannot calibrate {effect} to {target} ({metric}): size {ga + target:.3g} .. "
                            f"{gb + target:.3g} over {name} in [{lo:.3g}, {hi:.3g}]")
    logv = brentq(g, a_, b_, xtol=1e-10, rtol=1e-10)
    v = math.exp(logv)
    size, where = effect_size(ref, build(v), metric, f_band)
    return v, {"metric": metric, "target": target, "achieved": size, "parameter": name, "value": v, **where}


# ------------------------------------------------------------------------------------------------
# time histories
# ------------------------------------------------------------------------------------------------


def antialias(freqs_hz: np.ndarray, fs: float) -> np.ndarray:
    """Zero-phase anti-alias filter G(f): 1 up to fs/5, raised cosine down to 1e-6 at fs/2."""
    f = np.abs(np.asarray(freqs_hz, dtype=float))
    f1, f2 = 0.2 * fs, 0.5 * fs
    g = np.ones_like(f)
    m = f > f1
    g[m] = 0.5 * (1.0 + np.cos(np.pi * np.clip((f[m] - f1) / (f2 - f1), 0.0, 1.0)))
    return np.maximum(g, 1e-6)


def noise_free_forces(truth: dict[str, Any], run_id: str, fs: float, n_samples: int, duration: float,
                      pretrig: float = 0.05) -> np.ndarray:
    """The hits (hits, samples) [N] of the impact run ``run_id`` of a :func:`make_recording` truth as the
    generator made them before the transducer noise: each half-sine of the truth's hit list
    (``peak_n``, ``pulse_s``) through the anti-alias filter, as :func:`synth_hit` records the force (the
    force the slack truth marched; mew.diagnose.force_noise compares the record's marching with it)."""
    run = next(r for r in truth["runs"] if r["id"] == run_id)
    n_fft = _n_fft(fs, duration)
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    return np.stack([np.fft.irfft(antialias(f, fs) * HalfSine(-h["peak_n"], h["pulse_s"], pretrig).spectrum(f) * fs,
                                  n=n_fft)[:n_samples] for h in run["hits"]])


def synth_hit(system: System, hit: HalfSine, angles: tuple[float, ...], fs: float, n_samples: int,
              n_fft: int, *, quantity: str = "acceleration", decay_tol: float = 1e-4,
              H: np.ndarray | None = None, filtered: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Exact noise-free (force [N], responses [n_sensors, n_samples]) of one hit, sample 0 at t = 0.

    y = IRFFT(G H F) on an n_fft grid (``filtered=False``: G = 1, force the raw half-sine samples).
    Raises MewInputError when the response has not decayed to ``decay_tol`` of its peak by the end of
    the record. ``H`` (n_sensors, n_fft // 2 + 1) may be passed to reuse an FRF.
    """
    if n_fft < n_samples:
        raise MewInputError(f"n_fft = {n_fft} is shorter than the record ({n_samples} samples)")
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    if H is None:
        H = grid_frf(system, angles, f, quantity)
    F = hit.spectrum(f) * fs  # DFT of the samples of the continuous pulse, alias-free part
    G = antialias(f, fs) if filtered else np.ones_like(f)
    y = np.fft.irfft(H * (G * F)[None, :], n=n_fft, axis=1)
    peak = float(np.max(np.abs(y))) or 1.0
    tail = float(np.max(np.abs(y[:, n_samples:]))) if n_fft > n_samples else 0.0
    if tail > decay_tol * peak:
        raise MewInputError(f"the response has not decayed within the record ({tail / peak:.2g} of its peak "
                            f"after {n_samples / fs:g} s): use a longer duration")
    if filtered:
        force = np.fft.irfft(G * F, n=n_fft)[:n_samples]
    else:
        t = np.arange(n_samples) / fs
        force = np.array([hit(tt) for tt in t])
    return force, y[:, :n_samples]


def grid_frf(system: System, angles: tuple[float, ...], f: np.ndarray, quantity: str = "acceleration",
             exc_deg: float = HAMMER_DEG) -> np.ndarray:
    """H[sensor, line] radial ``quantity`` per N of a radial force at ``exc_deg`` (default the hammer,
    0 deg) on grid f [Hz].

    The 0 Hz line is evaluated at 1e-3 of the first line (a free hub has rigid modes at 0 Hz).
    """
    f = np.array(f, dtype=float)
    f[0] = 1e-3 * f[1]
    outs = [PointResponse(float(a), "radial", quantity) for a in angles]
    return frf(system, f, [PointForce(float(exc_deg), "radial")], outs)[:, 0, :]


def shaker_force(kind: str, n_samples: int, fs: float, rng: np.random.Generator, rms_n: float) -> np.ndarray:
    """The shaker's drive force [N] (raw samples, before the anti-alias filter) of one long record.

    ``random``: white Gaussian noise; ``burst_random``: white noise on the first ``BURST_ON`` share
    of every ``BURST_PERIOD_S`` period, zero after it (the response decays before the next burst);
    ``sine_sweep``: a linear sweep ``SWEEP_HZ`` over the first ``SWEEP_ON`` share of every
    ``SWEEP_PERIOD_S`` period (10 ms raised-cosine ends), zero after it. Scaled to ``rms_n`` [N] RMS
    over the record."""
    if kind == "random":
        f = rng.normal(size=n_samples)
    elif kind in ("burst_random", "sine_sweep"):
        period_s, on_share = (BURST_PERIOD_S, BURST_ON) if kind == "burst_random" else (SWEEP_PERIOD_S, SWEEP_ON)
        P = int(round(period_s * fs))
        on = int(round(on_share * P))
        if n_samples < 2 * P:
            raise MewInputError(f"a {kind} record needs at least 2 periods of {period_s:g} s, got "
                                f"{n_samples / fs:g} s")
        t = np.arange(on) / fs
        f1, f2 = SWEEP_HZ[0], SWEEP_HZ[1] * fs
        sweep = np.sin(2 * np.pi * (f1 * t + (f2 - f1) / (2 * t[-1]) * t * t))
        m = int(round(0.01 * fs))
        taper = np.ones(on)
        taper[:m] = 0.5 * (1 - np.cos(np.pi * np.arange(m) / m))
        taper[-m:] = taper[:m][::-1]
        f = np.zeros(n_samples)
        for k in range(n_samples // P):
            f[k * P:k * P + on] = rng.normal(size=on) if kind == "burst_random" else sweep * taper
    else:
        raise MewInputError(f"unknown shaker signal {kind!r} (known: {', '.join(SHAKER_KINDS)})")
    return f * (rms_n / np.sqrt(np.mean(f * f)))


def synth_long(H: np.ndarray, force_raw: np.ndarray, fs: float, n_fft: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact noise-free (recorded force [N], responses) of one long record from rest: the linear
    convolution with the truth, y = IRFFT(G H F) and force = IRFFT(G F) on an ``n_fft`` >= 2 N grid
    (the force zero-padded, so the circular convolution is the linear one over the record); ``H``
    (sensors, n_fft // 2 + 1) on that grid."""
    n = len(force_raw)
    if n_fft < 2 * n:
        raise MewInputError(f"n_fft = {n_fft} is shorter than twice the record ({n} samples)")
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    F = np.fft.rfft(force_raw, n=n_fft) * antialias(f, fs)
    y = np.fft.irfft(H * F[None, :], n=n_fft, axis=1)[:, :n]
    return np.fft.irfft(F, n=n_fft)[:n], y


def run_plans(effect: str | None, speed_kmh: float = 0.0, *, soft_n: float = 150.0, hard_n: float = 1500.0
              ) -> list[RunPlan]:
    """The runs of a recording for an effect (see module docstring)."""
    if effect == "rotation":
        return [RunPlan("rest", 0.0, soft_n, False, "soft"),
                RunPlan("speed_half", 0.5 * speed_kmh, soft_n, True, "soft"),
                RunPlan("speed_full", speed_kmh, soft_n, True, "soft")]
    return [RunPlan("soft", 0.0, soft_n, effect not in (None, "slack_hinges"), "soft"),
            RunPlan("hard", 0.0, hard_n, effect is not None, "hard")]


def make_recording(out_dir: str | Path, effect: str | None, level: str = "milder", seed: int = 0, *,
                   n_sensors: int = 10, fs: float = 2048.0, duration: float | None = None, hits: int = 3,
                   hinges: int = 12, noise: float | None = None, force_noise: float = 0.002,
                   param_error: float = 0.03, harmonics: int = TRUTH_HARMONICS, f_band: float = 230.0,
                   pulse_s: float = 1.2e-3, soft_n: float = 150.0, hard_n: float = 1500.0,
                   frf_runs: bool = False, angles: tuple[float, ...] | None = None,
                   test_kind: str = "impact", positions: tuple[float, ...] | None = None
                   ) -> tuple[Path, dict[str, Any]]:
    """Write a synthetic ``mew.recording/1`` directory; return (path of recording.json, truth).

    effect: one of ``EFFECTS`` or None (parameter error only); level: 'milder' or 'concealed'
    (``LEVELS``: effect size and default noise); seed: everything random (parameter error, hinge
    offset, hit amplitudes +-20 %, pulse durations +-10 %, noise) follows from it. n_sensors radial
    accelerometers (``sensor_angles``; or ``angles`` [deg]); fs [Hz]; duration [s] per record; hits
    per run; noise: response noise as a fraction of each channel's RMS (None: the level's);
    force_noise: fraction of the peak force; param_error: relative error bound of k_r, k_v, EI, c_r,
    c_v; harmonics of the truth (``TRUTH_HARMONICS``); f_band [Hz]: modes considered by the calibration;
    pulse_s [s]:
    nominal hammer pulse; soft_n / hard_n [N]: nominal peak forces; frf_runs: also write, per run,
    an FRF run (UFF type 4, '<id>_frf') of the truth's exact FRF plus complex noise.

    test_kind (``TEST_KINDS``): ``impact`` (the hits above, the default); ``burst_random``, ``random``
    or ``sine_sweep``: a shaker at 0 deg (radial), one long record per run (``duration``, default
    ``SHAKER_RECORD_S``; :func:`shaker_force`, RMS force ``SHAKER_RMS_SHARE`` of the nominal peak),
    responses by exact linear convolution (:func:`synth_long`), noise of ``noise`` times each
    channel's RMS and ``force_noise`` times the RMS force; ``roving_hammer``: one fixed accelerometer
    at 0 deg and the hammer at each angle of the layout (or ``positions`` [deg]), one run per position
    and level (``<level>_pNN``), ``hits`` hits each; ``multi_point``: every sensor of the layout and the
    hammer at ``positions`` (default ``MULTI_POINT_DEG``), one run per point and level. Slack hinges (their per-hit linearisation assumes the
    hammer at 0 deg) are generated for ``impact`` only. ``duration`` default: 4 s per hit record.
    """
    if level not in LEVELS:
        raise MewInputError(f"level must be one of {tuple(LEVELS)}, got {level!r}")
    if effect is not None and effect not in EFFECTS:
        raise MewInputError(f"unknown effect {effect!r} (known: {', '.join(EFFECTS)}, or None)")
    if not isinstance(hits, int) or hits < 1:
        raise MewInputError(f"hits must be a whole number >= 1, got {hits!r}")
    if test_kind not in TEST_KINDS:
        raise MewInputError(f"test_kind must be one of {', '.join(TEST_KINDS)}, got {test_kind!r}")
    if effect == "slack_hinges" and test_kind != "impact":
        raise MewInputError(f"slack_hinges recordings are generated for test_kind 'impact' only, not {test_kind!r}")
    shaker = test_kind in SHAKER_KINDS
    if duration is None:
        duration = SHAKER_RECORD_S if shaker else 4.0
    size_bw, size_damp, level_noise = LEVELS[level]
    noise = level_noise if noise is None else float(noise)
    rng = np.random.default_rng([int(seed), EFFECTS.index(effect) + 1 if effect else 0,
                                 list(LEVELS).index(level)])
    angles = tuple(float(a) for a in (angles if angles is not None else sensor_angles(n_sensors)))
    # roving hammer: the layout's angles are the hammer positions, the one sensor sits at 0 deg
    angles, positions = excitation_layout(test_kind, angles, positions)
    base = baseline_params(hinges)
    params, err = perturbed_params(base, rng, param_error)
    offset = float(rng.uniform(0.0, 360.0 / hinges))
    n_samples = int(round(fs * duration))
    n_fft = _n_fft(fs, duration)
    pretrig = 0.05
    hard_hit = HalfSine(-hard_n, pulse_s, pretrig)

    calib: dict[str, Any] | None = None
    speed = 0.0
    truth_p = params
    if effect is not None:
        target = size_damp if METRIC[effect] == "damping" else size_bw
        value, calib = calibrate(params, effect, target, angles=angles, harmonics=harmonics, f_band=f_band,
                                 offset_deg=offset, hard_hit=hard_hit, fs=fs, n_fft=n_fft)
        if effect == "rotation":
            speed = value
        else:
            truth_p = _effect_params(params, effect, value, angles, offset)

    plans = run_plans(effect, speed, soft_n=soft_n, hard_n=hard_n)
    sensors = [Sensor(name=f"a{k + 1:02d}", node=k + 1, dir=1, angle_deg=a) for k, a in enumerate(angles)]
    signal = test_kind if shaker else "impact"
    f = np.fft.rfftfreq(n_fft, 1.0 / fs)
    runs: list[tuple[Run, TimeData | FrfData | None]] = []
    run_truth: list[dict[str, Any]] = []
    for plan in plans:
        on = plan.effect_on
        sys_p = truth_p if on else params
        eff = effect if on else None
        if effect == "slack_hinges":  # slack truth in every run (taut in soft hits), see docstring
            sys_p, eff = truth_p, effect
        system = truth_system(sys_p, eff, harmonics=harmonics, speed_kmh=plan.speed_kmh)
        cond = {"hinges": hinges, "support": "free", "load_n": 0.0, "speed_kmh": round(plan.speed_kmh, 6),
                "excitation_level": float(plan.amplitude_n)}  # nominal peak force [N]
        for j, pos in enumerate(positions):
            rid = position_run_id(plan.id, j, len(positions))
            exc = Excitation(name="force", node=EXC_NODE + (j if len(positions) > 1 else 0), dir=1,
                             angle_deg=float(pos), signal=signal)
            H_run = grid_frf(system, angles, f, exc_deg=pos)
            hit_info = []
            sys_k = system
            if shaker:
                rms_f = SHAKER_RMS_SHARE * plan.amplitude_n
                fk, yk = synth_long(H_run, shaker_force(test_kind, n_samples, fs, rng, rms_f), fs, n_fft)
                rms = np.sqrt(np.mean(yk**2, axis=1))
                force = (fk + rng.normal(0.0, force_noise * rms_f, n_samples))[None, :]
                resp = (yk + rng.normal(0.0, 1.0, yk.shape) * (noise * rms)[:, None])[:, None, :]
                hit_info.append({"rms_n": rms_f, "signal": test_kind})
            else:
                force = np.empty((hits, n_samples))
                resp = np.empty((len(angles), hits, n_samples))
                for k in range(hits):
                    amp = plan.amplitude_n * (1.0 + rng.uniform(-0.2, 0.2))
                    hit = HalfSine(-amp, pulse_s * (1.0 + rng.uniform(-0.1, 0.1)), pretrig)
                    info: dict[str, Any] = {"peak_n": amp, "pulse_s": hit.duration}
                    sys_k, H_k = system, H_run
                    fk, yk = synth_hit(sys_k, hit, angles, fs, n_samples, n_fft, H=H_k)
                    if effect == "slack_hinges":
                        try:
                            extra, impulse = slack_extra_response(system, fk, fs, float(pos), angles, n_fft)
                        except MewPhysicsError as exc:
                            raise MewInputError(
                                f"{NOT_GENERATED}: hit {k + 1} of run {rid!r} ({amp:.0f} N, "
                                f"{amp / plan.amplitude_n:.2f} x the nominal hit the pre-tension "
                                f"{truth_p.hinge_pretension:.0f} N was sized on) runs away in the truth ({exc}: "
                                "n = 1 is left to the smeared k_v < 0 once the hinges near the hammer are slack)"
                            ) from exc
                        info["clipped_impulse_ns"] = impulse
                        if plan.level == "soft" and impulse < 0:
                            raise MewInputError("a soft hit slackened a hinge: lower soft_n")
                        yk = yk + extra
                    rms = np.sqrt(np.mean(yk**2, axis=1))
                    force[k] = fk + rng.normal(0.0, force_noise * amp, n_samples)
                    resp[:, k] = yk + rng.normal(0.0, 1.0, yk.shape) * (noise * rms)[:, None]
                    hit_info.append(info)
            td = TimeData(fs=fs, force=force, responses={s.name: resp[i] for i, s in enumerate(sensors)},
                          quantities={s.name: "acceleration" for s in sensors})
            runs.append((Run(id=rid, condition=cond, excitation=exc, file=f"{rid}.uff"), td))
            run_truth.append({"id": rid, "effect_on": bool(on and effect is not None), "hits": hit_info,
                              "speed_kmh": plan.speed_kmh, "excitation_deg": float(pos)})
            if frf_runs:
                fr = f[1:][f[1:] <= 0.4 * fs]
                Hx = grid_frf(system if effect != "slack_hinges" else sys_k, angles, np.concatenate([[0.0], fr]),
                              exc_deg=pos)[:, 1:]
                scale = noise * np.sqrt(np.mean(np.abs(Hx) ** 2, axis=1)) / math.sqrt(2 * hits)
                Hn = Hx + (rng.normal(size=Hx.shape) + 1j * rng.normal(size=Hx.shape)) * scale[:, None]
                fd = FrfData(freq=fr, H=Hn, sensors=tuple(s.name for s in sensors),
                             quantities=("acceleration",) * len(sensors), n_hits=hits)
                runs.append((Run(id=f"{rid}_frf", condition=cond, excitation=exc, file=f"{rid}_frf.uff"), fd))

    what = {"impact": "hammer test", "roving_hammer": f"roving-hammer test ({len(positions)} positions)",
            "multi_point": f"hammer test at {len(positions)} excitation points"}.get(test_kind, f"{test_kind.replace('_', ' ')} shaker test")
    desc = f"synthetic free-suspension {what}, {hinges} hinges, {len(angles)} radial accelerometers"
    path = write_recording(out_dir, desc, sensors, runs)
    truth: dict[str, Any] = {
        "schema": "mew.synth_truth/1",
        "effect": effect,
        "level": level,
        "seed": int(seed),
        "physics": list(truth_physics(effect)),
        "baseline_physics": list(BASE_PHYSICS),
        "calibration": calib,
        "param_error": err,
        "params": truth_p.to_dict(),
        "baseline_params": base.to_dict(),
        "noise": noise,
        "force_noise": force_noise,
        "fs": fs,
        "duration": duration,
        "harmonics": harmonics,
        "f_band": f_band,
        "sensor_angles_deg": list(angles),
        "hammer_deg": HAMMER_DEG,
        "test_kind": test_kind,
        "excitation_deg": [float(x) for x in positions],
        "runs": run_truth,
        "slack_linearisation": "tension-only clasp points: clipped force solved per hit (mew.diagnose.slack)"
        if effect == "slack_hinges" else None,
    }
    return path, truth


def write_truth(path: str | Path, truth: dict[str, Any]) -> Path:
    """Write a truth dictionary as JSON (keep it OUTSIDE the recording directory)."""
    p = Path(path)
    p.write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
    return p


__all__ = ["noise_free_forces", "EFFECTS", "LEVELS", "METRIC", "TEST_KINDS", "SHAKER_KINDS", "MULTI_POINT_DEG", "excitation_layout",
           "position_run_id", "shaker_force", "synth_long", "make_recording", "calibrate", "effect_size", "synth_hit",
           "grid_frf", "sensor_angles", "baseline_params", "perturbed_params", "truth_system",
           "slack_system", "describing_gain", "hinge_gain_system", "hinge_contributions", "antialias", "run_plans", "write_truth"]
