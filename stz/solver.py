"""``stz.solve``: the Couette cell through a protocol of drive segments and stops (eqs. 15-20)."""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .couette import CouetteSystem
from .grid import RadialGrid, make_grid
from .model import Cell, Params, SolverError, elastic_phi, wall_stiffness
from .rate import RateTable
from .rodas import integrate_segment


@dataclass
class Solution:
    """Model output on the requested tau (accumulated |Theta|, rad) and radii (m).

    tau, theta, s_in, segment: (n_tau,); eps, m, s, phi, u: (n_tau, n_radii).
    theta is the signed cumulative inner-cylinder rotation; s_in the inner-wall shear stress in units of
    the flow stress (the normalised torque); s the local stress/flow stress; phi(r) the ring rotation
    int_r^r_out 2 (eps + s/mu)/r' dr' (rad) and u = r phi (m).  ``segment`` is the index of the protocol
    segment each tau falls in (the first one, at a boundary).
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
    info: dict = field(default_factory=dict)


# local error tolerance per unit of rtol (calibrated on the paper's case with a reversal: global error <= rtol)
_ITOL = 0.5


def default_intervals(rtol: float) -> int:
    """Simpson intervals across the gap for a target accuracy ``rtol`` (from the grid-convergence study)."""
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


@lru_cache(maxsize=64)
def _rate_table(zeta: float, form: str) -> RateTable:
    return RateTable(zeta, form)


@lru_cache(maxsize=64)
def _grid_cached(r_in: float, r_out: float, radii: tuple, n_intervals: int, r_f: float | None = None,
                 width: float = 0.0) -> RadialGrid:
    return make_grid(r_in, r_out, np.array(radii), n_intervals, r_f=r_f, width=width)


def _adaptive_zones(p: Params, cell: Cell):
    """(r_f, width) for grid='adaptive': the steady yield radius snapped to 1/64 of the gap (so that the
    grid, and with it the discretisation error, changes only at isolated parameter values and is cached),
    and the width of the sub-yield transition, ~4/sqrt(zeta) in s."""
    from .steady import r_f_estimate
    rf = r_f_estimate(p, cell)
    if not (cell.r_in < rf < cell.r_out):
        return None, 0.0
    q = (cell.r_out - cell.r_in) / 64.0
    rf = cell.r_in + q * max(1, round((rf - cell.r_in) / q))
    width = min(1.0, max(0.02, 4.0 / math.sqrt(p.zeta))) if math.isfinite(p.zeta) else 0.02
    return rf, width


def _initial_m(m0, r: np.ndarray, cell: Cell) -> np.ndarray:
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


def solve(p: Params, cell: Cell, m0=-1.0, segments=(1.0,), tau=None, radii=None, rtol: float = 1e-6,
          n_intervals: int | None = None, grid: str = "uniform", max_steps: int = 200000,
          engine: str = "numba") -> Solution:
    """Integrate the STZ Couette model (eqs. 15-20) through ``segments`` and report at ``tau``, ``radii``.

    p, cell: model parameters and geometry.
    m0: initial m, a number, a callable m0(r) or a pair (r_array, m_array) (linear interpolation).
        The initial state has no plastic strain and no stress (Theta = 0).
    segments: signed inner-cylinder rotations (rad) per segment, or "stop" (no rotation: no state change in
        this rate-independent model; it only separates segments).  Each segment is integrated separately.
    tau: sorted accumulated |Theta| values (rad) at which to report; default: the segment ends.
    radii: output radii (m) in [r_in, r_out]; default: r_in, centre, r_out.  They are grid nodes.
    rtol: accuracy knob (about the relative error in s_in, u and absolute error in m); fit grade ~1e-3.
    n_intervals: Simpson intervals across the gap (default chosen from rtol).
    grid: "uniform" (default: equal Simpson intervals between the output radii; the model is then a smooth
        function of the parameters, as a least-squares fit wants; calibrated on the paper's parameters) or
        "adaptive" (at least a third of the intervals each in the flowing band [r_in, r_f] and in the
        sub-yield transition beyond r_f; needed for rtol-level accuracy when the band is narrow
        (gamma lam >~ 1e4) or C is sharp (zeta >~ 1e3); changes at isolated parameter values).
    max_steps: RODAS4 steps allowed per segment (then SolverError).
    engine: "numba" (default: the compiled kernels of ``stz.rodas_jit``, one call per solve, ~15x faster than
        scipy's best solve_ivp setting) or "numpy" (the reference implementation, ``stz.rodas`` +
        ``stz.couette``).  Same scheme, formulas and step control; the numba engine takes P(a, x) of eq. 12
        from a table of scipy's values (within 3e-13 of them, see ``stz.rodas_jit``).  The engines agree to
        rounding error amplified by the step-size control (tested: far inside rtol).  The first solve in a
        process loads the compiled kernels from numba's on-disk cache (~0.4 s); the very first one after
        installing or changing stz compiles them (~10 s).
    """
    if not isinstance(p, Params) or not isinstance(cell, Cell):
        raise TypeError("solve(p, cell, ...): p must be stz.Params and cell stz.Cell")
    rtol = float(rtol)
    if not (1e-13 <= rtol <= 0.1):
        raise ValueError(f"rtol must be in [1e-13, 0.1], got {rtol!r}")
    seg = _parse_segments(segments)
    lengths = np.abs(seg)
    drive = np.sign(seg)
    tau_edges = np.concatenate([[0.0], np.cumsum(lengths)])
    total = tau_edges[-1]
    if tau is None:
        tau = tau_edges.copy()
    tau = np.asarray(tau, dtype=float).ravel()
    if tau.size == 0:
        raise ValueError("tau: at least one output point is needed")
    # (cheap checks, the fit calls this thousands of times: finite ends and non-negative steps imply finite
    # values, since a NaN or an inf inside makes a step NaN)
    t_lo, t_hi = float(tau[0]), float(tau[-1])
    if not (math.isfinite(t_lo) and math.isfinite(t_hi) and bool((np.diff(tau) >= 0).all())):
        raise ValueError("tau must be finite and sorted (non-decreasing)")
    slack = 1e-12 * max(total, 1.0)
    if t_lo < -slack or t_hi > total + slack:
        raise ValueError(f"tau must lie in [0, {total:g}] (the protocol's accumulated |Theta|); "
                         f"got [{t_lo:g}, {t_hi:g}]")
    if t_lo < 0.0 or t_hi > total:
        tau = np.clip(tau, 0.0, total)
    if radii is None:
        radii = np.array([cell.r_in, 0.5 * (cell.r_in + cell.r_out), cell.r_out])
    radii = np.asarray(radii, dtype=float).ravel()
    rs = 1e-12 * cell.r_out
    r_lo, r_hi = (float(radii.min()), float(radii.max())) if radii.size else (math.nan, math.nan)
    if not (math.isfinite(r_lo) and math.isfinite(r_hi)) or r_lo < cell.r_in - rs or r_hi > cell.r_out + rs:
        raise ValueError(f"radii must lie in the cell [{cell.r_in:g}, {cell.r_out:g}] m")
    if r_lo < cell.r_in or r_hi > cell.r_out:
        radii = np.clip(radii, cell.r_in, cell.r_out)
    if n_intervals is None:
        n_intervals = default_intervals(rtol)
    n_intervals = int(n_intervals)
    if n_intervals < 2:
        raise ValueError("n_intervals must be >= 2")

    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    grid_kind = grid
    if grid == "uniform":
        zones = (None, 0.0)
    elif grid == "adaptive":
        zones = _adaptive_zones(p, cell)
    else:
        raise ValueError(f"grid must be 'uniform' or 'adaptive', got {grid!r}")
    info = {"n_intervals": n_intervals, "method": "rodas4", "rtol": rtol, "grid": grid_kind, "engine": engine}
    itol = _ITOL * rtol
    if engine == "numba" and _jit() is None:
        engine = info["engine"] = "numpy"   # numba missing: warned once in _jit()
    if engine == "numba":
        return _solve_numba(p, cell, m0, seg, tau, radii, n_intervals, zones, itol, max_steps, info)

    grid = _grid_cached(cell.r_in, cell.r_out, tuple(np.unique(radii).tolist()), n_intervals, *zones)
    sys = CouetteSystem(p, cell, grid, _rate_table(p.zeta, p.rate_form))
    n = grid.n
    y = np.zeros(2 * n + 1)
    y[1 + n:] = _initial_m(m0, grid.r, cell)

    # tolerances: s_in relative to its O(1) scale, eps to the strain scale, m absolute
    atol = np.empty(2 * n + 1)
    atol[0] = itol
    atol[1:1 + n] = itol * (p.lam + 1.0 / p.mu_over_sf)
    atol[1 + n:] = itol
    idx, bidx = _output_index(grid, radii)
    states = np.empty((tau.size, 2 * n + 1))
    segment_of = np.empty(tau.size, dtype=int)
    n_steps = n_rej = 0
    for i, (L, dsign) in enumerate(zip(lengths, drive)):
        lo, hi = tau_edges[i], tau_edges[i + 1]
        # a tau on a boundary belongs to the earlier segment (the state is continuous there)
        j0 = 0 if i == 0 else int(np.searchsorted(tau, lo, side="right"))
        j1 = int(np.searchsorted(tau, hi, side="right"))
        t_rel = tau[j0:j1] - lo
        where = f"segment {i} ({seg[i]:+g} rad)"
        if L == 0.0:
            states[j0:j1] = y
            segment_of[j0:j1] = i
            continue
        res = integrate_segment(sys, y, float(dsign), float(L), t_rel, itol, atol, max_steps=max_steps,
                                where=where)
        states[j0:j1] = res.out
        segment_of[j0:j1] = i
        y = res.y
        n_steps += res.n_steps
        n_rej += res.n_rejected
    theta = _theta(seg, drive, tau_edges, tau, segment_of)
    s_in = states[:, 0]
    eps_grid = states[:, 1:1 + n]
    eps = eps_grid[:, idx]
    m = states[:, 1 + n:][:, idx]
    s = np.multiply.outer(s_in, sys.g[idx])
    phi_pl = 2.0 * (eps_grid / grid.r) @ grid.tail[bidx].T
    phi = phi_pl + elastic_phi(p, cell, radii, s_in)
    u = phi * radii
    if not (np.all(np.isfinite(states))):
        raise SolverError("non-finite state in the output")
    return Solution(tau=tau, theta=theta, radii=radii, s_in=s_in, eps=eps, m=m, s=s, phi=phi, u=u,
                    segment=segment_of, n_grid=n, n_steps=n_steps, n_rejected=n_rej, info=info)


ENGINES = ("numba", "numpy")


def _output_index(grid: RadialGrid, radii: np.ndarray):
    """(node index of each output radius, index of its cut in grid.breaks)."""
    bidx = np.searchsorted(grid.breaks, radii)
    return grid.break_index[bidx], bidx


def _theta(seg, drive, tau_edges, tau, segment_of):
    """theta(tau): linear on each segment, exact."""
    theta_edges = np.concatenate([[0.0], np.cumsum(seg)])
    return theta_edges[segment_of] + drive[segment_of] * (tau - tau_edges[segment_of])


_JIT = None
_JIT_ERROR = None


def _jit():
    """The compiled engine (imported on first use: numba's import and the kernels' cache load take ~0.4 s),
    or None if numba cannot be imported."""
    global _JIT, _JIT_ERROR
    if _JIT is None and _JIT_ERROR is None:
        try:
            from . import rodas_jit
        except ImportError as exc:
            _JIT_ERROR = exc
            # loud, once per process: the answers are the same, but ~20x slower
            warnings.warn(f"stz: numba cannot be imported ({exc}); stz.solve falls back to engine='numpy', the "
                          "reference path (same answers, ~20x slower). numba is a core dependency: pip install "
                          "numba", RuntimeWarning, stacklevel=3)
            return None
        _JIT = (rodas_jit, rodas_jit.cheb_matrix(), rodas_jit.coefficients())
    return _JIT


# the numba engine's tabulated P(zeta+1, x) (stz.rodas_jit); False: scipy's P at every node (for tests)
_USE_P_TABLE = True
_NO_TABLE = (np.zeros((0, 1)), np.zeros(0, dtype=np.int8), 1.0)


@lru_cache(maxsize=32)
def _p_table(zeta: float, form: str):
    """The numba engine's P table for one (zeta, rate form), kept across solves (filled lazily)."""
    return _jit()[0].p_table(zeta)


@lru_cache(maxsize=128)
def _numba_layout(r_in: float, r_out: float, radii: tuple, n_intervals: int, r_f, width: float, law: str):
    """Grid and the kernel's packed node/output arrays for one (cell, output radii, grid, stress law)."""
    rad = np.array(radii)
    grid = _grid_cached(r_in, r_out, tuple(np.unique(rad).tolist()), n_intervals, r_f, width)
    cell = Cell(r_in, r_out)
    g = cell.r_in / grid.r
    if law != "1/r":
        g = g * g
    nodes = np.ascontiguousarray(np.vstack([g, grid.w, grid.r]))
    idx, bidx = _output_index(grid, rad)
    outsel = np.ascontiguousarray(np.vstack([idx, bidx]).astype(np.int64))
    # elastic phi per unit s_in for mu = 1 (divided by mu per call), and the radii
    if law == "1/r":
        el1 = 2.0 * r_in * (1.0 / rad - 1.0 / r_out)
    else:
        el1 = r_in ** 2 * (1.0 / rad ** 2 - 1.0 / r_out ** 2)
    return grid, nodes, outsel, el1, rad


def _solve_numba(p: Params, cell: Cell, m0, seg, tau, radii, n_intervals, zones, itol, max_steps,
                 info) -> Solution:
    rj, tcheb, rk = _jit()
    grid, nodes, outsel, el1, rad = _numba_layout(cell.r_in, cell.r_out, tuple(radii.tolist()), n_intervals,
                                                  zones[0], zones[1], p.stress_law)
    n = grid.n
    y0 = np.zeros(2 * n + 1)
    if isinstance(m0, (float, int)) and not isinstance(m0, bool) and -1.0 <= m0 <= 1.0:
        y0[1 + n:] = m0
    else:
        y0[1 + n:] = _initial_m(m0, grid.r, cell)
    rt = _rate_table(p.zeta, p.rate_form)
    coef, flag, n_unit = _p_table(rt.zeta, rt.form) if _USE_P_TABLE and not rt.inf else _NO_TABLE
    scal = np.array([itol, wall_stiffness(p, cell), p.gamma, p.lam, p.mu_over_sf, 1e-3, float(max_steps), n_unit])
    outr = np.empty((2, rad.size))
    outr[0] = el1 / p.mu_over_sf
    outr[1] = rad
    res, kinfo = rj.solve_kernel(y0, seg, tau, nodes, scal, _rate_constants(rt), coef, flag,
                                 tcheb, outsel, grid.tail, outr, *rk)
    status = int(kinfo[0])
    if status != rj.OK:
        i = int(kinfo[3])
        where = f"segment {i} ({seg[i]:+g} rad)"
        t = kinfo[4]
        if status == rj.MAX_STEPS:
            raise SolverError(f"{where}: more than {max_steps} steps at tau={t:.6g} of {abs(seg[i]):.6g}; "
                              f"the case is too stiff for rtol={itol:g} (try a looser rtol)")
        if status == rj.NONFINITE_RHS:
            raise SolverError(f"{where}: non-finite right-hand side at tau={t:.6g}")
        if status == rj.STEP_TOO_SMALL:
            raise SolverError(f"{where}: step size {kinfo[7]:.3g} too small at tau={t:.6g} (error {kinfo[5]:.3g}); "
                              f"the case cannot be solved at rtol={itol:g}")
        raise SolverError(f"{where}: more than {max_steps} steps at tau={t:.6g}")
    if kinfo[6] != 1.0:
        raise SolverError("non-finite state in the output")
    nr = rad.size
    b = [res[:, 3 + k * nr: 3 + (k + 1) * nr] for k in range(5)]
    return Solution(tau=tau, theta=res[:, 1], radii=radii, s_in=res[:, 2], eps=b[0], m=b[1], s=b[2], phi=b[3],
                    u=b[4], segment=res[:, 0].astype(int), n_grid=n, n_steps=int(kinfo[1]),
                    n_rejected=int(kinfo[2]), info=info)


@lru_cache(maxsize=64)
def _rate_constants_cached(zeta: float, form: str) -> np.ndarray:
    from .rodas_jit import rate_constants
    return rate_constants(_rate_table(zeta, form))


def _rate_constants(rt: RateTable) -> np.ndarray:
    return _rate_constants_cached(rt.zeta, rt.form)
