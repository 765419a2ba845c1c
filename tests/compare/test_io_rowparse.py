"""The compiled row kernel: bit-identical to Python's float() (correct rounding), strict on bad rows.

Fails (never skips) when the kernel cannot load: see parse_paths.require_kernel.
"""
from decimal import Decimal, getcontext

import numpy as np
import pytest
from parse_paths import require_kernel

from compare.io import _rowparse, _textrows
from compare.io.dump_custom import DumpCustomText


@pytest.fixture(autouse=True)
def kernel(monkeypatch):
    require_kernel(monkeypatch)
    return _rowparse._kernel


def _block(toks, ncol):
    toks = toks[:len(toks) // ncol * ncol]
    rows = [toks[i:i + ncol] for i in range(0, len(toks), ncol)]
    return "".join(" ".join(r) + " \n" for r in rows).encode(), rows


def _assert_same_bits(toks, ncol=7):
    block, rows = _block(toks, ncol)
    got = _rowparse.parse_rows(block, len(rows), ncol)
    assert got is not None
    want = np.array([[float(t) for t in r] for r in rows])
    np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))     # same bits, -0.0 included


def _random_tokens(rng, k):
    vals = np.concatenate([rng.normal(size=k) * 10.0 ** rng.integers(-12, 12, k), [0.0, -0.0, 1e-300, -2.5e300,
                                                                                    123456789.0, 5e-324]])
    fmts = ["%g", "%.17g", "%.6e", "%.3f", "%d", "%.20e", "%G"]
    toks = []
    for i, v in enumerate(vals):
        f = fmts[i % len(fmts)]
        toks.append(f % (round(v) if f == "%d" else v))
    return toks + ["+1.5", ".5", "5.", "1E3", "0001.2500", "12345678901234567890123", "-0"]


def test_random_fields_match_python_float_bit_for_bit():
    _assert_same_bits(_random_tokens(np.random.default_rng(11), 3000))


def test_full_double_range_matches_python_float():
    # every binary exponent, printed shortest-round-trip (repr), %.17g, %.6g and %.25e
    rng = np.random.default_rng(5)
    bits = rng.integers(0, 0x7FF0_0000_0000_0000, 20000, dtype=np.int64)      # finite, subnormals included
    vals = bits.view(np.float64) * rng.choice([-1.0, 1.0], bits.size)
    toks = [f(v) for v in vals.tolist() for f in (repr, "{:.17g}".format, "{:.6g}".format, "{:.25e}".format)]
    _assert_same_bits(toks)


ADVERSARIAL = [
    # the fast path's edges: 2^53 and its neighbours, the last exact power of ten, one past it
    "9007199254740992", "9007199254740993", "9007199254740991", "-9007199254740993", "9007199254740992e3",
    "1e22", "1e23", "-1e22", "1e-22", "1e-23", "9007199254740991e22", "9007199254740991e-22", "1e37", "1e38",
    "900719925474099e23", "9007199254740992e15",
    # halfway cases between two doubles (round half to even) and just above or below them
    "9007199254740993.0", "9007199254740993.0000000000000001", "9007199254740992.9999999999999999",
    "1.00000000000000011102230246251565404236316680908203125",
    "1.00000000000000011102230246251565404236316680908203124",
    "1.00000000000000011102230246251565404236316680908203126",
    "2.2250738585072011e-308", "2.2250738585072012e-308", "2.2250738585072014e-308",     # the normal limit
    "4.9406564584124654e-324", "2.4703282292062327e-324", "2.4703282292062328e-324", "5e-324", "1e-400",
    "1.7976931348623157e308", "1.7976931348623158e308", "-1.7976931348623157e+308",
    "1e-330", "1e-340", "-3e-342", "9.99e-325", "2.47e-324", "2.48e-324", "7.4e-324", "1e-342", "1e-343",  # underflow
    # many digits: 18, 19 and far more significant digits; zeros that carry no information
    "123456789012345678", "1234567890123456789", "12345678901234567890123456789012345678901234567890",
    "0.000000000000000000000000000000000000001", "1000000000000000000000000000000", "1.000000000000000000000000",
    "0000000000000000000000000000000000000001.5", "3.14159265358979323846264338327950288419716939937510",
    # signs, zeros and exponent spellings
    "-0", "+0", "-0.0", "0e999", "-0e-999", "0.000e+05", "1e+005", "1E-005", "-.5e1", "+5.e-1", "7.",
]


def test_adversarial_fields_match_python_float():
    _assert_same_bits(ADVERSARIAL, ncol=1)
    _assert_same_bits(ADVERSARIAL * 3, ncol=5)


def _halfway_decimals(rng, k):
    """Exact decimal midpoints between neighbouring doubles, and 17-, 19- and 40-digit roundings of them:
    the inputs where a converter that is not correctly rounded goes wrong (ties to even, truncation)."""
    getcontext().prec = 1200
    toks = []
    for x in (rng.integers(1, 0x7FEF_FFFF_FFFF_FFFF, k, dtype=np.int64).view(np.float64)).tolist():
        h = (Decimal(x) + Decimal(np.nextafter(x, np.inf).item())) / 2
        toks += [format(h, "f") if abs(h.adjusted()) < 30 else format(h, "e"), format(h, ".16e"),
                 format(h, ".18e"), format(h, ".39e")]
    return toks


def test_halfway_decimals_match_python_float():
    _assert_same_bits(_halfway_decimals(np.random.default_rng(8), 2000), ncol=8)


