"""Spatial-field search: when the library's terms leave a residual above the noise, where on the ring?

The candidates are local fields of the ring (:mod:`mew.terms.fields`), each on a small basis, a uniform
stretch (top hat) of the ring:

============  ===================  =====================================  ===============================
finding       term                 free parameters                        reads as
============  ===================  =====================================  ===============================
field:foundation  foundation_defect  kdef_depth, kdef_width_deg, centre    "foundation stiffness down 60 +- 10 %
                                                                          over 30 +- 8 deg at 200 +- 5 deg"
field:ring    ring_defect          eidef_depth, eidef_width_deg, centre   "ring bending stiffness EI down ...
                                   (depth and width correlate for a       over 8 deg at ..." (a crack)
                                   narrow crack)
field:mass    mass_defect          mdef_mass, mdef_center_deg (a point)   "mass 1.2 +- 0.2 kg at ..."
============  ===================  =====================================  ===============================

Search, on top of the final model of the library's selection (its recalibrated baseline and accepted
terms), on the FIT blocks only:

1. a grid over the centre angle first (``GRID_STEP_DEG``): the misfit has several minima in the centre
   (a defect's coupling of harmonics n, p depends on the angle through e^{i (n +- p) c}: a pair's split
   through e^{2 i n c}, the same at c and c + 180 deg, which only the weaker couplings of harmonics of
   unlike parity tell apart; a sparse or regular sensor layout adds aliases of its own. A layout
   mirror-symmetric about the hammer does not alias c and -c: the channels are named, and the FRFs
   come back permuted, not equal); at each grid angle the misfit is profiled over the
   depth by one Gauss-Newton step from depth 0 (the current model) with the residual's derivative
   from one trial depth (the secant: 1 evaluation per angle). The secants are evaluated only where
   they can matter (:data:`FIRST_ORDER_GRID`): the same profile with the derivative at depth 0 for
   every angle and kind at once (:mod:`mew.diagnose.field_linear`, analytic, ~1/3 of the 144
   evaluations' CPU) locates the minima, and from each (those within :data:`WALK_SHARE` of the kind's
   best drop, and the best kind's :data:`ALIAS_WALK` best more than ``ALIAS_SEP_DEG`` from its best) the secants are walked downhill on the grid to a minimum
   of the secant profile: the starts below are the full grid's (benchmarks/field_grid_walk.py:
   identical on 40 of 45 benchmark models compared, the 5 others their weakest start, an alias or a
   kind at the noise or <= 2 % of the best's drop; docs/DECISIONS.md), from 18-62 secants of 144;
2. the best grid minimum of every kind, and the best other minimum (more than ``ALIAS_SEP_DEG`` away)
   of the best kind, are refined by the engine's least-squares fit over the field's parameters (the
   centre bounded to +- ``CENTRE_WINDOW_DEG`` around its grid start, so each start stays in its
   basin); the best field of each of the two best kinds on the held-out blocks is refined again with
   the baseline's k_r, k_v, EI, c_r, c_v free too (:data:`REFIT`), and only then is the kind chosen (a
   1 kg mass was named a crack when only the first kind was refined: the two differ mainly at
   n = 1..3, where k_r and k_v trade off with them); the 1-sigma uncertainties as below;
3. the held-out score of each refined field is returned; the engine accepts the best only by its own
   acceptance test with the field's parameter count (F-test, BIC and relative-drop floors) and keeps
   ``unexplained`` when even that fails. Other grid minima whose misfit drop is at least
   ``ALIAS_SHARE`` of the best's are reported as aliases (angles the layout cannot tell apart).

Budget: 3 kinds x 360 / GRID_STEP_DEG angles x 1 evaluation on the fit lines (the walked grid: the
first-order columns and ~20-60 of them), plus four fits of
at most ``max_nfev`` iterations over 2-3 parameters and two over 5-6. (A crack's or a mass's effect
turns with the angle on the scale of the highest harmonic in band, 360 / 2n ~ 26 deg at n = 7: a
15 deg grid missed their minima.)

Uncertainty (1 sigma, every reported quantity): sqrt(statistical^2 + model-form^2).

* statistical: the fit's Gauss-Newton covariance (scaled by chi2/dof) times the residuals' correlation
  factor c (neighbouring FRF lines are correlated: n / c independent points, as in the acceptance
  test), propagated linearly to the derived quantities (the integrated loss depth x width);
  The covariance is that of the joint fit with the baseline's :data:`REFIT` parameters (stage B), so
  the field's sigma is profiled over them (``profiled_over`` in the finding; empty when the field-only
  fit held out better and was kept);
* model-form: against a finite-element truth (another discretisation, a kink where the model has 20
  harmonics) the statistical sigma alone does not cover the truth 68 % of the time: the misfit is the
  model's form, not the noise, and it does not shrink with more data. :data:`MODEL_FORM` holds its
  size per kind and quantity in the form the errors scale with (chosen per quantity on the
  calibration seeds by ``benchmarks/defects.py --calibrate``, which compares the forms across
  generators and levels): centres and widths in units of the model's resolution, a foundation
  defect's depth absolute (its errors were the same size at depths 0.05 and 0.5), a crack's loss and a
  mass relative to their value, a foundation defect's loss propagated from its depth's and width's;
  each coefficient the value that makes the total cover 68.3 % of the calibration cases. The truth it
  is calibrated against is the FE's effective defect (the FE scales its field at its quadrature points,
  so a stretch's edges and centre sit on them: ``benchmarks.defects.effective_truth``).

Identifiability: the model resolves a stretch no narrower than :func:`resolution_deg` (~6 deg with
modes to n = 7): below it, or with the depth on its bound (a crack: the FE's 6 deg kink is matched by
a deeper or wider stretch), only depth x width is determined; the ring field is then named
"crack-like (local EI loss, width below the model's resolution ~X deg)" with EI loss x width +- sigma
and the bounds width in [loss, X], depth in [loss / X, 1]. Kinds that hold out nearly as well (a
point mass and a narrow EI loss: both shift the member of a pair with its antinode at the defect,
their split patterns over n = 2..7 in bandwidths 0.93 collinear: :mod:`mew.diagnose.field_kinds`
derives them and the finding of a mass or a crack carries them as ``kind_evidence``) are listed as
``confusable_with``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from mew.diagnose.evaluate import ModelSpec
from mew.diagnose.field_spec import spec_with as _spec_with
from mew.diagnose.fit import FitResult, FreeParam, _one_blas_thread, fit, residuals, score
from mew.diagnose.hypotheses import Hypothesis, baseline_free
from mew.errors import MewInputError, MewPhysicsError

GRID_STEP_DEG = 7.5
CENTRE_WINDOW_DEG = 20.0
ALIAS_SEP_DEG = 30.0
ALIAS_SHARE = 0.8
#: finding -> (grid and start width, lower, upper bound) [deg]. A crack's width is free too: a 20-
#: harmonic ring cannot concentrate curvature in a few degrees, so a deep narrow FE crack is matched
#: by a somewhat wider stretch of the model (depth and width then correlate; both are reported)
WIDTHS = {"field:foundation": (30.0, 5.0, 120.0), "field:ring": (8.0, 2.0, 30.0)}
#: the baseline's parameters refitted with a field: the stiffnesses it trades off against, and the
#: foundation's damping c_r, c_v (a foundation defect takes the stretch's damping with its stiffness,
#: and the recalibration had already lowered c_r, c_v for it, so with them held the field's damping
#: was counted twice: on an fe_synth foundation defect the depth came out 4 % low at 4.9 statistical
#: sigma, with them free 0.3 % high at 1.3 sigma, docs/DECISIONS.md)
REFIT = ("k_r", "k_v", "EI", "c_r", "c_v")
#: how many kinds (their best stage-A fields) are refined with the baseline's :data:`REFIT` parameters
#: before the kind is chosen
STAGE_B_KINDS = 2
#: sinc(x) = 0.9 at x = 0.786 (:func:`resolution_deg`)
RESOLUTION_SINC_ARG = 0.786
#: Model-form 1-sigma of the harmonic top-hat field against the FE truth, per finding and quantity, in
#: the form the errors scale with (:func:`model_form_sigma`; forms chosen and coefficients calibrated by
#: ``benchmarks/defects.py --calibrate``: the value that makes |estimate - FE's effective truth| < total
#: 1-sigma in 68.3 % of the calibration cases, rounded up; seeds 10-19, both generators (FE FRF files and
#: fe_synth hammer time histories), 3 kinds x 2 levels: 120 recordings, 12 sensors, through the engine's
#: field step on the recalibrated baseline; the per-generator coefficients agree within a factor 2, so
#: one set). With the FE's effective defect as the truth and the baseline's damping refitted with the
#: field (:data:`REFIT`) a foundation defect's depth and width need none (the statistical sigma covers
#: 70 and 72 %), its centre and loss ~0.02 deg and 0.24 %. A crack's EI loss x width is read 1.1-1.9 x
#: the FE's effective loss for its 6 deg kinks (a 20-harmonic stretch cannot concentrate the curvature)
#: and within -37 to +27 % for fe_synth's 10 deg cracks: its relative error grows with the loss, so ``_sq``
#: (sigma = 0.042 loss^2 [1/deg]: 19 % at 4.5 deg, 38 % at 9 deg). A point mass is read high by ~0.05 %
#: per kg (0.05 % at 1 kg, 0.22 % at 3.6 kg): second order in mu = m / ring mass (a point mass couples
#: every harmonic, the model keeps 20), so ``_sq``. A crack's depth and width are not identifiable (only
#: their product, :meth:`FieldCandidate.describe`) and have no entry.
MODEL_FORM: dict[str, dict[str, float]] = {
    "field:foundation": {"center_deg_res": 0.0035, "depth": 0.0, "width_deg_res": 0.0, "loss_deg_rel": 0.0024},
    "field:ring": {"center_deg_res": 0.021, "loss_deg_sq": 0.042},
    "field:mass": {"center_deg_res": 0.00045, "mass_kg_sq": 0.00073},
}
UNCERTAINTY_METHOD = ("1 sigma = sqrt(statistical^2 + model-form^2): statistical = Gauss-Newton covariance x "
                      "chi2/dof x the residuals' correlation factor; model-form = the harmonic top-hat field's "
                      "scatter against a finite-element truth (mew.diagnose.fields.MODEL_FORM)")


@dataclass(frozen=True)
class FieldKind:
    """One spatial field: finding name, term, parameter names, trial depths for the grid profile."""

    name: str
    term: str
    depth: str
    center: str
    width: str | None
    trial: float
    depth_bounds: tuple[float, float]
    what: str


KINDS: tuple[FieldKind, ...] = (
    FieldKind("field:foundation", "foundation_defect", "kdef_depth", "kdef_center_deg", "kdef_width_deg",
              0.3, (0.0, 0.95), "foundation stiffness"),
    FieldKind("field:ring", "ring_defect", "eidef_depth", "eidef_center_deg", "eidef_width_deg",
              0.5, (0.0, 0.99), "ring bending stiffness EI"),
    FieldKind("field:mass", "mass_defect", "mdef_mass", "mdef_center_deg", None,
              0.5, (0.01, 20.0), "mass"),
)


@dataclass
class FieldCandidate:
    """A refined field (duck-types the engine's candidate: ``hyp``, ``res``, ``held``) with its grid
    profile over the centre angle and the aliases."""

    kind: FieldKind
    hyp: Hypothesis
    res: FitResult
    held: dict
    profile: list[tuple[float, float]] = field(default_factory=list)
    aliases: list[float] = field(default_factory=list)
    timings_s: dict = field(default_factory=dict)
    #: the statistical 1-sigma (Gauss-Newton x chi2/dof x correlation factor); ``res.sigma`` holds the total
    stat_sigma: dict = field(default_factory=dict)
    #: the model's spatial resolution [deg] (:func:`resolution_deg`)
    resolution_deg: float = float("nan")
    #: other kinds whose refined field holds out nearly as well ([(finding, held-out chi2)]:
    #: :func:`_confusable`)
    confusable: list = field(default_factory=list)
    #: for a point mass or a narrow EI loss: what separates the two kinds in this recording's band (the
    #: pair-split patterns, :func:`mew.diagnose.field_kinds.kind_evidence`)
    kind_evidence: dict = field(default_factory=dict)
    #: the baseline's parameters fitted together with the field (stage B kept): its Gauss-Newton
    #: covariance, and so the statistical sigma, is then profiled over them; empty when the field-only
    #: fit (stage A) held out better and was kept
    profiled: list = field(default_factory=list)
    #: the grid angles [deg] whose profile value is the secant's (the others: the first-order prediction,
    #: :mod:`mew.diagnose.field_linear`)
    profile_secant_deg: list = field(default_factory=list)

    def covariance(self) -> tuple[list[str], np.ndarray]:
        """(names, covariance) of the field's own parameters in their units ([-], [deg], [kg]): the fit's
        Gauss-Newton covariance (in its log / scaled coordinates) mapped by the coordinates' derivative
        (d p / d x = sigma_p / sigma_x, :mod:`mew.diagnose.fit`)."""
        res = self.res
        names = [p.name for p in self.hyp.free if p.name in res.names]
        idx = [res.names.index(n) for n in names]
        cx = np.asarray(res.covariance, dtype=float)
        if cx.shape != (len(res.names), len(res.names)) or not names:
            return names, np.full((len(names), len(names)), np.nan)
        cx = cx[np.ix_(idx, idx)]
        sx = np.sqrt(np.clip(np.diag(cx), 0.0, None))
        sp = np.array([float((self.stat_sigma or res.sigma).get(n, np.nan)) for n in names])
        d = np.where(sx > 0, sp / np.where(sx > 0, sx, 1.0), 0.0)
        return names, cx * np.outer(d, d)

    def describe(self) -> dict:
        """The field as data: kind, depth/mass, width, centre, the integrated loss, each with its total
        1-sigma (statistical and model-form, :func:`total_sigma`) and both parts, a one-line summary."""
        k, v = self.kind, self.res.values
        names, cov = self.covariance()
        stat = quantity_sigmas(k, v, names, cov)
        tot = total_sigma(k.name, quantity_values(k, v), stat, self.resolution_deg)
        centre = float(v[k.center]) % 360.0
        sc = tot.get("center_deg", float("nan"))
        out: dict = {"kind": k.name.split(":", 1)[1], "term": k.term, "center_deg": centre, "center_sigma_deg": sc,
                     "aliases_deg": [float(a) % 360.0 for a in self.aliases],
                     "profile_deg_chi2": [[float(a), float(c)] for a, c in self.profile],
                     "profile_secant_deg": [float(a) for a in self.profile_secant_deg],
                     "search_timings_s": {k: round(v, 2) for k, v in self.timings_s.items()},
                     "sigma_statistical": stat, "sigma_model_form": model_form_sigma(k.name, quantity_values(k, v),
                                                                         self.resolution_deg),
                     "uncertainty_method": UNCERTAINTY_METHOD, "resolution_deg": self.resolution_deg,
                     "profiled_over": list(self.profiled)}
        at = [p.name for p in self.hyp.free if p.name in v and min(abs(v[p.name] - p.lo), abs(p.hi - v[p.name]))
              <= 1e-3 * (p.hi - p.lo)]
        out["at_bound"] = at
        if k.name == "field:mass":
            m, sm = float(v[k.depth]), tot.get("mass_kg", float("nan"))
            out.update(mass_kg=m, mass_sigma_kg=sm, width_deg=0.0)
            out["summary"] = f"mass {m:.2g} +- {_g(sm)} kg added at {centre:.0f} +- {_g(sc)} deg"
        else:
            d, sd = float(v[k.depth]), tot.get("depth", float("nan"))
            w, sw = float(v[k.width]), tot.get("width_deg", float("nan"))
            loss, sl = d * w, tot.get("loss_deg", float("nan"))
            out.update(depth=d, depth_sigma=sd, width_deg=w, width_sigma_deg=sw, loss_deg=loss, loss_sigma_deg=sl)
            crack = k.name == "field:ring" and (k.depth in at or w <= self.resolution_deg)
            out["identifiable"] = ["loss_deg", "center_deg"] if crack else ["depth", "width_deg", "loss_deg",
                                                                            "center_deg"]
            if crack:  # depth and width trade off: only their product is determined (module docstring)
                xr = self.resolution_deg
                out["crack_like"] = True
                out["bounds"] = {"width_deg": [loss, xr], "depth": [min(loss / xr, 1.0), 1.0]}
                out["summary"] = (f"crack-like (local EI loss, width below the model's resolution ~{xr:.0f} deg): "
                                  f"EI loss x width {loss:.2g} +- {_g(sl)} deg at {centre:.0f} +- {_g(sc)} deg")
            else:
                out["summary"] = (f"{k.what} down {100 * d:.0f} +- {_g(100 * sd)} % over {w:.0f} +- {_g(sw)} deg "
                                  f"at {centre:.0f} +- {_g(sc)} deg")
                if k.depth in at or k.width in at:  # a parameter on its bound: its sigma means nothing
                    out["summary"] += f" ({', '.join(at)} at its bound: uncertainty not defined)"
        if self.kind_evidence:
            out["kind_evidence"] = self.kind_evidence
        if self.confusable:
            ev = self.kind_evidence
            out["confusable_with"] = [{"kind": n.split(":", 1)[1], "heldout_chi2": float(x),
                                       **({"evidence": ev["reading"]} if ev.get("other_kind") == n.split(":", 1)[1]
                                          else {})} for n, x in self.confusable]
            out["summary"] += (" (" + ", ".join(n.split(":", 1)[1] for n, _ in self.confusable)
                               + " fits nearly as well: kind not certain)")
        out["values"] = {n: float(v[n]) for n in names}
        out["gn_covariance"] = {"names": names, "matrix": cov.tolist()}
        if self.aliases:
            out["summary"] += " (also fits at " + ", ".join(f"{a % 360.0:.0f}" for a in self.aliases) + " deg)"
        return out


def quantity_values(kind: FieldKind, values: dict) -> dict[str, float]:
    """The reported quantities of a field's parameter values: centre [deg], depth [-], width [deg], the
    integrated loss depth x width [deg] (foundation, ring), or the mass [kg]."""
    out = {"center_deg": float(values[kind.center])}
    if kind.width is None:
        out["mass_kg"] = float(values[kind.depth])
    else:
        d, w = float(values[kind.depth]), float(values[kind.width])
        out.update(depth=d, width_deg=w, loss_deg=d * w)
    return out


def quantity_sigmas(kind: FieldKind, values: dict, names: list[str], cov: np.ndarray) -> dict[str, float]:
    """Statistical 1-sigma of :func:`quantity_values` from the parameters' covariance (linear
    propagation: var(d w) = w^2 var d + d^2 var w + 2 d w cov(d, w))."""
    def var(a: str, b: str) -> float:
        if a not in names or b not in names:
            return 0.0
        x = float(cov[names.index(a), names.index(b)])
        return x if math.isfinite(x) else float("nan")

    out = {"center_deg": math.sqrt(max(var(kind.center, kind.center), 0.0))}
    if kind.width is None:
        out["mass_kg"] = math.sqrt(max(var(kind.depth, kind.depth), 0.0))
        return out
    d, w = float(values[kind.depth]), float(values[kind.width])
    vd, vw, cdw = var(kind.depth, kind.depth), var(kind.width, kind.width), var(kind.depth, kind.width)
    out.update(depth=math.sqrt(max(vd, 0.0)), width_deg=math.sqrt(max(vw, 0.0)),
               loss_deg=math.sqrt(max(w * w * vd + d * d * vw + 2 * d * w * cdw, 0.0)))
    return out


#: the forms of a model-form entry: key suffix -> what its coefficient multiplies (q: the finding's
#: quantities, :func:`quantity_values`; res: :func:`resolution_deg` [deg]); no suffix: absolute
MODEL_FORM_UNITS = {
    "_rel": lambda v, q, res: abs(v),  # relative to the value
    "_res": lambda v, q, res: res,  # in units of the model's resolution
    "_sq": lambda v, q, res: v * v,  # second order in the value (a point mass: mu^2, module docstring)
    "_sqres": lambda v, q, res: v * v / res,  # relative, growing with the value per resolution cell
    "_loss": lambda v, q, res: abs(q.get("loss_deg", float("nan"))),  # in units of the integrated loss
}


def model_form_unit(key: str, q: dict[str, float], resolution: float) -> tuple[str, float]:
    """(quantity, multiplier) of a model-form entry ``key`` (:data:`MODEL_FORM_UNITS`); an undefined
    resolution falls back to the resolution at n_max = 7."""
    res = resolution if math.isfinite(resolution) and resolution > 0 else resolution_deg(7)
    for suf, f in MODEL_FORM_UNITS.items():
        base = key[: -len(suf)]
        if key.endswith(suf) and base in q:
            return base, float(f(q[base], q, res))
    return key, 1.0


def model_form_sigma(name: str, q: dict[str, float], resolution: float = float("nan"),
                     table: dict[str, dict[str, float]] | None = None) -> dict[str, float]:
    """The model-form 1-sigma of each quantity of finding ``name`` (``table``, default
    :data:`MODEL_FORM`): each entry a coefficient times its form's unit (:func:`model_form_unit`:
    ``<quantity>_rel`` times |value|, ``_res`` times the model's ``resolution`` [deg], ``_sq`` times the
    value squared, ``_sqres`` times value^2 / resolution, ``_loss`` times the integrated loss [deg]; a
    bare ``<quantity>`` absolute, in its unit). A loss depth x width without an entry of its own gets
    sqrt((w s_depth)^2 + (d s_width)^2)."""
    out = {}
    for key, val in (MODEL_FORM if table is None else table).get(name, {}).items():
        base, unit = model_form_unit(key, q, resolution)
        if base in q and math.isfinite(unit):
            out[base] = abs(float(val) * unit)
    if "loss_deg" in q and "loss_deg" not in out and "depth" in out and "width_deg" in out:
        # no entry of its own: propagated from the depth's and the width's (independent) parts
        out["loss_deg"] = math.hypot(q["width_deg"] * out["depth"], q["depth"] * out["width_deg"])
    return out


def total_sigma(name: str, q: dict[str, float], stat: dict[str, float], resolution: float = float("nan"),
                table: dict[str, dict[str, float]] | None = None) -> dict[str, float]:
    """sqrt(statistical^2 + model-form^2) per quantity (the two are independent: noise and the harmonic
    top-hat model's systematic misfit of the FE truth; :func:`model_form_sigma`)."""
    mf = model_form_sigma(name, q, resolution, table)
    return {k: math.hypot(stat.get(k, 0.0) if math.isfinite(stat.get(k, 0.0)) else 0.0, mf.get(k, 0.0))
            for k in set(stat) | set(mf)}


def resolution_deg(n_max: int) -> float:
    """The narrowest stretch the data resolve [deg]: a top hat of width w couples harmonics n, p
    through its Fourier coefficients at n +- p <= 2 n_max, sinc(m w / 2) of a point defect's; below
    sinc(n_max w) = 0.9 (n_max w = 0.786 rad) every stretch of the same depth x width looks alike."""
    return float(np.rad2deg(RESOLUTION_SINC_ARG / max(int(n_max), 1)))


def _resid(spec: ModelSpec, obs) -> np.ndarray | None:
    """The whitened residual on the fit blocks, None when the model cannot be evaluated. The caller
    limits BLAS to one thread (entering threadpoolctl's limit costs ~1-4 ms, as much as a third of an
    evaluation here: once for the whole grid, not once per angle)."""
    try:
        r, _, _ = residuals(spec, obs, "fit")
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError, ValueError):
        return None
    return r


