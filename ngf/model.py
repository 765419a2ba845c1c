"""NGF material parameters, the Couette cell, the stress in it, and the local pieces of the model.

References (cited by short name in this package):
  KK12: K. Kamrin and G. Koval, "Nonlocal constitutive relation for steady granular flow",
        Phys. Rev. Lett. 108, 178301 (2012).
  HK13: D. L. Henann and K. Kamrin, "A predictive, size-dependent continuum model for dense granular
        flows", PNAS 110, 6730 (2013).
  KH15: K. Kamrin and D. L. Henann, "Nonlocal modeling of granular flows down inclines",
        Soft Matter 11, 179 (2015) -- the dynamical (time-dependent) form of the fluidity equation.

Conventions: mu = |tau|/p with tau the shear stress sigma_rtheta (signed, positive for positive drive) and p
the pressure; the shear rate gamma_dot is the engineering rate |r d omega/dr| (twice the tensorial D_rtheta),
which is the equivalent plastic shear rate sqrt(2 D0:D0) of HK13 in a simple shear.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# HK13's calibration for glass beads: mu_s, b, A (dimensionless).
GLASS_BEADS = {"mu_s": 0.3819, "b": 0.9377, "A": 0.48}


class SolverError(RuntimeError):
    """The NGF equations could not be solved to the requested accuracy (never a silent wrong answer).
    stz.SolverError is its twin in the STZ package (the two packages do not import each other)."""


def _positive(name: str, value) -> float:
    """value as a float, finite and > 0; ValueError naming `name` otherwise (NaN and inf included).  The same
    rule as stz.model._positive (tested in tests/ngf/test_ngf_model.py and tests/stz/test_cli.py)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{name} must be > 0 and finite, got {value!r}")
    return v


@dataclass(frozen=True)
class Params:
    """NGF parameters: the material's mu_s, b, A (KK12, HK13) and the grains' d (m) and rho (kg/m^3).

    mu_s: static friction coefficient, the local yield value of mu = tau/p.
    b: slope of the local inertial rheology mu = mu_s + b I, I = gamma_dot d / sqrt(p/rho).
    A: nonlocal amplitude, xi = A d / sqrt(|mu - mu_s|).
    d: mean grain diameter (m); rho: grain material density (kg/m^3, rho_s of the papers).
    """

    mu_s: float = GLASS_BEADS["mu_s"]
    b: float = GLASS_BEADS["b"]
    A: float = GLASS_BEADS["A"]
    d: float = 1e-3
    rho: float = 2500.0

    def __post_init__(self):
        for name in ("mu_s", "b", "A", "d", "rho"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))


@dataclass(frozen=True)
class Cell:
    """Couette cell: inner and outer radii (m) of the region the model describes (the mobile grains)."""

    r_in: float
    r_out: float

    def __post_init__(self):
        r_in = _positive("r_in", self.r_in)
        r_out = _positive("r_out", self.r_out)
        if not r_out > r_in:
            raise ValueError(f"r_out must be > r_in (got r_in={r_in!r}, r_out={r_out!r})")
        object.__setattr__(self, "r_in", r_in)
        object.__setattr__(self, "r_out", r_out)


def torque_balance(cell: Cell, tau_in: float, r) -> np.ndarray:
    """Shear stress tau(r) = tau_in (r_in/r)^2 (signed, Pa): the steady torque balance of the cell."""
    r = np.asarray(r, dtype=float)
    return float(tau_in) * (cell.r_in / r) ** 2


def on_grid(r, value, what: str) -> np.ndarray:
    """A stress field on the grid r: a number (uniform) or a table (r_tab, v_tab) interpolated linearly in r,
    held at its end values outside the table (ring tables do not reach the walls)."""
    r = np.asarray(r, dtype=float)
    if np.isscalar(value) or np.ndim(value) == 0:
        v = np.full(r.shape, float(value))
    else:
        try:
            r_tab, v_tab = (np.asarray(a, dtype=float) for a in value)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be a number or a pair (r, values) of equal-length arrays") from None
        if r_tab.shape != v_tab.shape or r_tab.ndim != 1 or r_tab.size < 1:
            raise ValueError(f"{what}: r and values must be 1-d arrays of equal length, got {r_tab.shape} "
                             f"and {v_tab.shape}")
        if not (np.all(np.isfinite(r_tab)) and np.all(np.isfinite(v_tab))):
            raise ValueError(f"{what}: the table contains NaN or inf")
        order = np.argsort(r_tab)
        v = np.interp(r, r_tab[order], v_tab[order])
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{what} is not finite")
    return v


def g_loc(mu, p, prm: Params):
    """Local fluidity, KK12 / HK13: sqrt(p/(rho d^2)) (mu - mu_s)/(b mu) for mu > mu_s, else 0 (1/s).

    It is gamma_dot/mu of the local inertial rheology mu = mu_s + b I, so mu g_loc is the local shear rate."""
    mu = np.asarray(mu, dtype=float)
    p = np.asarray(p, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        val = np.sqrt(p / (prm.rho * prm.d**2)) * (mu - prm.mu_s) / (prm.b * mu)
    return np.where(mu > prm.mu_s, val, 0.0)


def xi(mu, prm: Params):
    """Cooperativity length xi = A d / sqrt(|mu - mu_s|) (m); inf at mu = mu_s."""
    with np.errstate(divide="ignore"):
        return prm.A * prm.d / np.sqrt(np.abs(np.asarray(mu, dtype=float) - prm.mu_s))


def inertial_time(p, prm: Params):
    """t_0 = d sqrt(rho/p) (s): the only time scale of the rheology, the time scale of the dynamical form."""
    return prm.d * np.sqrt(prm.rho / np.asarray(p, dtype=float))
