"""Where the whitened residual of the recalibrated baseline concentrates, and its signature.

Each selected FRF line of each sensor and run carries an excess |r|^2 - 2 over what the noise explains
(r the whitened complex residual, 2 its expected value). Lines are grouped by the nearest model mode
(harmonic n, within 3 half-power bandwidths; lines further from every mode form an 'off-resonance'
group); per group the excess is split by run and by sensor. A group is a mismatch when its excess is
significant (over 4 standard deviations of chi^2 with its dof) and carries at least 5 % of the total.

Signatures come from measured modes (``mew.io.modal.extract_modes``: LSCF + refinement) paired with
the model's by frequency and MAC (against the model pair's two-dimensional subspace for a degenerate
pair): 'split peak' (two measured modes where the model has one degenerate pair), 'shift growing
with speed' / 'with load' / 'with excitation level' (measured/model frequency ratio correlated with
the run condition), 'response change growing with excitation level' (the mode's excess in the
hard-hit runs only), 'hit-to-hit scatter above the noise grows with excitation level' (a hard run's
hits differ by more than its level-independent noise at the mode's lines, :mod:`mew.diagnose.level_noise`),
'damping trend against frequency', 'n = 1 only', 'higher-n stiffening', else
'amplitude/shape mismatch'. Modal-table runs are located by row (n) in the same way.

Robustness (docs/DECISIONS.md): every statistic a signature is decided on is a smooth function of the
baseline and the data (the exciter-oriented shape of a degenerate pair no longer depends on the
basis the eigen-solver returned, :func:`_exciter_oriented`); the split rules carry margins in the
data's own noise (:func:`peak_noise`); ties are broken by frequency and index; and every mismatch
carries its ``evidence``: the deciding numbers against their rules and the closest rule missed with
its relative distance, so a reader sees how close a call was.
"""

from __future__ import annotations

import warnings

import numpy as np

from mew.diagnose.evaluate import ModelSpec, _rows, model_modes, predict_frf, predict_modal, run_system
from mew.diagnose.nuisance import whitened_residual


def measured_modes(o, f_hi: float):
    """Measured modes of an FrfObs (window damping removed), [] when extraction fails. They depend on
    the run's data alone, so they are extracted once per run and band (kept on ``o``: the located
    residual of the final model reads the same modes as the baseline's; copies are returned)."""
    cache = o.__dict__.setdefault("_measured_modes", {})
    key = float(f_hi)
    if key not in cache:
        cache[key] = _extract(o, key)
    return [dict(m) for m in cache[key]]


def _extract(o, f_hi: float) -> list[dict]:
    from mew.io.frf import remove_window_damping
    from mew.io.modal import extract_modes

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ms = extract_modes(o.full, 2.0, min(f_hi, float(o.full.freq[-1])), max_order=40)
    except Exception:  # noqa: BLE001 - extraction is evidence only; the fit does not depend on it
        return []
    out = []
    for m in ms:
        f, z = remove_window_damping(m.f_hz, m.zeta, o.exp_tau_s)
        out.append({"f_hz": float(f), "zeta": float(z), "shape": m.shape,
                    "converged": bool(m.extra.get("refine_converged", True))})
    return out


def _mac_subspace(phi: np.ndarray, Psi: np.ndarray) -> float:
    """Squared cosine between a measured shape and the span of model shapes (columns of Psi)."""
    if phi is None or Psi.size == 0 or not np.any(phi):
        return float("nan")
    Q, _ = np.linalg.qr(Psi)
    p = Q.conj().T @ phi
    return float(np.real(np.vdot(p, p)) / np.real(np.vdot(phi, phi)))