#: True: the grid's secants are evaluated only where the first-order profile (:mod:`mew.diagnose.field_linear`)
#: puts its minima, walked downhill to minima of the exact profile (:func:`_walked_minima`); False: at
#: every angle (the grid before; also where the first-order columns cannot be had)
FIRST_ORDER_GRID = True
#: the first-order profile's local minima walked: those whose first-order drop is at least this share of
#: the kind's best, at most WALK_MAX of them per kind, best first (a start the fits refine is the best of
#: its kind or the best alias of the best kind; an alias is reported at ALIAS_SHARE = 0.8 of the best)
WALK_SHARE = 0.25
WALK_MAX = 6
#: of the best kind's first-order minima more than ALIAS_SEP_DEG from its best, the secant is evaluated at
#: every one with a drop and the ALIAS_WALK lowest are walked (its alias is refined however weak: on FE
#: foundation defects it was below WALK_SHARE, and the first-order order of such weak minima is not the
#: secants')
ALIAS_WALK = 2


def _grid_search(spec: ModelSpec, obs, kinds: tuple[FieldKind, ...]):
    """Step 1 of the search (module docstring): (chi2 of ``spec`` on the fit blocks, the grid's local
    minima below it as (predicted chi2, kind, centre [deg], profiled depth) best first, the profile
    [(centre, predicted chi2)] per kind, the angles whose secant was evaluated per kind), or None when
    ``spec`` cannot be evaluated."""
    angles = obs.sensor_angles
    r0 = _resid(spec, obs)
    if r0 is None:
        return None
    chi0 = float(r0 @ r0)
    grid = np.arange(0.0, 360.0, GRID_STEP_DEG)
    first = _first_order(spec, obs, kinds, grid) if FIRST_ORDER_GRID else None
    starts: list[tuple[float, FieldKind, float, float]] = []  # (chi2, kind, centre, depth)
    profiles: dict[str, list[tuple[float, float]]] = {}
    evaluated: dict[str, list[float]] = {}
    walks: dict[str, tuple] = {}
    for kind in kinds:
        exact: dict[int, tuple[float, float]] = {}  # grid index -> (profiled depth, predicted chi2)

        def secant(i: int, kind: FieldKind = kind, exact: dict = exact) -> tuple[float, float]:
            i %= len(grid)
            if i not in exact:
                base = {kind.center: float(grid[i]), kind.depth: kind.trial}
                if kind.width is not None:
                    base[kind.width] = WIDTHS[kind.name][0]
                r1 = _resid(_spec_with(spec, kind, base, angles), obs)
                exact[i] = _profile_depth(r0, r1, kind.trial, kind.depth_bounds)
            return exact[i]

        if first is None:
            for i in range(len(grid)):
                secant(i)
            minima = _local_minima([(float(grid[i]), exact[i][1]) for i in range(len(grid))])
        else:
            minima = _walked_minima(first[kind.name], secant, chi0)
        walks[kind.name] = (exact, secant, minima)
    if first is not None:
        # the best kind's alias: the fits refine its best minimum more than ALIAS_SEP_DEG from its best
        # (FieldGrid.chosen) however weak, so its first-order minima that far away (with a drop) have their
        # secant evaluated, and the ALIAS_WALK lowest of those are walked
        best = min(kinds, key=lambda k: min((walks[k.name][0][i][1] for i in walks[k.name][2]), default=chi0))
        exact, secant, minima = walks[best.name]
        if minima:
            top = float(grid[min(minima, key=lambda i: exact[i][1])])
            lin = first[best.name]
            far = [i for i in sorted(_local_minima([(float(j), float(c)) for j, c in enumerate(lin)]),
                                     key=lambda j: lin[j])
                   if chi0 - float(lin[i]) > 0 and _sep(float(grid[i]), top) > ALIAS_SEP_DEG]
            # each one's secant first (one evaluation), then the walks from the ALIAS_WALK lowest of those
            far = sorted(far, key=lambda j: secant(j)[1])
            for i in _walk(far[:ALIAS_WALK], secant, len(grid)):
                if i not in minima:
                    minima.append(i)
    for kind in kinds:
        exact, _secant, minima = walks[kind.name]
        lin = first[kind.name] if first is not None else None
        profiles[kind.name] = [(float(grid[i]), exact[i][1] if i in exact else float(lin[i])) for i in range(len(grid))]
        evaluated[kind.name] = sorted(float(grid[i]) for i in exact)
        for i in minima:
            d, c = exact[i]
            if c < chi0:
                starts.append((c, kind, float(grid[i]), d))
    starts.sort(key=lambda t: t[0])
    return chi0, starts, profiles, evaluated


