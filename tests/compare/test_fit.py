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


def test_a_parameter_the_data_push_past_its_bound_is_held_there_and_marked(monkeypatch):
    """Truth zeta = 100 with zeta's bounds moved to (300, 1e4): the optimum lies on the lower bound. The fit
    must not fail (a zero or singular Jacobian column there) nor give zeta a two-sided error: it holds zeta on
    300, refits the rest with finite errors, and says so, also through its cache (as_dict / from_dict)."""
    from compare.models import stz_fit
    monkeypatch.setitem(stz_fit.BOUNDS, "zeta", (300.0, 1e4))
    data = synthetic()
    res = fit(data, [{**TRUE, "zeta": 1000.0}], rtol=1e-6)
    assert res.at_bound == ("zeta",)
    assert res.values["zeta"] == pytest.approx(300.0, rel=1e-5)
    assert np.isnan(res.stderr["zeta"]) and np.all(np.isnan(res.corr[res.free.index("zeta")]))
    for k in ("lam", "gamma", "mu_over_sf"):
        assert res.stderr[k] > 0 and np.isfinite(res.stderr[k]), k
    assert np.isfinite(res.r_f_stderr)
    back = stz_fit.FitResult.from_dict(res.as_dict())
    assert back.at_bound == ("zeta",) and np.isnan(back.stderr["zeta"])
    # a cache from before at_bound was recorded: found again from the values, its old stderr dropped
    old = {k: v for k, v in res.as_dict().items() if k != "at_bound"} | {"zeta_stderr": 0.0}
    assert stz_fit.FitResult.from_dict(old).at_bound == ("zeta",)
    assert np.isnan(stz_fit.FitResult.from_dict(old).stderr["zeta"])
    # a fit whose optimum is inside the bounds marks nothing
    monkeypatch.setitem(stz_fit.BOUNDS, "zeta", (1.0, 1e4))
    assert fit(data, [TRUE], rtol=1e-6).at_bound == ()


def test_every_free_parameter_on_its_bound_is_an_error(monkeypatch):
    from compare.models import stz_fit
    monkeypatch.setitem(stz_fit.BOUNDS, "zeta", (300.0, 1e4))
    with pytest.raises(FitError, match="every free parameter"):
        fit(synthetic(), [{**TRUE, "zeta": 1000.0}], free=("zeta",), rtol=1e-6)


def _dem_fit_data(name):
    """A real run's fit data (kappa 1e3 at dt/2, its power-law stress exponent) and its section-IV starts."""
    import json
    from pathlib import Path
    z = np.load(Path(__file__).parent / "data" / name)
    m = json.loads(str(z["meta"]))
    data = FitData(stz.CouetteCell(r_in=m["r_in"], r_out=m["r_out"]), m["segments"], m["t_rev"], z["theta"], z["r"],
                   z["u"], z["torque_theta_acc"], z["torque_norm"], m0=m["m0"], stress_law=m["stress_law"], k=m["k"])
    return data, m.get("starts")


def _neg2_loglik(res, data):
    from compare.models import stz_fit
    return stz_fit.neg2_loglik([(res.sigma_u, res.sigma_torque, None)], [data])


def test_of_two_basins_the_fit_keeps_the_more_likely():
    """Replica 1: two starts alone find two minima (zeta on its lower bound; zeta about 60 with 2.7x smaller
    displacement rms). The multi-start fit must keep the more likely one (each data set's noise concentrated
    out), not the one the guessed pass-1 weights prefer (it kept the bound one before fit version 3)."""
    data, _ = _dem_fit_data("fit_two_basins.npz")
    starts = [{"lam": 0.03, "gamma": 850.0, "zeta": 3.0, "mu_over_sf": 100.0},
              {"lam": 0.02, "gamma": 780.0, "zeta": 100.0, "mu_over_sf": 100.0}]
    alone = [fit(data, [st], n_refine=1) for st in starts]
    assert alone[0].at_bound == ("zeta",) and not alone[1].at_bound       # two basins, as the fixture says
    res = fit(data, starts)
    assert _neg2_loglik(res, data) <= min(_neg2_loglik(r, data) for r in alone) + 1e-3
    assert not res.at_bound and res.values["zeta"] == pytest.approx(alone[1].values["zeta"], rel=0.05)


def test_a_basin_that_no_free_start_reaches_is_found_by_holding_zeta():
    """Replica 2: from all six section-IV starts, fits free from the guessed weights flow to zeta's lower bound
    (what fit version 3 returned). With zeta held at each start's value first, the start at zeta 30 keeps an
    interior minimum (zeta about 24) whose likelihood is exp(121) higher; the fit must return it, and it must
    be a fixed point of the reweighting (each set's scale its own rms there)."""
    from compare.models import stz_fit
    data, starts = _dem_fit_data("fit_hidden_basin.npz")
    free_only = min((stz_fit._Problem([data], [{"u": 0.01 * np.ptp(data.u), "t": 0.05}], 1e-5,
                                      stz_fit._count_data([data], stz_fit.PARAMS), 200).explore(
                                          stz_fit.parameters(st)) for st in starts[:3]), key=lambda t: t[0])
    assert stz_fit.on_bound(stz_fit._values(free_only[1].params), stz_fit.PARAMS) == ["zeta"]
    res = fit(data, starts)
    assert not res.at_bound and 15.0 < res.values["zeta"] < 40.0
    assert _neg2_loglik(res, data) < free_only[0] - 200.0
    again = fit(data, [res.values], n_refine=1)                            # the fixed point returns itself
    assert again.values["zeta"] == pytest.approx(res.values["zeta"], rel=1e-2)


def test_a_reweighting_that_does_not_settle_is_a_clear_error(monkeypatch):
    """The fit must not return a point that is not the reweighting's fixed point: with a tolerance no pass can
    meet, the fit says so instead of returning the last pass."""
    from compare.models import stz_fit
    monkeypatch.setattr(stz_fit, "SETTLE_MAX", 2)
    monkeypatch.setattr(stz_fit, "SETTLE_RTOL", 0.0)
    with pytest.raises(FitError, match="did not settle in 2 passes"):
        fit(synthetic(), [TRUE], rtol=1e-6)
