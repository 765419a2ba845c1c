"""The model driven by ring 1's measured rotation (compare.models.ring_drive): the boundary's path in time, the
model's protocol and data from it, and synthetic truth (data made by the model behind a known slip layer, and
with ring 1 creeping and springing back in a stop, are fitted back; the drive that holds ring 1 in a stop
misses the creep)."""
import numpy as np
import pytest

import stz
from compare.models.ring_drive import BoundaryMap, boundary_map, ring_driven
from compare.models.stz_fit import FitData, FitError, fit, predict
from compare.study.analysis import slipped

CELL = stz.CouetteCell(r_in=0.024, r_out=0.0331)
R = np.array([0.0252, 0.0265, 0.0279, 0.0292, 0.0306, 0.0319])      # ring 1 = R[0]
TRUE = {"lam": 0.03, "gamma": 1500.0, "zeta": 100.0, "mu_over_sf": 90.0}
START = {"lam": 0.06, "gamma": 800.0, "zeta": 30.0, "mu_over_sf": 60.0}
# the wall: prepare 0.5 rad, stop, reverse 0.2, stop, forward 0.1, at 1e-4 rad per step; frames every 100 steps
SEGMENTS = [-0.5, "stop", 0.2, "stop", 0.1]
CLOCKS = [0, 5000, 5500, 7500, 8000, 9000]
FRAMES = np.arange(5500, 9001, 100)                                # from the reversal on, one at each stop end
WALL = np.interp(FRAMES, CLOCKS, [0.0, 0.5, 0.5, 0.7, 0.7, 0.8]) - 0.5    # wall rotation since the reversal
IN_STOP = (FRAMES >= 7500) & (FRAMES <= 8000)


def ring1_phi(theta):
    """A slip that is not constant: ring 1 turns at 0.75 of the wall just after the reversal, 0.55 later."""
    return 0.55 * theta + 0.2 * 0.02 * (1.0 - np.exp(-theta / 0.02))


def creep(clock):
    """Ring 1 in the stop: on by 0.008 rad with the wall still, then back by 0.002 (it springs back)."""
    return np.interp(clock, [7500, 7700, 8000], [0.0, 0.008, 0.006])


def ring1_measured(clock=FRAMES):
    """Ring 1's rotation since the reversal at the frames: the slip while the wall turns, the creep in the stop."""
    return ring1_phi(np.interp(clock, FRAMES, WALL)) + creep(clock)


def test_the_path_follows_ring_1_in_time_and_makes_it_monotone_only_while_the_wall_turns():
    phi = ring1_measured()
    phi[5] = phi[4] - 1e-4                                         # noise backing up in the reversal: a hold
    bm = boundary_map(SEGMENTS, CLOCKS, [0.5], FRAMES, phi)
    assert bm.at(5000) == pytest.approx(0.25) and bm.at(2500) == pytest.approx(0.125)   # 0.5 of the wall before
    assert bm.at(9000) == pytest.approx(0.25 + phi[-1] + 2 * 0.002)        # accumulated: the spring-back counts
    assert bm.at(FRAMES[5]) == pytest.approx(bm.at(FRAMES[4]))
    stop = IN_STOP.nonzero()[0]
    np.testing.assert_allclose(bm.at(FRAMES[stop[:3]]) - bm.at(7500), [0.0, 0.004, 0.008], atol=1e-12)
    assert bm.at(8000) - bm.at(7500) == pytest.approx(0.008 + 0.002)
    assert bm.rate(5500, 7500) == pytest.approx(ring1_phi(0.2) / 0.2)
    seg = bm.segments()
    assert seg[0] == pytest.approx(-0.25) and seg[2] == pytest.approx(-0.002) and len(seg) == 4
    assert seg[1] + seg[3] == pytest.approx(phi[-1] + 0.002)
    # a wall rotation cannot place a sample in the stop: it gives the restart, as the old map did everywhere
    assert bm(0.7) == pytest.approx(bm.at(8000)) and bm(0.6) == pytest.approx(bm.at(6500))


def test_a_stop_between_frames_starts_and_ends_at_ring_1s_rate_carried_on_and_bad_input_is_a_clear_error():
    frames = np.array([5500, 7100, 7400, 7600, 7900, 8200, 8500])   # no frame at either end of the stop
    phi = ring1_measured(frames)
    bm = boundary_map(SEGMENTS, CLOCKS, [0.5], frames, phi)
    f_before = (phi[2] - phi[1]) / 0.03                            # ring 1's rate over the frames before the stop
    assert bm.at(7500) - bm.at(7400) == pytest.approx(f_before * 0.01)
    f_after = (phi[6] - phi[5]) / 0.03
    assert bm.at(8200) - bm.at(8000) == pytest.approx(f_after * 0.02)
    assert np.all(np.diff(bm.x) >= 0) and bm.c[-1] == 8500
    with pytest.raises(FitError, match="no reversal"):
        boundary_map([-1.0, -0.5], [0, 1, 2], [0.5, 0.5], FRAMES, FRAMES)
    with pytest.raises(FitError, match="rates given"):
        boundary_map(SEGMENTS, CLOCKS, [0.5, 0.5], FRAMES, FRAMES)
    with pytest.raises(FitError, match="phase clocks"):
        boundary_map(SEGMENTS, CLOCKS[:-1], [0.5], FRAMES, FRAMES)
    with pytest.raises(FitError, match="increasing times"):
        boundary_map(SEGMENTS, CLOCKS, [0.5], FRAMES[::-1], FRAMES)
    with pytest.raises(ValueError, match="clock must increase"):
        BoundaryMap(np.array([0.0, 0.0]), np.array([0.0, 1.0]), np.array([1.0, 0.0]), c_rev=0.0)


