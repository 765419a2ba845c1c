"""``stz.solve``: the Couette cell through a protocol of drive segments and stops (eqs. 15-20), with the
error controlled in time (RODAS4's step control, ``stz.rodas_jit``) and in space (Gauss-Lobatto panels for
eq. 16's integrals, ``stz.grid``; the automatic grid and time tolerance of ``stz.autogrid``, docs/solver.md),
and ``stz.choose_grid``, the grid a fit holds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from . import steady
from .grid import MAX_ORDER, RadialGrid, make_grid
from .model import CouetteCell, Params, SolverError
from .rate import RateTable

try:
    from . import rodas_jit as _rj
except ImportError as _exc:   # numba is a core dependency: no second engine to fall back to
    _rj = None
    _RJ_ERROR = _exc


@dataclass
class Solution:
    """Model output on the requested tau (accumulated |Theta|, rad) and radii (m).

    tau, theta, s_in, segment: (n_tau,); eps, m, s, phi, u: (n_tau, n_radii).
    theta is the signed cumulative inner-cylinder rotation; s_in the inner-wall shear stress in units of
    the flow stress (the normalised torque); s the local stress/flow stress; phi(r) the ring rotation
    int_r^r_out 2 (eps + s/mu)/r' dr' (rad) and u = r phi (m).  ``segment`` is the index of the protocol
    segment each tau falls in (the first one, at a boundary).
    n_grid: radial nodes; grid: the GridSpec used (pass it back as ``grid=`` to hold it).
    info: "rtol", "n_intervals", "grid" ("auto", "uniform", "adaptive" or "fixed"), "err_space" (estimated
    spatial error of this solution in the error norm below, NaN if not estimated), "err_time" (estimated
    time-integration error, NaN if not estimated), "rtol_met" (False when the largest grid could not reach
    rtol; solve() then also warns); with grid="auto" also "order" (of the grid solved) and "corrected_by"
    (the rung (refine, order) whose difference corrects it, or None).  Error norm: max of
    (max |d s_in| / max |s_in|, |d u| / max_r |u| per tau, max |d m|).
    """

    tau: np.ndarray
    theta: np.ndarray
    radii: np.ndarray
    s_in: np.ndarray
    eps: np.ndarray
    m: np.ndarray
    s: np.ndarray
    phi: np.ndarray
    u: np.ndarray
    segment: np.ndarray
    n_grid: int = 0
    n_steps: int = 0
    n_rejected: int = 0
    grid: "GridSpec | None" = None
    info: dict = field(default_factory=dict)
    steps: "np.ndarray | None" = None   # (2, K) accepted step ends [segment, tau within it], if recorded


@dataclass(frozen=True)
class GridSpec:
    """A radial grid rule, to hold fixed across solves (a fit): about ``n_intervals`` node intervals
    across the gap in Gauss-Lobatto panels of ``order`` nodes (3: composite Simpson) with a node at every
    output radius; with ``r_f`` a third of them each in the flowing band [r_in, r_f] and in the sub-yield
    transition [r_f, r_f (1 + width)] (see ``stz.grid.make_grid``); ``refine`` >= 1: the automatic
    grid's rungs (``refine`` times the Simpson grid's panels, each of ``order`` nodes).
    ``err_space``: the spatial error estimated when the grid was chosen (not part of the grid's identity).
    """

    n_intervals: int
    r_f: float | None = None
    width: float = 0.0
    err_space: float = field(default=math.nan, compare=False)
    order: int = 3
    refine: int = 0

    def __post_init__(self):
        if isinstance(self.n_intervals, bool) or int(self.n_intervals) != self.n_intervals or self.n_intervals < 2:
            raise ValueError(f"GridSpec.n_intervals must be an integer >= 2, got {self.n_intervals!r}")
        object.__setattr__(self, "n_intervals", int(self.n_intervals))
        if isinstance(self.order, bool) or int(self.order) != self.order or not 3 <= self.order <= MAX_ORDER:
            raise ValueError(f"GridSpec.order (nodes per panel) must be an integer in [3, {MAX_ORDER}], "
                             f"got {self.order!r}")
        object.__setattr__(self, "order", int(self.order))


class SpaceToleranceWarning(UserWarning):
    """The automatic grid reached its largest size before the estimated spatial error met rtol."""


# local error tolerance per unit of rtol (calibrated on the paper's case with a reversal: global error <= rtol)
_ITOL = 0.5
MAX_INTERVALS = 4096


def default_intervals(rtol: float) -> int:
    """Simpson intervals across the gap of a fixed grid for ``rtol`` (from the paper case's grid convergence);
    the automatic grid starts from half of it."""
    return int(min(2048, max(16, 2 * math.ceil(0.5 * 2.5 * rtol ** -0.25))))


def _parse_segments(segments):
    out = []
    for i, sgm in enumerate(segments):
        if isinstance(sgm, str):
            if sgm.strip().lower() != "stop":
                raise ValueError(f"segments[{i}]: expected a signed rotation (rad) or 'stop', got {sgm!r}")
            out.append(0.0)
            continue
        try:
            v = float(sgm)
        except (TypeError, ValueError):
            raise ValueError(f"segments[{i}]: expected a signed rotation (rad) or 'stop', got {sgm!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"segments[{i}]: rotation must be finite, got {sgm!r}")
        out.append(v)
    if not out:
        raise ValueError("segments: at least one segment is needed")
    return np.array(out)


def _initial_m(m0, r: np.ndarray, cell: CouetteCell) -> np.ndarray:
    if callable(m0):
        m = np.asarray(m0(r), dtype=float)
        if m.shape == ():
            m = np.full(r.shape, float(m))
        if m.shape != r.shape:
            raise ValueError(f"m0(r) returned shape {m.shape}, expected {r.shape}")
    elif isinstance(m0, (tuple, list)) and len(m0) == 2 and np.ndim(m0[0]) == 1:
        rr = np.asarray(m0[0], dtype=float)
        mm = np.asarray(m0[1], dtype=float)
        if rr.shape != mm.shape or rr.size < 2:
            raise ValueError("m0=(r, m): r and m must be 1-d arrays of the same length >= 2")
        if np.any(np.diff(rr) <= 0):
            raise ValueError("m0=(r, m): r must be strictly increasing")
        tol = 1e-9 * (cell.r_out - cell.r_in)
        if rr[0] > cell.r_in + tol or rr[-1] < cell.r_out - tol:
            raise ValueError(f"m0=(r, m): r covers [{rr[0]:g}, {rr[-1]:g}] but the cell is "
                             f"[{cell.r_in:g}, {cell.r_out:g}]; give m0 over the whole gap")
        m = np.interp(r, rr, mm)  # initial data only; outputs never use a cruder rule than the scheme's own
    else:
        try:
            v = float(m0)
        except (TypeError, ValueError):
            raise ValueError(f"m0 must be a number, a callable m0(r) or (r, m) arrays; got {type(m0)}") from None
        m = np.full(r.shape, v)
    if not np.all(np.isfinite(m)):
        raise ValueError("m0 has non-finite values")
    if np.any(np.abs(m) > 1.0):
        raise ValueError(f"m0 must lie in [-1, 1] (got values in [{m.min():g}, {m.max():g}])")
    return m


@lru_cache(maxsize=64)
def _grid_cached(r_in: float, r_out: float, radii: tuple, n_intervals: int, r_f: float | None = None,
                 width: float = 0.0, order: int = 3, refine: int = 0) -> RadialGrid:
    return make_grid(r_in, r_out, np.array(radii), n_intervals, r_f=r_f, width=width, order=order,
                     refine=refine)


def _adaptive_zones(p: Params, cell: CouetteCell, snap: bool = True):
    """(r_f, width) of an adaptive grid: the steady yield radius, where the steady strain-rate profile has
    its kink (a node there matters: 10-100x smaller errors for a narrow band), and the width of the sub-yield
    transition, ~4/sqrt(zeta) in s.  With ``snap`` r_f is snapped to 1/64 of the gap, so that a fixed
    grid="adaptive" changes only at isolated parameter values (and is cached)."""
    rf = steady.r_f_estimate(p, cell)
    if not (cell.r_in < rf < cell.r_out):
        return None, 0.0
    if snap:
        q = (cell.r_out - cell.r_in) / 64.0
        rf = cell.r_in + q * max(1, round((rf - cell.r_in) / q))
    width = min(1.0, max(0.02, 4.0 / math.sqrt(p.zeta))) if math.isfinite(p.zeta) else 0.02
    return rf, width


def _checked_inputs(p, cell, segments, tau, radii, rtol):
    """Validated (seg, tau, radii, rtol) of solve()."""
    if not isinstance(p, Params) or not isinstance(cell, CouetteCell):
        raise TypeError("solve(p, cell, ...): p must be stz.Params and cell stz.CouetteCell")
    rtol = float(rtol)
    if not (1e-13 <= rtol <= 0.1):
        raise ValueError(f"rtol must be in [1e-13, 0.1], got {rtol!r}")
    seg = _parse_segments(segments)
    total = 0.0
    for v in seg.tolist():   # the sum as np.cumsum forms it (plain Python: numpy's per-call cost matters here)
        total += abs(v)
    if tau is None:
        tau = np.concatenate([[0.0], np.cumsum(np.abs(seg))])
    tau = np.asarray(tau, dtype=float).ravel()
    if tau.size == 0:
        raise ValueError("tau: at least one output point is needed")
    if radii is None:
        radii = np.array([cell.r_in, 0.5 * (cell.r_in + cell.r_out), cell.r_out])
    radii = np.asarray(radii, dtype=float).ravel()
    # (one compiled pass, the fit calls this thousands of times)
    tau_ok, t_lo, t_hi, r_lo, r_hi = _rj.input_span(tau, radii)
    if not tau_ok:
        raise ValueError("tau must be finite and sorted (non-decreasing)")
    slack = 1e-12 * max(total, 1.0)
    if t_lo < -slack or t_hi > total + slack:
        raise ValueError(f"tau must lie in [0, {total:g}] (the protocol's accumulated |Theta|); "
                         f"got [{t_lo:g}, {t_hi:g}]")
    if t_lo < 0.0 or t_hi > total:
        tau = np.clip(tau, 0.0, total)
    rs = 1e-12 * cell.r_out
    if not (math.isfinite(r_lo) and math.isfinite(r_hi)) or r_lo < cell.r_in - rs or r_hi > cell.r_out + rs:
        raise ValueError(f"radii must lie in the cell [{cell.r_in:g}, {cell.r_out:g}] m")
    if r_lo < cell.r_in or r_hi > cell.r_out:
        radii = np.clip(radii, cell.r_in, cell.r_out)
    return seg, tau, radii, rtol


def _grid_rule(p, cell, grid, n_intervals, rtol):
    """(GridSpec or None for the automatic grid, the label for info["grid"])."""
    if isinstance(grid, GridSpec):
        if n_intervals is not None and int(n_intervals) != grid.n_intervals:
            raise ValueError(f"n_intervals={n_intervals!r} contradicts grid.n_intervals={grid.n_intervals}")
        return grid, "fixed"
    if grid not in (None, "auto", "uniform", "adaptive"):
        raise ValueError(f"grid must be 'auto', 'uniform', 'adaptive' or a stz.GridSpec, got {grid!r}")
    if grid is None:
        grid = "auto" if n_intervals is None else "uniform"
    if grid == "auto":
        if n_intervals is not None:
            raise ValueError("grid='auto' chooses n_intervals itself; give grid='uniform' to fix it")
        return None, "auto"
    n = default_intervals(rtol) if n_intervals is None else n_intervals
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise ValueError(f"n_intervals must be an integer >= 2, got {n_intervals!r}")
    zones = _adaptive_zones(p, cell) if grid == "adaptive" else (None, 0.0)
    return GridSpec(int(n), *zones), grid


def solve(p: Params, cell: CouetteCell, m0=-1.0, segments=(1.0,), tau=None, radii=None, rtol: float = 1e-6,
          grid=None, n_intervals: int | None = None, max_steps: int = 200000,
          max_intervals: int = MAX_INTERVALS, warn: bool = True) -> Solution:
    """Integrate the STZ Couette model (eqs. 15-20) through ``segments`` and report at ``tau``, ``radii``.

    p, cell: model parameters (with the stress law) and the cell.
    m0: initial m, a number, a callable m0(r) or a pair (r_array, m_array) (linear interpolation).
        The initial state has no plastic strain and no stress (Theta = 0).
    segments: signed inner-cylinder rotations (rad) per segment, or "stop" (no rotation: no state change in
        this rate-independent model; it only separates segments).  Each segment is integrated separately.
    tau: sorted accumulated |Theta| values (rad) at which to report; default: the segment ends.
    radii: output radii (m) in [r_in, r_out]; default: r_in, centre, r_out.  They are grid nodes.
    rtol: the accuracy asked for, in the norm of ``Solution.info`` (relative in s_in and u, absolute in m).
    grid: "auto" (the default unless n_intervals is given): the grid and the time tolerance are chosen by
        measurement (``stz.autogrid``, docs/solver.md): Gauss-Lobatto panels of rising order and number are
        compared on one replayed step sequence at a loose tolerance until one is within 0.35 rtol in space;
        the time tolerance is set from the time error measured on a coarse probe grid to fill 0.7 rtol in
        all; the answer is a solve on a coarser rung plus the rungs' difference (a two-grid correction);
        a plan far more accurate than asked is coarsened, or loosened in time, by measurement.
        The solution reports both estimates (info["err_space"], info["err_time"]).  The grid then changes with the
        parameters: a fit holds one instead (``choose_grid``).  "uniform" (equal Simpson intervals between
        the output radii) or "adaptive": fixed Simpson grids of ``n_intervals`` (default from rtol) with no
        spatial error control.  A GridSpec: that grid, held fixed (info["err_space"] is the estimate made
        when it was chosen).
    n_intervals: Simpson intervals across the gap of a fixed grid (implies grid="uniform" by default).
    max_steps: RODAS4 steps allowed per segment (then SolverError).
    max_intervals: the automatic grid's limit; reaching it without meeting rtol gives a
        SpaceToleranceWarning (if ``warn``) and info["rtol_met"] = False.
    The first solve in a process loads the compiled kernels from numba's on-disk cache (~0.5 s); the very
    first one after installing or changing stz compiles them (15-60 s, depending on the machine).
    """
    if _rj is None:
        raise ImportError(f"stz needs numba (a core dependency; pip install numba): {_RJ_ERROR}")
    seg, tau, radii, rtol = _checked_inputs(p, cell, segments, tau, radii, rtol)
    spec, label = _grid_rule(p, cell, grid, n_intervals, rtol)
    if spec is not None:
        sol = _solve_on(p, cell, m0, seg, tau, radii, spec, _ITOL * rtol, max_steps)
        sol.info = {"rtol": rtol, "n_intervals": spec.n_intervals, "grid": label, "err_space": spec.err_space,
                    "err_time": math.nan, "rtol_met": None, "method": "rodas4"}
        return sol
    from .autogrid import solve_auto
    return solve_auto(p, cell, m0, seg, tau, radii, rtol, max_steps, max_intervals, warn)


def choose_grid(p: Params, cell: CouetteCell, m0=-1.0, segments=(1.0,), tau=None, radii=None,
                rtol: float = 1e-3, max_intervals: int = MAX_INTERVALS):
    """The grid a fit should hold fixed: the automatic grid of ``solve`` for the starting parameters p.

    Returns (GridSpec, its estimated spatial error at p): the coarsest rung of the automatic grid's ladder
    whose own error is within 0.35 rtol (``stz.autogrid``).  Pass it as ``solve(..., grid=spec)``: the model
    is then a smooth function of the parameters; choose again when the parameters have moved far (the r_f
    zone of the grid belongs to p).
    """
    sol = solve(p, cell, m0=m0, segments=segments, tau=tau, radii=radii, rtol=rtol, grid="auto",
                max_intervals=max_intervals, warn=False)
    return sol.grid, sol.grid.err_space


def difference(a: Solution, b: Solution) -> float:
    """The error norm of ``Solution.info`` between two solutions on the same tau and radii: max of
    max |d s_in| / max |s_in|, max over tau of max_r |d u| / max_r |u| (tau with u = 0 skipped), max |d m|."""
    s_scale = np.max(np.abs(b.s_in))
    es = float(np.max(np.abs(a.s_in - b.s_in)) / s_scale) if s_scale > 0 else 0.0
    u_scale = np.max(np.abs(b.u), axis=1)
    ok = u_scale > 0
    eu = float(np.max(np.abs(a.u - b.u)[ok] / u_scale[ok, None])) if ok.any() else 0.0
    em = float(np.max(np.abs(a.m - b.m))) if a.m.size else 0.0
    return max(es, eu, em)


def _output_index(grid: RadialGrid, radii: np.ndarray):
    """(node index of each output radius, index of its cut in grid.breaks)."""
    bidx = np.searchsorted(grid.breaks, radii)
    return grid.break_index[bidx], bidx




# the compiled engine's tabulated P(zeta+1, x) (stz.rodas_jit); False: scipy's P at every node (for tests)
_USE_P_TABLE = True
_NO_TABLE = (np.zeros((0, 1)), np.zeros(0, dtype=np.int8), 1.0)


@lru_cache(maxsize=32)
def _zeta_state(zeta: float, form: str):
    """(RateTable, its packed constants for the kernels, the engine's P table) of one (zeta, rate form), kept
    across solves (the table fills as it is used); one cache for all three, as a fit may change zeta on
    every call (three caches cost 25 us a new zeta, a twentieth of a fit-grade solve)."""
    rt = RateTable(zeta, form)
    return rt, _rj.rate_constants(rt), (_NO_TABLE if rt.inf else _rj.p_table(rt.zeta))


@lru_cache(maxsize=1)
def _constants():
    return _rj.cheb_matrix(), _rj.coefficients()


@lru_cache(maxsize=128)
def _layout(p_law: Params, cell: CouetteCell, radii: tuple, spec: GridSpec):
    """Grid and the kernel's packed node/output arrays for one (stress law, cell, output radii, grid).

    p_law carries only the stress law (its other fields at their defaults), so that a fit over the STZ
    parameters reuses one layout."""
    rad = np.array(radii)
    grid = _grid_cached(cell.r_in, cell.r_out, tuple(np.unique(rad).tolist()), spec.n_intervals, spec.r_f,
                        spec.width, spec.order, spec.refine)
    sh = steady.shape(p_law, cell)
    nodes = np.ascontiguousarray(np.vstack([sh.g(grid.r), grid.w, grid.r]))
    idx, bidx = _output_index(grid, rad)
    outsel = np.ascontiguousarray(np.vstack([idx, bidx]).astype(np.int64))
    # elastic phi per unit s_in for mu = 1 (divided by mu in the kernel): 2 int_r^r_out g/r' dr', and the
    # output radii; and K / mu
    outr = np.ascontiguousarray(np.vstack([2.0 * sh.G(rad), rad]))
    k_per_mu = 1.0 / (2.0 * float(sh.G(cell.r_in)))
    return grid, nodes, outsel, outr, k_per_mu


def _law_only(p: Params) -> Params:
    return _law_params(p.stress_law, p.k if p.stress_law == "power" else None, p.table_r, p.table_g)


@lru_cache(maxsize=256)
def _law_params(law, k, table_r, table_g) -> Params:
    return Params(stress_law=law, k=k, table_r=table_r, table_g=table_g)


_NO_STEPS = np.zeros((2, 0))
_UNIFORM = np.zeros(0)   # solve_kernel's y0 for a uniform initial m (scal[SC_M0])


def _solve_on(p: Params, cell: CouetteCell, m0, seg, tau, radii, spec: GridSpec, itol: float,
              max_steps: int, replay: np.ndarray = _NO_STEPS, record: int = 0) -> Solution:
    """One solve on a fixed grid with the local time tolerance itol.  ``replay``: a step sequence to
    follow (another solve's ``steps``); ``record`` > 0: keep up to that many accepted step ends in
    ``sol.steps`` (``stz.rodas_jit.solve_kernel``)."""
    tcheb, rk = _constants()
    grid, nodes, outsel, outr, k_per_mu = _layout(_law_only(p), cell, tuple(radii.tolist()), spec)
    n = grid.n
    if isinstance(m0, (float, int)) and not isinstance(m0, bool) and -1.0 <= m0 <= 1.0:
        y0, m_uniform = _UNIFORM, float(m0)   # the kernel fills the state
    else:
        y0, m_uniform = np.zeros(2 * n + 1), 0.0
        y0[1 + n:] = _initial_m(m0, grid.r, cell)
    rt, rc, table = _zeta_state(p.zeta, p.rate_form)
    coef, flag, n_unit = table if _USE_P_TABLE else _NO_TABLE
    scal = np.array([itol, k_per_mu * p.mu_over_sf, p.gamma, p.lam, p.mu_over_sf, 1e-3, float(max_steps),
                     n_unit, m_uniform])
    res, kinfo, steps = _rj.solve_kernel(y0, seg, tau, nodes, scal, rc, coef, flag,
                                         tcheb, outsel, grid.tail, outr, *rk, replay, int(record))
    status = int(kinfo[0])
    if status != _rj.OK:
        i = int(kinfo[3])
        where = f"segment {i} ({seg[i]:+g} rad)"
        t = kinfo[4]
        rtol = itol / _ITOL
        if status == _rj.MAX_STEPS:
            raise SolverError(f"{where}: more than {max_steps} steps at tau={t:.6g} of {abs(seg[i]):.6g}; "
                              f"the case is too stiff for rtol={rtol:g} (try a looser rtol or a larger max_steps)")
        if status == _rj.NONFINITE_RHS:
            raise SolverError(f"{where}: non-finite right-hand side at tau={t:.6g}")
        if status == _rj.STEP_TOO_SMALL:
            raise SolverError(f"{where}: step size {kinfo[7]:.3g} too small at tau={t:.6g} (error {kinfo[5]:.3g}); "
                              f"the case cannot be solved at rtol={rtol:g}")
        raise SolverError(f"{where}: more than {max_steps} steps at tau={t:.6g}")
    if kinfo[6] != 1.0:
        raise SolverError("non-finite state in the output")
    nr = outr.shape[1]
    b = [res[:, 3 + k * nr: 3 + (k + 1) * nr] for k in range(5)]
    sol = Solution(tau=tau, theta=res[:, 1], radii=radii, s_in=res[:, 2], eps=b[0], m=b[1], s=b[2], phi=b[3],
                   u=b[4], segment=res[:, 0].astype(int), n_grid=n, n_steps=int(kinfo[1]),
                   n_rejected=int(kinfo[2]), grid=spec)
    if record:
        sol.steps = np.ascontiguousarray(steps)
    return sol
