"""Uncertainty across independent replicas (runs that differ only in their random packing). Pure functions.

Every number the report gives is computed once per replica; this module turns the per-replica values into an
ensemble mean with an interval, a scatter band for the figures, and the convergence-set statement "changed
beyond the scatter". The methods and their coverage are in docs/statistics.md:

- n = 1: no interval (a single run has no run-to-run scatter); ``Interval.note`` says so.
- 2 <= n <= 9: Student-t on the replica mean. A bootstrap over so few replicas under-covers badly (its
  resamples cannot be wider than the n observed values, and it uses the 1/n variance), so it is only used
  when asked for.
- n >= 10: BCa bootstrap over replicas (``scipy.stats.bootstrap``), free of the normality the t interval
  assumes.
"""
from __future__ import annotations

import dataclasses

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

METHODS = ("auto", "t", "percentile", "basic", "bca")
N_BOOTSTRAP_MIN = 10       # "auto" switches from Student-t to the BCa bootstrap at this replica count
SINGLE_RUN_NOTE = "one replica: no run-to-run scatter"


@dataclass(frozen=True)
class Interval:
    """Ensemble mean of one quantity with its two-sided interval at ``level``.

    method: "single run" (n = 1, lo = hi = nan), "student-t", "bootstrap-percentile", "bootstrap-basic",
    "bootstrap-bca", or "no scatter" (all replicas equal: lo = hi = mean). sd is the replica standard deviation
    (ddof 1; nan for n = 1).
    """

    mean: float
    lo: float
    hi: float
    n: int
    method: str
    level: float = 0.95
    sd: float = math.nan
    note: str = ""

    @property
    def half_width(self) -> float:
        return 0.5 * (self.hi - self.lo)

    def covers(self, value: float) -> bool:
        return bool(self.lo <= value <= self.hi)

    def to_dict(self) -> dict:
        """JSON-friendly: NaN becomes None (json.dumps writes NaN, which is not JSON)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}

    def __format__(self, spec: str) -> str:
        spec = spec or ".3g"
        if not math.isfinite(self.lo):
            return f"{self.mean:{spec}} ({self.method}, n = {self.n})"
        return f"{self.mean:{spec}} [{self.lo:{spec}}, {self.hi:{spec}}] ({self.method}, n = {self.n})"


def _values(values, name: str) -> np.ndarray:
    try:
        x = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers (one per replica), got {values!r}") from None
    if x.ndim == 0:
        x = x.reshape(1)
    if x.ndim != 1:
        raise ValueError(f"{name}: expected one value per replica (a 1-d sequence), got shape {x.shape}")
    if x.size == 0:
        raise ValueError(f"{name}: no replica values")
    bad = np.nonzero(~np.isfinite(x))[0]
    if bad.size:
        raise ValueError(f"{name}: non-finite value {x[bad[0]]!r} for replica {int(bad[0])}; a failed replica "
                         f"must be dropped (and the count reported), not averaged")
    return x


def _level(level) -> float:
    lv = float(level)
    if not 0.0 < lv < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    return lv


def _no_spread(x: np.ndarray) -> bool:
    """Replicas equal to rounding (spread within 1e-12 of the mean): no scatter. var() of equal floats can round
    above 0, and scipy's t tests then warn of precision loss."""
    return bool(np.ptp(x) <= 1e-12 * max(abs(float(np.mean(x))), 1e-300))


def t_interval(x: np.ndarray, level: float) -> tuple[float, float]:
    """Student-t interval of the mean: mean +- t_{n-1} s / sqrt(n) (exact for normal replicas); scipy's
    one-sample t test gives it. Identical replicas (a model that does not depend on the replica) give the
    zero-width interval directly: scipy's moment calculation warns of precision loss there."""
    if _no_spread(x):
        return float(np.mean(x)), float(np.mean(x))
    ci = stats.ttest_1samp(x, 0.0).confidence_interval(confidence_level=level)
    return float(ci.low), float(ci.high)


