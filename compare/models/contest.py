"""STZ against nonlocal granular fluidity (NGF) on the same DEM data (no I/O).

Two tables. The contest (`compare_group`'s rows with training "held-out", built by
`compare.models.contest_heldout`): leave one replica out, both models fitted to the same training data (the
other replicas' steady ring profile and first d of reversal torque), scored on the held-out replica's steady
profile, ring displacements after the reversal and restart-after-stop torque, with the paired
ln(MSE_STZ/MSE_NGF) and its interval across replicas. The report shows that one.

The description (`compare_run` per replica, rows with training "own fit"): NGF (mu_s and A fitted, b fixed at
Henann & Kamrin's glass-bead value: in quasi-static flow mu_s and b enter only as (mu - mu_s)/b) fitted to the
replica's steady ring profile, STZ as fitted by the pipeline (displacements and torque after the reversal);
each is then in sample on its own data and out of sample on the other's, so these rows (AIC/BIC among them) do
not rank the models. NGF's G comes from the DEM's reloading slope (`contest_data.reloading_slope`), as in the
contest. Fig. 7 draws these curves; across replicas each number becomes a mean with its interval.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

import ngf
import stz
from compare.models.contest_data import ContestDataError, replica_of, steady_pressure
from compare.models.contest_heldout import held_out_contest
from compare.models.ngf_fit import (
    NGFFitError,
    finite,
    fit_ngf,
    predict_reversal_ngf,
    recovery_length,
    steady_residuals,
)
from compare.models.stz_fit import make_params, predict
from compare.observables.stress import torque_balance_sigma_rt
from compare.runs import protocol
from compare.stats import ensemble

B_FIXED = ngf.GLASS_BEADS["b"]   # Henann & Kamrin (2013), glass beads (the one value: ngf.GLASS_BEADS)


def aic(chi2: float, n: int, k: int) -> float:
    """Akaike's information criterion of a least-squares fit, chi^2 + 2 k (k fitted parameters; n data points
    do not enter, kept in the signature beside `bic`'s)."""
    del n
    return float(chi2) + 2.0 * int(k)


def bic(chi2: float, n: int, k: int) -> float:
    """Schwarz's Bayesian information criterion of a least-squares fit, chi^2 + k ln n."""
    return float(chi2) + int(k) * math.log(int(n))


def steady_ring_stress(ra) -> tuple[np.ndarray, np.ndarray] | None:
    """Ring radii and the steady pressure per ring (Pa) from the contact stress (contest_data.steady_pressure),
    None where it has too little."""
    try:
        return steady_pressure(ra)
    except ContestDataError:
        return None


def stz_steady_omega(values: dict, data, proto: protocol.Protocol, r, omega_wall: float) -> np.ndarray:
    """The fitted STZ model's steady ring angular velocity at the end of the phase before the reversal,
    positive for that phase's drive (rad/s): -d phi / d|Theta| x omega_wall (prepared negative)."""
    t1 = proto.t_rev
    h = 1e-3 * t1
    sol = stz.solve(make_params(values, data), data.cell, m0=data.m0, segments=data.segments,
                    tau=[t1 - h, t1], radii=np.asarray(r, float), rtol=1e-7)
    return -(sol.phi[1] - sol.phi[0]) / h * omega_wall


