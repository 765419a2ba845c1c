"""NGF fit on synthetic ring profiles made by the NGF solver (known truth, seeded noise), its errors, the
reversal prediction, the STZ-vs-NGF table, and the fit-ngf command on a synthetic rings CSV."""
import json

import numpy as np
import pandas as pd
import pytest
from cli_inprocess import run_compare

import ngf
from compare.models.contest import compare_models
from compare.models.ngf_fit import (
    NGFFit,
    NGFFitError,
    fit_ngf,
    predict_reversal_ngf,
    predict_steady,
    recovery_length,
    steady_residuals,
    steady_rings,
)

R_IN, R_OUT, D, RHO, P = 0.013, 0.027, 1e-3, 2500.0, 40.0
CELL = ngf.Cell(R_IN, R_OUT)
TRUE = {"mu_s": 0.3819, "b": 0.9377, "A": 0.48}
TAU_IN = 0.45 * P
EDGES = np.linspace(R_IN, R_OUT, 8)
LO, HI = EDGES[:-1], EDGES[1:]
RM = 0.5 * (LO + HI)


def synthetic(seed, rel=0.03, tau_in=TAU_IN, p=P, values=TRUE):
    om, _ = predict_steady(values, CELL, D, RHO, p, tau_in=tau_in, r_lo=LO, r_hi=HI)
    rng = np.random.default_rng(seed)
    sem = rel * np.abs(om)
    return om * np.exp(rng.normal(0.0, rel, om.size)), sem


@pytest.mark.parametrize("seed", [1, 2])
def test_fit_recovers_the_parameters_within_three_stderr(seed):
    om, sem = synthetic(seed)
    fit = fit_ngf(RM, om, sem, TAU_IN, P, R_IN, R_OUT, D, RHO, r_lo=LO, r_hi=HI)
    for k in ("mu_s", "b", "A"):
        assert abs(fit.values[k] - TRUE[k]) < 3 * fit.stderr[k], (k, fit.values[k], fit.stderr[k])
    # the creep spans six decades, and the fit follows all of it (noise-level residuals, chi2 ~ dof)
    assert abs(om[-1] / om[0]) < 1e-5
    assert np.all(fit.resolved) and np.all(np.abs(fit.residuals) < 4)
    assert fit.chi2 < 25
    assert fit.aic == pytest.approx(fit.chi2 + 6) and fit.bic == pytest.approx(fit.chi2 + 3 * np.log(7))
    r_y = R_IN * np.sqrt(TAU_IN / P / fit.values["mu_s"])
    assert fit.r_yield == pytest.approx(r_y, rel=1e-3)


def test_fit_with_a_pressure_table_and_A_fixed():
    r_tab = RM
    p_tab = P * (1.0 + 0.3 * (r_tab - R_IN) / (R_OUT - R_IN))   # pressure rising outwards
    om, sem = synthetic(5, p=(r_tab, p_tab))
    fit = fit_ngf(RM, om, sem, TAU_IN, (r_tab, p_tab), R_IN, R_OUT, D, RHO, fixed={"A": 0.48}, r_lo=LO, r_hi=HI)
    assert fit.free == ("mu_s", "b") and "A" not in fit.stderr and fit.values["A"] == 0.48
    for k in ("mu_s", "b"):
        assert abs(fit.values[k] - TRUE[k]) < 3 * fit.stderr[k]


def test_fit_round_trips_through_json():
    om, sem = synthetic(1)
    fit = fit_ngf(RM, om, sem, TAU_IN, P, R_IN, R_OUT, D, RHO, r_lo=LO, r_hi=HI)
    back = NGFFit.from_dict(json.loads(json.dumps(fit.as_dict())))
    assert back.values == fit.values and back.stderr == fit.stderr and back.free == fit.free
    assert np.allclose(back.omega_model, fit.omega_model)


def test_unresolved_creep_enters_linearly_and_resolved_in_log():
    om = np.array([1.0, 0.1, 1e-3, 1e-6])
    sem = np.array([0.01, 0.01, 1e-4, 1e-5])    # last ring: creep below its noise
    model = np.array([1.1, 0.1, 2e-3, 3e-6])
    res, resolved, lr = steady_residuals(model, om, sem, +1.0, sigma_floor=0.0)
    assert resolved.tolist() == [True, True, True, False]
    assert res[0] == pytest.approx(np.log(1.1) / 0.01)
    assert res[2] == pytest.approx(np.log(2.0) / 0.1)
    assert res[3] == pytest.approx((3e-6 - 1e-6) / 1e-5) and np.isnan(lr[3])
    # the same with the opposite drive and signs
    res2, _, _ = steady_residuals(-model, -om, sem, -1.0, sigma_floor=0.0)
    assert np.allclose(res, res2)


