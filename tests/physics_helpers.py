"""Closed forms shared by the tests/test_physics_*.py modules (computed independently of mew)."""

from __future__ import annotations

import numpy as np


def eq10_omega(p, n):
    """Eq. 10 of the paper [rad/s]: uncoupled ring-on-foundation frequency of harmonic n (hub fixed)."""
    n = np.asarray(n, dtype=float)
    k = p.EI / p.R**4 * (n**6 - 2 * n**4 + n**2) + p.k_r * n**2 + p.k_v
    return np.sqrt(k / (p.rhoA * (1 + n**2)))


def eq10_hz(p, n):
    """Eq. 10 of the paper [Hz]."""
    return eq10_omega(p, n) / (2 * np.pi)
