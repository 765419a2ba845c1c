"""Stiff and extreme cases of the issue: each must give a finite, bounded, converged answer (or a clear error)."""
import numpy as np
import pytest

import stz
from stz import autogrid
from stz.grid import make_grid
from stz.solver import GridSpec
from stz.steady import wall_stiffness
from stz_oracle import Oracle, shape_function

BASE = dict(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
CELL = stz.CouetteCell(0.102, 0.146)
RADII = np.linspace(CELL.r_in, CELL.r_out, 5)
TAU = np.linspace(0.0, 1.0, 21)
SEGMENTS = [0.5, "stop", -0.5]          # a stop and a reversal mid-run


def check_sane(sol, m_tol=1e-6):
    for name in ("s_in", "eps", "m", "s", "phi", "u"):
        assert np.all(np.isfinite(getattr(sol, name))), name
    assert np.all(np.abs(sol.m) <= 1.0 + m_tol)
    np.testing.assert_allclose(sol.u[:, 0], CELL.r_in * sol.theta, rtol=1e-9, atol=1e-13)


CASES = [("zeta", v) for v in (1.0, 10.0, 100.0, 1e3, 1e4)] + \
        [("gamma", v) for v in (1e2, 1e4, 1e6)] + \
        [("lam", v) for v in (1e-4, 1e-2, 0.5)] + \
        [("mu_over_sf", v) for v in (10.0, 1e3, 1e4)]


@pytest.mark.parametrize("key,value", CASES)
def test_extreme_parameters_converge(key, value):
    p = stz.Params(**{**BASE, key: value})
    n_int = 64
    loose = stz.solve(p, CELL, -1.0, SEGMENTS, tau=TAU, radii=RADII, rtol=1e-5, n_intervals=n_int)
    tight = stz.solve(p, CELL, -1.0, SEGMENTS, tau=TAU, radii=RADII, rtol=1e-8, n_intervals=n_int)
    check_sane(loose)
    check_sane(tight)
    # the time integration converges: rtol 1e-5 within 1e-4 of rtol 1e-8 on the same grid (the stiffest
    # cases have global errors up to ~10 rtol)
    scale = np.max(np.abs(tight.s_in))
    assert np.max(np.abs(loose.s_in - tight.s_in)) <= 1e-4 * scale
    assert np.max(np.abs(loose.m - tight.m)) <= 1e-4
    uscale = np.max(np.abs(tight.u))
    assert np.max(np.abs(loose.u - tight.u)) <= 1e-4 * uscale
    # the drive reversal flips the wall stress
    assert tight.s_in[10] > 0 > tight.s_in[-1]


@pytest.mark.parametrize("law", ["1/r", "1/r2"])
def test_m0_plus_one_is_a_fixed_point(law):
    # m0 = +1 with positive drive: sign(s) - m = 0 exactly, no plastic flow ever, purely elastic loading
    p = stz.Params(**BASE, stress_law=law)
    sol = stz.solve(p, CELL, 1.0, [2.0], tau=np.linspace(0, 2, 11), radii=RADII, rtol=1e-6)
    assert np.all(sol.eps == 0.0)
    assert np.all(sol.m == 1.0)
    np.testing.assert_allclose(sol.s_in, wall_stiffness(p, CELL) * sol.tau, rtol=1e-13)
    # ... and reversing it flows at once (sign(s) - m = -2 once s < 0)
    rev = stz.solve(p, CELL, 1.0, [-0.5], tau=[0.5], radii=RADII, rtol=1e-6)
    assert rev.m[0, 0] < 0 and rev.eps[0, 0] < 0


def test_m0_just_below_one_still_yields():
    # m0 = 1 - 1e-12: the 'no flow' state is unstable once s > 1; the tiny bias must grow (BDF never
    # yielded here).  The answer is converged, not just finite.
    p = stz.Params(**BASE)
    tau = np.linspace(0, 1, 11)
    a = stz.solve(p, CELL, 1 - 1e-12, [1.0], tau=tau, radii=RADII, rtol=1e-6)
    # against a finer grid (Gauss-Lobatto panels of 8 nodes, 8x the automatic grid's base panels, ~400 nodes),
    # not composite Simpson on a's interval count: a's grid is of order 7, and since the automatic grid may
    # take 73 nodes here (split steps: autogrid._coarsen_split) Simpson on 72 intervals is 4e-5 off
    zones = autogrid._zones(p, CELL)
    b = stz.solve(p, CELL, 1 - 1e-12, [1.0], tau=tau, radii=RADII, rtol=1e-9,
                  grid=GridSpec(autogrid.N_BASE, *zones, order=8, refine=8))
    check_sane(a)
    assert a.s_in[-1] < 2.0            # yielded (elastic loading alone would give K ~ 166)
    assert a.m[-1, 0] < 0.95           # m left the fixed point near the wall
    np.testing.assert_allclose(a.s_in, b.s_in, rtol=1e-5)
    np.testing.assert_allclose(a.m, b.m, atol=1e-5)
    # fit grade too: yields at the right time, not merely eventually
    c = stz.solve(p, CELL, 1 - 1e-12, [1.0], tau=tau, radii=RADII, rtol=1e-3)
    np.testing.assert_allclose(c.s_in, b.s_in, rtol=2e-3)


def test_grid_point_with_s_exactly_one():
    p = stz.Params(**{**BASE, "zeta": 1e4})
    # a protocol that stops exactly when s(r_in) = 1 (m0 = 1: purely elastic, s_in = K Theta) and restarts
    # from there, forwards (stays a fixed point) and backwards (flows)
    K = wall_stiffness(p, CELL)
    for second in (0.5, -0.5):
        sol = stz.solve(p, CELL, 1.0, [1.0 / K, second], tau=[1.0 / K, 0.2, 1.0 / K + 0.5], radii=RADII,
                        rtol=1e-6)
        assert sol.s_in[0] == pytest.approx(1.0, rel=1e-14)
        check_sane(sol)
        assert (np.all(sol.eps == 0.0) if second > 0 else sol.eps[-1, 0] < 0)


def test_yield_radius_node_in_steady_flow():
    # put a node exactly at r_f and run long: s there tends to 1, m there tends to 1 from below
    p = stz.Params(**BASE)
    rf = stz.steady.r_f(p, CELL)
    radii = np.array([CELL.r_in, rf, CELL.r_out])
    sol = stz.solve(p, CELL, -1.0, [20.0], tau=[10.0, 20.0], radii=radii, rtol=1e-6)
    check_sane(sol)
    assert sol.s[-1, 1] == pytest.approx(1.0, abs=1e-4)
    assert 0.99 < sol.m[-1, 1] <= 1.0


def test_max_steps_gives_solver_error_not_garbage():
    p = stz.Params(**{**BASE, "gamma": 1e6, "mu_over_sf": 1e4})
    with pytest.raises(stz.SolverError, match="more than 50 steps"):
        stz.solve(p, CELL, -1.0, [1.0], rtol=1e-8, max_steps=50)


def test_adaptive_grid_resolves_a_narrow_flowing_band():
    # gamma = 1e6: r_f = 104.5 mm, a 2.5 mm flowing band that a fixed uniform grid under-resolves;
    # grid="adaptive" puts a third of the intervals there (measured: m error 1.3e-3 -> 4e-5 at rtol 1e-6)
    p = stz.Params(**{**BASE, "gamma": 1e6})
    tau = np.linspace(0.0, 1.0, 11)
    ref = stz.solve(p, CELL, -1.0, [0.5, -0.5], tau=tau, radii=RADII, rtol=1e-8, n_intervals=512)
    uni = stz.solve(p, CELL, -1.0, [0.5, -0.5], tau=tau, radii=RADII, rtol=1e-6, grid="uniform")
    ada = stz.solve(p, CELL, -1.0, [0.5, -0.5], tau=tau, radii=RADII, rtol=1e-6, grid="adaptive")
    e_uni = np.max(np.abs(uni.m - ref.m))
    e_ada = np.max(np.abs(ada.m - ref.m))
    assert e_ada < e_uni / 5
    assert np.max(np.abs(ada.s_in - ref.s_in)) < 1e-4 * np.max(np.abs(ref.s_in))
    assert ada.info["grid"] == "adaptive"
    with pytest.raises(ValueError, match="grid"):
        stz.solve(p, CELL, -1.0, [0.5], grid="fine")
    # the default (automatic grid, a node at the unsnapped r_f) does better than both fixed grids
    auto = stz.solve(p, CELL, -1.0, [0.5, -0.5], tau=tau, radii=RADII)
    assert np.max(np.abs(auto.m - ref.m)) < e_ada


def test_m0_just_below_one_matches_an_explicit_integrator():
    # independent check of the delayed yield: DOP853 with small steps follows the growth of the 1e-12 bias
    # exactly (the system is only mildly stiff, so it is stable at max_step 2e-5)
    from scipy.integrate import solve_ivp
    p = stz.Params(**BASE)
    radii = np.linspace(CELL.r_in, CELL.r_out, 5)
    grid = make_grid(CELL.r_in, CELL.r_out, radii, 16)
    orc = Oracle(p.zeta, p.gamma, p.lam, p.mu_over_sf, shape_function("1/r", CELL.r_in), CELL.r_in, CELL.r_out,
                 grid.r, grid.w)
    n = grid.n
    y0 = np.zeros(2 * n + 1)
    y0[1 + n:] = 1 - 1e-12
    tau = np.array([0.01, 0.02, 0.05, 0.1])
    r = solve_ivp(orc.f, (0, 0.1), y0, method="DOP853", t_eval=tau, rtol=1e-12, atol=1e-16, max_step=2e-5,
                  args=(1.0,))
    assert r.success
    sol = stz.solve(p, CELL, 1 - 1e-12, [0.1], tau=tau, radii=radii, rtol=1e-6, n_intervals=16)
    np.testing.assert_allclose(sol.s_in, r.y[0], rtol=2e-5)


LAW_CASES = [("power", 3.0, "zeta", 1e4), ("power", 0.5, "gamma", 1e6), ("power", 6.0, "mu_over_sf", 1e4),
             ("table", None, "lam", 1e-4), ("table", None, "zeta", 1.0), ("table", None, "lam", 0.5)]


@pytest.mark.parametrize("law,k,key,value", LAW_CASES)
def test_new_stress_laws_keep_the_extreme_guarantees(law, k, key, value):
    # no NaN, |m| <= 1, phi(r_in) = Theta, the reversal flips the stress, and rtol 1e-5 converges to 1e-8
    kw = dict(stress_law=law, k=k)
    if law == "table":
        r = np.linspace(0.098, 0.15, 14)
        kw.update(k=None, table_r=tuple(r), table_g=tuple((CELL.r_in / r) ** 6 * np.exp(-(r - CELL.r_in) / 0.1)))
    p = stz.Params(**{**BASE, key: value}, **kw)
    loose = stz.solve(p, CELL, -1.0, SEGMENTS, tau=TAU, radii=RADII, rtol=1e-5, n_intervals=48)
    tight = stz.solve(p, CELL, -1.0, SEGMENTS, tau=TAU, radii=RADII, rtol=1e-8, n_intervals=48)
    check_sane(loose)
    check_sane(tight)
    assert np.max(np.abs(loose.s_in - tight.s_in)) <= 1e-4 * np.max(np.abs(tight.s_in))
    assert np.max(np.abs(loose.m - tight.m)) <= 1e-4
    assert tight.s_in[10] > 0 > tight.s_in[-1]
