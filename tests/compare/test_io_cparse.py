"""The compiled row kernel: bit-identical to Python's float() (correct rounding), strict on bad rows."""
import numpy as np
import pytest

from compare.io import _cparse

pytestmark = pytest.mark.skipif(not _cparse.available(),
                                reason="no C compiler here: the kernel is unavailable, pandas is used")


def _tokens(rng, k):
    vals = np.concatenate([rng.normal(size=k) * 10.0 ** rng.integers(-12, 12, k), [0.0, -0.0, 1e-300, -2.5e300,
                                                                                    123456789.0, 5e-324]])
    fmts = ["%g", "%.17g", "%.6e", "%.3f", "%d", "%.20e", "%G"]
    toks = []
    for i, v in enumerate(vals):
        f = fmts[i % len(fmts)]
        toks.append(f % (round(v) if f == "%d" else v))
    return toks + ["+1.5", ".5", "5.", "1E3", "0001.2500", "12345678901234567890123", "-0"]


def test_values_match_python_float_bit_for_bit():
    rng = np.random.default_rng(11)
    toks = _tokens(rng, 3000)
    ncol = 7
    toks = toks[:len(toks) // ncol * ncol]
    rows = [toks[i:i + ncol] for i in range(0, len(toks), ncol)]
    block = "".join(" ".join(r) + " \n" for r in rows).encode()
    got = _cparse.parse_rows(block, len(rows), ncol)
    want = np.array([[float(t) for t in r] for r in rows])
    assert got is not None
    np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))     # same bits, -0.0 included


@pytest.mark.parametrize("block, n", [
    (b"1 2 \n3 \n", 2), (b"1 2 \n3 4 5 \n", 2), (b"1 2 \n3 x \n", 2), (b"1 2 \n3 nan \n", 2),
    (b"1 2 \n3 inf \n", 2), (b"1 2 \n3 4", 2), (b"1 2 \n3 4 \n5 6 \n", 2), (b"1 2 \n\n3 4 \n", 2),
    (b"1 2 \n3 1e \n", 2), (b"1 2 \n3 - \n", 2), (b"1 2 \n3 1.2.3 \n", 2), (b"1 2 \n", 2), (b"1 2 \n3 1e999 \n", 2),
])
def test_malformed_rows_are_refused(block, n):
    assert _cparse.parse_rows(block, n, 2) is None


def test_foreign_whitespace_is_accepted():
    got = _cparse.parse_rows(b"  1\t2\r\n3    4\n", 2, 2)
    np.testing.assert_array_equal(got, [[1, 2], [3, 4]])
    assert got.flags.f_contiguous          # columns contiguous
