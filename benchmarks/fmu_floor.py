"""Per-step cost of pythonfmu FMUs under a hand-written fmpy master loop, against the empty-FMU floor.

Each row runs ``setReal / doStep / getReal`` through fmpy's ``FMU2Slave`` for ``--steps`` steps of
1 ms after a warm-up, ``--repeat`` times (the repeats of all rows interleaved), and reports the
fastest repeat in microseconds per step (the machine is shared, so the minimum is the honest
estimate of the cost). Rows:

* the empty FMU (``MEWEmpty``: one Real input, one Real output, ``do_step`` returns True): the fixed
  cost of fmpy + pythonfmu, once with 1 input / 1 output value per step and once with the wheel's
  4 / 5 values (the same value reference repeated) so that the ratio isolates the model's own cost;
* the wheel FMU (``MEWWheel``) with its example state space at 4 states and at 40 states
  (``n_ring_modes`` = 0 and 18; 40 states = 20 modes, the target size);
* the same two 4 / 5-value loops with preallocated ctypes arrays passed to ``fmi2SetReal`` /
  ``fmi2DoStep`` / ``fmi2GetReal`` (what a master can save on its own side).

Run: ``.venv/bin/python benchmarks/fmu_floor.py [--steps N] [--repeat R]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import fmpy
from fmpy.fmi2 import FMU2Slave, fmi2Real, fmi2True, fmi2ValueReference

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fmu_src.build import EMPTY_SCRIPT, WHEEL_SCRIPT, build_fmu  # noqa: E402

WHEEL_INPUTS = ("F_susp", "z_road", "v_road", "a_road")
WHEEL_OUTPUTS = ("z_hub", "v_hub", "a_hub", "F_contact", "contact_lost")
TARGET_RATIO = 1.5  # wheel FMU with 20 modes against the floor with the same number of values


@dataclass
class Case:
    """One benchmark row."""

    label: str
    fmu: Path
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    integers: dict[str, int]
    states: int
    raw: bool = False


class Runner:
    """One instantiated FMU and its master loop for one :class:`Case`."""

    def __init__(self, case: Case) -> None:
        self.case = case
        md = fmpy.read_model_description(str(case.fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(case.fmu)),
                                   modelIdentifier=md.coSimulation.modelIdentifier, instanceName=case.label)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for name, value in case.integers.items():
            fmu.setInteger([vr[name]], [value])
        fmu.exitInitializationMode()
        self.in_vr = [vr[n] for n in case.inputs]
        self.out_vr = [vr[n] for n in case.outputs]
        self.t = 0.0
        self.best = float("inf")

    def run(self, n: int) -> float:
        """Run n steps of 1 ms; return microseconds per step."""
        fmu, in_vr, out_vr = self.fmu, self.in_vr, self.out_vr
        values = [0.0] * len(in_vr)
        n_in, n_out = len(in_vr), len(out_vr)
        in_arr, in_val = (fmi2ValueReference * n_in)(*in_vr), (fmi2Real * n_in)()
        out_arr, out_val = (fmi2ValueReference * n_out)(*out_vr), (fmi2Real * n_out)()
        set_real, do_step, get_real, c = fmu.fmi2SetReal, fmu.fmi2DoStep, fmu.fmi2GetReal, fmu.component
        h, t = 1e-3, self.t
        start = time.perf_counter()
        if self.case.raw:
            for k in range(n):
                in_val[0] = 1.0 if k & 1024 else -1.0
                set_real(c, in_arr, n_in, in_val)
                do_step(c, t, h, fmi2True)
                get_real(c, out_arr, n_out, out_val)
                t += h
        else:
            for k in range(n):
                values[0] = 1.0 if k & 1024 else -1.0
                fmu.setReal(in_vr, values)
                fmu.doStep(t, h)
                fmu.getReal(out_vr)
                t += h
        self.t = t
        return (time.perf_counter() - start) / n * 1e6

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def measure(cases: list[Case], steps: int, warmup: int, repeat: int) -> list[float]:
    """Fastest-repeat microseconds per step of every case; repeats interleave the cases so that
    load from other processes hits them alike."""
    runners = [Runner(c) for c in cases]
    for r in runners:
        r.run(warmup)
    for _ in range(repeat):
        for r in runners:
            r.best = min(r.best, r.run(steps))
    for r in runners:
        r.close()
    return [r.best for r in runners]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--warmup", type=int, default=2_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="mew_fmu_bench_") as tmp:
        empty = build_fmu(Path(tmp), EMPTY_SCRIPT)
        wheel = build_fmu(Path(tmp), WHEEL_SCRIPT)
        cases = [
            Case("empty FMU, 1 in / 1 out", empty, ("u",), ("y",), {}, 0),
            Case("empty FMU, 4 in / 5 out", empty, ("u",) * 4, ("y",) * 5, {}, 0),
            Case("wheel FMU, example, 4 states", wheel, WHEEL_INPUTS, WHEEL_OUTPUTS, {"n_ring_modes": 0}, 4),
            Case("wheel FMU, example, 40 states", wheel, WHEEL_INPUTS, WHEEL_OUTPUTS, {"n_ring_modes": 18}, 40),
            Case("empty FMU, 4 / 5, ctypes arrays", empty, ("u",) * 4, ("y",) * 5, {}, 0, raw=True),
            Case("wheel FMU, 40 states, ctypes arrays", wheel, WHEEL_INPUTS, WHEEL_OUTPUTS,
                 {"n_ring_modes": 18}, 40, raw=True),
        ]
        results = list(zip(cases, measure(cases, args.steps, args.warmup, args.repeat), strict=True))
    floor_1 = results[0][1]
    floor_io = results[1][1]
    print(f"fmpy FMU2Slave master loop, {args.steps} steps x {args.repeat} repeats (fastest), h = 1 ms")
    print(f"{'case':34s} {'states':>6s} {'us/step':>9s} {'/ floor 1x1':>12s} {'/ floor 4x5':>12s}")
    for case, us in results:
        print(f"{case.label:34s} {case.states:6d} {us:9.2f} {us / floor_1:12.2f} {us / floor_io:12.2f}")
    for label, wheel_us, floor_us in (
        ("FMU2Slave methods", results[3][1], floor_io),
        ("ctypes arrays", results[5][1], results[4][1]),
    ):
        ratio = wheel_us / floor_us
        verdict = "within" if ratio <= TARGET_RATIO else "above"
        print(f"40-state wheel FMU, {label}: {ratio:.2f} x the empty FMU with the same I/O "
              f"({verdict} the {TARGET_RATIO}x target); model's own cost {wheel_us - floor_us:.2f} us/step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
