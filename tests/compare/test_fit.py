"""The STZ fit: parameter recovery from synthetic data with known truth, and clear errors."""
import numpy as np
import pytest

import stz
from compare.models import estimates
from compare.models.stz_fit import FitData, FitError, fit, initial_estimates, predict

CELL = stz.CouetteCell(r_in=0.102, r_out=0.146)
TRUE = {"lam": 0.04, "gamma": 18000.0, "zeta": 100.0, "mu_over_sf": 100.0}
SEGMENTS = [-0.8, "stop", 0.4]
R = np.linspace(0.102, 0.146, 8)[1:-1]
THETA = np.linspace(0.01, 0.4, 14)
TQ_TAU = np.linspace(0.6, 1.2, 25)


def synthetic(noise_u=2e-5, noise_t=0.01, seed=1):
    empty = FitData(CELL, SEGMENTS, 0.8, THETA, R, np.zeros((THETA.size, R.size)), TQ_TAU, np.zeros(TQ_TAU.size))
    pr = predict(TRUE, empty, rtol=1e-7)
    rng = np.random.default_rng(seed)
    u = pr.u + rng.normal(0, noise_u, pr.u.shape)
    tq = pr.torque_norm + rng.normal(0, noise_t, TQ_TAU.size)
    return FitData(CELL, SEGMENTS, 0.8, THETA, R, u, TQ_TAU, tq)


def test_recovers_parameters_from_a_poor_start_within_standard_errors():
    data = synthetic()
    poor = {"lam": 0.3, "gamma": 800.0, "zeta": 8.0, "mu_over_sf": 1500.0}
    res = fit(data, [poor], rtol=1e-6)
    for k, v in TRUE.items():
        se = res.stderr[k]
        assert se > 0 and np.isfinite(se)
        assert abs(res.values[k] - v) < 3.5 * se, (k, res.values[k], v, se)
    # noise levels are recovered, and r_f matches the model's steady yield radius (115.6 mm, issue 4)
    assert res.sigma_u == pytest.approx(2e-5, rel=0.3)
    assert res.r_f == pytest.approx(0.1156, abs=3 * res.r_f_stderr + 2e-4)
    assert res.corr.shape == (4, 4) and np.allclose(np.diag(res.corr), 1.0)


def test_steady_estimates_start_near_the_truth():
    """The paper's section-IV procedure on exact model data lands within 10 % of lam and gamma."""
    w, lg = estimates.steady_omega_profile(R, 0.1156, 100.0, CELL, estimates.law_params("1/r"))
    data = synthetic(noise_u=0.0, noise_t=0.0)
    starts = {s["zeta"]: s for s in initial_estimates(data, R, w)}
    s = starts[100.0]
    assert s["lam"] == pytest.approx(TRUE["lam"], rel=0.1)
    assert s["gamma"] == pytest.approx(TRUE["gamma"], rel=0.1)


def test_too_few_rings_or_frames_is_a_clear_error():
    with pytest.raises(FitError, match="at least 3"):
        FitData(CELL, SEGMENTS, 0.8, THETA, R[:2], np.zeros((THETA.size, 2)))
    with pytest.raises(FitError, match="at least 4"):
        FitData(CELL, SEGMENTS, 0.8, THETA[:3], R, np.zeros((3, R.size)))
    with pytest.raises(FitError, match="NaN"):
        u = np.zeros((THETA.size, R.size))
        u[2, 1] = np.nan
        FitData(CELL, SEGMENTS, 0.8, THETA, R, u)


def test_fit_that_cannot_converge_is_an_error():
    """Pure noise with one evaluation allowed: least squares stops without converging and says so."""
    data = synthetic()
    with pytest.raises(FitError):
        fit(data, [TRUE], max_nfev=1)
