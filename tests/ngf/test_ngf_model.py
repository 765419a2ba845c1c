"""ngf.model's checks: a parameter is a finite positive number (the same rule as stz.model's own)."""
import math

import numpy as np
import pytest

import ngf
from ngf.model import _positive


@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, -math.inf, math.nan, "x", None])
def test_positive_rejects_zero_negative_inf_nan_and_non_numbers(value):
    with pytest.raises(ValueError, match="mu_s must be"):
        _positive("mu_s", value)


@pytest.mark.parametrize("value", [1e-300, 0.38, 3, np.float32(2.5)])
def test_positive_accepts_finite_positive_numbers(value):
    assert _positive("mu_s", value) == float(value)


def test_params_and_cell_use_the_rule():
    with pytest.raises(ValueError, match="A must be > 0 and finite"):
        ngf.Params(A=math.inf)
    with pytest.raises(ValueError, match="r_out must be > 0 and finite"):
        ngf.Cell(0.01, math.inf)
    assert issubclass(ngf.SolverError, RuntimeError)
