"""Timings of the wheel model on this machine: loaded eigen-solve and FRFs.

Targets (issue): a loaded eigen-solve with 60 harmonics well under 0.1 s; 2,000 frequencies x 12
sensors of FRF well under 0.5 s. Prints the median of repeated runs. Run: python benchmarks/speed.py
"""

from __future__ import annotations

import statistics
import time
import warnings

import numpy as np

from mew.errors import MewWarning
from mew.frf import sensor_frf
from mew.modes import modes
from mew.params import paper_wheel
from mew.system import assemble

warnings.simplefilter("ignore", MewWarning)


def timeit(fn, repeat: int = 7) -> float:
    fn()  # warm-up
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main() -> None:
    p = paper_wheel(12)
    phys = ["ring", "smeared_foundation", "ground_contact"]
    loaded = assemble(p, phys, harmonics=60, frame="ground", load_n=3000)
    free = assemble(p, harmonics=60)
    f = np.linspace(0.5, 250, 2000)
    sensors = np.arange(0, 360, 30)
    rows = [
        ("static contact + assembly, 60 harmonics", lambda: assemble(p, phys, harmonics=60, frame="ground",
                                                                     load_n=3000), 0.1),
        ("loaded eigen-solve, Arnoldi 12 modes, 60 harm.", lambda: modes(loaded, method="arnoldi", k=12), 0.1),
        ("loaded eigen-solve, dense cross-check", lambda: modes(loaded, method="dense"), None),
        ("static + Arnoldi together", lambda: modes(assemble(p, phys, harmonics=60, frame="ground", load_n=3000),
                                                    method="arnoldi", k=12), 0.1),
        ("FRF 2000 freq x 12 sensors, free, 60 harm.", lambda: sensor_frf(free, f, 0.0, sensors), 0.5),
        ("FRF 2000 freq x 12 sensors, loaded, 60 harm.", lambda: sensor_frf(loaded, f, 90.0, sensors), 0.5),
    ]
    print(f"{'case':<50}{'median [ms]':>12}{'target [ms]':>13}")
    for name, fn, target in rows:
        t = timeit(fn)
        print(f"{name:<50}{1e3 * t:>12.1f}{('' if target is None else f'{1e3 * target:.0f}'):>13}")


if __name__ == "__main__":
    main()
