"""Adequacy of the final model: is what it leaves on the held-out data noise?

The held-out residual of the best model, whitened and with the nuisance terms profiled out
(:mod:`mew.diagnose.nuisance`: a run's common gain error, per-channel real gain errors and
per-channel upper residuals; the free parameters' count is taken off the degrees of freedom, the
prior'd ones cost none), is compared with the noise: chi^2 / (n - p) against the two-sided 99 %
sampling band of chi^2 with (n - p) / c degrees of freedom, c the residuals' correlation factor
across neighbouring lines (:func:`mew.diagnose.fit.lag_correlation_factor`). Modal-table runs enter
with their assumed scatter. Above the band: ``unexplained``.

The engine passes the data type's allowance ``scale`` (:data:`mew.diagnose.calibration.FRF_RULES`):
1.09 for FRF files (set by the FE generator's analyser-exported FRF-file nulls, whose sensor gain
errors are not profiled there: benchmarks/dtypes.py --part frf); for time histories 1 (the plain
band) since the sensor gains are profiled, measured
across both generators by ``benchmarks/adequacy.py`` (the FE generator's nulls, which sat at a median
4.3 times the band edge with a per-run gain only, now sit inside it: 1 of 39 above, 0 of 48 synth); modal tables are judged against a
bootstrap quantile instead (:class:`mew.diagnose.calibration.TableNull`).
"""

from __future__ import annotations

import numpy as np

from mew.diagnose.evaluate import ModelSpec, predict_frf
from mew.diagnose.fit import _one_blas_thread, _select, lag_correlation_factor, residuals
from mew.diagnose.noise import chi2_band
from mew.diagnose.nuisance import GainTie, whitened_residual


def adequacy(spec: ModelSpec, obs, part: str = "heldout", level: float = 0.99, scale: float = 1.0) -> dict:
    """Adequacy test of ``spec`` on ``part`` of the data (module doc). Returns a dict: ``chi2``, ``n``
    (residual components), ``p`` (nuisance parameters), ``c`` (correlation factor),
    ``chi2_per_dof`` = chi2 / (n - p), ``band`` (sampling band of chi2/dof at ``level``),
    ``unexplained`` (chi2/dof above ``scale`` times the band's upper edge: the calibrated allowance of
    the data type, :data:`mew.diagnose.calibration.FRF_RULES`; the band returned includes it), ``noise`` (what whitened the residuals), ``gain_error`` {run: rms |g(f)|, the
    fitted common gain error} and ``per_run`` {run: chi2/dof after its nuisance terms}."""
    chi2, n, p = 0.0, 0, 0
    blocks: list[tuple[np.ndarray, np.ndarray, float]] = []
    gain: dict[str, float] = {}
    per_run: dict[str, float] = {}
    sources = set()
    tie = GainTie(obs.frf)  # a hammer's runs share its calibration (mew.diagnose.nuisance)
    with _one_blas_thread():
        for o in obs.frf:
            m = _select(o, part)
            if np.sum(m) < 2:
                continue
            r, k, g, prior = whitened_residual(o, predict_frf(spec, o, o.freq[m]), m, tie=tie)
            sources.add("channel noise" if o.sigma_channel is not None else o.noise.source)
            gain[o.run_id] = float(np.sqrt(np.mean(np.abs(g) ** 2)))
            c_run = float(np.sum(np.abs(r) ** 2) + np.sum(prior ** 2))
            per_run[o.run_id] = c_run / max(2 * r.size - k, 1)
            chi2 += c_run
            n += 2 * r.size + prior.size
            p += k
            df = float(np.median(np.diff(o.freq))) if len(o.freq) > 1 else 1.0
            blocks.append((r, o.freq[m], df))
        if obs.modal:
            obs_t = type(obs)(obs.recording)
            obs_t.modal = list(obs.modal)
            rt, _num, _den = residuals(spec, obs_t, part)
            chi2 += float(np.sum(rt ** 2))
            n += int(rt.size)
            sources.add("assumed table scatter")
    c = lag_correlation_factor(blocks) if blocks else 1.0
    dof = max(n - p, 1)
    red = chi2 / dof
    lo, hi = chi2_band(max(int(dof / c), 1), level)
    hi *= scale
    return {"chi2": float(chi2), "n": int(n), "p": int(p), "c": float(c), "chi2_per_dof": float(red),
            "band": [float(lo), float(hi)], "unexplained": bool(not red <= hi),
            "noise": ", ".join(sorted(sources)), "gain_error": gain, "per_run": per_run}


__all__ = ["adequacy"]
