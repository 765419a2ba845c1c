"""The automatic grid of ``stz.solve`` (grid="auto", the default): the spatial grid and the time tolerance
chosen by measurement for each solve, so that the returned solution's error is within rtol without buying
much more accuracy than asked (docs/solver.md has the measurements behind the constants).
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from . import solver as _s
from . import steady

# shares of rtol aimed at in space and in time (their sum leaves room for the estimates' own errors)
SPACE_SHARE = 0.35
TIME_SHARE = 0.35
LOOSE = 30.0          # the grid comparisons run at this many times the nominal local tolerance ...
LOOSE_CAP = 5e-5      # ... but not looser than this
BETA = 0.9            # global time error ~ itol^beta: 0.88-0.91 on four cases for 1e-6 <= rtol <= 1e-4 (1.07 at
BETA_MIN = 0.7        # gamma = 1e6); a solve measures it and uses the smaller of the two, not below BETA_MIN
Q_LADDER = 7          # Gauss-Lobatto nodes per panel of the refined rungs
LADDER_ITOL = 1e-3    # the ladder's common step sequence: the coarsest rung at this local tolerance
RHO_MIN, RHO_MAX = 0.1, 0.8   # the rung-to-rung error ratio assumed is within these
CORR_NOISE = 0.05     # the rung difference's own error, as a share of it (measured 0.1-0.5 % at itol 1e-3)
PROBE_RADII = 7       # the time probe reports at most this many output radii
N_TIME_MAX = 4        # probe solves at itol_l, itol_l / TIME_RATIO, ... (at most)
TIME_RATIO = 10.0
ITOL_CAP = 30.0       # the final local tolerance: at most this many times the nominal (= itol_l) ...
TRANSFER = 3.0        # ... and above the nominal only with this margin on the probe's time error
COARSEN_BELOW = 0.25  # a solve whose estimates add up to less than this share of rtol is coarsened ...
COARSEN_TOTAL = 0.6   # ... to the coarsest plan whose estimates add up to at most this share
LOOSEN = 3.0          # a solve whose time tolerance is at its cap with a time error below LOOSEN_BELOW rtol is
LOOSEN_BELOW = 0.15   # solved again at LOOSEN times the tolerance (see solve_auto)
SPLIT_BELOW = 0.4     # a plan of split steps whose estimates add up to less than this share of rtol tries coarser
                      # rungs on its own (tight) step sequence (``_coarsen_split``), kept within COARSEN_TOTAL


N_BASE = 8             # the rungs refine the panels of the Simpson grid of this many intervals


def ladder():
    """The candidate grids (refine, order), coarse to fine: the base grid's panels with 3 (Simpson), 4, 5
    and 7 Gauss-Lobatto nodes, then twice, four times ... its panels with 7 nodes.  Every rung refines
    every piece between cuts and cuts the error by 2-25 (docs/solver.md).  Orders 6 and 8 are left out:
    with the knee of C at r_f they often gain almost nothing over 5 and 7 (1/r, 7 radii: 5.6e-6 -> 4.6e-6,
    3.9e-7 -> 3.4e-7), and a weak rung makes the next difference, and so the error estimate, too small."""
    yield from ((1, 3), (1, 4), (1, 5))
    refine = 1
    while True:
        yield refine, Q_LADDER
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
    """The automatic grid: one solve on a grid and at a time tolerance chosen by two measurements, plus the
    spatial correction measured by the first.

    1. Space (``_ladder``): the rungs of ``ladder`` (Gauss-Lobatto panels between the output radii, the
       steady yield radius r_f and the edge of the sub-yield transition) on ONE step sequence, so that
       the difference of two rungs is their spatial difference alone.  It stops at the first rung J whose
       estimated error is within SPACE_SHARE rtol, less the correction's own error.
    2. Time: ``_time_tolerance`` on a small probe grid (at most PROBE_RADII of the output radii).
    3. One solve on rung i at that tolerance, corrected by the difference of the finest rung J and rung i
       on the common step sequence (a two-grid defect correction: the spatial error left is rung J's, plus
       the difference's own time error, a fraction of a per cent of it).  info["err_space"],
       info["err_time"] are the estimates.  sol.grid, the grid to hold (``stz.choose_grid``), is the
       coarsest rung h whose own error, e_J + d(h, J), is within SPACE_SHARE rtol (its err_space): a held
       grid is solved without a correction, and rung J is often 10x more accurate than asked (1/r, 7 radii,
       rtol 1e-3: rung (1, 5), 29 nodes, 3e-5; rung (1, 4), 22 nodes, 5e-5 against the share 3.5e-4).
    4. A plan whose estimates add up to less than COARSEN_BELOW rtol is coarsened (``_coarsen``) to the
       coarsest within COARSEN_TOTAL rtol, and one whose time tolerance is at its cap with a small time error
       is solved again at LOOSEN times it, kept if the measured difference leaves the total within
       COARSEN_TOTAL (zeta = 1e4, the r^-6 table: 0.05-0.10 rtol before, 0.13-0.52 now; docs/solver.md).
    5. With split steps (gamma = 1e6) an uncorrected plan whose estimates add up to less than SPLIT_BELOW rtol
       tries coarser rungs on its own step sequence at the final tolerance (``_coarsen_split``; k = 3 at
       gamma = 1e6: 0.03 -> 0.27 rtol on half the nodes).
    """
    itol_n = _s._ITOL * rtol
    r_f, width = _zones(p, cell)
    rad = tuple(radii.tolist())
    law = _s._law_only(p)

    def spec(rung, err=math.nan):
        return _s.GridSpec(N_BASE, r_f, width, err_space=err, order=rung[1], refine=rung[0])

    def on(rung, itol, **kw):
        return _s._solve_on(p, cell, m0, seg, tau, radii, spec(rung), itol, max_steps, **kw)

    rungs = _Rungs(max_intervals, lambda rung: _s._layout(law, cell, rad, spec(rung))[0].n)
    itol_ladder = max(itol_n, LADDER_ITOL)
    levels, i, e_star, met, (h, e_held), lad = _ladder(on, rungs, itol_ladder, SPACE_SHARE * rtol, max_steps)
    err_time, itol = _time_tolerance(p, cell, m0, seg, tau, radii, (r_f, width), rtol,
                                     e_star if math.isfinite(e_star) else 0.0, max_steps)
    plan = (rungs[i], levels[-1], levels[i]) if i + 1 < len(levels) else (rungs[i], None, None)
    if met and lad is not None and e_star + err_time < COARSEN_BELOW * rtol:
        coarse = _coarsen(on, lad, itol_ladder, COARSEN_TOTAL * rtol - err_time, max_steps)
        if coarse is not None:
            plan, e_star = coarse
    split = lad is not None and lad["split"]
    sol = on(plan[0], itol, record=max_steps if split else 0)
    if plan[1] is not None:
        _correct(sol, plan[1], plan[2])
    elif met and split and e_star + err_time < SPLIT_BELOW * rtol:
        sol, rung, e_star = _coarsen_split(on, lad, plan[0], sol, itol, e_star, COARSEN_TOTAL * rtol - err_time)
        plan = (rung, None, None)
    if met and err_time < LOOSEN_BELOW * rtol and itol >= ITOL_CAP * itol_n * (1.0 - 1e-12):
        # the time tolerance is at its cap and the time error still small (zeta = 1e4, the r^-6 table): the
        # same plan at LOOSEN times the tolerance, kept if its measured difference d from this solve (on
        # this grid, so no probe-to-grid transfer) leaves the total within COARSEN_TOTAL; its time error
        # is then at most err_time + d
        loose = on(plan[0], LOOSEN * itol)
        if plan[1] is not None:
            _correct(loose, plan[1], plan[2])
        d_t = _s.difference(loose, sol)
        if e_star + err_time + d_t <= COARSEN_TOTAL * rtol:
            sol, err_time = loose, err_time + d_t
    met = met and e_star + err_time <= rtol
    sol.grid = spec(rungs[h], e_held)
    sol.info = {"rtol": rtol, "n_intervals": sol.n_grid - 1, "grid": "auto", "err_space": e_star,
                "err_time": err_time, "rtol_met": met, "method": "rodas4", "order": plan[0][1],
                "corrected_by": (plan[1].grid.refine, plan[1].grid.order) if plan[1] is not None else None}
    if not met and warn:
        warnings.warn(f"stz.solve could not meet rtol={rtol:g}: estimated spatial error {e_star:.2g} on "
                      f"{sol.n_grid - 1} intervals of order {plan[0][1]} (max_intervals={max_intervals}), time "
                      f"error {err_time:.2g}", _s.SpaceToleranceWarning, stacklevel=4)
    return sol


def _ladder(on, rungs, itol_ladder, target, max_steps):
    """(solutions of the rungs on the common step sequence, index i of the rung to solve, estimated spatial
    error after the correction by the finest rung solved, met, (index h of the rung to hold, its error),
    what ``_coarsen`` needs: None, or the rungs and their solutions up to the finest, J, with the common
    step sequence, J's estimated error and whether steps were split).

    The coarsest rung is solved at the loose tolerance itol_ladder and its step sequence replayed on the
    others (``stz.rodas_jit._segment``): on a common sequence the time error is (nearly) the same on every
    rung, so the difference d of two rungs is their spatial difference, to 0.5 % at itol 1e-3 (docs/solver.md).
    With the rung-to-rung ratio rho of the differences (the last one, 1/2 before there are two; within
    [RHO_MIN, RHO_MAX]) the finest rung J's error is e_J = rho d / (1 - rho).  The ladder stops
    once e_J + CORR_NOISE d <= target; then i is the coarsest rung with e_J + CORR_NOISE d(i, J) <= target
    (CORR_NOISE d for the difference's own error).
    """
    first = on(rungs[0], itol_ladder, record=max_steps)
    steps = first.steps
    levels = [first]
    ratios, d_prev, e_fine, split = [0.5], None, math.nan, False
    j = 1
    while rungs.has(j):
        s = on(rungs[j], itol_ladder, replay=steps, record=max_steps)
        if s.steps.shape[1] != steps.shape[1]:
            # the finer rung had to split steps (a node's fast mode): the rungs on its sequence
            steps, split = s.steps, True
            levels = [on(rungs[k], itol_ladder, replay=steps) for k in range(j)]
        d = _s.difference(levels[-1], s)
        levels.append(s)
        if d == 0.0:                               # no spatial error at all (e.g. no plastic flow)
            return levels, j - 1, 0.0, True, (j - 1, 0.0), None
        if d_prev is not None:
            ratios.append(d / d_prev)
        # the last ratio (the larger of the last two once steps were split: the ratios then grew along
        # the ladder, 1/r at gamma = 1e6: 0.18, 0.26, 0.40)
        rho = min(RHO_MAX, max(RHO_MIN, max(ratios[-2:]) if split else ratios[-1]))
        e_fine = d * rho / (1.0 - rho)
        lad = {"rungs": [rungs[k] for k in range(j + 1)], "levels": levels, "e_fine": e_fine, "split": split,
               "steps": steps}
        if split and d / (1.0 - rho) <= target:
            # steps split: the rung differences carry more of the loose time error (1/r, gamma = 1e6: 60 %
            # of the difference) -- no correction; rung j - 1 within target on its own
            return levels[:j], j - 1, d / (1.0 - rho), True, (j - 1, d / (1.0 - rho)), lad
        if not split and e_fine + CORR_NOISE * d <= target:
            diff = [_s.difference(lv, s) for lv in levels[:j]] + [0.0]   # d(k, J)
            i = j - 1
            while i > 0 and e_fine + CORR_NOISE * diff[i - 1] <= target:
                i -= 1
            h = j   # the grid to hold: the coarsest rung within target on its own (uncorrected)
            while h > 0 and e_fine + diff[h - 1] <= target:
                h -= 1
            return levels, i, e_fine + CORR_NOISE * diff[i], True, (h, e_fine + diff[h]), lad
        d_prev = d
        j += 1
    return levels, max(0, len(levels) - 2), e_fine, False, (len(levels) - 1, e_fine), None


def _coarsen(on, lad, itol_ladder, budget, max_steps):
    """((rung to solve, fine, coarse level of its correction or None, None), its estimated spatial error) of
    the coarsest plan within ``budget``, or None when there is none coarser than the ladder's.

    The ladder's refined rungs gain 10-60x each at a knee of C (zeta = 1e4, the r^-6 table), so its plan can
    land 10x below its share with no rung between (docs/solver.md).  A rung c's own error is e_J + d(c, J)
    (J the finest rung, both on the common step sequence).  c is the coarsest rung within budget, or the
    rung of 3/4 of its panels when that is within budget too (solved on the common sequence: a finer ladder
    at the price of one solve, only here).  The plan solves rung i <= c corrected by c, within budget with
    CORR_NOISE d(i, c) for the correction's own error; with split steps, c itself, uncorrected."""
    rungs, levels, split = lad["rungs"], lad["levels"], lad["split"]
    top = len(rungs) - (2 if split else 1)      # the rung the ladder's plan solves (split) or corrects by
    fine = levels[-1]
    err = [lad["e_fine"] + _s.difference(lv, fine) for lv in levels[:top]] + [0.0]
    c = next(k for k in range(top + 1) if k == top or err[k] <= budget)
    cands = list(zip(rungs[:c + 1], levels[:c + 1], err[:c + 1]))
    if c >= 1 and rungs[c - 1][1] == rungs[c][1] == Q_LADDER and rungs[c][0] >= 4:
        mid = (3 * rungs[c][0] // 4, Q_LADDER)
        sm = on(mid, itol_ladder, replay=lad["steps"], record=max_steps)
        e_mid = lad["e_fine"] + _s.difference(sm, fine)
        if sm.steps.shape[1] == lad["steps"].shape[1] and e_mid <= budget:   # (no step split: comparable)
            cands[-1] = (mid, sm, e_mid)
    if cands[-1][0] == rungs[top]:
        return None
    rung, lv, e_c = cands[-1]
    if split:
        return (rung, None, None), e_c
    for r_i, lv_i, _ in cands[:-1]:          # the coarsest rung whose correction by c stays within budget
        e_i = e_c + CORR_NOISE * _s.difference(lv_i, lv)
        if e_i <= budget:
            return (r_i, lv, lv_i), e_i
    return (rung, None, None), e_c


def _coarsen_split(on, lad, rung, sol, itol, e_sol, budget):
    """(solution, its rung, its estimated spatial error): the coarsest of at most two coarser rungs whose
    error e_sol + d stays within ``budget``, d measured against ``sol`` (rung ``rung``, error e_sol) on sol's
    own step sequence at the final tolerance itol; or sol itself.

    With split steps (a node's fast mode, gamma = 1e6) the ladder's differences at its loose tolerance carry
    the grid dependence of a time error of up to 100 rtol (k = 3: rungs (8, 7) ... (32, 7) at 97.8-98.0 rtol),
    so its estimates of the coarser rungs are too large and the plan lands 10-30x below rtol (k = 3: rung
    (16, 7), 0.03 rtol).  At the final tolerance the time error is a few per cent of rtol and nearly the same
    on both grids, so d is their spatial difference and e_sol + d bounds the coarser rung's error (triangle
    inequality).  The ladder's rung below ``rung`` first, then (if that is beyond budget) the rung of 3/4
    of its panels: one extra solve when the first is taken."""
    if rung[1] != Q_LADDER:
        return sol, rung, e_sol
    below = [r for r in lad["rungs"] if r[1] == Q_LADDER and r[0] < rung[0]]
    cands = below[-1:]
    if rung[0] % 4 == 0 and (not below or 3 * rung[0] // 4 > below[-1][0]):
        cands.append((3 * rung[0] // 4, Q_LADDER))
    for c in cands:
        s = on(c, itol, replay=sol.steps)
        e = e_sol + _s.difference(s, sol)
        if e <= budget:
            return s, c, e
    return sol, rung, e_sol


def _correct(sol, fine, coarse):
    """sol + (fine - coarse) in every output field (m kept within [-1, 1], where the exact flow keeps it)."""
    for name in ("s_in", "eps", "m", "s", "phi", "u"):
        setattr(sol, name, getattr(sol, name) + (getattr(fine, name) - getattr(coarse, name)))
    np.clip(sol.m, -1.0, 1.0, out=sol.m)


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


def probe_radii(radii):
    """The time probe's output radii: at most PROBE_RADII of them, evenly spread, the ends included."""
    r = np.unique(radii)
    if r.size <= PROBE_RADII:
        return r
    return r[np.unique(np.round(np.linspace(0, r.size - 1, PROBE_RADII)).astype(int))]


def _time_tolerance(p, cell, m0, seg, tau, radii, zones, rtol, e_space, max_steps):
    """(estimated time error, local tolerance) of the final solve, from the probe grid (the Simpson base
    grid on ``probe_radii``; the time error hardly depends on the grid) at itol_l and itol_l / TIME_RATIO,
    and again at TIME_RATIO times tighter while the tolerance found is far below the tightest measured
    (stiff cases such as gamma = 1e6: no long extrapolation).  With e_t(itol) = c itol^beta,
    e_t(itol) - e_t(itol / q) = c itol^beta (1 - q^-beta): the last two differences give c; the larger is
    used, with beta = min(BETA, the measured one) when two are measured (a measured beta above BETA, from
    two small and noisy differences, once let a table-law solve miss rtol by 20 %)."""
    itol_n = _s._ITOL * rtol
    itol_l = max(itol_n, min(LOOSE * itol_n, LOOSE_CAP))
    pr = probe_radii(radii)
    spec0 = _s.GridSpec(N_BASE, *zones, order=3, refine=1)
    q = TIME_RATIO
    tols = [itol_l, itol_l / q]
    sols = [_s._solve_on(p, cell, m0, seg, tau, pr, spec0, t, max_steps) for t in tols]
    t_target = max(TIME_SHARE * rtol, (SPACE_SHARE + TIME_SHARE) * rtol - e_space)
    while True:
        last = sols[-3:]
        d = [_s.difference(a, b) for a, b in zip(last[:-1], last[1:])]
        beta = BETA
        if len(d) > 1 and d[0] > 0 and d[1] > 0:
            beta = min(BETA, max(BETA_MIN, math.log(d[0] / d[1]) / math.log(q)))
        c = max(dk / t ** beta for dk, t in zip(d, tols[-3:])) / (1.0 - q ** -beta)
        if c == 0.0:
            return 0.0, itol_n
        # the time error transfers from the probe to a finer grid only within a factor ~3 (lambda = 1e-4:
        # 3e-7 on 13 nodes, 1e-6 on 17 at the loose tolerance; k = 3, zeta = 1: 1.0e-6 on 13, 1.6e-6 on 289
        # at 3e-6): above the nominal tolerance only with that margin, and within the probe's measured range
        itol_fill = max((t_target / c) ** (1.0 / beta), 1e-15)
        itol_safe = min((t_target / (TRANSFER * c)) ** (1.0 / beta), ITOL_CAP * itol_n)
        itol = min(itol_fill, max(itol_n, itol_safe))
        if itol >= tols[-1] / q or len(tols) >= N_TIME_MAX:
            return c * itol ** beta, itol
        tols.append(tols[-1] / q)
        sols.append(_s._solve_on(p, cell, m0, seg, tau, pr, spec0, tols[-1], max_steps))
