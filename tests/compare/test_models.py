"""STZ against NGF on the real smoke run: the comparison table is complete and finite."""
import numpy as np
import pytest

from compare.models import contest


def test_compare_run_scores_both_models_on_the_same_data(smoke_analysis):
    out = contest.compare_run(smoke_analysis)
    assert "error" not in out, out.get("error")
    tab = out["table"]
    chi = tab[tab["quantity"] == "steady chi2 (pooled)"].iloc[0]
    assert np.isfinite(chi["stz"]) and np.isfinite(chi["ngf"]) and chi["better"] in ("stz", "ngf", "tie")
    assert set(tab["better"].dropna()) <= {"stz", "ngf", "tie", ""}      # "": a row with nothing to compare
    assert out["G"] > 0 and out["tau_in"] > 0                  # the drive's sign frame: positive
    # both models' steady profiles fall outward, like the DEM's
    for key in ("omega_dem", "omega_stz", "omega_ngf"):
        w = np.asarray(out[key])
        assert np.all(np.isfinite(w)) and w[0] > w[-1] > 0, key
    assert np.all(np.isfinite(out["torque_ngf"])) and out["torque_ngf"][-1] > 0.5


def test_compare_group_gives_intervals_and_votes(smoke_analysis):
    tab = contest.compare_group([smoke_analysis, smoke_analysis])
    assert (tab["n_replicas"] == 2).all()
    row = tab[tab["quantity"] == "steady chi2 (pooled)"].iloc[0]
    assert row["stz_lo"] == row["stz"] == row["stz_hi"]        # identical replicas: no scatter
    assert row["better"].endswith("2/2")


def test_the_wall_stress_is_the_torque_balance_at_the_inner_edge_of_ngfs_domain(smoke_analysis):
    """NGF's inner-wall stress is sigma_rtheta = T / (2 pi r^2 H) at r_mobile_lo (the inner edge of the mobile
    grains, NGF's r_in), not at the cell's wall radius."""
    from compare.observables.stress import torque_balance_sigma_rt
    out = contest.compare_run(smoke_analysis)
    g = smoke_analysis.meta["geometry"]
    want = torque_balance_sigma_rt(smoke_analysis.obs["torque_steady"], g["r_mobile_lo"], g["fill_height"])
    assert out["tau_in"] == pytest.approx(float(want), rel=1e-12)
    assert out["ngf"]["r"][0] > g["r_mobile_lo"]


def test_information_criteria_are_one_function_each():
    assert contest.aic(10.0, 7, 3) == 16.0
    assert contest.bic(10.0, 7, 3) == pytest.approx(10.0 + 3 * np.log(7))


def test_positive_rows_get_log_intervals_and_a_parameter_count_is_no_vote():
    """Across replicas, a chi-square, rms or AIC gets a geometric mean with a multiplicative interval (a t-interval
    of widely scattered chi-squares reaches below zero); the parameter count is shown, not scored."""
    r = np.linspace(1.0, 2.0, 6)
    om = 1e-2 * np.exp(-3 * (r - 1))
    per = []
    for scale in (1.0, 3.0, 30.0):                     # STZ misses the profile by very different amounts
        stz_om = om * np.exp(0.3 * scale * (r - 1.5))
        tab = contest.compare_models(r, om, 0.05 * om, stz_om, om * 1.01, r > 1.6, {"stz": 4, "ngf": 2})
        per.append({"table": tab})
    out = contest.compare_group([], per)
    chi = out[out["quantity"] == "steady chi2 (pooled)"].iloc[0]
    assert 0 < chi["stz_lo"] < chi["stz"] < chi["stz_hi"]
    lin_lo = np.mean(per_v := [p["table"].set_index("quantity").loc["steady chi2 (pooled)", "stz"] for p in per]) - \
        4.303 * np.std(per_v, ddof=1) / np.sqrt(3)
    assert lin_lo < 0                                   # what the old t-interval gave
    aic_row = out[out["quantity"].str.startswith("AIC")].iloc[0]
    assert aic_row["stz_lo"] > 0 and aic_row["ngf_lo"] > 0
    k = out[out["quantity"] == "fitted parameters"].iloc[0]
    assert k["stz"] == 4 and k["ngf"] == 2 and k["better"] == ""