@pytest.mark.parametrize("change, match", [
    ({"r": RM[:3], "omega": None, "omega_sem": None}, "cannot determine"),
    ({"fixed": {"mu_s": 0.6}}, "never exceeds mu_s"),
    ({"omega_nan": True}, "NaN"),
    ({"tau_in": -TAU_IN}, "sign"),
    ({"sem_zero": True}, "omega_sem must be > 0"),
    ({"fixed": {"c": 1.0}}, "unknown NGF parameter"),
    ({"r_out": 0.02}, "strictly inside"),
])
def test_bad_input_gives_a_clear_error(change, match):
    om, sem = synthetic(1)
    kw = dict(r=RM, omega=om, omega_sem=sem, tau_in=TAU_IN, p=P, r_in=R_IN, r_out=R_OUT, d=D, rho=RHO)
    if "r" in change:
        kw.update(r=RM[:3], omega=om[:3], omega_sem=sem[:3])
    if change.get("omega_nan"):
        om = om.copy()
        om[2] = np.nan
        kw["omega"] = om
    if change.get("sem_zero"):
        sem = sem.copy()
        sem[4] = 0.0
        kw["omega_sem"] = sem
    for key in ("fixed", "tau_in", "r_out"):
        if key in change:
            kw[key] = change[key]
    with pytest.raises(NGFFitError, match=match):
        fit_ngf(**kw)


def test_steady_rings_averages_the_chosen_frames():
    rows = []
    for step in (100, 200, 300, 400):
        for ring in range(3):
            om = (ring + 1.0) * (10.0 if step == 100 else 1.0) + 0.01 * step / 100
            rows.append({"step": step, "time": step * 1e-3, "ring": ring, "r_lo": 0.01 + ring * 0.001,
                         "r_hi": 0.011 + ring * 0.001, "r_mid": 0.0105 + ring * 0.001, "n": 50, "omega": om,
                         "omega_sem": 0.001})
    df = pd.DataFrame(rows)
    st = steady_rings(df, steps=(200, 400))
    assert st["n_frames"].tolist() == [3, 3, 3]
    assert st["omega"].tolist() == pytest.approx([1.03, 2.03, 3.03])
    # frame-to-frame scatter (0.01 per frame) dominates the per-frame SEM here
    assert st["omega_sem"].iloc[0] == pytest.approx(0.01 / np.sqrt(3))
    with pytest.raises(NGFFitError, match="no rows"):
        steady_rings(df, steps=(500, 600))
    with pytest.raises(NGFFitError, match="lacks column"):
        steady_rings(df.drop(columns="omega_sem"))


def test_recovery_length():
    th = np.array([0.0, 0.1, 0.2, 0.3])
    assert recovery_length(th, [-1.0, 0.5, 0.95, 1.0], 0.9) == pytest.approx(0.1 + 0.1 * 0.4 / 0.45)
    assert np.isnan(recovery_length(th, [-1.0, 0.1, 0.2, 0.3]))


def test_reversal_prediction_shapes_limits_and_restart():
    th = np.concatenate([np.linspace(0.0, 0.006, 25), [0.05, 0.1]])
    pr = predict_reversal_ngf(TRUE, R_IN, R_OUT, D, RHO, P, 0.2, 1e4, th, rings=(LO, HI), stop_seconds=0.5)
    assert pr.torque_norm.shape == th.shape and pr.omega.shape == (th.size, LO.size) == pr.u.shape
    assert pr.torque_norm[0] == pytest.approx(-1.0, abs=1e-9)
    assert pr.torque_norm[-1] == pytest.approx(1.0, abs=1e-4)
    assert np.all(pr.u[0] == 0.0) and np.all(pr.u[-1] > 0)
    # after the stop the material restarts from a relaxed, fluidity-poor state: the torque overshoots the
    # steady value; on reversal the fluidity has had only the unloading to decay
    # NGF's fluidity outlives the stress during the stop: creep relaxes the wall stress almost entirely
    assert 0.0 <= pr.torque_norm_restart[0] < 0.05
    assert np.max(pr.torque_norm_restart) > np.max(pr.torque_norm) > 1.0
    with pytest.raises(NGFFitError, match="non-decreasing"):
        predict_reversal_ngf(TRUE, R_IN, R_OUT, D, RHO, P, 0.2, 1e4, th[::-1])


