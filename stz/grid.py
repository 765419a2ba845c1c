"""Radial grid for the integrals of eq. 16 and of phi(r): Gauss-Lobatto panels with nodes on the output radii.

The gap [r_in, r_out] is cut at every output radius (and at the zone edges, see ``make_grid``); each piece
is split into equal panels, each with ``order`` Gauss-Lobatto nodes (its two ends and order - 2 inside;
exact for polynomials of degree 2 order - 3).  order = 3 is composite Simpson, the rule a held grid keeps
(``stz.GridSpec``'s default); the automatic grid uses higher orders (docs/solver.md).  Integrals from an
output radius to r_out are sums of whole panels, so phi and u at the output radii carry the rule's full order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

MAX_ORDER = 12


@dataclass(frozen=True)
class RadialGrid:
    r: np.ndarray          # (N,) nodes, r[0] = r_in, r[-1] = r_out
    w: np.ndarray          # (N,) quadrature weights for int_{r_in}^{r_out} f dr
    breaks: np.ndarray     # (B,) the cut radii (r_in, output radii, zone edges, r_out), sorted
    break_index: np.ndarray  # (B,) node index of each cut
    tail: np.ndarray       # (B, N) tail[b] @ f = int_{breaks[b]}^{r_out} f dr

    @property
    def n(self) -> int:
        return self.r.size


@lru_cache(maxsize=16)
def lobatto(order: int):
    """Gauss-Lobatto nodes and weights on [-1, 1] with ``order`` points (ends included)."""
    if not (isinstance(order, int) and 3 <= order <= MAX_ORDER):
        raise ValueError(f"order (nodes per panel) must be an integer in [3, {MAX_ORDER}], got {order!r}")
    leg = np.polynomial.legendre
    c = np.zeros(order)
    c[-1] = 1.0
    x = np.concatenate([[-1.0], np.sort(leg.legroots(leg.legder(c))), [1.0]])
    w = 2.0 / (order * (order - 1) * leg.legval(x, c) ** 2)
    return x, w


def _zone_density(r_in, r_out, r_f, width):
    """Zone edges and the interval density of each zone relative to a uniform grid."""
    span = r_out - r_in
    zone_edges = [r_in, r_out]
    if r_f is not None and r_in < r_f < r_out:
        zone_edges = [r_in, r_f] + ([r_f * (1 + width)] if 0 < width and r_f * (1 + width) < r_out else []) + [r_out]
    zone_edges = np.array(zone_edges)
    zl = np.diff(zone_edges)
    share = np.maximum(zl / span, 1.0 / 3.0) if zl.size > 1 else np.ones(1)
    share /= share.sum()
    return zone_edges, share * span / zl


def density_z(dens_z, zone_edges, lo, hi):
    """The zone density of the piece [lo, hi] (pieces never straddle a zone edge)."""
    return dens_z[min(int(np.searchsorted(zone_edges, 0.5 * (lo + hi))) - 1, dens_z.size - 1)]


def make_grid(r_in: float, r_out: float, radii, n_intervals: int, r_f: float | None = None,
              width: float = 0.0, order: int = 3, refine: int = 0) -> RadialGrid:
    """Gauss-Lobatto panel grid on [r_in, r_out] of about ``n_intervals`` node intervals with a node at
    every radius (order = 3: composite Simpson with n_intervals intervals).

    With ``r_f`` (the steady yield radius) the gap is split into three zones: the flowing band
    [r_in, r_f], the transition [r_f, r_f (1 + width)] where the stress is just below the flow stress, and
    the jammed rest.  Each zone gets at least a third of the intervals (more if it is longer), so that a
    narrow flowing band (large gamma lam) or a sharp rate function (large zeta) is resolved.  Every piece
    between cuts has at least one panel.  Radii must lie in [r_in, r_out] (checked by the caller).

    ``refine`` >= 1 (the automatic grid's ladder): every piece gets ``refine`` times the panels it would
    have as a Simpson grid of n_intervals intervals, each of ``order`` nodes, so that successive rungs
    refine every piece.
    """
    lobatto(order)   # checks order
    span = r_out - r_in
    zone_edges, dens_z = _zone_density(r_in, r_out, r_f, width)
    cuts = np.unique(np.concatenate([zone_edges, np.asarray(radii, dtype=float)]))
    cuts = cuts[(cuts >= r_in) & (cuts <= r_out)]
    nodes = [np.array([r_in])]
    piece_w = []
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        want = n_intervals * density_z(dens_z, zone_edges, lo, hi) * (hi - lo) / span
        q = order
        if refine >= 1:
            m = refine * max(1, int(math.ceil(want / 2.0 - 1e-9)))
        else:
            m = max(1, int(math.ceil(want / (q - 1) - 1e-9)))
        q1 = q - 1
        x_l, w_l = lobatto(q)
        edges = np.linspace(lo, hi, m + 1)
        half = 0.5 * np.diff(edges)
        mid = 0.5 * (edges[:-1] + edges[1:])
        x = (mid[:, None] + half[:, None] * x_l[None, 1:]).ravel()
        x[-1] = hi
        nodes.append(x)
        w = np.zeros(m * q1 + 1)
        for j in range(m):
            w[j * q1:(j + 1) * q1 + 1] += half[j] * w_l
        piece_w.append(w)
    r = np.concatenate(nodes)
    r[-1] = r_out
    n = r.size
    w = np.zeros(n)
    piece_rows = np.zeros((len(piece_w), n))
    start = 0
    ends = []
    for i, wk in enumerate(piece_w):
        b = start + wk.size - 1
        w[start:b + 1] += wk
        piece_rows[i, start:b + 1] = wk
        ends.append(b)
        start = b
    # tail[b] = sum of pieces at or beyond cut b
    tail = np.zeros((cuts.size, n))
    tail[:-1] = np.cumsum(piece_rows[::-1], axis=0)[::-1]
    return RadialGrid(r=r, w=w, breaks=cuts, break_index=np.array([0] + ends), tail=tail)

