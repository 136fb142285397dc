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
        out.append({"f_hz": float(f), "zeta": float(z), "shape": m.shape})
    return out


def _mac_subspace(phi: np.ndarray, Psi: np.ndarray) -> float:
    """Squared cosine between a measured shape and the span of model shapes (columns of Psi)."""
    if phi is None or Psi.size == 0 or not np.any(phi):
        return float("nan")
    Q, _ = np.linalg.qr(Psi)
    p = Q.conj().T @ phi
    return float(np.real(np.vdot(p, p)) / np.real(np.vdot(phi, phi)))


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
            pe = np.array([e @ m.shape[: R.shape[1]] for m in g])
            psi_e = Psi @ pe
            phi = np.asarray(meas[paired[0][0]]["shape"])
            mac_e = abs(np.vdot(psi_e, phi)) ** 2 / max(np.real(np.vdot(psi_e, psi_e) * np.vdot(phi, phi)), 1e-300)
            oriented = float(mac_e)
        rows.append({"n": int(g[0].n), "kind": g[0].kind, "pair": len(g) == 2, "f_model": f0,
                     "mac_to_exciter_orientation": oriented,
                     "zeta_model": float(np.mean([m.zeta for m in g])),
                     "measured": [{"f_hz": meas[j]["f_hz"], "zeta": meas[j]["zeta"], "mac": mac}
                                  for j, mac in sorted(paired, key=lambda t: meas[t[0]]["f_hz"])]})
    return rows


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
    sig = _signatures(obs, tables, groups)
    for key, g in groups.items():
        if key not in sig and ("table_f" in g or "table_z" in g):
            sig[key] = _table_signature(g)
    out = []
    for key, g in groups.items():
        if g["excess"] <= 4 * np.sqrt(2 * max(g["dof"], 1)) or total <= 0:
            continue
        share = max(g["excess"], 0.0) / total
        specific = sig.get(key, "amplitude/shape mismatch") != "amplitude/shape mismatch"
        if share < 0.05 and not (specific and share >= 0.01):  # a named signature is worth a small share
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
        out.append({"band_hz": [round(min(g["f"]), 2), round(max(g["f"]), 2)], "mode": key, "runs": runs,
                    "sensors": chosen, "share": round(share, 4), "signature": sig.get(key, "amplitude/shape mismatch"),
                    "excess_chi2": round(g["excess"], 1), "dof": int(g["dof"])})
    out.sort(key=lambda m: -m["share"])
    return out, tables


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
    if not g:
        return False
    lv = {o.run_id: o.level for o in obs.frf if o.level and o.condition.get("support", "free") == "free"}
    if len(lv) < 2 or max(lv.values()) < 1.5 * min(lv.values()):
        return False
    mid = float(np.sqrt(max(lv.values()) * min(lv.values())))
    pos = {r: max(v, 0.0) for r, v in g["runs"].items() if r in lv}
    tot = sum(pos.values())
    return tot > 0 and sum(v for r, v in pos.items() if lv[r] >= mid) >= LEVEL_EXCESS_SHARE * tot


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


def _signatures(obs, tables: dict, groups: dict) -> dict[str, str]:
    """Signature per group key from the paired measured modes and the run conditions."""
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
        split = [(rid, r) for rid, r in lst if r["pair"] and len(r["measured"]) == 2
                 and abs(r["measured"][1]["f_hz"] - r["measured"][0]["f_hz"]) > 0.004 * r["f_model"]]
        if split:
            rid, r = split[0]
            pct = 100 * (r["measured"][1]["f_hz"] - r["measured"][0]["f_hz"]) / r["f_model"]
            sig[key] = f"split peak ({pct:.1f} %)"
            if _hard_runs_only(obs, {x for x, _ in split}, {x for x, _ in lst}) and _level_change(obs, groups.get(key)):
                sig[key] = f"response change growing with excitation level (split peak {pct:.1f} % in the hard-hit runs only)"
            continue
        turned = [r for _, r in lst if r["pair"] and len(r["measured"]) == 1 and r["measured"][0]["mac"] >= 0.9
                  and r.get("mac_to_exciter_orientation") is not None and r["mac_to_exciter_orientation"] < 0.8]
        if turned:
            sig[key] = ("split peak (one member seen: its shape is turned away from the exciter, "
                        f"MAC to the exciter-oriented shape {turned[0]['mac_to_exciter_orientation']:.2f})")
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
            if len(set(x)) > 1 and abs(_corr(x, ys)) > 0.8 and np.ptp(ys) > 0.003:
                sig[key] = f"shift growing with {label}"
                break
        if key not in sig and _level_change(obs, groups.get(key)):
            sig[key] = "response change growing with excitation level"
    for key, g in groups.items():  # off-resonance and modes without measured rows
        if key not in sig and _level_change(obs, g):
            sig[key] = "response change growing with excitation level"
    for key, g in groups.items():
        so = _scatter_over_noise(obs, g)
        if key not in sig and so is not None:
            sig[key] = f"hit-to-hit scatter above the noise grows with excitation level ({so[0]:.3g} x in run {so[1]!r})"
    # global patterns
    sig_groups = {k: g for k, g in groups.items() if g["excess"] > 4 * np.sqrt(2 * max(g["dof"], 1))}
    tot = sum(max(g["excess"], 0) for g in groups.values()) or 1.0
    if "n=1" in sig_groups and groups["n=1"]["excess"] / tot > 0.6 and "n=1" not in sig:
        sig["n=1"] = "n = 1 only"
    ns = sorted(n for n in shifts_by_n if n >= 2)
    if len(ns) >= 3:
        s = [shifts_by_n[n] for n in ns]
        if s[-1] > 0.005 and _corr(ns, s) > 0.8:
            for n in ns:
                sig.setdefault(f"n={n}", "higher-n stiffening")
    if len(dz) >= 3:
        f = np.array([d[0] for d in dz])
        rel = np.array([d[1] / max(d[2], 1e-6) for d in dz])
        if np.median(np.abs(rel)) > 0.1 and abs(_corr(f, rel)) > 0.6:
            for k in list(sig_groups):
                sig.setdefault(k, "damping trend against frequency")
        elif np.median(np.abs(rel)) > 0.1:
            for k in list(sig_groups):
                sig.setdefault(k, "damping mismatch")
    return sig
