"""NGF beside STZ: fit nonlocal granular fluidity to steady ring profiles, predict the reversal transient with
the steady parameters, and the numbers of the STZ-against-NGF table.  Pure functions on arrays and DataFrames.

Weighting of the steady profile (one rule for the fit and for the comparison, so the criteria compare):
a ring whose mean angular velocity is resolved (|omega| > 2 SEM, with the drive's sign) enters in log space,
(ln omega_model - ln omega) / sqrt((SEM/omega)^2 + floor^2); a ring whose creep is below its noise enters as
(omega_model - omega) / SEM.  The log residual gives a creeping ring that turns 1e-4 as fast as the wall the
same weight per decade as the shear band, so the creep is fitted, not ignored; the floor (default 5 %) stands
for the model error a continuum model has at one ring (without it the fast rings, whose relative SEM is
smallest, would set the fit alone).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

import ngf

PARAMS = ("mu_s", "b", "A")
BOUNDS = {"mu_s": (1e-3, 5.0), "b": (1e-4, 1e3), "A": (1e-3, 50.0)}


class NGFFitError(ValueError):
    """The NGF fit cannot be done with these data, or did not converge."""


def steady_rings(rings: pd.DataFrame, steps: tuple | None = None) -> pd.DataFrame:
    """Average a `rings` table (docs/contracts.md) over its steady frames: one row per ring.

    steps: (first, last) step range, inclusive, of the steady frames; None takes every row given.
    omega is the mean over frames; omega_sem the larger of the frame-to-frame standard error and the frames'
    mean omega_sem over sqrt(n_frames) (frames are correlated in time, so neither alone is trusted)."""
    need = ["step", "ring", "r_lo", "r_hi", "r_mid", "omega", "omega_sem"]
    missing = [c for c in need if c not in rings.columns]
    if missing:
        raise NGFFitError(f"rings table lacks column(s) {missing}; it has {list(rings.columns)}")
    df = rings
    if steps is not None:
        lo, hi = steps
        df = df[(df["step"] >= lo) & (df["step"] <= hi)]
        if df.empty:
            raise NGFFitError(f"no rows of the rings table have step in [{lo}, {hi}]")
    vals = df[need].to_numpy(float)
    bad = ~np.isfinite(vals).all(axis=1)
    if bad.any():
        raise NGFFitError(f"rings table row {int(np.nonzero(bad)[0][0])}: NaN or inf (an empty ring?); "
                          "drop that ring or choose other steps")
    out = []
    for ring, g in df.groupby("ring", sort=True):
        nf = len(g)
        om = g["omega"].to_numpy(float)
        sem_frames = float(np.std(om, ddof=1) / math.sqrt(nf)) if nf >= 3 else 0.0
        sem_rows = float(np.mean(g["omega_sem"].to_numpy(float))) / math.sqrt(nf)
        out.append({"ring": int(ring), "r_lo": float(g["r_lo"].iloc[0]), "r_hi": float(g["r_hi"].iloc[0]),
                    "r_mid": float(g["r_mid"].iloc[0]), "omega": float(om.mean()),
                    "omega_sem": max(sem_frames, sem_rows), "n_frames": nf})
    return pd.DataFrame(out)


def steady_residuals(omega_model, omega, omega_sem, drive: float, sigma_floor: float = 0.05,
                     omega_floor_rel: float = 1e-6):
    """Noise-normalised residuals of a steady ring profile (module docstring), and which rings are resolved.

    drive: the sign of the shear (+1 or -1).  A model value without the drive's sign where the ring is
    resolved is scored at omega_floor_rel times the fastest measured ring (a model that predicts no flow where
    the DEM creeps is penalised by that many decades, not by an infinite log).  Returns (residuals, resolved,
    log_ratio) with log_ratio = ln(omega_model/omega) on resolved rings and NaN elsewhere."""
    om = drive * np.asarray(omega, float)
    sem = np.asarray(omega_sem, float)
    mod = drive * np.asarray(omega_model, float)
    if not (om.shape == sem.shape == mod.shape):
        raise NGFFitError(f"omega {om.shape}, omega_sem {sem.shape} and the model {mod.shape} differ in shape")
    resolved = om > 2.0 * sem
    floor = omega_floor_rel * float(np.max(np.abs(om)))
    mod_pos = np.maximum(mod, floor)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_ratio = np.where(resolved, np.log(mod_pos / np.where(resolved, om, 1.0)), np.nan)
        sig_ln = np.sqrt((sem / np.where(resolved, om, 1.0)) ** 2 + sigma_floor**2)
        res = np.where(resolved, log_ratio / sig_ln, (mod - om) / sem)
    return res, resolved, log_ratio


@dataclass
class NGFFit:
    values: dict               # mu_s, b, A (fitted and fixed)
    stderr: dict               # free parameters only
    corr: np.ndarray
    free: tuple
    fixed: dict
    r: np.ndarray              # ring radii (m)
    omega: np.ndarray          # data (rad/s, signed)
    omega_model: np.ndarray    # model at the optimum (rad/s, signed)
    residuals: np.ndarray      # noise-normalised residual per ring
    log_ratio: np.ndarray      # ln(omega_model/omega) per resolved ring, NaN elsewhere
    resolved: np.ndarray
    cost: float                # 0.5 chi^2
    chi2: float
    n_data: int
    aic: float                 # chi^2 + 2 k
    bic: float                 # chi^2 + k ln n
    r_yield: float             # radius where mu = mu_s (m); r_out if mu > mu_s across the cell
    setup: dict                # d, rho, bc, form, sigma_floor, n (what the fit was made with)
    at_bound: list             # free parameters that ended on a bound (not determined by the data)
    nfev: int
    wall_time_s: float
    message: str

    def as_dict(self) -> dict:
        return {**{k: float(v) for k, v in self.values.items()},
                **{f"{k}_stderr": float(v) for k, v in self.stderr.items()},
                "free": list(self.free), "fixed": self.fixed,
                "correlation": {"names": list(self.free), "matrix": np.round(self.corr, 6).tolist()},
                "r": self.r.tolist(), "omega": self.omega.tolist(), "omega_model": self.omega_model.tolist(),
                "residuals": self.residuals.tolist(),
                "log_ratio": [None if not np.isfinite(x) else float(x) for x in self.log_ratio],
                "resolved": self.resolved.tolist(), "cost": self.cost, "chi2": self.chi2, "n_data": self.n_data,
                "aic": self.aic, "bic": self.bic, "r_yield": self.r_yield, "setup": self.setup,
                "at_bound": list(self.at_bound), "nfev": self.nfev, "wall_time_s": self.wall_time_s,
                "message": self.message}

    @classmethod
    def from_dict(cls, d: dict) -> NGFFit:
        return cls(values={k: d[k] for k in PARAMS}, stderr={k: d[f"{k}_stderr"] for k in d["free"]},
                   corr=np.array(d["correlation"]["matrix"]), free=tuple(d["free"]), fixed=d["fixed"],
                   r=np.array(d["r"]), omega=np.array(d["omega"]), omega_model=np.array(d["omega_model"]),
                   residuals=np.array(d["residuals"]),
                   log_ratio=np.array([np.nan if x is None else x for x in d["log_ratio"]]),
                   resolved=np.array(d["resolved"]), cost=d["cost"], chi2=d["chi2"], n_data=d["n_data"],
                   aic=d["aic"], bic=d["bic"], r_yield=d["r_yield"], setup=d["setup"],
                   at_bound=list(d.get("at_bound", [])), nfev=d["nfev"],
                   wall_time_s=d["wall_time_s"], message=d["message"])


def _finite(name, a):
    a = np.asarray(a, float)
    bad = ~np.isfinite(a)
    if bad.any():
        raise NGFFitError(f"{name} has NaN or inf at index {int(np.nonzero(bad.ravel())[0][0])}")
    return a


def predict_steady(values: dict, cell: ngf.Cell, d: float, rho: float, p, tau_in=None, tau=None, r=None,
                   r_lo=None, r_hi=None, bc=("neumann", "neumann"), form: str = "linear", n: int = 401):
    """NGF steady ring omega (rad/s, signed): ring averages over [r_lo, r_hi], or point values at r."""
    prm = ngf.Params(mu_s=values["mu_s"], b=values["b"], A=values["A"], d=d, rho=rho)
    prof = ngf.solve_steady(prm, cell, p, tau_in=tau_in, tau=tau, n=n, bc=bc, form=form)
    if r_lo is not None:
        return prof.omega_rings(r_lo, r_hi), prof
    return prof.omega_at(r), prof


def fit_ngf(r, omega, omega_sem, tau_in, p, r_in, r_out, d, rho, free=PARAMS, fixed=None, *, r_lo=None,
            r_hi=None, tau=None, bc=("neumann", "neumann"), form: str = "linear", n: int = 401,
            sigma_floor: float = 0.05, starts: list | None = None, max_nfev: int = 400) -> NGFFit:
    """Fit NGF's mu_s, b, A (the `free` ones) to a steady ring profile omega(r) +- omega_sem (rad/s, signed).

    tau_in: inner-wall shear stress (Pa, signed like the drive) with the torque balance, or None with tau a
    table (r, tau) (the DEM's ring sigma_rtheta); p: pressure (Pa), a number or a table (r, p).  r_lo, r_hi:
    ring edges (ring averages of the model; else point values at r).  d, rho: grain diameter (m) and material
    density (kg/m^3), fixed.  Weights: `steady_residuals`.  Standard errors from the Jacobian at the optimum,
    scaled by max(1, reduced chi^2) (a poor fit widens them, a good one does not shrink them below the noise)."""
    t_start = time.perf_counter()
    fixed = {k: float(v) for k, v in (fixed or {}).items()}
    for k in list(fixed) + list(free):
        if k not in PARAMS:
            raise NGFFitError(f"unknown NGF parameter {k!r} (one of {', '.join(PARAMS)})")
    free = tuple(k for k in free if k not in fixed)
    if not free:
        raise NGFFitError("no free parameter to fit")
    missing = [k for k in PARAMS if k not in free and k not in fixed]
    if missing:
        raise NGFFitError(f"parameter(s) {missing} are neither free nor fixed: give a value with fixed=")
    r = _finite("r", r)
    omega = _finite("omega", omega)
    omega_sem = _finite("omega_sem", omega_sem)
    if not (r.shape == omega.shape == omega_sem.shape and r.ndim == 1):
        raise NGFFitError(f"r {r.shape}, omega {omega.shape}, omega_sem {omega_sem.shape} must be equal 1-d")
    if r.size <= len(free):
        raise NGFFitError(f"{r.size} ring(s) cannot determine {len(free)} free parameter(s) {list(free)}: "
                          "fix some (fixed=) or use more rings")
    if np.any(omega_sem <= 0):
        raise NGFFitError(f"omega_sem must be > 0 (ring {int(np.argmin(omega_sem))} has {omega_sem.min()})")
    try:
        cell = ngf.Cell(r_in, r_out)
        fields = ngf.steady.fields_of(cell, p, tau_in, tau)
        rr = np.linspace(cell.r_in, cell.r_out, n)
        mu, _, tt = fields(rr)
    except ValueError as exc:
        raise NGFFitError(str(exc)) from exc
    if np.any((r <= cell.r_in) | (r >= cell.r_out)):
        raise NGFFitError(f"ring radii must lie strictly inside the cell ({cell.r_in}, {cell.r_out}) m")
    if r_lo is not None:
        r_lo, r_hi = _finite("r_lo", r_lo), _finite("r_hi", r_hi)
    drive = float(np.sign(tt[0]))
    inner = int(np.argmin(r))
    if np.sign(omega[inner]) != drive:
        raise NGFFitError(f"the innermost ring turns with sign {np.sign(omega[inner]):+.0f} but the stress has "
                          f"sign {drive:+.0f}: stress and ring velocities must share the drive's sign")
    mu_max = float(np.max(mu))
    if "mu_s" in fixed and fixed["mu_s"] >= mu_max:
        raise NGFFitError(f"mu = tau/p never exceeds mu_s = {fixed['mu_s']} (max mu = {mu_max:.4g}): NGF has the "
                          "whole cell jammed and predicts no flow; check the stress/pressure or mu_s")
    if mu_max <= BOUNDS["mu_s"][0]:
        raise NGFFitError(f"mu = tau/p is at most {mu_max:.3g}: the stress/pressure give no shear to fit")
    bounds = dict(BOUNDS)
    bounds["mu_s"] = (BOUNDS["mu_s"][0], min(BOUNDS["mu_s"][1], mu_max * (1.0 - 1e-9)))
    lin = {"mu_s"}  # mu_s is fitted as itself (its range is narrow); b and A in log

    def to_x(v):
        return np.array([v[k] if k in lin else math.log(v[k]) for k in free])

    def values_of(x):
        v = dict(fixed)
        v.update({k: float(xi) if k in lin else float(math.exp(xi)) for k, xi in zip(free, x)})
        return v

    lo = np.array([bounds[k][0] if k in lin else math.log(bounds[k][0]) for k in free])
    hi = np.array([bounds[k][1] if k in lin else math.log(bounds[k][1]) for k in free])
    nfev = [0]

    def model(v):
        om, _ = predict_steady(v, cell, d, rho, p, tau_in=tau_in, tau=tau, r=r, r_lo=r_lo, r_hi=r_hi, bc=bc,
                               form=form, n=n)
        return om

    def residuals(x):
        nfev[0] += 1
        try:
            om = model(values_of(x))
        except ngf.SolverError:
            return np.full(r.size, 1e3)
        res, _, _ = steady_residuals(om, omega, omega_sem, drive, sigma_floor)
        return np.where(np.isfinite(res), res, 1e3)

    if starts is None:
        mu_in = float(mu[0])
        starts = [{"mu_s": mu_in - f * (mu_in - float(mu[-1])), "b": b0, "A": a0}
                  for f in (0.02, 0.1, 0.3, 0.6) for b0 in (0.3, 1.0, 3.0) for a0 in (0.2, 0.5, 1.2)]
    tried = []
    for s in starts:
        v = {**s, **fixed}
        v = {k: float(np.clip(v[k], bounds[k][0], bounds[k][1])) for k in PARAMS}
        x = np.clip(to_x(v), lo, hi)
        res = residuals(x)
        tried.append((0.5 * float(res @ res), x))
    tried.sort(key=lambda t: t[0])
    best = None
    for _, x0 in tried[:3]:
        sol = least_squares(residuals, x0, bounds=(lo, hi), method="trf", x_scale="jac", diff_step=1e-6,
                            max_nfev=max_nfev)
        if best is None or sol.cost < best.cost:
            best = sol
    if not np.all(np.isfinite(best.x)) or best.status <= 0:
        raise NGFFitError(f"least squares did not converge ({best.message}); these rings may not determine all "
                          f"of {list(free)}: in quasi-static flow mu_s and b enter mostly as (mu - mu_s)/b, so fix "
                          "one, e.g. b = 0.9377 (HK13's glass beads)")
    values = values_of(best.x)
    # a parameter on its bound is not determined by the data (its stderr means nothing): say so in the result
    at_bound = [kk for kk, xi, a, b_ in zip(free, best.x, lo, hi) if min(xi - a, b_ - xi) < 1e-6 * (b_ - a)]
    om = model(values)
    res, resolved, log_ratio = steady_residuals(om, omega, omega_sem, drive, sigma_floor)
    chi2 = float(res @ res)
    k = len(free)
    dof = max(r.size - k, 1)
    J = best.jac
    try:
        cov = np.linalg.inv(J.T @ J) * max(1.0, chi2 / dof)
    except np.linalg.LinAlgError as exc:
        raise NGFFitError(f"singular Jacobian at the optimum ({exc}): a parameter is not determined by these "
                          "rings; fix it") from exc
    se_x = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se_x, se_x)
    stderr = {kk: float(se if kk in lin else values[kk] * se) for kk, se in zip(free, se_x)}
    mu_s = values["mu_s"]
    above = mu > mu_s
    r_yield = float(rr[np.nonzero(above)[0][-1]]) if above.any() else float(cell.r_in)
    if above.any() and not above.all():
        i = int(np.nonzero(above)[0][-1])
        r_yield = float(np.interp(mu_s, [mu[i + 1], mu[i]], [rr[i + 1], rr[i]]))
    return NGFFit(values=values, stderr=stderr, corr=corr, free=free, fixed=fixed, r=r, omega=omega,
                  omega_model=om, residuals=res, log_ratio=log_ratio, resolved=resolved, cost=0.5 * chi2,
                  chi2=chi2, n_data=int(r.size), aic=chi2 + 2 * k, bic=chi2 + k * math.log(r.size),
                  r_yield=r_yield,
                  setup={"d": float(d), "rho": float(rho), "bc": list(bc), "form": form,
                         "sigma_floor": sigma_floor, "n": int(n)},
                  at_bound=at_bound, nfev=nfev[0], wall_time_s=time.perf_counter() - t_start, message=str(best.message))


@dataclass
class ReversalPrediction:
    """NGF after a reversal, against wall travel theta since the reversal (rad).

    torque_norm: tau_in / steady |tau_in|, positive in the new drive direction; omega (n_theta, n_r) ring
    angular velocity in the new drive's sign convention (rad/s); u: ring displacement r phi since the reversal
    (m, positive with the new drive); torque_norm_restart: the same after a stop and a restart in the old
    direction (None unless asked; its theta = 0 sample is the state at the end of the stop), for the no-memory
    comparison."""

    theta: np.ndarray
    torque_norm: np.ndarray
    omega: np.ndarray
    u: np.ndarray
    r: np.ndarray
    tau_steady: float
    torque_norm_restart: np.ndarray | None


def predict_reversal_ngf(values: dict, r_in: float, r_out: float, d: float, rho: float, p, omega_wall: float,
                         G: float, theta, *, radii=None, rings=None, prep: float = 0.2,
                         stop_before: float | None = None, stop_seconds: float | None = None,
                         form: str = "linear", t0_factor: float = 1.0,
                         n: int = 201, rtol: float = 1e-6) -> ReversalPrediction:
    """The NGF transient after a reversal with the steady parameters `values` (mu_s, b, A).

    The material is in steady flow with negative drive at |omega_wall| (rad/s), then the wall turns positive;
    theta (rad, >= 0) are the wall travels since the reversal to sample.  G: elastic shear modulus of the
    packing (Pa, tau = G gamma_e), which sets the reloading stiffness (`ngf.transient.wall_stiffness`;
    estimate it from the DEM's reloading slope with `ngf.transient.shear_modulus_from_slope`).
    stop_before: a pause (s) between the steady flow and the reversal, as in the DEM protocol (theta = 0 is
    then the state at the end of the pause).  stop_seconds: also run stop (that long) then restart negative,
    and return its torque (the memory test).
    """
    theta = np.asarray(theta, float)
    if theta.ndim != 1 or theta.size < 1 or np.any(theta < 0) or np.any(np.diff(theta) < 0):
        raise NGFFitError("theta must be a non-empty, non-decreasing 1-d array of travels >= 0 (rad)")
    prm = ngf.Params(mu_s=values["mu_s"], b=values["b"], A=values["A"], d=d, rho=rho)
    cell = ngf.Cell(r_in, r_out)
    after = float(theta[-1]) if theta[-1] > 0 else 1e-9
    pause = [] if not stop_before else [("stop", float(stop_before))]
    res = ngf.transient.run(prm, cell, p, G, omega_wall, [-prep, *pause, after], prep + theta, radii=radii,
                            rings=rings, phi_from=prep, n=n, form=form, t0_factor=t0_factor, rtol=rtol)
    tq_restart = None
    if stop_seconds is not None:
        rs = ngf.transient.run(prm, cell, p, G, omega_wall, [-prep, ("stop", float(stop_seconds)), -after],
                               prep + theta, radii=radii, rings=rings, n=n, form=form, t0_factor=t0_factor,
                               rtol=rtol)
        tq_restart = -rs.tau_in / rs.tau_steady
    return ReversalPrediction(theta=theta, torque_norm=res.tau_in / res.tau_steady, omega=res.omega,
                              u=res.phi * res.radii[None, :], r=res.radii, tau_steady=res.tau_steady,
                              torque_norm_restart=tq_restart)


def recovery_length(theta, torque_norm, level: float = 0.9) -> float:
    """Wall travel (rad) at which the normalised torque after a reversal first reaches `level` (linear between
    samples); NaN if it never does within the samples."""
    theta = np.asarray(theta, float)
    tq = np.asarray(torque_norm, float)
    above = np.nonzero(tq >= level)[0]
    if above.size == 0:
        return float("nan")
    i = int(above[0])
    if i == 0:
        return float(theta[0])
    return float(np.interp(level, [tq[i - 1], tq[i]], [theta[i - 1], theta[i]]))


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
    Information criteria use the steady residuals with the same weights for both models (`steady_residuals`).
    """
    r = _finite("r", r)
    om = _finite("omega_dem", omega_dem)
    jammed = np.asarray(jammed, bool)
    if jammed.shape != r.shape:
        raise NGFFitError(f"jammed mask {jammed.shape} must match the rings {r.shape}")
    drive = float(np.sign(om[int(np.argmin(r))]))
    models = {"stz": _finite("omega_stz", omega_stz), "ngf": _finite("omega_ngf", omega_ngf)}
    rows = []

    def add(quantity, dem, stz_v, ngf_v, rule, ring=None, unit=""):
        if rule == "abs":
            e = {"stz": abs(stz_v), "ngf": abs(ngf_v)}
        elif rule == "dem":
            e = {"stz": abs(stz_v - dem), "ngf": abs(ngf_v - dem)}
        elif rule == "logdem":
            e = {m: abs(math.log(max(v, 1e-300) / dem)) if dem > 0 else float("nan")
                 for m, v in (("stz", stz_v), ("ngf", ngf_v))}
        else:  # "low": smaller is better
            e = {"stz": stz_v, "ngf": ngf_v}
        if not all(np.isfinite(list(e.values()))):
            better = ""
        elif math.isclose(e["stz"], e["ngf"], rel_tol=1e-9, abs_tol=1e-300):
            better = "tie"
        else:
            better = min(e, key=e.get)
        rows.append({"quantity": quantity, "ring": ring, "unit": unit, "dem": dem, "stz": stz_v, "ngf": ngf_v,
                     "better": better})

    res, lr, chi2 = {}, {}, {}
    for m, v in models.items():
        res[m], resolved, lr[m] = steady_residuals(v, om, omega_sem, drive, sigma_floor)
        chi2[m] = float(res[m] @ res[m])
    for i in range(r.size):
        add("steady residual (noise units)", float("nan"), float(res["stz"][i]), float(res["ngf"][i]), "abs",
            ring=i)
    add("steady chi2 (pooled)", float("nan"), chi2["stz"], chi2["ngf"], "low")
    rms = {m: float(np.sqrt(np.nanmean(lr[m] ** 2))) if np.isfinite(lr[m]).any() else float("nan") for m in lr}
    add("steady rms ln(omega_model/omega) (resolved rings)", float("nan"), rms["stz"], rms["ngf"], "low")
    if jammed.any():
        gm = {k: float(np.exp(np.mean(np.log(np.maximum(drive * v[jammed], 1e-300)))))
              for k, v in {"dem": om, **models}.items()}
        add("creep rings omega (geometric mean)", gm["dem"], gm["stz"], gm["ngf"], "logdem", unit="rad/s")
        crms = {m: float(np.sqrt(np.mean(res[m][jammed] ** 2))) for m in models}
        add("creep rings rms residual (noise units)", float("nan"), crms["stz"], crms["ngf"], "low")
    if theta is not None and torque_dem is not None:
        theta = _finite("theta", theta)
        tq = {"dem": _finite("torque_dem", torque_dem), "stz": _finite("torque_stz", torque_stz),
              "ngf": _finite("torque_ngf", torque_ngf)}
        add("torque at first sample after reversal (normalised)", float(tq["dem"][0]), float(tq["stz"][0]),
            float(tq["ngf"][0]), "dem")
        add("torque rms error after reversal (normalised)", float("nan"),
            float(np.sqrt(np.mean((tq["stz"] - tq["dem"]) ** 2))),
            float(np.sqrt(np.mean((tq["ngf"] - tq["dem"]) ** 2))), "low")
        rec = {k: recovery_length(theta, v, recovery_level) for k, v in tq.items()}
        add(f"recovery length (torque to {recovery_level:g})", rec["dem"], rec["stz"], rec["ngf"], "dem",
            unit="rad")
    if u_dem is not None and jammed.any():
        u = {"dem": _finite("u_dem", u_dem), "stz": _finite("u_stz", u_stz), "ngf": _finite("u_ngf", u_ngf)}
        end = {k: float(np.mean(v[-1, jammed])) for k, v in u.items()}
        add("jammed rings displacement at the end of the transient (mean)", end["dem"], end["stz"], end["ngf"],
            "dem", unit="m")
        add("jammed rings displacement rms error", float("nan"),
            float(np.sqrt(np.mean((u["stz"][:, jammed] - u["dem"][:, jammed]) ** 2))),
            float(np.sqrt(np.mean((u["ngf"][:, jammed] - u["dem"][:, jammed]) ** 2))), "low", unit="m")
    k = {m: int(n_params[m]) for m in models}
    n = r.size
    add("fitted parameters", float("nan"), k["stz"], k["ngf"], "low")
    add("AIC (steady, chi2 + 2k)", float("nan"), chi2["stz"] + 2 * k["stz"], chi2["ngf"] + 2 * k["ngf"], "low")
    add("BIC (steady, chi2 + k ln n)", float("nan"), chi2["stz"] + k["stz"] * math.log(n),
        chi2["ngf"] + k["ngf"] * math.log(n), "low")
    return pd.DataFrame(rows)
