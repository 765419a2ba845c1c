"""Model parameters, the STZ model's Couette cell, and the solver's error type."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .rate import FORMS

# "1/r": eq. 15; "1/r2": torque balance with a torque-free bottom; "power": (r_in/r)^k; "table": g(r) given
STRESS_LAWS = ("1/r", "1/r2", "power", "table")
K_MIN = 0.5   # smallest power-law exponent accepted (flatter profiles are not what a Couette cell has)


class SolverError(RuntimeError):
    """The model could not be solved to the requested accuracy (never a silent wrong answer).  ngf.SolverError
    is its twin in the NGF package (the two packages do not import each other)."""


def _positive(name: str, value) -> float:
    """value as a float, finite and > 0; ValueError naming `name` otherwise (NaN and inf included).  The same
    rule as ngf.model._positive (tested in tests/stz/test_cli.py and tests/ngf/test_ngf_model.py)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{name} must be > 0 and finite, got {value!r}")
    return v


def _zeta(value) -> float:
    """zeta > 0, finite or +inf: the sharp limit of eq. 12 (no plastic activity below the flow stress)."""
    try:
        if float(value) == math.inf:
            return math.inf
    except (TypeError, ValueError):
        pass
    return _positive("zeta", value)


def _table(name: str, values) -> tuple:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a list of numbers, got {values!r}") from None
    if a.ndim != 1 or a.size < 2:
        raise ValueError(f"{name} must be a list of at least 2 numbers")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return tuple(float(x) for x in a)


@dataclass(frozen=True)
class Params:
    """STZ parameters of the paper (section IV) and the radial stress law.

    zeta: how sharply plastic activity is suppressed below the flow stress (eq. 12); np.inf is the sharp limit.
    gamma: STZ activation per radian of inner-cylinder rotation (eq. 19).
    lam: strain scale of the m dynamics, lambda (eqs. 19-21).
    mu_over_sf: shear modulus over flow stress, mu/s_f (eq. 16).
    stress_law: the shape g(r) = s(r)/s_in of the shear stress across the gap (see ``stz.steady.stress_shape``):
        "1/r" (eq. 15, g = r_in/r), "1/r2" (torque balance, g = (r_in/r)^2), "power" (g = (r_in/r)^k) or
        "table" (g given at radii ``table_r`` (m) as ``table_g``, monotone cubic in ln r between them).
    k: the power-law exponent (>= 0.5).  A plain float, so that a fit can hold or vary it; set to 1 and 2
        for "1/r" and "1/r2" (a different value is an error), None for "table".
    table_r, table_g: the tabulated shape ("table" only): positive, strictly decreasing, g(r_in) = 1 (within
        1e-3; the interpolant is rescaled to 1 exactly); the radii must cover the cell (checked with the cell).
    rate_form: "paper" (eq. 12) or "exact" (the gamma integral eq. 12 approximates).
    """

    zeta: float = 100.0
    gamma: float = 18000.0
    lam: float = 0.04
    mu_over_sf: float = 100.0
    stress_law: str = "1/r"
    rate_form: str = "paper"
    k: float | None = None
    table_r: tuple | None = None
    table_g: tuple | None = None

    def __post_init__(self):
        object.__setattr__(self, "zeta", _zeta(self.zeta))
        for name in ("gamma", "lam", "mu_over_sf"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        if self.stress_law not in STRESS_LAWS:
            raise ValueError(f"stress_law must be one of {STRESS_LAWS}, got {self.stress_law!r}")
        if self.rate_form not in FORMS:
            raise ValueError(f"rate_form must be one of {FORMS}, got {self.rate_form!r}")
        self._check_law()

    def _check_law(self):
        law = self.stress_law
        if law != "table" and (self.table_r is not None or self.table_g is not None):
            raise ValueError(f"table_r, table_g: only for stress_law='table' (stress_law is {law!r})")
        if law in ("1/r", "1/r2"):
            implied = 1.0 if law == "1/r" else 2.0
            if self.k is not None and float(self.k) != implied:
                raise ValueError(f"k={self.k!r} contradicts stress_law={law!r} (k = {implied:g}); "
                                 "use stress_law='power' for another exponent")
            object.__setattr__(self, "k", implied)
        elif law == "power":
            if self.k is None:
                raise ValueError("k: stress_law='power' needs the exponent k (a number >= 0.5)")
            try:
                k = float(self.k)
            except (TypeError, ValueError):
                raise ValueError(f"k must be a number, got {self.k!r}") from None
            if not k > 0:
                raise ValueError(f"k must be > 0, got {self.k!r}")
            if not (math.isfinite(k) and k >= K_MIN):
                raise ValueError(f"k must be a finite number >= {K_MIN}, got {self.k!r}")
            object.__setattr__(self, "k", k)
        else:
            if self.k is not None:
                raise ValueError("k: not used by stress_law='table' (the shape is table_g)")
            if self.table_r is None or self.table_g is None:
                raise ValueError("table_r, table_g: stress_law='table' needs both")
            r = _table("table_r", self.table_r)
            g = _table("table_g", self.table_g)
            if len(r) != len(g):
                raise ValueError(f"table_r and table_g must have the same length (got {len(r)} and {len(g)})")
            if not all(b > a for a, b in zip(r, r[1:])) or r[0] <= 0:
                raise ValueError("table_r must be positive and strictly increasing (radii in m)")
            if not all(x > 0 for x in g):
                raise ValueError("table_g must be positive (the stress keeps its sign across the gap)")
            if not all(b < a for a, b in zip(g, g[1:])):
                raise ValueError("table_g must be strictly decreasing with r")
            object.__setattr__(self, "table_r", r)
            object.__setattr__(self, "table_g", g)


@dataclass(frozen=True)
class CouetteCell:
    """The STZ model's Taylor-Couette cell: inner and outer radii (m) of the sheared gap."""

    r_in: float = 0.102
    r_out: float = 0.146

    def __post_init__(self):
        r_in = _positive("r_in", self.r_in)
        r_out = _positive("r_out", self.r_out)
        if not r_out > r_in:
            raise ValueError(f"r_out must be > r_in (got r_in={r_in!r}, r_out={r_out!r})")
        object.__setattr__(self, "r_in", r_in)
        object.__setattr__(self, "r_out", r_out)


# the former name, kept because the compare side still calls stz.Cell
Cell = CouetteCell
