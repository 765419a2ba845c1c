"""The flip test, free of a*: the local strain since the reversal at which the fabric a_rt changes sign (no I/O).

m_DEM = a_rt / a* changes sign exactly where a_rt does, whatever a* is, so the flip strain of each ring is a
prediction of the m dynamics that no amplitude scale can help or hurt. Strains are the suite's eps_rtheta
(-(r/2) d phi/dr, half the engineering shear; see ``compare.models.kinematic``), in the reversal's sign frame
(prepared negative: a_rt < 0 before, > 0 long after).

- measured: ``flip_strain`` (the rule: the first upward zero crossing of the running-mean-smoothed series
  after which the smoothed series stays >= 0 for `hold` frames; linear interpolation in strain there);
- STZ at constant s (eq. 20 in strain form, m(0) = m0): m = 1/s + (m0 - 1/s) exp(-s eps_pl/lambda) = 0 at
  eps_flip = (lambda/s) ln(1 - s m0), i.e. lambda ln(1 + s)/s for m0 = -1 (``flip_strain_stz``; the same
  logarithm as eq. 21's eps_inf, which it never exceeds); with a stress history: ``flip_strain_integrated``;
- relax: m_post = -m_pre gives exp(-eps/eps_c) = 1/2, one constant eps_c ln 2 for every ring;
- ``fit_flip_lambda``: eps_flip = lambda f(s, m0) through the origin across rings and replicas, lambda the
  second estimate with a log-scale interval; ``radial_trend``: does the flip strain grow outward.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from compare.models import kinematic


def _smooth(y, window: int) -> np.ndarray:
    """Centred running mean over `window` frames (odd; shrinking at the ends, no padding)."""
    if window <= 1:
        return y.copy()
    h = window // 2
    c = np.concatenate([[0.0], np.cumsum(y)])
    i = np.arange(y.size)
    lo, hi = np.maximum(i - h, 0), np.minimum(i + h + 1, y.size)
    return (c[hi] - c[lo]) / (hi - lo)


def flip_strain(strain, a_rt, window: int = 3, hold: int = 2) -> float:
    """Strain at which a_rt (one ring, frames after the reversal) turns from < 0 to >= 0; NaN if it never does.

    Rule (fixed in advance): smooth a_rt with a centred running mean of `window` frames, take the first frame
    pair k, k+1 with smoothed[k] < 0 <= smoothed[k+1] after which the smoothed series stays >= 0 for `hold`
    more frames (or to the end), and interpolate linearly in strain between the two frames. A ring already
    >= 0 at the first frame flips at strain[0]. Pass the plastic or the total strain since the reversal.
    """
    x = np.asarray(strain, float).ravel()
    y = np.asarray(a_rt, float).ravel()
    if x.shape != y.shape:
        raise ValueError(f"flip_strain: strain {x.shape} and a_rt {y.shape} differ")
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if y.size < 2:
        return math.nan
    ys = _smooth(y, int(window))
    if ys[0] >= 0:
        return float(x[0])
    nonneg = ys >= 0
    for k in np.nonzero(~nonneg[:-1] & nonneg[1:])[0]:
        if nonneg[k + 1: k + 2 + int(hold)].all():
            return float(x[k] - ys[k] * (x[k + 1] - x[k]) / (ys[k + 1] - ys[k]))
    return math.nan


def flip_strains(strain, a_rt, window: int = 3, hold: int = 2) -> np.ndarray:
    """``flip_strain`` per ring of [frame, ring] arrays."""
    x = np.asarray(strain, float)
    y = np.asarray(a_rt, float)
    if x.shape != y.shape or x.ndim != 2:
        raise ValueError(f"flip_strains: strain {x.shape} and a_rt {y.shape} must be the same [frame, ring]")
    return np.array([flip_strain(x[:, j], y[:, j], window, hold) for j in range(x.shape[1])])


def flip_factor(s, m0) -> np.ndarray:
    """f(s, m0) = ln(1 - s m0)/s, so that STZ's flip strain at constant s is lambda f (eq. 20); f -> -m0 as
    s -> 0; 0 if m0 >= 0 (already flipped); NaN for s < 0 (stress against the reversal: no flip)."""
    s, m0 = np.broadcast_arrays(np.asarray(s, float), np.asarray(m0, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(np.abs(s) < 1e-12, -m0, np.log1p(-s * m0) / s)
    f = np.where(m0 >= 0, 0.0, f)
    f = np.where(s < 0, np.nan, f)
    return f[()] if f.ndim == 0 else f


def flip_strain_stz(s, m0, lam: float) -> np.ndarray:
    """STZ's plastic flip strain at constant s: eps_flip = (lambda/s) ln(1 - s m0) (eq. 20 in strain form)."""
    return float(lam) * flip_factor(s, m0)


