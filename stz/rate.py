"""The STZ rate function C(s; zeta) of the paper's eq. 12 and its derivative.

Two forms are offered:

* ``form="paper"`` -- eq. 12 as printed::

      C(s) = |s|^(zeta+1) exp(-zeta (|s| - 1)) / sqrt(2 pi zeta) + (|s| - 1 - 1/zeta) P(zeta+1, zeta |s|)

* ``form="exact"`` -- the gamma-integral form of which eq. 12 is the Stirling approximation
  (sqrt(2 pi zeta) stands for Gamma(zeta+1) e^zeta / zeta^zeta)::

      C(s) = int_0^|s| P(zeta+1, zeta t) dt
           = (zeta|s|)^(zeta+1) e^(-zeta|s|) / (zeta Gamma(zeta+1)) + (|s| - 1 - 1/zeta) P(zeta+1, zeta|s|)

  i.e. C(s) = E[(|s| - X)_+] for X ~ Gamma(shape zeta+1, rate zeta); so dC/ds = P(zeta+1, zeta|s|) sign(s).

Both write C = B(|s|) [c_form + T(|s|)] with B = (zeta s)^(zeta+1) e^(-zeta s) / (zeta Gamma(zeta+1)),
c_exact = 0, c_paper = expm1(delta(zeta)) (delta the Stirling remainder of ln Gamma(zeta+1)), and
T = sum_k (k+1) x^(k+1) / (zeta+1)_(k+2), x = zeta |s|, a series of positive terms.  Below the flow stress
the two terms of eq. 12 cancel (the naive formula loses every digit for large zeta); there the positive
series is summed instead.  Everything that could overflow is formed in log space.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import gammainc, gammaln

FORMS = ("paper", "exact")

# Where the two terms of eq. 12 would cancel by more than this factor, sum the positive series instead.
_MAX_LOSS = 10.0
# Below this log value C underflows (and would only create slow denormals): return 0.
_LOG_TINY = -740.0


def stirling_delta(zeta: float) -> float:
    """delta(zeta) = ln Gamma(zeta+1) - [zeta ln zeta - zeta + ln sqrt(2 pi zeta)], without cancellation."""
    z = float(zeta)
    if z >= 12.0:
        # Stirling series; the next term (691/360360 z^-11) is below 1e-15 relative here.
        iz = 1.0 / z
        iz2 = iz * iz
        return iz * (1 / 12 - iz2 * (1 / 360 - iz2 * (1 / 1260 - iz2 * (1 / 1680 - iz2 * (1 / 1188)))))
    return float(gammaln(z + 1.0) - (z * math.log(z) - z + 0.5 * math.log(2 * math.pi * z)))


def _check(zeta: float, form: str) -> None:
    if form not in FORMS:
        raise ValueError(f"rate form must be one of {FORMS}, got {form!r}")
    if not (zeta > 0):
        raise ValueError(f"zeta must be > 0 (got {zeta!r})")


def _log_B(a: np.ndarray, zeta: float, delta: float) -> np.ndarray:
    """ln B(a) with B = (zeta a)^(zeta+1) e^(-zeta a) / (zeta Gamma(zeta+1)), for a > 0.

    Written as zeta (ln a - a + 1) + ln a - ln sqrt(2 pi zeta) - delta so that no large terms cancel.
    """
    la = np.log(a)
    return zeta * (la - (a - 1.0)) + la - (0.5 * math.log(2 * math.pi * zeta) + delta)


def _series_T(a: np.ndarray, zeta: float) -> np.ndarray:
    """T(a) = sum_{k>=0} (k+1) x^(k+1) / (zeta+1)_(k+2), x = zeta a (positive terms; used for a < 1)."""
    x = zeta * a
    out = np.zeros_like(a)
    term = x / ((zeta + 1.0) * (zeta + 2.0))  # k = 0: x / ((zeta+1)(zeta+2))
    k0 = 0
    block = 64
    while True:
        k = np.arange(k0, k0 + block, dtype=float)
        # ratio of successive x^(k+1)/(zeta+1)_(k+2): x / (zeta + k + 3)
        ratios = x[:, None] / (zeta + k[None, :] + 3.0)
        t = term[:, None] * np.cumprod(np.concatenate([np.ones((x.size, 1)), ratios[:, :-1]], axis=1), axis=1)
        contrib = t * (k[None, :] + 1.0)
        out += contrib.sum(axis=1)
        term = t[:, -1] * ratios[:, -1]
        if np.all(contrib[:, -1] <= 1e-17 * out) or k0 > 200000:
            return out
        k0 += block


def C(s, zeta: float, form: str = "paper"):
    """The STZ rate function C(s; zeta), eq. 12 (``form="paper"``) or its exact gamma-integral form.

    ``s`` is the stress in units of the flow stress (any sign; C is even), ``zeta`` > 0 (``np.inf`` gives the
    limit max(|s| - 1, 0)).  Relative accuracy about 1e-12 for zeta in [1, 1e4], |s| in [0, 10].
    """
    _check(zeta, form)
    a = np.abs(np.asarray(s, dtype=float))
    scalar = a.ndim == 0
    a = np.atleast_1d(a)
    if math.isinf(zeta):
        out = np.maximum(a - 1.0, 0.0)
        return out[0] if scalar else out
    z = float(zeta)
    delta = stirling_delta(z)
    c = math.expm1(delta) if form == "paper" else 0.0
    out = np.zeros_like(a)
    pos = a > 0
    if np.any(pos):
        ap = a[pos]
        lB = _log_B(ap, z, delta)
        # Estimated cancellation factor of the direct formula: 1/(c + T), T ~ a / (zeta (1-a)^2).
        with np.errstate(divide="ignore"):
            t_est = np.where(ap < 1.0, ap / (z * (1.0 - ap) ** 2), np.inf)
        use_series = (c + t_est) * _MAX_LOSS < 1.0
        res = np.empty_like(ap)
        d = ~use_series
        if np.any(d):
            ad = ap[d]
            lA = lB[d] + (delta if form == "paper" else 0.0)
            A = np.exp(np.maximum(lA, _LOG_TINY)) * (lA > _LOG_TINY)
            res[d] = A + (ad - 1.0 - 1.0 / z) * gammainc(z + 1.0, z * ad)
        if np.any(use_series):
            as_ = ap[use_series]
            lBs = lB[use_series]
            keep = lBs > _LOG_TINY - 50.0  # the series factor is < 1 here, so C < B
            val = np.zeros_like(as_)
            if np.any(keep):
                val[keep] = np.exp(lBs[keep]) * (c + _series_T(as_[keep], z))
            res[use_series] = val
        out[pos] = np.maximum(res, 0.0)
    return out[0] if scalar else out


def dC_ds(s, zeta: float, form: str = "paper"):
    """dC/ds of eq. 12 (or of the exact form, where it is P(zeta+1, zeta|s|) sign(s)).

    For the paper's form: dC/d|s| = P(zeta+1, zeta|s|) + expm1(delta) B(|s|) ((zeta+1)/|s| - zeta).
    """
    _check(zeta, form)
    s_arr = np.asarray(s, dtype=float)
    scalar = s_arr.ndim == 0
    s_arr = np.atleast_1d(s_arr)
    a = np.abs(s_arr)
    sg = np.sign(s_arr)
    if math.isinf(zeta):
        out = np.where(a > 1.0, 1.0, np.where(a == 1.0, 0.5, 0.0)) * sg
        return out[0] if scalar else out
    z = float(zeta)
    out = gammainc(z + 1.0, z * a)
    if form == "paper":
        delta = stirling_delta(z)
        pos = a > 0
        if np.any(pos):
            ap = a[pos]
            lB = _log_B(ap, z, delta)
            B = np.exp(np.maximum(lB, _LOG_TINY)) * (lB > _LOG_TINY)
            out[pos] += math.expm1(delta) * B * ((z + 1.0) / ap - z)
    out = out * sg
    return out[0] if scalar else out


class RateTable:
    """C and dC/d|s| for one (zeta, form), evaluated fast for the integrator (no input checks).

    Uses the direct formula everywhere (relative error grows like the cancellation factor, at most about
    12 zeta for the paper's form, i.e. 1e-11 at zeta = 1e4, far inside the solver's tolerances), clipped at 0.
    """

    __slots__ = ("zeta", "form", "a1", "c1", "lconst", "lconst_A", "c", "inf")

    def __init__(self, zeta: float, form: str = "paper"):
        _check(zeta, form)
        self.zeta = float(zeta)
        self.form = form
        self.inf = math.isinf(self.zeta)
        if not self.inf:
            delta = stirling_delta(self.zeta)
            self.a1 = self.zeta + 1.0
            self.c1 = 1.0 + 1.0 / self.zeta
            self.lconst = 0.5 * math.log(2 * math.pi * self.zeta) + delta  # ln B offset
            self.lconst_A = self.lconst - (delta if form == "paper" else 0.0)
            self.c = math.expm1(delta) if form == "paper" else 0.0

    def value(self, a: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """scale * C(a) for a = |s| > 0 (callers handle a = 0, where C = 0)."""
        if self.inf:
            return scale * np.maximum(a - 1.0, 0.0)
        z = self.zeta
        # ln(scale A) = zeta (ln a - a + 1) + ln a + const, in this order so that no large terms cancel;
        # exp underflows quietly to 0 far below yield
        la = np.log(a)
        lA = la - a
        lA += 1.0
        lA *= z
        lA += la
        lA += math.log(scale) - self.lconst_A
        Cv = np.exp(lA, out=lA)
        P = gammainc(self.a1, a * z)
        t = a * scale
        t -= scale * self.c1
        P *= t
        Cv += P
        return np.maximum(Cv, 0.0, out=Cv)

    def value_and_slope(self, a: np.ndarray):
        """(C(a), dC/da) for a = |s| > 0."""
        if self.inf:
            return np.maximum(a - 1.0, 0.0), (a > 1.0).astype(float)
        z = self.zeta
        la = np.log(a)
        lA = z * (la - a + 1.0) + la - self.lconst_A
        A = np.exp(lA)
        P = gammainc(self.a1, z * a)
        Cv = A + (a - self.c1) * P
        np.maximum(Cv, 0.0, out=Cv)
        if self.c:
            # A - B = A (1 - e^-delta) = A c / (1 + c)
            dC = P + A * (self.c / (1.0 + self.c)) * ((z + 1.0) / a - z)
        else:
            dC = P
        return Cv, dC
