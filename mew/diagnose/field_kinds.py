"""What separates a point mass from a narrow loss of ring bending stiffness EI (issue 11, point 4).

Both are local defects at an angle c that split the ring's pairs (n >= 2). Member A of pair n has its
radial antinode at c (w = -v' = n cos n(theta - c), tangential v = 0 there, curvature at its peak);
member B has its radial node at c (w = 0, v = 1, curvature 0). To first order in the defect
(Rayleigh quotient, modal mass pi rho A R (1 + n^2), bending stiffness EI / R^3 pi n^2 (n^2 - 1)^2):

* a point mass m (ring mass M = 2 pi rho A R, mu = m / M): kinetic energy m (v^2 + w^2) / 2 at c, so
  df_A / f = -mu n^2 / (1 + n^2) and df_B / f = -mu / (1 + n^2): BOTH members fall, their mean by
  mu / 2 at every n (a uniform scaling of all stiffnesses), their split by mu (n^2 - 1) / (n^2 + 1),
  nearly flat in n (0.6, 0.8, 0.88, 0.92 mu at n = 2..5);
* a narrow EI loss (depth d over width w [rad], lambda = d w / (2 pi)): only A loses bending energy,
  df_A / f = -lambda beta_n, df_B / f = 0, with beta_n the bending share of pair n's modal stiffness
  (the foundation carries the low n: beta ~ 0.02, 0.11, 0.29, 0.50, 0.68, 0.80 at n = 2..7 for the
  paper's wheel), so the split rises steeply with n.

The recalibration of k_r, k_v, EI moves both members of a pair together, so it absorbs the means
(the mass's exactly, by scaling all three; the EI loss's by EI alone): what the data keep of the kind
is the SPLIT pattern over n, in half-power bandwidths (the scale on which an FRF sees a shift). The two
patterns differ at low n (a mass splits n = 2, 3 strongly, an EI loss hardly) but in bandwidths, where
the high n weigh more (narrower peaks), they are ~0.9 collinear: a recording whose modes n = 2, 3 are
weak, noisy or outside the band cannot tell them apart. :func:`kind_evidence` computes both patterns
numerically from the model's own modes (exact eigen-solutions with a small defect, so hub coupling,
the tread and the damping are included; the formulas above are its check, tests/test_field_kinds.py),
the cosine between them, and by how many bandwidths the best-matched other kind differs per n: the
evidence the finding's ``confusable_with`` rests on.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mew.diagnose.evaluate import ModelSpec, model_modes
from mew.errors import MewInputError, MewPhysicsError

#: the small probe defects of the first-order patterns (linear there to < 1 %: the split per unit of
#: an EI loss of 0.05 x 1 deg and of 0.5 x 4 deg differ by < 1 % and ~15 %)
PROBE_MASS_KG = 0.1
PROBE_EI = (0.05, 2.0)  # depth [-], width [deg]: lambda = depth x width per 2 pi


def pair_splits(spec: ModelSpec, condition: dict, f_max: float) -> dict[int, tuple[float, float, float]]:
    """n -> (mean frequency [Hz], mean damping ratio [-], split f_upper - f_lower [Hz]) of the model's
    pairs n >= 1 below ``f_max`` [Hz] (pairs whose two members are both found)."""
    ms = [m for m in model_modes(spec, condition, f_max=f_max * 1.05) if m.kind != "hub" and m.n >= 1]
    by_n: dict[int, list] = {}
    for m in ms:
        by_n.setdefault(int(m.n), []).append(m)
    out = {}
    for n, v in by_n.items():
        if len(v) >= 2:
            v = sorted(v, key=lambda m: m.f_hz)[:2]
            out[n] = (0.5 * (v[0].f_hz + v[1].f_hz), 0.5 * (v[0].zeta + v[1].zeta), v[1].f_hz - v[0].f_hz)
    return out


def split_patterns(spec: ModelSpec, condition: dict, centre_deg: float, f_max: float
                   ) -> tuple[list[int], np.ndarray, np.ndarray]:
    """(n, split per kg of a point mass, split per deg of EI loss x width) in half-power bandwidths
    (2 zeta f) at ``centre_deg``, both first order (probe defects :data:`PROBE_MASS_KG`,
    :data:`PROBE_EI`), relative to the model's own splits without the defect."""
    spec = spec.with_physics(remove=("mass_defect", "ring_defect"))
    p = spec.params
    base = pair_splits(spec, condition, f_max)
    sm = replace(spec.with_physics(add=("mass_defect",)),
                 params=replace(p, mdef_mass=PROBE_MASS_KG, mdef_width_deg=0.0, mdef_center_deg=float(centre_deg)))
    d, w = PROBE_EI
    se = replace(spec.with_physics(add=("ring_defect",)),
                 params=replace(p, eidef_depth=d, eidef_width_deg=w, eidef_center_deg=float(centre_deg)))
    pm, pe = pair_splits(sm, condition, f_max), pair_splits(se, condition, f_max)
    ns = sorted(n for n in base if n >= 2 and n in pm and n in pe)
    bw = np.array([2.0 * max(base[n][1], 1e-4) * base[n][0] for n in ns])
    m = np.array([pm[n][2] - base[n][2] for n in ns]) / bw / PROBE_MASS_KG
    e = np.array([pe[n][2] - base[n][2] for n in ns]) / bw / (d * w)
    return ns, m, e


