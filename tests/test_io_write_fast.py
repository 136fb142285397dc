"""The UFF writer without pyuff's per-set index refresh (mew.io.write._write_sets) writes the bytes pyuff's
own write_sets writes with it: the refresh only rebuilds pyuff's in-memory index of the file's sets.

Asserted byte for byte (the same formatting code writes both files; any difference is a bug), on a time
record with node coordinates (dataset 2411) and several dataset-58 records, and read back to the data
at the format's 12 digits."""

from __future__ import annotations

import numpy as np

from mew.io import load_run, read_recording
from mew.io import write as W
from mew.io.types import Excitation, Run, Sensor, TimeData


def _data() -> tuple[TimeData, list[Sensor], Excitation]:
    rng = np.random.default_rng(3)
    sensors = [Sensor(name=f"a{k}", node=k + 1, dir=1, angle_deg=40.0 * k) for k in range(3)]
    td = TimeData(fs=2048.0, force=rng.standard_normal((2, 700)),
                  responses={s.name: rng.standard_normal((2, 700)) for s in sensors},
                  quantities={s.name: "acceleration" for s in sensors},
                  node_coords={k + 1: (np.cos(k), 0.0, np.sin(k)) for k in range(3)})
    return td, sensors, Excitation(name="force", node=100, dir=1, angle_deg=0.0)


def test_uff_writer_without_refresh_writes_pyuffs_bytes(tmp_path, monkeypatch):
    import pyuff

    td, sensors, exc = _data()
    fast = W.write_uff_time(tmp_path / "fast.uff", td, sensors, exc)

    def plain(path, sets):  # pyuff's write_sets as it is (refresh after every set)
        pyuff.UFF(str(path)).write_sets(sets, mode="add")

    monkeypatch.setattr(W, "_write_sets", plain)
    ref = W.write_uff_time(tmp_path / "plain.uff", td, sensors, exc)
    assert fast.read_bytes() == ref.read_bytes()
    assert len(pyuff.UFF(str(fast)).get_set_types()) == 1 + 2 * (1 + len(sensors))


def test_recording_written_without_refresh_reads_back(tmp_path):
    td, sensors, exc = _data()
    path = W.write_recording(tmp_path / "rec", "write test", sensors,
                             [(Run(id="r1", condition={"hinges": 12, "support": "free", "load_n": 0.0,
                                             "speed_kmh": 0.0}, excitation=exc, file="r1.uff"), td)])
    rec = read_recording(path.parent)
    back = load_run(rec, rec.runs[0])
    np.testing.assert_allclose(back.force, td.force, rtol=1e-11, atol=1e-11)
    for s in sensors:
        np.testing.assert_allclose(back.responses[s.name], td.responses[s.name], rtol=1e-11, atol=1e-11)