def log_interval(values, level: float = 0.95, name: str = "values") -> Interval:
    """For a positive quantity (a scale, a chi-square, an rms): the geometric mean with a multiplicative
    interval, i.e. ``interval`` of the log values taken back, so the interval cannot reach below zero.
    sd is the scatter of the values themselves."""
    v = _values(values, name)
    if np.any(v <= 0):
        raise ValueError(f"{name}: a log-scale interval needs positive values, got {v.tolist()}")
    iv = interval(np.log(v), level=level, name=name)
    return dataclasses.replace(iv, mean=float(np.exp(iv.mean)), lo=float(np.exp(iv.lo)), hi=float(np.exp(iv.hi)),
                               sd=float(np.std(v, ddof=1)) if v.size > 1 else iv.sd,
                               method=f"{iv.method} on log (geometric mean)")


def interval(values, level: float = 0.95, method: str = "auto", n_resamples: int = 9999, seed=0,
             name: str = "values") -> Interval:
    """Ensemble mean of one value per replica with a ``level`` interval (see the module docstring).

    method: "auto" (t for n < 10, BCa bootstrap for n >= 10), "t", or a bootstrap: "percentile", "basic",
    "bca". ``seed`` fixes the bootstrap resampling (reproducible reports). ``name`` labels errors.
    """
    x = _values(values, name)
    level = _level(level)
    if method not in METHODS:
        raise ValueError(f"{name}: method must be one of {METHODS}, got {method!r}")
    n = x.size
    mean = float(x.mean())
    if n == 1:
        return Interval(mean, math.nan, math.nan, 1, "single run", level, math.nan, SINGLE_RUN_NOTE)
    sd = float(x.std(ddof=1))
    if sd == 0.0:
        return Interval(mean, mean, mean, n, "no scatter", level, 0.0, "all replicas gave the same value")
    if method == "auto":
        method = "t" if n < N_BOOTSTRAP_MIN else "bca"
    if method == "t":
        lo, hi = t_interval(x, level)
        return Interval(mean, lo, hi, n, "student-t", level, sd)
    res = stats.bootstrap((x,), np.mean, confidence_level=level, n_resamples=n_resamples, method=method,
                          vectorized=True, rng=np.random.default_rng(seed))
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{name}: the {method} bootstrap gave a non-finite interval for n = {n} replicas; "
                         f"use method='t'")
    note = "" if n >= N_BOOTSTRAP_MIN else f"bootstrap over only {n} replicas under-covers; prefer method='t'"
    return Interval(mean, lo, hi, n, f"bootstrap-{method}", level, sd, note)


def summarize(table, level: float = 0.95, method: str = "auto", seed=0) -> dict[str, Interval]:
    """Interval per quantity from per-replica values.

    table: {quantity: [value per replica]} or [{quantity: value} per replica] (every replica must give every
    quantity). Returns {quantity: Interval} (``Interval.to_dict`` makes each JSON-friendly).
    """
    if isinstance(table, Mapping):
        cols = dict(table)
    elif isinstance(table, Sequence) and not isinstance(table, str) and all(isinstance(r, Mapping) for r in table):
        if not table:
            raise ValueError("summarize: no replicas")
        keys = list(table[0])
        for i, row in enumerate(table):
            if set(row) != set(keys):
                missing = sorted(set(keys) ^ set(row))
                raise ValueError(f"summarize: replica {i} does not give the same quantities as replica 0 "
                                 f"(differs in {missing})")
        cols = {k: [row[k] for row in table] for k in keys}
    else:
        raise TypeError("summarize: expected {quantity: [value per replica]} or a list of {quantity: value}")
    return {k: interval(v, level, method, seed=seed, name=str(k)) for k, v in cols.items()}


# --- figures: curves of several replicas ----------------------------------------------------------------------


