"""The candidate library: every physics term a baseline model may have left out, as a hypothesis.

Kept apart from the fitting (like pysindy's feature libraries): a :class:`Hypothesis` says which terms
it adds (and which foundation it replaces), which extra parameters it brings with bounds and starting
values, and which runs it can matter for. :func:`library` builds the candidates for a baseline and a
set of observations; :func:`combine` makes a pair (or more) when one term alone is not enough.

    from mew.diagnose.hypotheses import library, combine
    hyps = library(baseline_spec, observations)        # list[Hypothesis]
    h = combine(hyps[0], hyps[1])                       # the two together

Baseline recalibration parameters (a parameter error is not missing physics) are in
:func:`baseline_free`: k_r, k_v, EI, c_r, c_v.

Structural damping comes three ways (:data:`STRUCTURAL`): ``hysteretic_damping`` (one loss factor eta
for ring and hinges: zeta = eta / 2 for every n), ``ring_loss`` (eta_ring), ``hinge_loss`` (eta_hinge)
both together by the engine's greedy second round; offered when the baseline has none of them.
Viscous damping that does not scale with the hinge count (:mod:`mew.terms.viscous`, the Table 4
trend): ``tread_damping`` (c_tread_r, c_tread_v) and ``mass_damping`` (alpha_m), offered when damping
is observed at two or more hinge counts.

Ranges that matter: ``hub_mass`` 0.5 .. 1e5 kg (log; starts a factor-2 grid over 1 .. 6.4e4 kg: a
heavy hub, nearly a fixed one, moves n = 1 by a fraction of a bandwidth only); ``discrete_hinges``
clasp widths up to 0.99 of the pitch (wide clasps split n = N/2 by a fraction of a bandwidth; starts
at 0.1, 0.93 and 0.97 pitch); ``slack_hinges`` twice: on loaded ground runs (the static taut/slack
state) and, for free runs hit at different levels (recorded hits, hardest >= 1.5 x softest), as the
equivalent linearisation per hit of :mod:`mew.diagnose.slack` with the pre-tension and the hinge
offset free (signature: a shift growing with excitation level).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mew.diagnose.evaluate import ModelSpec, get_value
from mew.diagnose.fit import FreeParam

FOUNDATION_REPLACING = ("discrete_hinges", "slack_hinges")
#: hub_mass bounds [kg] (log-parametrised)
HUB_MASS_BOUNDS = (0.5, 1e5)
#: hub_mass starts fitted (docs/DECISIONS.md, the hub-mass basins): a free test's misfit has a basin
#: where n = 1 sits in the band at f1 sqrt(1 + m_ring / m_hub) (f1 the fixed-hub frequency) and one for
#: every hub light enough to push it above the band (only the total-mass line is left, which the common
#: gain g(f) follows); the starts' costs at the baseline differ by ~1 % and do not rank them
HUB_MASS_BASINS = 3
#: widest clasp tried by discrete_hinges, as a fraction of the hinge pitch
HINGE_WIDTH_MAX = 0.99


@dataclass(frozen=True)
class Hypothesis:
    """A candidate: ``name`` (term name, or names joined by '+'), ``terms`` added, ``replaces``
    (terms removed: the smeared foundation when the hinges become discrete), ``free`` parameters,
    ``fixed`` parameter values, alternative ``starts``, ``relevant`` run ids (where it can change the
    prediction), ``hub_dofs`` for hub_mass, and a one-line ``why`` (what it models)."""

    name: str
    terms: tuple[str, ...]
    replaces: tuple[str, ...] = ()
    free: tuple[FreeParam, ...] = ()
    fixed: dict[str, Any] = field(default_factory=dict)
    starts: tuple[dict[str, float], ...] = ()
    relevant: tuple[str, ...] = ()
    hub_dofs: tuple[str, ...] | None = None
    why: str = ""
    #: start from the recalibrated baseline (not the model as given): for terms whose starts are
    #: ranked by one evaluation and whose landscape has several minima (the hinge offset)
    from_recalibrated: bool = False
    #: fitted from this many of its own ``starts`` (the best by one evaluation each; the lowest fitted
    #: chi2 kept), not from the single best: for terms whose misfit has separate basins that one
    #: evaluation cannot rank (the hub mass: a light hub pushes n = 1 out of the band)
    basins: int = 1

    def apply(self, spec: ModelSpec) -> ModelSpec:
        from dataclasses import replace

        s = spec.with_physics(add=self.terms, remove=self.replaces)
        if self.hub_dofs is not None:
            s = replace(s, hub_dofs=self.hub_dofs)
        return s

    @property
    def k(self) -> int:
        return len(self.free)


def baseline_free(spec: ModelSpec, *, damping: bool = True) -> list[FreeParam]:
    """The baseline's own parameters (recalibration): stiffnesses within a factor 3 (k_v signed,
    within +-3 |k_v|), viscous damping within a factor 20 (c_v signed)."""
    p = spec.params
    out = [FreeParam("k_r", p.k_r / 3, p.k_r * 3), FreeParam("EI", p.EI / 3, p.EI * 3)]
    kv = p.k_v
    s = max(abs(kv), 0.05 * p.k_r)
    out.append(FreeParam("k_v", kv - 3 * s, kv + 3 * s, scale=s))
    if damping:
        cr, cv = p.damping()
        cr = cr if cr > 0 else 1000.0
        out.append(FreeParam("c_r", cr / 20, cr * 20))
        sc = max(abs(cv), 0.2 * cr)
        out.append(FreeParam("c_v", cv - 20 * sc, cv + 20 * sc, scale=sc))
    return out


def library(spec: ModelSpec, obs, *, per_sensor_masses: bool = False) -> list[Hypothesis]:
    """Candidates for the terms not in ``spec.physics`` that can matter for some run of ``obs``."""
    have = set(spec.physics)
    runs = obs.runs
    ids = lambda pred: tuple(r.run_id for r in runs if pred(r.condition))  # noqa: E731
    frf_ids = tuple(o.run_id for o in obs.frf)
    out: list[Hypothesis] = []
    N = spec.params.hinges
    # the runs' own hinge count sets the pitch (as for the free-run slack_hinges): a 12-hinge model
    # diagnosing an 18-hinge wheel offered clasps up to 0.99 x 30 deg, which cannot be built on the runs'
    # 20 deg pitch (run_params refuses them, the fit scores a penalty): the wide-clasp starts always lost
    pitch = run_pitch_deg(spec, obs)
    n_runs = int(round(360.0 / pitch))
    foundation_free = not (have & set(FOUNDATION_REPLACING))

    rel = ids(lambda c: c.get("speed_kmh", 0) > 0)
    if "rotation" not in have and rel:
        out.append(Hypothesis("rotation", ("rotation",), relevant=rel,
                              why="spin: Coriolis and centrifugal terms with hoop tension (ring frame)"))
    if "pretension" not in have:
        out.append(Hypothesis("pretension", ("pretension",),
                              free=(FreeParam("sigma0", -1e6, 5e6, x0=0.0, log=False, scale=1e5),),
                              relevant=tuple(r.run_id for r in runs),
                              why="hoop pre-stress sigma0: stiffens n >= 2 as (n^2 - 1)^2"))
    if "discrete_hinges" not in have and foundation_free:
        # narrow clasps split n = N/2 strongly; wide ones (nearly the whole pitch, the only way a
        # split can be as small as a fraction of a bandwidth) weakly: starts at both ends
        starts = tuple({"hinge_offset_deg": pitch * f, "hinge_width_deg": w * pitch}
                       for f in (0.125, 0.375, 0.625, 0.875) for w in (0.1, 0.93, 0.97))
        out.append(Hypothesis(
            "discrete_hinges", ("discrete_hinges",), replaces=("smeared_foundation",),
            free=(FreeParam("hinge_offset_deg", -0.01, pitch + 0.01, x0=0.25 * pitch, log=False, scale=2.0),
                  FreeParam("hinge_width_deg", 0.0, HINGE_WIDTH_MAX * pitch, x0=0.1 * pitch, log=False,
                            scale=2.0)),
            fixed={"hinges": N}, starts=starts, relevant=tuple(r.run_id for r in runs),
            why=f"{n_runs} hinges at their own angles: couples n, p with n +- p a multiple of N, splits pairs with "
                "N | 2n"))
    rel = ids(lambda c: c.get("support") == "ground" and c.get("load_n", 0) > 0)
    if "slack_hinges" not in have and foundation_free and rel:
        out.append(Hypothesis(
            "slack_hinges", ("slack_hinges", "ground_contact"), replaces=("smeared_foundation",),
            free=(FreeParam("hinge_pretension", 10.0, 1e5, x0=max(get_value(spec, "hinge_pretension"), 10.0)),
                  FreeParam("hinge_offset_deg", -0.01, pitch + 0.01, x0=0.5 * pitch, log=False, scale=2.0)),
            relevant=rel, why="tension-only hinges: the lower ones go slack under load"))
    elif "slack_hinges" not in have and foundation_free:
        sl = _free_slack(spec, obs, pitch)
        if sl is not None:
            out.append(sl)
    if "hysteretic_damping" not in have:
        out.append(Hypothesis("hysteretic_damping", ("hysteretic_damping",),
                              free=(FreeParam("eta", 1e-4, 0.3, x0=0.01),),
                              relevant=tuple(r.run_id for r in runs),
                              why="structural damping, loss factor eta: a damping ratio nearly flat in frequency"))
    if not have & set(STRUCTURAL):
        out += _loss_hypotheses(tuple(r.run_id for r in runs))
    out += _viscous_hypotheses(spec, obs, have)
    rel = ids(lambda c: c.get("support") == "free")
    if "hub_mass" not in have and rel:
        # log-parametrised over five decades: a heavy hub (thousands of kg, nearly a fixed one) shifts
        # n = 1 by a fraction of a bandwidth only; the starts are a grid over decades
        out.append(Hypothesis("hub_mass", ("hub_mass",),
                              free=(FreeParam("hub_mass", HUB_MASS_BOUNDS[0], HUB_MASS_BOUNDS[1],
                                              x0=max(get_value(spec, "hub_mass"), 1.0)),),
                              starts=tuple({"hub_mass": float(m)} for m in np.geomspace(1.0, 6.4e4, 17)),
                              relevant=rel, hub_dofs=("x", "z"), basins=HUB_MASS_BASINS,
                              why="free-suspension test: the hub moves (n = 1 rises to the reduced-mass frequency)"))
    if "sensor_mass" not in have and frf_ids:
        if per_sensor_masses:
            free = tuple(FreeParam(f"sensor_mass:{s.name}", 1e-4, 1.0, x0=0.02) for s in obs.recording.sensors)
        else:
            free = (FreeParam("sensor_mass", 1e-4, 1.0, x0=0.02),)
        out.append(Hypothesis("sensor_mass", ("sensor_mass",), free=free, relevant=frf_ids,
                              why="accelerator masses at the sensor angles (common mass)"))
    rel = ids(lambda c: c.get("support") == "ground" and c.get("load_n", 0) > 0)
    if "ground_contact" not in have and rel:
        out.append(Hypothesis("ground_contact", ("ground_contact",), relevant=rel,
                              why="static contact with the floor and its linearised constraints (pinned contact)"))
    return out


#: structural-damping terms: one loss factor for everything, or one where it sits
STRUCTURAL = ("hysteretic_damping", "ring_loss", "hinge_loss")
#: loss-factor bounds [-] of ring_loss / hinge_loss
LOSS_BOUNDS = (1e-4, 0.3)


def _loss_hypotheses(relevant: tuple[str, ...]) -> list[Hypothesis]:
    """``ring_loss`` and ``hinge_loss`` (:mod:`mew.terms.structural`): structural
    damping in the ring's bending (a damping ratio rising with n) or in the hinges (falling with n:
    the foundation's share of the modal stiffness falls from ~98 % at n = 2 to ~32 % at n = 6)."""
    ring = Hypothesis("ring_loss", ("ring_loss",),
                      free=(FreeParam("eta_ring", *LOSS_BOUNDS, x0=0.01),), relevant=relevant,
                      why="structural damping in the ring's bending only, loss factor eta_ring: zeta rises with n")
    hinge = Hypothesis("hinge_loss", ("hinge_loss",),
                       free=(FreeParam("eta_hinge", *LOSS_BOUNDS, x0=0.01),), relevant=relevant,
                       why="structural damping in the hinges only, loss factor eta_hinge: zeta falls with n")
    # "both together" is the greedy forward selection's second round (the engine fits the other on top
    # of the one accepted): an explicit pair here would be reported by its last name only
    return [ring, hinge]


