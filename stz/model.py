"""Model parameters, the Couette cell, and the solver's error type."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .rate import FORMS

STRESS_LAWS = ("1/r", "1/r2")


class SolverError(RuntimeError):
    """Raised when a case cannot be integrated to the requested accuracy (never a silent wrong answer)."""


def _positive(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not v > 0 or math.isnan(v):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


@dataclass(frozen=True)
class Params:
    """STZ parameters of the paper (section IV).

    zeta: how sharply plastic activity is suppressed below the flow stress (eq. 12); np.inf is the sharp limit.
    gamma: STZ activation per radian of inner-cylinder rotation (eq. 19).
    lam: strain scale of the m dynamics, lambda (eqs. 19-21).
    mu_over_sf: shear modulus over flow stress, mu/s_f (eq. 16).
    stress_law: "1/r" (eq. 15, s = s_in r_in/r) or "1/r2" (torque balance, s = s_in (r_in/r)^2).
    rate_form: "paper" (eq. 12) or "exact" (the gamma integral eq. 12 approximates).
    """

    zeta: float = 100.0
    gamma: float = 18000.0
    lam: float = 0.04
    mu_over_sf: float = 100.0
    stress_law: str = "1/r"
    rate_form: str = "paper"

    def __post_init__(self):
        for name in ("zeta", "gamma", "lam", "mu_over_sf"):
            v = _positive(name, getattr(self, name))
            if math.isinf(v) and name != "zeta":
                raise ValueError(f"{name} must be finite, got {v!r}")
            object.__setattr__(self, name, v)
        if self.stress_law not in STRESS_LAWS:
            raise ValueError(f"stress_law must be one of {STRESS_LAWS}, got {self.stress_law!r}")
        if self.rate_form not in FORMS:
            raise ValueError(f"rate_form must be one of {FORMS}, got {self.rate_form!r}")


@dataclass(frozen=True)
class Cell:
    """Taylor-Couette cell: inner and outer radii (m) of the sheared gap."""

    r_in: float = 0.102
    r_out: float = 0.146

    def __post_init__(self):
        r_in = _positive("r_in", self.r_in)
        r_out = _positive("r_out", self.r_out)
        if math.isinf(r_out):
            raise ValueError("r_out must be finite")
        if not r_out > r_in:
            raise ValueError(f"r_out must be > r_in (got r_in={r_in!r}, r_out={r_out!r})")
        object.__setattr__(self, "r_in", r_in)
        object.__setattr__(self, "r_out", r_out)


def stress_shape(p: Params, cell: Cell, r):
    """s(r)/s_in: r_in/r (eq. 15) or (r_in/r)^2 (torque balance)."""
    g = cell.r_in / np.asarray(r, dtype=float)
    return g if p.stress_law == "1/r" else g * g


def wall_stiffness(p: Params, cell: Cell) -> float:
    """K in s_in = K [Theta - 2 int eps/r dr] (eq. 16).

    With the elastic strain s/mu the ring rotation at the inner wall, phi(r_in) = int 2 (eps + s/mu)/r dr,
    equals Theta exactly: K = mu r_out / (2 (r_out - r_in)) for the 1/r law (eq. 16's prefactor) and
    mu / (1 - (r_in/r_out)^2) for the 1/r^2 law.
    """
    mu = p.mu_over_sf
    if p.stress_law == "1/r":
        return mu * cell.r_out / (2.0 * (cell.r_out - cell.r_in))
    return mu / (1.0 - (cell.r_in / cell.r_out) ** 2)


def elastic_phi(p: Params, cell: Cell, r, s_in):
    """Elastic part of the ring rotation, int_r^r_out 2 s(r')/(mu r') dr', for s_in (any shape) and radii r."""
    r = np.asarray(r, dtype=float)
    s_in = np.asarray(s_in, dtype=float)
    mu = p.mu_over_sf
    if p.stress_law == "1/r":
        shape = 2.0 * cell.r_in / mu * (1.0 / r - 1.0 / cell.r_out)
    else:
        shape = cell.r_in**2 / mu * (1.0 / r**2 - 1.0 / cell.r_out**2)
    return np.multiply.outer(s_in, shape)
