"""stz.solve: the Couette cell (eqs. 15-20) -- identities, accuracy, protocols, and input errors."""
import numpy as np
import pytest

import stz
from stz.grid import make_grid
from stz.steady import elastic_phi, wall_stiffness

P = stz.Params(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
CELL = stz.CouetteCell(0.102, 0.146)
RADII = np.linspace(0.102, 0.146, 7)
TAU = np.linspace(0.0, 1.0, 51)


def errors(sol, ref):
    """(relative error in s_in, error in u relative to the displacement scale at each tau, abs error in m)."""
    es = np.max(np.abs(sol.s_in - ref.s_in)) / np.max(np.abs(ref.s_in))
    scale = np.max(np.abs(ref.u), axis=1)
    ok = scale > 0
    eu = np.max(np.abs(sol.u - ref.u)[ok] / scale[ok, None])
    em = np.max(np.abs(sol.m - ref.m))
    return es, eu, em


@pytest.fixture(scope="module")
def reference():
    # converged in time (rtol 1e-10) and space (512 Simpson intervals; the default at 1e-6 is 96)
    return stz.solve(P, CELL, m0=-1.0, segments=[1.0], tau=TAU, radii=RADII, rtol=1e-10, n_intervals=512)


def test_shapes_and_basic_identities(reference):
    sol = reference
    assert sol.s_in.shape == sol.theta.shape == sol.tau.shape == (TAU.size,)
    for a in (sol.eps, sol.m, sol.s, sol.phi, sol.u):
        assert a.shape == (TAU.size, RADII.size)
    # the ring rotation at the inner wall equals Theta exactly (eq. 16's prefactor), u(r_out) = 0
    np.testing.assert_allclose(sol.phi[:, 0], sol.theta, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(sol.u[:, 0], RADII[0] * sol.theta, rtol=1e-10, atol=1e-14)
    assert np.all(sol.u[:, -1] == 0.0)
    np.testing.assert_allclose(sol.s, np.outer(sol.s_in, RADII[0] / RADII), rtol=1e-14)
    # elastic start: s_in = K Theta while the stress is well below the flow stress
    K = wall_stiffness(P, CELL)
    early = stz.solve(P, CELL, -1.0, [0.003], tau=[0.001, 0.003], radii=RADII, rtol=1e-8)
    np.testing.assert_allclose(early.s_in, K * early.tau, rtol=1e-6)
    assert np.all(np.abs(sol.m) <= 1.0)


def test_eq16_is_kept_by_the_integrator():
    # s_in is integrated as a state; eq. 16 (s_in = K [Theta - 2 int eps/r]) must hold to rounding error
    radii = np.linspace(CELL.r_in, CELL.r_out, 5)
    grid = make_grid(CELL.r_in, CELL.r_out, radii, 32)
    sol = stz.solve(P, CELL, -1.0, [0.7, -0.3], tau=np.linspace(0, 1.0, 11), radii=radii, rtol=1e-5,
                    n_intervals=32)
    # phi at r_in from its pieces: phi(r_in) = 2 int eps/r + s_in/K  ==  Theta
    K = wall_stiffness(P, CELL)
    plastic = sol.phi[:, 0] - elastic_phi(P, CELL, [CELL.r_in], sol.s_in)[:, 0]
    np.testing.assert_allclose(K * (sol.theta - plastic), sol.s_in, rtol=1e-9, atol=1e-11)
    assert grid.n == sol.n_grid


@pytest.mark.parametrize("rtol", [1e-6, 1e-4, 1e-3])
def test_default_solve_meets_rtol_against_converged_reference(reference, rtol):
    sol = stz.solve(P, CELL, m0=-1.0, segments=[1.0], tau=TAU, radii=RADII, rtol=rtol)
    es, eu, em = errors(sol, reference)
    assert max(es, eu, em) <= rtol, (es, eu, em)
    # the estimates it reports are honest: each below rtol's share, and the total not far below the truth
    assert sol.info["grid"] == "auto" and sol.info["rtol_met"]
    # the automatic grid aims at 0.35 rtol in space and fills the rest of 0.7 rtol in time
    assert sol.info["err_space"] <= 0.35 * rtol and sol.info["err_space"] + sol.info["err_time"] <= 0.71 * rtol
    assert max(es, eu, em) <= 3 * (sol.info["err_space"] + sol.info["err_time"])
    assert sol.info["n_intervals"] == sol.n_grid - 1
    # the grid to hold (no correction then) is at most the correcting rung, its own error within the space
    # share, and a solve held on it meets rtol too
    held = sol.info["corrected_by"]
    assert held is None or (sol.grid.refine, sol.grid.order) <= held   # the ladder's order of rungs
    assert sol.grid.err_space <= 0.35 * rtol
    spec, err = stz.choose_grid(P, CELL, m0=-1.0, segments=[1.0], tau=TAU, radii=RADII, rtol=rtol)
    assert spec == sol.grid and err == sol.grid.err_space
    on_held = stz.solve(P, CELL, m0=-1.0, segments=[1.0], tau=TAU, radii=RADII, rtol=rtol, grid=spec)
    assert max(errors(on_held, reference)) <= rtol


def test_fixed_grid_at_fit_grade():
    sol = stz.solve(P, CELL, m0=-1.0, segments=[1.0], tau=TAU, radii=RADII, rtol=1e-3, n_intervals=32)
    assert max(errors(sol, stz.solve(P, CELL, -1.0, [1.0], TAU, RADII, rtol=1e-10, n_intervals=512))) <= 1e-3
    assert sol.info["grid"] == "uniform" and np.isnan(sol.info["err_space"])


def test_dense_output_matches_exact_stops():
    # values between steps come from the scheme's dense output; compare with stopping exactly there
    stops = [0.013, 0.1, 0.37]
    tau_dense = np.unique(np.concatenate([np.linspace(0, 0.6, 61), stops]))
    sol = stz.solve(P, CELL, -1.0, [0.6], tau=tau_dense, radii=RADII, rtol=1e-7, n_intervals=32)
    for t in stops:
        exact = stz.solve(P, CELL, -1.0, [t], tau=[t], radii=RADII, rtol=1e-7, n_intervals=32)
        j = int(np.flatnonzero(tau_dense == t)[0])
        assert exact.s_in[0] == pytest.approx(sol.s_in[j], rel=2e-7)
        np.testing.assert_allclose(exact.m[0], sol.m[j], atol=2e-7)
        np.testing.assert_allclose(exact.u[0], sol.u[j], rtol=2e-7, atol=1e-12)


def test_reversal_and_stop_mid_run():
    tau = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    a = stz.solve(P, CELL, -1.0, [0.5, -0.5], tau=tau, radii=RADII, rtol=1e-6)
    b = stz.solve(P, CELL, -1.0, [0.5, "stop", -0.5], tau=tau, radii=RADII, rtol=1e-6)
    ref = stz.solve(P, CELL, -1.0, [0.5, -0.5], tau=tau, radii=RADII, rtol=1e-9, n_intervals=256)
    # a stop changes no state
    np.testing.assert_allclose(b.s_in, a.s_in, rtol=1e-12)
    np.testing.assert_allclose(b.u, a.u, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(b.theta, [0.0, 0.25, 0.5, 0.25, 0.0])
    assert list(b.segment) == [0, 0, 0, 2, 2]
    # reversal: the stress changes sign, m follows the new drive near the wall
    assert a.s_in[2] > 1.0 and a.s_in[-1] < -0.9
    assert a.m[2, 0] > 0.5 and a.m[-1, 0] < -0.5
    es, eu, em = errors(stz.solve(P, CELL, -1.0, [0.5, -0.5], tau=tau, radii=RADII, rtol=1e-6), ref)
    assert max(es, eu, em) < 1e-6, (es, eu, em)
    # one long segment == two equal halves in the same direction (separately integrated)
    c = stz.solve(P, CELL, -1.0, [0.5, 0.5], tau=tau, radii=RADII, rtol=1e-8)
    d = stz.solve(P, CELL, -1.0, [1.0], tau=tau, radii=RADII, rtol=1e-8)
    np.testing.assert_allclose(c.s_in, d.s_in, rtol=1e-7)


def test_mirror_symmetry():
    # negative drive from -m0 is the mirror image of positive drive from m0
    a = stz.solve(P, CELL, -0.3, [0.4, -0.6], tau=np.linspace(0, 1, 9), radii=RADII, rtol=1e-6)
    b = stz.solve(P, CELL, 0.3, [-0.4, 0.6], tau=np.linspace(0, 1, 9), radii=RADII, rtol=1e-6)
    np.testing.assert_allclose(b.s_in, -a.s_in, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(b.m, -a.m, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(b.u, -a.u, rtol=1e-12, atol=1e-16)


def test_initial_profiles():
    f = lambda r: -1.0 + 0.5 * (r - CELL.r_in) / (CELL.r_out - CELL.r_in)  # noqa: E731
    rr = np.linspace(CELL.r_in, CELL.r_out, 41)
    a = stz.solve(P, CELL, f, [0.3], tau=[0.0, 0.3], radii=RADII, rtol=1e-6)
    b = stz.solve(P, CELL, (rr, f(rr)), [0.3], tau=[0.0, 0.3], radii=RADII, rtol=1e-6)
    np.testing.assert_allclose(a.m[0], f(RADII), rtol=1e-14)
    np.testing.assert_allclose(b.s_in, a.s_in, rtol=1e-12)


def test_default_outputs():
    sol = stz.solve(P, CELL, -1.0, [0.2, "stop", -0.1])
    np.testing.assert_allclose(sol.tau, [0.0, 0.2, 0.2, 0.3], rtol=1e-15)
    np.testing.assert_array_equal(sol.radii, [CELL.r_in, 0.124, CELL.r_out])


@pytest.mark.parametrize("bad,match", [
    (dict(segments=[1.0, "pause"]), "segments\\[1\\]"),
    (dict(segments=[]), "segments"),
    (dict(tau=[0.5, 0.2]), "sorted"),
    (dict(tau=[0.0, 1.5]), "tau must lie"),
    (dict(tau=[0.0, np.nan, 1.0]), "sorted"),          # a NaN inside: its steps fail the order check
    (dict(tau=[0.0, 0.5, np.inf]), "finite"),
    (dict(radii=[0.1]), "radii"),
    (dict(radii=[0.11, np.nan, 0.12]), "radii must lie"),   # a NaN anywhere, not only at the ends
    (dict(radii=[]), "radii must lie"),
    (dict(m0=1.5), "m0"),
    (dict(rtol=0.0), "rtol"),
])
def test_bad_input_gives_clear_errors(bad, match):
    kw = dict(m0=-1.0, segments=[1.0], tau=[0.0, 1.0], radii=RADII, rtol=1e-3)
    kw.update(bad)
    with pytest.raises(ValueError, match=match):
        stz.solve(P, CELL, **kw)


def test_bad_parameters():
    with pytest.raises(ValueError, match="zeta"):
        stz.Params(zeta=0.0)
    with pytest.raises(ValueError, match="gamma"):
        stz.Params(gamma=-1.0)
    with pytest.raises(ValueError, match="stress_law"):
        stz.Params(stress_law="1/r3")
    with pytest.raises(ValueError, match="r_out must be > r_in"):
        stz.CouetteCell(0.146, 0.102)
    assert stz.Cell is stz.CouetteCell   # the former name, still used by the compare side


def test_unsolvable_case_raises_solver_error():
    with pytest.raises(stz.SolverError, match="steps"):
        stz.solve(P, CELL, -1.0, [1.0], rtol=1e-8, max_steps=5)


TABLE_R = tuple(np.linspace(0.100, 0.150, 11))
LAWS = {"1/r": dict(stress_law="1/r"), "1/r2": dict(stress_law="1/r2"), "k=3.5": dict(stress_law="power", k=3.5),
        "table": dict(stress_law="table", table_r=TABLE_R, table_g=tuple((0.102 / np.array(TABLE_R)) ** 5))}


@pytest.mark.parametrize("law", list(LAWS))
def test_wall_rotation_identity_every_stress_law(law):
    # phi(r_in) = Theta exactly for any law (the prefactor of the generalised eq. 16)
    p = stz.Params(**LAWS[law])
    sol = stz.solve(p, CELL, -1.0, [0.4, -0.2], tau=np.linspace(0, 0.6, 13), radii=RADII, rtol=1e-5,
                    n_intervals=32)
    np.testing.assert_allclose(sol.phi[:, 0], sol.theta, rtol=1e-10, atol=1e-14)
    k = {"1/r": 1, "1/r2": 2, "k=3.5": 3.5, "table": 5}[law]
    np.testing.assert_allclose(sol.s, np.outer(sol.s_in, (CELL.r_in / RADII) ** k), rtol=1e-12)


def test_sharp_rate_limit_zeta_infinite():
    # zeta = inf: C = max(|s| - 1, 0); no creep below the flow stress, so the outer wall stays elastic
    p = stz.Params(zeta=np.inf)
    # its kink at s = 1 moves between nodes: second-order spatial convergence, and the automatic grid says
    # it stopped at max_intervals short of rtol (the answer is still accurate to ~1e-5)
    with pytest.warns(stz.SpaceToleranceWarning, match=r"could not meet rtol=1e-06: estimated spatial error"):
        sol = stz.solve(p, CELL, -1.0, [1.0], tau=[0.5, 1.0], radii=RADII, rtol=1e-6, max_intervals=1024)
    assert sol.info["rtol_met"] is False and 1e-6 < sol.info["err_space"] < 1e-4
    assert np.all(np.isfinite(sol.u)) and np.all(np.abs(sol.m) <= 1.0)
    assert np.all(sol.eps[:, -1] == 0.0) and np.all(sol.m[:, -1] == -1.0)
    assert sol.s_in[-1] == pytest.approx(stz.steady.s_in_inf(p, CELL), rel=1e-3)


def test_exact_rate_form_in_the_cell():
    # the exact gamma-integral form of eq. 12 runs through the same solver; at zeta = 100 it differs
    # from the paper's Stirling form by ~0.1 % in C near s = 1, so the torques differ slightly
    pe = stz.Params(rate_form="exact")
    a = stz.solve(P, CELL, -1.0, [1.0], tau=[0.05, 1.0], radii=RADII, rtol=1e-7)
    b = stz.solve(pe, CELL, -1.0, [1.0], tau=[0.05, 1.0], radii=RADII, rtol=1e-7)
    rel = np.abs(b.s_in / a.s_in - 1)
    assert np.all(rel > 1e-6) and np.all(rel < 1e-2)
    assert b.s_in[-1] == pytest.approx(stz.steady.s_in_inf(pe, CELL), rel=1e-3)
