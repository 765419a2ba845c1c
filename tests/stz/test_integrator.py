"""The compiled RODAS4 integrator (stz.rodas_jit) against an independent oracle (scipy Radau with its own
right-hand side and analytic Jacobian, tests/stz/oracle.py) on the same discretisation, its tabulated P(a, x)
against scipy/mpmath, and its loading in fresh processes."""
import json
import math
import subprocess
import sys
from pathlib import Path

import mpmath as mp
import numpy as np
import pytest
from scipy.special import gammainc

import numba  # noqa: F401  (a core dependency: a missing numba must fail the suite, not skip it)
import stz
import stz.solver as solver_mod
from stz import rodas_jit
from stz.grid import make_grid
from stz.rate import RateTable

from stz_oracle import Oracle, shape_function, solve_oracle

BASE = dict(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
CELL = stz.CouetteCell(0.102, 0.146)
RADII = np.linspace(CELL.r_in, CELL.r_out, 5)
ROOT = Path(stz.__file__).resolve().parents[1]


def oracle_on_grid(p, n_int, m0, segments, tau, zones=(None, 0.0)):
    """The oracle on the suite's grid (same nodes and weights), so that only the integrators differ."""
    grid = make_grid(CELL.r_in, CELL.r_out, RADII, n_int, *zones)
    table = (p.table_r, p.table_g) if p.stress_law == "table" else None
    orc = Oracle(p.zeta, p.gamma, p.lam, p.mu_over_sf, shape_function(p.stress_law, CELL.r_in, p.k, table),
                 CELL.r_in, CELL.r_out, grid.r, grid.w, p.rate_form, knots=p.table_r or ())
    bidx = np.searchsorted(grid.breaks, RADII)
    return solve_oracle(orc, m0, segments, tau, grid.break_index[bidx], grid.tail[bidx], RADII)


def assert_close(sol, ref, tol):
    scale = np.max(np.abs(ref["s_in"]))
    assert np.max(np.abs(sol.s_in - ref["s_in"])) <= tol * scale
    assert np.max(np.abs(sol.m - ref["m"])) <= tol
    uscale = np.max(np.abs(ref["u"]))
    assert np.max(np.abs(sol.u - ref["u"])) <= tol * uscale


CASES = [
    ("paper, reversal and stop", {}, -1.0, [0.15, "stop", -0.15]),
    ("1/r2, from m0 = 0", {"stress_law": "1/r2"}, 0.0, [0.2]),
    ("power k = 3", {"stress_law": "power", "k": 3.0}, -1.0, [0.15, -0.1]),
    ("sharp C, zeta = 1e4", {"zeta": 1e4}, -1.0, [0.2]),
    ("stiff, mu/s_f = 1e3", {"mu_over_sf": 1e3}, -1.0, [0.1, -0.1]),
    ("exact rate form", {"rate_form": "exact"}, 0.5, [0.2]),
]


@pytest.mark.parametrize("name,kw,m0,segments", CASES, ids=[c[0] for c in CASES])
def test_integrator_matches_radau_oracle_on_the_same_grid(name, kw, m0, segments):
    p = stz.Params(**{**BASE, **kw})
    total = sum(abs(x) for x in segments if not isinstance(x, str))
    tau = np.linspace(0.0, total, 7)
    n_int = 16
    ref = oracle_on_grid(p, n_int, m0, segments, tau)
    sol = stz.solve(p, CELL, m0, segments, tau=tau, radii=RADII, rtol=1e-9, n_intervals=n_int)
    assert_close(sol, ref, 2e-8)
    np.testing.assert_allclose(sol.eps, ref["eps"], rtol=1e-7, atol=1e-10)


def test_integrator_matches_radau_oracle_for_a_table_law():
    r = np.linspace(0.100, 0.150, 11)
    p = stz.Params(**BASE, stress_law="table", table_r=tuple(r), table_g=tuple((CELL.r_in / r) ** 4))
    tau = np.linspace(0.0, 0.2, 7)
    ref = oracle_on_grid(p, 16, -1.0, [0.1, -0.1], tau)
    sol = stz.solve(p, CELL, -1.0, [0.1, -0.1], tau=tau, radii=RADII, rtol=1e-9, n_intervals=16)
    assert_close(sol, ref, 2e-8)


def test_near_fixed_point_start_matches_the_oracle():
    # m0 = 1 - 1e-9 at positive drive: the unstable 'no flow' state must be left at the right time
    p = stz.Params(**BASE)
    tau = np.linspace(0.0, 0.2, 5)
    ref = oracle_on_grid(p, 16, 1 - 1e-9, [0.2], tau)
    sol = stz.solve(p, CELL, 1 - 1e-9, [0.2], tau=tau, radii=RADII, rtol=1e-9, n_intervals=16)
    # the exponential escape from m = 1 amplifies both integrators' errors ~1e3-fold (the oracle's
    # absolute tolerance is 1e-4 of the 1e-9 bias), hence the looser bound
    assert_close(sol, ref, 1e-5)


def test_without_numba_solve_fails_with_a_clear_message():
    code = "\n".join(["import sys; sys.modules['numba'] = None", "import stz", "try:",
                      "    stz.solve(stz.Params(), stz.CouetteCell(), -1.0, [0.5], rtol=1e-4)",
                      "except ImportError as e:", "    print('ImportError:', e)"])
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "ImportError: stz needs numba" in r.stdout


def test_numba_errors_name_segment_and_steps():
    p = stz.Params(**BASE)
    with pytest.raises(stz.SolverError, match=r"segment 0 \(\+1 rad\): more than 50 steps"):
        stz.solve(p, CELL, -1.0, [1.0], rtol=1e-8, max_steps=50, n_intervals=32)


@pytest.mark.parametrize("zeta", [1.0, 10.0, 100.0, 1e3, 1e4])
def test_tabulated_P_matches_scipy(zeta):
    # the P table of the numba engine against scipy's P at random s (both forms share P)
    rng = np.random.default_rng(7)
    s = np.concatenate([rng.uniform(0.0, 1.0, 400), rng.uniform(1.0, 2.0, 200), rng.uniform(2, 12, 50),
                        1.0 + rng.normal(0, 3 / math.sqrt(zeta), 200)])
    s = np.abs(s[s != 0])
    rt = RateTable(zeta, "paper")
    rc = rodas_jit.rate_constants(rt)
    coef, flag, n_unit = rodas_jit.p_table(zeta)
    got = rodas_jit.p_values(s, coef, flag, n_unit, rodas_jit.cheb_matrix(), rc)
    ref = gammainc(zeta + 1.0, zeta * s)
    ok = ref > 1e-280
    rel = np.abs(got[ok] - ref[ok]) / ref[ok]
    # where C matters (P > 1e-30) as scipy to 3e-13; in the far tail scipy's own P is off by up to ~2e-12
    # (checked against mpmath at zeta = 1e3, s = 0.378: P = 4e-155)
    big = ref[ok] > 1e-30
    assert rel[big].max() < 3e-13, (rel[big].max(), s[ok][big][np.argmax(rel[big])])
    assert rel.max() < 5e-12, (rel.max(), s[ok][np.argmax(rel)])
    # where P underflows the table says so too (no garbage)
    assert np.all(got[~ok] <= 1e-270)
    assert np.any(flag != 0)  # built lazily


@pytest.mark.parametrize("zeta,s", [(1.0, (0.05, 0.5, 0.99, 3.0, 9.0)), (100.0, (0.1, 0.6, 0.95, 1.0, 1.1, 1.25)),
                                     (1e4, (0.75, 0.9))])
def test_kummer_series_of_the_table_matches_mpmath(zeta, s):
    # the table's pieces near yield are filled from M = P / D = 1F1(1; a+1; x) (a = zeta + 1), summed as a
    # series of positive terms (rodas_jit._kummer_m), instead of scipy's P at each node
    a1 = zeta + 1.0
    x = zeta * np.array(s)
    got = np.empty(x.size)
    rodas_jit._kummer_m(x, a1, got)
    mp.mp.dps = 30
    ref = np.array([float(mp.hyp1f1(1, a1 + 1, v)) for v in x])
    np.testing.assert_allclose(got, ref, rtol=2e-15)
    # and it is only used where it is short (zeta = 1e4 near yield falls back to scipy)
    assert rodas_jit._kummer_terms(100.0 * 0.999, 101.0) <= rodas_jit.KUMMER_MAX_TERMS
    assert rodas_jit._kummer_terms(1e4 * 0.999, 1e4 + 1.0) > rodas_jit.KUMMER_MAX_TERMS


def test_tabulated_P_matches_mpmath_near_yield():
    zeta = 1e3
    s = np.array([0.9, 0.97, 0.99, 0.999, 1.0, 1.001, 1.01, 1.05])
    rc = rodas_jit.rate_constants(RateTable(zeta, "exact"))
    coef, flag, n_unit = rodas_jit.p_table(zeta)
    got = rodas_jit.p_values(s, coef, flag, n_unit, rodas_jit.cheb_matrix(), rc)
    mp.mp.dps = 30
    ref = np.array([float(mp.gammainc(zeta + 1, 0, zeta * v, regularized=True)) for v in s])
    np.testing.assert_allclose(got, ref, rtol=1e-13)


def test_table_and_direct_P_give_the_same_solution(monkeypatch):
    p = stz.Params(**{**BASE, "zeta": 1e3})
    kw = dict(tau=np.linspace(0, 0.6, 7), radii=RADII, rtol=1e-7, n_intervals=32)
    a = stz.solve(p, CELL, -1.0, [0.3, -0.3], **kw)
    monkeypatch.setattr(solver_mod, "_USE_P_TABLE", False)
    b = stz.solve(p, CELL, -1.0, [0.3, -0.3], **kw)
    np.testing.assert_allclose(a.s_in, b.s_in, rtol=1e-8)
    np.testing.assert_allclose(a.m, b.m, atol=1e-8)


def test_cached_kernels_work_in_a_fresh_process():
    # the kernels are cached on disk (numba cache=True) and call scipy's P by a symbol name resolved in each
    # process: a new process (where scipy's library may load at another address) must load the cache and
    # give the same answer, not call a stale address
    kw = dict(rtol=1e-6, n_intervals=32)
    ref = stz.solve(stz.Params(), CELL, -1.0, [0.5, -0.5], **kw).s_in   # compiled or loaded: cache written
    code = ("import json, stz; s = stz.solve(stz.Params(), stz.CouetteCell(0.102, 0.146), -1.0, [0.5, -0.5], "
            "rtol=1e-6, n_intervals=32); print(json.dumps(s.s_in.tolist()))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(np.array(json.loads(r.stdout)), ref)


def _lobatto_spec(p, order, refine=1):
    from stz import autogrid
    r_f, width = autogrid._zones(p, CELL)
    return solver_mod.GridSpec(autogrid.N_BASE, r_f, width, order=order, refine=refine)


def test_recorded_step_sequence_replays_exactly():
    # the automatic grid's ladder replays one solve's accepted steps on other grids (stz.autogrid._ladder);
    # on the same grid the replay must be the same integration
    p = stz.Params(**BASE)
    seg, tau = np.array([0.5, 0.0, -0.5]), np.linspace(0.0, 1.0, 11)
    spec = _lobatto_spec(p, 5)
    rec = solver_mod._solve_on(p, CELL, -1.0, seg, tau, RADII, spec, 1e-4, 10000, record=10000)
    assert rec.steps.shape == (2, rec.n_steps - rec.n_rejected)
    assert set(np.unique(rec.steps[0])) == {0.0, 2.0}           # the stop has no steps
    np.testing.assert_allclose(rec.steps[1][rec.steps[0] == 0][-1], 0.5, rtol=1e-13)
    rep = solver_mod._solve_on(p, CELL, -1.0, seg, tau, RADII, spec, 1e-4, 10000, replay=rec.steps)
    assert rep.n_steps == rec.steps.shape[1] and rep.n_rejected == 0
    for name in ("s_in", "eps", "m", "u"):
        np.testing.assert_allclose(getattr(rep, name), getattr(rec, name), rtol=1e-12, atol=1e-15)


def test_difference_on_a_common_step_sequence_is_the_spatial_difference():
    # two grids on one replayed step sequence at a loose tolerance differ by what they differ at a tight one
    # (docs/solver.md: to 0.5 % at itol 1e-3), while two separate loose solves differ by step-control noise
    p = stz.Params(**BASE)
    seg, tau = np.array([1.0]), np.geomspace(0.005, 1.0, 8)
    a, b = _lobatto_spec(p, 5), _lobatto_spec(p, 7)
    tight = solver_mod.difference(*(solver_mod._solve_on(p, CELL, -1.0, seg, tau, RADII, s, 1e-10, 10 ** 6)
                                    for s in (a, b)))
    rec = solver_mod._solve_on(p, CELL, -1.0, seg, tau, RADII, a, 1e-3, 10000, record=10000)
    rep = solver_mod._solve_on(p, CELL, -1.0, seg, tau, RADII, b, 1e-3, 10000, replay=rec.steps)
    assert solver_mod.difference(rec, rep) == pytest.approx(tight, rel=0.02)
