"""Fabric from contacts with prescribed orientations; stress and torque from known forces."""
import numpy as np
import pytest
from synth import ring_grains

from compare.geometry import Rings, cylindrical_basis
from compare.observables.fabric import (
    branch_vectors,
    contact_points,
    coordination_number,
    fabric_deviator,
    normal_force,
    ring_fabric,
    strong_mask,
)
from compare.observables.stress import ring_stress, torque_balance_sigma_rt
from compare.observables.torque import (
    drive_torque_from_contacts,
    normalised_torque,
    steady_torque,
    wall_travel,
)

C = (0.01, 0.02)
RG = Rings.equal_width(0.01, 0.02, 2)


def _points(n=60, seed=0):
    rng = np.random.default_rng(seed)
    x, y, z, ring = ring_grains(rng, RG.edges, n, center=C)
    return np.column_stack([x, y, z]), ring, rng


def test_radial_and_tilted_contacts_give_exact_fabric():
    cp, ring, _ = _points()
    er, et = cylindrical_basis(cp[:, 0], cp[:, 1], C)
    # ring 0: all along e_r; ring 1: at 45 degrees in the r-theta plane, half of them reversed (n and -n)
    n = np.where(ring[:, None] == 0, er, (er + et) / np.sqrt(2))
    n[1::2] *= -1
    F, cnt = ring_fabric(2e-3 * n, cp, RG, C)
    assert cnt.tolist() == [60, 60]
    np.testing.assert_allclose([F["rr"][0], F["tt"][0], F["rt"][0]], [1, 0, 0], atol=1e-13)
    np.testing.assert_allclose([F["rr"][1], F["tt"][1], F["rt"][1], F["zz"][1]], [0.5, 0.5, 0.5, 0], atol=1e-13)
    a_rt, a_norm, a_angle = fabric_deviator(F)
    np.testing.assert_allclose(a_rt, [0, 0.5], atol=1e-13)
    np.testing.assert_allclose(a_angle, [0, np.pi / 4], atol=1e-12)
    # ring 0: a = diag(2/3, -1/3, -1/3) -> |a| = sqrt(6)/3
    np.testing.assert_allclose(a_norm[0], np.sqrt(6) / 3)


def test_isotropic_set_and_force_weighting_and_strong_network():
    cp, _, _ = _points(30)
    er, et = cylindrical_basis(cp[:, 0], cp[:, 1], C)
    ez = np.zeros_like(er)
    ez[:, 2] = 1
    fam = np.arange(len(cp)) % 3
    n = np.choose(fam[:, None], [er, et, ez])
    F, _ = ring_fabric(n, cp, RG, C)
    for k in ("rr", "tt", "zz"):
        np.testing.assert_allclose(F[k], 1 / 3, atol=1e-13)
    np.testing.assert_allclose(fabric_deviator(F)[1], 0, atol=1e-12)
    # radial contacts carry 3x the force of the others: force weighting gives rr = 3/5
    fn = np.where(fam == 0, 3.0, 1.0)
    Fw, _ = ring_fabric(n, cp, RG, C, weights=fn)
    np.testing.assert_allclose(Fw["rr"], 0.6, atol=1e-13)
    np.testing.assert_allclose(Fw["tt"], 0.2, atol=1e-13)
    strong = strong_mask(fn)
    Fs, cs = ring_fabric(n, cp, RG, C, mask=strong)
    np.testing.assert_allclose(Fs["rr"], 1.0)
    assert cs.sum() == (fam == 0).sum()
    np.testing.assert_allclose(coordination_number(np.array([10, 0]), np.array([5, 0]))[0], 4.0)
    assert np.isnan(coordination_number(np.array([10, 0]), np.array([5, 0]))[1])


def test_contacts_outside_the_rings_are_ignored_and_empty_ring_is_nan():
    cp = np.array([[C[0] + 0.012, C[1], 0], [C[0] + 0.05, C[1], 0], [C[0] + 0.001, C[1], 0]])
    F, cnt = ring_fabric(np.array([[1.0, 0, 0]] * 3), cp, RG, C)
    assert cnt.tolist() == [1, 0]
    assert F["rr"][0] == 1 and np.isnan(F["rr"][1])


def test_branch_vectors_midpoints_and_minimum_image():
    x1 = np.array([[0.95, 0.0, 0.0], [0.1, 0.2, 0.3]])
    x2 = np.array([[0.05, 0.0, 0.0], [0.0, 0.2, 0.3]])
    box = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    l = branch_vectors(x1, x2, box, (True, False, False))
    np.testing.assert_allclose(l, [[-0.1, 0, 0], [0.1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(contact_points(x1, x2, l=l)[1], [0.05, 0.2, 0.3])
    np.testing.assert_allclose(normal_force(np.array([[2.0, 1.0, 0.0]] * 2), l), [-2.0, 2.0])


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


def test_known_forces_give_exact_drive_torque():
    # wall grains 1..4 at radius R push mobile grains with tangential force Ft on the wall grain = -Ft e_theta
    R, Ft = 0.01, 0.3
    th = np.array([0.0, 1.0, 2.0, 4.0])
    cp = np.column_stack([C[0] + R * np.cos(th), C[1] + R * np.sin(th), np.zeros(4)])
    et = np.column_stack([-np.sin(th), np.cos(th), np.zeros(4)])
    f_on_wall = -Ft * et
    # contacts 0,1: wall grain is atom 1 (f = force on wall); contacts 2,3: wall grain is atom 2 (f = -force on wall)
    f = np.vstack([f_on_wall[:2], -f_on_wall[2:]])
    id1 = np.array([1, 2, 50, 51])
    id2 = np.array([60, 61, 3, 4])
    tq = drive_torque_from_contacts(cp, f, id1, id2, wall_ids=[1, 2, 3, 4], center=C)
    np.testing.assert_allclose(tq, 4 * R * Ft)       # the drive supplies +4 R Ft
    # a wall-wall contact contributes nothing
    tq2 = drive_torque_from_contacts(cp[:1], f[:1], [1], [2], wall_ids=[1, 2], center=C)
    assert tq2 == 0.0


def test_torque_normalisation_fig3():
    t = np.array([0.0, 1.0, 2.0])
    x, y = normalised_torque(t, [1.0, 2.0, 4.0], omega=-0.5, r_in=0.1, steady=2.0)
    np.testing.assert_allclose(x, [0, 0.05, 0.1])
    np.testing.assert_allclose(y, [0.5, 1, 2])
    assert steady_torque([-2.0, -4.0, 9.0], [True, True, False]) == 3.0
    np.testing.assert_allclose(wall_travel(2.0, 3.0, 0.5), 3.0)
    with pytest.raises(ValueError):
        normalised_torque(t, t, 1, 1, 0.0)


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
