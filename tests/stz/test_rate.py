"""eq. 12: C(s; zeta) and dC/ds against mpmath, limits, and the fast evaluator used by the integrator."""
import math

import mpmath as mp
import numpy as np
import pytest

from stz import rate

ZETAS = [1.0, 10.0, 100.0, 1e3, 1e4]
S_GRID = np.unique(np.concatenate([np.linspace(0.0, 10.0, 21), np.linspace(0.6, 1.4, 17),
                                   [1e-3, 0.05, 0.3, 0.68, 0.7, 0.9, 0.95, 0.99, 1.0, 1.01, 1.1]]))


def _C_mp(s, z, form):
    s, z = mp.mpf(abs(s)), mp.mpf(z)
    if s == 0:
        return mp.mpf(0)
    P = mp.gammainc(z + 1, 0, z * s, regularized=True)
    if form == "paper":
        first = s ** (z + 1) * mp.exp(-z * (s - 1)) / mp.sqrt(2 * mp.pi * z)
    else:
        first = (z * s) ** (z + 1) * mp.exp(-z * s) / (z * mp.gamma(z + 1))
    return first + (s - 1 - 1 / z) * P


def _dC_mp(s, z, form):
    """dC/ds: for both forms the s-derivative of eq. 12's pieces, formed at high precision."""
    s, z = mp.mpf(s), mp.mpf(z)
    P = mp.gammainc(z + 1, 0, z * s, regularized=True)
    if form == "exact":
        return P
    B = (z * s) ** (z + 1) * mp.exp(-z * s) / (z * mp.gamma(z + 1))
    delta = mp.loggamma(z + 1) - (z * mp.log(z) - z + mp.log(mp.sqrt(2 * mp.pi * z)))
    return P + mp.expm1(delta) * B * ((z + 1) / s - z)


@pytest.mark.parametrize("form", ["paper", "exact"])
@pytest.mark.parametrize("zeta", ZETAS)
def test_C_matches_mpmath(zeta, form):
    mp.mp.dps = 60
    got = rate.C(S_GRID, zeta, form)
    worst = 0.0
    for s, c in zip(S_GRID, got):
        ref = _C_mp(s, zeta, form)
        if ref > mp.mpf("1e-300"):
            worst = max(worst, float(abs(c - ref) / ref))
        else:
            assert c <= 1e-290
    assert worst <= 1e-10


@pytest.mark.parametrize("form", ["paper", "exact"])
@pytest.mark.parametrize("zeta", ZETAS)
def test_dC_matches_mpmath(zeta, form):
    mp.mp.dps = 60
    s = S_GRID[S_GRID > 0]
    got = rate.dC_ds(s, zeta, form)
    for si, d in zip(s, got):
        ref = _dC_mp(si, zeta, form)
        if ref > mp.mpf("1e-300"):
            assert abs(d - ref) / ref <= 1e-10, (si, d, ref)
    # and dC/ds is the slope of C (independent check of the analytic derivative)
    s0 = np.array([0.8, 1.0, 1.3, 3.0])
    h = 1e-6
    fd = (rate.C(s0 + h, zeta, form) - rate.C(s0 - h, zeta, form)) / (2 * h)
    np.testing.assert_allclose(rate.dC_ds(s0, zeta, form), fd, rtol=1e-5, atol=1e-12)


def test_naive_formula_fails_where_ours_does_not():
    # the motivation for log space and the series: eq. 12 typed in directly
    from scipy.special import gammainc
    z, s = 1000.0, 5.0  # s^(zeta+1) overflows, exp(-zeta (s-1)) underflows: inf * 0
    with np.errstate(all="ignore"):
        naive = np.float64(s) ** (z + 1) / math.sqrt(2 * math.pi * z) * np.exp(-z * (s - 1)) \
            + (s - 1 - 1 / z) * gammainc(z + 1, z * s)
    mp.mp.dps = 60
    ref = float(_C_mp(s, z, "paper"))
    assert abs(rate.C(s, z) - ref) / ref < 1e-12
    assert not (abs(naive - ref) / ref < 1e-6)  # NaN here: garbage (or worse)


