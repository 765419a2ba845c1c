"""Rank layout over the annulus: grains per MPI rank for a ``processors`` grid and cut positions (pure).

LIGGGHTS splits the box into a Px x Py x 1 grid of rectangles (z is not split: the bed is thin) and each rank
owns the grains whose centre lies in its rectangle (lo <= x < hi). Over an annulus a Cartesian grid leaves the
rectangles inside r_in empty: on a 4x4 grid over the paper's cell the central 2x2 hold no grain and a quarter of
the ranks idle. This module predicts the grains (and ghost grains) per rank from the geometry alone:

- mobile grains: uniform in area over the ring their centres can reach, r_mobile_lo + d/2 .. r_mobile_hi - d/2
  (insert/pack with ``all_in yes`` fills that ring uniformly; the settled bed keeps the same plan-view density);
- glued grains: their exact positions (``deck.glued_layer``: n_phi per row, odd rows offset half a pitch).

LIGGGHTS 3.8 (LAMMPS of Nov 2013) has neither ``balance`` nor ``fix balance`` ("Unknown command", "Invalid fix
style"): its cuts are uniform over the box, so the lever it leaves is the grid shape, which :func:`choose_grid`
picks. :func:`balanced_cuts` gives the cut positions a ``balance shift``-style solver would move to (equal
marginal counts per slab), for an engine that has it.
"""
from __future__ import annotations

import math

import numpy as np

_NQ = 4000  # quadrature points per unit of a rectangle's x extent (midpoint rule on the chord length)


def box_xy(p: dict) -> tuple[float, float]:
    """The deck's box in x and y: [-r_out - d, r_out + d] (deck.render: one d of margin)."""
    half = p["geometry"]["r_out"] + p["d_mean"]
    return -half, half


def uniform_cuts(lo: float, hi: float, n: int) -> np.ndarray:
    """n + 1 equally spaced cut positions, as LIGGGHTS places them for a grid of n along one axis."""
    return lo + (hi - lo) * np.arange(n + 1) / n


def _disk_rect_area(radius: float, x0: float, x1: float, y0: float, y1: float) -> float:
    """Area of the disk r <= radius (centred at 0) inside the rectangle [x0, x1] x [y0, y1]."""
    a, b = max(x0, -radius), min(x1, radius)
    if b <= a or y1 <= y0:
        return 0.0
    n = max(64, int(_NQ * (b - a) / radius))
    x = a + (b - a) * (np.arange(n) + 0.5) / n
    h = np.sqrt(np.maximum(radius**2 - x**2, 0.0))
    chord = np.clip(np.minimum(h, y1) - np.maximum(-h, y0), 0.0, None)
    return float(chord.sum() * (b - a) / n)


def ring_rect_area(r_lo: float, r_hi: float, x0: float, x1: float, y0: float, y1: float) -> float:
    """Area of the ring r_lo <= r <= r_hi inside a rectangle."""
    # clipped: inside r_lo the two quadratures cancel only to round-off
    return max(0.0, _disk_rect_area(r_hi, x0, x1, y0, y1) - _disk_rect_area(r_lo, x0, x1, y0, y1))


def glued_positions(layer: dict) -> np.ndarray:
    """(n, 2) plan-view centres of a glued layer: the random layer's own angles (deck.random_layer), or the
    lattice's loop (phi = 2 pi (i + row/2 mod 1) / n_phi)."""
    if layer.get("model") == "random_glued_grains":
        phi = np.asarray(layer["phi"], float)
        return np.column_stack([layer["r"] * np.cos(phi), layer["r"] * np.sin(phi)])
    n_phi, n_rows = layer["n_phi"], layer["n_rows"]
    i = np.arange(n_phi * n_rows)
    row = i // n_phi
    phi = 2 * math.pi * ((i - n_phi * row) + 0.5 * (row % 2)) / n_phi
    return np.column_stack([layer["r"] * np.cos(phi), layer["r"] * np.sin(phi)])


def mobile_ring(p: dict) -> tuple[float, float]:
    """Radii between which mobile grain centres lie (a grain of mean size touching the glued layers)."""
    g = p["geometry"]
    return g["r_mobile_lo"] + p["d_mean"] / 2, g["r_mobile_hi"] - p["d_mean"] / 2


def _mobile_in_rects(p: dict, cx: np.ndarray, cy: np.ndarray, n_mobile: int | None, pad: float = 0.0) -> np.ndarray:
    """Expected mobile grains in each rectangle of the cuts, grown by `pad` on every side (clipped to the box),
    at the uniform density of the mobile ring: shape (len(cx) - 1, len(cy) - 1)."""
    n_mobile = p["n_mobile_target"] if n_mobile is None else n_mobile
    r_lo, r_hi = mobile_ring(p)
    density = n_mobile / (math.pi * (r_hi**2 - r_lo**2))
    out = np.zeros((len(cx) - 1, len(cy) - 1))
    for i in range(len(cx) - 1):
        for j in range(len(cy) - 1):
            x0, x1 = max(cx[i] - pad, cx[0]), min(cx[i + 1] + pad, cx[-1])
            y0, y1 = max(cy[j] - pad, cy[0]), min(cy[j + 1] + pad, cy[-1])
            out[i, j] = density * ring_rect_area(r_lo, r_hi, x0, x1, y0, y1)
    return out


