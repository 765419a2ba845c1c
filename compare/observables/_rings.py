"""Per-ring reductions shared by the observables (bincount over ring index, -1 = outside, ignored)."""
from __future__ import annotations

import numpy as np


def ring_sum(ring: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    inside = ring >= 0
    return np.bincount(ring[inside], weights=np.asarray(values, dtype=float)[inside], minlength=n)[:n]


def ring_count(ring: np.ndarray, n: int) -> np.ndarray:
    return np.bincount(ring[ring >= 0], minlength=n)[:n].astype(np.int64)


def safe_div(num, den):
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    out = np.full(np.broadcast(num, den).shape, np.nan)
    np.divide(num, den, out=out, where=den != 0)
    return out