@dataclass(frozen=True)
class Band:
    """Ensemble mean curve with a band: lo/hi are mean -+ sd ("sd", the replica scatter), the t interval of the
    mean ("ci"), or the replica min/max ("range"). n replicas; lo = hi = nan for n = 1."""

    x: np.ndarray
    mean: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n: int
    kind: str


def on_common_grid(xs, ys, x_grid=None, n_points: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate replica curves y_i(x_i) onto one grid (linear; no extrapolation).

    xs, ys: one 1-d array per replica (x strictly increasing within each). x_grid defaults to n_points
    (default: the longest replica's length) equal steps over the range all replicas share. Returns
    (x_grid, curves) with curves of shape (n_replicas, len(x_grid)).
    """
    if len(xs) != len(ys) or len(xs) == 0:
        raise ValueError(f"on_common_grid: need one x and one y array per replica (got {len(xs)} and {len(ys)})")
    xs = [np.asarray(x, float) for x in xs]
    ys = [np.asarray(y, float) for y in ys]
    for i, (x, y) in enumerate(zip(xs, ys)):
        if x.ndim != 1 or x.shape != y.shape:
            raise ValueError(f"on_common_grid: replica {i}: x and y must be 1-d of the same length "
                             f"(got {x.shape} and {y.shape})")
        if x.size < 2:
            raise ValueError(f"on_common_grid: replica {i} has {x.size} point(s); need at least 2 to interpolate")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ValueError(f"on_common_grid: replica {i} has non-finite x or y; drop those points first")
        if np.any(np.diff(x) <= 0):
            raise ValueError(f"on_common_grid: replica {i}: x must be strictly increasing")
    lo = max(x[0] for x in xs)
    hi = min(x[-1] for x in xs)
    if x_grid is None:
        if not hi > lo:
            raise ValueError(f"on_common_grid: the replicas share no x range (largest start {lo:g}, "
                             f"smallest end {hi:g})")
        x_grid = np.linspace(lo, hi, n_points or max(x.size for x in xs))
    x_grid = np.asarray(x_grid, float)
    tol = 1e-12 * max(abs(lo), abs(hi), 1.0)
    if x_grid.min() < lo - tol or x_grid.max() > hi + tol:
        raise ValueError(f"on_common_grid: x_grid [{x_grid.min():g}, {x_grid.max():g}] leaves the range every "
                         f"replica covers [{lo:g}, {hi:g}]; curves are not extrapolated")
    return x_grid, np.array([np.interp(x_grid, x, y) for x, y in zip(xs, ys)])


def band(curves, x=None, axis: int = 0, kind: str = "sd", level: float = 0.95) -> Band:
    """Ensemble mean and band of replica curves on a common grid (``on_common_grid`` puts them there).

    curves: array with the replicas along ``axis``. kind: "sd" (mean -+ one replica standard deviation: the
    scatter of a single run), "ci" (Student-t interval of the ensemble mean at ``level``), "range" (min, max).
    """
    c = np.moveaxis(np.asarray(curves, float), axis, 0)
    if c.ndim < 2:
        raise ValueError(f"band: expected curves with replicas along axis {axis}, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("band: curves contain NaN or inf; interpolate onto the shared range with on_common_grid")
    n = c.shape[0]
    mean = c.mean(axis=0)
    if x is None:
        x = np.arange(mean.shape[0], dtype=float)
    if n == 1:
        nan = np.full(mean.shape, np.nan)
        return Band(np.asarray(x, float), mean, nan, nan.copy(), 1, kind)
    if kind == "sd":
        sd = c.std(axis=0, ddof=1)
        lo, hi = mean - sd, mean + sd
    elif kind == "ci":
        with warnings.catch_warnings():     # a grid point without scatter (0/0): lo = hi = mean below
            warnings.simplefilter("ignore", RuntimeWarning)
            ci = stats.ttest_1samp(c, 0.0, axis=0).confidence_interval(confidence_level=_level(level))
        lo, hi = np.where(np.isfinite(ci.low), ci.low, mean), np.where(np.isfinite(ci.high), ci.high, mean)
    elif kind == "range":
        lo, hi = c.min(axis=0), c.max(axis=0)
    else:
        raise ValueError(f"band: kind must be 'sd', 'ci' or 'range', got {kind!r}")
    return Band(np.asarray(x, float), mean, lo, hi, n, kind)


# --- convergence twins --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Change:
    """twin - base on ensemble means, with its interval; ``changed`` is True when the interval excludes 0,
    None when there is no scatter to judge against (one replica on each side)."""

    diff: float
    lo: float
    hi: float
    changed: bool | None
    method: str
    n_base: int
    n_twin: int
    level: float = 0.95
    note: str = ""

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def changed_beyond_scatter(base_values, twin_values, level: float = 0.95, name: str = "values",
                           resolution: float = 0.0) -> Change:
    """Does the twin (dt/2, E x 10, ...) change a quantity beyond the replica scatter?

    Welch t interval of mean(twin) - mean(base) (unequal variances, Welch-Satterthwaite degrees of freedom)
    when both sides have >= 2 replicas. With one replica on one side the other side's variance stands for both
    (pooled t, method "pooled-t (one side single)"). With one replica on each side nothing can be said:
    changed = None.

    resolution: the values are picked from a grid of this step, so each side's mean is rounded by up to half a
    step and the difference by up to one: the interval is widened by it on both sides (method "... + grid").
    Without it, replicas that land on one grid point have zero scatter and a difference of one step counts as
    a change.
    """
    a = _values(base_values, f"{name} (base)")
    b = _values(twin_values, f"{name} (twin)")
    level = _level(level)
    d = float(b.mean() - a.mean())
    na, nb = a.size, b.size
    if na == 1 and nb == 1:
        return Change(d, math.nan, math.nan, None, "no scatter", 1, 1, level,
                      "one replica each: the difference cannot be set against run-to-run scatter")
    if resolution > 0.0:
        c = changed_beyond_scatter(a, b, level=level, name=name)
        lo, hi = (c.lo if math.isfinite(c.lo) else d) - resolution, (c.hi if math.isfinite(c.hi) else d) + resolution
        return Change(d, lo, hi, not (lo <= 0.0 <= hi), c.method + " + grid", na, nb, level,
                      f"widened by the grid step {resolution:.3g} (the means' rounding)")
    if na >= 2 and nb >= 2:
        if _no_spread(a) and _no_spread(b):
            return Change(d, d, d, d != 0.0, "no scatter", na, nb, level, "all replicas equal on both sides")
        if _no_spread(a) or _no_spread(b):
            # Welch with one variance 0 is the other side's t interval (Welch-Satterthwaite gives its n - 1
            # degrees of freedom); scipy would warn of precision loss on the equal side
            lo_m, hi_m = t_interval(b if _no_spread(a) else a, level)
            half = 0.5 * (hi_m - lo_m)
            return Change(d, d - half, d + half, not (d - half <= 0.0 <= d + half), "welch-t", na, nb, level,
                          "one side's replicas all equal")
        # Welch: scipy's unequal-variance t test, its Welch-Satterthwaite degrees of freedom and interval
        ci = stats.ttest_ind(b, a, equal_var=False).confidence_interval(confidence_level=level)
        lo, hi = float(ci.low), float(ci.high)
        return Change(d, lo, hi, not (lo <= 0.0 <= hi), "welch-t", na, nb, level, "")
    many = a if na >= 2 else b
    s = many.std(ddof=1)
    se = s * math.sqrt(1.0 / na + 1.0 / nb)
    if se == 0.0 or _no_spread(many):
        return Change(d, d, d, d != 0.0, "no scatter", na, nb, level, "all replicas equal")
    half = float(stats.t.ppf(0.5 * (1.0 + level), many.size - 1) * se)
    lo, hi = d - half, d + half
    return Change(d, lo, hi, not (lo <= 0.0 <= hi), "pooled-t (one side single)", na, nb, level,
                  "the single run's scatter is assumed equal to the other side's")