#: bounds of tread_damping's c_tread_r (log) [N s/m^2] and |c_tread_v| [N s/m^2]; mass_damping's alpha_m [1/s]
TREAD_R_BOUNDS = (1.0, 1e5)
TREAD_V_MAX = 1e5
ALPHA_M_BOUNDS = (1e-2, 1e3)


def damped_hinge_counts(obs) -> dict[int, tuple[str, ...]]:
    """Hinge count -> ids of the runs that carry damping there: FRF runs, and modal tables with at
    least one damping ratio."""
    out: dict[int, list[str]] = {}
    for o in obs.frf:
        out.setdefault(int(o.condition.get("hinges", 0) or 0), []).append(o.run_id)
    for o in obs.modal:
        if any(r.zeta is not None and r.zeta > 0 for r in o.rows):
            out.setdefault(int(o.condition.get("hinges", 0) or 0), []).append(o.run_id)
    return {k: tuple(v) for k, v in out.items()}


def _viscous_hypotheses(spec: ModelSpec, obs, have: set) -> list[Hypothesis]:
    """``tread_damping`` and ``mass_damping`` (:mod:`mew.terms.viscous`): viscous damping whose
    coefficient does not scale with the hinge count. Offered only when damping is observed at two or
    more hinge counts: at one count they are the baseline's own c_r, c_v again (tread_damping exactly,
    mass_damping up to the hub's share), which the recalibration already fits."""
    counts = damped_hinge_counts(obs)
    if len(counts) < 2:
        return []
    rel = tuple(r for ids in counts.values() for r in ids)
    cr, _ = spec.params.damping()
    cr = cr if cr > 0 else 1000.0
    out = []
    if "tread_damping" not in have:
        out.append(Hypothesis(
            "tread_damping", ("tread_damping",),
            free=(FreeParam("c_tread_r", *TREAD_R_BOUNDS, x0=min(max(cr, 10.0), 1e4)),
                  FreeParam("c_tread_v", -TREAD_V_MAX, TREAD_V_MAX, x0=0.0, log=False, scale=max(0.3 * cr, 100.0))),
            relevant=rel,
            why="viscous damping that does not scale with the hinge count (the ring's coating, not the hinges): "
                "zeta ~ 1 / sqrt(k_n) falls with the hinge count"))
    if "mass_damping" not in have:
        out.append(Hypothesis(
            "mass_damping", ("mass_damping",),
            free=(FreeParam("alpha_m", *ALPHA_M_BOUNDS, x0=10.0),), relevant=rel,
            why="mass-proportional (air) damping alpha_m M: zeta = alpha_m / (2 w_n), the same for every hinge count"))
    return out


