"""Fabric from contacts with prescribed orientations."""
import numpy as np
import pytest
from synth import ring_fabric, ring_points

from compare.geometry import Rings, cylindrical_basis
from compare.observables.fabric import (
    branch_vectors,
    contact_points,
    contacts_touching,
    coordination_number,
    fabric_deviator,
    normal_force,
    strong_mask,
)

C = (0.01, 0.02)
RG = Rings.equal_width(0.01, 0.02, 2)


def _points(n=60, seed=0):
    return ring_points(RG.edges, C, n, seed)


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




def test_contacts_touching_finds_either_atom_and_refuses_non_integer_ids():
    id1 = np.array([1.0, 5.0, 9.0, 12.0, 40.0])       # local dumps write ids as floats
    id2 = np.array([2.0, 40.0, 3.0, 9.0, 41.0])
    np.testing.assert_array_equal(contacts_touching(id1, id2, [40, 9]), [False, True, True, True, True])
    np.testing.assert_array_equal(contacts_touching(id1, id2, []), [False] * 5)
    with pytest.raises(ValueError, match="non-integer atom ids"):
        contacts_touching(id1 + 0.5, id2, [40])
    with pytest.raises(ValueError, match="id1 has shape"):
        contacts_touching(id1[:3], id2, [40])
