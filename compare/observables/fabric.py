"""Contact fabric per ring: F = <n (x) n> in cylindrical components at the contact point.

n is the unit contact normal, along the branch vector l = x1 - x2 (spheres). A contact belongs to the
ring holding its contact point (``contactPoint`` columns, else the branch midpoint). Components use the
basis (e_r, e_theta, e_z) at that point. The deviator a = F - I/3 (trace F = 1) gives the r-theta
anisotropy a_rt that maps to the STZ tensor m (m_DEM = a_rt / a*, see docs/contracts.md; the STZ's
m of eqs. 1-2 and 17-20), its norm and the principal angle in the r-theta plane.
"""
from __future__ import annotations

import numpy as np

from compare.geometry import COMPONENTS, Rings, radial_cos_sin
from compare.observables._rings import ring_count, ring_sum, safe_div

__all__ = [
    "branch_vectors",
    "contact_points",
    "contacts_touching",
    "coordination_number",
    "fabric_deviator",
    "normal_force",
    "strong_mask",
]


def branch_vectors(x1, x2, box=None, periodic_axes=(False, False, False)) -> np.ndarray:
    """l = x1 - x2 (N, 3), by minimum image along periodic axes (dumped positions are wrapped)."""
    l = np.asarray(x1, dtype=float) - np.asarray(x2, dtype=float)
    if box is not None and any(periodic_axes):
        box = np.asarray(box, dtype=float)
        for a in range(3):
            if periodic_axes[a]:
                L = box[a, 1] - box[a, 0]
                l[:, a] -= L * np.round(l[:, a] / L)
    return l


def contact_points(x1, x2, cp=None, l=None) -> np.ndarray:
    """The dumped contact points, else the branch midpoints x2 + l/2."""
    if cp is not None:
        return np.asarray(cp, dtype=float)
    x2 = np.asarray(x2, dtype=float)
    l = np.asarray(x1, dtype=float) - x2 if l is None else l
    return x2 + 0.5 * l


def contacts_touching(id1, id2, ids) -> np.ndarray:
    """Mask of the contacts with either atom in ``ids`` (e.g. the glued wall grains, whose contacts carry the
    wall's imposed rotation rather than the packing's fabric). Ids must be integer-valued (local dumps write
    them as floats)."""
    pair = [np.asarray(a, dtype=float) for a in (id1, id2)]
    if pair[0].shape != pair[1].shape:
        raise ValueError(f"contacts_touching: id1 has shape {pair[0].shape}, id2 {pair[1].shape}")
    for name, a in zip(("id1", "id2"), pair):
        if a.size and not np.array_equal(a, np.rint(a)):
            raise ValueError(f"contacts_touching: {name} holds non-integer atom ids (e.g. {a[a != np.rint(a)][0]!r}); "
                             "the dump's id columns are wrong or printed with too few digits")
    ids = np.asarray(ids, dtype=np.int64).ravel()
    return np.isin(pair[0].astype(np.int64), ids) | np.isin(pair[1].astype(np.int64), ids)


def normal_force(f, l) -> np.ndarray:
    """Normal force f . n (positive when repulsive), n = l / |l|. The Hertz model's viscous damping makes
    it negative on some separating contacts; force-weighted fabric clips those to zero weight."""
    l = np.asarray(l, dtype=float)
    return np.einsum("ij,ij->i", np.asarray(f, dtype=float), l) / np.linalg.norm(l, axis=1)


def strong_mask(fn) -> np.ndarray:
    """Strong network: contacts with normal force above the mean over all contacts of the frame."""
    fn = np.asarray(fn, dtype=float)
    return fn > fn.mean() if fn.size else np.zeros(0, bool)


def contact_products(l, cp, rings: Rings, center=(0.0, 0.0)):
    """The per-contact pieces of the fabric, computed once per frame and shared by its variants:
    ({rr, rt, ...} -> n_a n_b in the cylindrical basis at the contact point, ring index of the point)."""
    l = np.asarray(l, dtype=float)
    cp = np.asarray(cp, dtype=float)
    norm = np.linalg.norm(l, axis=1)
    if (norm == 0).any():
        raise ValueError(f"{int((norm == 0).sum())} contacts have coincident centres (zero branch vector)")
    r, c, s = radial_cos_sin(cp[:, 0], cp[:, 1], center)
    nx, ny, nz = l[:, 0] / norm, l[:, 1] / norm, l[:, 2] / norm
    comp = {"r": c * nx + s * ny, "t": -s * nx + c * ny, "z": nz}
    return {k: comp[k[0]] * comp[k[1]] for k in COMPONENTS}, rings.assign(r)


def fabric_from_products(prod: dict, ring, n_rings: int, weights=None, mask=None):
    """Fabric per ring from `contact_products`: {rr, rt, tt, zz, rz, tz} -> (n_rings,) arrays and the contact
    count per ring.

    F_ab = sum_c w_c n_a n_b / sum_c w_c over the contacts c whose point is in the ring; w = 1 (number-
    weighted) or e.g. the normal force (force-weighted; negative weights count as zero, so F stays a
    fabric with trace 1); mask keeps a subset (the strong network). NaN where a ring has no contacts (or zero
    total weight). The products are computed once per frame and weighted several ways (compare.runs.tables).
    """
    if mask is not None:
        ring = np.where(np.asarray(mask), ring, -1)
    w = None if weights is None else np.clip(np.asarray(weights, dtype=float), 0.0, None)
    wsum = ring_count(ring, n_rings).astype(float) if w is None else ring_sum(ring, w, n_rings)
    F = {k: safe_div(ring_sum(ring, v if w is None else w * v, n_rings), wsum) for k, v in prod.items()}
    return F, ring_count(ring, n_rings)


def fabric_deviator(F: dict):
    """(a_rt, a_norm, a_angle) of the deviator a = F - I tr(F)/3.

    a_norm = sqrt(a : a); a_angle is the direction of the major principal axis of the r-theta block,
    measured from e_r towards e_theta, in (-pi/2, pi/2].
    """
    tr = F["rr"] + F["tt"] + F["zz"]
    a = {k: F[k] - (tr / 3 if k in ("rr", "tt", "zz") else 0.0) for k in COMPONENTS}
    a_norm = np.sqrt(a["rr"] ** 2 + a["tt"] ** 2 + a["zz"] ** 2
                     + 2 * (a["rt"] ** 2 + a["rz"] ** 2 + a["tz"] ** 2))
    a_angle = 0.5 * np.arctan2(2 * F["rt"], F["rr"] - F["tt"])
    return a["rt"], a_norm, a_angle


def coordination_number(n_contacts, n_grains):
    """Z = 2 N_contacts / N_grains per ring (NaN for a ring without grains)."""
    return safe_div(2.0 * np.asarray(n_contacts, dtype=float), n_grains)
