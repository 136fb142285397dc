"""Hammer-test recordings from the FINITE-ELEMENT truth (:mod:`mew.fe`): an independent generator.

Everything differs from :mod:`mew.diagnose.synth` except the wheel's parameters and the recording
format (``mew.recording/1``, UFF 58 ASCII time histories, written by :func:`mew.io.write_recording`):

* discretisation: inextensible curved-beam elements (``n_elements``, default 36: n = 2..8 within
  0.02 % of Eq. 10), not harmonics; hinges as clasps or smeared, hub as a rigid body;
* time integration: modal superposition in the FE's undamped modes up to ``f_modes`` with the
  closed-form response of every complex mode to a half-sine (:func:`mew.fe.dynamics.half_sine_response`;
  structural loss as its modal equivalent viscous damping); tension-only hinges integrated by DOP853;
* hammer: a narrower half-sine (0.7 ms +-15 %, against 1.2 ms), started at a random sub-sample time;
* acquisition: computed at 16 fs, every channel (force too) through the same causal 8th-order
  Butterworth low-pass at 0.4 fs, then decimated (the synth's filter is zero-phase, in the FFT);
* noise: coloured (half the variance white, half pink, 1/f) per channel and hit at ``noise`` times the
  channel's RMS, force noise 0.2 % of the peak, and per-sensor GAIN ERRORS (calibration: each sensor's
  signal times 1 + N(0, ``gain_error``), fixed for the recording; the force sensor's too).
  Measured on nulls (milder, 10 sensors): with gain_error = 0.01 they are diagnosed ``none`` but
  ``unexplained`` (seed 1, 3 hits, 1.5 s: held-out chi2/dof 3.9, worst on the sensors with the largest
  gain errors; seed 1000, 2 hits, 1 s: unexplained too; the diagnosis profiles a per-run common gain,
  not per-sensor gains); seed 1000 with gain_error = 0 is ``none`` and adequate (chi2/dof 0.90, 99 %
  band 0.90-1.11).

Effects (:data:`FE_EFFECTS`): the library's terms (``hysteretic_damping``, ``hinge_loss``,
``ring_loss``, ``discrete_hinges``, ``sensor_mass``, ``hub_mass``, ``rotation``, ``pretension``,
``slack_hinges``) and three defects no term names (``foundation_defect``: the foundation over 30 deg
weakened; ``crack``: EI over 10 deg lowered; ``lumped_mass``: a mass at one angle), each at a random
angle. Strength calibrated on the FE's own modes as in synth (``LEVELS``: 0.5 / 0.25 half-power
bandwidths of split or shift, 20 / 10 % damping-pattern change) by brentq; ``slack_hinges`` instead
sets the pre-tension to ``SLACK_FRACTION[level]`` of the largest hinge load change of the nominal hard
hit (all taut), so the hinge under the hammer goes slack in the hard hits only (clasps 0.95 of the
pitch, a hinge at the hammer).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import brentq
from scipy.signal import butter, sosfilt

from mew.diagnose.synth import (
    EXC_NODE,
    HAMMER_DEG,
    LEVELS,
    METRIC,
    baseline_params,
    excitation_layout,
    perturbed_params,
    position_run_id,
    sensor_angles,
)
from mew.errors import MewInputError, MewPhysicsError
from mew.fe import Defect, FeModel, FeSystem, assemble_fe
from mew.fe.dynamics import FeMode, fe_modes, half_sine_response, modal_model, tension_only_response
from mew.io.types import Excitation, Run, Sensor, TimeData
from mew.io.write import write_recording
from mew.params import SensorMass, WheelParams

DEFECTS = ("foundation_defect", "crack", "lumped_mass")
#: how the FE recordings can be measured (see make_fe_recording): hammer tests only, no shaker
FE_TEST_KINDS: tuple[str, ...] = ("impact", "roving_hammer", "multi_point")
FE_EFFECTS: tuple[str, ...] = ("hysteretic_damping", "hinge_loss", "ring_loss", "discrete_hinges", "sensor_mass",
                               "hub_mass", "rotation", "pretension", "slack_hinges", *DEFECTS)
FE_METRIC: dict[str, str] = {**METRIC, "hinge_loss": "damping", "ring_loss": "damping",
                             "foundation_defect": "shift", "crack": "shift", "lumped_mass": "shift"}
#: slack_hinges: pre-tension as a fraction of the hard hit's largest hinge load change (all taut)
SLACK_FRACTION = {"milder": 0.85, "concealed": 0.93}
SLACK_WIDTH = 0.95  # clasp width / pitch
FOUNDATION_DEFECT_DEG = 30.0
CRACK_DEG = 10.0  # a 3 deg crack cannot shift a mode in band by 0.5 bandwidths even at 99.9 % EI loss (0.23)
OVERSAMPLE = 16  # internal rate 16 fs: the sampled 0.7 ms pulse aliases 0.76 % of its spectrum back at 4 fs, 0.05 % at 16 fs


#: the spatial-field finding (mew.diagnose.fields) that names each defect no library term describes
DEFECT_FINDING = {"foundation_defect": "field:foundation", "crack": "field:ring", "lumped_mass": "field:mass"}


def expected_verdict(effect: str | None) -> str:
    """What a right diagnosis names: the term, 'none' for a null, and for a defect no term names the
    spatial field that locates it (``field:foundation``, ``field:ring``, ``field:mass``)."""
    if effect is None:
        return "none"
    return DEFECT_FINDING.get(effect, effect)


def fe_model(params: WheelParams, effect: str | None, value: float, *, n_elements: int, angle: float,
             offset: float, speed_kmh: float = 0.0, angles: tuple[float, ...] = ()) -> FeModel:
    """The FE truth for an effect with its calibrated parameter ``value`` (angle/offset [deg])."""
    pitch = 360.0 / params.hinges
    p, kw = params, {}
    if effect == "hysteretic_damping":
        p = replace(p, eta=value)
    elif effect == "hinge_loss":
        p = replace(p, eta_hinge=value)
    elif effect == "ring_loss":
        p = replace(p, eta_ring=value)
    elif effect == "discrete_hinges":
        p, kw = replace(p, hinge_width_deg=value, hinge_offset_deg=offset), {"foundation": "hinges"}
    elif effect == "slack_hinges":
        p = replace(p, hinge_width_deg=SLACK_WIDTH * pitch, hinge_offset_deg=0.0, hinge_pretension=value)
        kw = {"foundation": "hinges"}
    elif effect == "sensor_mass":
        p = replace(p, sensor_masses=tuple(SensorMass(a, value) for a in angles))
    elif effect == "hub_mass":
        p, kw = replace(p, hub_mass=value), {"hub_dofs": ("x", "z")}
    elif effect == "pretension":
        p = replace(p, sigma0=value)
    elif effect == "rotation":
        kw = {"omega": speed_kmh / 3.6 / p.R}
    elif effect == "foundation_defect":
        kw = {"defects": (Defect("foundation", angle, FOUNDATION_DEFECT_DEG, factor=value),)}
    elif effect == "crack":
        kw = {"defects": (Defect("crack", angle, CRACK_DEG, factor=value),)}
    elif effect == "lumped_mass":
        kw = {"defects": (Defect("mass", angle, mass=value),)}
    elif effect is not None:
        raise MewInputError(f"unknown effect {effect!r} (known: {', '.join(FE_EFFECTS)}, or None)")
    return FeModel(p, n_elements, **kw)


def _band(fe: FeSystem, f_max: float) -> list[FeMode]:
    return [m for m in fe_modes(fe, f_max=f_max, label=False)]


def fe_effect_size(ref: list[FeMode], eff: list[FeMode], metric: str) -> float:
    """Largest split / shift [half-power bandwidths] or relative damping change, modes matched in
    frequency order (as :func:`mew.diagnose.synth.effect_size`, on FE modes)."""
    if len(eff) < len(ref):
        raise MewInputError("effect moved modes out of the band")
    eff = eff[: len(ref)]
    fr = np.array([m.f_hz for m in ref])
    fe_ = np.array([m.f_hz for m in eff])
    zr = np.array([m.zeta for m in ref])
    ze = np.array([m.zeta for m in eff])
    bw = 2 * zr * np.array([m.f_undamped_hz for m in ref])
    if metric == "split":
        s = (fe_[1::2] - fe_[0::2]) / (0.5 * (bw[0::2] + bw[1::2]))
    elif metric == "shift":
        s = (fe_ - fr) / bw
    else:
        s = (ze - zr) / zr
    return float(np.max(np.abs(s)))


def calibrate_fe(params: WheelParams, effect: str, target: float, *, n_elements: int, angle: float,
                 offset: float, angles: tuple[float, ...], f_band: float = 230.0) -> float:
    """The effect's parameter giving size ``target`` on the FE's own modes in band (brentq)."""
    metric = FE_METRIC[effect]
    pitch = 360.0 / params.hinges
    ref = _band(assemble_fe(fe_model(params, None, 0.0, n_elements=n_elements, angle=angle, offset=offset)), f_band)
    lo, hi, inverse = {
        "hysteretic_damping": (1e-6, 0.5, False), "hinge_loss": (1e-6, 0.8, False), "ring_loss": (1e-6, 0.8, False),
        "discrete_hinges": (0.6 * pitch, 0.9999 * pitch, False), "sensor_mass": (1e-6, 50.0, False),
        "hub_mass": (0.5, 1e8, False), "pretension": (1.0, 1e7, False), "rotation": (1e-3, 200.0, False),
        "foundation_defect": (1e-4, 0.999, True), "crack": (1e-4, 0.999, True), "lumped_mass": (1e-5, 50.0, False),
    }[effect]

    seen: dict[float, float] = {}  # sizes already evaluated (brentq's first two are the bracket's)

    def size(v: float) -> float:
        if v not in seen:
            seen[v] = _size(v)
        return seen[v]

    def _size(v: float) -> float:
        kw = {"speed_kmh": v} if effect == "rotation" else {}
        val = 1.0 - v if inverse else v  # defects: v = the share of stiffness lost
        fe = assemble_fe(fe_model(params, effect, val, n_elements=n_elements, angle=angle, offset=offset,
                                  angles=angles, **kw))
        try:
            return fe_effect_size(ref, _band(fe, 1.3 * f_band), metric) - target
        except (MewInputError, MewPhysicsError):
            return 1e3

    a, b = math.log(lo), math.log(hi)
    # the bracket checked where brentq starts (exp(log(lo)) is lo to an ulp): both evaluations reused
    ga, gb = size(math.exp(a)), size(math.exp(b))
    if ga * gb > 0:
        raise MewInputError(f"cannot calibrate {effect} to {target} on the FE truth ({ga + target:.3g} .. {gb + target:.3g})")
    v = math.exp(brentq(lambda x: size(math.exp(x)), a, b, xtol=1e-8, rtol=1e-8))
    return 1.0 - v if inverse else v


def coloured_noise(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Unit-variance noise: half the variance white, half pink (power ~ 1/f), along the last axis."""
    n = shape[-1]
    white = rng.standard_normal(shape)
    X = np.fft.rfft(rng.standard_normal(shape), axis=-1)
    f = np.arange(X.shape[-1], dtype=float)
    f[0] = 1.0
    pink = np.fft.irfft(X / np.sqrt(f), n=n, axis=-1)
    pink /= pink.std(axis=-1, keepdims=True)
    return np.sqrt(0.5) * white + np.sqrt(0.5) * pink


