"""Ring angular velocity (the paper's Fig. 1: six concentric rings)."""
from __future__ import annotations

import numpy as np

from compare.geometry import Rings
from compare.observables._rings import ring_count, ring_sum, safe_div

__all__ = ["grain_omega", "ring_omega"]


def grain_omega(x, y, vx, vy, center=(0.0, 0.0)) -> np.ndarray:
    """Angular velocity of each grain about the axis, omega = (x v_y - y v_x) / r^2 (x, y from center)."""
    dx = np.asarray(x, dtype=float) - center[0]
    dy = np.asarray(y, dtype=float) - center[1]
    r2 = dx * dx + dy * dy
    return safe_div(dx * np.asarray(vy) - dy * np.asarray(vx), r2)


def ring_omega(x, y, vx, vy, rings: Rings, center=(0.0, 0.0)):
    """Mean omega per ring over the grains whose centre lies in it, its standard error and the count.

    Returns (omega (n,), omega_sem (n,), n (n,) int); omega is NaN for an empty ring, omega_sem for
    fewer than two grains. Grains outside the ring range are ignored.
    """
    dx = np.asarray(x, dtype=float) - center[0]
    dy = np.asarray(y, dtype=float) - center[1]
    ring = rings.assign(np.hypot(dx, dy))
    om = grain_omega(x, y, vx, vy, center)
    n = ring_count(ring, rings.n)
    s1 = ring_sum(ring, om, rings.n)
    mean = safe_div(s1, n)
    # two-pass variance: omega spans decades across rings, sum-of-squares would lose digits
    dev = np.where(ring >= 0, om - mean[np.clip(ring, 0, None)], 0.0)
    var = safe_div(ring_sum(ring, dev * dev, rings.n), n - 1)
    sem = np.sqrt(var) / np.sqrt(np.maximum(n, 1))
    sem[n < 2] = np.nan
    return mean, sem, n
