"""Sensor gains profiled on FRF files (issue 11, point 5): an analyser's H1 carries each sensor's
calibration error unchanged, so an FE null exported as FRF files is adequate once the channel gains
are profiled; and a free test's hub mass is still found with them on (the hub-mass fit from its
three best starts: docs/DECISIONS.md, the hub-mass basins)."""

from __future__ import annotations

import tempfile
import warnings
from dataclasses import replace

import numpy as np
import pytest

from mew.diagnose import nuisance
from mew.diagnose.data import load_observations, read_recording_tolerant
from mew.diagnose.engine import _band, _fit_hyp, _grid_starts, _spec_from, baseline_frf
from mew.diagnose.evaluate import ModelSpec, model_modes, predict_frf
from mew.diagnose.fit import fit
from mew.diagnose.hypotheses import baseline_free, library


def _observations(rec_dir, spec0):
    rec = read_recording_tolerant(rec_dir)
    band = _band(rec, spec0, None)
    peaks = lambda run: [(m.f_hz, max(m.zeta, 0.01) * m.f_hz)  # noqa: E731
                         for m in model_modes(spec0, run.condition, f_max=band[1] * 1.1) if m.kind != "hub"]
    return load_observations(rec, band, peaks, model_frf_for=baseline_frf(rec, spec0))


def test_fe_null_exported_as_frf_files_is_adequate_with_the_channel_gains(monkeypatch):
    """FE null seed 9133 (8 sensors, 1 s, 3 hits, milder level, 1 % sensor gain errors) exported as an
    analyser's H1 + coherence UFF 58 files: with the channel gains profiled, the recalibrated
    baseline's held-out chi2/dof is inside the PLAIN 99 % band (0.95 of its edge through
    benchmarks/dtypes.py's fast route with the FRF-file noise estimate of docs/DECISIONS.md 78, 0.44 with the former roughness estimate; without
    the gains this null sat at 1.44 then, the worst of 60 in benchmarks/results/dtypes_frf.json). The
    fitted gains follow the generator's own, relative to their mean (the common part is the run's
    gain g(f)), to 0.4 % (measured 0.10 and 0.16 % on the two runs, of gains drawn at up to 3 %; the
    noise estimate and the recalibrated harmonic model's
    mode-shape misfit of the FE truth set the accuracy). With the gains held at zero the same model
    is flagged (measured 1.44 of the band edge with the former noise estimate; not re-measured):
    the assertion can fail."""
    from benchmarks.dtypes import export_frf_files
    from mew.diagnose import fe_synth as FS
    from mew.diagnose.adequacy import adequacy

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tmp = tempfile.mkdtemp()
        path, truth = FS.make_fe_recording(f"{tmp}/th", None, "milder", 9133, duration=1.0, hits=3, n_sensors=8)
        rec = export_frf_files(path.parent, __import__("pathlib").Path(tmp) / "rec")
        spec0 = _spec_from(None)
        obs = _observations(rec.parent, spec0)
        assert all(o.from_file and nuisance.channel_gain_prior(o) == nuisance.CHANNEL_GAIN_PRIOR for o in obs.frf)
        base = fit(spec0, baseline_free(spec0), obs, part="fit", max_nfev=24, starts=_grid_starts(spec0, []))
    a = adequacy(base.spec, obs)
    assert not a["unexplained"] and a["chi2_per_dof"] < a["band"][1]
    true = np.asarray(truth["sensor_gains"]) - 1.0
    for o in obs.frf:
        g = nuisance.channel_gains(o, predict_frf(base.spec, o))
        t = true[[int(c.name[1:]) - 1 for c in o.channels]]
        assert np.max(np.abs((g - g.mean()) - (t - t.mean()))) < 4e-3
    monkeypatch.setattr(nuisance, "CHANNEL_GAIN_PRIOR", 1e-9)
    a0 = adequacy(base.spec, obs)
    assert a0["unexplained"]


def test_hub_mass_on_frf_files_with_the_channel_gains_on():
    """The engine test's FRF-file free test (15 kg hub, 8 sensors, 2 % noise, noise seed 1) with the
    channel gains profiled: the hub-mass candidate lands within 3 of its stated standard deviations of
    the truth and within 5 % (measured 14.88 kg). Fitted from its single best start (``basins=1``)
    the same fit falls into the light-hub basin (n = 1 pushed above the band; measured 2.96 kg at a
    fit chi2 2792 against 2226): the basin, not the gains, made the light hub. Seed 1, not 0: since
    the separable start choice (DECISIONS 73) the single start finds the right basin on seeds 0, 2-5
    (measured at the merge: 14.6-15.4 kg) and the light basin on seed 1 only, so the three basins
    are still needed (6 of 6 with them)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_diagnose_engine import FREE, SMEARED, make_recording, truth_params

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        truth = ModelSpec(replace(truth_params(), hub_mass=15.0), SMEARED + ("hub_mass",), hub_dofs=("x", "z"))
        rec = make_recording(Path(tempfile.mkdtemp()) / "rec", truth, [("r1", FREE)], seed=1)
        spec0 = _spec_from(None)
        obs = _observations(rec, spec0)
        assert nuisance.channel_gain_prior(obs.frf[0]) == nuisance.CHANNEL_GAIN_PRIOR
        hyp = next(h for h in library(spec0, obs) if h.name == "hub_mass")
        assert hyp.basins == 3
        many = _fit_hyp(spec0, hyp, obs).res
        one = _fit_hyp(spec0, replace(hyp, basins=1), obs).res
    m, s = many.values["hub_mass"], many.sigma["hub_mass"]
    assert abs(m - 15.0) < 3 * s and m == pytest.approx(15.0, rel=0.05)
    assert one.values["hub_mass"] < 5.0 and one.chi2 > many.chi2 + 100
