"""Ring omega and displacement from known motions."""
import numpy as np
from synth import ring_grains

from compare.geometry import Rings
from compare.observables.displacement import align_by_id, angle_increment, ring_displacement, wrap_angle
from compare.observables.rings import grain_omega, ring_omega

C = (0.3, -0.1)


def test_rigid_rotation_per_ring_gives_exact_omega():
    rg = Rings.equal_width(0.01, 0.02, 5)
    rng = np.random.default_rng(0)
    x, y, _, ring = ring_grains(rng, rg.edges, 40, center=C)
    om_true = np.array([3.0, 1.0, 0.3, -0.1, 0.0])[ring]
    dx, dy = x - C[0], y - C[1]
    vx, vy = -om_true * dy, om_true * dx
    # grains outside the ring range must not count
    x = np.append(x, [C[0] + 0.005, C[0] + 0.03])
    y = np.append(y, [C[1], C[1]])
    vx, vy = np.append(vx, [1.0, 1.0]), np.append(vy, [9.0, 9.0])
    om, sem, n = ring_omega(x, y, vx, vy, rg, C)
    np.testing.assert_allclose(om, [3.0, 1.0, 0.3, -0.1, 0.0], atol=1e-13)
    np.testing.assert_allclose(sem, 0, atol=1e-12)
    assert n.tolist() == [40] * 5


def test_sem_and_empty_ring():
    rg = Rings.equal_width(1.0, 3.0, 2)
    x = np.array([1.5, 1.5, 1.5])
    om = np.array([1.0, 2.0, 4.0])
    om_r, sem, n = ring_omega(x, np.zeros(3), np.zeros(3), om * x, rg)
    assert n.tolist() == [3, 0]
    np.testing.assert_allclose(om_r[0], 7 / 3)
    np.testing.assert_allclose(sem[0], np.std(om, ddof=1) / np.sqrt(3))
    assert np.isnan(om_r[1]) and np.isnan(sem[1])
    np.testing.assert_allclose(grain_omega([0.0, 2.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 4.0]), [1.0, 2.0])


def test_unwrapping_across_pi_and_alignment_by_id():
    th = np.array([3.0, -3.0, 0.1])
    assert np.all(np.abs(wrap_angle(th + 2 * np.pi) - th) < 1e-12)
    np.testing.assert_allclose(angle_increment(3.1, -3.1), 2 * np.pi - 6.2)
    ids_ref = np.array([3, 7, 9])
    idx, found = align_by_id(ids_ref, np.array([9, 5, 3, 7]))
    assert idx.tolist() == [2, 3, 0] and found.all()
    _, found = align_by_id(ids_ref, np.array([9, 3]))
    assert found.tolist() == [True, False, True]


def test_ring_displacement_means():
    phi, r0 = np.array([0.1, 0.3, 2.0, 9.0]), np.array([1.0, 1.2, 2.5, 10.0])
    ring = np.array([0, 0, 1, -1])
    p, u, n = ring_displacement(phi, r0, ring, 3)
    np.testing.assert_allclose(p[:2], [0.2, 2.0])
    np.testing.assert_allclose(u[:2], [(0.1 + 0.36) / 2, 5.0])
    assert n.tolist() == [2, 1, 0] and np.isnan(p[2])
