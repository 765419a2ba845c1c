"""Steady states of the STZ equations: eqs. 21 and 22, the constant-stress solution they come from, and
the steady flow of the Couette cell (s_in and the yield radius r_f).

Signs: for s < 0 the equations are mirrored (s -> -s, m -> -m, eps -> -eps); every function here takes a
signed s and returns signed strains and rates.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq

from . import rate as _rate
from .model import Cell, Params


def eps_inf(s, m0, lam):
    """Eq. 21: final plastic strain under a constant stress |s| < 1, starting from m = m0 with eps = 0.

    eps_inf = (lam/s) ln((1 - s m0)/(1 - |s|)) (signed), evaluated as log1p(|s| (1 - sign(s) m0)/(1 - |s|))
    so that small s and m0 -> sign(s) lose nothing.  s = 0 gives 0 (no stress, no flow; the limit s -> 0+
    is lam (1 - m0)); |s| >= 1 gives +-inf (flow never stops) unless m0 = sign(s), a fixed point (0).
    """
    s = np.asarray(s, dtype=float)
    m0 = np.asarray(m0, dtype=float)
    lam = float(lam)
    s, m0 = np.broadcast_arrays(s, m0)
    a = np.abs(s)
    sg = np.sign(s)
    bias = 1.0 - sg * m0  # in [0, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        val = sg * lam / a * np.log1p(a * bias / (1.0 - a))
        val = np.where(a >= 1.0, sg * np.inf, val)
    val = np.where((bias == 0.0) | (a == 0.0), 0.0, val)
    return val[()] if val.ndim == 0 else val


def rate_inf(s, lam, gamma, zeta, form: str = "paper"):
    """Eq. 22: steady plastic strain rate per radian, lam gamma C(s) (|s| - 1)/|s| (signed), for |s| > 1; 0 below."""
    s = np.asarray(s, dtype=float)
    a = np.abs(s)
    with np.errstate(divide="ignore", invalid="ignore"):
        val = np.sign(s) * float(lam) * float(gamma) * _rate.C(s, zeta, form) * (a - 1.0) / a
    val = np.where(a > 1.0, val, 0.0)
    return val[()] if val.ndim == 0 else val


def creep(s: float, m0: float, lam: float, gamma: float, zeta: float, tau, form: str = "paper"):
    """Exact solution of eqs. 19-20 at constant stress s from eps = 0, m = m0: returns (eps(tau), m(tau)).

    With sigma = sign(s), a = |s|, mu = sigma m and R = (1 - a mu0)/(1 - mu0) exp((1 - a) gamma C tau):
    (1 - a mu)/(1 - mu) = R, so mu = (R - 1)/(R - a) and eps = sigma (lam/a) ln((1 - a mu0)/(1 - a mu)).
    Its tau -> infinity limits are eq. 21 (a < 1) and eq. 22 (a > 1).
    """
    tau = np.asarray(tau, dtype=float)
    sg = math.copysign(1.0, s) if s != 0 else 0.0
    a = abs(float(s))
    mu0 = sg * float(m0)
    if a == 0.0 or mu0 == 1.0:
        return np.zeros_like(tau), np.full_like(tau, m0)
    c = float(_rate.C(a, zeta, form))
    if a == 1.0:
        # d(1 - mu)/dtau = -gamma C (1 - mu)^2: algebraic approach to the fixed point
        one_minus_mu = 1.0 / (1.0 / (1.0 - mu0) + gamma * c * tau)
        mu = 1.0 - one_minus_mu
        one_minus_amu = one_minus_mu
    elif a < 1.0:
        # x = 1/R -> 0; no overflow for long times
        x = np.exp(-(math.log((1.0 - a * mu0) / (1.0 - mu0)) + (1.0 - a) * gamma * c * tau))
        mu = (1.0 - x) / (1.0 - a * x)
        one_minus_amu = (1.0 - a) / (1.0 - a * x)
    else:
        R = np.exp(math.log((1.0 - a * mu0) / (1.0 - mu0)) + (1.0 - a) * gamma * c * tau)  # -> 0
        mu = (R - 1.0) / (R - a)
        one_minus_amu = R * (1.0 - a) / (R - a)
    eps = sg * lam / a * np.log((1.0 - a * mu0) / one_minus_amu)
    return eps, sg * mu


def _flow_integral(s_in: float, p: Params, cell: Cell) -> float:
    """2 int_{r_in}^{r_out} rate_inf(s(r))/r dr for the steady wall stress s_in (> 1)."""
    law1 = p.stress_law == "1/r"
    r_yield = s_in * cell.r_in if law1 else cell.r_in * math.sqrt(s_in)
    r_hi = min(r_yield, cell.r_out)
    if r_hi <= cell.r_in:
        return 0.0

    def integrand(r):
        g = cell.r_in / r
        s = s_in * (g if law1 else g * g)
        return 2.0 * float(rate_inf(s, p.lam, p.gamma, p.zeta, p.rate_form)) / r

    val, _ = quad(integrand, cell.r_in, r_hi, epsabs=0.0, epsrel=1e-13, limit=200)
    return val


def s_in_inf(p: Params, cell: Cell) -> float:
    """Steady inner-wall stress (units of s_f) under steady positive drive: the root of
    2 int rate_inf(s(r))/r dr = 1 (d s_in/dTheta = 0 in eq. 16 with eq. 22's rates)."""
    f = lambda s: _flow_integral(s, p, cell) - 1.0  # noqa: E731
    lo, hi = 1.0, 1.0 + 1e-3
    while f(hi) < 0.0:
        lo, hi = hi, 1.0 + 2.0 * (hi - 1.0)
        if hi > 1e6:
            raise ValueError("no steady flowing state: the flow integral stays below 1")
    return brentq(f, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200)


def r_f(p: Params, cell: Cell) -> float:
    """Yield radius in steady flow, where s(r) = 1: s_in r_in (eq. 15) or r_in sqrt(s_in) (1/r^2 law).

    A value beyond r_out means the whole gap flows.
    """
    s = s_in_inf(p, cell)
    return s * cell.r_in if p.stress_law == "1/r" else cell.r_in * math.sqrt(s)


def r_f_estimate(p: Params, cell: Cell, n_nodes: int = 24) -> float:
    """Cheap r_f (relative accuracy ~1e-4 while r_f is inside the cell) for placing the grid; ``r_f`` is
    the accurate value.

    With s(r) = s_in r_in/r the flow balance is a single integral over s:
    2 lam gamma int_1^S C(s) (s - 1)/s^2 ds = 1 (1/r law; lam gamma for the 1/r^2 law), S = s_in.
    """
    S = _steady_wall_stress_estimate(p.zeta, p.rate_form, p.lam * p.gamma * (2.0 if p.stress_law == "1/r" else 1.0),
                                     n_nodes)
    return S * cell.r_in if p.stress_law == "1/r" else cell.r_in * math.sqrt(S)


@lru_cache(maxsize=8)
def _gauss_legendre(n: int):
    return np.polynomial.legendre.leggauss(n)


@lru_cache(maxsize=256)
def _steady_wall_stress_estimate(zeta: float, form: str, scale: float, n_nodes: int) -> float:
    xg, wg = _gauss_legendre(n_nodes)
    tab = _rate.RateTable(zeta, form)
    target = 1.0 / scale

    def F(S):
        s = 1.0 + 0.5 * (S - 1.0) * (xg + 1.0)
        return 0.5 * (S - 1.0) * float(np.dot(wg, tab.value(s) * (s - 1.0) / (s * s))) - target

    hi = 1.01
    while F(hi) < 0.0:
        hi = 1.0 + 2.0 * (hi - 1.0)
        if hi > 1e6:
            return math.inf
    return brentq(F, 1.0, hi, rtol=1e-5)
