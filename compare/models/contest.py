"""STZ against nonlocal granular fluidity (NGF) on the same DEM data (no I/O).

Per replica: NGF (mu_s and A fitted, b fixed at Henann & Kamrin's glass-bead value: in quasi-static flow mu_s
and b enter only as (mu - mu_s)/b) is fitted to the steady ring profile, with the inner-wall stress from the
measured torque and the pressure from the measured ring stress; both models then predict the reversal with
their steady parameters. NGF gets the same elastic stiffness as the fitted STZ model (G = mu/s_f x s_f, with
s_f from the measured wall stress), so the two differ in their plastic laws only. `compare.models.ngf_fit` does the
fit and the scoring (`compare_models`); across replicas each number becomes a mean with its interval.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

import stz
from compare.models.ngf_fit import NGFFitError, compare_models, fit_ngf, predict_reversal_ngf
from compare.models.stz_fit import make_params, predict
from compare.runs import protocol
from compare.stats import ensemble

B_FIXED = 0.9377          # Henann & Kamrin (2013), glass beads


def steady_ring_stress(ra) -> tuple[np.ndarray, np.ndarray] | None:
    """Ring radii and the steady pressure per ring (Pa) from the contact stress."""
    if ra.stress is None:
        return None
    st = ra.stress[protocol.steady_mask(ra.stress["step"], ra.proto)]
    g = st.groupby("ring")
    p = g["pressure"].mean().to_numpy()
    r = g["r_mid"].first().to_numpy()
    ok = np.isfinite(p) & (p > 0)
    return (r[ok], p[ok]) if ok.sum() >= 2 else None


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
    d, rho, H = gr["d_mean"], gr["density"], g["fill_height"]
    r_in, r_out = g["r_mobile_lo"], g["r_mobile_hi"]
    omega_wall = ra.proto.omega
    rings = ra.rings.groupby("ring")[["r_lo", "r_hi", "r_mid"]].first().sort_index()
    st = ra.steady.set_index("ring").loc[rings.index]
    r = rings["r_mid"].to_numpy()
    omega = st["omega_norm"].to_numpy() * omega_wall
    sem = np.maximum(st["omega_norm_sem"].to_numpy() * omega_wall, 1e-12)
    tau_in = ra.obs["torque_steady"] / (2 * np.pi * r_in ** 2 * H)
    try:
        nf = fit_ngf(r, omega, sem, tau_in, pr_tab, r_in, r_out, d, rho, free=("mu_s", "A"), fixed={"b": B_FIXED},
                     r_lo=rings["r_lo"].to_numpy(), r_hi=rings["r_hi"].to_numpy())
    except NGFFitError as exc:
        return {"error": str(exc)}
    values, data = ra.fit.values, ra.data
    omega_stz = stz_steady_omega(values, data, ra.proto, r, omega_wall)
    # the same elastic stiffness for both: G = (mu/s_f) s_f, s_f = measured wall stress / model's s_in
    s_f = tau_in / predict(values, data).s_in_steady
    G = values["mu_over_sf"] * s_f
    theta = data.theta
    stop_before = _stop_before_reversal(ra)
    rev = predict_reversal_ngf(nf.values, r_in, r_out, d, rho, pr_tab, omega_wall, G, theta,
                               rings=(rings["r_lo"].to_numpy(), rings["r_hi"].to_numpy()), stop_before=stop_before)
    after = data.torque_tau >= data.t_rev if data.torque_tau is not None else None
    torque_dem = torque_stz = None
    if after is not None and after.sum() >= 2:
        x = data.torque_tau[after] - data.t_rev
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


def _stop_before_reversal(ra) -> float | None:
    ph = ra.proto.phases[ra.proto.i_rev - 1]
    return (ph["step_end"] - ph["step_start"]) * ra.meta["timestep"] if ph["kind"] == "stop" else None


def compare_group(runs: list, per: list | None = None) -> pd.DataFrame | None:
    """compare_models' rows across replicas: the mean [95 % interval] of the DEM, STZ and NGF values per row,
    and which model is closer in how many replicas. per: compare_run of each replica, if already computed."""
    per = [compare_run(ra) for ra in runs] if per is None else per
    tabs = [p["table"] for p in per if p and "table" in p]
    if not tabs:
        return None
    keys = ["quantity", "ring"]
    rows = []
    for key, grp in pd.concat([t.assign(replica=i) for i, t in enumerate(tabs)]).groupby(keys, sort=False,
                                                                                          dropna=False):
        row = {"quantity": key[0], "ring": key[1], "unit": grp["unit"].iloc[0], "n_replicas": len(grp)}
        for col in ("dem", "stz", "ngf"):
            v = pd.to_numeric(grp[col], errors="coerce").to_numpy(float)
            if np.isfinite(v).all() and v.size:
                iv = ensemble.interval(v, name=f"{key[0]} ({col})")
                row[col], row[f"{col}_lo"], row[f"{col}_hi"] = iv.mean, iv.lo, iv.hi
            else:
                row[col] = row[f"{col}_lo"] = row[f"{col}_hi"] = np.nan
        votes = grp["better"].value_counts()
        row["better"] = ", ".join(f"{k} {v}/{len(grp)}" for k, v in votes.items())
        rows.append(row)
    out = pd.DataFrame(rows)
    out.attrs["ngf_fits"] = [p["ngf"] for p in per if p and "ngf" in p]
    out.attrs["errors"] = [p["error"] for p in per if p and "error" in p]
    return out
