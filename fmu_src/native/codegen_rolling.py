"""The per-build data of the native FMU with discrete hinges (``hinge_model`` = 1): what
``c/mew_rolling.h`` steps, from the SAME model as the pythonfmu FMU (:func:`fmu_src.rolling_model.rolling_pair`,
:class:`fmu_src.rolling_pair.RollingSwitchedPair`).

Two parts: sizes, the initial state and the state/work types go into ``model.h`` (:func:`rolling_header`);
the numbers go into ``resources/mew_rolling.bin`` (:func:`rolling_blob`, little-endian float64, read once per
process), because they are ~100 MB for 12 hinges at 40 km/h (a C initialiser of that size would take minutes
to compile):

* per mode, the phase-grid rows of :meth:`RollingSwitchedPair.plan` for the build's step ``h``: end state,
  outputs at the end, guard screening rows, at the G + 3 padded grid phases ((G + 3) x (NX + P + 3 K) x NZ);
* per mode and sub-interval length (tau, r), the fourth-order Magnus exponent ``Omega_4 / L`` over
  ``[t, t + L]`` (:meth:`RollingSwitchedPair.magnus_matrix`) at ``4 D + 1`` equally spaced start phases: the
  node matrices are trigonometric polynomials of degree D = (M - 1) / 2 in the phase, so Omega_4 (means and
  one commutator of them) has degree 2 D and these nodes give it EXACTLY at any start phase (tests);
* per mode, the guard and output node rows (M nodes) and the exit reset (identity for one model twice);
* the sub-interval lengths.

Memory: the file is loaded once per process and shared by the instances; an instance holds its state
(NX + 1 values) and a work space of 2 NZ^2 + 21 NZ values for the event path.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

#: file magic ("MEWROLL1" little-endian) and the Taylor order of the event path (fmu_src.rolling_pair)
MAGIC = 0x314C4C4F5257454D
TAYLOR_ORDER = 20


@dataclass
class RollingTables:
    """Everything the C needs, with its sizes (see the module docstring)."""

    nx: int
    p: int
    G: int
    K: int
    M: int
    nom: int
    h: float
    tau: float
    Tp: float
    r: float
    tol: float
    rho: float
    bilateral: bool
    x0: np.ndarray
    arrays: list[np.ndarray]

    @property
    def n_values(self) -> int:
        return int(sum(a.size for a in self.arrays))

    @property
    def megabytes(self) -> float:
        return 8 * self.n_values / 1e6


def rolling_tables(params: Mapping[str, float | int | bool], step_size: float,
                   output_names: tuple[str, ...]) -> RollingTables:
    """The tables of the discrete-hinge wheel for ``params`` (table units) and the build's step [s]."""
    from fmu_src.rolling_model import rolling_pair
    from mew.errors import MewInputError

    if not (math.isfinite(step_size) and step_size > 0):
        raise MewInputError(f"{step_size!r} s is not a positive step", where="step_size")
    rp = rolling_pair(dict(params), tuple(output_names))
    pair = rp.pair
    if not hasattr(pair, "plan") or not hasattr(pair, "magnus_matrix"):
        raise MewInputError("the native FMU steps discrete hinges while rolling only (speed_kmh > 0; at rest the "
                            "wheel is time-invariant: use hinge_model = 0 with hinge_phase_deg or the pythonfmu FMU)",
                            where="parameter 'speed_kmh'")
    pl = pair.plan(float(step_size))
    nx, G, K, M = pair.nx, pair.G, pl.c + 1, pair.M
    nom = 2 * M - 1
    arrays: list[np.ndarray] = [pl.full[0], pl.full[1]]
    for L in (pair.tau, pl.r):
        for k in (0, 1):
            arrays.append(np.array([pair.magnus_matrix(k, pair.Tp * q / nom, L) for q in range(nom)]))
    # order in the file: full0, full1, omc0, omc1, omr0, omr1 (the loop above gives omc0, omc1, omr0, omr1)
    for k in (0, 1):
        arrays.append(np.ascontiguousarray(pair.modes[k].guard))
    for k in (0, 1):
        arrays.append(np.ascontiguousarray(pair.modes[k].Y))
    nz = nx + pair.m
    for k in (0, 1):
        R = pair.modes[k].reset
        arrays.append(np.hstack([np.eye(nx), np.zeros((nx, nz - nx))]) if R is None else np.asarray(R, float))
    arrays.append(np.asarray(pl.lengths, float))
    arrays = [np.ascontiguousarray(a, dtype="<f8") for a in arrays]
    return RollingTables(nx=nx, p=pl.p, G=G, K=K, M=M, nom=nom, h=pl.h, tau=pair.tau, Tp=pair.Tp, r=pl.r,
                         tol=pair.guard_tol, rho=pair.rho, bilateral=bool(rp.bilateral), x0=rp.x0.copy(),
                         arrays=arrays)


def rolling_blob(t: RollingTables) -> bytes:
    """``resources/mew_rolling.bin``: 8 int64 (magic, NX, P, G, K, M, NOM, value count), 8 float64 (h, tau,
    T_p, r, guard tolerance, rho, 0, 0), then the arrays in the order of :func:`rolling_tables`."""
    head = struct.pack("<8q", MAGIC, t.nx, t.p, t.G, t.K, t.M, t.nom, t.n_values)
    par = struct.pack("<8d", t.h, t.tau, t.Tp, t.r, t.tol, t.rho, 0.0, 0.0)
    return head + par + b"".join(a.tobytes() for a in t.arrays)


def rolling_header(t: RollingTables, discard_on_loss: bool) -> str:
    """The lines model.h needs for mew_rolling.h (inserted before its final ``#endif``)."""
    x0 = ", ".join(repr(float(v)) for v in t.x0)
    return "".join([
        "/* discrete hinges (fmu_src/native/codegen_rolling.py): sizes, initial state, state and work types */\n",
        "#define MEW_ROLLING 1\n",
        f"#define MEW_RNX {t.nx}\n#define MEW_RP {t.p}\n#define MEW_RG {t.G}\n#define MEW_RK {t.K}\n",
        f"#define MEW_RM {t.M}\n#define MEW_RNOM {t.nom}\n#define MEW_RNZ (MEW_RNX + 5)\n",
        f"#define MEW_RTAYLOR {TAYLOR_ORDER}\n#define MEW_RBILATERAL {int(t.bilateral)}\n",
        f"#define MEW_RDISCARD {int(bool(discard_on_loss) and t.bilateral)}\n",
        f"static const double MEW_RX0[{t.nx + 1}] = {{{x0}}};\n",
        "typedef struct { double x[MEW_RNX + 1]; int mode, armed; } mew_roll_t;\n",
        "typedef struct { double om[2][MEW_RNZ * MEW_RNZ]; double vs[(MEW_RTAYLOR + 1) * MEW_RNZ]; } mew_rwork_t;\n",
    ])
