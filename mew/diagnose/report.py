"""report.md and the plots of a diagnosis (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _num(v, fmt=".4g"):
    return "-" if v is None else format(v, fmt)


def _cell(s) -> str:
    """Text for a markdown table cell (no pipes or line breaks)."""
    return str(s).replace("|", "/").replace("\n", " ")


def _rests_on(r: dict | None) -> list[str]:
    """The sentence saying what the verdict rests on (runs, channels, exclusions)."""
    if not r:
        return []
    parts = []
    for rid, chans in r.get("channels", {}).items():
        parts.append(f"`{rid}` ({len(chans)} channels)")
    other = [x for x in r.get("runs", []) if x not in r.get("channels", {})]
    if other:
        parts.append(", ".join(f"`{x}`" for x in other) + " (modal tables)")
    out = "The verdict rests on runs " + ", ".join(parts) + "."
    ex = r.get("excluded_channels") or {}
    if ex:
        out += " Excluded by the data-quality screen: " + "; ".join(
            f"run `{rid}`: {', '.join(f'`{c}`' for c in chans)}" for rid, chans in ex.items()) + "."
    if r.get("dropped_hits"):
        out += " Hits dropped: " + "; ".join(f"run `{rid}`: {', '.join(map(str, h))}"
                                              for rid, h in r["dropped_hits"].items()) + "."
    if r.get("excluded_runs"):
        out += " Runs excluded: " + ", ".join(f"`{x}`" for x in r["excluded_runs"]) + "."
    return [out]


def _quality_section(q: list[dict] | None) -> list[str]:
    L = ["## Data quality", ""]
    if not q:
        return L + ["The data-quality screen (mew.diagnose.quality) found nothing: no channel or hit excluded.", ""]
    L += ["| run | channel | check | severity | detail | action |", "|---|---|---|---|---|---|"]
    for f in q:
        L.append(f"| {_cell(f['run'])} | {_cell(f['channel'])} | {f['check']} | {f['severity']} | {_cell(f['detail'])} | "
                 f"{_cell(f['action'])} |")
    return L + [""]


def _near_runaway(nr: dict | None) -> list[str]:
    """The verdict's warning when the tension-only model was refused (mew.diagnose.force_noise)."""
    if not nr or not nr.get("refused"):
        return []
    def big(v) -> str:  # inf is written as null in diagnosis.json: a draw or the marching ran away
        return "inf (a marching ran away)" if v is None else format(v, ".3g")

    return ["", f"**The {nr.get('after', 'slack_hinges')} model cannot be trusted:** the recorded force's own noise, "
            f"marched through the tension-only clip, moves its held-out prediction by chi2/dof "
            f"{big(nr['force_noise_chi2_per_dof'])}, beyond the noise band's room {_num(nr['allowance'], '.3g')} (the "
            f"slack points lose up to {big(nr['largest_clipped_impulse_share'])} x a hit's impulse: near runaway). The "
            "term is named and the residual stays unexplained; its parameters and uncertainties are not "
            "reliable, and no further term and no spatial field were fitted on top of it."]


