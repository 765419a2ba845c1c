"""Issues 9 and 20: at default settings stz.solve meets rtol = 1e-6 (s_in and u relative, m absolute) against
a converged reference, on every stress law and the extreme cases, with an achieved error of at least 0.1 rtol
(it does not buy much more accuracy than asked), and reports estimates that hold (the true error at most 3x
them; docs/solver.md has the table).

Reference: the same equations at rtol 1e-9 (1e-11 at gamma = 1e6) on a far finer grid (``reference``).
"""
import numpy as np
import pytest

import stz
from stz import autogrid
from stz.solver import GridSpec

BASE = dict(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
CELL = stz.CouetteCell(0.102, 0.146)
RADII = np.linspace(CELL.r_in, CELL.r_out, 5)
TAU = np.linspace(0.0, 1.0, 11)
REVERSAL = [0.5, "stop", -0.5]
_TR = np.linspace(0.100, 0.148, 13)
LAWS = {"1/r": {}, "1/r2": {"stress_law": "1/r2"}, "k=3": {"stress_law": "power", "k": 3.0},
        "table r^-6": {"stress_law": "table", "table_r": tuple(_TR), "table_g": tuple((CELL.r_in / _TR) ** 6)}}

EXTREMES = ([("zeta", v) for v in (1.0, 10.0, 1e3, 1e4)] + [("gamma", v) for v in (1e2, 1e4, 1e6)]
            + [("lam", v) for v in (1e-4, 1e-2, 0.5)] + [("mu_over_sf", v) for v in (10.0, 1e3, 1e4)])
CASES = ([(law, "paper, one segment", {}, -1.0, [1.0]) for law in LAWS]
         + [(law, "paper, m0 = +1, negative drive, stop, reversal", {}, 1.0, [-0.5, "stop", 0.5]) for law in LAWS]
         + [(law, "zeta 1e4, gamma 1e5, lambda 0.01", {"zeta": 1e4, "gamma": 1e5, "lam": 0.01}, -1.0, [1.0])
            for law in LAWS]
         + [(law, f"{k}={v:g}", {k: v}, -1.0, REVERSAL) for law in ("1/r", "1/r2") for k, v in EXTREMES]
         + [(law, f"{k}={v:g}", {k: v}, -1.0, REVERSAL) for law in ("k=3", "table r^-6")
            for k, v in (("zeta", 1e4), ("gamma", 1e6), ("lam", 0.5), ("mu_over_sf", 1e4), ("zeta", 1.0))])


def reference_setting(p):
    """(refine, rtol) of the reference: Gauss-Lobatto panels of 8 nodes, ``refine`` x the automatic grid's base
    panels, at rtol.  Refine 8 at rtol 1e-9 (~400 nodes) agrees with refine 16 to 0.005 rtol and with rtol
    1e-11 to 0.008 rtol on 43 of the 48 cases; on the other five it was off by 0.08-0.58 rtol
    (docs/solver.md): at gamma = 1e6 (a fast m mode: its time error at 1e-9 is up to 0.36 rtol, and the
    grid converges slowly) refine 32 at rtol 1e-11 (against refine 64: 0.0005-0.07 rtol), and for the r^-6
    table at zeta = 1 refine 16 (against 32: 0.003 rtol)."""
    if p.gamma >= 1e6:
        return 32, 1e-11
    if p.stress_law == "table" and p.zeta <= 1.0:
        return 16, 1e-9
    return 8, 1e-9


def reference(p, m0, segments):
    """The converged reference of a case (``reference_setting``); it agrees with composite Simpson on 2048
    intervals to 1e-10 where that is converged (the paper case with a reversal, k = 3 at zeta = 1e4);
    Simpson 2048 itself is 5e-7 off for the r^-6 table at mu/s_f = 1e4 (1024 vs 2048)."""
    r_f, width = autogrid._zones(p, CELL)
    refine, rtol = reference_setting(p)
    return stz.solve(p, CELL, m0, segments, TAU, RADII, rtol=rtol,
                     grid=GridSpec(autogrid.N_BASE, r_f, width, order=8, refine=refine))


@pytest.mark.parametrize("law,name,kw,m0,segments", CASES, ids=[f"{c[0]}: {c[1]}" for c in CASES])
def test_default_settings_meet_rtol(law, name, kw, m0, segments):
    p = stz.Params(**{**BASE, **kw, **LAWS[law]})
    sol = stz.solve(p, CELL, m0, segments, TAU, RADII)
    err = stz.difference(sol, reference(p, m0, segments))
    assert sol.info["rtol_met"], sol.info
    assert err <= 1e-6, (err, sol.info)
    # ... without buying much more accuracy than asked (issue 20: within [0.1, 1] x rtol, every case)
    assert err >= 0.1e-6, (err, sol.info)
    # the estimate is of the right size: the true error is not far above it (3x: the time estimate comes
    # from a coarse probe grid, whose time error is up to 3x below the chosen grid's; measured at most 1.93x)
    assert err <= 3.0 * (sol.info["err_space"] + sol.info["err_time"]) + 1e-9
    assert np.all(np.abs(sol.m) <= 1.0)


def test_m0_plus_one_forward_is_exact_at_default():
    p = stz.Params(**BASE)
    sol = stz.solve(p, CELL, 1.0, [1.0], TAU, RADII)
    assert np.all(sol.eps == 0.0) and sol.info["err_space"] == 0.0 and sol.info["rtol_met"]


if __name__ == "__main__":
    # the table of docs/solver.md: PYTHONPATH=. python tests/stz/test_default_accuracy.py
    print("| law | case | error / rtol | est. space | est. time | nodes | order | corrected by |")
    for law, name, kw, m0, segments in CASES:
        p = stz.Params(**{**BASE, **kw, **LAWS[law]})
        sol = stz.solve(p, CELL, m0, segments, TAU, RADII)
        err = stz.difference(sol, reference(p, m0, segments))
        i = sol.info
        print(f"| {law} | {name} | {err / 1e-6:.2f} | {i['err_space'] / 1e-6:.2f} | {i['err_time'] / 1e-6:.2f} | "
              f"{sol.n_grid} | {i['order']} | {i['corrected_by'] or '-'} |", flush=True)