def compare_run(ra) -> dict | None:
    """The STZ-vs-NGF table of one replica (compare_models' rows) with the NGF fit; None without stress or
    torque data (NGF needs the pressure and the wall stress)."""
    if ra.fit is None or ra.torque is None or not ra.obs or "torque_steady" not in ra.obs:
        return None
    pr_tab = steady_ring_stress(ra)
    if pr_tab is None:
        return None
    g, gr = ra.meta["geometry"], ra.meta["grains"]
    d, rho, H = ra.d_mean, gr["density"], ra.fill_height
    r_in, r_out = g["r_mobile_lo"], g["r_mobile_hi"]
    omega_wall = ra.proto.omega
    rings = ra.rings.groupby("ring")[["r_lo", "r_hi", "r_mid"]].first().sort_index()
    st = ra.steady.set_index("ring").loc[rings.index]
    r = rings["r_mid"].to_numpy()
    omega = st["omega_norm"].to_numpy() * omega_wall
    sem = np.maximum(st["omega_norm_sem"].to_numpy() * omega_wall, 1e-12)
    # the wall shear stress of NGF's domain: the torque balance at the inner edge of the mobile grains
    tau_in = float(torque_balance_sigma_rt(ra.torque_steady, r_in, H))
    try:
        nf = fit_ngf(r, omega, sem, tau_in, pr_tab, r_in, r_out, d, rho, free=("mu_s", "A"), fixed={"b": B_FIXED},
                     r_lo=rings["r_lo"].to_numpy(), r_hi=rings["r_hi"].to_numpy())
    except NGFFitError as exc:
        return {"error": str(exc)}
    values, data = ra.fit.values, ra.data
    omega_stz = stz_steady_omega(values, data, ra.proto, r, omega_wall)
    try:        # G from the DEM's elastic reloading slope at the reversal (docs/ngf.md), not from the STZ fit
        G = replica_of(ra).G
    except ContestDataError as exc:
        return {"error": str(exc)}
    theta = data.theta
    stop_before = _stop_before_reversal(ra)
    rev = predict_reversal_ngf(nf.values, r_in, r_out, d, rho, pr_tab, omega_wall, G, theta,
                               rings=(rings["r_lo"].to_numpy(), rings["r_hi"].to_numpy()), stop_before=stop_before)
    after = data.torque_theta_acc >= data.t_rev if data.torque_theta_acc is not None else None
    torque_dem = torque_stz = None
    if after is not None and after.sum() >= 2:
        x = data.torque_theta_acc[after] - data.t_rev
        torque_dem = np.interp(theta, x, data.torque_norm[after])
        torque_stz = np.interp(theta, x, predict(values, data).torque_norm[after])
    cols = [np.argmin(np.abs(r - rr)) for rr in data.r]        # the fitted rings among all rings
    table = compare_models(r, omega, sem, omega_stz, nf.omega_model, np.abs(st["omega_norm"].to_numpy()) < 0.01,
                           {"stz": len(ra.fit.free), "ngf": len(nf.free)}, theta=theta, torque_dem=torque_dem,
                           torque_stz=torque_stz, torque_ngf=rev.torque_norm if torque_dem is not None else None,
                           u_dem=data.u, u_stz=predict(values, data).u, u_ngf=rev.u[:, cols])
    return {"table": table, "ngf": nf.as_dict(), "G": float(G), "tau_in": float(tau_in), "omega_stz": omega_stz,
            "omega_ngf": nf.omega_model, "omega_dem": omega, "r": r, "theta": theta, "torque_ngf": rev.torque_norm,
            "torque_stz": torque_stz, "torque_dem": torque_dem}


def _better(rule: str, dem: float, stz_v: float, ngf_v: float) -> str:
    """Which model is closer: rule "abs" (smaller |value|), "dem" (closer to the DEM), "logdem" (closer to the
    DEM in log), "low" (smaller value); "tie", or "" when a value is not finite."""
    if rule == "abs":
        e = {"stz": abs(stz_v), "ngf": abs(ngf_v)}
    elif rule == "dem":
        e = {"stz": abs(stz_v - dem), "ngf": abs(ngf_v - dem)}
    elif rule == "logdem":
        e = {m: abs(math.log(max(v, 1e-300) / dem)) if dem > 0 else float("nan")
             for m, v in (("stz", stz_v), ("ngf", ngf_v))}
    else:
        e = {"stz": stz_v, "ngf": ngf_v}
    if not all(np.isfinite(list(e.values()))):
        return ""
    if math.isclose(e["stz"], e["ngf"], rel_tol=1e-9, abs_tol=1e-300):
        return "tie"
    return min(e, key=e.get)


class _Table:
    """The rows of the STZ-against-NGF table, one quantity each."""

    def __init__(self):
        self.rows = []

    def add(self, quantity, dem, stz_v, ngf_v, rule, ring=None, unit="", positive=False):
        """rule: how `better` is decided (`_better`; "none": a row that is not a closeness, e.g. a parameter
        count). positive: the quantity cannot be negative (chi-square, rms, AIC): its interval across replicas
        is taken on a log scale (`compare_group`)."""
        better = "" if rule == "none" else _better(rule, dem, stz_v, ngf_v)
        self.rows.append({"quantity": quantity, "ring": ring, "unit": unit, "dem": dem, "stz": stz_v, "ngf": ngf_v,
                          "better": better, "positive": positive})