def report_md(doc: dict, figs: list[str]) -> str:
    b, v = doc["baseline"], doc["verdict"]
    L = ["# MEW model-vs-test diagnosis", "", f"Recording: `{doc.get('recording', '')}`", "",
         f"**Verdict: {', '.join(v['physics'])}** (confidence {v['confidence']:.3g}; "
         f"{'a residual above the noise remains unexplained' if v['unexplained'] else 'the remaining residual is consistent with the noise'}).",
         *_near_runaway(v.get("near_runaway")),
         "", *_rests_on(v.get("rests_on")),
         "", f"Error measure: {doc['error_measure']}.", f"Held-out data: {doc['heldout']}.",
         f"Acceptance rule: {doc['acceptance']}.", "",
         "## Baseline", "", f"Physics: {', '.join(b['physics'])}.", "",
         "| parameter | given | recalibrated | 1 sigma |", "|---|---|---|---|"]
    for k, val in b["recalibrated"].items():
        L.append(f"| {k} | {_num(b['given'].get(k))} | {_num(val)} | {_num(b['uncertainty'].get(k))} |")
    L += ["", f"Error as given {_num(b['error_as_given'])} (held-out {_num(b['heldout_error_as_given'])}); "
          f"recalibrated {_num(b['error'])} (held-out {_num(b['heldout_error'])}).", "",
          "## Where the recalibrated baseline misses", ""]
    if doc["mismatch"]:
        L += ["| band [Hz] | mode | runs | sensors | share | signature |", "|---|---|---|---|---|---|"]
        for m in doc["mismatch"]:
            L.append(f"| {m['band_hz'][0]:g}-{m['band_hz'][1]:g} | {m['mode']} | {', '.join(m['runs'])} | "
                     f"{', '.join(m['sensors'][:6])} | {100 * m['share']:.0f} % | {m['signature']} |")
        L += ["", "Evidence of each signature (its numbers against the rules; how close it was):", ""]
        L += [f"- {m['mode']}: excess chi2 {m.get('excess_chi2', float('nan')):g} on {m.get('dof', 0)} dof "
              f"({_num(m.get('significance_sd'))} sd, rule > 4; share {100 * m['share']:.1f} %). "
              f"{m.get('evidence', '-')}" for m in doc["mismatch"]]
    else:
        L.append("Nowhere significantly: the residual is within the noise.")
    L += ["", "## Candidates (best first)", "",
          "| physics | accepted | parameters | held-out error before -> after | held-out chi2 drop | p | BIC drop |",
          "|---|---|---|---|---|---|---|"]
    for f in doc["findings"]:
        s = f["score"]
        pars = ", ".join(f"{k} = {_num(val)} +- {_num(f['uncertainty'].get(k))}" for k, val in f["parameters"].items())
        L.append(f"| {f['physics']} | {'yes' if f['accepted'] else 'no'} | {pars} | "
                 f"{_num(f.get('heldout_error_before'))} -> {_num(f.get('heldout_error_after'))} | "
                 f"{_num(s.get('heldout_chi2_drop'))} | {_num(s.get('p_value'), '.2g')} | {_num(s.get('bic_drop'))} |")
    ls = v.get("level_screen")
    if ls and ls.get("screened"):
        L += ["", f"Not fitted: {ls['candidate']} (the level screen, mew.diagnose.level_screen): {ls['why']}."]
    fc = v.get("field_competition") or {}
    if fc.get("screened"):
        L += ["", f"Spatial fields not refined (the field screen, mew.diagnose.field_screen): {fc['why']}."]
    L += _fields_section(doc)
    L += ["", "## Adequacy", "",
          f"Held-out chi2/dof of the final model {_num(v['heldout_chi2_per_dof'])}; 99 % band for a model "
          f"consistent with the noise {_num(v['noise_band_99'][0])}..{_num(v['noise_band_99'][1])}."]
    adq = v.get("adequacy") or {}
    if adq:
        gains = ", ".join(f"{k} {100 * g:.2g} %" for k, g in adq.get("common_gain_error_rms", {}).items())
        L.append(f"Whitened by: {adq.get('noise', '-')}; {adq.get('nuisance_parameters', 0)} nuisance parameters "
                 "profiled out (per run a common gain error of the measurement chain and per-channel upper "
                 f"residuals){'; fitted common gain error (rms): ' + gains if gains else ''}.")
    if v["unexplained"] and v.get("residual_after"):
        L.append("Remaining residual: " + "; ".join(f"{m['mode']} {m['band_hz'][0]:g}-{m['band_hz'][1]:g} Hz "
                                                     f"({m['signature']}, {100 * m['share']:.0f} %)" for m in v["residual_after"]))
    if doc.get("cannot_tell_apart"):
        L += ["", "## What this recording cannot tell apart", ""] + [f"- {c}" for c in doc["cannot_tell_apart"]]
    L += ["", "## Mode tables (model after recalibration vs measured)", ""]
    for rid, rows in doc.get("mode_tables", {}).items():
        L += [f"Run `{rid}`:", "", "| n | model f [Hz] | model zeta [%] | measured f [Hz] | measured zeta [%] | MAC |",
              "|---|---|---|---|---|---|"]
        for r in rows:
            ms = r["measured"] or [{"f_hz": None, "zeta": None, "mac": None}]
            for m in ms:
                L.append(f"| {r['n']} | {_num(r['f_model'], '.2f')} | {_num(None if r['zeta_model'] is None else 100 * r['zeta_model'], '.2f')} | {_num(m['f_hz'], '.2f')} | "
                         f"{_num(None if m['zeta'] is None else 100 * m['zeta'], '.2f')} | {_num(m['mac'], '.2f')} |")
        L.append("")
    L += _quality_section(doc.get("quality"))
    L += ["## Noise model", ""] + [f"- {n['run']}: {n['source']}" for n in doc["noise"]]
    if doc.get("notes"):
        L += ["", "## Notes", ""] + [f"- {n}" for n in doc["notes"]]
    if figs:
        L += ["", "## Plots", ""] + [f"![{Path(f).stem}]({f})" for f in figs]
    L.append("")
    return "\n".join(L)


