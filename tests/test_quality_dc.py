"""The ``dc_offset`` check of the data-quality screen on coloured (1/f) noise (mew.diagnose.quality).

The FE truth generator writes noise that is half white, half pink. The pre-trigger mean of such noise
wanders by several of the AR(1) standard errors the check used before (sigma / sqrt(m_eff)), so the
screen warned of offsets on clean FE recordings. The standard error now comes from a white + flicker
spectrum fitted on the pre-trigger and the record's quiet end (:func:`mew.diagnose.quality.offset_se`).
"""

from __future__ import annotations

import numpy as np
import pytest

from mew.diagnose import quality as Q
from mew.diagnose.fe_synth import coloured_noise
from mew.io.types import TimeData

pytestmark = pytest.mark.usefixtures("quiet_mew_warnings")

N, PRE = 2048, 100


def test_offset_standard_error_matches_monte_carlo():
    """z = pre-trigger mean / offset_se over 300 records of the FE generator's own noise process
    (half white, half pink) and of white noise: its sd within 0.85-1.15 (the Monte Carlo sd's own
    relative sd is 1 / sqrt(600) = 4 %: about 3.5 of them), no record beyond the screen's z = 4.9.
    The AR(1) standard error used before gives an sd above 2.5 on the coloured records (measured 4.1)."""
    rng = np.random.default_rng(5)
    for coloured in (True, False):
        X = coloured_noise(rng, (300, N)) if coloured else rng.standard_normal((300, N))
        z = np.array([x[:PRE].mean() / Q.offset_se(x, PRE, N // 4) for x in X])
        assert 0.85 < np.std(z) < 1.15, (coloured, np.std(z))
        assert np.max(np.abs(z)) < Q.Z
        if coloured:
            z_ar1 = np.array([x[:PRE].mean() / (x[:PRE].std() / np.sqrt(Q.m_eff(x[:PRE]))) for x in X])
            assert np.std(z_ar1) > 2.5


def test_white_noise_standard_error_is_the_textbook_one():
    """With no flicker term (B = 0) the sum over the record's lines gives A / m exactly."""
    x = np.random.default_rng(1).standard_normal(N)
    a = 2.0
    se = Q.offset_se(x, PRE, ab=(a, 0.0))
    assert se == pytest.approx(np.sqrt(a / PRE), rel=1e-9)


def _recording(rng: np.random.Generator, hits: int = 3, channels: int = 4) -> TimeData:
    """Hammer hits at 0.05 s (a 3-sample half-sine) with decaying responses; every channel's noise half
    white, half pink at 1 % of its peak (force 0.2 %)."""
    fs = 2048.0
    t = np.arange(N) / fs
    t0 = 0.05
    pulse = np.where((t >= t0) & (t <= t0 + 1.5e-3), np.sin(np.pi * np.clip(t - t0, 0, 1.5e-3) / 1.5e-3), 0.0)
    force = 500.0 * pulse[None, :] + 1.0 * coloured_noise(rng, (hits, N))
    resp = {}
    for c in range(channels):
        y = np.where(t >= t0, np.exp(-(t - t0) * 8.0) * np.sin(2 * np.pi * (40 + 30 * c) * (t - t0)), 0.0)
        resp[f"a{c}"] = y[None, :] + 0.01 * coloured_noise(rng, (hits, N))
    return TimeData(fs=fs, force=force, responses=resp, quantities={k: "acceleration" for k in resp})


def test_screen_passes_coloured_noise_and_catches_a_real_offset():
    """Ten clean records (3 hits, 4 accelerometers and the force: 150 tests): no ``dc_offset``. The
    same data with an offset of 0.1 (10 times the noise's std, ~30 standard errors of the mean) on
    one channel in hit 2: named, that channel and that hit (these bare records fail the screen's
    ``noise_only`` check, which is not what is tested here)."""
    rng = np.random.default_rng(11)
    band = (5.0, 230.0)
    for _ in range(10):
        td = _recording(rng)
        _, sc = Q.screen_time("r", td, td.quantities, "force", band)
        assert not [f for f in sc.findings if f.check == "dc_offset"], [f.detail for f in sc.findings]
    td = _recording(rng)
    bad = dict(td.responses)
    bad["a2"] = bad["a2"].copy()
    bad["a2"][1] += 0.1
    td2 = TimeData(fs=td.fs, force=td.force, responses=bad, quantities=td.quantities)
    _, sc = Q.screen_time("r", td2, td2.quantities, "force", band)
    found = [f for f in sc.findings if f.check == "dc_offset"]
    assert [f.channel for f in found] == ["a2"] and "hit(s) 2" in found[0].detail
    assert float(found[0].detail.split("(")[1].split()[0]) > 10  # standard errors
