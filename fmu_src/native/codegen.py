"""The per-build data of the native wheel FMU and its C header (``model.h``).

:func:`native_model` takes the SAME model as the pythonfmu FMU: the switched pair of
:func:`fmu_src.wheel_pair.wheel_pair` (``fmu_src.wheel_model.build_wheel`` for the reduced wheel), taken over
as it stands, with its road and force chains (states ``zeta``, ``zeta_v``, ``zeta_a``, ``phi_F``: inside
a step the road advances as the cubic of the held road inputs and F_susp as ``F_susp + F_susp_dot s``;
a chain state is zeroed whenever an input of its group is set (``MEW_RS_GROUP``: the road inputs, or
F_susp), in C a low-rank update of the modal state per mode, ``w -= Winv[:, rs] (W[rs, :] w)``):

* pinned or bilateral: one model twice, mode 1 only tracks a negative contact force (``contact_lost``); a
  step in which it falls to zero is a Discard only with ``discard_on_contact_loss``;
* unilateral: contact and flight on one state plus the released tread's compression, guards in N, exit
  resets (the pair's ``u = [F_susp, z_road, z_road_dot, z_road_ddot, 1, z_road_dddot, F_susp_dot]``: the
  constant column becomes ``b0``, ``y0``, ``g0`` and the reset's constant; the C inputs are the other six,
  the two appended ones last in value-reference order).

Each model goes to block-modal coordinates (:mod:`fmu_src.native.modal`); :func:`model_header` writes
the numbers (``%.17g``: exact round trip) for the one C core in ``c/``.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from fmu_src.native.modal import ModalForm, modal_form
from fmu_src.wheel_model import (
    INPUT_DERIVATIVES,
    INPUTS,
    OUTPUTS,
    WHEEL_VARIABLES,
    build_wheel,
    static_suspension_force,
)

#: variable kinds of the C core (model.h MEW_K_*)
K_CONST_REAL, K_CONST_INT, K_CONST_BOOL, K_INPUT, K_OUT_REAL, K_OUT_BOOL, K_TIME = range(1, 8)


@dataclass
class ModalModel:
    """One model (contact or flight) in block-modal coordinates ``w`` (x = W w), table inputs/outputs."""

    form: ModalForm
    B: np.ndarray      # (n, nu)
    b0: np.ndarray     # (n,)
    C: np.ndarray      # (ny, n)
    D: np.ndarray      # (ny, nu)
    y0: np.ndarray     # (ny,)
    g: np.ndarray      # (n,) event function row
    gd: np.ndarray     # (nu,)
    g0: float


@dataclass
class NativeVariable:
    """One variable of the native FMU (SI units; ``display_unit`` for tools)."""

    name: str
    vr: int
    kind: int
    index: int
    type: str           # Real, Integer, Boolean
    causality: str      # local (constants), input, output
    variability: str    # constant, continuous, discrete
    unit: str
    display_unit: str | None
    start: float | int | bool | None
    min: float
    max: float
    description: str
    declared_type: str | None = None


@dataclass
class NativeModel:
    """Everything a build needs: the two modal models, transitions, variables, documentation facts."""

    params: dict
    contact: ModalModel
    flight: ModalModel | None
    resets: list | None       # per mode k left: (T, TU, t0), w_other = T w + TU u + t0
    w0: np.ndarray
    f_static: float
    n_states: int
    guard_tol: float          # arming tolerance of the event functions (N)
    road_reset: list = field(default_factory=list)  # per mode (W[rs, :], Winv[:, rs]) of the road chain states
    bilateral: bool = False   # one model twice (mode 1: contact force < 0, contact_lost), else contact/flight
    discard_on_loss: bool = False  # bilateral: a step in which the contact force reaches 0 is a Discard
    road_groups: list = field(default_factory=lambda: [2, 0])  # chain states restarted by the road, by F_susp
    variables: list[NativeVariable] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    token: str = ""


def _modal(A, B, b0, C, D, y0, g, gd, g0) -> ModalModel:
    form = modal_form(A)
    W, Wi = form.W, form.Winv
    return ModalModel(form=form, B=Wi @ B, b0=Wi @ b0, C=C @ W, D=np.asarray(D, float), y0=np.asarray(y0, float),
                      g=np.asarray(g, float) @ W, gd=np.asarray(gd, float), g0=float(g0))


def native_model(params: Mapping[str, float | int | bool]) -> NativeModel:
    """The native FMU's data for the wheel parameters ``params`` (all of the table's, SI/table units)."""
    params = dict(params)
    lw, fw, p = build_wheel(params)
    load = float(params["load_n"])
    f_static = static_suspension_force(load, p)
    # every contact mode steps as the pythonfmu FMU's switched pair (fmu_src.wheel_pair), with its road chain:
    # state [wheel; released tread; zeta; zeta_v]; pinned and bilateral wheels are the same model twice
    # (mode 1 only tracks a negative contact force), unilateral ones contact and flight
    from fmu_src.wheel_pair import wheel_pair

    wp = wheel_pair(params, (lw, fw, p))
    n_states = wp.n_states
    # the pair's u = [F_susp, z, zd, zdd, 1, zddd, F_susp_dot]: the C inputs are the table's (INPUTS, then
    # INPUT_DERIVATIVES, the order of native_variables), the constant column 4 becomes b0, y0, g0
    iu = [0, 1, 2, 3] + list(range(5, wp.pair.m))
    nu = len(iu)
    if nu != len(INPUTS) + len(INPUT_DERIVATIVES):  # pragma: no cover - the pair and the table go together
        raise ValueError(f"the switched pair has {wp.pair.m} inputs, the table {len(INPUTS) + len(INPUT_DERIVATIVES)} + 1")
    cu, c1 = [n_states + j for j in iu], n_states + 4
    mods = []
    for k, mode in enumerate(wp.pair.modes):
        Y = wp.Y[k]
        G = np.asarray(mode.guard, dtype=float)
        mods.append(_modal(mode.A, mode.B[:, iu], mode.B[:, 4], Y[:, :n_states], Y[:, cu], Y[:, c1],
                           G[:n_states], G[cu], G[c1]))
    contact, flight = mods
    resets = []
    for k, mode in enumerate(wp.pair.modes):  # exit reset of mode k: x <- R [x; u; 1], into mode 1 - k
        R = np.hstack([np.eye(n_states), np.zeros((n_states, nu + 1))]) if mode.exit_reset is None else \
            np.asarray(mode.exit_reset, dtype=float)
        Wi, W = mods[1 - k].form.Winv, mods[k].form.W
        if mode.exit_reset is None and np.array_equal(Wi, mods[k].form.Winv) and np.array_equal(W, mods[1 - k].form.W):
            # pinned/bilateral: one model twice in the same modal coordinates, so the reset IS the identity;
            # stored exactly (Wi @ W would be I up to 1e-16 and cost an N x N product per sign change)
            resets.append((np.eye(len(Wi)), np.zeros((len(Wi), nu)), np.zeros(len(Wi))))
            continue
        resets.append((Wi @ R[:, :n_states] @ W, Wi @ R[:, cu], Wi @ R[:, c1]))
    # chain restart when a road input (road chain) or F_susp (force chain) is set: x[rs] := 0, i.e.
    # w <- w - Winv[:, rs] (W[rs, :] w) per mode, over the chain states whose group was set (MEW_RS_GROUP)
    rs = list(wp.road_states) + list(wp.force_states)
    road_reset = [(m.form.W[rs, :], m.form.Winv[:, rs]) for m in mods]
    w0 = contact.form.Winv @ wp.x0
    guard_tol = float(wp.pair.guard_tol)
    bilateral = bool(wp.bilateral)
    discard_on_loss = bool(params.get("discard_on_contact_loss", False))
    nm = NativeModel(params=params, contact=contact, flight=flight, resets=resets, w0=w0, f_static=f_static,
                     n_states=n_states, guard_tol=guard_tol, notes=list(lw.notes), road_reset=road_reset,
                     bilateral=bilateral, discard_on_loss=discard_on_loss,
                     road_groups=[len(wp.road_states), len(wp.force_states)])
    nm.variables = native_variables(params, f_static)
    nm.token = "{" + _token(nm) + "}"
    return nm


def _is_identity(T: np.ndarray, TU: np.ndarray, t0: np.ndarray) -> bool:
    """Whether the reset w <- T w + TU u + t0 is exactly w <- w."""
    return bool(np.array_equal(T, np.eye(len(T))) and not TU.any() and not t0.any())


def _token(nm: NativeModel) -> str:
    h = hashlib.sha256()
    for key in sorted(nm.params):
        h.update(f"{key}={nm.params[key]!r};".encode())
    h.update(nm.contact.C.tobytes())
    d = h.hexdigest()
    return f"{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}"


def native_variables(params: Mapping[str, float | int | bool], f_static: float) -> list[NativeVariable]:
    """The native FMU's variable list: the build parameters as constants, the table's inputs and outputs
    (same names), and the static suspension force ``F_susp_static`` (value references from 1)."""
    out: list[NativeVariable] = []
    counts = {K_CONST_REAL: 0, K_CONST_INT: 0, K_CONST_BOOL: 0, K_INPUT: 0, K_OUT_REAL: 0, K_OUT_BOOL: 0}
    vr = 1

    def add(spec, kind, causality, variability, start, unit, display, lo, hi, description):
        nonlocal vr
        out.append(NativeVariable(spec.name, vr, kind, counts[kind], spec.type, causality, variability, unit, display,
                                  start, lo, hi, description, spec.declared_type))
        counts[kind] += 1
        vr += 1

    for s in WHEEL_VARIABLES:
        if s.causality == "parameter":
            kind = {"Real": K_CONST_REAL, "Integer": K_CONST_INT, "Boolean": K_CONST_BOOL}[s.type]
            value = params[s.name]
            # the table is SI (speed_kmh in m/s, hinge_offset_deg in rad) and declares the display unit
            unit, display = s.unit, getattr(s, "display_unit", None)
            if s.type == "Real":
                value = float(value)
            elif s.type == "Integer":
                value = int(value)
            else:
                value = bool(value)
            desc = s.description + (f" (value in {unit}; displayed in {display})" if display else "")
            add(s, kind, "local", "constant", value, unit, display, s.min, s.max,
                "Build parameter (constant of this FMU): " + desc)
    for s in WHEEL_VARIABLES:
        if s.causality == "input" and s.name not in INPUT_DERIVATIVES:
            start = round(f_static, 9) if s.name == "F_susp" else float(s.start)
            desc = s.description + (f"; static value for this build {f_static:.6f} N" if s.name == "F_susp" else "")
            add(s, K_INPUT, "input", "continuous", start, s.unit, None, s.min, s.max, desc)
    for s in WHEEL_VARIABLES:
        if s.causality == "output":
            if s.type == "Boolean":
                add(s, K_OUT_BOOL, "output", "discrete", None, "1", None, -math.inf, math.inf, s.description)
            else:
                add(s, K_OUT_REAL, "output", "continuous", None, s.unit, None, s.min, s.max, s.description)
    from fmu_src.modeldescription import VarSpec

    fs = VarSpec("F_susp_static", "parameter", "fixed", "N", f_static, description="", declared_type="Force")
    add(fs, K_CONST_REAL, "local", "constant", float(f_static), "N", None, -math.inf, math.inf,
        "Static suspension force for this build: F_susp at rest in static equilibrium (load_n minus the wheel's "
        "weight, hub + ring), N")
    for s in WHEEL_VARIABLES:  # appended inputs: the value references above stay as they were
        if s.causality == "input" and s.name in INPUT_DERIVATIVES:
            add(s, K_INPUT, "input", "continuous", float(s.start), s.unit, None, s.min, s.max, s.description)
    return out


# ---------------------------------------------------------------------------------- header
def _arr(name: str, values, ctype: str = "double") -> str:
    vals = np.asarray(values).ravel()
    if vals.size == 0:
        return f"static const {ctype} {name}[1] = {{0}};\n"
    if ctype == "double":
        body = ", ".join(repr(float(v)) if math.isfinite(float(v)) else ("HUGE_VAL" if v > 0 else "-HUGE_VAL")
                         for v in vals)
    else:
        body = ", ".join(str(int(v)) for v in vals)
    return f"static const {ctype} {name}[{vals.size}] = {{{body}}};\n"


def _strs(name: str, values) -> str:
    body = ", ".join('"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"' for v in values)
    return f"static const char *const {name}[{max(len(values), 1)}] = {{{body or '0'}}};\n"


def _model_block(tag: str, m: ModalModel) -> tuple[str, str]:
    f = m.form
    k, r, q = f.k, len(f.lam), len(f.mu)
    n = m.B.shape[0]
    # equilibria of the non-cluster rows: weq = Keq u + keq0 (pairs: zeta_eq = -f / mu)
    Keq = np.zeros_like(m.B)
    keq0 = np.zeros(n)
    for j, lam in enumerate(f.lam):
        Keq[k + j] = -m.B[k + j] / lam
        keq0[k + j] = -m.b0[k + j] / lam
    for j, (s, w) in enumerate(f.mu):
        i = k + r + 2 * j
        d = s * s + w * w
        for X, Y in ((Keq, m.B), (keq0, m.b0)):
            fa, fb = Y[i].copy(), Y[i + 1].copy()
            X[i] = -(s * fa + w * fb) / d
            X[i + 1] = -(s * fb - w * fa) / d
    gabs = np.abs(m.g).astype(float)
    for j in range(q):
        i = k + r + 2 * j
        gabs[i] = gabs[i + 1] = math.hypot(m.g[i], m.g[i + 1])
    nc = slice(k, n)
    ge = m.g[nc] @ Keq[nc] + m.gd
    ge0 = float(m.g[nc] @ keq0[nc] + m.g0)
    # the bound test (C) needs the event function free of the cluster (a state with no dynamics that no
    # output reads, e.g. the released tread in contact, leaves it free): then its rows are exactly 0
    g_cluster = float(np.abs(m.g[:k]).max()) if k else 0.0
    bound_ok = int(g_cluster <= 1e-13 * max(float(np.abs(m.g).max()), 1e-300))
    # when it is not (the road chain's states and the free hub enter the contact force), the C bound adds a
    # Taylor bound of the cluster's part h = g_c.w_c: h'' = (g_c S).(S w_c + fc), |S| its Frobenius norm
    gS = m.g[:k] @ f.S if k else np.zeros(0)
    norm_s = float(np.linalg.norm(f.S)) if k else 0.0
    eig = np.r_[np.abs(f.lam), np.hypot(f.mu[:, 0], f.mu[:, 1]) if q else np.zeros(0),
                np.abs(np.linalg.eigvals(f.S)) if k else np.zeros(0)]
    text = "".join([
        _arr(f"{tag}_S", f.S), _arr(f"{tag}_LAM", f.lam), _arr(f"{tag}_MU", f.mu), _arr(f"{tag}_B", m.B),
        _arr(f"{tag}_B0", m.b0), _arr(f"{tag}_KEQ", Keq.T), _arr(f"{tag}_KEQ0", keq0), _arr(f"{tag}_C", m.C.T),
        _arr(f"{tag}_D", m.D), _arr(f"{tag}_Y0", m.y0), _arr(f"{tag}_G", m.g), _arr(f"{tag}_GD", m.gd),
        _arr(f"{tag}_GABS", gabs), _arr(f"{tag}_GE", ge), _arr(f"{tag}_GS", gS),
    ])
    init = (f"{{{k}, {r}, {q}, {tag}_S, {tag}_LAM, {tag}_MU, {tag}_B, {tag}_B0, {tag}_KEQ, {tag}_KEQ0, {tag}_C, "
            f"{tag}_D, {tag}_Y0, {tag}_G, {tag}_GD, {m.g0!r}, {tag}_GABS, {tag}_GE, {ge0!r}, {float(eig.max())!r}, "
            f"{bound_ok}, {tag}_GS, {norm_s!r}}}")
    return text, init


def model_header(nm: NativeModel, *, empty: bool = False) -> str:
    """``model.h`` for the C core: sizes, the modal models, transitions, initial state and variables."""
    n = nm.n_states
    kmax = max(1, nm.contact.form.k, nm.flight.form.k)
    inputs = [v for v in nm.variables if v.kind == K_INPUT]
    outputs = [v for v in nm.variables if v.kind == K_OUT_REAL]
    consts = {kind: [v for v in nm.variables if v.kind == kind] for kind in (K_CONST_REAL, K_CONST_INT, K_CONST_BOOL)}
    nvr = max(v.vr for v in nm.variables) + 1
    u_names = [v.name for v in inputs]
    road_mask = sum(1 << u_names.index(nme) for nme in ("z_road", "z_road_dot", "z_road_ddot", "z_road_dddot"))
    # per chain state: the inputs whose setting restarts it (road states: the road inputs; force: F_susp)
    n_road, n_force = nm.road_groups
    rs_group = [road_mask] * n_road + [1 << u_names.index("F_susp")] * n_force
    vr_kind = [K_TIME] + [0] * (nvr - 1)
    vr_index = [0] * nvr
    vr_name = ["time"] + ["?"] * (nvr - 1)
    for v in nm.variables:
        vr_kind[v.vr], vr_index[v.vr], vr_name[v.vr] = v.kind, v.index, v.name
    lines = [
        "/* Generated by fmu_src/native/codegen.py for one build of the mew wheel: do not edit. */\n",
        "#ifndef MEW_MODEL_H\n#define MEW_MODEL_H\n",
        f"#define MEW_TOKEN \"{nm.token}\"\n",
        f"#define MEW_N {n}\n#define MEW_NU {len(inputs)}\n#define MEW_NY {len(outputs)}\n#define MEW_KMAX {kmax}\n",
        f"#define MEW_HAS_FLIGHT {0 if nm.bilateral else 1}\n#define MEW_BILATERAL {int(nm.bilateral)}\n",
        f"#define MEW_DISCARD_ON_LOSS {int(nm.discard_on_loss)}\n#define MEW_NRS {len(nm.road_reset[0][0])}\n",
        f"#define MEW_RS_INPUT_MASK {road_mask}\n#define MEW_FS_INPUT_MASK {1 << u_names.index('F_susp')}\n",
        f"#define MEW_GUARD_TOL {nm.guard_tol!r}\n",
        f"#define MEW_RESET_IDENTITY {int(all(_is_identity(*r) for r in nm.resets))}\n",
        f"#define MEW_Y_CONTACT_FORCE {OUTPUTS.index('contact_force')}\n#define MEW_NVR {nvr}\n",
        f"#define MEW_K_CONST_REAL {K_CONST_REAL}\n#define MEW_K_CONST_INT {K_CONST_INT}\n",
        f"#define MEW_K_CONST_BOOL {K_CONST_BOOL}\n#define MEW_K_INPUT {K_INPUT}\n#define MEW_K_OUT_REAL {K_OUT_REAL}\n",
        f"#define MEW_K_OUT_BOOL {K_OUT_BOOL}\n#define MEW_K_TIME {K_TIME}\n",
        "#define MEW_EMPTY 1\n" if empty else "",
    ]
    text_c, init_c = _model_block("MC", nm.contact)
    text_f, init_f = _model_block("MF", nm.flight)
    lines += [text_c, text_f]
    for k, (T, TU, t0) in enumerate(nm.resets):
        lines.append(_arr(f"MEW_T{k}", T) + _arr(f"MEW_TU{k}", TU) + _arr(f"MEW_T0{k}", t0))
    for k, (Wr, Wir) in enumerate(nm.road_reset):  # road chain restart (NRS x N and N x NRS, row-major)
        lines.append(_arr(f"MEW_RSW{k}", Wr) + _arr(f"MEW_RSI{k}", Wir))
    lines.append(f"static const mew_model_t MEW_MODELS[2] = {{{init_c}, {init_f}}};\n")
    lines.append("static const double *const MEW_T[2] = {MEW_T0, MEW_T1};\n")
    lines.append("static const double *const MEW_TU[2] = {MEW_TU0, MEW_TU1};\n")
    lines.append("static const double *const MEW_TT0[2] = {MEW_T00, MEW_T01};\n")
    lines.append("static const double *const MEW_RSW[2] = {MEW_RSW0, MEW_RSW1};\n")
    lines.append("static const double *const MEW_RSI[2] = {MEW_RSI0, MEW_RSI1};\n")
    lines.append(_arr("MEW_RS_GROUP", rs_group, "int"))
    lines += [
        _arr("MEW_W0", nm.w0),
        _arr("MEW_VR_KIND", vr_kind, "int"), _arr("MEW_VR_INDEX", vr_index, "int"), _strs("MEW_VR_NAME", vr_name),
        _strs("MEW_U_NAME", [v.name for v in inputs]), _strs("MEW_U_UNIT", [v.unit for v in inputs]),
        _arr("MEW_U_MIN", [v.min for v in inputs]), _arr("MEW_U_MAX", [v.max for v in inputs]),
        _arr("MEW_U_START", [v.start for v in inputs]),
        _strs("MEW_Y_NAME", [v.name for v in outputs]), _strs("MEW_Y_UNIT", [v.unit for v in outputs]),
        _arr("MEW_Y_MIN", [v.min for v in outputs]), _arr("MEW_Y_MAX", [v.max for v in outputs]),
        _arr("MEW_CONST_REAL", [v.start for v in consts[K_CONST_REAL]]),
        _arr("MEW_CONST_INT", [v.start for v in consts[K_CONST_INT]], "int"),
        _arr("MEW_CONST_BOOL", [int(bool(v.start)) for v in consts[K_CONST_BOOL]], "int"),
        "#endif\n",
    ]
    return "".join(lines)