def _first_order(spec: ModelSpec, obs, kinds: tuple[FieldKind, ...], grid: np.ndarray) -> dict | None:
    """The first-order profile (predicted chi2 per grid angle) of every kind on top of ``spec``
    (:mod:`mew.diagnose.field_linear`), None when its columns cannot be had analytically."""
    from mew.diagnose.field_linear import depth_columns, first_order_profile

    cols = [(k, float(c), WIDTHS[k.name][0] if k.width is not None else None) for k in kinds for c in grid]
    out = depth_columns(spec, obs, cols)
    if out is None:
        return None
    r0, G = out
    n = len(grid)
    return {k.name: first_order_profile(r0, G[:, j * n:(j + 1) * n], k.depth_bounds)[1] for j, k in enumerate(kinds)}


def _walked_minima(lin: np.ndarray, secant, chi0: float) -> list[int]:
    """Minima of the exact (secant) profile found from the first-order profile ``lin`` (per grid angle;
    ``chi0`` the current model's chi2, from which the drops count): from each of its local minima worth
    walking (:data:`WALK_SHARE` of the best drop, at most :data:`WALK_MAX`), the secant
    (``secant(i)`` -> (depth, chi2), periodic index) is evaluated at the angle and its two neighbours and
    the walk moves to the lower neighbour until the angle is a local minimum of the secants (as the
    full grid's :func:`_local_minima`: not above either neighbour). Grid indices, each once."""
    n = len(lin)
    lmin = sorted(_local_minima([(float(i), float(c)) for i, c in enumerate(lin)]), key=lambda i: lin[i])
    if not lmin:
        return []
    best = chi0 - float(lin[lmin[0]])
    walk = [i for i in lmin if chi0 - float(lin[i]) >= WALK_SHARE * best][:WALK_MAX] or lmin[:1]
    return _walk(walk, secant, n)