def make_fe_recording(out_dir: str | Path, effect: str | None, level: str = "milder", seed: int = 0, *,
                      n_sensors: int = 10, fs: float = 2048.0, duration: float = 1.5, hits: int = 3,
                      hinges: int = 12, noise: float | None = None, force_noise: float = 0.002,
                      gain_error: float = 0.01, param_error: float = 0.03, n_elements: int = 36,
                      f_modes: float = 2000.0, pulse_s: float = 0.7e-3, soft_n: float = 150.0,
                      hard_n: float = 1500.0, f_band: float = 230.0, angles: tuple[float, ...] | None = None,
                      test_kind: str = "impact", positions: tuple[float, ...] | None = None,
                      slack_pretension_n: float | None = None, hit_spread: float = 0.2
                      ) -> tuple[Path, dict[str, Any]]:
    """Write a ``mew.recording/1`` directory from the FE truth; return (path of recording.json, truth).

    Arguments as :func:`mew.diagnose.synth.make_recording` (effect from :data:`FE_EFFECTS` or None),
    plus gain_error (relative RMS of the sensors' calibration errors), n_elements and f_modes [Hz]
    (modes kept in the superposition). Runs: 'soft' and 'hard' at rest (rotation: 'rest', 'speed_half',
    'speed_full'), ``hits`` hits each (+-``hit_spread`` amplitude, default 20 %, +-15 % pulse width).

    test_kind (:data:`FE_TEST_KINDS`): ``impact`` (the hammer at 0 deg), ``roving_hammer`` (one fixed
    sensor at 0 deg, the hammer at the layout's angles or ``positions``, one run per position:
    ``<plan>_pNN``) or ``multi_point`` (every sensor, the hammer at ``positions``, default
    :data:`mew.diagnose.synth.MULTI_POINT_DEG`), as :func:`mew.diagnose.synth.excitation_layout`.
    ``slack_hinges`` is generated for ``impact`` only (its pre-tension is set from the hit at 0 deg,
    or is ``slack_pretension_n`` [N] when given).
    """
    if level not in LEVELS:
        raise MewInputError(f"level must be one of {tuple(LEVELS)}, got {level!r}")
    if not (isinstance(hit_spread, int | float) and 0.0 <= hit_spread < 1.0):
        raise MewInputError(f"hit_spread must be a number in [0, 1), got {hit_spread!r}")
    if effect is not None and effect not in FE_EFFECTS:
        raise MewInputError(f"unknown effect {effect!r} (known: {', '.join(FE_EFFECTS)}, or None)")
    if test_kind not in FE_TEST_KINDS:
        raise MewInputError(f"test_kind must be one of {', '.join(FE_TEST_KINDS)}, got {test_kind!r}")
    if effect == "slack_hinges" and test_kind != "impact":
        raise MewInputError(f"slack_hinges recordings are generated for test_kind 'impact' only, not {test_kind!r}")
    size_bw, size_damp, level_noise = LEVELS[level]
    noise = level_noise if noise is None else float(noise)
    rng = np.random.default_rng([int(seed), 7919, FE_EFFECTS.index(effect) + 1 if effect else 0,
                                 list(LEVELS).index(level)])
    angles = tuple(float(a) for a in (angles if angles is not None else sensor_angles(n_sensors)))
    angles, positions = excitation_layout(test_kind, angles, positions)
    base = baseline_params(hinges)
    params, err = perturbed_params(base, rng, param_error)
    offset = float(rng.uniform(0.0, 360.0 / hinges))
    angle = float(rng.uniform(0.0, 360.0))
    n_samples = int(round(fs * duration))
    fs_i = OVERSAMPLE * fs
    t_i = np.arange(OVERSAMPLE * n_samples) / fs_i
    pretrig = 0.05
    sos = butter(8, 0.4 * fs, fs=fs_i, output="sos")
    gains = 1.0 + gain_error * rng.standard_normal(len(angles))
    force_gain = 1.0 + gain_error * rng.standard_normal()

    value, speed = 0.0, 0.0
    mk = dict(n_elements=n_elements, angle=angle, offset=offset, angles=angles)
    if slack_pretension_n is not None and not (effect == "slack_hinges" and math.isfinite(slack_pretension_n)
                                               and slack_pretension_n > 0):
        raise MewInputError(f"slack_pretension_n must be a finite number > 0 N with effect slack_hinges, "
                            f"got {slack_pretension_n!r} with effect {effect!r}")
    if effect == "slack_hinges" and slack_pretension_n is not None:
        value = float(slack_pretension_n)
    elif effect == "slack_hinges":
        taut = assemble_fe(fe_model(params, effect, 1e9, **mk))
        mm = modal_model(taut, f_modes)
        kr = params.k_r * 2 * np.pi * params.R / hinges
        frow = taut.rows(HAMMER_DEG)
        _, tmin = tension_only_response(mm, t_i[: int(0.2 * fs_i)], -hard_n, pulse_s, pretrig, frow,
                                        frow[None, :], pretension=1e9, kappa_r=kr)
        value = SLACK_FRACTION[level] * float(1e9 - tmin.min())
    elif effect is not None:
        target = size_damp if FE_METRIC[effect] == "damping" else size_bw
        value = calibrate_fe(params, effect, target, f_band=f_band, **mk)
        if effect == "rotation":
            speed = value

    if effect == "rotation":
        plans = [("rest", 0.0, soft_n, False), ("speed_half", 0.5 * speed, soft_n, True),
                 ("speed_full", speed, soft_n, True)]
    else:
        plans = [("soft", 0.0, soft_n, effect is not None), ("hard", 0.0, hard_n, effect is not None)]
    sensors = [Sensor(name=f"a{k + 1:02d}", node=k + 1, dir=1, angle_deg=a) for k, a in enumerate(angles)]
    runs, run_truth = [], []
    for plan_id, v_kmh, amp0, on in plans:
        model = fe_model(params, effect if on else None, value, speed_kmh=v_kmh, **mk)
        fe = assemble_fe(model)
        mm = modal_model(fe, f_modes)
        orow = np.array([fe.rows(a, "radial") for a in angles])
        cond = {"hinges": hinges, "support": "free", "load_n": 0.0, "speed_kmh": round(v_kmh, 6),
                "excitation_level": float(amp0)}
        for j, pos in enumerate(positions):
            rid = position_run_id(plan_id, j, len(positions))
            exc = Excitation(name="force", node=EXC_NODE + (j if len(positions) > 1 else 0), dir=1,
                             angle_deg=float(pos))
            frow = fe.rows(pos, "radial")
            force = np.empty((hits, n_samples))
            resp = np.empty((len(angles), hits, n_samples))
            info = []
            for k in range(hits):
                amp = -amp0 * (1.0 + hit_spread * rng.uniform(-1.0, 1.0))
                tau = pulse_s * (1.0 + rng.uniform(-0.15, 0.15))
                t0 = pretrig + rng.uniform(0.0, 1.0 / fs)
                if effect == "slack_hinges":
                    kr = model.params.k_r * 2 * np.pi * model.params.R / hinges
                    y, tmin, t_slack = tension_only_response(mm, t_i, amp, tau, t0, frow, orow,
                                                             pretension=model.params.hinge_pretension, kappa_r=kr,
                                                             slack_time=True)
                    if plan_id == "soft" and tmin.min() < 0:
                        raise MewInputError("a soft hit slackened a hinge: lower soft_n")
                    info.append({"peak_n": -amp, "pulse_s": tau, "t0_s": t0,
                                 "min_hinge_tension_n": float(tmin.min()),
                                 "slack_hinges": int(np.count_nonzero(tmin < 0)),
                                 "slack_ms": [round(1e3 * float(x), 3) for x in t_slack]})
                else:
                    y = half_sine_response(mm, t_i, amp, tau, t0, frow, orow)
                    info.append({"peak_n": -amp, "pulse_s": tau, "t0_s": t0})
                fr = np.where((t_i >= t0) & (t_i <= t0 + tau),
                              amp * np.sin(np.pi * np.clip(t_i - t0, 0, tau) / tau), 0.0)
                fr = sosfilt(sos, fr)[::OVERSAMPLE]
                y = sosfilt(sos, y, axis=1)[:, ::OVERSAMPLE]
                rms = np.sqrt(np.mean(y**2, axis=1))
                resp[:, k] = gains[:, None] * (y + noise * rms[:, None] * coloured_noise(rng, y.shape))
                force[k] = force_gain * (fr + force_noise * abs(amp) * coloured_noise(rng, fr.shape))
            td = TimeData(fs=fs, force=force, responses={s.name: resp[i] for i, s in enumerate(sensors)},
                          quantities={s.name: "acceleration" for s in sensors})
            runs.append((Run(id=rid, condition=cond, excitation=exc, file=f"{rid}.uff"), td))
            run_truth.append({"id": rid, "effect_on": bool(on), "hits": info, "speed_kmh": v_kmh,
                              "excitation_deg": float(pos)})
    what = {"impact": "hammer test", "roving_hammer": f"roving-hammer test ({len(positions)} positions)",
            "multi_point": f"hammer test at {len(positions)} excitation points"}[test_kind]
    desc = f"FE-truth free-suspension {what}, {hinges} hinges, {len(angles)} radial accelerometers"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path = write_recording(out_dir, desc, sensors, runs)
    truth = {"schema": "mew.fe_truth/1", "generator": "fe", "effect": effect, "level": level, "seed": int(seed),
             "expected": expected_verdict(effect), "value": value, "angle_deg": angle, "hinge_offset_deg": offset,
             "param_error": err, "params": params.to_dict(), "noise": noise, "gain_error": gain_error,
             "sensor_gains": gains.tolist(), "force_gain": force_gain, "n_elements": n_elements,
             "f_modes": f_modes, "fs": fs, "duration": duration, "test_kind": test_kind,
             "sensor_angles_deg": list(angles), "excitation_deg": [float(x) for x in positions], "runs": run_truth}
    return path, truth


__all__ = ["FE_EFFECTS", "FE_TEST_KINDS", "DEFECTS", "DEFECT_FINDING", "make_fe_recording", "calibrate_fe", "fe_model",
           "expected_verdict",
           "coloured_noise", "fe_effect_size"]
