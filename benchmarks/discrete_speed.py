"""Speed of the discrete-hinge wheel per ride case: native FMU (fmu_src/native/c/mew_rolling.h) and, for one
case, the pythonfmu FMU, each through vehicle.master.cosimulate with the quarter car at 1 ms (what ``mew
ride --hinge-model discrete`` runs).

Prints per case: build [s] (tables + compile, once per parameter set), table size [MB] (shared by the
instances of a process), run wall time [s], us per step and real-time factor (simulated / wall), the
wheel's contact-loss share. Default reduced: 4 s per case (the machine is shared; say so when quoting).

    PYTHONPATH=. python benchmarks/discrete_speed.py [--duration 4] [--hinges 12 18] [--speeds 40 80]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mew.errors import MewWarning  # noqa: E402
from mew.params import paper_wheel  # noqa: E402
from vehicle.master import cosimulate  # noqa: E402
from vehicle.presets import load_preset  # noqa: E402
from vehicle.slaves import FmuWheel, NativeWheel, native_wheel_fmu  # noqa: E402
from vehicle.study import RideCase, case_metrics, case_road  # noqa: E402


def one(case: RideCase, native: bool, build_dir: Path, fmu: Path | None = None) -> dict:
    p = paper_wheel(case.hinges)
    load = case.car.static_load(p.hub_mass, p.ring_mass)
    kw = dict(hub_mass=p.hub_mass, n_modes=case.n_modes, unilateral=case.unilateral,
              tread_stiffness=case.tread_stiffness, tread_damping=case.tread_damping, discard_on_contact_loss=False)
    t0 = time.perf_counter()
    if native:
        path = native_wheel_fmu(case.hinges, load, case.speed_kmh, build_dir=build_dir, hinge_model=1,
                                step_size=case.dt, **kw)
        import zipfile

        mb = zipfile.ZipFile(path).getinfo("resources/mew_rolling.bin").file_size / 1e6
        w = NativeWheel(path, float(p.ring_mass), instance_name="speed")
    else:
        mb = float("nan")
        w = FmuWheel(fmu, case.hinges, load, case.speed_kmh, instance_name="speed", hinge_model=1, **kw)
    build = time.perf_counter() - t0
    try:
        t1 = time.perf_counter()
        r = cosimulate(case.car, w, case_road(case), case.speed_kmh, case.duration_s, case.dt)
        wall = time.perf_counter() - t1
    finally:
        w.close()
    n = round(case.duration_s / case.dt)
    row = case_metrics(case, r)
    return {"build": build, "mb": mb, "wall": wall, "us": wall / n * 1e6, "rt": case.duration_s / wall,
            "loss": row["contact_loss_share"], "awk": row["awk_rms"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=4.0)
    ap.add_argument("--hinges", type=int, nargs="+", default=[12, 18])
    ap.add_argument("--speeds", type=float, nargs="+", default=[40.0, 80.0])
    ap.add_argument("--contacts", nargs="+", default=["bilateral", "unilateral"])
    ap.add_argument("--preset", default="special_vehicle")
    ap.add_argument("--python", action="store_true", help="also time the pythonfmu FMU on the first case")
    a = ap.parse_args(argv)
    warnings.simplefilter("ignore", MewWarning)
    pre = load_preset(a.preset)
    print(f"# discrete hinges, preset {pre.name}, class B, 1 ms, {a.duration:g} s per case (reduced; shared 2-core "
          "machine)")
    print(f"{'wheel':7s} {'N':>3s} {'km/h':>5s} {'contact':10s} {'build s':>8s} {'MB':>6s} {'wall s':>7s} "
          f"{'us/step':>8s} {'x real':>7s} {'loss':>6s} {'Wk rms':>7s}")
    with tempfile.TemporaryDirectory(prefix="mew-discrete-speed-") as tmp:
        first = True
        for n in a.hinges:
            for v in a.speeds:
                for contact in a.contacts:
                    case = RideCase(hinges=n, speed_kmh=v, road_class="B", seed=1, duration_s=a.duration,
                                    contact=contact, hinge_model="discrete", car=pre.car,
                                    tread_stiffness=pre.tread_stiffness, tread_damping=pre.tread_damping)
                    kinds = ["native"] + (["python"] if a.python and first else [])
                    first = False
                    for kind in kinds:
                        fmu = None
                        if kind == "python":
                            from vehicle.cli import find_fmu

                            fmu = find_fmu()
                        r = one(case, kind == "native", Path(tmp), fmu)
                        print(f"{kind:7s} {n:3d} {v:5g} {contact:10s} {r['build']:8.1f} {r['mb']:6.0f} "
                              f"{r['wall']:7.2f} {r['us']:8.1f} {r['rt']:7.1f} {r['loss']:6.3f} {r['awk']:7.4f}",
                              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
