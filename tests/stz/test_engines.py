"""The numba engine (default) against the numpy reference path, and its tabulated P(a, x) against scipy/mpmath."""
import math

import mpmath as mp
import numpy as np
import pytest
from scipy.special import gammainc

import stz
import stz.solver as solver_mod
from stz.rate import RateTable

# numba is a core dependency; without it stz.solve falls back to the numpy engine (with a warning, tested
# below in a subprocess) and there is no numba engine to compare
import numba  # noqa: E402,F401  (a core dependency: a missing numba must fail the suite, not skip it)
from stz import rodas_jit  # noqa: E402

BASE = dict(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
CELL = stz.Cell(0.102, 0.146)
RADII = np.linspace(CELL.r_in, CELL.r_out, 5)
TAU = np.linspace(0.0, 1.0, 21)
SEGMENTS = [0.5, "stop", -0.5]


def assert_engines_agree(sa, sb, tol):
    scale = np.max(np.abs(sb.s_in))
    assert np.max(np.abs(sa.s_in - sb.s_in)) <= tol * scale
    assert np.max(np.abs(sa.m - sb.m)) <= tol
    uscale = max(np.max(np.abs(sb.u)), 1e-300)
    assert np.max(np.abs(sa.u - sb.u)) <= tol * uscale
    np.testing.assert_array_equal(sa.segment, sb.segment)
    np.testing.assert_array_equal(sa.theta, sb.theta)


def test_default_engine_is_numba():
    sol = stz.solve(stz.Params(**BASE), CELL, -1.0, [0.2], rtol=1e-3)
    assert sol.info["engine"] == "numba"
    with pytest.raises(ValueError, match="engine"):
        stz.solve(stz.Params(**BASE), CELL, -1.0, [0.2], engine="fortran")


@pytest.mark.parametrize("rtol", [1e-3, 1e-6, 1e-9])
def test_engines_agree_on_the_paper_case(rtol):
    p = stz.Params(**BASE)
    kw = dict(tau=TAU, radii=RADII, rtol=rtol)
    a = stz.solve(p, CELL, -1.0, SEGMENTS, engine="numba", **kw)
    b = stz.solve(p, CELL, -1.0, SEGMENTS, engine="numpy", **kw)
    # same scheme and step control: the step sequences coincide and the answers agree far inside rtol
    assert a.n_steps == b.n_steps and a.n_rejected == b.n_rejected
    assert_engines_agree(a, b, 1e-3 * rtol)


CASES = [("zeta", v) for v in (1.0, 10.0, 1e3, 1e4, np.inf)] + \
        [("gamma", v) for v in (1e2, 1e6)] + \
        [("lam", v) for v in (1e-4, 0.5)] + \
        [("mu_over_sf", v) for v in (10.0, 1e4)] + \
        [("stress_law", "1/r2"), ("rate_form", "exact")]


@pytest.mark.parametrize("key,value", CASES)
def test_engines_agree_on_extreme_cases(key, value):
    p = stz.Params(**{**BASE, key: value})
    kw = dict(tau=TAU, radii=RADII, rtol=1e-6, n_intervals=32)
    a = stz.solve(p, CELL, -1.0, SEGMENTS, engine="numba", **kw)
    b = stz.solve(p, CELL, -1.0, SEGMENTS, engine="numpy", **kw)
    # the step sequences may part where an error estimate sits at 1.0 to rounding; both are within rtol
    assert_engines_agree(a, b, 1e-5)


@pytest.mark.parametrize("m0", [1.0, 1 - 1e-12])
def test_engines_agree_near_the_fixed_point(m0):
    p = stz.Params(**BASE)
    tau = np.linspace(0, 1, 11)
    a = stz.solve(p, CELL, m0, [1.0], tau=tau, radii=RADII, rtol=1e-6)
    b = stz.solve(p, CELL, m0, [1.0], tau=tau, radii=RADII, rtol=1e-6, engine="numpy")
    assert_engines_agree(a, b, 1e-6)
    if m0 == 1.0:
        assert np.all(a.eps == 0.0) and np.all(a.m == 1.0)


def test_engines_agree_with_a_profile_and_many_segments():
    p = stz.Params(**BASE)
    segs = [0.3, -0.2, "stop", 0.4, -0.6]
    tau = np.linspace(0, 1.5, 31)
    m0 = (np.array([CELL.r_in, CELL.r_out]), np.array([-0.8, 0.3]))
    a = stz.solve(p, CELL, m0, segs, tau=tau, radii=RADII, rtol=1e-6, grid="adaptive")
    b = stz.solve(p, CELL, m0, segs, tau=tau, radii=RADII, rtol=1e-6, grid="adaptive", engine="numpy")
    assert_engines_agree(a, b, 1e-6)


def test_numba_errors_match_the_reference_path():
    p = stz.Params(**{**BASE, "gamma": 1e6, "mu_over_sf": 1e4})
    for engine in ("numba", "numpy"):
        with pytest.raises(stz.SolverError, match=r"segment 0 \(\+1 rad\): more than 50 steps"):
            stz.solve(p, CELL, -1.0, [1.0], rtol=1e-8, max_steps=50, engine=engine)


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
    kw = dict(tau=TAU, radii=RADII, rtol=1e-7, n_intervals=32)
    a = stz.solve(p, CELL, -1.0, SEGMENTS, **kw)
    monkeypatch.setattr(solver_mod, "_USE_P_TABLE", False)
    b = stz.solve(p, CELL, -1.0, SEGMENTS, **kw)
    assert_engines_agree(a, b, 1e-8)


def test_cached_kernels_work_in_a_fresh_process():
    # the kernels are cached on disk (numba cache=True) and call scipy's P by a symbol name resolved in each
    # process: a new process (where scipy's library may load at another address) must load the cache and
    # give the same answer, not call a stale address
    import json
    import subprocess
    import sys
    from pathlib import Path
    stz.solve(stz.Params(**BASE), CELL, -1.0, [0.3], rtol=1e-4)   # compiled or loaded here: cache written
    code = ("import json, stz; s = stz.solve(stz.Params(), stz.Cell(), -1.0, [0.5, -0.5], rtol=1e-6); "
            "print(json.dumps(s.s_in.tolist()))")
    root = Path(stz.__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, timeout=600)
    assert r.returncode == 0, r.stderr
    got = np.array(json.loads(r.stdout))
    ref = stz.solve(stz.Params(), stz.Cell(), -1.0, [0.5, -0.5], rtol=1e-6, engine="numpy").s_in
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_without_numba_solve_falls_back_to_numpy_with_a_warning():
    import json
    import subprocess
    import sys
    from pathlib import Path
    code = ("import sys, json, warnings; sys.modules['numba'] = None\n"
            "import stz\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            "    s = stz.solve(stz.Params(), stz.Cell(), -1.0, [0.5], rtol=1e-4)\n"
            "print(json.dumps([s.info['engine'], [str(x.message) for x in w], s.s_in.tolist()]))")
    root = Path(stz.__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, timeout=600)
    assert r.returncode == 0, r.stderr
    engine, msgs, s_in = json.loads(r.stdout)
    assert engine == "numpy"
    assert any("numba cannot be imported" in m and "engine='numpy'" in m for m in msgs)
    ref = stz.solve(stz.Params(), stz.Cell(), -1.0, [0.5], rtol=1e-4).s_in
    np.testing.assert_allclose(s_in, ref, rtol=1e-9)