def _walk(walk: list[int], secant, n: int) -> list[int]:
    """From each grid index of ``walk`` downhill on the secants (periodic, ``n`` angles) to a local
    minimum of them (not above either neighbour); the minima, each once."""
    found: list[int] = []
    for i in walk:
        j = i
        for _ in range(n):
            c, lo, hi = secant(j)[1], secant(j - 1)[1], secant(j + 1)[1]
            if c <= lo and c <= hi:
                break
            j = (j - 1) % n if lo < hi else (j + 1) % n
        if j not in found:
            found.append(j)
    return found


def _profile_depth(r0: np.ndarray, r1: np.ndarray | None, d1: float, bounds) -> tuple[float, float]:
    """Gauss-Newton profile over the depth from one trial: r(d) ~ r0 + (r1 - r0) d / d1, so the best
    depth is -g.r0 / g.g (g = (r1 - r0) / d1), clipped to the bounds: (depth, predicted chi2)."""
    chi0 = float(r0 @ r0)
    if r1 is None or r1.shape != r0.shape:
        return 0.0, chi0
    g = (r1 - r0) / d1
    gg = float(g @ g)
    if gg <= 0:
        return 0.0, chi0
    d = float(np.clip(-(g @ r0) / gg, bounds[0], bounds[1]))
    r = r0 + g * d
    return d, float(r @ r)