def rank_counts(p: dict, cuts_x, cuts_y, n_mobile: int | None = None) -> np.ndarray:
    """Expected grains (mobile + glued) owned by each rank, shape (Px, Py), for cuts along x and y.

    p: ``deck.plan(scene)``; cuts_x, cuts_y: increasing cut positions including the box faces (m);
    n_mobile: mobile grains (default the plan's target). Rectangles own lo <= x < hi, like LIGGGHTS.
    """
    cx, cy = np.asarray(cuts_x, float), np.asarray(cuts_y, float)
    if cx.ndim != 1 or cy.ndim != 1 or len(cx) < 2 or len(cy) < 2 or np.any(np.diff(cx) <= 0) or \
            np.any(np.diff(cy) <= 0):
        raise ValueError(f"cuts must be increasing and include both box faces: x {cx.tolist()}, y {cy.tolist()}")
    out = _mobile_in_rects(p, cx, cy, n_mobile)
    glued = np.vstack([glued_positions(p["inner_layer"]), glued_positions(p["outer_layer"])])
    ix = np.clip(np.searchsorted(cx, glued[:, 0], side="right") - 1, 0, len(cx) - 2)
    iy = np.clip(np.searchsorted(cy, glued[:, 1], side="right") - 1, 0, len(cy) - 2)
    np.add.at(out, (ix, iy), 1.0)
    return out


def ghost_counts(p: dict, cuts_x, cuts_y, cutoff: float, n_mobile: int | None = None) -> np.ndarray:
    """Expected ghost grains per rank: grains within ``cutoff`` outside each rectangle (its halo), (Px, Py).

    Mobile grains only (the glued layers are a small share); the halo is clipped to the box.
    """
    cx, cy = np.asarray(cuts_x, float), np.asarray(cuts_y, float)
    return _mobile_in_rects(p, cx, cy, n_mobile, pad=cutoff) - _mobile_in_rects(p, cx, cy, n_mobile)


def imbalance(counts: np.ndarray) -> float:
    """max / mean of the grains per rank (1 = perfectly balanced; the run goes at the pace of the max)."""
    c = np.asarray(counts, float).ravel()
    return float(c.max() / c.mean())


def grids(ranks: int) -> list[tuple[int, int]]:
    """Every Px x Py = ranks (z is never split)."""
    return [(px, ranks // px) for px in range(1, ranks + 1) if ranks % px == 0]


def liggghts_default_grid(ranks: int, lx: float = 1.0, ly: float = 1.0) -> tuple[int, int]:
    """The grid ``processors * * 1`` picks: the least subdomain surface lx/Px + ly/Py, ties to the larger Px
    (measured with LIGGGHTS 3.8 on the square box: 4 ranks 2x2, 8 ranks 4x2, 16 ranks 4x4)."""
    best, best_surf = None, math.inf
    for px, py in grids(ranks):
        surf = lx / px + ly / py
        if surf <= best_surf + 1e-12:
            best, best_surf = (px, py), surf
    return best


def layout(p: dict, processors, n_mobile: int | None = None, cuts_x=None, cuts_y=None) -> dict:
    """Predicted grains per rank for a grid (uniform cuts unless given): counts, ghosts, imbalance."""
    px, py = int(processors[0]), int(processors[1])
    lo, hi = box_xy(p)
    cx = uniform_cuts(lo, hi, px) if cuts_x is None else np.asarray(cuts_x, float)
    cy = uniform_cuts(lo, hi, py) if cuts_y is None else np.asarray(cuts_y, float)
    counts = rank_counts(p, cx, cy, n_mobile)
    cutoff = p["d_max"] + p["skin"]   # neighbour cutoff of granular pairs: largest contact distance + skin
    ghosts = ghost_counts(p, cx, cy, cutoff, n_mobile)
    busiest = np.unravel_index(np.argmax(counts), counts.shape)
    return {"processors": [px, py, 1], "cuts_x": cx.tolist(), "cuts_y": cy.tolist(), "counts": counts,
            "ghosts": ghosts, "max": float(counts.max()), "min": float(counts.min()),
            "mean": float(counts.mean()), "imbalance": imbalance(counts),
            "idle_ranks": int(np.sum(counts < 0.5)), "ghosts_of_busiest": float(ghosts[busiest])}


def choose_grid(p: dict, ranks: int, n_mobile: int | None = None) -> dict:
    """The Px x Py grid (uniform cuts, all LIGGGHTS 3.8 allows) whose busiest rank holds the fewest grains
    plus ghosts; ties go to the squarer grid (less cut surface). Returns :func:`layout` of that grid."""
    if ranks < 1:
        raise ValueError(f"ranks = {ranks} must be >= 1")
    best, best_key = None, None
    for px, py in grids(ranks):
        lay = layout(p, (px, py), n_mobile)
        key = (round(lay["max"] + lay["ghosts_of_busiest"], 6), abs(math.log(px / py)), -px)
        if best_key is None or key < best_key:
            best, best_key = lay, key
    return best


def balanced_cuts(p: dict, processors, n_mobile: int | None = None, iterations: int = 60) -> tuple:
    """Cut positions with equal grains per slab along x and along y (what ``balance shift xy`` converges to
    in a LAMMPS that has it; cuts stay global per axis, so the cells of the grid are not equal)."""
    px, py = int(processors[0]), int(processors[1])
    lo, hi = box_xy(p)

    def axis_cuts(n: int) -> np.ndarray:
        total = rank_counts(p, [lo, hi], [lo, hi], n_mobile).sum()
        cuts = [lo]
        for k in range(1, n):
            a, b = cuts[-1], hi
            for _ in range(iterations):   # bisection on the slab count below the cut
                m = 0.5 * (a + b)
                if rank_counts(p, [lo, m, hi], [lo, hi], n_mobile)[0, 0] < total * k / n:
                    a = m
                else:
                    b = m
            cuts.append(0.5 * (a + b))
        cuts.append(hi)
        return np.array(cuts)

    return axis_cuts(px), axis_cuts(py)   # the cell is symmetric under x <-> y