def test_C_is_even_and_nonnegative():
    s = np.linspace(0, 10, 201)
    for z in ZETAS:
        c = rate.C(s, z)
        assert np.all(c >= 0) and np.all(np.isfinite(c))
        np.testing.assert_array_equal(c, rate.C(-s, z))
        np.testing.assert_allclose(rate.dC_ds(s, z), -rate.dC_ds(-s, z), rtol=0, atol=0)


def test_large_zeta_limit():
    s = np.linspace(0, 10, 101)
    np.testing.assert_array_equal(rate.C(s, np.inf), np.maximum(s - 1, 0))
    # zeta = 1e4: within the smoothing width ~ 1/sqrt(2 pi zeta) of the sharp limit
    err = np.abs(rate.C(s, 1e4) - np.maximum(s - 1, 0))
    assert err.max() <= 1.0 / math.sqrt(2 * math.pi * 1e4) + 1e-12
    assert err.max() < 0.15 * np.abs(rate.C(s, 100.0) - np.maximum(s - 1, 0)).max()


@pytest.mark.parametrize("zeta,s0", [(1.0, 1e-5), (10.0, 1e-5), (100.0, 1e-3)])
def test_small_s_power_law(zeta, s0):
    # paper form: C ~ const s^(zeta+1); exact form: C ~ const s^(zeta+2) (times e^(-zeta s) -> 1)
    s = np.array([s0, 2 * s0])
    for form, k in (("paper", zeta + 1), ("exact", zeta + 2)):
        c = rate.C(s, zeta, form) * np.exp(zeta * s)
        slope = math.log(c[1] / c[0]) / math.log(2.0)
        assert slope == pytest.approx(k, abs=0.02)
    # leading coefficient of the paper's form: e^zeta (1 - e^-delta) / sqrt(2 pi zeta)
    delta = rate.stirling_delta(zeta)
    lead = math.exp(zeta) * -math.expm1(-delta) / math.sqrt(2 * math.pi * zeta)
    ratio = math.exp(math.log(rate.C(s0, zeta)) - (zeta + 1) * math.log(s0) + zeta * s0)
    assert ratio == pytest.approx(lead, rel=0.02)


def test_paper_vs_exact_form():
    # the two forms at the flow stress: 23 % apart at zeta = 1, 0.09 % at zeta = 100
    d1 = 1 - rate.C(1.0, 1.0, "exact") / rate.C(1.0, 1.0, "paper")
    d100 = 1 - rate.C(1.0, 100.0, "exact") / rate.C(1.0, 100.0, "paper")
    assert d1 == pytest.approx(0.23, abs=0.005)
    assert d100 == pytest.approx(0.0009, abs=0.00005)


def test_exact_form_is_integral_of_P():
    from scipy.integrate import quad
    from scipy.special import gammainc
    for z in (1.0, 30.0):
        for s in (0.5, 1.0, 2.5):
            val, _ = quad(lambda t, z=z: gammainc(z + 1, z * t), 0, s, epsabs=0, epsrel=1e-13)
            assert rate.C(s, z, "exact") == pytest.approx(val, rel=1e-10)


@pytest.mark.parametrize("form", ["paper", "exact"])
@pytest.mark.parametrize("zeta", ZETAS)
def test_fast_table_agrees(zeta, form):
    tab = rate.RateTable(zeta, form)
    a = np.linspace(1e-3, 10, 2001)
    c_ref = rate.C(a, zeta, form)
    c, dc = tab.value_and_slope(a)
    c2 = tab.value(a)
    # the integrator's direct evaluation: its relative error grows with the cancellation factor, which is
    # large only where C is negligible for the flow (deep below yield at zeta = 1e4)
    big = c_ref > 1e-30
    tiny = (c_ref > 1e-200) & ~big
    for cc in (c, c2):
        np.testing.assert_allclose(cc[big], c_ref[big], rtol=1e-9)
        np.testing.assert_allclose(cc[tiny], c_ref[tiny], rtol=1e-7)
    np.testing.assert_allclose(dc, rate.dC_ds(a, zeta, form), rtol=1e-9, atol=1e-300)
    assert np.all(c >= 0) and np.all(c2 >= 0)


def test_bad_arguments():
    with pytest.raises(ValueError, match="zeta"):
        rate.C(1.0, 0.0)
    with pytest.raises(ValueError, match="form"):
        rate.C(1.0, 10.0, "stirling")