def _local_minima(profile: list[tuple[float, float]]) -> list[int]:
    ys = [c for _, c in profile]
    n = len(ys)
    return [i for i in range(n) if ys[i] <= ys[(i - 1) % n] and ys[i] <= ys[(i + 1) % n]]


def _free_params(kind: FieldKind, depth0: float, centre0: float) -> tuple[FreeParam, ...]:
    lo, hi = kind.depth_bounds
    if kind.name == "field:mass":
        dp = FreeParam(kind.depth, lo, hi, x0=max(depth0, 0.05))
    else:
        dp = FreeParam(kind.depth, lo, hi, x0=min(max(depth0, 0.05), hi * 0.99), log=False, scale=0.1)
    out = [dp, FreeParam(kind.center, centre0 - CENTRE_WINDOW_DEG, centre0 + CENTRE_WINDOW_DEG, x0=centre0,
                         log=False, scale=5.0)]
    if kind.width is not None:
        w0, lo, hi = WIDTHS[kind.name]
        out.append(FreeParam(kind.width, lo, hi, x0=w0))
    return tuple(out)


@dataclass
class FieldGrid:
    """Step 1 of the search on one model (:func:`field_grid`): its chi2 on the fit blocks, the grid's
    local minima below it as (predicted chi2, kind, centre [deg], profiled depth) best first, the
    profile [(centre [deg], predicted chi2)] per kind, and the grid's wall seconds."""

    chi0: float
    starts: list
    profiles: dict
    seconds: float
    #: per kind the angles [deg] whose secant was evaluated (every angle without the first-order grid);
    #: elsewhere the profile holds the first-order prediction (:mod:`mew.diagnose.field_linear`)
    evaluated: dict = field(default_factory=dict)

    def chosen(self) -> list[tuple[float, FieldKind, float, float]]:
        """The starts stage A refines: the best of every kind, and the best alias (more than
        ``ALIAS_SEP_DEG`` away) of the best kind."""
        out: list[tuple[float, FieldKind, float, float]] = []
        for st in self.starts:
            if all(st[1].name != o[1].name for o in out):
                out.append(st)
        if out:
            top = out[0]
            alias = [st for st in self.starts if st[1].name == top[1].name and _sep(st[2], top[2]) > ALIAS_SEP_DEG]
            out += alias[:1]
        return out