def test_compare_models_table_picks_the_model_that_matches():
    om, sem = synthetic(3)
    exact, _ = predict_steady(TRUE, CELL, D, RHO, P, tau_in=TAU_IN, r_lo=LO, r_hi=HI)
    stz_steady = exact * np.exp(np.linspace(0.0, -3.0, exact.size))    # a model whose creep falls too fast
    jammed = RM > R_IN * np.sqrt(TAU_IN / P / TRUE["mu_s"])
    th = np.linspace(0.0, 0.2, 21)
    dem_tq = 1.0 - 1.5 * np.exp(-th / 0.03)
    u_dem = np.outer(th, np.linspace(1e-3, 1e-5, RM.size))
    tab = compare_models(RM, om, sem, stz_steady, exact, jammed, {"stz": 4, "ngf": 3}, theta=th,
                         torque_dem=dem_tq, torque_stz=dem_tq + 0.01, torque_ngf=np.minimum(1.0, 10 * th),
                         u_dem=u_dem, u_stz=u_dem * 1.1, u_ngf=u_dem * 0.1)
    best = dict(zip(tab["quantity"], tab["better"]))
    assert best["steady chi2 (pooled)"] == "ngf"
    assert best["creep rings omega (geometric mean)"] == "ngf"
    assert best["torque rms error after reversal (normalised)"] == "stz"
    assert best["recovery length (torque to 0.9)"] == "stz"
    assert best["jammed rings displacement rms error"] == "stz"
    assert best["fitted parameters"] == ""        # a parameter count is shown, not scored as closeness
    row = tab.set_index("quantity")
    chi = row.loc["steady chi2 (pooled)"]
    assert row.loc["AIC (steady, chi2 + 2k)", "stz"] == pytest.approx(chi["stz"] + 8)
    assert row.loc["AIC (steady, chi2 + 2k)", "ngf"] == pytest.approx(chi["ngf"] + 6)
    assert (tab["quantity"] == "steady residual (noise units)").sum() == RM.size
    with pytest.raises(NGFFitError, match="jammed mask"):
        compare_models(RM, om, sem, stz_steady, exact, jammed[:2], {"stz": 4, "ngf": 3})


def _cli(*args):
    return run_compare("fit-ngf", *args)


def test_fit_ngf_command_on_a_synthetic_rings_csv(tmp_path):
    om_true, _ = predict_steady(TRUE, CELL, D, RHO, P, tau_in=-TAU_IN, r_lo=LO, r_hi=HI)  # negative drive
    rng = np.random.default_rng(11)
    rows = []
    for step in range(0, 1000, 100):
        for i in range(RM.size):
            noisy = om_true[i] * np.exp(rng.normal(0.0, 0.05))
            rows.append({"step": step, "time": step * 1e-4, "ring": i, "r_lo": LO[i], "r_hi": HI[i], "r_mid": RM[i],
                         "n": 40, "omega": noisy if step >= 200 else 10 * noisy,   # transient before step 200
                         "omega_sem": 0.05 * abs(om_true[i])})
    pd.DataFrame(rows).to_csv(tmp_path / "rings.csv", index=False)
    height = 0.005
    torque = -TAU_IN * 2 * np.pi * R_IN**2 * height
    out = tmp_path / "fit.json"
    p = _cli("--rings", str(tmp_path / "rings.csv"), "--steps", "200:900", "--r-in", str(R_IN), "--r-out",
             str(R_OUT), "--pressure", str(P), f"--torque={torque}", "--height", str(height), "--d", str(D),
             "--rho", str(RHO), "--out", str(out))
    assert p.returncode == 0, p.stderr
    fit = json.loads(out.read_text())
    assert fit["steady_frames"]["n_frames"] == [8] * RM.size
    for k in ("mu_s", "b", "A"):
        assert abs(fit[k] - TRUE[k]) < 3 * fit[f"{k}_stderr"], (k, fit[k], fit[f"{k}_stderr"])
    assert "mu_s =" in p.stdout and "r_yield" in p.stdout
    corr = np.abs(np.array(fit["correlation"]["matrix"]))[np.triu_indices(3, 1)]
    assert ("correlated" in p.stderr) == bool((corr > 0.98).any())
    # errors: no wall stress, bad step range, unknown parameter
    p = _cli("--rings", str(tmp_path / "rings.csv"), "--r-in", str(R_IN), "--r-out", str(R_OUT), "--pressure",
             str(P), "--d", str(D), "--rho", str(RHO), "--out", str(out))
    assert p.returncode == 2 and "--tau-in" in p.stderr
    p = _cli("--rings", str(tmp_path / "rings.csv"), "--steps", "5000:6000", "--r-in", str(R_IN), "--r-out",
             str(R_OUT), "--pressure", str(P), "--tau-in", "-18", "--d", str(D), "--rho", str(RHO), "--out", str(out))
    assert p.returncode == 2 and "no rows" in p.stderr
    p = _cli("--rings", str(tmp_path / "rings.csv"), "--r-in", str(R_IN), "--r-out", str(R_OUT), "--pressure",
             str(P), "--tau-in", "-18", "--fix", "zeta=3", "--d", str(D), "--rho", str(RHO), "--out", str(out))
    assert p.returncode == 2 and "unknown parameter" in p.stderr


