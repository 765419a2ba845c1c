"""The model driven by ring 1's measured rotation (compare.models.ring_drive): the boundary map, the mapped
protocol and data, and synthetic truth (data made by the model behind a known slip layer are fitted back)."""
import numpy as np
import pytest

import stz
from compare.models.ring_drive import BoundaryMap, boundary_map, boundary_segments, ring_driven
from compare.models.stz_fit import FitData, FitError, fit, predict
from compare.study.analysis import slipped

CELL = stz.CouetteCell(r_in=0.024, r_out=0.0331)
R = np.array([0.0252, 0.0265, 0.0279, 0.0292, 0.0306, 0.0319])      # ring 1 = R[0]
SEGMENTS = [-0.5, "stop", 0.25]
THETA = np.linspace(0.0, 0.25, 31)                                 # frames since the reversal, 0 included
TRUE = {"lam": 0.03, "gamma": 1500.0, "zeta": 100.0, "mu_over_sf": 90.0}
TQ_X = np.linspace(0.3, 0.75, 46)                                  # torque at the wall's accumulated rotation


def ring1_phi(theta):
    """A slip that is not constant: ring 1 turns at 0.75 of the wall just after the reversal, 0.55 later."""
    return 0.55 * theta + 0.2 * 0.02 * (1.0 - np.exp(-theta / 0.02))


def test_the_boundary_map_follows_ring_1_and_makes_its_rotation_monotone():
    phi = ring1_phi(THETA)
    phi[5] = phi[4] - 1e-4                                         # noise backing up: the map holds instead
    bm = boundary_map(SEGMENTS, [0.5], THETA, phi)
    assert bm(0.5) == pytest.approx(0.25) and bm(0.25) == pytest.approx(0.125)      # 0.5 of the wall before
    assert bm(0.5 + THETA[-1]) == pytest.approx(0.25 + phi[-1])
    assert bm(0.5 + THETA[5]) == pytest.approx(bm(0.5 + THETA[4]))
    assert bm.rate(0.5, 0.5 + 0.25) == pytest.approx(phi[-1] / 0.25)
    assert np.all(np.diff(bm.b) >= 0)
    seg = boundary_segments(SEGMENTS, bm)
    assert seg[0] == pytest.approx(-0.25) and seg[1] == "stop" and seg[2] == pytest.approx(phi[-1])


def test_a_stop_frame_keeps_the_rings_position_at_the_restart_and_bad_input_is_a_clear_error():
    th = np.array([0.0, 0.1, 0.1, 0.2])                            # a stop at 0.1: ring 1 crept on by 0.01
    bm = boundary_map([-1.0, 0.1, "stop", 0.1], [0.5], th, np.array([0.0, 0.05, 0.06, 0.11]))
    assert bm(1.1) == pytest.approx(0.56) and np.all(np.diff(bm.x) > 0)
    with pytest.raises(FitError, match="no reversal"):
        boundary_map([-1.0, -0.5], [0.5, 0.5], th, th)
    with pytest.raises(FitError, match="rates given"):
        boundary_map(SEGMENTS, [0.5, 0.5], THETA, THETA)
    with pytest.raises(ValueError, match="non-decreasing"):
        BoundaryMap(np.array([0.0, 1.0]), np.array([1.0, 0.0]))


def _wall_data(u, tq) -> FitData:
    return FitData(cell=CELL, segments=SEGMENTS, t_rev=0.5, theta=THETA[1:], r=R, u=u, torque_theta_acc=TQ_X,
                   torque_norm=tq, stress_law="power", k=2.0)


def _synthetic(noise_u=2e-6, noise_t=0.01, seed=3):
    """Wall-frame data (ring 1 included, as the tables give them) of the model on [r_1, r_out] behind the slip."""
    bm = boundary_map(SEGMENTS, [0.5], THETA, ring1_phi(THETA))
    empty = ring_driven(_wall_data(np.zeros((THETA.size - 1, R.size)), np.zeros(TQ_X.size)), bm)
    pr = predict(TRUE, empty, rtol=1e-7)
    rng = np.random.default_rng(seed)
    u1 = R[0] * ring1_phi(THETA[1:])
    u = np.column_stack([u1, pr.u]) + rng.normal(0, noise_u, (THETA.size - 1, R.size))
    return _wall_data(u, pr.torque_norm + rng.normal(0, noise_t, TQ_X.size)), bm


def test_ring_driven_data_start_at_ring_1_and_sample_the_model_at_ring_1s_rotation():
    data, bm = _synthetic()
    d = ring_driven(data, bm)
    assert d.cell.r_in == R[0] and d.cell.r_out == CELL.r_out
    np.testing.assert_array_equal(d.r, R[1:])
    np.testing.assert_allclose(d.theta, ring1_phi(THETA[1:]), rtol=1e-12)
    assert d.t_rev == pytest.approx(0.25)
    assert d.torque_theta_acc.size == TQ_X.size and d.torque_theta_acc[-1] == pytest.approx(0.25 + ring1_phi(0.25))
    np.testing.assert_array_equal(d.u, data.u[:, 1:])


def test_synthetic_truth_a_known_slip_is_fitted_back_and_a_constant_wall_slip_cannot_describe_it():
    data, bm = _synthetic()
    res = fit(ring_driven(data, bm), [{"lam": 0.06, "gamma": 800.0, "zeta": 30.0, "mu_over_sf": 60.0}], rtol=1e-6)
    for k, v in TRUE.items():
        assert abs(res.values[k] - v) < 3.5 * res.stderr[k], (k, res.values[k], v, res.stderr[k])
    assert res.sigma_u == pytest.approx(2e-6, rel=0.3)
    # the same data with the boundary at the wall turning at ring 1's rate over the reversal: far worse or no fit
    f = bm.rate(0.5, 0.75)
    try:
        worse = fit(slipped(data, f), [{**TRUE, "gamma": TRUE["gamma"] * f}], rtol=1e-6).sigma_u
    except FitError:
        worse = np.inf
    assert worse > 10 * res.sigma_u
