"""How the located signatures move under round-off-sized changes of the recalibrated baseline and
under the recording's noise seed (issue 11, the located signatures' robustness; docs/DECISIONS.md).

For each recording (the test suite's small ones: discrete hinges, a null, a hub mass, rotation; the
harmonic generator's slack hinges; the FE generator's foundation defect, crack and null) and noise
seed: recalibrate the baseline as the engine does, then locate the residual of the baseline and of
``--draws`` baselines moved by ``--scale`` standard errors in random directions (the measured modes
are extracted once per recording: they do not depend on the model). Prints per recording and seed
the baseline's located (mode: signature) list and how many draws changed it; with ``--verbose`` the
evidence of every signature.

    python benchmarks/locate_robustness.py [--seeds 0 1 2] [--draws 6] [--scale 1e-3] [--cases hinges null]
    python benchmarks/locate_robustness.py --peak-noise-mc [--draws 12]   # locate.peak_noise against Monte Carlo
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from mew.diagnose import engine as E
from mew.diagnose import locate as LOC
from mew.diagnose.data import read_recording_tolerant
from mew.diagnose.evaluate import ModelSpec, with_values
from mew.diagnose.fit import fit
from mew.diagnose.hypotheses import baseline_free


def _engine_cases():
    from tests.test_diagnose_engine import FREE, SMEARED, truth_params

    hinges = ModelSpec(replace(truth_params(), hinge_offset_deg=7.0, hinge_width_deg=10.0), ("ring", "discrete_hinges"))
    hub = ModelSpec(replace(truth_params(), hub_mass=15.0), SMEARED + ("hub_mass",), hub_dofs=("x", "z"))
    return {
        "hinges": (hinges, [("r1", FREE)]),
        "null": (ModelSpec(truth_params(), SMEARED), [("r1", FREE)]),
        "hub": (hub, [("r1", FREE)]),
        "rotation": (ModelSpec(truth_params(), SMEARED + ("rotation",)), [("r0", FREE), ("r80", dict(FREE, speed_kmh=80.0))]),
    }


CASES = ("hinges", "null", "hub", "rotation", "slack", "fe_foundation", "fe_crack", "fe_null")


def write_case(case: str, seed: int, out: Path) -> tuple[Path, float | None]:
    """The recording of ``case`` at noise seed ``seed`` under ``out``; (its directory, f_max or None)."""
    if case in ("hinges", "null", "hub", "rotation"):
        from tests.test_diagnose_engine import make_recording

        truth, runs = _engine_cases()[case]
        return make_recording(out, truth, runs, seed=seed), None
    if case == "slack":
        from mew.diagnose import synth as S

        path, _ = S.make_recording(out, "slack_hinges", "milder", 7 + seed, duration=1.0, hits=2, harmonics=12, n_sensors=6)
        return path.parent, 200.0
    from benchmarks.defects import fe_recording

    kind = {"fe_foundation": "foundation", "fe_crack": "crack", "fe_null": None}[case]
    path, _ = fe_recording(out, kind, "strong", seed=3 + seed, n_sensors=8, f_max=150.0, runs=1)
    return Path(path), 150.0


def recalibrated(rec_dir: Path, f_max: float | None):
    """(observations, recalibrated baseline FitResult, band) as the engine's steps 1-2 give them."""
    rec = read_recording_tolerant(rec_dir)
    spec0 = E._spec_from(None)
    band = E._band(rec, spec0, f_max)
    obs = E.observations_for_fit(rec, spec0, band)
    base = fit(spec0, baseline_free(spec0), obs, part="fit", max_nfev=24, starts=E._grid_starts(spec0, []))
    return obs, base, band


def perturbed(base, obs, z: np.ndarray, scale: float) -> ModelSpec:
    """The recalibrated spec with each fitted parameter moved by scale x z_i x its standard error."""
    sa = {c.name: c.angle_deg for o in obs.frf for c in o.channels}
    vals = {nm: base.values[nm] + scale * base.sigma[nm] * zi for nm, zi in zip(base.names, z)}
    return with_values(base.spec, vals, sa)


class memoised_measured_modes:
    """Within the block, locate's measured-mode extraction is done once per run (it reads the data only)."""

    def __enter__(self):
        self._orig = LOC.measured_modes
        memo: dict = {}

        def mm(o, f_hi):
            key = (id(o), f_hi)
            if key not in memo:
                memo[key] = self._orig(o, f_hi)
            return memo[key]

        LOC.measured_modes = mm
        return self

    def __exit__(self, *exc):
        LOC.measured_modes = self._orig


def signature_set(mismatch: list[dict]) -> tuple:
    """The located result reduced to what a reader acts on: (mode, signature kind) per mismatch (the
    signature's numbers stripped: they may move with the data without changing what it says)."""
    return tuple(sorted((m["mode"], m["signature"].split(" (")[0]) for m in mismatch))