def field_grid(spec: ModelSpec, obs, kinds: tuple[FieldKind, ...] = KINDS) -> FieldGrid | None:
    """The grid over the centre angle on top of ``spec`` (step 1, module docstring), None when the
    recording has no FRF run or ``spec`` cannot be evaluated."""
    if not obs.frf:
        return None
    t0 = time.perf_counter()
    with _one_blas_thread():
        grid_out = _grid_search(spec, obs, kinds)
    if grid_out is None:
        return None
    chi0, starts, profiles, evaluated = grid_out
    return FieldGrid(chi0, starts, profiles, time.perf_counter() - t0, evaluated)


def search_fields(spec: ModelSpec, obs, *, max_nfev: int = 8, kinds: tuple[FieldKind, ...] = KINDS,
                  grid: FieldGrid | None = None) -> list[FieldCandidate]:
    """Refined field candidates on top of ``spec`` (the final model of the library's selection), best
    first by held-out chi2 (module docstring). Empty when the recording has no FRF run. ``grid``: the
    grid of :func:`field_grid` on the same ``spec`` and ``kinds`` when the caller has it already."""
    if not obs.frf:
        return []
    if grid is None:
        grid = field_grid(spec, obs, kinds)
        if grid is None:
            return []
    t0 = time.perf_counter() - grid.seconds  # the stages' timings count from the grid's start
    chi0, profiles = grid.chi0, grid.profiles
    t_grid = grid.seconds
    # stage A: the best start of every kind, and the best alias of the best kind, field parameters only
    chosen = grid.chosen()
    out = []
    for chi_grid, kind, centre, depth in chosen:
        free = _free_params(kind, depth, centre)
        fixed: dict = {}
        hyp = Hypothesis(kind.name, (kind.term,), free=free, fixed=fixed, relevant=tuple(o.run_id for o in obs.frf),
                         why=f"a local stretch of changed {kind.what} (a spatial field, mew.terms.fields)")
        s0 = spec.with_physics(add=(kind.term,))
        if fixed:
            s0 = replace(s0, params=replace(s0.params, **fixed))
        res, held = _fit_scored(s0, list(free), obs, max_nfev)
        prof = profiles[kind.name]
        drop_best = chi0 - chi_grid
        # the other minima of the kind (every one below chi0 is a start), by angle
        aliases = sorted(st[2] for st in grid.starts if st[1].name == kind.name
                         and _sep(st[2], centre) > ALIAS_SEP_DEG and chi0 - st[0] >= ALIAS_SHARE * drop_best)
        out.append(FieldCandidate(kind, hyp, res, held, prof, aliases,
                                  profile_secant_deg=list(grid.evaluated.get(kind.name, []))))
    out.sort(key=lambda c: c.held["chi2"])
    t_a = time.perf_counter() - t0
    # stage B: the best of the STAGE_B_KINDS best kinds refined with the baseline's stiffnesses, from
    # their stage-A values (the kind is chosen after it: a point mass and a narrow EI loss differ
    # mainly at n = 1..3, where the baseline's k_r, k_v trade off with them)
    kinds_b: list[FieldCandidate] = []
    for c in out:
        if c.res.values and all(c.kind.name != o.kind.name for o in kinds_b) and len(kinds_b) < STAGE_B_KINDS:
            kinds_b.append(c)
    for c in kinds_b:
        bfree = [replace(p, x0=None) for p in baseline_free(spec) if p.name in REFIT]
        ffree = [replace(p, x0=float(c.res.values[p.name])) for p in c.hyp.free]
        res, held = _fit_scored(c.res.spec, [*bfree, *ffree], obs, max_nfev)
        if held["chi2"] <= c.held["chi2"]:
            c.res, c.held = res, held
            c.profiled = [p.name for p in bfree]
    tm = {"grid": t_grid, "stage_a": t_a - t_grid, "stage_b": time.perf_counter() - t0 - t_a}
    xr = resolution_deg(_n_max(spec, obs))
    for c in out:
        c.timings_s = tm
        c.resolution_deg = xr
        if math.isfinite(c.held["chi2"]):
            infl = math.sqrt(max(float(c.held.get("c", 1.0)), 1.0))
            c.res.sigma = {k: v * infl for k, v in c.res.sigma.items()}
        c.stat_sigma = dict(c.res.sigma)
        if c.res.values:  # the findings' uncertainties are the totals (statistical and model-form)
            q = quantity_values(c.kind, c.res.values)
            names, cov = c.covariance()
            tot = total_sigma(c.kind.name, q, quantity_sigmas(c.kind, c.res.values, names, cov), xr)
            for pname, qname in ((c.kind.center, "center_deg"), (c.kind.depth, "mass_kg" if c.kind.width is None
                                                                   else "depth"), (c.kind.width, "width_deg")):
                if pname is not None and qname in tot:
                    c.res.sigma[pname] = tot[qname]
    out.sort(key=lambda c: c.held["chi2"])
    if out:
        out[0].confusable = _confusable(out, _held_chi2(spec, obs))
        best = out[0]
        if best.res.values and best.kind.name in ("field:mass", "field:ring"):
            from mew.diagnose.field_kinds import kind_evidence

            q = quantity_values(best.kind, best.res.values)
            best.kind_evidence = kind_evidence(spec, obs.frf[0].condition, q["center_deg"],
                                               max(float(np.max(o.freq)) for o in obs.frf), best.kind.name,
                                               q.get("mass_kg", q.get("loss_deg", float("nan"))))
    return out


