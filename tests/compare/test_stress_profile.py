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


def test_the_wall_stress_from_the_torque_is_the_torque_balance_at_the_cell_inner_radius(monkeypatch):
    """stress_law takes sigma_rtheta from the torque through observables.stress.torque_balance_sigma_rt only."""
    from types import SimpleNamespace

    import pandas as pd

    import stz
    from compare.models import stress_law
    from compare.observables.stress import torque_balance_sigma_rt
    from compare.runs import protocol

    meta = {"drive": {"omega": 1.0}, "geometry": {"fill_height": 0.02}, "phases": [
        {"kind": "shear", "drive": 1, "step_start": 0, "step_end": 100, "theta_start": 0.0, "theta_end": 1.0},
        {"kind": "shear", "drive": -1, "step_start": 100, "step_end": 200, "theta_start": 1.0, "theta_end": 0.0}]}
    r = np.array([0.012, 0.014, 0.016, 0.018])
    stress = pd.DataFrame([{"step": s, "ring": i, "r_mid": ri, "sigma_rt": 5e-4 / ri ** 2}
                           for s in (60, 80) for i, ri in enumerate(r)])
    ra = SimpleNamespace(stress=stress, proto=protocol.protocol_of(meta), torque_steady=0.3, fill_height=0.02,
                         cell=stz.CouetteCell(r_in=0.011, r_out=0.02))
    out = stress_law.stress_law_check(ra)
    assert out["torque_sigma"] == pytest.approx(torque_balance_sigma_rt(0.3, 0.011, 0.02), rel=1e-14)
    monkeypatch.setattr(stress_law, "torque_balance_sigma_rt", lambda T, r, h: 42.0)
    assert stress_law.stress_law_check(ra)["torque_sigma"] == 42.0