#: free runs whose hardest hits differ by less than this factor are "the same level"
LEVEL_RATIO_MIN = 1.5


def run_pitch_deg(spec: ModelSpec, obs) -> float:
    """The clasp's pitch [deg]: 360 / the largest hinge count of the recording's runs and the model. The
    run's count is what :func:`mew.diagnose.evaluate.run_params` builds each run's wheel with; with
    several counts the smallest pitch keeps a clasp valid on every run, and the model's own count is
    included because its parameters are checked against it (a 6-hinge run on a 12-hinge model gets
    clasps up to the model's 30 deg pitch, not the run's 60)."""
    counts = [int(r.condition.get("hinges") or spec.params.hinges) for r in obs.runs]
    return 360.0 / max([*counts, int(spec.params.hinges)])


#: the T0 starts of the free-run slack_hinges at each of four hinge offsets, as fractions of the hardest
#: hit's all-taut peak hinge load
SLACK_T0_COARSE = (0.15, 0.4, 0.7, 0.9)
#: extra T0 starts of the free-run slack_hinges, as fractions of the hardest hit's all-taut peak hinge load
#: (geometric, ratio 1.1: finer than the well of the misfit in T0 at deep slackening, +-7 % at its narrowest)
SLACK_T0_LADDER = tuple(float(x) for x in 0.15 * 1.1 ** np.arange(1, 20) if x < 0.9 and abs(x - 0.4) > 0.02
                        and abs(x - 0.7) > 0.03)


