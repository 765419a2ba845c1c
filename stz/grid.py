"""Radial grid for the integrals of eq. 16 and of phi(r): composite Simpson with nodes on the output radii.

The gap [r_in, r_out] is cut at every output radius; each piece gets an even number of equal Simpson
intervals (at least 2), in proportion to its length.  Integrals from an output radius to r_out are then
sums of whole Simpson pieces, so phi and u at the output radii carry the quadrature's full order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RadialGrid:
    r: np.ndarray          # (N,) nodes, r[0] = r_in, r[-1] = r_out
    w: np.ndarray          # (N,) Simpson weights for int_{r_in}^{r_out} f dr
    breaks: np.ndarray     # (B,) the cut radii (r_in, output radii, r_out), sorted
    break_index: np.ndarray  # (B,) node index of each cut
    tail: np.ndarray       # (B, N) tail[b] @ f = int_{breaks[b]}^{r_out} f dr

    @property
    def n(self) -> int:
        return self.r.size


def _simpson_weights(n_int: int, h: float) -> np.ndarray:
    w = np.full(n_int + 1, 2.0)
    w[1::2] = 4.0
    w[0] = w[-1] = 1.0
    return w * (h / 3.0)


def make_grid(r_in: float, r_out: float, radii, n_intervals: int, r_f: float | None = None,
              width: float = 0.0) -> RadialGrid:
    """Simpson grid on [r_in, r_out] of about ``n_intervals`` intervals with a node at every radius.

    With ``r_f`` (the steady yield radius) the gap is split into three zones: the flowing band
    [r_in, r_f], the transition [r_f, r_f (1 + width)] where the stress is just below the flow stress, and
    the jammed rest.  Each zone gets at least a third of the intervals (more if it is longer), so that a
    narrow flowing band (large gamma lam) or a sharp rate function (large zeta) is resolved; for the
    paper's parameters the grid stays close to uniform.  Radii must lie in [r_in, r_out] (checked by the
    caller).
    """
    span = r_out - r_in
    zone_edges = [r_in, r_out]
    if r_f is not None and r_in < r_f < r_out:
        zone_edges = [r_in, r_f] + ([r_f * (1 + width)] if r_f * (1 + width) < r_out else []) + [r_out]
    zone_edges = np.array(zone_edges)
    zl = np.diff(zone_edges)
    share = np.maximum(zl / span, 1.0 / 3.0) if zl.size > 1 else np.ones(1)
    share /= share.sum()
    density = share * span / zl            # intervals per unit length, relative to uniform
    cuts = np.unique(np.concatenate([zone_edges, np.asarray(radii, dtype=float)]))
    cuts = cuts[(cuts >= r_in) & (cuts <= r_out)]
    lengths = np.diff(cuts)
    nodes = [np.array([r_in])]
    weights = []
    piece_slices = []
    start = 0
    for lo, hi, ln in zip(cuts[:-1], cuts[1:], lengths):
        dens = density[min(int(np.searchsorted(zone_edges, 0.5 * (lo + hi))) - 1, density.size - 1)]
        k = max(2, 2 * int(math.ceil(0.5 * n_intervals * dens * ln / span - 1e-9)))
        x = np.linspace(lo, hi, k + 1)
        nodes.append(x[1:])
        weights.append(_simpson_weights(k, (hi - lo) / k))
        piece_slices.append((start, start + k))
        start += k
    r = np.concatenate(nodes)
    r[-1] = r_out
    n = r.size
    w = np.zeros(n)
    piece_rows = np.zeros((len(piece_slices), n))
    for i, ((a, b), wk) in enumerate(zip(piece_slices, weights)):
        w[a:b + 1] += wk
        piece_rows[i, a:b + 1] = wk
    # tail[b] = sum of pieces at or beyond cut b
    tail = np.zeros((cuts.size, n))
    tail[:-1] = np.cumsum(piece_rows[::-1], axis=0)[::-1]
    break_index = np.array([0] + [b for (_, b) in piece_slices])
    return RadialGrid(r=r, w=w, breaks=cuts, break_index=break_index, tail=tail)
