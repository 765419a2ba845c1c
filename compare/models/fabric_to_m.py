"""Map the contact fabric onto the STZ orientation variable m.

m_DEM(r, t) = a_rt(r, t) / a*, with a_rt the r-theta component of the fabric deviator (F - I/3: off-diagonal,
so a_rt = F_rt) and a* one scale per grain size. In the STZ model m = sign(s) where the material is jammed and
m = 1/s where it flows (the two steady states below eq. 14), so the steady profile of m is known once r_f is:
a* is the least-squares scale between the steady fabric profile and that m profile. Pure functions.
"""
from __future__ import annotations

import numpy as np

from compare.models.estimates import stress_profile


def m_steady(r, r_f, drive: int, cell, p) -> np.ndarray:
    """STZ steady-state m(r): 1/s inside r_f (flowing), sign(s) outside (jammed), with the drive's sign; the
    stress law is p's (stz.Params) in cell (stz.CouetteCell)."""
    s = stress_profile(r, r_f, cell, p)
    return drive * np.where(s > 1.0, 1.0 / s, 1.0)


def a_star_from_steady(a_rt_steady, m_ref) -> float:
    """Scale a* such that a_rt ~ a* m in steady shear (least squares over rings).

    m_ref is the reference m per ring: the ideal steady profile `m_steady`, or the fitted model's m at the
    same frames (in a jammed region the model's m stays where the preparation left it, not at sign(s)).
    """
    a = np.asarray(a_rt_steady, float)
    m = np.asarray(m_ref, float)
    ok = np.isfinite(a) & np.isfinite(m)
    if not ok.any():
        raise ValueError("no ring with a finite fabric in steady state")
    return float(a[ok] @ m[ok] / (m[ok] @ m[ok]))


def a_star_from_transient(a_rt, m_stz) -> float:
    """Scale a* minimising sum (a_rt / a* - m_stz)^2 over all rings and frames (linear in 1/a*)."""
    a = np.asarray(a_rt, float).ravel()
    m = np.asarray(m_stz, float).ravel()
    ok = np.isfinite(a) & np.isfinite(m)
    return float((a[ok] @ a[ok]) / (a[ok] @ m[ok]))


def m_dem(a_rt, a_star: float) -> np.ndarray:
    return np.asarray(a_rt, float) / a_star
