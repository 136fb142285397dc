"""The proof on concealed data, in small: for every effect of the generator (mew.diagnose.synth) one
recording at each concealment level, diagnosed against the paper's REF model without being told what
is in it. Small recordings (7 radial accelerometers, 3 hits per run, 1 s records at 2048 Hz) keep
each diagnosis to 24-51 s of one core (measured while the benchmark shared the machine); the rates
over 20 seeds per effect and level, the false alarms and the comparator are in
benchmarks/diagnose.py. These fixed seeds are not the benchmark's (1000-1019). The milder level
runs with MEW_SLOW=1 (all 16 pass; measured 8.5 min for the whole suite with them, 10 is the limit).

milder: the effect is 0.5 half-power bandwidths (20 % of the damping pattern) at 1 % noise;
concealed: 0.25 bandwidths (10 %) at 3 % noise (noise relative to each channel's RMS)."""

from __future__ import annotations

import os
import warnings

import pytest

from mew.diagnose import synth as S
from mew.diagnose.engine import diagnose

SLOW = pytest.mark.skipif(not os.environ.get("MEW_SLOW"), reason="milder level: MEW_SLOW=1 (suite time)")
# the concealed level (the harder one) in every run of the suite; the milder level with MEW_SLOW=1
CASES = [pytest.param(e, "concealed", 12, id=f"{e}-concealed") for e in S.EFFECTS] + \
    [pytest.param(e, "milder", 11, id=f"{e}-milder", marks=SLOW) for e in S.EFFECTS]


def _diagnose(tmp_path, effect, level, seed):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        path, truth = S.make_recording(tmp_path / "rec", effect, level, seed, duration=1.0, n_sensors=7)
        return diagnose(path.parent, None, plots=False), truth


@pytest.mark.parametrize("effect,level,seed", CASES)
def test_concealed_effect_is_named(tmp_path, effect, level, seed):
    doc, truth = _diagnose(tmp_path, effect, level, seed)
    v = doc["verdict"]
    assert v["physics"][0] == effect, (v, truth["calibration"])
    first = next(f for f in doc["findings"] if f["physics"] == effect)
    assert first["accepted"] and first["score"]["p_value"] < 1e-3
    # the fit improves on data it did not use
    assert first["heldout_error_after"] < first["heldout_error_before"]


@pytest.mark.parametrize("level,seed", [("concealed", 12), pytest.param("milder", 11, marks=SLOW)])
def test_nothing_missing_gives_none_and_an_adequate_model(tmp_path, level, seed):
    doc, _ = _diagnose(tmp_path, None, level, seed)
    assert doc["verdict"]["physics"] == ["none"]
    assert not doc["verdict"]["unexplained"]
