"""Cell, rings and the cylindrical basis."""
import numpy as np
import pytest

from compare.geometry import (
    Cell,
    Rings,
    cylindrical_basis,
    polar,
)


def test_rings_default_to_the_mobile_region():
    cell = Cell((0.1, -0.2), r_in=0.02, r_out=0.05, r_mobile_lo=0.022, r_mobile_hi=0.048)
    rg = cell.rings()
    assert rg.n == 6
    np.testing.assert_allclose(rg.edges, np.linspace(0.022, 0.048, 7))
    np.testing.assert_allclose(rg.r_mid, 0.5 * (rg.r_lo + rg.r_hi))
    np.testing.assert_allclose(cell.rings(3, 0.02, 0.05).edges, [0.02, 0.03, 0.04, 0.05])
    assert Cell((0, 0), 1, 2).r_mobile_lo == 1


def test_assign_edges_and_outside():
    rg = Rings.equal_width(1.0, 2.0, 2)
    got = rg.assign(np.array([0.99, 1.0, 1.49, 1.5, 1.99, 2.0, np.nan]))
    assert got.tolist() == [-1, 0, 0, 1, 1, -1, -1]
    np.testing.assert_allclose(rg.area(), np.pi * np.array([1.5 ** 2 - 1, 4 - 1.5 ** 2]))


@pytest.mark.parametrize("kw", [dict(center=(0, 0), r_in=2, r_out=1),
                                dict(center=(0, 0), r_in=1, r_out=2, r_mobile_lo=0.5)])
def test_bad_geometry_is_refused(kw):
    with pytest.raises(ValueError):
        Cell(**kw)


def test_basis_is_counter_clockwise_and_orthonormal():
    x, y = np.array([1.0, 0.0, -2.0]), np.array([0.0, 3.0, 0.0])
    er, et = cylindrical_basis(x + 5, y + 1, center=(5, 1))
    np.testing.assert_allclose(er, [[1, 0, 0], [0, 1, 0], [-1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(et, [[0, 1, 0], [-1, 0, 0], [0, -1, 0]], atol=1e-15)
    r, th = polar(x, y)
    np.testing.assert_allclose(r, [1, 3, 2])
    np.testing.assert_allclose(th, [0, np.pi / 2, np.pi])
