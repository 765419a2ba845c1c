"""Pure functions of dem_inputs.checks on hand-made arrays."""
from __future__ import annotations

import numpy as np
import pytest

from dem_inputs.checks import contact_pressure, inertial_number, overlap_over_own_d, ring_edges, ring_omega


def test_ring_omega_of_rigid_rotation():
    rng = np.random.default_rng(1)
    r, phi = rng.uniform(1.0, 2.0, 500), rng.uniform(0, 2 * np.pi, 500)
    xy = np.c_[r * np.cos(phi), r * np.sin(phi)]
    v = 0.3 * np.c_[-xy[:, 1], xy[:, 0]]                     # omega_z = +0.3 everywhere
    om = ring_omega(xy, v, ring_edges(1.0, 2.0, 6))
    assert om == pytest.approx(np.full(6, 0.3))


def test_overlap_over_own_d_uses_the_mobile_grain():
    radius = np.array([np.inf, 1.0, 0.5, 2.0])
    mobile = np.array([False, False, True, True])          # id 1 glued, ids 2, 3 mobile
    # columns: x1 y1 z1 x2 y2 z2 id1 id2 periodic fx fy fz delta
    c = np.zeros((2, 13))
    c[0, 6:8], c[0, 12] = (1, 2), 0.05                     # glued-mobile: 0.05 / d(2) = 0.05
    c[1, 6:8], c[1, 12] = (3, 2), 0.08                     # mobile-mobile: 0.08 / min d = 0.08
    assert overlap_over_own_d(c, radius, mobile) == pytest.approx(0.08)
    assert overlap_over_own_d(c[:1], radius, mobile) == pytest.approx(0.05)


def test_contact_pressure_of_one_compressed_pair():
    c = np.zeros((1, 13))
    c[0, 0:3], c[0, 3:6] = (1.0, 0, 0.5), (1.1, 0, 0.5)     # l = x1 - x2 = (-0.1, 0, 0)
    c[0, 9:12] = (-2.0, 0, 0)                               # repulsive: force on 1 points away from 2
    vol = np.pi * (1.2**2 - 0.9**2) * 1.0
    assert contact_pressure(c, 0.9, 1.2, 1.0) == pytest.approx(0.2 / (3 * vol))


def test_inertial_number():
    assert inertial_number(2.0, 1e-3, 100.0, 2500.0) == pytest.approx(2e-3 / 0.2)