def _fields_section(doc: dict) -> list[str]:
    """The spatial-field search (mew.diagnose.fields): what it tried, where, and whether it held out."""
    fields = [f for f in doc["findings"] if str(f.get("physics", "")).startswith("field:")]
    if not fields:
        return []
    L = ["", "## Spatial fields (searched when the library leaves a residual above the noise or accepts a term: they compete with its terms)", "",
         "| field | accepted | located | held-out error before -> after | p | BIC drop |", "|---|---|---|---|---|---|"]
    for f in fields:
        s, fd = f["score"], f.get("field") or {}
        L.append(f"| {f['physics']} | {'yes' if f['accepted'] else 'no'} | {fd.get('summary', '-')} | "
                 f"{_num(f.get('heldout_error_before'))} -> {_num(f.get('heldout_error_after'))} | "
                 f"{_num(s.get('p_value'), '.2g')} | {_num(s.get('bic_drop'))} |")
    if not any(f["accepted"] for f in fields):
        L += ["", "No field passes the acceptance test: the residual stays unexplained."]
    method = next(((f.get("field") or {}).get("uncertainty_method") for f in fields
                   if (f.get("field") or {}).get("uncertainty_method")), None)
    if method:
        L += ["", f"Uncertainties (+-): {method}."]
    return L


def make_plots(doc: dict, out: Path, obs, spec_before, spec_after) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mew.diagnose.evaluate import predict_frf
    from mew.diagnose.nuisance import whitened_residual
    from mew.io.safe import file_stem, plot_label

    figs = []
    for o in obs.frf[:3]:
        idx = list(range(len(o.channels)))[:: max(1, len(o.channels) // 3)][:3]
        f = o.full.freq
        m = (f >= doc["band_hz"][0]) & (f <= doc["band_hz"][1])
        f = f[m]
        Hb = predict_frf(spec_before, o, f)
        Ha = predict_frf(spec_after, o, f)
        fig, axes = plt.subplots(len(idx), 1, figsize=(8, 2.6 * len(idx)), squeeze=False)
        for ax, i in zip(axes[:, 0], idx):
            ax.semilogy(f, np.abs(o.full.H[i, m]), "k", lw=0.8, label="measured")
            ax.semilogy(f, np.abs(Hb[i]), "b--", lw=0.8, label="baseline (recalibrated)")
            ax.semilogy(f, np.abs(Ha[i]), "r", lw=0.8, label="final model")
            ax.set_ylabel(f"|H| {plot_label(o.channels[i].name)}")
        axes[0, 0].legend(fontsize=7)
        axes[0, 0].set_title(f"run {plot_label(o.run_id)}")
        axes[-1, 0].set_xlabel("frequency [Hz]")
        fig.tight_layout()
        name = f"frf_{file_stem(o.run_id)}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        figs.append(name)
    if obs.frf:
        fig, ax = plt.subplots(figsize=(8, 3))
        for o in obs.frf:
            for spec, ls in ((spec_before, "--"), (spec_after, "-")):
                rw, _p, _g, _prior = whitened_residual(o, predict_frf(spec, o))
                r = np.sum(np.abs(rw) ** 2, axis=0) / (2 * len(o.channels))
                ax.semilogy(o.freq, r, ls, lw=0.8,
                            label=f"{plot_label(o.run_id)} {'baseline' if ls == '--' else 'final'}")
        ax.axhline(1.0, color="k", lw=0.5)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("whitened residual / line")
        ax.legend(fontsize=6)
        fig.tight_layout()
        fig.savefig(out / "residual.png", dpi=90)
        plt.close(fig)
        figs.append("residual.png")
    pars = doc["verdict"].get("final_parameters", {})
    if pars:
        fig, ax = plt.subplots(figsize=(6, 0.4 * len(pars) + 1))
        given = doc["baseline"]["given"]
        names = list(pars)
        # 1 sigma: the accepted terms' own fits, else the recalibrated baseline's
        unc = dict(doc["baseline"].get("uncertainty", {}))
        for f in doc["findings"]:
            if f.get("accepted"):
                unc.update({k: v for k, v in f.get("uncertainty", {}).items() if v is not None})
        ratio, err = [], []
        for k in names:
            g = given.get(k)
            ref = g if g not in (None, 0) else pars[k]
            ratio.append(pars[k] / ref if ref not in (None, 0) else 1.0)
            e = unc.get(k)
            err.append(abs(e / ref) if e is not None and ref not in (None, 0) and np.isfinite(e) else 0.0)
        y = np.arange(len(names))
        ax.errorbar(100 * (np.asarray(ratio) - 1), y, xerr=100 * np.asarray(err), fmt="o", capsize=3)
        ax.set_yticks(y, names)
        ax.axvline(0.0, color="k", lw=0.5)
        ax.set_xlabel("final vs given [%] (terms the baseline lacks: 0), error bars 1 sigma")
        fig.tight_layout()
        fig.savefig(out / "parameters.png", dpi=90)
        plt.close(fig)
        figs.append("parameters.png")
    return figs
