"""Steady-state estimates (section IV) against the STZ solver's long-time limits."""
import numpy as np
import pytest

import stz
from compare.models import estimates
from compare.models.fabric_to_m import a_star_from_steady, a_star_from_transient, m_steady
from compare.models.tracking import agreement, sign_change_travel

CELL = stz.CouetteCell(r_in=0.102, r_out=0.146)
LAW = estimates.law_params("1/r")


def test_steady_profile_matches_the_solver_in_steady_flow():
    """Ring rotation rate in long steady shear equals the eq.-22 profile with r_f from the solver."""
    p = stz.Params(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
    r = np.linspace(0.104, 0.144, 6)
    tau = np.array([1.5, 1.6])
    sol = stz.solve(p, CELL, m0=0.0, segments=[1.6], tau=tau, radii=r, rtol=1e-8)
    omega_solver = np.diff(sol.phi, axis=0)[0] / np.diff(tau)[0]
    r_f = CELL.r_in * sol.s_in[-1]
    w, lg = estimates.steady_omega_profile(r, r_f, 100.0, CELL, LAW)
    assert lg == pytest.approx(0.04 * 18000.0, rel=2e-3)
    assert np.allclose(w, omega_solver, atol=2e-3)


def test_saturated_strain_is_eq21_and_zero_inside_r_f():
    r = np.array([0.11, 0.12, 0.13])
    eps = estimates.saturated_strain(r, 0.115, CELL, LAW, lam=0.04)
    assert eps[0] == 0.0
    want = 0.04 * (r[1:] / 0.115) * np.log((r[1:] + 0.115) / (r[1:] - 0.115))
    assert np.allclose(eps[1:], want, rtol=1e-12)


def test_fit_steady_profile_recovers_r_f():
    r = np.linspace(0.104, 0.144, 6)
    w, _ = estimates.steady_omega_profile(r, 0.118, 50.0, CELL, LAW)
    sf = estimates.fit_steady_profile(r, w, CELL, 50.0, LAW)
    assert sf.r_f == pytest.approx(0.118, rel=1e-4)


def test_lambda_from_reversal_recovers_lambda_from_eq21_rotations():
    r_f = 0.116
    rings = np.array([0.12, 0.125, 0.13, 0.135, 0.14])
    phi = np.empty(rings.size)
    for k, r0 in enumerate(rings):
        rq = np.linspace(r0, CELL.r_out, 4001)
        phi[k] = np.trapezoid(2 * estimates.saturated_strain(rq, r_f, CELL, LAW, 0.03) / rq, rq)
    assert estimates.lambda_from_reversal(rings, phi, r_f, CELL, LAW) == pytest.approx(0.03, rel=1e-6)
    with pytest.raises(ValueError, match="outside r_f"):
        estimates.lambda_from_reversal(rings, phi, 0.2, CELL, LAW)


def test_fabric_scale_and_tracking_numbers():
    r = np.linspace(0.105, 0.143, 6)
    m = m_steady(r, 0.12, -1, CELL, LAW)
    assert np.all(m[r > 0.12] == -1.0) and np.allclose(m[r < 0.12], -r[r < 0.12] / 0.12)
    assert a_star_from_steady(0.07 * m, m) == pytest.approx(0.07)
    assert a_star_from_transient(0.05 * m, m) == pytest.approx(0.05)
    assert sign_change_travel([0, 1, 2, 3], [-1, -0.5, 0.5, 1]) == pytest.approx(1.5)
    assert np.isnan(sign_change_travel([0, 1, 2], [1, 2, 3]))
    ag = agreement([0, 1, 2, 3], [0, 1, 2, 3.5])
    assert ag["pearson_r"] > 0.99 and ag["rms"] == pytest.approx(0.25)
