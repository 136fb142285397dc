"""Benchmark of the diagnosis: identification and false-alarm rates on synthetic recordings.

For every effect of :data:`mew.diagnose.synth.EFFECTS` and both concealment levels (milder: 0.5
half-power bandwidths or 20 % damping-pattern change at 1 % noise; concealed: 0.25 bandwidths or
10 % at 3 % noise) and ``--seeds`` seeds, a recording is synthesised from a truth the diagnosis is
not told about (:func:`mew.diagnose.synth.make_recording`) and diagnosed against the paper's REF
model (``mew.diagnose.engine.diagnose``). Reported:

* identification rate: ``verdict.physics`` names the truth effect (first or among those accepted:
  both are counted, "first" is the headline);
* detection rate: the verdict is not ``["none"]``;
* false-alarm rate on recordings with nothing missing (parameter error only): verdict not
  ``["none"]``;
* the comparator, sparse regression (pysindy SINDy, STLSQ, PolynomialLibrary(degree=2), the force as
  control input) of the recalibrated baseline's residual dynamics in its modal coordinates: the
  baseline (ring + smeared foundation) is recalibrated on the measured H1 FRFs (k_r, k_v, EI, c_r,
  c_v, least squares whitened by the FRF noise); measured accelerations, band-passed to
  [5, 185] Hz, are projected on its lowest mass-normalised modes (pseudo-inverse of the mode shapes
  at the sensors, as many modes as sensors, n = 1..5); eta and eta_dot follow by integration in
  the frequency domain; the residual eta_ddot - (-Lambda eta - D eta_dot + Phi_f^T u) is fitted by
  SINDy on x = [eta, eta_dot] (each column scaled to unit RMS) with u the force (unit RMS), the
  residual scaled by the RMS of the measured eta_ddot. Statistic: the largest coefficient magnitude
  (0 when STLSQ keeps none); threshold: the 95th percentile over the null recordings of the same
  level (5 % false alarms in-sample); scored on detection (something is missing), not naming.

Generators (``--generator synth fe``, default synth): ``synth`` is :mod:`mew.diagnose.synth` (the
harmonic model the diagnosis is built on); ``fe`` is :mod:`mew.diagnose.fe_synth`, an independent
finite-element truth (other discretisation, integration, hammer, anti-alias filter, coloured noise and
sensor gain errors) that also has effects the library lacks (``foundation_defect``, ``crack``,
``lumped_mass``: a right verdict is ``none`` with ``unexplained``) and the loss factors
``hinge_loss`` / ``ring_loss``. Rows are per generator; for the defects "ident%" is the share named
``none`` and "unexpl%" the share flagged unexplained (the adequacy rule's detection rate).

``--test-kind`` (impact, burst_random, random, sine_sweep, roving_hammer, multi_point) measures every
recording that way (mew.diagnose.synth.make_recording's ``test_kind``; results in
diagnose_<kind>.json); the fe generator writes impact, roving_hammer (``--positions`` hammer positions,
default 6, one fixed sensor at 0 deg) and multi_point (10 sensors, the hammer at 0, 137 and 251 deg).

Thresholds calibrated on the other generator (``calibration_across`` in the JSON, second table): from
one generator's nulls, the adequacy allowance s (smallest s >= 1 leaving <= 5 % of them flagged) and
the BIC floor (smallest floor leaving <= 5 % of them with a candidate that passes the F-test, the
engine's 5 % relative-drop floor and that floor); both applied to the other generator's recordings
(re-scored from each recording's stored first-round candidate tests, so the first-named term under
the calibrated floor), with two-sided 95 % Clopper-Pearson intervals, per level and data type.

Long runs: tasks run seed-major (every cell's seed S before any seed S + 1), every finished recording
is appended to ``--partial`` (JSON lines; ``--resume`` skips what it holds, ``--summarize-only``
summarises it), ``--stop-after T`` starts no recording after T s, so a run cut short is still the
first seeds of the full benchmark. Each row records its CPU seconds; the summary's
``estimated_full_min`` is the mean CPU per recording x the planned recordings / the workers (an idle
machine). The workers are one ProcessPoolExecutor for the whole run: imports (numpy, scipy, sdypy,
mew: ~2 s per process idle) are paid once per worker, not per recording.

Usage: ``python benchmarks/diagnose.py [--quick | --seeds N] [--workers 2] [--duration 1.5]
[--effects E ...] [--levels L ...] [--first-seed S] [--generator synth fe] [--no-sindy] [--estimate]
[--stop-after T] [--resume] [--summarize-only]`` (seeds
S .. S + N - 1, default 1000);
``--selftest`` runs the harness with a trivial stand-in diagnosis (verdict from the comparator's
own recalibrated residual, never the truth) to check the plumbing without the engine.
Writes ``benchmarks/results/diagnose.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
import traceback
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

# one BLAS thread per worker process: the pool supplies the parallelism
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from mew.diagnose import fe_synth as FS  # noqa: E402
from mew.diagnose import synth as S  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "diagnose.json"
SINDY_THRESHOLD = 0.02  # STLSQ threshold on normalised coefficients
SINDY_BAND = (20.0, 230.0)  # Hz, band-pass before the modal projection
FIT_BAND = (5.0, 230.0)  # Hz, recalibration lines
HIT_WINDOW_S = 0.5  # s of each hit used by the comparator (the response has decayed to ~e^-5 by then)
DECIMATE = 2  # keep every 2nd sample for the regression (the band ends far below fs / 4)


# ------------------------------------------------------------------------------------------------
# the comparator: recalibrated baseline + SINDy on its modal residual
# ------------------------------------------------------------------------------------------------


def _baseline_system(params, harmonics: int = 12):
    return S.truth_system(params, None, harmonics=harmonics)


def recalibrate(rec, runs_data, base_params, harmonics: int = 12):
    """Least-squares fit of k_r, k_v, EI, c_r, c_v of the baseline to the runs' H1 FRFs.

    Residual (H_model - H_meas) / sigma on every other line of FIT_BAND, sigma from the hit-to-hit
    scatter (floored at 5 % of the row's median). Returns (params, normalised error before, after).
    """
    from dataclasses import replace

    from scipy.optimize import least_squares

    from mew.io import estimate_frf

    angles = tuple(s.angle_deg for s in rec.sensors)
    frfs = []
    for td in runs_data.values():
        fr = estimate_frf(td)
        keep = (fr.freq >= FIT_BAND[0]) & (fr.freq <= FIT_BAND[1])
        idx = np.flatnonzero(keep)[::2]
        sig = np.sqrt(fr.noise_var[:, idx]) if fr.noise_var is not None else np.abs(fr.H[:, idx]) * 0.01
        sig = np.maximum(sig, 0.05 * np.median(sig, axis=1, keepdims=True))
        frfs.append((fr.freq[idx], fr.H[:, idx], sig))
    names = ("k_r", "k_v", "EI", "c_r", "c_v")

    def params_of(x):
        return replace(base_params, **{k: getattr(base_params, k) * (1.0 + xi) for k, xi in zip(names, x)})

    def resid(x):
        sysm = _baseline_system(params_of(x), harmonics)
        out = []
        for f, H, sig in frfs:
            Hm = S.grid_frf(sysm, angles, np.concatenate([[0.0], f]))[:, 1:]
            d = (Hm - H) / sig
            out.append(np.concatenate([d.real.ravel(), d.imag.ravel()]))
        return np.concatenate(out)

    r0 = resid(np.zeros(5))
    sol = least_squares(resid, np.zeros(5), x_scale=0.03, diff_step=1e-4, max_nfev=40)
    return params_of(sol.x), float(np.mean(r0**2)), float(np.mean(sol.fun**2))


def _bandpass(x: np.ndarray, fs: float, band: tuple[float, float], integrate: int = 0) -> np.ndarray:
    """Band-pass (FFT brick wall) along the last axis, optionally integrated ``integrate`` times."""
    n = x.shape[-1]
    X = np.fft.rfft(x, axis=-1)
    f = np.fft.rfftfreq(n, 1.0 / fs)
    m = (f >= band[0]) & (f <= band[1])
    X[..., ~m] = 0.0
    if integrate:
        w = 2j * np.pi * np.where(m, f, 1.0)
        X = X / w**integrate
    return np.fft.irfft(X, n=n, axis=-1)


def sindy_statistic(rec_dir: Path, harmonics: int = 12) -> dict[str, float]:
    """The comparator's detection statistic for one recording (see module docstring)."""
    import pysindy as ps

    from mew.io import load_run, read_recording
    from mew.linear import point_rows

    rec = read_recording(rec_dir)
    runs_data = {r.id: load_run(rec, r) for r in rec.runs if r.file and r.file.endswith(".uff")
                 and not r.id.endswith("_frf")}
    base = S.baseline_params(int(rec.runs[0].condition.get("hinges", 12)))
    params, e0, e1 = recalibrate(rec, runs_data, base, harmonics)
    sysm = _baseline_system(params, harmonics)
    M, K, C = sysm.M, np.real(sysm.mats.K), sysm.C
    import scipy.linalg as sla

    lam, V = sla.eigh(K, M)
    n_modes = min(len(rec.sensors), 10)
    Phi = V[:, :n_modes]  # mass-normalised: Phi^T M Phi = I
    Lam = lam[:n_modes]
    D = Phi.T @ C @ Phi
    rows = np.array([point_rows(sysm, s.angle_deg, "radial") for s in rec.sensors])
    Ps = rows @ Phi
    Pinv = np.linalg.pinv(Ps)
    phif = Phi.T @ point_rows(sysm, 0.0, "radial")
    angles = tuple(s.angle_deg for s in rec.sensors)
    xs, xds, us, etadds = [], [], [], []
    for td in runs_data.values():
        fs, N = td.fs, td.n_samples
        n_keep = int(HIT_WINDOW_S * fs)
        f = np.fft.rfftfreq(N, 1.0 / fs)
        w = 2 * np.pi * f
        band = (f >= SINDY_BAND[0]) & (f <= SINDY_BAND[1])
        # the baseline's response of the modes left out (residual modes): H_full - H_retained
        H_full = S.grid_frf(sysm, angles, f)
        Z = (Lam[None, :, None] * np.eye(n_modes)[None] - (w**2)[:, None, None] * np.eye(n_modes)[None]
             + 1j * w[:, None, None] * D[None])
        H_ret = (Ps @ np.linalg.solve(Z, np.broadcast_to(phif, (len(f), n_modes))[..., None])[..., 0].T
                 * -(w**2)[None, :])
        H_trunc = H_full - H_ret
        iw = np.where(band, 1j * w, 1.0)
        for k in range(td.n_hits):
            A = np.fft.rfft(np.stack([td.responses[s.name][k] for s in rec.sensors]), axis=1)
            U = np.fft.rfft(td.force[k])
            A = (A - H_trunc * U[None, :]) * band[None, :]
            U = U * band
            p = int(np.argmax(np.abs(td.force[k])))
            lo = max(p - int(0.02 * fs), 0)
            seg = slice(lo, lo + n_keep, DECIMATE)
            acc, vel, dis = (np.fft.irfft(A / iw[None, :] ** j, n=N, axis=1)[:, seg] for j in (0, 1, 2))
            u = np.fft.irfft(U, n=N)[None, seg]
            eta, etad, etadd = Pinv @ dis, Pinv @ vel, Pinv @ acc
            resid = etadd - (-(Lam[:, None] * eta) - D @ etad + phif[:, None] * u)
            xs.append(np.vstack([eta, etad]).T)
            xds.append(np.vstack([np.zeros_like(eta), resid]).T)
            us.append(u.T)
            etadds.append(etadd)
    X = np.vstack(xs)
    sx = X.std(axis=0)
    su = np.vstack(us).std()
    # one scale for the residual: the RMS of the measured modal accelerations over all retained modes
    # (per mode would blow up the modes the hammer does not excite)
    acc_rms = float(np.sqrt(np.mean(np.hstack(etadds) ** 2)))
    res_rms = float(np.sqrt(np.mean(np.vstack([xd[:, n_modes:] for xd in xds]) ** 2)))
    xs_s = [x / sx for x in xs]
    us_s = [u / su for u in us]
    xds_s = [np.hstack([xd[:, :n_modes], xd[:, n_modes:] / acc_rms]) for xd in xds]
    dt = DECIMATE / next(iter(runs_data.values())).fs
    model = ps.SINDy(optimizer=ps.STLSQ(threshold=SINDY_THRESHOLD, alpha=1e-6),
                     feature_library=ps.PolynomialLibrary(degree=2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(xs_s, t=dt, x_dot=xds_s, u=us_s)
    coef = np.asarray(model.coefficients())[n_modes:]
    stat = float(np.max(np.abs(coef))) if coef.size else 0.0
    return {"stat": stat, "active_terms": int(np.sum(np.abs(coef) > 0)), "recal_chi2_before": e0,
            "recal_chi2_after": e1, "residual_rms": res_rms / acc_rms}


# ------------------------------------------------------------------------------------------------
# one task
# ------------------------------------------------------------------------------------------------


def _standin_diagnose(rec_dir: Path, sindy: dict[str, float]) -> dict[str, Any]:
    """A trivial stand-in for the engine (--selftest only): 'none' unless the recalibrated
    baseline's FRF misfit is well above the noise, then a fixed guess."""
    verdict = ["none"] if sindy["recal_chi2_after"] < 3.0 else ["hysteretic_damping"]
    return {"schema": "mew.diagnosis/1", "verdict": {"physics": verdict, "confidence": 0.0, "unexplained": False}}


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Synthesise one recording, diagnose it, compute the comparator's statistic."""
    warnings.simplefilter("ignore")
    effect, level, seed = task["effect"], task["level"], task["seed"]
    gen = task.get("generator", "synth")
    tmp = Path(tempfile.mkdtemp(prefix="mewbench_"))
    out: dict[str, Any] = {"generator": gen, "effect": effect, "level": level, "seed": seed}
    c_start = time.process_time()
    try:
        t0 = time.perf_counter()
        kind = task.get("test_kind", "impact")
        # roving hammer: the layout's angles (``--positions`` of them) are the hammer positions
        layout = {"n_sensors": task["positions"]} if kind == "roving_hammer" and task.get("positions") else {}
        if gen == "fe":
            if kind not in FS.FE_TEST_KINDS:
                raise ValueError(f"the fe generator writes {', '.join(FS.FE_TEST_KINDS)} tests only, not {kind}")
            path, truth = FS.make_fe_recording(tmp / "rec", effect, level, seed, duration=task["duration"],
                                               hits=task["hits"], test_kind=kind, **layout)
            out["calibration"] = {"value": truth["value"], "angle_deg": truth["angle_deg"]}
        else:
            path, truth = S.make_recording(tmp / "rec", effect, level, seed, duration=task["duration"],
                                           hits=task["hits"], test_kind=kind, **layout)
            cal = truth["calibration"]
            out["calibration"] = None if cal is None else {k: cal.get(k) for k in ("parameter", "value", "achieved",
                                                                                    "mode", "metric")}
        out["synth_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if not task.get("sindy", True):
            out["sindy"] = {"stat": float("nan"), "error": "skipped (--no-sindy)"}
        elif kind != "impact":  # the comparator reads hammer hits only (a shaker's long record is not its input)
            out["sindy"] = {"stat": float("nan"), "error": f"comparator not run on {kind} recordings"}
        else:
            try:
                out["sindy"] = sindy_statistic(path.parent)
            except Exception as exc:  # noqa: BLE001 - a failed comparator run is recorded, not fatal
                out["sindy"] = {"stat": float("nan"), "error": f"{type(exc).__name__}: {exc}"}
        out["sindy_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        if task["selftest"]:
            res = _standin_diagnose(path.parent, out["sindy"])
        else:
            from mew.diagnose.engine import diagnose

            res = diagnose(path.parent, plots=False)
        out["engine_s"] = time.perf_counter() - t0
        v = res.get("verdict", {})
        out.update(engine_record(res))
        out["verdict"] = list(v.get("physics", ["none"]))
        out["unexplained"] = bool(v.get("unexplained", False))
        out["confidence"] = v.get("confidence")
        out["heldout_chi2_per_dof"] = v.get("heldout_chi2_per_dof")
        out["noise_band_99"] = v.get("noise_band_99")
    except Exception as exc:  # noqa: BLE001 - recorded per task
        out["verdict"] = ["error"]
        out["error"] = f"{type(exc).__name__}: {exc}"
        # a recording the generator refuses with its reason (a slack truth that runs away): not generated,
        # counted apart from the diagnosis' errors
        out["not_generated"] = str(exc).startswith(S.NOT_GENERATED)
        out["traceback"] = traceback.format_exc(limit=4)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out["cpu_s"] = time.process_time() - c_start  # this worker's CPU seconds for the whole task
    out["load_avg"] = os.getloadavg()[0]
    return out


def engine_record(doc: dict[str, Any]) -> dict[str, Any]:
    """What the summary re-scores from a diagnosis: the data type, the adequacy ratio (held-out
    chi2/dof over the upper edge of its 99 % band: flagged at allowance s when ratio > s) and every
    library candidate's first-round test (p value, BIC drop, relative held-out drop, held-out chi2)."""
    v = doc.get("verdict", {})
    band = v.get("noise_band_99") or [None, None]
    red = v.get("heldout_chi2_per_dof")
    ratio = red / band[1] if red is not None and band[1] else float("nan")
    cands = []
    for f in doc.get("findings", []):
        sc = f.get("score", {})
        if "chi2_heldout" not in sc or str(f.get("physics", "")).startswith("field:"):
            continue
        cands.append({"physics": f["physics"], "p": sc.get("p_value"), "bic": sc.get("bic_drop"),
                      "rel": sc.get("relative_drop"), "chi2_heldout": sc.get("chi2_heldout")})
    return {"data_type": v.get("adequacy", {}).get("data_type"), "ratio": ratio, "candidates": cands,
            "timings": doc.get("timings_s", {})}


# ------------------------------------------------------------------------------------------------
# scoring
# ------------------------------------------------------------------------------------------------


def _rate(xs: list[bool]) -> float:
    return float(np.mean(xs)) if xs else float("nan")


def summarise(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates per generator, effect and level; the comparator's thresholds from the null recordings."""
    gens = sorted({r.get("generator", "synth") for r in results}, key=("synth", "fe").index)
    out: dict[str, Any] = {"sindy_thresholds": {}, "rows": []}
    for g in gens:
        part = summarise_one([r for r in results if r.get("generator", "synth") == g])
        out["sindy_thresholds"].update({f"{g}/{k}": v for k, v in part["sindy_thresholds"].items()})
        out["rows"] += [{"generator": g, **row} for row in part["rows"]]
    return out


def summarise_one(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Rates per effect and level of one generator (see :func:`summarise`)."""
    levels = sorted({r["level"] for r in results}, key=list(S.LEVELS).index)
    thresholds: dict[str, float] = {}
    for lv in levels:
        null = [r["sindy"]["stat"] for r in results if r["effect"] is None and r["level"] == lv
                and "sindy" in r and math.isfinite(r["sindy"]["stat"])]
        thresholds[lv] = float(np.percentile(null, 95)) if null else float("nan")
    rows = []
    known = list(dict.fromkeys([*S.EFFECTS, *FS.FE_EFFECTS]))
    effects = [None] + [e for e in known if any(r["effect"] == e for r in results)]
    for eff in effects:
        for lv in levels:
            rs = [r for r in results if r["effect"] == eff and r["level"] == lv]
            if not rs:
                continue
            ok = [r for r in rs if r["verdict"] != ["error"]]
            detect = [r["verdict"] != ["none"] for r in ok]
            st = [r["sindy"]["stat"] for r in rs if "sindy" in r and math.isfinite(r["sindy"]["stat"])]
            sdet = [s > thresholds[lv] for s in st]
            n_gen = sum(bool(r.get("not_generated")) for r in rs)
            row: dict[str, Any] = {"effect": eff or "none", "level": lv, "n": len(rs),
                                   "errors": len(rs) - len(ok) - n_gen, "not_generated": n_gen,
                                   "engine_detect": _rate(detect), "sindy_detect": _rate(sdet),
                                   "engine_s_mean": _rate([r.get("engine_s", float("nan")) for r in ok]),
                                   "generate_s_mean": _rate([r.get("synth_s", float("nan")) for r in ok]),
                                   "unexplained": _rate([bool(r.get("unexplained", False)) for r in ok])}
            if eff is None:
                row["engine_false_alarm"] = row["engine_detect"]
                row["sindy_false_alarm"] = row["sindy_detect"]
            else:
                want = FS.expected_verdict(eff)
                row["identified_first"] = _rate([r["verdict"][:1] == [want] for r in ok])
                row["identified_any"] = _rate([want in r["verdict"] for r in ok])
            rows.append(row)
    return {"sindy_thresholds": thresholds, "rows": rows}


#: effects the library lacks (no term names them): a right verdict flags the residual ``unexplained``
LACKING = ("foundation_defect", "crack", "lumped_mass")
ALPHA = 0.01  # the engine's significance level (Bonferroni over the candidates)


def first_verdict(r: dict[str, Any], bic_min: float, min_rel: float) -> str:
    """The first-round verdict of recording ``r`` under acceptance floors (bic_min, min_rel): among
    the library candidates with p < ALPHA / candidates, BIC drop > bic_min and relative held-out drop
    > min_rel, the one of least held-out chi2; ``none`` when there is none. With the engine's floors
    this is its own first pick (the engine's first round, re-scored from the stored tests)."""
    cands = r.get("candidates") or []
    n = max(len(cands), 1)
    ok = [c for c in cands if c["p"] is not None and c["bic"] is not None and c["rel"] is not None
          and c["p"] < ALPHA / n and c["bic"] > bic_min and c["rel"] > min_rel]
    return min(ok, key=lambda c: c["chi2_heldout"])["physics"] if ok else "none"


def calibrated_bic_floor(nulls: list[dict[str, Any]], min_rel: float, rate: float = 0.05) -> float:
    """Smallest BIC floor (>= 0) that leaves at most ``rate`` of the null recordings ``nulls`` with a
    candidate passing the F-test, the relative-drop floor and that BIC floor (a false alarm)."""
    best = []
    for r in nulls:
        cands = r.get("candidates") or []
        n = max(len(cands), 1)
        b = [c["bic"] for c in cands if c["p"] is not None and c["bic"] is not None and c["rel"] is not None
             and c["p"] < ALPHA / n and c["rel"] > min_rel]
        best.append(max(b) if b else -math.inf)
    if not best:
        return float("nan")
    k = int(math.floor(rate * len(best)))  # this many nulls may still pass
    srt = sorted(best, reverse=True)
    return float(max(0.0, srt[k])) if k < len(srt) else 0.0


def calibration_across(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Thresholds calibrated on one generator's nulls, applied to the other's recordings (and to its
    own, for comparison): the adequacy allowance s (smallest s >= 1 leaving <= 5 % of the nulls
    flagged, :func:`adequacy.allowance`) and the BIC floor at the engine's relative-drop floor
    (:func:`calibrated_bic_floor`). Per target generator: false alarms and adequacy flags on its nulls,
    first-named identification of library effects and flags on effects the library lacks, each
    k / n with a two-sided 95 % Clopper-Pearson interval."""
    from adequacy import allowance, interval95

    from mew.diagnose.calibration import FRF_RULES

    rule = FRF_RULES["time_history"]
    ok = [r for r in results if r["verdict"] != ["error"] and math.isfinite(r.get("ratio", float("nan")))]
    gens = [g for g in ("synth", "fe") if any(r["generator"] == g for r in ok)]

    def rate(k: int, n: int) -> dict[str, Any]:
        lo, hi = interval95(k, n) if n else (float("nan"), float("nan"))
        return {"k": k, "n": n, "rate": k / n if n else float("nan"), "ci95": [lo, hi]}

    out: dict[str, Any] = {"engine_rule": {"bic_min": rule.bic_min, "min_rel_drop": rule.min_rel_drop,
                                           "adequacy_scale": rule.adequacy_scale}, "by": []}
    for src in gens:
        src_nulls = [r for r in ok if r["generator"] == src and r["effect"] is None]
        s = allowance([r["ratio"] for r in src_nulls])
        b = calibrated_bic_floor(src_nulls, rule.min_rel_drop)
        for tgt in gens:
            for lv in sorted({r["level"] for r in ok if r["generator"] == tgt}, key=list(S.LEVELS).index):
                part = [r for r in ok if r["generator"] == tgt and r["level"] == lv]
                nulls = [r for r in part if r["effect"] is None]
                lib = [r for r in part if r["effect"] is not None and r["effect"] not in LACKING]
                lack = [r for r in part if r["effect"] in LACKING]
                row = {"calibrated_on": src, "applied_to": tgt, "level": lv,
                       "data_types": sorted({str(r.get("data_type")) for r in part}),
                       "allowance": s, "bic_floor": b,
                       "false_alarm": rate(sum(first_verdict(r, b, rule.min_rel_drop) != "none" for r in nulls),
                                           len(nulls)),
                       "nulls_flagged": rate(sum(r["ratio"] > s for r in nulls), len(nulls)),
                       "identified_first": rate(sum(first_verdict(r, b, rule.min_rel_drop) == FS.expected_verdict(
                           r["effect"]) for r in lib), len(lib)),
                       "lacking_flagged": rate(sum(r["ratio"] > s for r in lack), len(lack)),
                       "effects_flagged": rate(sum(r["ratio"] > s for r in lib), len(lib))}
                out["by"].append(row)
    return out


def _ci(d: dict[str, Any]) -> str:
    if not d["n"]:
        return "-"
    return f"{d['k']}/{d['n']} = {100 * d['rate']:.0f} % [{100 * d['ci95'][0]:.0f}, {100 * d['ci95'][1]:.0f}]"


def calibration_table(cal: dict[str, Any]) -> str:
    """The printed table of :func:`calibration_across`."""
    lines = ["| thresholds from | applied to | level | allowance s | BIC floor | false alarms (nulls) | nulls flagged "
             "| library effects named first | effects flagged | lacking effects flagged |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in cal["by"]:
        lines.append(f"| {r['calibrated_on']} nulls | {r['applied_to']} | {r['level']} | {r['allowance']:.3g} | "
                     f"{r['bic_floor']:.3g} | {_ci(r['false_alarm'])} | {_ci(r['nulls_flagged'])} | "
                     f"{_ci(r['identified_first'])} | {_ci(r['effects_flagged'])} | {_ci(r['lacking_flagged'])} |")
    e = cal["engine_rule"]
    lines.append(f"(the engine ships BIC > {e['bic_min']:g}, relative drop > {e['min_rel_drop']:g}, allowance "
                 f"{e['adequacy_scale']:g}; 95 % intervals two-sided Clopper-Pearson)")
    return "\n".join(lines)


def markdown_table(results: list[dict[str, Any]]) -> str:
    """The README's table: per effect (rows) and generator x level (columns) the recordings whose
    first-named term is the truth's (nulls: named something, a false alarm; defects no term names:
    their spatial field named anywhere in the verdict, and first), as k/n, and how many of them were
    flagged ``unexplained`` (the adequacy rule) in brackets when any."""
    ok = [r for r in results if r["verdict"] != ["error"]]
    cols = [(g, lv) for g in ("synth", "fe") for lv in S.LEVELS if any(r["generator"] == g and r["level"] == lv
                                                                      for r in ok)]
    effects = [None] + [e for e in dict.fromkeys([*S.EFFECTS, *FS.FE_EFFECTS]) if any(r["effect"] == e for r in ok)]
    head = "| effect (right verdict) | " + " | ".join(f"{g}, {lv}" for g, lv in cols) + " |"
    lines = [head, "|---|" + "---|" * len(cols)]
    for e in effects:
        want = FS.expected_verdict(e)
        cells = []
        for g, lv in cols:
            rs = [r for r in ok if r["generator"] == g and r["level"] == lv and r["effect"] == e]
            if not rs:
                cells.append("-")
                continue
            k = sum((r["verdict"] != ["none"]) if e is None else (r["verdict"][:1] == [want]) for r in rs)
            u = sum(bool(r.get("unexplained")) for r in rs)
            if want != e and e is not None:  # a defect: its field anywhere in the verdict, and first
                k_any = sum(want in r["verdict"] for r in rs)
                cells.append(f"{k_any}/{len(rs)} ({k} first)" + (f" [{u} unexpl.]" if u else ""))
            else:
                cells.append(f"{k}/{len(rs)}" + (f" [{u} unexpl.]" if u else ""))
        name = "nothing missing (false alarms)" if e is None else (e if want == e else f"{e} ({want})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _pct(x: float) -> str:
    return "   -" if x is None or not math.isfinite(x) else f"{100 * x:4.0f}"


def table(summary: dict[str, Any]) -> str:
    """The printed table."""
    lines = [f"{'gen':5s} {'effect':20s} {'level':10s} {'n':>3s} {'ident%':>7s} {'any%':>5s} {'detect%':>8s} "
             f"{'sindy%':>7s} {'unexpl%':>8s} {'err':>4s} {'ngen':>4s} {'eng_s':>6s} {'gen_s':>6s}"]
    for r in summary["rows"]:
        if r["effect"] == "none":
            ident = anyp = "  (FA)"
        else:
            ident, anyp = _pct(r["identified_first"]), _pct(r["identified_any"])
        lines.append(f"{r.get('generator', 'synth'):5s} {r['effect']:20s} {r['level']:10s} {r['n']:3d} {ident:>7s} {anyp:>5s} "
                     f"{_pct(r['engine_detect']):>8s} {_pct(r['sindy_detect']):>7s} {_pct(r['unexplained']):>8s} "
                     f"{r['errors']:4d} {r.get('not_generated', 0):4d} "
                     f"{r['engine_s_mean']:6.1f} {r['generate_s_mean']:6.1f}")
    lines.append("ngen: recordings the generator refused with its reason (a slack truth that runs away), not "
                 "diagnosed and not counted in n's rates")
    lines.append("unexpl%: verdicts that call the remaining residual above the noise (adequacy test); for the "
                 "FE defects (no term names them) ident% counts the spatial field that names them (field:foundation, "
                 "field:ring for a crack, field:mass) and unexpl% is the adequacy rule's detection")
    lines.append("none rows: detect% is the engine's false-alarm rate, sindy% the comparator's (threshold "
                 "= 95th percentile of its null statistic: " +
                 ", ".join(f"{k} {v:.3g}" for k, v in summary["sindy_thresholds"].items()) + ")")
    return "\n".join(lines)


def estimate(tasks: list[dict[str, Any]], workers: int) -> int:
    """Time one task per (generator, effect) (the first level and seed asked for) in this process and
    print the estimated wall time of ``tasks`` on ``workers`` processes: per (generator, effect) its
    measured seconds (synthesis + comparator + engine) times its number of tasks, summed, divided by
    the workers (the pool keeps them busy). Printed from CPU seconds (the time on an otherwise idle
    machine) and from wall seconds (this machine as loaded now)."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for t in tasks:
        groups.setdefault((t["generator"], t["effect"]), []).append(t)
    total, total_cpu, lines = 0.0, 0.0, []
    for (gen, eff), ts in groups.items():
        t0, c0 = time.perf_counter(), time.process_time()
        r = run_task(ts[0])
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        total += wall * len(ts)
        total_cpu += cpu * len(ts)
        lines.append(f"| {gen} | {eff} | {ts[0]['level']} | {cpu:.1f} | {wall:.1f} | {r.get('engine_s', float('nan')):.1f} "
                     f"| {len(ts)} | {','.join(r['verdict'])} |")
        print(lines[-1], flush=True)
    print("\n| generator | effect | level | CPU s | wall s | engine s | tasks | verdict |\n|---|---|---|---|---|---|---|---|")
    print("\n".join(lines))
    w = max(workers, 1)
    print(f"\nestimated: {len(tasks)} recordings on {w} workers: {total_cpu / 60 / w:.1f} min from CPU seconds "
          f"(an idle machine), {total / 60 / w:.1f} min from wall seconds (load average now "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds per effect and level (default 20)")
    ap.add_argument("--quick", action="store_true", help="3 seeds per effect and level")
    ap.add_argument("--selftest", action="store_true", help="harness check with a trivial stand-in diagnosis")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=None,
                    help="record length [s] (default 1.5 per hit; shaker kinds: the generator's 32 s)")
    ap.add_argument("--test-kind", default="impact", choices=S.TEST_KINDS,
                    help="how the recordings are measured (mew.diagnose.synth.TEST_KINDS; default impact; "
                         "slack_hinges is generated for impact only)")
    ap.add_argument("--hits", type=int, default=3)
    ap.add_argument("--positions", type=int, default=6,
                    help="roving_hammer: hammer positions (the one sensor at 0 deg; default 6)")
    ap.add_argument("--effects", nargs="*", default=None, help="subset of effects (default: all)")
    ap.add_argument("--levels", nargs="*", default=list(S.LEVELS))
    ap.add_argument("--first-seed", type=int, default=1000,
                    help="seeds are first-seed .. first-seed + N - 1 (default 1000; develop on others)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    ap.add_argument("--generator", nargs="+", choices=("synth", "fe"), default=["synth"],
                    help="truth generator(s): synth (harmonic model) and/or fe (finite elements)")
    ap.add_argument("--no-sindy", action="store_true", help="skip the SINDy comparator (faster)")
    ap.add_argument("--estimate", action="store_true",
                    help="time one recording per generator and effect (first level and seed, one process) and "
                         "print the estimated time of the run asked for, without running it")
    ap.add_argument("--partial", type=Path, default=None,
                    help="JSON-lines log of finished recordings (default: --out with .partial.jsonl)")
    ap.add_argument("--resume", action="store_true", help="skip the recordings already in --partial")
    ap.add_argument("--stop-after", type=float, default=None,
                    help="start no new recording after this many seconds; summarise what is done")
    ap.add_argument("--summarize-only", action="store_true", help="summarise --partial without running anything")
    args = ap.parse_args(argv)
    if args.partial is None:
        args.partial = args.out.with_suffix(".partial.jsonl")
    seeds = 3 if args.quick else (2 if args.selftest and args.seeds == 20 else args.seeds)
    if args.test_kind != "impact" and args.out == RESULTS:
        args.out = RESULTS.with_name(f"diagnose_{args.test_kind}.json")
    if args.duration is None:
        args.duration = None if args.test_kind in S.SHAKER_KINDS else 1.5
    tasks = []
    for gen in args.generator:
        known = FS.FE_EFFECTS if gen == "fe" else S.EFFECTS
        chosen = [e for e in (args.effects if args.effects else known) if e in known]
        if args.test_kind != "impact":
            chosen = [e for e in chosen if e != "slack_hinges"]  # generated for impact tests only
        effects = [None] + chosen
        tasks += [{"generator": gen, "effect": e, "level": lv, "seed": s, "duration": args.duration,
                   "hits": args.hits, "selftest": args.selftest, "sindy": not args.no_sindy,
                   "test_kind": args.test_kind, "positions": args.positions}
                  for lv in args.levels for e in effects for s in range(args.first_seed, args.first_seed + seeds)]
    # seed-major order: a run stopped early (--stop-after) has the same seeds of every cell done
    tasks.sort(key=lambda t: (t["seed"], t["generator"], t["level"]))
    if args.estimate:
        return estimate(tasks, args.workers)
    if args.summarize_only:
        results = [json.loads(line) for line in args.partial.read_text().splitlines() if line.strip()]
        return finish(args, results, seeds, float("nan"), len(tasks))
    done: list[dict[str, Any]] = []
    if args.resume and args.partial.exists():
        done = [json.loads(line) for line in args.partial.read_text().splitlines() if line.strip()]

    def key(t: dict[str, Any]) -> tuple:
        return (t["generator"], t["level"], str(t["effect"]), t["seed"])

    have = {key(r) for r in done}
    todo = [t for t in tasks if key(t) not in have]
    print(f"{len(tasks)} recordings ({seeds} seeds, generators {', '.join(args.generator)}, test kind "
          f"{args.test_kind}, {len(args.levels)} levels), {len(todo)} to run, {args.workers} workers", flush=True)
    t0 = time.perf_counter()
    results = [r for r in done if key(r) in {key(t) for t in tasks}]
    args.partial.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(max_workers=args.workers) as pool, args.partial.open("a" if args.resume else "w", encoding="utf-8") as log:
        futs = [pool.submit(run_task, t) for t in todo]
        stopped = False
        for i, fu in enumerate(as_completed(futs), 1):
            if fu.cancelled():  # not started (--stop-after)
                continue
            r = fu.result()
            results.append(r)
            log.write(json.dumps(r, default=float) + "\n")
            log.flush()
            print(f"[{i:3d}/{len(todo)} {time.perf_counter() - t0:6.0f}s] {r['generator']:5s} {str(r['effect']):18s} {r['level']:9s} "
                  f"seed {r['seed']}: {','.join(r['verdict'])}  cpu {r.get('cpu_s', 0):.0f}s"
                  + (f"  ERROR {r['error']}" if "error" in r else ""), flush=True)
            if not stopped and args.stop_after and time.perf_counter() - t0 > args.stop_after:
                stopped = True  # no new task starts; the running ones finish
                n_cancel = sum(f.cancel() for f in futs)
                print(f"--stop-after {args.stop_after:.0f} s reached: {n_cancel} tasks not started", flush=True)
    elapsed = time.perf_counter() - t0
    return finish(args, results, seeds, elapsed, len(tasks))


def finish(args: argparse.Namespace, results: list[dict[str, Any]], seeds: int, elapsed: float, n_tasks: int) -> int:
    """Summarise ``results``, write the results JSON and print the tables."""
    results.sort(key=lambda r: (r["generator"], r["level"], str(r["effect"]), r["seed"]))
    summary = summarise(results)
    if not args.selftest and any("ratio" in r for r in results):
        summary["calibration_across"] = calibration_across(results)
    cpu = [r["cpu_s"] for r in results if "cpu_s" in r]
    summary["cpu_s_per_recording"] = float(np.mean(cpu)) if cpu else float("nan")
    summary["estimated_full_min"] = (float(np.mean(cpu)) * n_tasks / 60 / max(args.workers, 1)) if cpu else float("nan")
    doc = {"schema": "mew.benchmark.diagnose/1", "selftest": args.selftest, "seeds": seeds,
           "planned": n_tasks, "done": len(results), "commit": _commit(),
           "generators": list(args.generator),
           "test_kind": args.test_kind,
           "duration_s": args.duration, "hits": args.hits, "workers": args.workers, "elapsed_s": elapsed,
           "cpu_count": os.cpu_count(), "levels": {k: dict(zip(("size_bw", "damping_rel", "noise"), v))
                                                   for k, v in S.LEVELS.items()},
           "summary": summary, "results": results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=1, default=float) + "\n", encoding="utf-8")
    print()
    print(table(summary))
    if "calibration_across" in summary:
        print()
        print(calibration_table(summary["calibration_across"]))
    print()
    print(markdown_table(results))
    print(f"\n{len(results)} of {n_tasks} recordings; mean CPU {summary['cpu_s_per_recording']:.1f} s per recording: "
          f"the {n_tasks} on {args.workers} idle workers ~{summary['estimated_full_min']:.0f} min")
    print(f"elapsed {elapsed:.0f} s; results in {args.out}")
    return 0


def _commit() -> str:
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


if __name__ == "__main__":
    raise SystemExit(main())
