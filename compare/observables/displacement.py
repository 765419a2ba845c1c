"""Ring angular displacement after a chosen start frame (the paper's Fig. 2: displacement of each ring
after reversal against the inner cylinder's displacement)."""
from __future__ import annotations

import numpy as np

from compare.observables._rings import ring_count, ring_sum, safe_div

__all__ = ["align_by_id", "angle_increment", "ring_displacement", "wrap_angle"]


def wrap_angle(a):
    """Angle wrapped into [-pi, pi)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def align_by_id(ref_ids: np.ndarray, ids: np.ndarray):
    """Row index into a frame (ids in any order) for each of ref_ids, and a mask of the ids found."""
    ids = np.asarray(ids)
    order = np.argsort(ids, kind="stable")
    pos = np.searchsorted(ids[order], ref_ids)
    pos = np.clip(pos, 0, max(len(ids) - 1, 0))
    found = (ids[order][pos] == ref_ids) if len(ids) else np.zeros(len(ref_ids), bool)
    return order[pos], found


def angle_increment(theta_prev, theta_now):
    """Smallest signed rotation from theta_prev to theta_now (unwrapping across +-pi).

    Exact as long as no grain turns by pi or more between two frames.
    """
    return wrap_angle(np.asarray(theta_now) - np.asarray(theta_prev))


def ring_displacement(phi, r0, ring, n_rings: int):
    """Mean angular displacement phi (rad) and arc displacement u = r0 phi (m) per ring.

    phi: unwrapped rotation of each grain since the start frame; r0: its radius at the start frame;
    ring: its ring at the start frame (-1 = outside, ignored). Returns (phi (n,), u (n,), count (n,)).
    """
    phi = np.asarray(phi, dtype=float)
    n = ring_count(ring, n_rings)
    return (safe_div(ring_sum(ring, phi, n_rings), n),
            safe_div(ring_sum(ring, np.asarray(r0) * phi, n_rings), n), n)
