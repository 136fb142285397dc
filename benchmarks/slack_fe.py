"""Tension-only hinges in free tests on the FE truth: the physics, then the diagnosis.

``--physics``: noise-free FE recordings (18 hinges, clasps 0.95 pitch, pre-tension ``--pretension``,
soft and hard hits ``--soft-n`` / ``--hard-n``, exact parameters): per mode, the frequency shift from
the soft to the hard run measured on the FE's H1 FRFs and on three predictions of the library's
``slack_hinges`` term with the truth's parameters (the same common-pole estimator,
:func:`mew.diagnose.slack.fit_poles`, on all): the exact tension-only response per recorded hit
(:func:`mew.diagnose.slack.predict_slack_frf`, what the diagnosis fits), and the describing-function
gains per hit held over the record (the term before, :func:`mew.diagnose.slack.hit_gains`); plus the
relative size of the soft-to-hard FRF change and each prediction's misfit of it.

Default (diagnosis): FE recordings (``make_fe_recording``: 8 sensors, 1 s, 2 hits per run, level
``--level`` noise, 1 % gain errors, 3 % parameter errors) with tension-only hinges at each
``--pretension`` and nulls hit at the same two levels with hinges that never slack (pre-tension 1e7 N:
the same FE wheel, linear), ``--seeds`` each; every recording diagnosed by the full engine (f_max 250
Hz). Scored: ``slack_hinges`` in the verdict (identified), a mismatch signature 'growing with
excitation level' and on which modes, and on the nulls ``slack_hinges`` in the verdict (false alarm).
Rates with exact (Clopper-Pearson) 95 % intervals (scipy's binomtest). Per recording
(``observability``, :func:`observability_table`): the hard hits' slackening from the FE's own time history
(hinges slack, longest spell), the level screen's statistic and bound, and the noise-free twin's level
change over the noise. ``--table A.json [B.json ...]``: the tables of earlier runs' rows, merged. Results to ``--out`` (JSON), table to stdout.
``--reuse PREVIOUS.json``: a recording whose hard run's hit-to-hit scatter is not above its
level-independent noise (:mod:`mew.diagnose.level_noise`) has the observations of the code before
that module, so its verdict is taken from PREVIOUS (marked ``reused``) instead of a new diagnosis.

    python benchmarks/slack_fe.py --physics --pretension 250
    python benchmarks/slack_fe.py --stability
    python benchmarks/slack_fe.py --seeds 6 --pretension 250 300 --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

NULL_PRETENSION = 1e7  # N: hinges that never go slack (the null)
#: a what-if prior sd of the tied gain ratio per coefficient: a hammer whose force spectrum is known to
#: 0.2 % (the FE hammer's noise is 0.2 % of the peak per sample, but coloured, so coherent over the force
#: window: nuisance.force_window_error measures 0.7-1.2 % per run on these recordings, and that is the tie)
TIGHT_PRIOR = 0.002


def fe_recording(out: Path, seed: int, pretension: float, *, level: str = "milder", noise: float | None = None,
                 exact: bool = False, twin: bool = False, n_elements: int = 36, duration: float = 1.0, hits: int = 2,
                 soft_n: float = 200.0, hard_n: float = 1500.0, hinges: int = 18, n_sensors: int = 8,
                 hit_spread: float = 0.2):
    """One FE recording with tension-only hinges at ``pretension`` [N]; ``exact``: no noise, gain or
    parameter errors; ``twin``: no response or force noise, the same seed's gain and parameter errors and
    hits (the generator draws the noise either way, so the random stream and the wheel are the noisy
    recording's). Returns (recording.json path, truth)."""
    from mew.diagnose.fe_synth import make_fe_recording

    kw: dict[str, Any] = dict(noise=0.0, gain_error=0.0, param_error=0.0, force_noise=0.0) if exact else {}
    if twin and not exact:
        kw.update(noise=0.0, force_noise=0.0)
    elif noise is not None and not exact:
        kw["noise"] = noise
    return make_fe_recording(out, "slack_hinges", level, seed, n_sensors=n_sensors, duration=duration, hits=hits,
                             hinges=hinges, soft_n=soft_n, hard_n=hard_n, n_elements=n_elements,
                             slack_pretension_n=pretension, hit_spread=hit_spread, **kw)


def term_spec(params, pretension: float):
    """The ``slack_hinges`` term's spec with the truth's parameters (clasps as the free-run hypothesis)."""
    from mew.diagnose.engine import _spec_from
    from mew.diagnose.slack import SLACK_WIDTH_SHARE

    s = _spec_from(None).with_physics(add=("slack_hinges",), remove=("smeared_foundation",))
    pitch = 360.0 / params.hinges
    return replace(s, params=replace(params, hinge_width_deg=SLACK_WIDTH_SHARE * pitch, hinge_offset_deg=0.0,
                                     hinge_pretension=pretension))


def df_frf(system, obs, freq):
    """The describing-function prediction (the term before): per hit the all-taut system with every
    hinge's spring and dashpot times its gain, H1-averaged with weights |F_k|^2."""
    from mew.diagnose.evaluate import system_frf
    from mew.diagnose.slack import hinge_contributions, hinge_gain_system, hit_gains

    G = hit_gains(system, obs.hits, obs.exc_angle_deg, obs.exc_direction, system_frf)
    contrib = hinge_contributions(system)
    F2 = np.abs(obs.hits.at(freq)) ** 2
    W = F2 / F2.sum(axis=0, keepdims=True)
    H = np.zeros((len(obs.channels), len(freq)), dtype=complex)
    for k in range(G.shape[0]):
        sk = hinge_gain_system(system, G[k], contrib)
        H += W[k] * system_frf(sk, freq, obs.exc_angle_deg, obs.exc_direction, obs.channels, obs.exp_tau_s)
    return H


def physics_table(path: Path, truth: dict[str, Any], f_lo: float = 20.0, f_hi: float = 245.0) -> dict[str, Any]:
    """Per-mode soft-to-hard shifts [half-power bandwidths of the all-taut model] of the FE and the
    predictions (module doc), and the FRF-change sizes and misfits."""
    from mew.diagnose.data import load_observations, read_recording_tolerant
    from mew.diagnose.evaluate import model_modes, predict_frf, run_system
    from mew.diagnose.slack import fit_poles
    from mew.params import WheelParams

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obs = load_observations(read_recording_tolerant(path.parent), (5.0, 250.0))
        params = WheelParams.from_dict(truth["params"])
        spec = term_spec(params, truth["value"])
        taut = replace(spec, params=replace(spec.params, hinge_pretension=NULL_PRETENSION))
        cond = obs.frf[0].condition
        ms, seen = [], []
        for m in model_modes(taut, cond, f_max=f_hi):
            if all(abs(m.f_hz - x) > 0.5 for x in seen):
                seen.append(m.f_hz)
                ms.append(m)
        f0 = np.array([m.f_hz for m in ms])
        z0 = np.array([m.zeta for m in ms])
        bw = 2 * z0 * f0
        H: dict[str, dict[str, np.ndarray]] = {}
        for o in obs.frf:
            f = o.full.freq
            sel = (f > f_lo) & (f < f_hi)
            fr = f[sel]
            H[o.run_id] = {"fe": o.full.H[:, sel], "exact": predict_frf(spec, o, fr),
                           "df": df_frf(run_system(spec, o.condition), o, fr), "f": fr}
    rows = []
    est = {rid: {k: fit_poles(h["f"], h[k], f0, z0)[0] for k in ("fe", "exact", "df")} for rid, h in H.items()}
    for i in range(len(ms)):
        rows.append({"f_hz": round(float(f0[i]), 2), "bandwidth_hz": round(float(bw[i]), 2),
                     **{f"shift_{k}_bw": round(float((est["hard"][k][i] - est["soft"][k][i]) / bw[i]), 4)
                        for k in ("fe", "exact", "df")}})
    d = {k: H["hard"][k] - H["soft"][k] for k in ("fe", "exact", "df")}
    nh = np.linalg.norm(H["soft"]["fe"])
    change = {k: round(float(np.linalg.norm(v) / nh), 4) for k, v in d.items()}
    misfit = {k: round(float(np.linalg.norm(d[k] - d["fe"]) / np.linalg.norm(d["fe"])), 4) for k in ("exact", "df")}
    resid = {f"{rid}_{k}": round(float(np.linalg.norm(h[k] - h["fe"]) / np.linalg.norm(h["fe"])), 4)
             for rid, h in H.items() for k in ("exact", "df")}
    hits = [{"peak_n": round(h["peak_n"], 1), "min_tension_n": round(h.get("min_hinge_tension_n", np.nan), 1)}
            for r in truth["runs"] for h in r["hits"]]
    return {"pretension_n": truth["value"], "modes": rows, "change": change, "misfit": misfit, "residual": resid,
            "hits": hits}


def print_physics(t: dict[str, Any]) -> None:
    print(f"pre-tension {t['pretension_n']:.0f} N; hits {t['hits']}")
    print("| mode f [Hz] | bandwidth [Hz] | FE shift [bw] | exact term [bw] | describing function [bw] |")
    print("|---|---|---|---|---|")
    for r in t["modes"]:
        print(f"| {r['f_hz']:.2f} | {r['bandwidth_hz']:.2f} | {r['shift_fe_bw']:+.3f} | {r['shift_exact_bw']:+.3f} | "
              f"{r['shift_df_bw']:+.3f} |")
    c, m = t["change"], t["misfit"]
    print(f"soft->hard FRF change |dH|/|H|: FE {c['fe']:.3f}, exact term {c['exact']:.3f}, describing function "
          f"{c['df']:.3f}; misfit of the FE change: exact {m['exact']:.3f}, describing function {m['df']:.3f}")
    print(f"FRF residual vs FE (relative): {t['residual']}")


def stability_table(hinges: int = 18, kv_values: tuple[float | None, ...] = (None, 0.0), max_slack: int = 6
                    ) -> list[dict[str, Any]]:
    """Why a hard hit can run away (the issue's 150 N case): the lowest eigenvalue [rad^2/s^2] of
    M^-1 K of the all-taut ``slack_hinges`` model (the baseline parameters, ``hinges`` clasps of 0.999 of
    the pitch, a hinge at the hammer) with the m hinges nearest the hammer slack (their springs and
    dashpots removed), for the baseline's k_v (None) and the given ones, without and with the
    tangential gate (``gated``: a slack hinge also loses its share of the smeared k_v,
    :func:`mew.diagnose.slack.tangential_shares`). Negative: the wheel has no static equilibrium while
    those hinges stay slack, and the response grows as exp(sqrt(-lambda) t)."""
    from mew.diagnose import slack as L
    from mew.diagnose import synth as S

    out = []
    for kv in kv_values:
        p = S.baseline_params(hinges)
        if kv is not None:
            p = replace(p, k_v=kv)
        pitch = 360.0 / hinges
        system = S.truth_system(replace(p, hinge_width_deg=0.999 * pitch, hinge_offset_deg=0.0, hinge_pretension=250.0),
                                "slack_hinges", harmonics=16)
        contrib = L.hinge_contributions(system)
        ang = np.rad2deg(system.context().hinge_angles())
        order = np.argsort(np.abs((ang + 180.0) % 360.0 - 180.0))
        Lc = np.linalg.cholesky(system.M)
        pang, _, owner = L.clasp_points(system)
        pv, _ = system.context().basis.shapes(np.deg2rad(pang), absolute=False)
        sv = L.tangential_shares(system)
        for gated in (False, True):
            for m in range(max_slack + 1):
                g = np.ones(ang.size)
                g[order[:m]] = 0.0
                K = np.real(L.hinge_gain_system(system, g, contrib).K)
                if gated:
                    sel = np.isin(owner, order[:m])
                    K = K - (pv[sel] * sv[sel][:, None]).T @ pv[sel]
                A = np.linalg.solve(Lc, np.linalg.solve(Lc, 0.5 * (K + K.T)).T)
                out.append({"k_v": float(p.k_v), "k_r": float(p.k_r), "slack_hinges": m, "gated": gated,
                            "lowest_eig_rad2_s2": round(float(np.linalg.eigvalsh(0.5 * (A + A.T))[0]), 1)})
    return out


def diagnose_task(task: dict[str, Any]) -> dict[str, Any]:
    """Generate and diagnose one recording (module doc)."""
    from mew.diagnose.engine import diagnose
    from mew.diagnose.level_noise import LEVEL_SCATTER_RATIO
    from mew.errors import MewInputError, MewPhysicsError

    t0 = time.perf_counter()
    row: dict[str, Any] = dict(task)
    with tempfile.TemporaryDirectory() as tmp:
        try:
            path, truth = fe_recording(Path(tmp) / "rec", task["seed"], task["pretension"], level=task["level"],
                                       hit_spread=task.get("hit_spread", 0.2), hinges=task.get("hinges", 18))
        except (MewInputError, MewPhysicsError) as exc:
            row.update(status="not generated", error=str(exc)[:200])
            return row
        row["min_tension_n"] = [round(h["min_hinge_tension_n"], 1) for r in truth["runs"] for h in r["hits"]]
        row["hard_hits"] = hit_slack(truth)
        row["scatter_over_noise"] = scatter_ratio(path)
        twin = None
        if task.get("twin", True):
            twin, _ = fe_recording(Path(tmp) / "twin", task["seed"], task["pretension"], level=task["level"],
                                   twin=True, hit_spread=task.get("hit_spread", 0.2), hinges=task.get("hinges", 18))
        row["observability"] = observability(path, twin)
        if task.get("scatter_only"):
            row["status"] = "scatter only"
            return row
        prev = task.get("reuse")
        if prev is not None and not (row["scatter_over_noise"] or 0.0) > LEVEL_SCATTER_RATIO:
            # below the threshold the observations are those of the code that wrote ``prev`` (no run is
            # re-whitened), so its verdict is carried over, not recomputed (module doc, --reuse)
            row.update({k: v for k, v in prev.items() if k not in ("min_tension_n", "scatter_over_noise")},
                       reused=True)
            return row
        if task.get("no_level_screen"):  # a what-if: the free-run slack candidate fitted on every recording
            from mew.diagnose import level_screen as LS

            LS.SCREEN_REL = float("-inf")
            row["level_screen_off"] = True
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                doc = diagnose(path.parent, plots=False, f_max=250.0)
            except (MewInputError, MewPhysicsError) as exc:
                row.update(status="refused", error=str(exc)[:200])
                return row
    v = doc["verdict"]
    row.update(status="ok", physics=list(v["physics"]), unexplained=v.get("unexplained"),
               seconds=round(time.perf_counter() - t0, 1))
    f = next((f for f in doc["findings"] if f["physics"] == "slack_hinges"), None)
    row["t0_found_n"] = f["parameters"].get("hinge_pretension") if f else None
    if f:  # the candidate's own scores, accepted or not
        row["slack_score"] = {k: f.get(k) for k in ("heldout_error_before", "heldout_error_after", "score")}
    row["heldout_chi2_per_dof"] = v.get("heldout_chi2_per_dof")
    lev = [m for m in doc.get("mismatch", []) if "excitation level" in str(m.get("signature", ""))]
    row["level_modes"] = sorted({str(m.get("mode", "?")) for m in lev})
    row["scatter_modes"] = sorted({str(m.get("mode", "?")) for m in lev if "hit-to-hit scatter" in str(m["signature"])})
    return row


def scatter_ratio(path: Path) -> float | None:
    """The hard run's hit-to-hit channel scatter over its level-independent noise
    (:mod:`mew.diagnose.level_noise`), or None when not compared."""
    from mew.diagnose.data import load_observations, read_recording_tolerant

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        obs = load_observations(read_recording_tolerant(path.parent), (5.0, 250.0))
    ls = [o.level_scatter for o in obs.frf if o.level_scatter is not None]
    return round(float(ls[0].ratio), 3) if ls else None


def load_as_engine(path: Path, f_max: float = 250.0):
    """The Observations the diagnosis starts from (``engine.observations_for_fit`` on its band)."""
    from mew.diagnose import engine as EN
    from mew.diagnose.data import read_recording_tolerant

    rec = read_recording_tolerant(path.parent)
    spec0 = EN._spec_from(None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return EN.observations_for_fit(rec, spec0, EN._band(rec, spec0, f_max))


def _channels(o, names: list[str]):
    """FrfObs ``o`` restricted to the channels ``names`` (their rows of H and of the noise)."""
    idx = [i for i, c in enumerate(o.channels) if c.name in names]
    nz = o.noise
    noise = replace(nz, sigma=nz.sigma[idx], sigma_channel=None if nz.sigma_channel is None else nz.sigma_channel[idx])
    return replace(o, channels=[o.channels[i] for i in idx], full=replace(o.full, H=o.full.H[idx]), noise=noise)


def observability(path: Path, twin_path: Path | None) -> dict[str, Any]:
    """Is the level dependence observable in this recording? The level screen's model-free statistic
    (:mod:`mew.diagnose.level_screen`) on the recording as the diagnosis loads it: r = D / E0 (~1 on a
    linear wheel, sampling sd sqrt(c / N)), the held-out and BIC drop bounds, screened or not; and,
    from the noise-free ``twin`` (the same wheel, gains and hits), the level dependence itself: the
    twin's soft/hard difference whitened by the NOISY recording's noise, with the tied gain profiled,
    over E0 (``effect_over_noise``: the r a noisy recording has on average is ~1 + this; the screen
    needs r >= (1 + SCREEN_REL) / (1 - SCREEN_REL) = 1.051), and the same without the tied gain
    (``effect_over_noise_no_gain``: what of the level change a hammer gain change would take). Pairs:
    the largest bound's; where the engine compares none (channels excluded in one run only) the soft
    and hard run on their common channels (``common_channels``; ``screened`` None: the engine fits)."""
    from mew.diagnose.level_screen import SCREEN_REL, LevelScreen, level_difference, level_screen

    obs = load_as_engine(path)
    scr = level_screen(obs.frf)
    by = {o.run_id: o for o in obs.frf}
    common = None
    if scr is None and {"soft", "hard"} <= set(by):
        # no pair the engine compares: the data-quality screen excluded channels in one run only (e.g.
        # hard hits that slacken very differently read as 'noise only'); compared on the common ones
        names = [c.name for c in by["hard"].channels if c.name in {c.name for c in by["soft"].channels}]
        by = {k: _channels(o, names) for k, o in by.items() if k in ("soft", "hard")}
        d = level_difference(by["soft"], by["hard"])
        if d is None:
            return {"level_screen": None}
        scr = LevelScreen([d], SCREEN_REL)
        common = names
    if scr is None:
        return {"level_screen": None}
    p = max(scr.pairs, key=lambda q: q.rel_bound)
    out: dict[str, Any] = {"ratio": round(p.ratio, 4), "ratio_sd": round(float(np.sqrt(p.c / p.values)), 4),
                           "heldout_drop_bound": round(p.rel_bound, 5), "bic_drop_bound": round(p.bic_bound, 1),
                           "screened": scr.screened if common is None else None, "threshold": SCREEN_REL}
    if common is not None:
        out["common_channels"] = common
    if twin_path is not None:
        tw = {o.run_id: o for o in load_as_engine(twin_path).frf}
        if common is not None:
            tw = {k: _channels(o, common) for k, o in tw.items() if k in ("soft", "hard")}
        s, h = by[p.soft], by[p.hard]
        if p.soft in tw and p.hard in tw and tw[p.hard].full.H.shape == h.full.H.shape:
            d = level_difference(replace(s, full=replace(s.full, H=tw[p.soft].full.H)),
                                 replace(h, full=replace(h.full, H=tw[p.hard].full.H)))
            d0 = level_difference(replace(s, full=replace(s.full, H=tw[p.soft].full.H)),
                                  replace(h, full=replace(h.full, H=tw[p.hard].full.H)), profile_gain=False)
            if d is not None and d0 is not None:
                out["effect_over_noise"] = round(d.D / p.expected, 4)
                out["effect_over_noise_no_gain"] = round(d0.D / p.expected, 4)
                # the level change as the hard run's gain: |c(f)| rms over the compared lines, and the
                # tie's prior sd per coefficient (what the data allow a hammer's runs to differ by)
                f = h.full.freq[np.isin(h.full.freq, h.freq) | np.isin(h.full.freq, s.freq)]
                out["gain_equivalent_rms"] = round(d.gain_rms(f), 5)
                out["gain_prior_sd"] = round(float(d.gain_prior_sd), 5)
                # what if the hammer's gain ratio were known to TIGHT_PRIOR (its force noise alone)
                dt = level_difference(replace(s, full=replace(s.full, H=tw[p.soft].full.H)),
                                      replace(h, full=replace(h.full, H=tw[p.hard].full.H)), gain_prior_sd=TIGHT_PRIOR)
                if dt is not None:
                    out["effect_over_noise_tight_prior"] = round(dt.D / p.expected, 4)
    return out


def hit_slack(truth: dict[str, Any]) -> list[dict[str, Any]]:
    """Per hard hit, from the FE's own time history (``make_fe_recording``'s truth): peak force [N], the
    least hinge tension [N], how many hinges slacken, the longest and the summed slack time [ms]."""
    out = []
    for r in truth["runs"]:
        if r["id"] != "hard":
            continue
        for h in r["hits"]:
            ms = h.get("slack_ms") or []
            out.append({"peak_n": round(h["peak_n"], 1), "min_tension_n": round(h["min_hinge_tension_n"], 1),
                        "slack_hinges": h.get("slack_hinges"), "longest_ms": round(max(ms, default=0.0), 2),
                        "sum_ms": round(float(sum(ms)), 2)})
    return out


def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    """The exact (Clopper-Pearson) 95 % interval of a rate k / n (scipy's binomtest)."""
    from scipy.stats import binomtest

    if n == 0:
        return float("nan"), float("nan")
    ci = binomtest(k, n).proportion_ci(0.95, method="exact")
    return float(ci.low), float(ci.high)


def _group_name(r: dict[str, Any]) -> str:
    name = "null (hinges never slack)" if r["pretension"] >= NULL_PRETENSION else f"T0 = {r['pretension']:.0f} N"
    return f"{name}, {r['level']}, {r.get('hinges', 18)} hinges"


def _span(xs: list[float], fmt: str) -> str:
    xs = [x for x in xs if x is not None]
    if not xs:
        return "-"
    return f"{fmt.format(min(xs))} .. {fmt.format(max(xs))}" if len(xs) > 1 else fmt.format(xs[0])


def summary_table(rows: list[dict[str, Any]]) -> str:
    out = ["| recordings | generated and diagnosed | hinges slack in a hit | slack_hinges named | 95 % interval "
           "(Clopper-Pearson) | level signature | hit-to-hit scatter above the noise | T0 found / truth when named "
           "(median) | hinges slack, harder hit | longest slack [ms] | screened (level screen) | twin's level change / "
           "E0: beyond the tied gain | as a gain change [% rms] | without the gain / E0 |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    from mew.diagnose.level_noise import LEVEL_SCATTER_RATIO

    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(_group_name(r), []).append(r)
    for name, g in groups.items():
        ok = [r for r in g if r["status"] == "ok"]
        k = sum("slack_hinges" in r["physics"] for r in ok)
        lo, hi = clopper_pearson(k, len(ok))
        sig = sum(bool(r["level_modes"]) for r in ok)
        ratio = [r["t0_found_n"] / r["pretension"] for r in ok if r.get("t0_found_n") and "slack_hinges" in r["physics"]]
        med = f"{np.median(ratio):.2f}" if ratio and not name.startswith("null") else "-"
        slack = sum(min(r.get("min_tension_n") or [1.0]) < 0 for r in ok)
        scat = sum((r.get("scatter_over_noise") or 0.0) > LEVEL_SCATTER_RATIO for r in ok)
        hard = [max(r.get("hard_hits") or [{}], key=lambda h: h.get("peak_n", 0.0)) for r in ok]
        obs = [r.get("observability") or {} for r in ok]
        scr = sum(o.get("screened") is True for o in obs)
        gain = [100 * o["gain_equivalent_rms"] for o in obs if o.get("gain_equivalent_rms") is not None]
        out.append(f"| {name} | {len(ok)} of {len(g)} | {slack} of {len(ok)} | {k} of {len(ok)} | "
                   f"{100 * lo:.0f}-{100 * hi:.0f} % | {sig} of {len(ok)} | {scat} of {len(ok)} | {med} | "
                   f"{_span([h.get('slack_hinges') for h in hard], '{}')} | "
                   f"{_span([h.get('longest_ms') for h in hard], '{:.2f}')} | {scr} of {len(ok)} | "
                   f"{_span([o.get('effect_over_noise') for o in obs], '{:.3g}')} | {_span(gain, '{:.2g}')} | "
                   f"{_span([o.get('effect_over_noise_no_gain') for o in obs], '{:.3g}')} |")
    return "\n".join(out)


def merge_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows of several runs, one per recording (seed, pre-tension, level, hinges; the recordings are
    deterministic in these): a later diagnosis replaces an earlier one; a 'scatter only' row adds its
    observability (and the hard hits' slackening) to a diagnosed row, field by field, without its
    verdict; the observability fields a row lacks are kept from the earlier one."""
    out: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        key = (r["seed"], r["pretension"], r["level"], r.get("hinges", 18))
        old = out.get(key)
        if old is None:
            out[key] = dict(r)
            continue
        if r["status"] == "scatter only" and old["status"] != "scatter only":
            new = dict(old)
            new["hard_hits"] = r.get("hard_hits") or old.get("hard_hits")
        else:
            new = dict(r)
        new["observability"] = {**(old.get("observability") or {}), **{
            k: v for k, v in (r.get("observability") or {}).items() if v is not None}}
        out[key] = new
    return list(out.values())


def _per_hit(hh: list[dict[str, Any]], key: str, fmt: str) -> str:
    return " / ".join(fmt.format(h[key]) for h in hh)


def observability_table(rows: list[dict[str, Any]]) -> str:
    """Per recording: the hard hits' slackening (FE time history), the level screen's r and held-out
    bound, the noise-free twin's level change over the noise (tied gain profiled / not), the verdict."""
    out = ["| recording | seed | hard hits [N] | least tension [N] | hinges slack | longest slack [ms] | "
           "r = D / E0 (sd) | held-out bound | screened | twin's level change / noise (no gain) | verdict |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["pretension"], r["seed"])):
        name = "null" if r["pretension"] >= NULL_PRETENSION else f"{r['pretension']:.0f} N"
        if r["status"] not in ("ok", "scatter only"):
            out.append(f"| {name} | {r['seed']} | {r['status']}: {r.get('error', '')[:60]} |||||||||")
            continue
        hh = r.get("hard_hits") or []
        ob = r.get("observability") or {}
        verdict = ", ".join(r.get("physics") or ["none"]) + (" (unexplained)" if r.get("unexplained") else "") \
            if r["status"] == "ok" else "-"
        out.append(
            f"| {name} | {r['seed']} | {_per_hit(hh, 'peak_n', '{:.0f}')} | {_per_hit(hh, 'min_tension_n', '{:.0f}')} | "
            f"{_per_hit(hh, 'slack_hinges', '{}')} | {_per_hit(hh, 'longest_ms', '{:.2f}')} | "
            f"{ob.get('ratio', float('nan')):.3f} ({ob.get('ratio_sd', float('nan')):.3f}) | "
            f"{100 * ob.get('heldout_drop_bound', float('nan')):.2f} % | {ob.get('screened', '-')} | "
            f"{ob.get('effect_over_noise', float('nan')):.4g} ({ob.get('effect_over_noise_no_gain', float('nan')):.4g}) | "
            f"{verdict} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--physics", action="store_true", help="noise-free per-mode shift table only")
    ap.add_argument("--stability", action="store_true",
                    help="lowest eigenvalue of the model with the hinges nearest the hammer slack (k_v as is and 0)")
    ap.add_argument("--pretension", type=float, nargs="+", default=[250.0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--level", nargs="+", default=["milder"], choices=["milder", "concealed"])
    ap.add_argument("--no-nulls", action="store_true")
    ap.add_argument("--hit-spread", type=float, default=0.2, help="hits' amplitude spread (+-, relative)")
    ap.add_argument("--hinges", type=int, default=18, help="hinge count of the FE wheel (default 18)")
    ap.add_argument("--scatter-only", action="store_true",
                    help="generate and measure the hard run's scatter over the level-independent noise only")
    ap.add_argument("--reuse", type=Path, default=None,
                    help="a previous results JSON: recordings whose hard run is not re-whitened (scatter over the "
                         "level-independent noise <= LEVEL_SCATTER_RATIO) take its verdict instead of a diagnosis")
    ap.add_argument("--no-level-screen", action="store_true",
                    help="fit the free-run slack candidate whatever the level screen says (a what-if)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "slack_fe.json")
    ap.add_argument("--table", type=Path, nargs="+", default=None,
                    help="print the tables of these results JSONs (rows merged; with --out: written there too)")
    a = ap.parse_args(argv)
    if a.table:
        rows = merge_rows([r for p in a.table for r in json.loads(p.read_text())["rows"]])
        print(summary_table(rows))
        print()
        print(observability_table(rows))
        if "--out" in (argv if argv is not None else sys.argv):
            a.out.write_text(json.dumps({"rows": rows}, indent=1))
        return 0
    if a.stability:
        print("| k_v [N/m^2] | slack hinges' k_v share gated | hinges slack nearest the hammer | "
              "lowest eigenvalue of M^-1 K [rad^2/s^2] |")
        print("|---|---|---|---|")
        for r in stability_table(a.hinges):
            print(f"| {r['k_v']:.4g} | {r['gated']} | {r['slack_hinges']} | {r['lowest_eig_rad2_s2']:.4g} |")
        return 0
    if a.physics:
        res = []
        for T0 in a.pretension:
            with tempfile.TemporaryDirectory() as tmp:
                path, truth = fe_recording(Path(tmp) / "rec", a.first_seed, T0, exact=True)
                t = physics_table(path, truth)
            print_physics(t)
            res.append(t)
        return 0
    tasks = [{"seed": s, "pretension": T0, "level": lev, "hit_spread": a.hit_spread, "hinges": a.hinges,
              "scatter_only": a.scatter_only, "no_level_screen": a.no_level_screen} for lev in a.level
             for s in range(a.first_seed, a.first_seed + a.seeds)
             for T0 in [*a.pretension, *([] if a.no_nulls else [NULL_PRETENSION])]]  # seed-major: a partial run covers every group
    if a.reuse is not None:
        prev = {(r["seed"], r["pretension"], r["level"], r.get("hinges", 18)): r
                for r in json.loads(a.reuse.read_text())["rows"] if r.get("status") == "ok"}
        for t in tasks:
            t["reuse"] = prev.get((t["seed"], t["pretension"], t["level"], t["hinges"]))
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(max_workers=a.workers) as ex:
        for r in ex.map(diagnose_task, tasks):
            r.pop("reuse", None)
            rows.append(r)
            print(json.dumps(r), flush=True)
            a.out.parent.mkdir(parents=True, exist_ok=True)
            a.out.write_text(json.dumps({"rows": rows}, indent=1))
    print(summary_table(rows))
    print(observability_table(rows))
    print(f"({time.perf_counter() - t0:.0f} s wall, {a.workers} worker(s))")
    return 0


if __name__ == "__main__":
    sys.exit(main())
