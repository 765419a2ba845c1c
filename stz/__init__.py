"""Athermal STZ model of granular shear reversal in a Taylor-Couette cell (Falk, Toiya, Losert).

Public API::

    p = stz.Params(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0, stress_law="1/r", rate_form="paper")
    cell = stz.Cell(r_in=0.102, r_out=0.146)
    sol = stz.solve(p, cell, m0=-1.0, segments=[-2.0, "stop", 0.5], tau=..., radii=..., rtol=1e-6,
                    engine="numba")   # or engine="numpy": the reference path (stz.rodas, stz.couette)
    stz.rate.C(s, zeta, form), stz.rate.dC_ds(s, zeta, form)           # eq. 12
    stz.steady.eps_inf(s, m0, lam), stz.steady.rate_inf(s, lam, gamma, zeta)   # eqs. 21, 22
    stz.steady.r_f(p, cell)                                             # yield radius in steady flow
"""
from . import rate, steady
from .model import Cell, Params, SolverError
from .solver import Solution, solve

__all__ = ["Params", "Cell", "SolverError", "Solution", "solve", "rate", "steady"]
