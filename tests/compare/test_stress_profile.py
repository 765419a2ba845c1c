"""The stress-law check on profiles with a known exponent."""
import numpy as np
import pytest

from compare.models.stress_law import power_law_fit


@pytest.mark.parametrize("k", [1.0, 2.0, 3.8])
def test_power_law_exponent_is_recovered(k):
    r = np.linspace(0.02, 0.03, 6)
    fit = power_law_fit(r, 5.0 * (r / 0.02) ** -k)
    assert fit["k"] == pytest.approx(k, abs=1e-9) and fit["k_se"] < 1e-6
    better = "rms_1_over_r" if k == 1.0 else "rms_1_over_r2"
    worse = "rms_1_over_r2" if k == 1.0 else "rms_1_over_r"
    assert fit[better] <= fit[worse]


def test_noise_gives_an_honest_error_and_negative_rings_are_dropped():
    rng = np.random.default_rng(3)
    r = np.linspace(0.02, 0.03, 8)
    sig = (r / 0.02) ** -2 * np.exp(rng.normal(0, 0.05, r.size))
    sig[-1] = -0.1                                       # a jammed outer ring with the wrong sign
    fit = power_law_fit(r, sig)
    assert abs(fit["k"] - 2) < 4 * fit["k_se"] and 0 < fit["k_se"] < 1
    with pytest.raises(ValueError, match="at least 3 rings"):
        power_law_fit(r[:3], [-1.0, 1.0, np.nan])
