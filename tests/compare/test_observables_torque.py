"""The Fig. 3 normalisation, wall travel and the two torque-recovery rules."""
import numpy as np
import pytest

from compare.observables.torque import (
    accumulated_rotation,
    normalised_torque,
    recovery_first_sample,
    recovery_window_mean,
    steady_torque,
    wall_travel,
    wall_travel_d,
)

C = (0.01, 0.02)


def test_torque_normalisation_fig3():
    t = np.array([0.0, 1.0, 2.0])
    x, y = normalised_torque(t, [1.0, 2.0, 4.0], omega=-0.5, r_drive=0.1, steady=2.0)
    np.testing.assert_allclose(x, [0, 0.05, 0.1])
    np.testing.assert_allclose(y, [0.5, 1, 2])
    assert steady_torque([-2.0, -4.0, 9.0], [True, True, False]) == 3.0
    np.testing.assert_allclose(wall_travel(2.0, 3.0, 0.5), 3.0)
    with pytest.raises(ValueError):
        normalised_torque(t, t, 1, 1, 0.0)


def test_accumulated_rotation_counts_reversals_as_travel():
    np.testing.assert_allclose(accumulated_rotation([0.0, -1.0, -2.0, -2.0, -1.0]), [0, 1, 2, 2, 3])
    assert accumulated_rotation([]).size == 0


def test_wall_travel_in_d_and_the_two_recovery_rules():
    np.testing.assert_allclose(wall_travel_d([0.0, 2.0], -3.0, 0.5, 0.25), [0.0, 12.0])
    travel = np.arange(11) * 0.1
    norm = np.array([-1.0, -0.5, 0.2, 0.95, 0.5, 0.92, 1.0, 1.0, 1.0, 1.0, 1.0])
    assert recovery_first_sample(travel, norm, 0.9) == pytest.approx(0.3)    # one sample is enough
    # the windowed rule waits for a window mean: [0.36, 0.56) holds 0.5, 0.92 (0.71); [0.44, 0.64) 0.92, 1 (0.96)
    assert recovery_window_mean(travel, norm, 0.2, 0.95) == pytest.approx(0.64)
    assert recovery_window_mean(travel, -np.abs(norm), 0.2, 0.95) is None
    assert np.isnan(recovery_first_sample(travel, -np.abs(norm)))
