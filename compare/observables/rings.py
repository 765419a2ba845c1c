"""Ring angular velocity (the paper's Fig. 1: six concentric rings)."""
from __future__ import annotations

import numpy as np

from compare.geometry import Rings
from compare.observables._rings import ring_count, ring_sum, safe_div

__all__ = ["grain_omega", "ring_omega", "ring_shear_strain"]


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


def ring_shear_strain(r_mid, omega, time) -> np.ndarray:
    """Accumulated shear strain of each ring, gamma = 2 |integral of eps_rtheta dt|, with eps_rtheta =
    -(r/2) d omega/dr the strain rate tensor's r-theta component in a circular flow (gamma = r |d omega/dr| t
    in steady flow: the engineering shear strain of simple shear, the convention of the fabric literature and
    of issue 18's ring strains); d omega/dr by centred differences over the ring mids (one-sided at the two
    outer rings), the time integral by the trapezoid rule.

    r_mid (n_rings,), omega (n_frames, n_rings) rad/s, time (n_frames,) s. A fabric reorients over a strain of
    order 1 (Aarons, Sun & Sundaresan 2010): a ring below it keeps its pouring fabric. NaN rows are skipped."""
    r = np.asarray(r_mid, float)
    om = np.atleast_2d(np.asarray(omega, float))
    t = np.asarray(time, float)
    if om.shape != (t.size, r.size):
        raise ValueError(f"omega must be (n_frames, n_rings) = ({t.size}, {r.size}), got {om.shape}")
    if r.size < 2:
        raise ValueError("the shear strain needs at least two rings (d omega / dr)")
    ok = np.all(np.isfinite(om), axis=1)
    om, t = om[ok], t[ok]
    if t.size < 2:
        return np.full(r.size, np.nan)
    eps_rate = -0.5 * r * np.gradient(om, r, axis=1)
    return 2 * np.abs(np.sum(0.5 * (eps_rate[1:] + eps_rate[:-1]) * np.diff(t)[:, None], axis=0))
