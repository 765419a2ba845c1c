"""Error against cost: the window scatter of a series with known noise, and the solver's work-precision."""
import numpy as np
import pytest

from compare.study.error_cost import solver_error_cost, window_scatter


def test_window_scatter_of_white_noise_falls_as_one_over_root_L():
    rng = np.random.default_rng(0)
    x = 10.0 + rng.normal(0, 1.0, 64000)
    for n_win in (16, 64):
        L, err = window_scatter(x, n_win)
        assert L == 64000 // n_win
        assert err == pytest.approx(1.0 / np.sqrt(L) / 10.0, rel=0.4)
    with pytest.raises(ValueError, match="cannot make"):
        window_scatter(x[:3], 4)


def test_solver_error_falls_with_rtol():
    tab = solver_error_cost(rtols=(1e-2, 1e-4, 1e-6))
    err = tab["error"].to_numpy()
    assert (tab["time_s"] > 0).all() and np.all(np.isfinite(err))
    assert err[0] > err[1] > err[2] and err[2] < 1e-5