def test_more_hard_fields_than_the_deferred_list_holds(monkeypatch):
    # fields the kernel cannot settle (truncated midpoints, exponents past +-342) are handed back in
    # batches; a small batch forces many resumes mid-row
    monkeypatch.setattr(_rowparse, "_DEFER_CAP", 3)
    rng = np.random.default_rng(3)
    toks = _halfway_decimals(rng, 100) + [f"{d}e-{k}" for d, k in zip(rng.integers(1, 10 ** 9, 50).tolist(),
                                                                        rng.integers(345, 400, 50).tolist())]
    _assert_same_bits(toks + ADVERSARIAL, ncol=9)


def _deferred(kernel, block, n, ncol):
    raw = np.frombuffer(bytearray(block + b"\0"), dtype=np.uint8)       # the kernel's end sentinel
    out = np.empty((ncol, n))
    state = np.zeros(4, dtype=np.int64)
    status = kernel.parse_rows(raw, len(block), n, ncol, out, np.empty((n * ncol, 3), dtype=np.int64), state)
    assert status == kernel.DONE
    return state[3], out.T


def test_liggghts_fields_all_take_the_fast_path(kernel):
    # %g (6 significant digits) as LIGGGHTS writes, magnitudes 1e-16 to 1e20 (a %g mantissa times 10^-22 is
    # the fast path's smallest): nothing is handed back to float(), so the speed holds
    rng = np.random.default_rng(2)
    vals = rng.uniform(1, 10, (500, 9)) * rng.choice([-1, 1], (500, 9)) * 10.0 ** rng.integers(-16, 20, (500, 9))
    block = "".join(("%g " * 9 + "\n") % tuple(r) for r in vals.tolist()).encode()
    handed_back, got = _deferred(kernel, block, 500, 9)
    assert handed_back == 0
    np.testing.assert_array_equal(got, [[float("%g" % v) for v in r] for r in vals.tolist()])


@pytest.mark.parametrize("fmt", ["%.17g", "%.16e", "%.18g", "%.25e", "%r"])
def test_full_precision_fields_are_converted_in_the_kernel(kernel, fmt):
    # dump_modify format with all the digits: Eisel-Lemire converts them, nothing goes back to float()
    rng = np.random.default_rng(4)
    vals = rng.integers(1, 0x7FEF_FFFF_FFFF_FFFF, (400, 6), dtype=np.int64).view(np.float64)
    rows = [[fmt % v for v in r] for r in vals.tolist()]
    handed_back, got = _deferred(kernel, "".join(" ".join(r) + " \n" for r in rows).encode(), 400, 6)
    assert handed_back == 0
    np.testing.assert_array_equal(got.view(np.int64), np.array([[float(t) for t in r] for r in rows]).view(np.int64))


@pytest.mark.parametrize("block, n", [
    (b"1 2 \n3 \n", 2), (b"1 2 \n3 4 5 \n", 2), (b"1 2 \n3 x \n", 2), (b"1 2 \n3 nan \n", 2),
    (b"1 2 \n3 inf \n", 2), (b"1 2 \n3 -inf \n", 2), (b"1 2 \n3 4", 2), (b"1 2 \n3 4 \n5 6 \n", 2),
    (b"1 2 \n\n3 4 \n", 2), (b"1 2 \n3 1e \n", 2), (b"1 2 \n3 - \n", 2), (b"1 2 \n3 1.2.3 \n", 2), (b"1 2 \n", 2),
    (b"1 2 \n3 1e999 \n", 2), (b"1 2 \n3 -1e400 \n", 2), (b"1 2 \n3 . \n", 2), (b"1 2 \n3 1_0 \n", 2),
    (b"1 2 \n3 0x10 \n", 2), (b"1 2 \n3 4e+ \n", 2), (b"1 2 \n3 4,5 \n", 2),
    (b"1 2 \n3 4\x00 \n", 2), (b"1 2 \n\x003 4 \n", 2), (b"1 2 \n3 4 \n\x00", 2),    # 0 bytes: not the end
])
def test_malformed_rows_are_refused(block, n):
    assert _rowparse.parse_rows(block, n, 2) is None


@pytest.mark.parametrize("make", [bytes, bytearray, lambda b: np.frombuffer(b, dtype=np.uint8)])
def test_only_the_first_length_bytes_are_rows(make):
    # the readers pass a reused buffer longer than the frame; what follows the frame is not read
    block = make(b"1 2.5 \n-3 4e-30 \nITEM: TIMESTEP\n")
    got = _rowparse.parse_rows(block, 2, 2, length=17)
    np.testing.assert_array_equal(got, [[1, 2.5], [-3, 4e-30]])


def test_foreign_whitespace_is_accepted():
    got = _rowparse.parse_rows(b"  1\t2\r\n3    4\n", 2, 2)
    np.testing.assert_array_equal(got, [[1, 2], [3, 4]])
    assert got.flags.f_contiguous          # columns contiguous


def test_readers_use_the_kernel(tmp_path, monkeypatch):
    # with pandas' path broken, a well-formed dump still reads: the compiled kernel parsed it
    def broken(*args, **kwargs):
        raise AssertionError("pandas path used although the compiled kernel is available")
    monkeypatch.setattr(_textrows, "_fast", broken)
    p = tmp_path / "d.txt"
    p.write_text("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\n"
                 "ITEM: ATOMS id x \n1 0.25 \n2 -1.5e-3 \n")
    frame = DumpCustomText(p, ["id", "x"])[0]
    np.testing.assert_array_equal(frame["x"], [0.25, -1.5e-3])