def kind_evidence(spec: ModelSpec, condition: dict, centre_deg: float, f_max: float, fitted: str,
                  size: float) -> dict:
    """For a fitted ``field:mass`` (``size`` [kg]) or crack-like ``field:ring`` (``size`` = EI loss x
    width [deg]) at ``centre_deg``: its pair splits [bandwidths], those of the other kind scaled to match
    them best (least squares), the cosine of the two patterns, the largest difference and where, and a
    one-line reading. Empty when the model's pairs cannot be had."""
    if fitted not in ("field:mass", "field:ring") or not math.isfinite(size):
        return {}
    try:
        ns, m, e = split_patterns(spec, condition, centre_deg, f_max)
    except (MewPhysicsError, MewInputError, np.linalg.LinAlgError, ValueError):
        return {}
    if len(ns) < 2 or not (np.linalg.norm(m) > 0 and np.linalg.norm(e) > 0):
        return {}
    own, other = (m, e) if fitted == "field:mass" else (e, m)
    p = size * own
    alpha = float(p @ other / (other @ other))
    q = alpha * other
    cos = float(own @ other / (np.linalg.norm(own) * np.linalg.norm(other)))
    diff = p - q
    i = int(np.argmax(np.abs(diff)))
    other_name = "ring" if fitted == "field:mass" else "mass"
    unit = "deg of EI loss x width" if other_name == "ring" else "kg"
    return {"n": ns, "split_bandwidths": [float(x) for x in p], "other_kind": other_name,
            "other_size": alpha, "other_size_unit": unit, "other_split_bandwidths": [float(x) for x in q],
            "pattern_cosine": cos, "max_difference_bandwidths": float(abs(diff[i])), "at_n": int(ns[i]),
            "reading": (f"pair splits over n = {ns[0]}..{ns[-1]} [bandwidths]: this {fitted.split(':')[1]} "
                        f"{', '.join(f'{x:.2g}' for x in p)}; the best-matched {other_name} ({alpha:.2g} {unit}) "
                        f"{', '.join(f'{x:.2g}' for x in q)}: patterns {cos:.2f} collinear, the kinds differ most "
                        f"at n = {ns[i]} ({abs(diff[i]):.2g} bandwidths): a mass splits the low n, an EI loss "
                        "the high n")}


__all__ = ["PROBE_EI", "PROBE_MASS_KG", "kind_evidence", "pair_splits", "split_patterns"]