def _exciter_oriented(U: np.ndarray, M: np.ndarray, R: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The sensor shape R U G^-1 U^H e^T (G = U^H M U) in which a degenerate pair (coordinate shapes,
    columns of U) responds to a point force with rows e: the pair's modal sum with an M-orthonormal
    basis. It does not depend on which basis of the pair the eigen-solver returned (any U A, A
    invertible, gives the same), whereas the plain sum over the returned shapes did: the solver's
    basis of an exactly degenerate pair is set by round-off, and the orientation MAC moved from 0.97
    to 0.80 under a 1e-3 sigma change of the baseline's parameters (docs/DECISIONS.md)."""
    G = U.conj().T @ (M @ U)
    # pinv: the same as solve for the pair's independent shapes, and no LinAlgError if ever they are not
    return R @ (U @ (np.linalg.pinv(G, rcond=1e-12, hermitian=True) @ (U.conj().T @ e)))


def mode_table(spec: ModelSpec, o, meas: list[dict], f_hi: float) -> list[dict]:
    """Model modes of the run (grouped into degenerate pairs) with the measured modes paired to them."""
    system = run_system(spec, o.condition, sensor_frame=o.channels[0].frame)
    from mew.modes import modes

    ms = [m for m in modes(system, method="dense", include_rigid=False) if 1.0 < m.f_hz <= f_hi * 1.1]
    R = np.array([_rows(system, c.angle_deg, c.direction) for c in o.channels])
    groups: list[list] = []
    for m in ms:
        if groups and groups[-1][0].n == m.n and abs(groups[-1][0].f_hz - m.f_hz) <= 1e-3 * m.f_hz:
            groups[-1].append(m)
        else:
            groups.append([m])
    # the members of an exactly degenerate pair come in the order of round-off in their frequencies
    # and their cos/sin labels are those of the basis the solver chose (both can read 'sin'): ordered
    # by kind, and a cos/sin pair's row is of kind 'cos+sin', nothing in the row follows the basis
    groups = [sorted(g, key=lambda m: m.kind) for g in groups]
    rows = []
    used = set()
    for g in groups:
        f0 = float(np.mean([m.f_hz for m in g]))
        Psi = np.array([R @ m.shape[: R.shape[1]] for m in g]).T
        pair = len(g) == 2
        cand = []
        for j, mm in enumerate(meas):
            # a split may move the members far apart: a pair takes modes within 30 % whose shapes lie in
            # its two-dimensional subspace (MAC >= 0.8); a single mode takes the best within 12 %
            if j in used or abs(mm["f_hz"] - f0) > (0.3 if pair else 0.12) * f0:
                continue
            mac = _mac_subspace(np.asarray(mm["shape"]), Psi)
            if abs(mm["f_hz"] - f0) > 0.12 * f0 and not mac >= 0.8:
                continue
            cand.append((j, mac))
        want = 2 if pair else 1
        cand.sort(key=lambda t: -(np.nan_to_num(t[1]) - abs(meas[t[0]]["f_hz"] - f0) / f0))
        paired = [c for c in cand if not (c[1] < 0.5)][:want]
        if not paired and cand:
            paired = cand[:1]
        for j, _ in paired:
            used.add(j)
        oriented = None
        if pair and len(paired) == 1 and Psi.shape[1] == 2:
            # a degenerate pair driven at one point responds in the shape oriented to the exciter;
            # a measured shape in the pair's subspace but turned away from it has an orientation of
            # its own: the pair is split (by hinges, masses, ...) even if one member is unseen
            e = _rows(system, o.exc_angle_deg, o.exc_direction)
            psi_e = _exciter_oriented(np.array([m.shape[: R.shape[1]] for m in g]).T, system.M, R, e)
            phi = np.asarray(meas[paired[0][0]]["shape"])
            mac_e = abs(np.vdot(psi_e, phi)) ** 2 / max(np.real(np.vdot(psi_e, psi_e) * np.vdot(phi, phi)), 1e-300)
            oriented = float(mac_e)
        kind = "cos+sin" if pair and all(m.kind in ("cos", "sin") for m in g) else g[0].kind
        rows.append({"n": int(g[0].n), "kind": kind, "pair": len(g) == 2, "f_model": f0,
                     "mac_to_exciter_orientation": oriented,
                     "zeta_model": float(np.mean([m.zeta for m in g])),
                     "measured": [{"f_hz": meas[j]["f_hz"], "zeta": meas[j]["zeta"], "mac": mac,
                                   **peak_noise(o, meas[j]["f_hz"], meas[j]["zeta"])}
                                  for j, mac in sorted(paired, key=lambda t: (meas[t[0]]["f_hz"], t[0]))]})
    return rows


def peak_noise(o, f_hz: float, zeta: float) -> dict[str, float]:
    """How well the data pin a measured mode down, from the noise at its peak line (FRF run ``o``):
    ``sd_f_hz`` [Hz], the frequency's standard deviation, and ``noise_mac``, the 1 - MAC that the noise
    alone gives a shape that is in fact the model's.

    Near an isolated resonance H = A / (w_r^2 - w^2 + 2 i zeta w_r w), so dH / H = i (dw_r / w_r) / zeta
    on every sensor; the half-power band holds N = 2 zeta f / df lines at |H| >= |H_peak| / sqrt 2, so
    the Fisher information for the relative frequency is about N / 2 x sum_k |H_k|^2 / (zeta^2 sigma_k^2)
    (sigma_k the std of Re and of Im of sensor k's line) and sd_f = zeta f / sqrt(that) (the Cramer-Rao
    order for an LSCF/LSFD pole of an isolated mode; a close neighbour or a wrong model order makes it
    larger). A measured shape phi + delta with delta the peak line's noise has E[1 - MAC] against the
    true direction = (m - 1) / m x sum_k 2 sigma_k^2 / sum_k |H_k|^2 (m sensors): taken from one line,
    not averaged over the band as the residue fit is, so it overstates the shape noise (a conservative
    margin). NaN when the run has no noise estimate at that line."""
    freq = np.asarray(o.full.freq, float)
    sig = np.asarray(o.full_sigma, float)
    if freq.size == 0 or sig.shape != np.shape(o.full.H):
        return {"sd_f_hz": float("nan"), "noise_mac": float("nan")}
    k = int(np.argmin(np.abs(freq - f_hz)))
    Hk = np.abs(np.asarray(o.full.H)[:, k]) ** 2
    s2 = sig[:, k] ** 2
    if not np.all(np.isfinite(s2)) or not np.any(Hk > 0) or not np.all(s2 > 0):
        return {"sd_f_hz": float("nan"), "noise_mac": float("nan")}
    df = float(np.median(np.diff(freq))) if freq.size > 1 else 1.0
    z = max(float(zeta), 1e-4)
    n_hp = max(2.0 * z * f_hz / df, 1.0)
    info = 0.5 * n_hp * float(np.sum(Hk / s2)) / z ** 2
    m = len(Hk)
    return {"sd_f_hz": float(f_hz / np.sqrt(info)),
            "noise_mac": float((m - 1) / m * np.sum(2 * s2) / np.sum(Hk))}


def _excess(spec: ModelSpec, o) -> np.ndarray:
    r, _p, _g, _prior = whitened_residual(o, predict_frf(spec, o))  # nuisance profiled (mew.diagnose.nuisance)
    return np.abs(r) ** 2 - 2.0


def _corr(x, y) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return 0.0
    return float(np.corrcoef(x, y)[0, 1])


def locate(spec: ModelSpec, obs, *, f_hi: float = 250.0, tables: dict | None = None,
           measured_out: dict | None = None) -> tuple[list[dict], dict]:
    """Mismatch list (FORMATS.md ``mismatch`` entries, largest share first) and the mode tables
    {run id: mode_table rows} used for the signatures (measured modes extracted here unless given)."""
    groups: dict[str, dict] = {}
    tables = {} if tables is None else tables
    for o in obs.frf:
        ex = _excess(spec, o)
        ms = [m for m in model_modes(spec, o.condition, f_max=f_hi * 1.2) if m.kind != "hub"]
        if o.run_id not in tables:
            meas = measured_modes(o, f_hi * 1.05)
            if measured_out is not None:
                measured_out[o.run_id] = [m["f_hz"] for m in meas]
            if meas and not all(m["converged"] for m in meas) and hasattr(obs, "notes"):
                from mew.io.modal import REFINE_MAX_NFEV

                note = (f"run {o.run_id}: the measured modes' polish stopped at its limit of {REFINE_MAX_NFEV} "
                        "evaluations: the run is not well described by a linear modal model (a "
                        "nonlinearity such as slackening hinges, or a pole cluster); its measured modes are approximate")
                if note not in obs.notes:
                    obs.notes.append(note)
            tables[o.run_id] = mode_table(spec, o, meas, f_hi)
        fm = np.array([m.f_hz for m in ms]) if ms else np.zeros(1)
        bw = np.array([max(m.zeta, 0.01) * m.f_hz for m in ms]) if ms else np.ones(1)
        for k, f in enumerate(o.freq):
            d = np.abs(f - fm) / bw
            j = int(np.argmin(d))
            key = f"n={ms[j].n}" if ms and d[j] <= 3 else "off-resonance"
            g = groups.setdefault(key, {"excess": 0.0, "dof": 0, "runs": {}, "sensors": {}, "f": []})
            e = ex[:, k]
            g["excess"] += float(e.sum())
            g["dof"] += 2 * len(e)
            g["runs"][o.run_id] = g["runs"].get(o.run_id, 0.0) + float(e.sum())
            for c, v in zip(o.channels, e):
                g["sensors"][c.name] = g["sensors"].get(c.name, 0.0) + float(v)
            g["f"].append(float(f))
            g.setdefault("lines", {}).setdefault(o.run_id, []).append(k)
    for o in obs.modal:
        paired = predict_modal(spec, o)
        for row, mm in zip(o.rows, paired):
            if mm is None:
                continue
            key = f"n={row.n if row.n is not None else mm.n}"
            g = groups.setdefault(key, {"excess": 0.0, "dof": 0, "runs": {}, "sensors": {}, "f": []})
            e = 0.0
            dof = 0
            if row.f_hz is not None:
                ef = ((row.f_hz - mm.f_hz) / (o.sigma_f_rel * row.f_hz)) ** 2 - 1
                e += ef
                dof += 1
                g.setdefault("table_f", []).append((ef, row.f_hz / mm.f_hz - 1, o.condition))
            if row.zeta is not None and row.zeta > 0:
                ez = ((row.zeta - mm.zeta) / (o.sigma_zeta_rel * row.zeta)) ** 2 - 1
                e += ez
                dof += 1
                g.setdefault("table_z", []).append((ez, row.zeta / max(mm.zeta, 1e-9) - 1, mm.f_hz, o.condition))
            g["excess"] += e
            g["dof"] += dof
            g["runs"][o.run_id] = g["runs"].get(o.run_id, 0.0) + e
            g["f"].append(float(row.f_hz if row.f_hz is not None else mm.f_hz))
    total = sum(max(g["excess"], 0.0) for g in groups.values())
    ev: dict = {}
    sig = _signatures(obs, tables, groups, ev)
    near = ev.pop("_near")
    for key, g in groups.items():
        if key not in sig and ("table_f" in g or "table_z" in g):
            sig[key] = _table_signature(g)
            ev[key] = (f"modal-table rows: frequency excess chi2 {sum(max(x[0], 0.0) for x in g.get('table_f', [])):.1f}, "
                       f"damping {sum(max(x[0], 0.0) for x in g.get('table_z', [])):.1f} (the larger is named)")
    out = []
    for key, g in groups.items():
        sd = g["excess"] / np.sqrt(2 * max(g["dof"], 1))
        if sd <= SIGNIFICANT_SD or total <= 0:
            continue
        share = max(g["excess"], 0.0) / total
        specific = sig.get(key, "amplitude/shape mismatch") != "amplitude/shape mismatch"
        if share < SHARE and not (specific and share >= SHARE_NAMED):  # a named signature is worth a small share
            continue
        rmax = max(g["runs"].values())
        runs = [r for r, v in sorted(g["runs"].items(), key=lambda t: -t[1]) if v >= 0.3 * rmax]
        sens = sorted(g["sensors"].items(), key=lambda t: -t[1])
        pos = sum(max(v, 0) for _, v in sens)
        chosen, acc = [], 0.0
        for s, v in sens:
            if v <= 0 or (acc >= 0.6 * pos and chosen):
                break
            chosen.append(s)
            acc += v
        why = ev.get(key, "no signature rule met")
        if key in near:
            why += f"; closest other rule ({100 * near[key][0]:.0f} % from its threshold): {near[key][1]}"
        out.append({"band_hz": [round(min(g["f"]), 2), round(max(g["f"]), 2)], "mode": key, "runs": runs,
                    "sensors": chosen, "share": round(share, 4), "signature": sig.get(key, "amplitude/shape mismatch"),
                    "excess_chi2": round(g["excess"], 1), "dof": int(g["dof"]),
                    "significance_sd": round(float(sd), 1), "evidence": why})
    out.sort(key=lambda m: (-m["share"], m["mode"]))
    return out, tables


#: a group is a mismatch when its excess chi^2 exceeds SIGNIFICANT_SD standard deviations of chi^2 with
#: its dof and carries SHARE of the total excess (SHARE_NAMED when a signature other than
#: 'amplitude/shape mismatch' names it)
SIGNIFICANT_SD, SHARE, SHARE_NAMED = 4.0, 0.05, 0.01


def _table_signature(g: dict) -> str:
    """Signature of a mode (row n) from modal-table runs: frequency or damping, and its trend."""
    ef = sum(max(x[0], 0.0) for x in g.get("table_f", []))
    ez = sum(max(x[0], 0.0) for x in g.get("table_z", []))
    if ez >= ef and g.get("table_z"):
        rel = [x[1] for x in g["table_z"]]
        hinges = [float(x[3].get("hinges", 0) or 0) for x in g["table_z"]]
        side = "above" if np.median(rel) > 0 else "below"
        if len(set(hinges)) > 2 and abs(_corr(hinges, rel)) > 0.8:
            return f"damping trend against hinge count (measured {side} the model by {100 * np.median(np.abs(rel)):.0f} %)"
        return f"damping mismatch (measured {side} the model by {100 * np.median(np.abs(rel)):.0f} %)"
    rel = [x[1] for x in g.get("table_f", [])]
    loads = [float(x[2].get("load_n", 0) or 0) for x in g.get("table_f", [])]
    if len(set(loads)) > 2 and abs(_corr(loads, rel)) > 0.8:
        return "shift growing with load"
    return f"frequency shift (measured {100 * float(np.mean(rel)):+.1f} % from the model)"


#: a mode's misfit is 'growing with excitation level' when this share of its excess chi^2 sits in the
#: runs hit at or above the geometric mean of the softest and hardest levels (levels >= 1.5 apart)
LEVEL_EXCESS_SHARE = 0.85


def _level_change(obs, g: dict | None) -> bool:
    """The mode's excess chi^2 sits in the hard-hit runs (:data:`LEVEL_EXCESS_SHARE`). A linear misfit
    is whitened by a noise that scales with the level, so it spreads over soft and hard runs alike;
    tension-only hinges change the hard runs' response (mostly its amplitude and phase near the
    modes, little its frequencies: :mod:`mew.diagnose.slack`)."""
    lv = [o.level for o in obs.frf if o.level and o.condition.get("support", "free") == "free"]
    if not g or len(lv) < 2 or max(lv) < 1.5 * min(lv):
        return False
    return bool(_hard_share(obs, g) >= LEVEL_EXCESS_SHARE)  # NaN (no positive excess) is False


def _hard_share(obs, g: dict | None) -> float:
    """The share of the group's positive excess chi^2 in the free runs hit at or above the geometric
    mean of the softest and hardest levels (the statistic of :func:`_level_change`); NaN without levels."""
    lv = {o.run_id: o.level for o in obs.frf if o.level and o.condition.get("support", "free") == "free"}
    if not g or len(lv) < 2:
        return float("nan")
    mid = float(np.sqrt(max(lv.values()) * min(lv.values())))
    pos = {r: max(v, 0.0) for r, v in g["runs"].items() if r in lv}
    tot = sum(pos.values())
    return sum(v for r, v in pos.items() if lv[r] >= mid) / tot if tot > 0 else float("nan")


def _hard_runs_only(obs, runs: set, all_runs: set) -> bool:
    """Every run in ``runs`` is hit at or above the geometric mean of the softest and hardest levels
    and some run of ``all_runs`` below it (levels >= 1.5 apart)."""
    lv = {o.run_id: o.level for o in obs.frf if o.level}
    if len(lv) < 2 or max(lv.values()) < 1.5 * min(lv.values()):
        return False
    mid = float(np.sqrt(max(lv.values()) * min(lv.values())))
    return (all(lv.get(r, 0.0) >= mid for r in runs)
            and any(r in lv and lv[r] < mid for r in all_runs - runs))


def _scatter_over_noise(obs, g: dict) -> tuple[float, str] | None:
    """The largest median ratio, over the mode's lines of a hard run whose hit-to-hit scatter exceeds
    its level-independent noise (:mod:`mew.diagnose.level_noise`), of that scatter to the noise, when
    above :data:`mew.diagnose.level_noise.LEVEL_SCATTER_RATIO`, and the run; else None."""
    from mew.diagnose.level_noise import LEVEL_SCATTER_RATIO

    best = None
    for o in obs.frf:
        ls = getattr(o, "level_scatter", None)
        idx = g.get("lines", {}).get(o.run_id)
        if ls is None or not ls.applied or not idx:
            continue
        r = float(np.median(ls.line_ratio[idx]))
        if r > LEVEL_SCATTER_RATIO and (best is None or r > best[0]):
            best = (r, o.run_id)
    return best


#: signature rules (module doc). A two-member split must exceed SPLIT_MIN_REL of the model frequency
#: (the model-form floor) and SPLIT_SD estimated standard deviations of the difference of the two
#: measured frequencies (:func:`peak_noise`'s Cramer-Rao order, which the LSCF scatter exceeded by
#: 1.5x at 2 % and 3.5x at 10 % noise in ``benchmarks/locate_robustness.py --peak-noise-mc``: 10 such
#: sd are ~3 actual ones or more); a one-member split needs MAC >= TURNED_MAC_PAIR to the pair's
#: subspace, MAC < TURNED_MAC_EXCITER to the exciter-oriented shape, and 1 - MAC above TURNED_NOISE
#: times what the noise alone gives (``noise_mac``)
SPLIT_MIN_REL, SPLIT_SD = 0.004, 10.0
TURNED_MAC_PAIR, TURNED_MAC_EXCITER, TURNED_NOISE = 0.9, 0.8, 3.0
#: a shift 'growing with' a run condition: |correlation| > TREND_CORR and a range > TREND_PTP
TREND_CORR, TREND_PTP = 0.8, 0.003
#: 'higher-n stiffening': correlation of the shift with n > STIFFEN_CORR, the last n's > STIFFEN_LAST
STIFFEN_CORR, STIFFEN_LAST = 0.8, 0.005
#: damping: median |measured / model - 1| > DAMP_REL; 'trend against frequency' when |corr| > DAMP_CORR
DAMP_REL, DAMP_CORR = 0.1, 0.6
#: 'n = 1 only': n = 1 holds more than this share of the excess
N1_SHARE = 0.6


def _near(near: dict, key: str, margin: float, text: str) -> None:
    """Remember a rule ``key`` missed by ``margin`` (relative to its threshold): the closest is reported."""
    if np.isfinite(margin) and (key not in near or margin < near[key][0]):
        near[key] = (float(margin), text)


def _signatures(obs, tables: dict, groups: dict, ev: dict | None = None) -> dict[str, str]:
    """Signature per group key from the paired measured modes and the run conditions; with ``ev`` a
    dict, ``ev[key]`` is set to the evidence of each signature (its numbers against its rules) and
    ``ev['_near'][key]`` to the closest rule a key missed (relative margin, text)."""
    ev = {} if ev is None else ev
    near: dict = ev.setdefault("_near", {})
    sig: dict[str, str] = {}
    per_n: dict[int, list] = {}
    conds = {o.run_id: o for o in obs.frf}
    for rid, rows in tables.items():
        if rid not in conds:  # modal-table rows are compared in the engine, not here
            continue
        for r in rows:
            per_n.setdefault(r["n"], []).append((rid, r))
    shifts_by_n: dict[int, float] = {}
    dz = []
    for n, lst in per_n.items():
        key = f"n={n}"
        split = []
        for rid, r in lst:
            if not (r["pair"] and len(r["measured"]) == 2):
                continue
            a, b = r["measured"]
            sep = abs(b["f_hz"] - a["f_hz"])
            sd = float(np.hypot(a.get("sd_f_hz", 0.0), b.get("sd_f_hz", 0.0)))
            sd = sd if np.isfinite(sd) else 0.0
            if sep > SPLIT_MIN_REL * r["f_model"] and sep > SPLIT_SD * sd:
                split.append((rid, r, sep, sd))
            else:
                _near(near, key, min(abs(sep / (SPLIT_MIN_REL * r["f_model"]) - 1), abs(sep / max(SPLIT_SD * sd, 1e-300) - 1)),
                      f"two measured modes {sep / r['f_model']:.2%} apart in run {rid!r} (split rule > "
                      f"{SPLIT_MIN_REL:.1%} and > {SPLIT_SD:g} sd = {SPLIT_SD * sd / r['f_model']:.2%})")
        if split:
            rid, r, sep, sd = split[0]
            pct = 100 * (r["measured"][1]["f_hz"] - r["measured"][0]["f_hz"]) / r["f_model"]
            sig[key] = f"split peak ({pct:.1f} %)"
            ev[key] = (f"run {rid!r}: measured {r['measured'][0]['f_hz']:.2f} and {r['measured'][1]['f_hz']:.2f} Hz where "
                       f"the model has one pair at {r['f_model']:.2f} Hz, {pct:.2f} % apart (rule > {100 * SPLIT_MIN_REL:.1f} %)"
                       f" = {sep / max(sd, 1e-300):.3g} sd of their frequencies (rule > {SPLIT_SD:g}); MAC to the pair "
                       f"{r['measured'][0]['mac']:.2f}, {r['measured'][1]['mac']:.2f}"
                       + (f"; {len(split)} of {len(lst)} runs split" if len(lst) > 1 else ""))
            if _hard_runs_only(obs, {x for x, *_ in split}, {x for x, _ in lst}) and _level_change(obs, groups.get(key)):
                sig[key] = f"response change growing with excitation level (split peak {pct:.1f} % in the hard-hit runs only)"
                ev[key] += f"; split in the hard-hit runs only and {_hard_share(obs, groups.get(key)):.0%} of the excess there (rule >= {LEVEL_EXCESS_SHARE:.0%})"
            continue
        turned = []
        for rid, r in lst:
            me = r.get("mac_to_exciter_orientation")
            if not (r["pair"] and len(r["measured"]) == 1) or me is None:
                continue
            mac, nm = r["measured"][0]["mac"], r["measured"][0].get("noise_mac", 0.0)
            nm = nm if np.isfinite(nm) else 0.0
            if mac >= TURNED_MAC_PAIR and me < TURNED_MAC_EXCITER and 1 - me > TURNED_NOISE * nm:
                turned.append((rid, r, me, mac, nm))
            else:
                _near(near, key, min(abs(mac / TURNED_MAC_PAIR - 1) if mac < TURNED_MAC_PAIR else np.inf,
                                     abs(me / TURNED_MAC_EXCITER - 1)),
                      f"one measured mode in run {rid!r}: MAC to the pair {mac:.3f} (turned rule >= {TURNED_MAC_PAIR:g}), "
                      f"to the exciter-oriented shape {me:.3f} (rule < {TURNED_MAC_EXCITER:g})")
        if turned:
            rid, r, me, mac, nm = turned[0]
            sig[key] = ("split peak (one member seen: its shape is turned away from the exciter, "
                        f"MAC to the exciter-oriented shape {me:.2f})")
            dfr = r["measured"][0]["f_hz"] / r["f_model"] - 1
            ev[key] = (f"run {rid!r}: one measured mode at {r['measured'][0]['f_hz']:.2f} Hz (model pair {r['f_model']:.2f} Hz, "
                       f"{100 * dfr:+.1f} %: pairing window +-30 % with MAC >= 0.8, else +-12 %), "
                       f"MAC to the pair {mac:.3f} (rule >= {TURNED_MAC_PAIR:g}), to the exciter-oriented shape {me:.3f} "
                       f"(rule < {TURNED_MAC_EXCITER:g}; 1 - MAC = {(1 - me) / max(nm, 1e-300):.3g} x the noise's {nm:.2g}, "
                       f"rule > {TURNED_NOISE:g})")
            continue
        xs, ys = {"speed_kmh": [], "load_n": [], "level": []}, []
        for rid, r in lst:
            if not r["measured"]:
                continue
            fmeas = float(np.mean([m["f_hz"] for m in r["measured"]]))
            ys.append(fmeas / r["f_model"] - 1)
            o = conds[rid]
            xs["speed_kmh"].append(o.condition.get("speed_kmh", 0.0))
            xs["load_n"].append(o.condition.get("load_n", 0.0))
            xs["level"].append(o.level if o.level is not None else 0.0)
            dz += [(r["f_model"], m["zeta"] - r["zeta_model"], r["zeta_model"]) for m in r["measured"]]
        if ys:
            shifts_by_n[n] = float(np.mean(ys))
        for cname, label in (("speed_kmh", "speed"), ("load_n", "load"), ("level", "excitation level")):
            x = xs[cname]
            if len(set(x)) <= 1:
                continue
            c, ptp = _corr(x, ys), float(np.ptp(ys))
            text = (f"measured/model frequency - 1 from {min(ys):+.2%} to {max(ys):+.2%} over {label} "
                    f"{min(x):g}..{max(x):g} ({len(ys)} runs): correlation {c:+.2f} (rule |r| > {TREND_CORR:g}), "
                    f"range {ptp:.2%} (rule > {TREND_PTP:.1%})")
            if abs(c) > TREND_CORR and ptp > TREND_PTP:
                sig[key], ev[key] = f"shift growing with {label}", text
                break
            _near(near, key, min(abs(abs(c) / TREND_CORR - 1), abs(ptp / TREND_PTP - 1)), text)
        if key not in sig and _level_change(obs, groups.get(key)):
            sig[key] = "response change growing with excitation level"
            ev[key] = f"{_hard_share(obs, groups.get(key)):.0%} of the mode's excess in the hard-hit runs (rule >= {LEVEL_EXCESS_SHARE:.0%})"
    for key, g in groups.items():  # off-resonance and modes without measured rows
        if key not in sig and _level_change(obs, g):
            sig[key] = "response change growing with excitation level"
            ev[key] = f"{_hard_share(obs, g):.0%} of the group's excess in the hard-hit runs (rule >= {LEVEL_EXCESS_SHARE:.0%})"
    from mew.diagnose.level_noise import LEVEL_SCATTER_RATIO

    for key, g in groups.items():
        so = _scatter_over_noise(obs, g)
        if key not in sig and so is not None:
            sig[key] = f"hit-to-hit scatter above the noise grows with excitation level ({so[0]:.3g} x in run {so[1]!r})"
            ev[key] = (f"run {so[1]!r}: median hit-to-hit scatter {so[0]:.3g} x the level-independent noise at the "
                       f"mode's lines (rule > {LEVEL_SCATTER_RATIO:g})")
    # global patterns
    sig_groups = {k: g for k, g in groups.items() if g["excess"] > 4 * np.sqrt(2 * max(g["dof"], 1))}
    tot = sum(max(g["excess"], 0) for g in groups.values()) or 1.0
    if "n=1" in sig_groups and "n=1" not in sig:
        sh = groups["n=1"]["excess"] / tot
        if sh > N1_SHARE:
            sig["n=1"], ev["n=1"] = "n = 1 only", f"n = 1 holds {sh:.0%} of the excess (rule > {N1_SHARE:.0%})"
        else:
            _near(near, "n=1", abs(sh / N1_SHARE - 1), f"n = 1 holds {sh:.0%} of the excess ('n = 1 only' rule > {N1_SHARE:.0%})")
    ns = sorted(n for n in shifts_by_n if n >= 2)
    if len(ns) >= 3:
        s = [shifts_by_n[n] for n in ns]
        c = _corr(ns, s)
        text = (f"measured/model frequency - 1 from {s[0]:+.2%} at n = {ns[0]} to {s[-1]:+.2%} at n = {ns[-1]} "
                f"(rule > {STIFFEN_LAST:+.1%}), correlation with n {c:+.2f} over {len(ns)} modes (rule > {STIFFEN_CORR:g})")
        if s[-1] > STIFFEN_LAST and c > STIFFEN_CORR:
            for n in ns:
                if f"n={n}" not in sig:
                    sig[f"n={n}"], ev[f"n={n}"] = "higher-n stiffening", text
        else:
            for n in ns:
                _near(near, f"n={n}", min(abs(s[-1] / STIFFEN_LAST - 1), abs(c / STIFFEN_CORR - 1)), text)
    if len(dz) >= 3:
        f = np.array([d[0] for d in dz])
        rel = np.array([d[1] / max(d[2], 1e-6) for d in dz])
        med, c = float(np.median(np.abs(rel))), _corr(f, rel)
        text = (f"median |measured/model damping - 1| {med:.0%} over {len(dz)} measured modes (rule > {DAMP_REL:.0%}), "
                f"correlation with frequency {c:+.2f} (trend rule |r| > {DAMP_CORR:g})")
        label = None
        if med > DAMP_REL:
            label = "damping trend against frequency" if abs(c) > DAMP_CORR else "damping mismatch"
        for k in list(sig_groups):
            if k in sig:
                continue
            if label is not None:  # the text shows both numbers against their rules
                sig[k], ev[k] = label, text
            else:
                _near(near, k, abs(med / DAMP_REL - 1), text)
    return sig