def flip_strain_relax(eps_c: float) -> float:
    """The relax null's flip strain (m_post = -m_pre): eps_c ln 2, the same for every ring."""
    return float(eps_c) * math.log(2.0)


def flip_strain_integrated(eps_pl, s, m0, lam: float) -> np.ndarray:
    """STZ's plastic flip strain per ring along a stress history: m from ``kinematic.kinematic_m`` along
    eps_pl [frame, ring] with s [frame, ring], then its first sign change in eps_pl (linear interpolation);
    NaN where m stays < 0 within the record."""
    e = np.asarray(eps_pl, float)
    m = kinematic.kinematic_m(e, s, m0, lam)
    return flip_strains(e, m, window=1, hold=0)


# --- across rings and replicas -----------------------------------------------------------------------------


@dataclass(frozen=True)
class FlipLambda:
    """lambda from the flip strains (eps_flip = lambda f through the origin) with its log-scale interval."""

    value: float
    lo: float
    hi: float
    se: float
    n: int
    n_groups: int
    level: float
    method: str
    residual_rel_sd: float

    def covers(self, x: float) -> bool:
        return bool(self.lo <= x <= self.hi)


def fit_flip_lambda(eps_flip, f, groups=None, level: float = 0.95) -> FlipLambda:
    """Regression of eps_flip = lambda f(s, m0) through the origin across rings (and replicas).

    The error is relative (the flip strain's scatter grows with it), so the fit is in logs: ln y = ln lambda +
    ln f + e, ln lambda the mean of ln(y/f) (lambda the geometric mean of eps_flip / f). Interval: Student-t on
    that mean over the rings (groups=None), or, with replica labels, over the replica means of ln(y/f) (rings
    of one run share its packing). NaN flips (no sign change) are dropped and counted out of n.
    """
    y = np.asarray(eps_flip, float).ravel()
    f = np.asarray(f, float).ravel()
    g = np.zeros(y.size, int) if groups is None else np.asarray(groups).ravel()
    ok = np.isfinite(y) & np.isfinite(f) & (y > 0) & (f > 0)
    if ok.sum() < 2:
        raise ValueError(f"fit_flip_lambda: {int(ok.sum())} ring(s) with a positive flip strain and factor; need 2")
    z = np.log(y[ok] / f[ok])
    units = z if groups is None else np.array([z[g[ok] == k].mean() for k in np.unique(g[ok])])
    if units.size < 2:
        raise ValueError("fit_flip_lambda: one replica; pass groups=None to use the rings as units")
    mean = float(units.mean())
    se = float(units.std(ddof=1) / math.sqrt(units.size))
    q = stats.t.ppf(0.5 + level / 2, units.size - 1)
    what = "rings" if groups is None else "replica means"
    return FlipLambda(math.exp(mean), math.exp(mean - q * se), math.exp(mean + q * se), se, int(ok.sum()),
                      int(units.size), level, f"mean of ln(eps_flip / f) over {what}, Student-t({units.size - 1})",
                      float(z.std(ddof=1)))