def _held_chi2(spec: ModelSpec, obs) -> float:
    try:
        return float(score(spec, obs, "heldout", correlation=True)["chi2"])
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError, ValueError):
        return float("nan")


def _confusable(cands: list[FieldCandidate], chi0_held: float) -> list[tuple[str, float]]:
    """Kinds other than the best's whose held-out chi2 is within the engine's indistinguishability
    margin of the best's (as in the engine's step 6: 2 sqrt(2 n) max(chi2 / n, 1), at most a tenth of
    the best's drop from the current model). A point mass and a narrow EI loss shift the same member
    of each pair most and their pair splits over n = 2..7 in bandwidths are 0.93 collinear (a mass
    splits n = 2, 3 more, :mod:`mew.diagnose.field_kinds`), so the two are often within it."""
    best = cands[0]
    n = max(int(best.held.get("n", 1)), 1)
    thr = 2.0 * math.sqrt(2.0 * n) * max(best.held["chi2"] / n, 1.0)
    if math.isfinite(chi0_held):
        thr = min(thr, 0.1 * max(chi0_held - best.held["chi2"], 0.0))
    seen = {best.kind.name}
    out = []
    for c in cands[1:]:
        if c.kind.name in seen or not math.isfinite(c.held["chi2"]):
            continue
        seen.add(c.kind.name)
        if c.held["chi2"] - best.held["chi2"] < thr:
            out.append((c.kind.name, float(c.held["chi2"])))
    return out


