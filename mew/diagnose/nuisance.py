"""Nuisance terms of an FRF run: what the measurement chain and the model's truncation add to every
FRF, profiled out (variable projection) of every whitened residual the diagnosis judges.

Per run, fitted by linear least squares to the whitened residual (H_meas - H_model) / sigma:

* the common gain error g(f) H_model, g a complex polynomial of degree ``GAIN_DEGREE`` (3) in
  frequency, the same for every channel of the run. Force-channel noise inside the force window (and
  a hammer or amplifier calibration error) scales every FRF of a hit by the same smooth complex
  factor; with a few hits this is a handful of random numbers shared by all lines and channels, which
  no per-line noise variance describes (:mod:`mew.io.frf`, "Channel noise"). The force window is
  ~12 samples long, so this factor decorrelates over ~fs / 12 (170 Hz at 2048 Hz): a cubic follows it
  across 5-230 Hz (measured on synthetic null records with 8 channels: the exact truth's held-out
  chi2/dof 1.21 with a quadratic, 1.09 cubic, 1.08 quartic, 1.08 with no force noise at all). On the
  synthetic records (0.2 % force noise) it is 0.2-0.6 % of |H| per run, worth a chi^2/dof of up to 1
  at 1 % response noise; left in, the recalibration bends k_r, EI and the damping to follow it.
* an upper residual per channel: s^k r_c (r_c real, s = i omega (+ 1/tau under an exponential
  window), k = 0, 1, 2 for displacement, velocity, acceleration), the quasi-static response of the
  harmonics above the model's truncation (the modal-analysis "upper residual"; 20 harmonics leave
  one worth a chi^2/dof of about 0.1 against a 24-harmonic truth at 1 % noise).

Both are smooth across the band (a cubic g(f) over 5-230 Hz; one s^k curve per channel), so they
cannot take up what missing physics leaves: narrow features at the modes, a few Hz wide (shifts,
splits, the peak heights set by damping: a gain moves the whole FRF, off resonance too). The
parameter count ``p`` of a run is 2 (GAIN_DEGREE + 1) + channels.

Whitening: by the CHANNEL noise (``FrfObs.sigma_channel``, the hit-to-hit scatter not common to the
channels of a hit; the common part is the gain error profiled here), else by the whole scatter or
the roughness estimate (FRF files), times the square root of the pooled-variance inflation.
"""

from __future__ import annotations

import numpy as np

#: degree of the complex polynomial (in frequency) of the common gain error of a run
GAIN_DEGREE = 3
#: prior std of the gain coefficients (each of Re, Im), by degree: a calibration error of the
#: measurement chain of up to ~5 %, a frequency dependence of ~1 % (force noise: 0.2-0.6 %)
GAIN_PRIOR = (0.05, 0.01, 0.01, 0.01)
_ORDER = {"displacement": 0, "velocity": 1, "acceleration": 2}


def noise_sigma(o) -> np.ndarray:
    """The per-line noise std (channels, lines) the residuals of FrfObs ``o`` are whitened by."""
    return o.sigma_channel if getattr(o, "sigma_channel", None) is not None else o.sigma


def _unit(f: np.ndarray) -> np.ndarray:
    """The lines mapped onto [-1, 1]: the variable of the gain polynomial."""
    return (f - 0.5 * (f.max() + f.min())) / max(0.5 * float(np.ptp(f)), 1e-12)


def _columns(o, f: np.ndarray, Hm: np.ndarray, sig: np.ndarray) -> np.ndarray:
    """Real design matrix (2 channels lines, p) of the whitened nuisance terms (module doc)."""
    cols: list[np.ndarray] = []
    x = _unit(f)
    for j in range(GAIN_DEGREE + 1):
        g = Hm * (x ** j)[None, :] / sig
        cols += [g, 1j * g]
    s = 2j * np.pi * f + (1.0 / o.exp_tau_s if o.exp_tau_s else 0.0)
    for i, c in enumerate(o.channels):
        e = np.zeros(Hm.shape, dtype=complex)
        e[i] = s ** _ORDER.get(c.quantity, 2) / sig[i]
        cols.append(e)
    A = np.array([c.ravel() for c in cols]).T
    return np.vstack([A.real, A.imag])