def test_fit_ngf_command_with_a_stress_table(tmp_path):
    om_true, _ = predict_steady(TRUE, CELL, D, RHO, P, tau_in=TAU_IN, r_lo=LO, r_hi=HI)
    rows, srows = [], []
    rng = np.random.default_rng(4)
    for step in (0, 100, 200, 300):
        for i in range(RM.size):
            rows.append({"step": step, "time": 0.0, "ring": i, "r_lo": LO[i], "r_hi": HI[i], "r_mid": RM[i], "n": 40,
                         "omega": om_true[i] * np.exp(rng.normal(0, 0.03)), "omega_sem": 0.03 * om_true[i]})
            srows.append({"step": step, "time": 0.0, "ring": i, "r_mid": RM[i], "pressure": P,
                          "sigma_rt": TAU_IN * (R_IN / RM[i]) ** 2})
    pd.DataFrame(rows).to_csv(tmp_path / "rings.csv", index=False)
    pd.DataFrame(srows).to_csv(tmp_path / "stress.csv", index=False)
    out = tmp_path / "fit.json"
    p = _cli("--rings", str(tmp_path / "rings.csv"), "--r-in", str(R_IN), "--r-out", str(R_OUT), "--stress",
             str(tmp_path / "stress.csv"), "--d", str(D), "--rho", str(RHO), "--fix", "A=0.48", "--out", str(out))
    assert p.returncode == 0, p.stderr
    fit = json.loads(out.read_text())
    # the tabulated stress is held flat outside the ring centres, so mu_s comes out near, not exactly at, truth
    assert abs(fit["mu_s"] - TRUE["mu_s"]) < 0.02 and fit["A"] == 0.48


def test_a_fit_that_does_not_converge_says_what_to_fix():
    om, sem = synthetic(1)
    with pytest.raises(NGFFitError, match="fix one, e.g. b = 0.9377"):
        fit_ngf(RM, om, sem, TAU_IN, P, R_IN, R_OUT, D, RHO, r_lo=LO, r_hi=HI, max_nfev=2)


def test_a_parameter_on_its_bound_is_reported():
    # a profile with a cooperativity length far beyond the gap (A = 200, above the bound 50): A ends on the
    # bound and the result says so
    wide = {"mu_s": 0.3819, "b": 0.9377, "A": 200.0}
    om, _ = predict_steady(wide, CELL, D, RHO, P, tau_in=TAU_IN, r_lo=LO, r_hi=HI)
    fit = fit_ngf(RM, om, 0.03 * np.abs(om), TAU_IN, P, R_IN, R_OUT, D, RHO, r_lo=LO, r_hi=HI,
                  fixed={"b": 0.9377})
    assert fit.at_bound == ["A"] and fit.values["A"] == pytest.approx(50.0)


def test_reversal_after_a_pause_starts_from_the_relaxed_stress():
    th = np.concatenate([np.linspace(0.0, 0.004, 9), [0.05]])
    direct = predict_reversal_ngf(TRUE, R_IN, R_OUT, D, RHO, P, 0.2, 1e4, th)
    paused = predict_reversal_ngf(TRUE, R_IN, R_OUT, D, RHO, P, 0.2, 1e4, th, stop_before=0.002)
    assert direct.torque_norm[0] == pytest.approx(-1.0, abs=1e-9)
    # creep during a 2 ms pause (a quarter of t_0) already relaxes almost half of the stress
    assert -0.9 < paused.torque_norm[0] < -0.2
    # less to unload: the paused torque is ahead until both are back in steady flow
    assert np.all(paused.torque_norm[1:4] > direct.torque_norm[1:4])
    assert paused.torque_norm[-1] == pytest.approx(1.0, abs=1e-3)
