"""First estimates of the STZ parameters from steady states (the paper's section IV, automated).

Pure functions on arrays. The order follows the paper: r_f from the steady ring velocity profile, lambda
from the saturated strain outside r_f after reversal (eq. 21 with m0 = -1), gamma for a given zeta from the
steady strain rate inside r_f (eq. 22). Radii in metres; angular velocities in units of the wall's.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

import stz
from stz.steady import eps_inf, omega_profile, s_in_of_r_f, stress_shape


def law_params(stress_law: str = "1/r", k: float | None = None) -> stz.Params:
    """An stz.Params that carries only a stress law (the estimates use nothing else of it)."""
    return stz.Params(stress_law=stress_law, k=k)


def stress_profile(r, r_f: float, cell: stz.CouetteCell, p: stz.Params) -> np.ndarray:
    """Local stress s(r) in units of s_f in steady flow, s = 1 at r_f: s_in g(r) with s_in g(r_f) = 1 (eq. 15
    generalised; stz.steady holds g)."""
    return s_in_of_r_f(r_f, p, cell) * stress_shape(np.asarray(r, float), p, cell)


def steady_omega_profile(r, r_f, zeta, cell: stz.CouetteCell, p: stz.Params):
    """Steady ring angular velocity omega(r)/omega_wall of the STZ model for yield radius r_f and zeta, and
    the lambda*gamma it implies (eq. 22 integrated across the gap: stz.steady.omega_profile)."""
    return omega_profile(np.asarray(r, float), r_f, dataclasses.replace(p, zeta=zeta), cell)


@dataclass(frozen=True)
class SteadyFit:
    zeta: float
    r_f: float
    lam_gamma: float
    rms: float


def fit_steady_profile(r_ring, omega_norm, cell: stz.CouetteCell, zeta, p: stz.Params) -> SteadyFit:
    """Fit r_f (for a given zeta) to a steady ring angular-velocity profile (units of the wall's)."""
    r_ring = np.asarray(r_ring, float)
    omega_norm = np.asarray(omega_norm, float)
    ok = np.isfinite(omega_norm)
    if ok.sum() < 2:
        raise ValueError("steady profile: fewer than two rings with a finite angular velocity")

    def cost(r_f):
        w, _ = steady_omega_profile(r_ring[ok], r_f, zeta, cell, p)
        return float(np.mean((w - omega_norm[ok]) ** 2))

    res = minimize_scalar(cost, bounds=(cell.r_in * (1 + 1e-6), cell.r_out * 1.5), method="bounded",
                          options={"xatol": 1e-7 * cell.r_in})
    _, lg = steady_omega_profile(r_ring[:1], res.x, zeta, cell, p)
    return SteadyFit(zeta=float(zeta), r_f=float(res.x), lam_gamma=float(lg), rms=float(np.sqrt(res.fun)))


def saturated_strain(r, r_f, cell: stz.CouetteCell, p: stz.Params, lam=1.0, m0=-1.0):
    """Eq. 21 (stz.steady.eps_inf) at the steady stress profile: the strain after a long time at s < 1; zero
    where s >= 1 (inside r_f the strain does not saturate). With the 1/r law and m0 = -1 this is the paper's
    lambda (r/r_f) ln((r + r_f)/(r - r_f))."""
    s = stress_profile(r, r_f, cell, p)
    return np.where(s < 1.0, eps_inf(np.minimum(s, 1.0 - 1e-12), m0, lam), 0.0)


def lambda_from_reversal(r_ring, phi_after, r_f, cell: stz.CouetteCell, p: stz.Params) -> float:
    """Lambda from ring rotations saturated after a reversal, for the rings outside r_f (eq. 21, m0 = -1).

    The ring rotation is phi(r) = int_r^r_out 2 eps(r')/r' dr', linear in lambda: a one-parameter linear fit.
    """
    r_ring = np.asarray(r_ring, float)
    phi_after = np.asarray(phi_after, float)
    use = (r_ring > r_f) & np.isfinite(phi_after)
    if not use.any():
        raise ValueError(f"lambda estimate: no ring outside r_f = {r_f:.4g} m; cannot use eq. 21")
    basis = np.empty(use.sum())
    for k, r0 in enumerate(r_ring[use]):
        rq = np.linspace(r0, cell.r_out, 801)
        basis[k] = np.trapezoid(2.0 * saturated_strain(rq, r_f, cell, p, 1.0, -1.0) / rq, rq)
    lam = float(basis @ phi_after[use] / (basis @ basis))
    return lam
