"""Love-Weber contact stress per ring, compression-positive (docs/contracts.md, docs/stress.md).

sigma_ab = (1/V) sum_c f_a l_b, f the force on atom 1 from atom 2 and l = x1 - x2, in the cylindrical basis
(symmetric part). Repulsive contacts give a positive pressure; sigma_rt has the sign of the drive in steady
shear, like s_in.

Binning (docs/stress.md): with the atoms' positions (``x1``) each contact's branch segment x2 -> x1 is cut at
the ring edges and each piece adds f (x) l times its length fraction to the ring it lies in, in the basis at
the piece's midpoint; the pieces outside the rings (the glued grains' halves, inside the wall layers) are
dropped. This is the volume integral of the bar model's stress field, so the depth-integrated sigma_rtheta of
every ring carries the whole wall torque (``torque_closure``), ring 1 and ring 6 included. Without ``x1`` the
whole contact goes to the ring of its contact point (the old rule: a contact with a glued grain whose point
lies in the wall layer is lost).

The wall term (plate, lid): a grain i touching a flat wall at height z_w with the wall's force f_z on it adds
f_z (z_i - z_w) to V sigma_zz (``wall_sigma_zz``), the Love term of a contact whose second body is the wall.

The paper's eq. 15 posits sigma_rtheta = sigma_in r_in / r (1/r), while torque balance on a cylinder of
radius r in steady state gives T = 2 pi r^2 h sigma_rtheta (1/r^2): ``torque_balance_sigma_rt`` gives the
latter so a table can test which the DEM follows.
"""
from __future__ import annotations

import numpy as np

from compare.geometry import COMPONENTS, Rings, radial_cos_sin
from compare.observables._rings import ring_count, ring_sum

__all__ = ["branch_pieces", "flatness", "power_exponent", "ring_stress", "ring_torque_from_stress",
           "slice_ring_stress", "torque_balance_sigma_rt", "torque_closure", "wall_sigma_zz"]


def branch_pieces(x2, l, edges, center=(0.0, 0.0), z_edges=None):
    """Cut each segment x2 + s l (0 <= s <= 1) where its distance from the axis crosses a ring edge (and, given
    z_edges, where its height crosses a slice edge).

    Returns (contact index, s_lo, s_hi) of every piece, (k,) each; a segment crossing no edge is one piece.
    The distance r(s)^2 = a s^2 + b s + c is quadratic in s: two roots per edge at most; z(s) is linear."""
    x2, l = np.asarray(x2, float), np.asarray(l, float)
    px, py = x2[:, 0] - center[0], x2[:, 1] - center[1]
    qx, qy = l[:, 0], l[:, 1]
    a, b, c = qx * qx + qy * qy, 2 * (px * qx + py * qy), px * px + py * py
    e2 = np.asarray(edges, float)[None, :] ** 2
    disc = b[:, None] ** 2 - 4 * a[:, None] * (c[:, None] - e2)
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(disc)
        cuts = [(-b[:, None] - sq) / (2 * a[:, None]), (-b[:, None] + sq) / (2 * a[:, None])]
        if z_edges is not None:
            cuts.append((np.asarray(z_edges, float)[None, :] - x2[:, 2:3]) / l[:, 2:3])
    roots = np.concatenate(cuts, 1)
    roots[~((roots > 0) & (roots < 1))] = np.nan                 # NaN: no crossing (also a = 0, disc < 0)
    n = len(x2)
    s = np.sort(np.concatenate([np.zeros((n, 1)), roots, np.ones((n, 1))], 1), axis=1)   # NaN sorts last
    s_lo, s_hi = s[:, :-1], s[:, 1:]
    ok = np.isfinite(s_lo) & np.isfinite(s_hi) & (s_hi > s_lo)
    idx = np.broadcast_to(np.arange(n)[:, None], s_lo.shape)
    return idx[ok], s_lo[ok], s_hi[ok]


def _cyl(v, c, s):
    return {"r": c * v[:, 0] + s * v[:, 1], "t": -s * v[:, 0] + c * v[:, 1], "z": v[:, 2]}


def ring_stress(f, l, cp, rings: Rings, height: float, center=(0.0, 0.0), x1=None):
    """Per ring: ({rr, rt, tt, zz, rz, tz} -> (n,), pressure (n,), volume (n,), n_contacts (n,)).

    x1: position of atom 1 of each contact: split each branch segment between the rings (module docstring);
    None: bin whole contacts by their contact point ``cp``. n_contacts counts the contacts with a piece in the
    ring. volume = ring area x height (m^3); stress in Pa. NaN components where a ring has no contacts.
    """
    if not height > 0:
        raise ValueError(f"the granular bed height must be positive, got {height}")
    if x1 is not None:
        sig, p, vol, cnt = slice_ring_stress(f, l, x1, rings, None, center, height)
        return {k: v[0] for k, v in sig.items()}, p[0], vol[0], cnt[0]
    f = np.asarray(f, dtype=float)
    l = np.asarray(l, dtype=float)
    cp = np.asarray(cp, dtype=float)
    r, c, s = radial_cos_sin(cp[:, 0], cp[:, 1], center)
    ring = rings.assign(r)
    fc, lc = _cyl(f, c, s), _cyl(l, c, s)
    volume = rings.area() * height
    count = ring_count(ring, rings.n)
    sig = {}
    for k in COMPONENTS:
        a, b = k
        s = ring_sum(ring, 0.5 * (fc[a] * lc[b] + fc[b] * lc[a]), rings.n) / volume
        sig[k] = np.where(count > 0, s, np.nan)
    pressure = (sig["rr"] + sig["tt"] + sig["zz"]) / 3.0
    return sig, pressure, volume, count