def _free_slack(spec: ModelSpec, obs, pitch: float) -> Hypothesis | None:
    """``slack_hinges`` for free runs hit at different levels (recorded hits): tension-only hinges,
    equivalently linearised per hit (:mod:`mew.diagnose.slack`); clasps of nearly the whole pitch (all
    taut it is the smeared foundation). Free: the pre-tension T0 (log, up to 1.5 times the pull that
    keeps every hinge taut in the hardest hit of the baseline) and the hinge offset."""
    from dataclasses import replace as _replace

    import numpy as np

    from mew.diagnose.evaluate import run_system, system_frf
    from mew.diagnose.slack import SLACK_WIDTH_SHARE, peak_deflections
    from mew.terms.hinges import hinge_constants

    free_runs = [o for o in obs.frf if o.condition.get("support", "free") == "free"
                 and not (o.condition.get("speed_kmh", 0) or 0) > 0 and o.hits is not None]
    levels = [float(np.max(o.hits.peak_n)) for o in free_runs]
    if len(free_runs) < 2 or max(levels) < LEVEL_RATIO_MIN * min(levels):
        return None
    # the runs' own hinge count sets the pitch (a model for 12 hinges diagnosing an 18-hinge wheel: a
    # clasp of 0.999 x 30 deg does not fit the 20 deg pitch, and the candidate was silently dropped)
    counts = [int(o.condition.get("hinges") or spec.params.hinges) for o in free_runs]
    pitch = 360.0 / max(counts)
    width = SLACK_WIDTH_SHARE * pitch
    s = spec.with_physics(add=("slack_hinges",), remove=("smeared_foundation",))
    s = _replace(s, params=_replace(s.params, hinge_width_deg=width, hinge_offset_deg=0.0))
    hard = free_runs[int(np.argmax(levels))]
    try:
        system = run_system(s, hard.condition)
        a_max = float(np.max(peak_deflections(system, hard.hits, hard.exc_angle_deg, hard.exc_direction,
                                              system_frf)))
        t_star = hinge_constants(system.context())[0] * a_max
    except Exception:  # noqa: BLE001 - no usable deflection scale: no candidate
        return None
    if not t_star > 0:
        return None
    starts = tuple({"hinge_pretension": t_star * f, "hinge_offset_deg": o * pitch}
                   for f in SLACK_T0_COARSE for o in (0.0, 0.25, 0.5, 0.75))
    # a ladder in T0 between them (offset 0): deep slackening makes the misfit a narrow well in T0
    # (FE, 150 N: below the linear model's misfit only within 0.93-1.17 of the best T0, while the
    # factors above step by 1.3-2.7 and all missed it; docs/DECISIONS.md 82); the fit ranks all of
    # them by a coarse marching and evaluates only the best few exactly (mew.diagnose.fit._ranked_choice)
    starts += tuple({"hinge_pretension": t_star * f, "hinge_offset_deg": 0.0} for f in SLACK_T0_LADDER)
    return Hypothesis(
        "slack_hinges", ("slack_hinges",), replaces=("smeared_foundation",),
        free=(FreeParam("hinge_pretension", 1e-3 * t_star, 1.5 * t_star, x0=0.7 * t_star),
              FreeParam("hinge_offset_deg", -0.01, pitch + 0.01, x0=0.0, log=False, scale=2.0)),
        fixed={"hinge_width_deg": width}, starts=starts, relevant=tuple(o.run_id for o in free_runs),
        from_recalibrated=True,
        why="tension-only hinges that go slack in hard hits (equivalent linearisation per hit): modes shift "
            "down with the excitation level")


def combine(*hyps: Hypothesis) -> Hypothesis:
    """Several hypotheses together (their terms, parameters and relevant runs united)."""
    terms, repl, free, fixed, rel, starts = [], [], [], {}, [], []
    hub = None
    for h in hyps:
        terms += [t for t in h.terms if t not in terms]
        repl += [t for t in h.replaces if t not in repl]
        names = {p.name for p in free}
        free += [p for p in h.free if p.name not in names]
        fixed.update(h.fixed)
        rel += [r for r in h.relevant if r not in rel]
        starts += list(h.starts)
        hub = h.hub_dofs if h.hub_dofs is not None else hub
    return Hypothesis("+".join(h.name for h in hyps), tuple(terms), tuple(repl), tuple(free), fixed,
                      tuple(starts), tuple(rel), hub, "; ".join(h.why for h in hyps))