def _n_max(spec: ModelSpec, obs) -> int:
    """The highest ring harmonic with a model mode in the FRF band (7 when the modes cannot be had)."""
    from mew.diagnose.evaluate import model_modes

    f_hi = max(float(np.max(o.freq)) for o in obs.frf)
    try:
        ns = [m.n for m in model_modes(spec, obs.frf[0].condition, f_max=f_hi) if m.kind != "hub"]
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError, ValueError):
        ns = []
    return max(ns) if ns else 7


def _g(x: float) -> str:
    """An uncertainty to two significant figures; '?' when undefined (a zero sigma comes from a
    singular covariance, e.g. a parameter on its bound)."""
    return "?" if not math.isfinite(x) or x <= 0 else (f"{x:.2g}" if x < 10 else f"{x:.0f}")


def _fit_scored(s0: ModelSpec, free: list[FreeParam], obs, max_nfev: int) -> tuple[FitResult, dict]:
    """The engine's fit on the fit blocks and its held-out score (a failed fit scores inf)."""
    try:
        res = fit(s0, free, obs, part="fit", max_nfev=max_nfev, analytic=False)  # sigma as calibrated (DECISIONS 73)
        return res, score(res.spec, obs, "heldout", correlation=True)
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError) as exc:
        res = FitResult(s0, {}, {}, np.zeros((0, 0)), [], float("inf"), 1, 1, float("nan"), 0, False, str(exc))
        return res, {"chi2": float("inf"), "n": 1, "error": float("nan")}


def _sep(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


__all__ = ["KINDS", "MODEL_FORM", "MODEL_FORM_UNITS", "FieldCandidate", "FieldGrid", "FieldKind", "field_grid",
           "model_form_sigma",
           "model_form_unit", "quantity_sigmas",
           "quantity_values", "resolution_deg", "search_fields", "total_sigma"]
