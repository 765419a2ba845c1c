"""Love-Weber stress from known forces (compression-positive, sign of the drive)."""
import numpy as np
import pytest
from synth import ring_fabric, ring_points

from compare.geometry import Rings, cylindrical_basis
from compare.observables.stress import ring_stress, torque_balance_sigma_rt

C = (0.01, 0.02)
RG = Rings.equal_width(0.01, 0.02, 2)


def _points(n=60, seed=0):
    return ring_points(RG.edges, C, n, seed)


def test_known_forces_give_exact_stress():
    cp, _, _ = _points(50)
    er, et = cylindrical_basis(cp[:, 0], cp[:, 1], C)
    L, P, T = 2e-3, 0.7, 0.2
    l = L * er
    f = P * er + T * et          # repulsive normal part plus a shear part along +theta
    h = 0.01
    sig, p, vol, cnt = ring_stress(f, l, cp, RG, h, C)
    assert cnt.tolist() == [50, 50]
    V = RG.area() * h
    np.testing.assert_allclose(vol, V)
    np.testing.assert_allclose(sig["rr"], 50 * P * L / V)
    np.testing.assert_allclose(sig["rt"], 50 * 0.5 * T * L / V)     # symmetric part of f (x) l
    np.testing.assert_allclose(sig["tt"], 0, atol=1e-12)
    np.testing.assert_allclose(p, 50 * P * L / V / 3)
    assert (p > 0).all()                                       # compression-positive
    np.testing.assert_allclose(torque_balance_sigma_rt(2 * np.pi * 4 * 3 * 5.0, 2.0, 3.0), 5.0)
    with pytest.raises(ValueError, match="height"):
        ring_stress(f, l, cp, RG, 0.0, C)


def test_positive_drive_gives_positive_sigma_rt_and_negative_weights_are_clipped():
    # inner-wall grain (atom 1) at r = 0.010 drives a mobile grain (atom 2) at r = 0.012 counter-clockwise:
    # the mobile grain pushes back on the wall grain radially inward (repulsive) and along -theta
    th = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    er = np.column_stack([np.cos(th), np.sin(th), np.zeros(8)])
    et = np.column_stack([-np.sin(th), np.cos(th), np.zeros(8)])
    x1 = np.array(C + (0.0,)) + 0.010 * er
    x2 = np.array(C + (0.0,)) + 0.012 * er
    l = x1 - x2
    f = -1.0 * er - 0.3 * et                 # force on 1 from 2
    sig, p, _, _ = ring_stress(f, l, 0.5 * (x1 + x2), Rings.equal_width(0.0105, 0.0115, 1), 0.01, C)
    assert sig["rt"][0] > 0 and p[0] > 0 and sig["rr"][0] > 0
    F, _ = ring_fabric(l, 0.5 * (x1 + x2), Rings.equal_width(0.0105, 0.0115, 1), C,
                       weights=np.r_[np.ones(7), -5.0])
    np.testing.assert_allclose(F["rr"] + F["tt"] + F["zz"], 1.0)
    np.testing.assert_allclose(F["rr"], 1.0)
