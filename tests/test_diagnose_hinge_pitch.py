"""discrete_hinges takes its clasp's pitch from the runs' hinge count, not the model's (issue 11 leftover).

A 12-hinge model diagnosing an 18-hinge wheel offered clasps up to 0.99 x 30 deg and wide-clasp starts at
0.93-0.97 x 30 deg; every run is built with the run's 18 hinges (mew.diagnose.evaluate.run_params), where
a clasp at or above the 20 deg pitch is refused (MewInputError), which the fit turns into a penalty
residual: the candidate was kept but its wide-clasp starts (the only way to a split of a fraction of a
bandwidth) always lost, and a third of its width range was a wall."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from mew.diagnose.engine import _spec_from
from mew.diagnose.evaluate import run_params, with_values
from mew.diagnose.hypotheses import HINGE_WIDTH_MAX, library, run_pitch_deg
from mew.errors import MewInputError


def _obs(*counts: int | None) -> SimpleNamespace:
    runs = [SimpleNamespace(run_id=f"r{i}", rows=[], condition={"support": "free", "load_n": 0.0, "speed_kmh": 0.0,
                                                       **({} if n is None else {"hinges": n})})
            for i, n in enumerate(counts)]  # modal-table runs: no FRF, no recorded hits
    return SimpleNamespace(frf=[], modal=runs, runs=runs, recording=SimpleNamespace(sensors=()))


def _discrete(spec, obs):
    return next(h for h in library(spec, obs) if h.name == "discrete_hinges")


@pytest.mark.parametrize("counts, pitch", [((18, 18), 20.0), ((12, 18), 20.0), ((None,), 30.0), ((6,), 30.0)])
def test_discrete_hinges_clasp_fits_the_runs_pitch(counts, pitch):
    spec = _spec_from(None)
    assert spec.params.hinges == 12
    obs = _obs(*counts)
    assert run_pitch_deg(spec, obs) == pytest.approx(pitch)
    h = _discrete(spec, obs)
    width = next(p for p in h.free if p.name == "hinge_width_deg")
    offset = next(p for p in h.free if p.name == "hinge_offset_deg")
    assert width.hi == pytest.approx(HINGE_WIDTH_MAX * pitch)
    assert offset.hi == pytest.approx(pitch + 0.01)
    # every start and the bound build on each run's wheel unchanged
    for w in [width.hi, *(s["hinge_width_deg"] for s in h.starts)]:
        assert w < pitch
        for r in obs.runs:
            assert run_params(with_values(spec, {"hinge_width_deg": w}, {}), r.condition).hinge_width_deg == w
    # three distinct clasp widths per offset, all buildable (before the fix two were refused at 18 hinges)
    assert len({s["hinge_width_deg"] for s in h.starts}) == 3


def test_model_pitch_bound_is_refused_on_an_18_hinge_run():
    """The mechanism the fix removes: the model's 0.99 x 30 deg clasp cannot be built on an 18-hinge run,
    while the run's 0.99 x 20 deg can."""
    spec = _spec_from(None)
    with pytest.raises(MewInputError, match="hinge_width_deg"):
        run_params(with_values(spec, {"hinge_width_deg": HINGE_WIDTH_MAX * 30.0}, {}), {"hinges": 18})
    p = run_params(with_values(spec, {"hinge_width_deg": HINGE_WIDTH_MAX * 20.0}, {}), {"hinges": 18})
    assert p.hinges == 18 and p.hinge_width_deg == pytest.approx(19.8)
