"""Speed and accuracy of the discrete-hinge wheel's stepping (fmu_src/rolling_pair.py) as the FMU builds it.

Prints, per hinge count, speed and contact mode (the FMU's defaults: 40 harmonics, 12 modes per node,
tread 1e7 N/m and 2 kN s/m, 1 ms steps):

1. states, Magnus cells per pitch, build time (mew.rolling LPV model) and plan time (phase-grid maps);
2. us per 1 ms step of the stepper alone (no FMI; CPU time of the thread, so that the other users of
   the shared machine count less), no event in the step, and the mean over the steps that hold an
   event (the examined sub-intervals);
3. accuracy against solve_ivp (DOP853, rtol 1e-11) of the same LPV system with the road chain (the
   road restarts from the held inputs at every communication point) on a 3-sine road (1 mm, 7/23/61 Hz)
   in contact: the one-step error (each step started from the reference state; max over the run) and
   the error after the whole run (relative state norm; contact force, max over the run, relative to
   its swing);
4. with ``--case``: the co-simulation real-time factor of a whole case (quarter car + the FMU through
   fmpy, class B, 12 hinges, 40 km/h, unilateral), discrete against smeared hinges.

Measured (2026-12-14, load average ~20 on the 2 shared cores; CPU times): 131-147 states, 128-192
cells; plan 16-63 s; 107-146 us per step without an event, 2.8-4.4 ms per step with one; against
solve_ivp over 1 s (12 hinges, 40 km/h): one-step state error 1.2e-2 and 5.4e-3 after 1 s (relative
state norm, carried by the kHz ring modes of the Ritz basis: 4.8e-4 at 80 km/h, where the cells are
shorter in time), contact force within 8.8e-5 of its swing; the whole case through fmpy reached
0.2x real time (smeared 0.9x on the same loaded machine): far from the 50x target, which needs the
native FMU (fewer Python calls) and fewer states.

The reference run is ``--run 0.2`` s by default (reduced; ``--run 1`` for the 1 s of the brief: about
a minute per row on this machine). The machine is shared: the times are what they were when run.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmu_src.rolling_model import rolling_pair  # noqa: E402
from fmu_src.wheel_model import OUTPUTS, default_parameters, f_susp_static  # noqa: E402
from mew.errors import MewWarning  # noqa: E402

H = 1e-3


def fmu_params(n: int, v: float, unilateral: bool) -> dict:
    return default_parameters() | {"hinges": n, "speed_kmh": v / 3.6, "hinge_model": 1, "unilateral": unilateral,
                                   "tread_stiffness": 1e7, "tread_damping": 2e3}


def road_u(k: int, fs: float) -> np.ndarray:
    t = k * H
    z = zd = zdd = 0.0
    for f, a in ((7.0, 1e-3), (23.0, 3e-4), (61.0, 1e-4)):
        om = 2 * np.pi * f
        z += a * np.sin(om * t)
        zd += a * om * np.cos(om * t)
        zdd -= a * om * om * np.sin(om * t)
    return np.array([fs, z, zd, zdd, 1.0])


def timing(rp, fs: float, n_steps: int = 2000) -> tuple[float, float, int]:
    """(us per step without events, us per step with events, steps with events) on the 3-sine road
    and, for the event steps, a hub pulled up by 6 kN every 100 ms for 10 ms."""
    pr = rp.pair
    nx = pr.nx
    x, mode, armed = rp.x0.copy(), 0, True
    t_plain, t_ev, n_plain, n_ev = 0.0, 0.0, 0, 0
    for k in range(n_steps):
        u = road_u(k, fs)
        if (k % 100) < 10:
            u[0] -= 6000.0
        x = x.copy()
        x[nx - 2 : nx] = 0.0
        a = time.thread_time()
        x, mode, armed = pr.instant(x, u, mode, armed)
        r = pr.advance(x, u, mode, armed, H)
        dtw = time.thread_time() - a
        if r.events:
            t_ev, n_ev = t_ev + dtw, n_ev + 1
        else:
            t_plain, n_plain = t_plain + dtw, n_plain + 1
        x, mode, armed = r.x, r.mode, r.armed
    return t_plain / max(n_plain, 1) * 1e6, (t_ev / n_ev * 1e6 if n_ev else float("nan")), n_ev


def accuracy(rp, fs: float, run_s: float) -> tuple[float, float, float]:
    """(max one-step state error, state error after the run, max contact-force error / swing), contact."""
    pr = rp.pair
    nx = pr.nx
    jf = list(OUTPUTS).index("contact_force")
    z = np.concatenate([rp.x0[:nx], road_u(0, fs)])
    x = rp.x0.copy()
    one, f_err, f_ref = 0.0, [], []
    for k in range(int(round(run_s / H))):
        u = road_u(k, fs)
        z[nx:] = u
        z[nx - 2 : nx] = 0.0
        x = x.copy()
        x[nx - 2 : nx] = 0.0
        sol = solve_ivp(lambda t, y: pr.Z_at(0, t) @ y, (k * H, (k + 1) * H), z, method="DOP853", rtol=1e-11,
                        atol=1e-14)
        z_new = sol.y[:, -1].copy()
        x_one = pr.advance(np.append(z[:nx], (k * H) % pr.Tp), u, 0, True, H).x
        one = max(one, float(np.linalg.norm(x_one[:nx] - z_new[:nx]) / np.linalg.norm(z_new[:nx])))
        r = pr.advance(x, u, 0, True, H)
        x = r.x
        z = z_new
        yr = pr.outputs(0, np.append(z[:nx], ((k + 1) * H) % pr.Tp), u)
        f_err.append(r.y[jf] - yr[jf])
        f_ref.append(yr[jf])
    end = float(np.linalg.norm(x[:nx] - z[:nx]) / np.linalg.norm(z[:nx]))
    return one, end, float(np.abs(f_err).max() / np.ptp(f_ref))


def case_rtf(duration: float) -> list[tuple[str, float, float]]:
    """(hinge model, init wall [s], real-time factor) of a class-B unilateral case through the FMU."""
    from mew.params import paper_wheel
    from vehicle.cli import find_fmu
    from vehicle.master import cosimulate
    from vehicle.slaves import FmuWheel
    from vehicle.study import RideCase, case_road

    fmu = find_fmu()
    out = []
    for hm in ("smeared", "discrete"):
        case = RideCase(hinges=12, speed_kmh=40.0, road_class="B", seed=1, duration_s=duration, contact="unilateral",
                        hinge_model=hm)
        p = paper_wheel(12)
        load = case.car.static_load(p.hub_mass, p.ring_mass)
        a = time.perf_counter()
        w = FmuWheel(fmu, 12, load, 40.0, hub_mass=p.hub_mass, n_modes=case.n_modes, unilateral=True,
                     tread_stiffness=case.tread_stiffness, tread_damping=case.tread_damping,
                     discard_on_contact_loss=False, instance_name=f"rtf{hm}", hinge_model=int(hm == "discrete"))
        t_init = time.perf_counter() - a
        try:
            a = time.perf_counter()
            cosimulate(case.car, w, case_road(case), 40.0, duration, case.dt)
            wall = time.perf_counter() - a
        finally:
            w.close()
        out.append((hm, t_init, duration / wall))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hinges", type=int, nargs="+", default=[12, 18])
    ap.add_argument("--speeds", type=float, nargs="+", default=[40.0, 80.0])
    ap.add_argument("--run", type=float, default=0.2, help="reference run [s] (1 for the full check)")
    ap.add_argument("--case", type=float, default=0.0, help="co-simulated case length [s] (0: skip)")
    a = ap.parse_args(argv)
    warnings.simplefilter("ignore", MewWarning)
    print(f"# discrete-hinge stepping, 1 ms steps, FMU defaults; reference run {a.run:g} s"
          + (" (reduced)" if a.run < 1 else ""))
    print("# N  km/h contact     states cells build_s plan_s  us/step  us/event-step (n)  one-step_err  "
          "run_err  F_err/swing")
    for n in a.hinges:
        for v in a.speeds:
            for uni in (False, True):
                prm = fmu_params(n, v, uni)
                fs = f_susp_static(prm)
                t0 = time.perf_counter()
                rp = rolling_pair(prm, tuple(OUTPUTS))
                t1 = time.perf_counter()
                rp.pair.plan(H)
                t2 = time.perf_counter()
                us, us_ev, n_ev = timing(rp, fs)
                one, end, ferr = accuracy(rp, fs, a.run) if not uni else (np.nan, np.nan, np.nan)
                print(f"{n:3d} {v:5g} {'unilateral' if uni else 'bilateral ':10s} {rp.pair.nx:6d} {rp.pair.G:5d} "
                      f"{t1 - t0:7.1f} {t2 - t1:6.1f} {us:8.1f}  {us_ev:8.0f} ({n_ev:3d})       {one:9.2e}  "
                      f"{end:8.2e}  {ferr:8.2e}", flush=True)
    if a.case > 0:
        print(f"# whole case through the FMU (fmpy master, quarter car), class B, 12 hinges, 40 km/h, unilateral, "
              f"{a.case:g} s")
        for hm, t_init, rtf in case_rtf(a.case):
            print(f"  {hm:9s} init {t_init:6.1f} s   real-time factor {rtf:6.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