def _steady_rows(tab: _Table, r, om, omega_sem, models: dict, jammed, drive: float, sigma_floor: float) -> dict:
    """Steady rows (residual per ring, pooled chi^2, rms log ratio, the creep rings); returns chi^2 per model."""
    res, lr, chi2 = {}, {}, {}
    for m, v in models.items():
        res[m], _, lr[m] = steady_residuals(v, om, omega_sem, drive, sigma_floor)
        chi2[m] = float(res[m] @ res[m])
    nan = float("nan")
    for i in range(r.size):
        tab.add("steady residual (noise units)", nan, float(res["stz"][i]), float(res["ngf"][i]), "abs", ring=i)
    tab.add("steady chi2 (pooled)", nan, chi2["stz"], chi2["ngf"], "low", positive=True)
    rms = {m: float(np.sqrt(np.nanmean(lr[m] ** 2))) if np.isfinite(lr[m]).any() else nan for m in lr}
    tab.add("steady rms ln(omega_model/omega) (resolved rings)", nan, rms["stz"], rms["ngf"], "low", positive=True)
    if jammed.any():
        gm = {k: float(np.exp(np.mean(np.log(np.maximum(drive * v[jammed], 1e-300)))))
              for k, v in {"dem": om, **models}.items()}
        tab.add("creep rings omega (geometric mean)", gm["dem"], gm["stz"], gm["ngf"], "logdem", unit="rad/s",
                positive=True)
        crms = {m: float(np.sqrt(np.mean(res[m][jammed] ** 2))) for m in models}
        tab.add("creep rings rms residual (noise units)", nan, crms["stz"], crms["ngf"], "low", positive=True)
    return chi2


def _transient_rows(tab: _Table, theta, torque: dict, u: dict | None, jammed, recovery_level: float):
    """Reversal rows: the torque (first sample, rms error, recovery length) and the jammed rings' displacement."""
    nan = float("nan")
    if theta is not None and torque["dem"] is not None:
        theta = finite("theta", theta)
        tq = {k: finite(f"torque_{k}", v) for k, v in torque.items()}
        tab.add("torque at first sample after reversal (normalised)", float(tq["dem"][0]), float(tq["stz"][0]),
                float(tq["ngf"][0]), "dem")
        tab.add("torque rms error after reversal (normalised)", nan,
                float(np.sqrt(np.mean((tq["stz"] - tq["dem"]) ** 2))),
                float(np.sqrt(np.mean((tq["ngf"] - tq["dem"]) ** 2))), "low", positive=True)
        rec = {k: recovery_length(theta, v, recovery_level) for k, v in tq.items()}
        tab.add(f"recovery length (torque to {recovery_level:g})", rec["dem"], rec["stz"], rec["ngf"], "dem",
                unit="rad")
    if u is not None and u["dem"] is not None and jammed.any():
        u = {k: finite(f"u_{k}", v) for k, v in u.items()}
        end = {k: float(np.mean(v[-1, jammed])) for k, v in u.items()}
        tab.add("jammed rings displacement at the end of the transient (mean)", end["dem"], end["stz"], end["ngf"],
                "dem", unit="m")
        tab.add("jammed rings displacement rms error", nan,
                float(np.sqrt(np.mean((u["stz"][:, jammed] - u["dem"][:, jammed]) ** 2))),
                float(np.sqrt(np.mean((u["ngf"][:, jammed] - u["dem"][:, jammed]) ** 2))), "low", unit="m",
                positive=True)