def slice_ring_stress(f, l, x1, rings: Rings, z_edges, center=(0.0, 0.0), height: float | None = None):
    """Love-Weber stress per (depth slice, ring), each branch segment split at the ring edges and the slice
    edges z_edges (m, increasing); z_edges None: one slice of ``height`` (the ring stress). Returns
    ({component -> (n_slices, n_rings)}, pressure, volume = ring area x slice height, n_contacts), like
    ``ring_stress``. Pieces outside the rings or the slices are dropped."""
    f, l, x1 = (np.asarray(a, dtype=float) for a in (f, l, x1))
    x2 = x1 - l
    if z_edges is None:
        dz, n_sl = np.array([height], float), 1
    else:
        z_edges = np.asarray(z_edges, float)
        if z_edges.ndim != 1 or z_edges.size < 2 or not np.all(np.diff(z_edges) > 0):
            raise ValueError(f"slice edges must be at least two increasing heights, got {z_edges.tolist()}")
        dz, n_sl = np.diff(z_edges), z_edges.size - 1
    idx, s_lo, s_hi = branch_pieces(x2, l, rings.edges, center, z_edges)
    pos = x2[idx] + (0.5 * (s_lo + s_hi))[:, None] * l[idx]      # the piece's midpoint carries its basis
    r, c, s = radial_cos_sin(pos[:, 0], pos[:, 1], center)
    ring = rings.assign(r)
    if z_edges is None:
        sl = np.zeros(len(idx), np.int64)
    else:
        sl = np.searchsorted(z_edges, pos[:, 2], side="right") - 1
        sl[(sl >= n_sl) | (pos[:, 2] < z_edges[0])] = -1
    cell = np.where((ring >= 0) & (sl >= 0), sl * rings.n + ring, -1)
    n_cells = n_sl * rings.n
    inside = cell >= 0
    pairs = np.unique(np.stack([idx[inside], cell[inside]]), axis=1) if inside.any() else np.zeros((2, 0), int)
    count = ring_count(pairs[1], n_cells).reshape(n_sl, rings.n)
    volume = dz[:, None] * rings.area()[None, :]
    fc, lc = _cyl(f[idx], c, s), _cyl(l[idx], c, s)
    w = s_hi - s_lo
    sig = {}
    for k in COMPONENTS:
        a, b = k
        tot = ring_sum(cell, 0.5 * (fc[a] * lc[b] + fc[b] * lc[a]) * w, n_cells).reshape(n_sl, rings.n)
        sig[k] = np.where(count > 0, tot / volume, np.nan)
    return sig, (sig["rr"] + sig["tt"] + sig["zz"]) / 3.0, volume, count


def power_exponent(r, sigma) -> tuple[float, float]:
    """k and its standard error of sigma = A r^-k, least squares in log-log over the values > 0 (the same
    fit ``compare.models.stress_law.power_law_fit`` reports); NaN with fewer than 3 such values."""
    r, sigma = np.asarray(r, float), np.asarray(sigma, float)
    ok = np.isfinite(sigma) & (sigma > 0)
    if ok.sum() < 3:
        return float("nan"), float("nan")
    X = np.vstack([np.ones(int(ok.sum())), np.log(r[ok])]).T
    y = np.log(sigma[ok])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ coef
    cov = np.linalg.inv(X.T @ X) * (resid @ resid) / max(int(ok.sum()) - 2, 1)
    return float(-coef[1]), float(np.sqrt(cov[1, 1]))


def flatness(values) -> float:
    """Largest |v / mean(v) - 1| over the finite values: a P(z) is flat within 10 % when this is <= 0.1."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not v.size or not np.mean(v):
        return float("nan")
    return float(np.max(np.abs(v / np.mean(v) - 1)))


def wall_sigma_zz(fz, x, z_wall, rings: Rings, height: float, center=(0.0, 0.0)):
    """Wall term of sigma_zz per ring: (1/V) sum_i f_z,i (z_i - z_wall) over the grains i (binned by the radius
    of their centre) with the wall's z force f_z,i on them (N, e.g. the dump's f_plate_z). Compression-positive:
    a plate under the bed pushes up (f_z > 0, z_i > z_wall), a lid pushes down (f_z < 0, z_i < z_wall)."""
    if not height > 0:
        raise ValueError(f"the granular bed height must be positive, got {height}")
    x = np.asarray(x, dtype=float)
    fz = np.asarray(fz, dtype=float)
    r, _, _ = radial_cos_sin(x[:, 0], x[:, 1], center)
    ring = rings.assign(r)
    return ring_sum(ring, fz * (x[:, 2] - z_wall), rings.n) / (rings.area() * height)


def ring_torque_from_stress(sigma_rt, rings: Rings, height: float):
    """The torque a ring's mean sigma_rtheta carries if sigma_rtheta = T / (2 pi r^2 h) inside it (torque
    balance): the ring mean is T ln(r_hi / r_lo) / V, so T = sigma_rt V / ln(r_hi / r_lo) (N m)."""
    return np.asarray(sigma_rt, float) * rings.area() * height / np.log(rings.r_hi / rings.r_lo)


def torque_closure(sigma_rt, torque: float, rings: Rings, height: float):
    """Per ring: the torque its depth-integrated sigma_rtheta carries over the wall torque (1 = closes)."""
    return ring_torque_from_stress(sigma_rt, rings, height) / torque


def torque_balance_sigma_rt(torque: float, r, height: float):
    """sigma_rtheta(r) = T / (2 pi r^2 h) that carries the drive torque T through radius r."""
    return torque / (2 * np.pi * np.asarray(r, dtype=float) ** 2 * height)
