"""The measured side of the diagnosis: a recording turned into FRF and modal-table observations.

Each FRF run becomes an :class:`FrfObs` (lines in the band, complex H per sensor, the noise model,
the selected line grid used by the fit and its split into fit / held-out blocks); each modal-table
run a :class:`ModalObs` (frequencies and damping ratios with an *assumed* scatter, since tables carry
no noise estimate). Time histories are turned into FRFs with :func:`mew.io.estimate_frf`; their
recorded hits are kept (:class:`mew.diagnose.slack.HitForces`, for models whose response depends on
the hit: slack hinges). A run's excitation level (:func:`excitation_level`) is its measured median peak
force (a shaker run's: its RMS force), else the condition's ``level`` / ``excitation_level``: a number, or a text category taken as
ordinal (soft < medium < hard); an unknown word is ignored with a note.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mew.diagnose.channels import Channel
from mew.diagnose.level_noise import apply_level_noise, pretrigger_variance
from mew.diagnose.noise import NoiseModel, noise_model
from mew.diagnose.quality import Screen, screen_frf, screen_time, truncation
from mew.diagnose.slack import HitForces
from mew.errors import MewInputError
from mew.io import FrfData, ImpactWindow, Recording, TimeData, estimate_frf, load_run
from mew.io.frf_shaker import estimate_frf_shaker, random_segment_s
from mew.io.recording import parse_recording
from mew.io.units import parse_unit, to_si
from mew.jsonfile import read_json

#: assumed scatter of tabulated modal data (relative, 1 sigma): stated in every report
TABLE_SIGMA_F_REL = 0.01
TABLE_SIGMA_ZETA_REL = 0.10
#: width [Hz] of the alternating frequency blocks that split FRF lines into fit and held-out sets
BLOCK_HZ = 3.0


@dataclass
class FrfObs:
    """One FRF run: ``freq`` the selected lines [Hz], ``H`` (sensors, lines), ``sigma`` the noise
    std of Re and Im of each line; ``heldout`` boolean per line (alternating BLOCK_HZ blocks)."""

    run_id: str
    condition: dict[str, Any]
    exc_angle_deg: float
    exc_direction: str
    exc_frame: str
    channels: list[Channel]
    freq: np.ndarray
    H: np.ndarray
    sigma: np.ndarray
    noise: NoiseModel
    heldout: np.ndarray
    full: FrfData  # the whole band (for mode extraction and plots)
    full_sigma: np.ndarray
    level: float | None = None  # excitation level: peak hit force [N] or condition["level"]
    exp_tau_s: float | None = None
    kind: str = "frf"
    hits: Any = None  # mew.diagnose.slack.HitForces: the recorded hits (time-history runs only)
    sigma_channel: np.ndarray | None = None  # channel noise alone at the selected lines (noise.py), or None
    level_scatter: Any = None  # mew.diagnose.level_noise.LevelScatter: scatter against the level-independent noise
    from_file: bool = False  # FRFs read as given (an FRF file), not estimated here from time histories


@dataclass
class ModalRow:
    n: int | None
    f_hz: float | None
    zeta: float | None
    heldout: bool = False


@dataclass
class ModalObs:
    run_id: str
    condition: dict[str, Any]
    rows: list[ModalRow]
    sigma_f_rel: float = TABLE_SIGMA_F_REL
    sigma_zeta_rel: float = TABLE_SIGMA_ZETA_REL
    kind: str = "modal"


@dataclass
class Observations:
    recording: Recording
    frf: list[FrfObs] = field(default_factory=list)
    modal: list[ModalObs] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    screens: dict[str, Screen] = field(default_factory=dict)  # run id -> data-quality screen

    @property
    def quality(self) -> list[dict]:
        """Every finding of the data-quality screen (:mod:`mew.diagnose.quality`), run by run."""
        return [f.to_dict() for sc in self.screens.values() for f in sc.findings]

    def rests_on(self) -> dict:
        """The runs and channels the diagnosis uses, and what the screen excluded."""
        return {"runs": [o.run_id for o in self.runs],
                "channels": {o.run_id: [c.name for c in o.channels] for o in self.frf},
                "excluded_channels": {rid: list(sc.excluded) for rid, sc in self.screens.items() if sc.excluded},
                "dropped_hits": {rid: [k + 1 for k in sc.dropped_hits] for rid, sc in self.screens.items()
                                 if sc.dropped_hits},
                "excluded_runs": [rid for rid, sc in self.screens.items() if sc.run_excluded]}

    @property
    def runs(self) -> list:
        return [*self.frf, *self.modal]

    @property
    def sensor_angles(self) -> dict[str, float]:
        return {s.name: s.angle_deg for s in self.recording.sensors}


def read_recording_tolerant(path: str | Path) -> Recording:
    """Read ``recording.json``; a ``modes`` entry may give ``f_hz: null`` (e.g. a damping table
    without frequencies): it is read with a placeholder frequency and ``extra['f_hz_known'] = False``."""
    p = Path(path)
    jf = p / "recording.json" if p.is_dir() else p
    doc = read_json(jf, label=str(jf))  # size, depth, UTF-8 and number limits: one-line errors
    doc2 = copy.deepcopy(doc)
    if isinstance(doc2, dict) and isinstance(doc2.get("runs"), list):
        for i, r in enumerate(doc2["runs"]):
            exc = r.get("excitation") if isinstance(r, dict) else None
            if isinstance(exc, dict) and isinstance(exc.get("unit"), str) and exc["unit"] != "N":
                # any known force unit (kN, lbf): converted to N on load (mew.io.units); unknown: refused here
                parse_unit(exc["unit"], "force", f"{jf}: runs[{i}].excitation.unit")
                r["_excitation_unit"] = exc["unit"]
                exc["unit"] = "N"
            if isinstance(r, dict) and isinstance(r.get("modes"), list):
                for m in r["modes"]:
                    if isinstance(m, dict) and "f_hz" in m and m["f_hz"] is None:
                        m["f_hz"] = 1.0
                        m["f_hz_known"] = False
    return parse_recording(doc2, file=str(jf), root=jf.parent)


def _selected_lines(freq: np.ndarray, H: np.ndarray, sigma: np.ndarray, band: tuple[float, float],
                    model_peaks: list[tuple[float, float]], coarse: int) -> np.ndarray:
    """Lines within +-3 half-power bandwidths of each peak (measured or model) plus every
    ``coarse``-th line elsewhere, inside ``band``."""
    from scipy.signal import find_peaks

    inb = (freq >= band[0]) & (freq <= band[1])
    keep = np.zeros(len(freq), dtype=bool)
    idx = np.flatnonzero(inb)
    keep[idx[::coarse]] = True
    snr = np.sum(np.abs(H) ** 2 / sigma ** 2, axis=0)
    s = np.log(np.maximum(snr, 1e-30))
    df = freq[1] - freq[0] if len(freq) > 1 else 1.0
    pk, _ = find_peaks(np.where(inb, s, -np.inf), prominence=1.0, distance=max(int(1.0 / df), 1))
    peaks = [(float(freq[i]), max(0.03 * freq[i], 4 * df)) for i in pk]
    for f0, bw in [*peaks, *model_peaks]:
        keep |= inb & (np.abs(freq - f0) <= 3 * bw)
    return keep


def frf_obs(run, data: FrfData, recording: Recording, band: tuple[float, float],
            model_peaks: list[tuple[float, float]], *, level: float | None = None,
            max_lines: int = 500) -> FrfObs:
    sens = {s.name: s for s in recording.sensors}
    names = [n for n in data.sensors if n in sens]
    if not names:
        raise MewInputError("no FRF row belongs to a sensor of the recording", where=f"run {run.id!r}")
    rows = [data.row(n) for n in names]
    H = data.H[rows]
    if data.quantities and len(data.quantities) == len(data.sensors):
        qty = [data.quantities[r] or sens[n].quantity for r, n in zip(rows, names)]
    else:
        qty = [sens[n].quantity for n in names]
    sub = FrfData(freq=data.freq, H=H, sensors=tuple(names), quantities=tuple(qty),
                  coherence=None if data.coherence is None else data.coherence[rows],
                  noise_var=None if data.noise_var is None else data.noise_var[rows],
                  noise_var_coherence=None if data.noise_var_coherence is None else data.noise_var_coherence[rows],
                  n_hits=data.n_hits, exp_tau_s=data.exp_tau_s,
                  noise_var_channel=None if data.noise_var_channel is None else data.noise_var_channel[rows],
                  noise_dof=data.noise_dof, segment_window=data.segment_window, n_averages=data.n_averages)
    nm = noise_model(sub)
    if not np.all(np.isfinite(H)):
        raise MewInputError("FRF has NaN/inf values", where=f"run {run.id!r}")
    df = float(np.median(np.diff(data.freq))) if len(data.freq) > 1 else 1.0
    n_band = int(np.sum((data.freq >= band[0]) & (data.freq <= band[1])))
    coarse = max(4, int(np.ceil(n_band / max(max_lines // 3, 1))))
    keep = _selected_lines(data.freq, H, nm.sigma, band, model_peaks, coarse)
    if keep.sum() > max_lines:  # thin uniformly, keeping the line structure
        idx = np.flatnonzero(keep)
        step = int(np.ceil(len(idx) / max_lines))
        keep[:] = False
        keep[idx[::step]] = True
    if keep.sum() < 10:
        raise MewInputError(f"fewer than 10 FRF lines in {band[0]:g}..{band[1]:g} Hz (line spacing {df:g} Hz)",
                            where=f"run {run.id!r}")
    f = data.freq[keep]
    heldout = (np.floor(f / BLOCK_HZ).astype(int) % 2) == 1
    ch = [Channel(n, sens[n].angle_deg, sens[n].direction, q, sens[n].frame) for n, q in zip(names, qty)]
    exc = run.excitation
    if exc is None:
        raise MewInputError("an FRF run needs its excitation (angle and direction)", where=f"run {run.id!r}")
    lvl = excitation_level(run.condition, level)
    return FrfObs(run.id, dict(run.condition), exc.angle_deg, exc.direction, exc.frame, ch, f, H[:, keep],
                  nm.sigma[:, keep], nm, heldout, sub, nm.sigma, lvl, data.exp_tau_s,
                  sigma_channel=None if nm.sigma_channel is None else nm.sigma_channel[:, keep])


#: ordinal categories of a text excitation level (condition "excitation_level" / "level")
LEVEL_WORDS = {"very soft": 0.5, "soft": 1.0, "low": 1.0, "light": 1.0, "gentle": 1.0, "weak": 1.0,
               "medium": 2.0, "mid": 2.0, "moderate": 2.0, "normal": 2.0,
               "hard": 3.0, "high": 3.0, "heavy": 3.0, "strong": 3.0, "very hard": 4.0}


def excitation_level(condition: dict, measured: float | None = None) -> float | None:
    """A run's excitation level for comparisons between runs: the measured peak hit force [N] when
    the run has time histories, else ``condition["level"]`` or ``condition["excitation_level"]``: a
    number as given, or a text category taken as ordinal (soft < medium < hard, ``LEVEL_WORDS``);
    an unknown word (or no level at all) is ignored (None)."""
    if measured is not None and np.isfinite(measured) and measured > 0:
        return float(measured)
    raw = condition.get("level", condition.get("excitation_level"))
    if raw is None or isinstance(raw, bool):
        return None
    if isinstance(raw, (int, float)):
        return float(raw) if np.isfinite(raw) else None
    if isinstance(raw, str):
        w = " ".join(raw.strip().lower().replace("_", " ").replace("-", " ").split())
        if w in LEVEL_WORDS:
            return LEVEL_WORDS[w]
        try:
            return float(w)
        except ValueError:
            return None
    return None


def modal_obs(run, modes) -> ModalObs:
    rows = []
    for m in modes:
        known = m.extra.get("f_hz_known", True) is not False
        rows.append(ModalRow(m.n, float(m.f_hz) if known else None, m.zeta))
    # held-out rows: every other row in order of (n, f)
    order = sorted(range(len(rows)), key=lambda i: (rows[i].n if rows[i].n is not None else 99, rows[i].f_hz or 0))
    for k, i in enumerate(order):
        rows[i].heldout = k % 2 == 1
    return ModalObs(run.id, dict(run.condition), rows)


def load_observations(recording: Recording, band: tuple[float, float],
                      model_peaks_for=lambda run: [], window: ImpactWindow | None = None,
                      model_frf_for=None) -> Observations:
    """Read every run: units converted to SI (:func:`mew.io.units.to_si`), the data-quality screen
    (:mod:`mew.diagnose.quality`: failed channels and hits are excluded, offsets corrected), time
    histories -> H1 FRFs (force window, and an exponential window with tau = record length / 4 so
    that short records do not leak), FRFs as given, modal tables. ``model_frf_for(run, frf, freq)``
    gives the baseline's FRF (rows of ``frf``, lines ``freq``) for the screen's polarity and scale
    checks, or None."""
    obs = Observations(recording)
    label = str(recording.path / "recording.json") if recording.path is not None else "recording"
    for i, s in enumerate(recording.sensors):
        parse_unit(s.unit, s.quantity, f"{label}: sensors[{i}].unit (sensor {s.name!r})")
    hits_read: dict[str, tuple[str, int]] = {}
    for run in recording.runs:
        data = load_run(recording, run, check_clipping=False)  # clipping: the screen excludes, not refuses
        if isinstance(data, list):
            obs.modal.append(modal_obs(run, data))
            continue
        file = recording.path / run.file if recording.path is not None and run.file else None
        data, unit_notes = to_si(data, recording.sensors, run.excitation, file=file,
                                 excitation_unit=run.extra.get("_excitation_unit"), where=label)
        obs.notes += [f"run {run.id!r}: {n}" for n in unit_notes]
        level = None
        hits_read[run.id] = ("time" if isinstance(data, TimeData) else "frf", data.n_hits)
        if isinstance(data, TimeData):
            if data.force is None:
                raise MewInputError("time data without a force channel: FRFs need the excitation",
                                    where=f"{run.file}")
            data, sc = screen_time(run.id, data, data.quantities, run.excitation.name if run.excitation else None,
                                   band, label=str(file or run.file))
            obs.screens[run.id] = sc
            if sc.run_excluded:
                continue
            signal = run.excitation.signal if run.excitation is not None else "impact"
            if signal != "impact":
                # shaker run: H1 over segments, coherence noise model (mew.io.frf_shaker); the level is
                # the force's RMS [N]; no hits to linearise a slack hinge per hit
                level = float(np.sqrt(np.mean(np.asarray(data.force, dtype=float) ** 2)))
                seg = None
                bws = [2.0 * b for f0, b in model_peaks_for(run) if band[0] <= f0 <= band[1] and b > 0]
                if signal == "random" and bws:  # Welch segments that resolve the model's narrowest mode
                    seg = random_segment_s(min(bws), data.n_samples / data.fs)
                data = estimate_frf_shaker(data, signal, segment_s=seg, f_max=min(data.fs / 2, 2 * band[1]))
                hits = None
            else:
                T = data.n_samples / data.fs
                w = window or ImpactWindow(exp_tau_s=T / 4)
                level = float(np.median(np.max(np.abs(data.force), axis=1)))
                resp = np.stack([np.asarray(data.responses[n], dtype=float) for n in data.responses], axis=1)
                hits = HitForces(data.force, data.fs, pretrigger_variance(data.force, resp), window=w)
                data = estimate_frf(data, w, f_max=min(data.fs / 2, 2 * band[1]))
            from_file = False
        else:
            hits = None
            sc = obs.screens[run.id] = Screen(run.id)
            from_file = True
        H_model = None
        if model_frf_for is not None:
            inb = (data.freq >= band[0]) & (data.freq <= band[1])
            H_model = model_frf_for(run, data, data.freq[inb])
        data = screen_frf(sc, data, band, H_model, from_file=from_file)
        if sc.run_excluded:
            continue
        obs.frf.append(frf_obs(run, data, recording, band, model_peaks_for(run), level=level))
        obs.frf[-1].hits = hits
        obs.frf[-1].from_file = from_file
        raw = run.condition.get("level", run.condition.get("excitation_level"))
        if isinstance(raw, str) and obs.frf[-1].level is None:
            obs.notes.append(f"run {run.id!r}: excitation level {raw!r} is not a number nor a known category "
                             f"({', '.join(sorted(LEVEL_WORDS))}): ignored")
    truncation(obs.screens, hits_read)
    obs.notes += apply_level_noise(obs.frf)  # runs hit harder than another: noise from the level-independent part
    if not obs.frf and not obs.modal and obs.screens:
        fails = [f for sc in obs.screens.values() for f in sc.findings if f.severity == "fail" and f.channel != "*"]
        f = fails[0] if fails else next(f for sc in obs.screens.values() for f in sc.findings)
        detail = f.detail if len(f.detail) <= 160 else f.detail[:157] + "..."
        raise MewInputError(f"no run passed the data-quality screen ({len(fails)} channel(s) failed; first: run "
                            f"{f.run!r} {f.channel}: {f.check}, {detail})", where=label)
    return obs
