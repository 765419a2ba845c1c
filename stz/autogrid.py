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
SPACE_SHARE = 0.35
TIME_SHARE = 0.35
LOOSE = 30.0          # the grid comparisons run at this many times the nominal local tolerance ...
LOOSE_CAP = 5e-5      # ... but not looser than this
BETA = 0.9            # global time error ~ itol^beta: 0.88-0.91 on four cases for 1e-6 <= rtol <= 1e-4 (1.07 at
BETA_MIN = 0.7        # gamma = 1e6); a solve measures it and uses the smaller of the two, not below BETA_MIN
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


class _Rungs:
    """The ladder's rungs up to max_intervals, each finer than the one before, built as they are asked for."""

    def __init__(self, max_intervals, size):
        self._it, self._size, self._max = ladder(), size, max_intervals
        self._list, self._last, self._done = [], 0, False

    def has(self, j):
        while len(self._list) <= j and not self._done:
            rung = next(self._it)
            n = self._size(rung)
            if n - 1 > self._max:
                self._done = True
            elif n > self._last:
                self._list.append(rung)
                self._last = n
        return j < len(self._list)

    def __getitem__(self, j):
        self.has(j)
        return self._list[j]


def solve_auto(p, cell, m0, seg, tau, radii, rtol, max_steps, max_intervals, warn):
    """The automatic grid: the returned solution is one solve on the grid and at the time tolerance chosen
    by two measurements.

    1. Space: the rungs of ``ladder`` (Gauss-Lobatto panels between the output radii, the steady yield
       radius r_f and the edge of the sub-yield transition r_f (1 + 4 / (k sqrt(zeta))), k the local
       exponent of the stress law) are solved in turn at a loose time tolerance.  The step sequence hardly
       depends on the grid (measured: the same number of steps, and grid differences equal to 3 digits for
       rtol from 1e-4 to 1e-9), so the difference d of two rungs is their spatial difference, not a time
       error.  With the rung-to-rung ratio rho of the errors (observed from two differences; 1/2 before)
       the coarser rung's error is d / (1 - rho) (rho within [0.02, 0.8]); the first rung within
       SPACE_SHARE rtol is taken (never one predicted but not compared: the ratio is erratic at times,
       e.g. 0.03 then 0.66 on the paper case with a reversal).
    2. Time: the coarsest grid again at 1/5 and 1/25 of the loose tolerance; the global time error grows
       as itol^beta (``_time_tolerance``), which gives the tolerance whose time error fills the rest of
       (SPACE_SHARE + TIME_SHARE) rtol, but at most the nominal 0.5 rtol.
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

    rungs = _Rungs(max_intervals, size)
    levels = [(0, loose(rungs[0]))]            # (index in rungs, loose solution)
    chosen, e_star, met, rho, e_coarse = None, math.nan, True, 0.5, math.nan
    d_prev = None
    j = 1
    while rungs.has(j):
        s = loose(rungs[j])
        d = _s.difference(levels[-1][1], s)
        levels.append((j, s))
        if d == 0.0:                               # no spatial error at all (e.g. no plastic flow)
            chosen, e_star = rungs[j - 1], 0.0
            break
        if d_prev is not None:
            rho = min(0.8, max(0.02, d / d_prev))
        e_coarse = d / (1.0 - rho)
        if e_coarse <= target:
            chosen, e_star = rungs[j - 1], e_coarse
            break
        d_prev = d
        j += 1   # (skipping rungs on the observed ratio was tried: the ratio is too erratic, it cost more)
    if chosen is None:
        chosen, met = rungs[levels[-1][0]], False
        e_star = rho * e_coarse if len(levels) > 1 else math.nan
    err_time, itol = _time_tolerance(p, cell, m0, seg, tau, radii, spec(rungs[0]), levels[0][1], itol_l, rtol,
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
    """(estimated time error, local tolerance) of the final solve, from the coarsest grid at itol_l,
    itol_l / 5 and itol_l / 25 (the time error hardly depends on the grid).  With e_t(itol) = c itol^beta,
    e_t(itol) - e_t(itol / 5) = c itol^beta (1 - 5^-beta): each of the two differences gives c; the larger
    is used, with beta = min(BETA, the measured one): a measured beta above BETA (the two differences are
    small and noisy) once let a table-law solve miss rtol by 20 %."""
    mid = _s._solve_on(p, cell, m0, seg, tau, radii, spec0, itol_l / 5.0, max_steps)
    tight = _s._solve_on(p, cell, m0, seg, tau, radii, spec0, itol_l / 25.0, max_steps)
    d1, d2 = _s.difference(loose0, mid), _s.difference(mid, tight)
    beta = BETA if not (d1 > 0 and d2 > 0) else min(BETA, max(BETA_MIN, math.log(d1 / d2) / math.log(5.0)))
    c = max(d1 / itol_l ** beta, d2 / (itol_l / 5.0) ** beta) / (1.0 - 5.0 ** -beta)
    t_target = max(TIME_SHARE * rtol, (SPACE_SHARE + TIME_SHARE) * rtol - e_space)
    # at most the nominal tolerance: the time error transfers from the coarsest grid to a finer one only
    # within a factor ~3 (lambda = 1e-4: 3e-7 on 13 nodes, 1e-6 on 17 at the loose tolerance)
    itol = _s._ITOL * rtol if c == 0.0 else min(_s._ITOL * rtol, max((t_target / c) ** (1.0 / beta), 1e-15))
    return c * itol ** beta, itol
