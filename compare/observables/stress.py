"""Love-Weber contact stress per ring, compression-positive (docs/contracts.md).

sigma_ab = (1/V) sum_c f_a l_b over the contacts whose point lies in the ring, f the force on atom 1 from
atom 2 and l = x1 - x2, in the cylindrical basis at the contact point (symmetric part). Repulsive contacts
give a positive pressure; sigma_rt has the sign of the drive in steady shear, like s_in.

The paper's eq. 15 posits sigma_rtheta = sigma_in r_in / r (1/r), while torque balance on a cylinder of
radius r in steady state gives T = 2 pi r^2 h sigma_rtheta (1/r^2): ``torque_balance_sigma_rt`` gives the
latter so a table can test which the DEM follows.
"""
from __future__ import annotations

import numpy as np

from compare.geometry import COMPONENTS, Rings, radial_cos_sin
from compare.observables._rings import ring_count, ring_sum

__all__ = ["ring_stress", "torque_balance_sigma_rt"]


def ring_stress(f, l, cp, rings: Rings, height: float, center=(0.0, 0.0)):
    """Per ring: ({rr, rt, tt, zz, rz, tz} -> (n,), pressure (n,), volume (n,), n_contacts (n,)).

    volume = ring area x height (m^3); stress in Pa. NaN components where a ring has no contacts.
    """
    if not height > 0:
        raise ValueError(f"the granular bed height must be positive, got {height}")
    f = np.asarray(f, dtype=float)
    l = np.asarray(l, dtype=float)
    cp = np.asarray(cp, dtype=float)
    r, c, s = radial_cos_sin(cp[:, 0], cp[:, 1], center)     # one basis per contact, for f and l
    ring = rings.assign(r)
    fc = {"r": c * f[:, 0] + s * f[:, 1], "t": -s * f[:, 0] + c * f[:, 1], "z": f[:, 2]}
    lc = {"r": c * l[:, 0] + s * l[:, 1], "t": -s * l[:, 0] + c * l[:, 1], "z": l[:, 2]}
    volume = rings.area() * height
    count = ring_count(ring, rings.n)
    sig = {}
    for k in COMPONENTS:
        a, b = k
        s = ring_sum(ring, 0.5 * (fc[a] * lc[b] + fc[b] * lc[a]), rings.n) / volume
        sig[k] = np.where(count > 0, s, np.nan)
    pressure = (sig["rr"] + sig["tt"] + sig["zz"]) / 3.0
    return sig, pressure, volume, count


def torque_balance_sigma_rt(torque: float, r, height: float):
    """sigma_rtheta(r) = T / (2 pi r^2 h) that carries the drive torque T through radius r."""
    return torque / (2 * np.pi * np.asarray(r, dtype=float) ** 2 * height)