@dataclass(frozen=True)
class RadialTrend:
    """Slope of the flip strain against r (strain per m) with its interval, and Spearman's rho."""

    slope: float
    lo: float
    hi: float
    p_value: float
    rho: float
    n: int
    method: str


def radial_trend(r, eps_flip, groups=None, level: float = 0.95) -> RadialTrend:
    """Does the flip strain grow outward? OLS slope of eps_flip on r, with each replica's mean removed from
    both (replica fixed effects: a packing that flips late everywhere is not a radial trend); Student-t
    interval and two-sided p for slope = 0; Spearman's rho of the demeaned values as a rank check."""
    r = np.asarray(r, float).ravel()
    y = np.asarray(eps_flip, float).ravel()
    g = np.zeros(y.size, int) if groups is None else np.asarray(groups).ravel()
    if r.shape != y.shape or g.shape != y.shape:
        raise ValueError(f"radial_trend: r {r.shape}, eps_flip {y.shape} and groups {g.shape} must match")
    ok = np.isfinite(r) & np.isfinite(y)
    r, y, g = r[ok], y[ok], g[ok]
    labels = np.unique(g)
    rd, yd = r.copy(), y.copy()
    for k in labels:
        sel = g == k
        rd[sel] -= r[sel].mean()
        yd[sel] -= y[sel].mean()
    dof = r.size - labels.size - 1
    if dof < 1 or not np.any(rd != 0):
        raise ValueError(f"radial_trend: {r.size} flips in {labels.size} replica(s): too few for a slope")
    slope = float(rd @ yd / (rd @ rd))
    res = yd - slope * rd
    se = math.sqrt(float(res @ res) / dof / float(rd @ rd))
    q = stats.t.ppf(0.5 + level / 2, dof)
    p = float(2 * stats.t.sf(abs(slope) / se, dof)) if se > 0 else 0.0
    rho = float(stats.spearmanr(rd, yd).statistic) if r.size >= 3 else math.nan
    return RadialTrend(slope, slope - q * se, slope + q * se, p, rho, int(r.size),
                       f"OLS with replica fixed effects, Student-t({dof})")


@dataclass(frozen=True)
class FlipMisfit:
    """How far a model's flip strains are from the measured ones: the mean of ln(measured / predicted) (0 is
    right on average; ln 2 = the model flips at half the strain) with its Student-t interval, and the RMS of
    ln(measured / predicted) (the ring-to-ring misfit)."""

    mean_log: float
    lo: float
    hi: float
    rms_log: float
    n: int
    n_units: int


def compare_flips(measured, predictions: dict, groups=None, level: float = 0.95) -> dict:
    """Measured flip strains against each model's prediction at the same rings ({"stz": ..., "stz_integrated":
    ..., "relax": ...}, arrays like `measured` or a scalar for relax's constant). The interval of the mean log
    ratio is over the rings, or over replica means with replica labels (as ``fit_flip_lambda``)."""
    y = np.asarray(measured, float).ravel()
    g = np.zeros(y.size, int) if groups is None else np.asarray(groups).ravel()
    out = {}
    for name, pred in predictions.items():
        p = np.broadcast_to(np.asarray(pred, float), y.shape).ravel()
        ok = np.isfinite(y) & np.isfinite(p) & (y > 0) & (p > 0)
        z = np.log(y[ok] / p[ok])
        units = z if groups is None else np.array([z[g[ok] == k].mean() for k in np.unique(g[ok])])
        if units.size < 2:
            raise ValueError(f"compare_flips: {name}: {units.size} unit(s) with positive flips; need 2")
        se = float(units.std(ddof=1) / math.sqrt(units.size))
        q = stats.t.ppf(0.5 + level / 2, units.size - 1)
        m = float(units.mean())
        out[name] = FlipMisfit(m, m - q * se, m + q * se, float(np.sqrt(np.mean(z ** 2))), int(z.size),
                               int(units.size))
    return out