def _lstsq(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """min ||A x - b|| and the numerical rank of A, as ``numpy.linalg.lstsq(A, b, rcond=None)`` (the
    minimum-norm solution on the singular values above eps max(m, n) s_max) but through the
    triangular factor of the QR factorisation of [A b] (R and Q^T b at once; then the SVD of the
    small R, whose singular values are A's): ~2x faster for these tall matrices (2 ch lines x ~20),
    and whitened_residual is called at every residual evaluation of every fit (profiled)."""
    m, n = A.shape
    Rb = np.linalg.qr(np.column_stack([A, b]), mode="r")
    R, c = Rb[:n, :n], Rb[:n, n]
    U, sv, Vt = np.linalg.svd(R)
    rank = int(np.sum(sv > np.finfo(float).eps * max(m, n) * (sv[0] if sv.size else 0.0)))
    x = Vt[:rank].T @ ((U[:, :rank].T @ c) / sv[:rank])
    return x, rank


def profiles(n_channels: int, n_lines: int) -> bool:
    """Whether a run of that size gets its nuisance terms (at least 4 residuals per parameter)."""
    return 2 * n_channels * n_lines >= 8 * (2 * (GAIN_DEGREE + 1) + n_channels)


def n_prior_rows(n_channels: int, n_lines: int) -> int:
    """Prior residuals :func:`whitened_residual` appends for a run of that size (0 or 2 (deg + 1))."""
    return 2 * (GAIN_DEGREE + 1) if profiles(n_channels, n_lines) else 0


def whitened_residual(o, Hm: np.ndarray, mask: np.ndarray | None = None, *, profile: bool = True
                      ) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """Whitened residual of FrfObs ``o`` against model FRFs ``Hm`` at the lines ``mask`` (all when
    None), with the nuisance terms profiled out (``profile``): a MAP estimate, the gain coefficients
    under the Gaussian prior ``GAIN_PRIOR`` (so that a gain cannot grow to take up a misfit of the
    physics), the upper residuals free. Returns (r complex (channels, lines), p = nuisance
    parameters, g = the fitted common gain error at the lines, prior = the prior's residuals
    coefficient / prior std: part of the objective, ``n_prior_rows`` of them)."""
    m = np.ones(len(o.freq), dtype=bool) if mask is None else mask
    f = o.freq[m]
    sig = noise_sigma(o)[:, m] * np.sqrt(o.noise.inflation)
    d = (o.H[:, m] - Hm) / sig
    if not profile or not profiles(d.shape[0], d.shape[1]):
        return d, 0, np.zeros(len(f), dtype=complex), np.zeros(0)
    A = _columns(o, f, Hm, sig)
    ng = 2 * (GAIN_DEGREE + 1)
    prior = np.repeat(1.0 / np.asarray(GAIN_PRIOR[: GAIN_DEGREE + 1], dtype=float), 2)
    P = np.zeros((ng, A.shape[1]))
    P[np.arange(ng), np.arange(ng)] = prior
    dr = np.concatenate([d.real.ravel(), d.imag.ravel()])
    beta, rank = _lstsq(np.vstack([A, P]), np.concatenate([dr, np.zeros(ng)]))
    rr = dr - A @ beta
    r = (rr[: d.size] + 1j * rr[d.size:]).reshape(d.shape)
    x = _unit(f)
    g = sum((beta[2 * j] + 1j * beta[2 * j + 1]) * x ** j for j in range(GAIN_DEGREE + 1))
    return r, int(rank), np.asarray(g, dtype=complex), beta[:ng] * prior


__all__ = ["GAIN_DEGREE", "GAIN_PRIOR", "noise_sigma", "n_prior_rows", "profiles", "whitened_residual"]
