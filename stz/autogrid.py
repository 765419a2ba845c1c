"""The automatic grid of ``stz.solve`` (grid="auto", the default): the spatial grid and the time tolerance
chosen by measurement for each solve, so that the returned solution's error is within rtol without buying
much more accuracy than asked (docs/solver.md has the measurements behind the constants).
"""
from __future__ import annotations

import math
import warnings

from . import solver as _s
from . import steady

# shares of rtol aimed at in space and in time (their sum leaves room for the estimates' own errors)
SPACE_SHARE = 0.4
TIME_SHARE = 0.4
LOOSE = 30.0          # the grid comparisons run at this many times the nominal local tolerance ...
LOOSE_CAP = 5e-5      # ... but not looser than this
BETA = 0.9            # global time error ~ itol^BETA (0.88-0.91 measured on four cases, 1e-6 <= rtol <= 1e-4)
Q_MAX = 8             # most Gauss-Lobatto nodes per panel


N_BASE = 8             # the rungs refine the panels of the Simpson grid of this many intervals


def ladder():
    """The candidate grids (refine, order), coarse to fine: the base grid's panels with 3 (Simpson) to
    Q_MAX Gauss-Lobatto nodes, then twice, four times ... its panels with 6 to Q_MAX nodes (fewer would
    not be finer than the rung before).  Every rung refines every piece between cuts, and the error falls
    about geometrically along it."""
    refine = 1
    while True:
        for q in range(3 if refine == 1 else 6, Q_MAX + 1):
            yield refine, q
        refine *= 2


def solve_auto(p, cell, m0, seg, tau, radii, rtol, max_steps, max_intervals, warn):
    """The automatic grid: the returned solution is one solve on the grid and at the time tolerance chosen
    by two measurements.

    1. Space: the rungs of ``ladder`` (Gauss-Lobatto panels between the output radii, the steady yield
       radius r_f and the edge of the sub-yield transition r_f (1 + 4 / (k sqrt(zeta))), k the local
       exponent of the stress law) are solved in turn at a loose time tolerance.  The step sequence hardly
       depends on the grid (measured: the same number of steps, and grid differences equal to 3 digits for
       rtol from 1e-4 to 1e-9), so the difference d of two rungs is their spatial difference, not a time
       error.  With the rung-to-rung ratio rho of the errors (observed from two differences; 1/2 before)
       the coarser rung's error is d / (1 - rho); the first rung within SPACE_SHARE rtol is taken (or the
       finer one, when rho times that error is within half of it).
    2. Time: the coarsest grid again at 1/5 of the loose tolerance; the global time error grows as
       itol^BETA, which gives the tolerance whose time error fills the rest of (SPACE_SHARE + TIME_SHARE)
       rtol.
    3. One solve on that grid at that tolerance; info["err_space"], info["err_time"] are the estimates.
    """
    itol_n = _s._ITOL * rtol
    itol_l = max(itol_n, min(LOOSE * itol_n, LOOSE_CAP))
    r_f, width = _zones(p, cell)
    rad = tuple(radii.tolist())
    law = _s._law_only(p)
    target = SPACE_SHARE * rtol

    def spec(rung, err=math.nan):
        return _s.GridSpec(N_BASE, r_f, width, err_space=err, order=rung[1], refine=rung[0])

    def size(rung):
        return _s._layout(law, cell, rad, spec(rung))[0].n

    def loose(rung):
        return _s._solve_on(p, cell, m0, seg, tau, radii, spec(rung), itol_l, max_steps)

    rungs = ladder()
    first = next(rungs)
    levels = [(first, size(first), loose(first))]
    chosen, e_star, met, d_prev = None, math.nan, True, None
    for rung in rungs:
        if size(rung) - 1 > max_intervals:
            break
        s = loose(rung)
        d = _s.difference(levels[-1][2], s)
        levels.append((rung, size(rung), s))
        if d == 0.0:                                     # no spatial error at all (e.g. no plastic flow)
            chosen, e_star = levels[-2][0], 0.0
            break
        rho = 0.5 if d_prev is None else min(0.8, max(0.02, d / d_prev))
        e_coarse = d / (1.0 - rho)
        if e_coarse <= target:
            chosen, e_star = levels[-2][0], e_coarse
            break
        if d_prev is not None and rho * e_coarse <= 0.5 * target:
            chosen, e_star = rung, rho * e_coarse
            break
        d_prev = d
    if chosen is None:
        chosen, met = levels[-1][0], False
        e_star = rho * e_coarse if len(levels) > 1 else math.nan
    err_time, itol = _time_tolerance(p, cell, m0, seg, tau, radii, spec(first), levels[0][2], itol_l, rtol,
                                     e_star if math.isfinite(e_star) else 0.0, max_steps)
    sol = _s._solve_on(p, cell, m0, seg, tau, radii, spec(chosen), itol, max_steps)
    met = met and e_star + err_time <= rtol
    sol.grid = spec(chosen, e_star)
    sol.info = {"rtol": rtol, "n_intervals": sol.n_grid - 1, "grid": "auto", "err_space": e_star,
                "err_time": err_time, "rtol_met": met, "method": "rodas4", "order": chosen[1]}
    if not met and warn:
        warnings.warn(f"stz.solve could not meet rtol={rtol:g}: estimated spatial error {e_star:.2g} on "
                      f"{sol.n_grid - 1} intervals of order {chosen[1]} (max_intervals={max_intervals}), time error "
                      f"{err_time:.2g}", _s.SpaceToleranceWarning, stacklevel=4)
    return sol


def _zones(p, cell):
    """(r_f, width) of the automatic grid: the steady yield radius and the sub-yield transition
    [r_f, r_f (1 + width)], width = 4 / (k sqrt(zeta)) with k = -d ln g / d ln r at r_f (the transition is
    ~4/sqrt(zeta) wide in s, and ds/s = -k dr/r)."""
    r_f, width = _s._adaptive_zones(p, cell, snap=False)
    if r_f is None:
        return None, 0.0
    sh = steady.shape(p, cell)
    h = 1e-4 * r_f
    k = -(math.log(float(sh.g(r_f + h))) - math.log(float(sh.g(r_f - h)))) / (math.log(r_f + h) - math.log(r_f - h))
    return r_f, max(width / max(k, 0.5), 0.005)


def _time_tolerance(p, cell, m0, seg, tau, radii, spec0, loose0, itol_l, rtol, e_space, max_steps):
    """(estimated time error, local tolerance) of the final solve: e_t(itol) = c itol^BETA with c from the
    coarsest grid at itol_l and at itol_l / 5 (e_t(itol_l) - e_t(itol_l / 5) = (1 - 5^-BETA) e_t(itol_l));
    the time error hardly depends on the grid."""
    tight = _s._solve_on(p, cell, m0, seg, tau, radii, spec0, itol_l / 5.0, max_steps)
    e_loose = _s.difference(loose0, tight) / (1.0 - 5.0 ** -BETA)
    t_target = max(TIME_SHARE * rtol, (SPACE_SHARE + TIME_SHARE) * rtol - e_space)
    itol = itol_l if e_loose <= t_target else max(itol_l * (t_target / e_loose) ** (1.0 / BETA), 1e-15)
    return e_loose * (itol / itol_l) ** BETA, itol