def peak_noise_mc(draws: int = 12, rels: tuple[float, ...] = (0.02, 0.1), seed: int = 0) -> None:
    """Monte Carlo check of :func:`mew.diagnose.locate.peak_noise`: the n = 2 pair of the test wheel's
    8-sensor FRF (0.5-260 Hz) with complex Gaussian noise of ``rel`` x each channel's median |H|,
    extracted as locate does; the scatter of the measured frequency and the mean 1 - MAC of the shape
    against the mean shape beside the estimates."""
    from types import SimpleNamespace

    from mew.diagnose.data import Channel
    from mew.diagnose.evaluate import run_system, system_frf
    from mew.io import FrfData
    from mew.io.modal import extract_modes
    from mew.modes import modes
    from tests.test_diagnose_engine import ANGLES, FREE, SMEARED, truth_params

    system = run_system(ModelSpec(truth_params(), SMEARED), FREE)
    ch = [Channel(f"a{i}", a, "radial", "acceleration", "ring") for i, a in enumerate(ANGLES)]
    freq = np.arange(1, 521) * 0.5
    H = system_frf(system, freq, 10.0, "radial", ch)
    f2 = next(m.f_hz for m in modes(system, method="dense", include_rigid=False) if m.n == 2)
    rng = np.random.default_rng(seed)
    print("| noise / median abs H | std of f [Hz] (MC) | sd_f_hz (median) | mean 1 - MAC (MC) | noise_mac (median) |")
    print("|---|---|---|---|---|")
    for rel in rels:
        sig = rel * np.median(np.abs(H), axis=1, keepdims=True) * np.ones(H.shape)
        fs, shapes, sds, nms = [], [], [], []
        for _ in range(draws):
            d = FrfData(freq=freq, H=H + sig * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)),
                        sensors=tuple(c.name for c in ch), quantities=("acceleration",) * len(ch))
            m = min(extract_modes(d, 2.0, 250.0, max_order=40), key=lambda m: abs(m.f_hz - f2))
            pn = LOC.peak_noise(SimpleNamespace(full=d, full_sigma=sig), m.f_hz, m.zeta)
            fs.append(m.f_hz)
            shapes.append(m.shape * np.exp(-1j * np.angle(m.shape[0])))
            sds.append(pn["sd_f_hz"])
            nms.append(pn["noise_mac"])
        ref = np.mean(shapes, axis=0)
        mac = [abs(np.vdot(ref, a)) ** 2 / np.real(np.vdot(ref, ref) * np.vdot(a, a)) for a in shapes]
        print(f"| {rel:g} | {np.std(fs, ddof=1):.3g} | {np.median(sds):.3g} | {1 - np.mean(mac):.3g} | {np.median(nms):.3g} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2])
    ap.add_argument("--draws", type=int, default=6)
    ap.add_argument("--scale", type=float, default=1e-3)
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--peak-noise-mc", action="store_true", help="only the Monte Carlo check of peak_noise")
    a = ap.parse_args()
    warnings.simplefilter("ignore")
    if a.peak_noise_mc:
        peak_noise_mc(a.draws)
        return
    tmp = Path(tempfile.mkdtemp(prefix="mew_locate_rob_"))
    try:
        print(f"| recording | seed | located (mode: signature) | draws changed ({a.draws} at {a.scale:g} sigma) | s |")
        print("|---|---|---|---|---|")
        for case in a.cases:
            for seed in a.seeds:
                t0 = time.process_time()
                rec_dir, f_max = write_case(case, seed, tmp / f"{case}_{seed}")
                obs, base, band = recalibrated(rec_dir, f_max)
                rng = np.random.default_rng(1000 + seed)
                with memoised_measured_modes():
                    mm0, _ = LOC.locate(base.spec, obs, f_hi=band[1])
                    ref = signature_set(mm0)
                    changed = []
                    for _ in range(a.draws):
                        mm, _ = LOC.locate(perturbed(base, obs, rng.standard_normal(len(base.names)), a.scale), obs,
                                           f_hi=band[1])
                        if signature_set(mm) != ref:
                            changed.append(sorted(set(signature_set(mm)) ^ set(ref)))
                txt = "; ".join(f"{k}: {s}" for k, s in ref) or "-"
                print(f"| {case} | {seed} | {txt} | {len(changed)}{' ' + str(changed[:2]) if changed else ''} | "
                      f"{time.process_time() - t0:.1f} |", flush=True)
                if a.verbose:
                    for m in mm0:
                        print(f"    {m['mode']}: {m['signature']}  share {m['share']}  {m.get('evidence', '')}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