def _wall_data(u, tq) -> FitData:
    after = WALL > 0
    return FitData(cell=CELL, segments=SEGMENTS, t_rev=0.5, theta=WALL[after], r=R, u=u,
                   torque_theta_acc=0.5 + WALL[after], torque_norm=tq, stress_law="power", k=2.0)


def _synthetic(bm: BoundaryMap, phi1, noise_u=2e-6, noise_t=0.01, seed=3) -> FitData:
    """Wall-frame data (ring 1 included, as the tables give them) of the model on [r_1, r_out] driven along bm,
    at the frames where the wall has turned since the reversal (the torque sampled there too)."""
    after = WALL > 0
    n = int(after.sum())
    empty = ring_driven(_wall_data(np.zeros((n, R.size)), np.zeros(n)), bm, FRAMES[after], FRAMES[after])
    pr = predict(TRUE, empty, rtol=1e-7)
    rng = np.random.default_rng(seed)
    u = np.column_stack([R[0] * phi1[after], pr.u]) + rng.normal(0, noise_u, (n, R.size))
    return _wall_data(u, pr.torque_norm + rng.normal(0, noise_t, n))


def _driven_case():
    """Ring 1's measured rotation, its boundary map, the synthetic data and their ring-driven fit data."""
    phi = ring1_measured()
    bm = boundary_map(SEGMENTS, CLOCKS, [0.5], FRAMES, phi)
    data = _synthetic(bm, phi)
    after = WALL > 0
    return phi, bm, data, after, ring_driven(data, bm, FRAMES[after], FRAMES[after])


def test_ring_driven_data_start_at_ring_1_and_sample_the_model_at_ring_1s_rotation_at_each_time():
    phi, bm, data, after, d = _driven_case()
    assert d.cell.r_in == R[0] and d.cell.r_out == CELL.r_out
    np.testing.assert_array_equal(d.r, R[1:])
    assert d.t_rev == pytest.approx(0.25)
    shear = after & ~IN_STOP & (FRAMES < 7500)
    np.testing.assert_allclose(d.theta[shear[after]], ring1_phi(WALL[shear]), rtol=1e-12)
    np.testing.assert_allclose(d.torque_theta_acc, 0.25 + d.theta)
    np.testing.assert_array_equal(d.u, data.u[:, 1:])
    with pytest.raises(FitError, match="frame times"):
        ring_driven(data, bm, FRAMES, FRAMES[after])


def _held_in_stops(phi):
    """The drive before this one: a map from the wall's rotation, so every frame of a stop at ring 1's rotation
    when the wall restarts (ring 1 held in the stop, its creep put into the frames before it)."""
    held = phi.copy()
    held[IN_STOP] = phi[IN_STOP][-1]
    return held


def _stop_residuals(res, d) -> tuple[float, float]:
    """The fit's displacement rms (m) and torque rms on the frames of the stop."""
    pr, st = predict(res.values, d), IN_STOP[WALL > 0]
    return (float(np.sqrt(np.mean((pr.u - d.u)[st] ** 2))),
            float(np.sqrt(np.mean((pr.torque_norm - d.torque_norm)[st] ** 2))))


def test_synthetic_truth_a_creep_in_a_stop_is_fitted_back_and_the_drive_that_holds_the_stop_misses_it():
    phi, bm, data, after, d = _driven_case()
    res = fit(d, [START], rtol=1e-6)
    for k, v in TRUE.items():
        assert abs(res.values[k] - v) < 3.5 * res.stderr[k], (k, res.values[k], v, res.stderr[k])
    assert res.sigma_u == pytest.approx(2e-6, rel=0.3)
    u_stop, t_stop = _stop_residuals(res, d)
    assert u_stop < 2 * 2e-6 and t_stop < 2 * 0.01
    # the old drive on the same data: ring 1 held in the stop at its restart position (measured 1.8e-5 m and
    # 0.20 in the stop, 4x the displacement rms overall)
    d_held = ring_driven(data, boundary_map(SEGMENTS, CLOCKS, [0.5], FRAMES, _held_in_stops(phi)),
                         FRAMES[after], FRAMES[after])
    old = fit(d_held, [START], rtol=1e-6)
    u_old, t_old = _stop_residuals(old, d_held)
    assert u_old > 5 * 2e-6 and t_old > 10 * 0.01 and old.sigma_u > 3 * res.sigma_u


def test_synthetic_truth_a_known_slip_is_fitted_back_and_a_constant_wall_slip_cannot_describe_it():
    phi = ring1_phi(WALL)                                          # no creep in the stop: ring 1 held there
    bm = boundary_map(SEGMENTS, CLOCKS, [0.5], FRAMES, phi)
    data = _synthetic(bm, phi)
    after = WALL > 0
    res = fit(ring_driven(data, bm, FRAMES[after], FRAMES[after]), [START], rtol=1e-6)
    for k, v in TRUE.items():
        assert abs(res.values[k] - v) < 3.5 * res.stderr[k], (k, res.values[k], v, res.stderr[k])
    assert res.sigma_u == pytest.approx(2e-6, rel=0.3)
    # the same data with the boundary at the wall turning at ring 1's rate over the reversal: far worse or no fit
    f = bm.rate(5500, 7500)
    try:
        worse = fit(slipped(data, f), [{**TRUE, "gamma": TRUE["gamma"] * f}], rtol=1e-6).sigma_u
    except FitError:
        worse = np.inf
    assert worse > 10 * res.sigma_u
