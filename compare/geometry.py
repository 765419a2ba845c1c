"""The one place that knows the geometry of the Taylor-Couette cell: centre, radii, rings, cylindrical basis.

Conventions (docs/contracts.md): z is the cylinder axis; theta is counter-clockwise seen from +z;
e_r = (cos theta, sin theta, 0), e_theta = (-sin theta, cos theta, 0) at the point in question.
Pure functions on arrays, no I/O.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "COMPONENTS",
    "Cell",
    "Rings",
    "cylindrical_basis",
    "polar",
    "radial_cos_sin",
]

# the six independent components of a symmetric tensor, in the order the tables use
COMPONENTS = ("rr", "rt", "tt", "zz", "rz", "tz")


@dataclass(frozen=True)
class Rings:
    """n concentric rings given by their radial edges (m), edges[i] <= r < edges[i+1] is ring i."""
    edges: np.ndarray

    def __post_init__(self):
        e = np.asarray(self.edges, dtype=float)
        if e.ndim != 1 or e.size < 2 or not np.all(np.diff(e) > 0) or e[0] < 0:
            raise ValueError(f"ring edges must be >= 0 and strictly increasing, got {e.tolist()}")
        object.__setattr__(self, "edges", e)

    @classmethod
    def equal_width(cls, r_lo: float, r_hi: float, n: int = 6) -> Rings:
        if n < 1:
            raise ValueError(f"need at least one ring, got n={n}")
        if not r_hi > r_lo >= 0:
            raise ValueError(f"ring range must satisfy 0 <= r_lo < r_hi, got {r_lo}, {r_hi}")
        return cls(np.linspace(r_lo, r_hi, n + 1))

    @property
    def n(self) -> int:
        return self.edges.size - 1

    @property
    def r_lo(self) -> np.ndarray:
        return self.edges[:-1]

    @property
    def r_hi(self) -> np.ndarray:
        return self.edges[1:]

    @property
    def r_mid(self) -> np.ndarray:
        return 0.5 * (self.edges[:-1] + self.edges[1:])

    def area(self) -> np.ndarray:
        """Annulus area of each ring (m^2)."""
        return np.pi * (self.r_hi ** 2 - self.r_lo ** 2)

    def assign(self, r: np.ndarray) -> np.ndarray:
        """Ring index of each radius, -1 outside the rings (grains outside the range are ignored)."""
        r = np.asarray(r, dtype=float)
        i = np.searchsorted(self.edges, r, side="right") - 1
        i[(i >= self.n) | (r < self.edges[0]) | ~np.isfinite(r)] = -1
        return i


@dataclass(frozen=True)
class Cell:
    """The cell: axis through center (x, y) along z; smooth walls at r_in, r_out; the mobile region
    (between the glued grain layers) from r_mobile_lo to r_mobile_hi (defaults: r_in, r_out)."""
    center: tuple[float, float]
    r_in: float
    r_out: float
    r_mobile_lo: float | None = None
    r_mobile_hi: float | None = None
    z_bottom: float | None = None
    fill_height: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "center", (float(self.center[0]), float(self.center[1])))
        if not self.r_out > self.r_in >= 0:
            raise ValueError(f"need 0 <= r_in < r_out, got r_in={self.r_in}, r_out={self.r_out}")
        lo = self.r_in if self.r_mobile_lo is None else self.r_mobile_lo
        hi = self.r_out if self.r_mobile_hi is None else self.r_mobile_hi
        if not (self.r_in <= lo < hi <= self.r_out):
            raise ValueError(f"mobile region [{lo}, {hi}] must lie inside [r_in, r_out]=[{self.r_in}, {self.r_out}]")
        object.__setattr__(self, "r_mobile_lo", float(lo))
        object.__setattr__(self, "r_mobile_hi", float(hi))

    @classmethod
    def from_meta(cls, geometry: dict) -> Cell:
        """From meta.json's "geometry" block (docs/contracts.md)."""
        g = geometry
        return cls(center=tuple(g.get("center", (0.0, 0.0))), r_in=g["r_in"], r_out=g["r_out"],
                   r_mobile_lo=g.get("r_mobile_lo"), r_mobile_hi=g.get("r_mobile_hi"),
                   z_bottom=g.get("z_bottom"), fill_height=g.get("fill_height"))

    def rings(self, n: int = 6, r_lo: float | None = None, r_hi: float | None = None) -> Rings:
        """n equal-width rings over [r_lo, r_hi], by default the mobile region."""
        return Rings.equal_width(self.r_mobile_lo if r_lo is None else r_lo,
                                 self.r_mobile_hi if r_hi is None else r_hi, n)

    def polar(self, x, y):
        return polar(x, y, self.center)


def polar(x, y, center=(0.0, 0.0)):
    """(r, theta) about the axis through center; theta in (-pi, pi], counter-clockwise from +x."""
    dx = np.asarray(x, dtype=float) - center[0]
    dy = np.asarray(y, dtype=float) - center[1]
    return np.hypot(dx, dy), np.arctan2(dy, dx)


def radial_cos_sin(x, y, center=(0.0, 0.0)):
    """(r, cos theta, sin theta) at the points, without trigonometric calls (e_r = (dx, dy) / r);
    on the axis itself (r = 0) the basis is taken as e_r = +x."""
    dx = np.asarray(x, dtype=float) - center[0]
    dy = np.asarray(y, dtype=float) - center[1]
    r = np.hypot(dx, dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        c, s = dx / r, dy / r
    on_axis = r == 0
    if np.any(on_axis):
        c, s = np.where(on_axis, 1.0, c), np.where(on_axis, 0.0, s)
    return r, c, s


def cylindrical_basis(x, y, center=(0.0, 0.0)):
    """Unit vectors e_r and e_theta, each (N, 3), at the points (x, y)."""
    _, c, s = radial_cos_sin(x, y, center)
    z = np.zeros_like(c)
    return np.stack([c, s, z], axis=-1), np.stack([-s, c, z], axis=-1)