def compare_models(r, omega_dem, omega_sem, omega_stz, omega_ngf, jammed, n_params: dict, *,
                   theta=None, torque_dem=None, torque_stz=None, torque_ngf=None,
                   u_dem=None, u_stz=None, u_ngf=None, sigma_floor: float = 0.05,
                   recovery_level: float = 0.9) -> pd.DataFrame:
    """The STZ-against-NGF table from plain arrays: one row per quantity with the DEM value (where there is
    one), each model's value, and which model is closer (`better`: "stz", "ngf" or "tie").

    Steady: r, omega_dem, omega_sem (rings), omega_stz, omega_ngf (the models' steady ring omega, signed like
    the data); jammed: boolean mask of the creep rings (beyond the yield radius).  Transient (optional): theta
    (wall travel since reversal, rad), torque_* (normalised torque, positive in the new direction), u_*
    (n_theta, n_rings) ring displacements since the reversal (m).  n_params: {"stz": k, "ngf": k}.
    Information criteria (`aic`, `bic`) use the steady residuals with the same weights for both models
    (`steady_residuals`).
    """
    r = finite("r", r)
    om = finite("omega_dem", omega_dem)
    jammed = np.asarray(jammed, bool)
    if jammed.shape != r.shape:
        raise NGFFitError(f"jammed mask {jammed.shape} must match the rings {r.shape}")
    drive = float(np.sign(om[int(np.argmin(r))]))
    models = {"stz": finite("omega_stz", omega_stz), "ngf": finite("omega_ngf", omega_ngf)}
    tab = _Table()
    chi2 = _steady_rows(tab, r, om, omega_sem, models, jammed, drive, sigma_floor)
    _transient_rows(tab, theta, {"dem": torque_dem, "stz": torque_stz, "ngf": torque_ngf},
                    {"dem": u_dem, "stz": u_stz, "ngf": u_ngf}, jammed, recovery_level)
    k = {m: int(n_params[m]) for m in models}
    n = r.size
    nan = float("nan")
    tab.add("fitted parameters", nan, k["stz"], k["ngf"], "none")
    # each model on its own fit, i.e. on different data: a description, not a ranking (the contest is held out,
    # contest_heldout, and has no AIC); the report does not show these rows
    tab.add("AIC (steady, chi2 + 2k)", nan, aic(chi2["stz"], n, k["stz"]), aic(chi2["ngf"], n, k["ngf"]), "low",
            positive=True)
    tab.add("BIC (steady, chi2 + k ln n)", nan, bic(chi2["stz"], n, k["stz"]), bic(chi2["ngf"], n, k["ngf"]), "low",
            positive=True)
    return pd.DataFrame(tab.rows)




def _stop_before_reversal(ra) -> float | None:
    ph = ra.proto.phases[ra.proto.i_rev - 1]
    return (ph["step_end"] - ph["step_start"]) * ra.meta["timestep"] if ph["kind"] == "stop" else None


def compare_group(runs: list, per: list | None = None) -> pd.DataFrame | None:
    """The scene's STZ-vs-NGF rows: compare_models' rows across replicas (training "own fit": the mean [95 %
    interval] of the DEM, STZ and NGF values per row, and which model is closer in how many replicas), then the
    held-out contest's rows (training "held-out", `contest_heldout.held_out_table`; with >= 2 runs). per:
    compare_run of each replica, if already computed. attrs: ngf_fits, errors, held_out (folds, replicas'
    slopes and G, or the error)."""
    per = [compare_run(ra) for ra in runs] if per is None else per
    tabs = [p["table"] for p in per if p and "table" in p]
    held = held_out_contest(list(runs)) if runs else {"error": "no runs given"}
    parts = [_own_fit_rows(tabs)] if tabs else []
    if "table" in held:
        parts.append(held["table"])
    if not parts:
        return None
    out = pd.concat(parts, ignore_index=True)
    out.attrs["ngf_fits"] = [p["ngf"] for p in per if p and "ngf" in p]
    out.attrs["errors"] = [p["error"] for p in per if p and "error" in p]
    out.attrs["held_out"] = {k: v for k, v in held.items() if k != "table"}
    return out


def _own_fit_rows(tabs: list) -> pd.DataFrame:
    """compare_models' rows across replicas (`compare_group`)."""
    keys = ["quantity", "ring"]
    rows = []
    for key, grp in pd.concat([t.assign(replica=i) for i, t in enumerate(tabs)]).groupby(keys, sort=False,
                                                                                          dropna=False):
        row = {"quantity": key[0], "ring": key[1], "unit": grp["unit"].iloc[0], "n_replicas": len(grp),
               "training": "own fit"}
        positive = bool(grp["positive"].iloc[0]) if "positive" in grp else False
        for col in ("dem", "stz", "ngf"):
            v = pd.to_numeric(grp[col], errors="coerce").to_numpy(float)
            if np.isfinite(v).all() and v.size:
                # a positive quantity's interval on a log scale: a t-interval of 122 +- 256 would reach below 0
                how = ensemble.log_interval if positive and np.all(v > 0) else ensemble.interval
                iv = how(v, name=f"{key[0]} ({col})")
                row[col], row[f"{col}_lo"], row[f"{col}_hi"] = iv.mean, iv.lo, iv.hi
            else:
                row[col] = row[f"{col}_lo"] = row[f"{col}_hi"] = np.nan
        votes = grp["better"][grp["better"] != ""].value_counts()     # "": not a closeness (or not finite)
        row["better"] = ", ".join(f"{k} {v}/{len(grp)}" for k, v in votes.items())
        rows.append(row)
    return pd.DataFrame(rows)
