"""The fair STZ-vs-NGF contest: the same training data for both models, scored on a held-out replica.

Leave one replica out. For each replica i, both models' free parameters are fitted to the OTHER replicas'
steady ring profile and the first `contest_data.TRAIN_TRAVEL_D` of their reversal torque, with one objective
for both (`training_residuals`: each observable's mean square, the profile in noise units as
`ngf_fit.steady_residuals` weighs it, the torque in units of SIGMA_T = 5 % of steady, summed over replicas).
STZ fits lam, gamma, zeta; NGF fits mu_s and A (b fixed at Henann & Kamrin's 0.9377: in quasi-static flow only
(mu - mu_s)/b enters). Neither fits its stiffness: both take it from each replica's measured reloading slope
(`contest_predict`). Replica i is then predicted with those parameters and scored on its steady profile, its
ring displacements after the reversal and the torque of every restart after a stop (before the reversal and
after it), which no training set contains.

Score = MSE per observable: the steady profile in noise units (as the in-sample table), the displacements in
grain diameters, the restart torque in units of the steady torque. Per held-out replica the paired
ln(MSE_STZ / MSE_NGF) (> 0: NGF closer); across replicas its mean with a Student-t interval
(`compare.stats.ensemble.interval`; on the log scale, since MSEs are positive). No AIC or BIC: the score is
held out, so extra parameters are already charged by the fit to other data.
"""
from __future__ import annotations

import math

import lmfit
import numpy as np
import pandas as pd

import ngf
import stz
from compare.models import stz_fit
from compare.models.contest_data import Replica
from compare.models.contest_predict import predict_ngf, predict_stz, stz_grid
from compare.models.ngf_fit import NGFFitError, fit_ngf, steady_residuals
from compare.models.ngf_fit import parameters as ngf_parameters
from compare.stats import ensemble

SIGMA_T = 0.05             # the torque's scale in the training objective (5 % of steady, the profile's floor)
SIGMA_FLOOR = 0.05         # the steady profile's model-error floor (ngf_fit.steady_residuals)
B_FIXED = ngf.GLASS_BEADS["b"]    # Henann & Kamrin (2013), glass beads
STZ_FREE = ("lam", "gamma", "zeta")
NGF_FREE = ("mu_s", "A")
OBSERVABLES = {            # key: (row label, unit of the MSE)
    "steady": ("steady ring profile", "noise units^2"),
    "u": ("ring displacements after the reversal", "d^2"),
    "restart": ("torque of the restart after a stop before the reversal", "(T/T_ss)^2"),
    "restart_after_reversal": ("torque of the restart after a stop after the reversal", "(T/T_ss)^2"),
}
SMALL_N = 3                # below this many held-out replicas the interval is too wide to read


def training_residuals(pred: dict, rep: Replica) -> np.ndarray:
    """One replica's residuals in the training objective: the steady profile (noise units) and the reversal
    torque's first TRAIN_TRAVEL_D (units of SIGMA_T), each over the root of its sample count, so that each
    observable enters as its mean square."""
    res_s, _, _ = steady_residuals(pred["steady"], rep.omega, rep.omega_sem, 1.0, SIGMA_FLOOR)
    res_t = (np.asarray(pred["train"]) - rep.train_torque) / SIGMA_T
    return np.concatenate([res_s / math.sqrt(res_s.size), res_t / math.sqrt(res_t.size)])


def _objective(predict, reps, n_res):
    """lmfit's residual function over the training replicas; a solver failure gives a large constant."""
    def residuals(params):
        v = {k: float(params[k].value) for k in params if not k.startswith("log_")}
        try:
            res = np.concatenate([training_residuals(predict(v, i, rep), rep) for i, rep in enumerate(reps)])
        except (stz.SolverError, ngf.SolverError, stz_fit.FitError, ValueError):
            return np.full(n_res, 1e3)
        return np.where(np.isfinite(res), res, 1e3)
    return residuals


def _n_res(reps) -> int:
    return sum(rep.r.size + int(rep.train.sum()) for rep in reps)


def _minimise(residuals, starts: list, max_nfev: int, diff_step: float):
    """least squares from the best of the starts."""
    best0 = starts[0] if len(starts) == 1 else min(starts, key=lambda ps: float(np.sum(residuals(ps) ** 2)))
    sol = lmfit.minimize(residuals, best0, method="least_squares", diff_step=diff_step, x_scale="jac",
                         max_nfev=max_nfev)
    return {k: float(sol.params[k].value) for k in sol.params if not k.startswith("log_")}, float(sol.chisqr)


def fit_stz_training(reps: list, max_nfev: int = 40) -> dict:
    """STZ's lam, gamma, zeta fitted to the training replicas (module docstring); mu/s_f follows each replica's
    slope. Starts: each training replica's own STZ fit. Returns the values and the objective (chi2)."""
    starts = [stz_fit.parameters(r.stz_start, free=STZ_FREE, fixed={"mu_over_sf": 100.0}) for r in reps]
    grids = [stz_grid(reps[0].stz_start, r) for r in reps]    # held fixed: the model stays smooth in its parameters
    res = _objective(lambda v, i, rep: predict_stz(v, rep, parts=("steady", "train"), grid=grids[i]), reps,
                     _n_res(reps))
    values, chi2 = _minimise(res, starts, max_nfev, 1e-3)   # 1e-3: above the s_ss estimate's jitter
    return {**{k: values[k] for k in STZ_FREE}, "chi2": chi2}


def _mu_max(reps) -> float:
    """The smallest, over replicas, of the largest tau/p in NGF's cell (mu_s above it jams a whole cell)."""
    out = math.inf
    for rep in reps:
        cell = ngf.Cell(rep.r_in, rep.r_out)
        mu = ngf.steady.fields_of(cell, rep.p, rep.tau_in, None)(np.linspace(cell.r_in, cell.r_out, 101))[0]
        out = min(out, float(np.max(mu)))
    return out


def fit_ngf_training(reps: list, max_nfev: int = 10) -> dict:
    """NGF's mu_s and A fitted to the training replicas (module docstring), b fixed, G from each replica's
    slope. One start: the mean over training replicas of NGF's steady-only fit (fast; each evaluation of the
    objective costs a transient per replica, ~0.3 s, so the starts are not scored)."""
    starts = []
    for rep in reps:
        try:
            nf = fit_ngf(rep.r, rep.omega, rep.omega_sem, rep.tau_in, rep.p, rep.r_in, rep.r_out, rep.d, rep.rho,
                         free=NGF_FREE, fixed={"b": B_FIXED}, r_lo=rep.r_lo, r_hi=rep.r_hi)
            starts.append(nf.values)
        except NGFFitError:
            continue
    if not starts:
        raise NGFFitError("NGF's steady fit failed on every training replica: no start for the contest's fit")
    start = {"mu_s": float(np.mean([s["mu_s"] for s in starts])), "b": B_FIXED,
             "A": float(np.exp(np.mean([np.log(s["A"]) for s in starts])))}
    res = _objective(lambda v, i, rep: predict_ngf(v, rep, parts=("steady", "train"), rtol=1e-4), reps,
                     _n_res(reps))
    values, chi2 = _minimise(res, [ngf_parameters(start, NGF_FREE, {"b": B_FIXED}, _mu_max(reps))], max_nfev,
                             1e-3)   # 1e-3: above the transient's rtol-level jitter
    return {**{k: values[k] for k in ("mu_s", "b", "A")}, "chi2": chi2}


def scores(pred: dict, rep: Replica) -> dict:
    """MSE per held-out observable (module docstring); NaN where the replica lacks it."""
    res_s, _, _ = steady_residuals(pred["steady"], rep.omega, rep.omega_sem, 1.0, SIGMA_FLOOR)
    out = {"steady": float(np.mean(res_s ** 2)),
           "u": float(np.mean(((np.asarray(pred["u"]) - rep.data.u) / rep.d) ** 2))}
    out["restart"] = (float(np.mean((np.asarray(pred["restart"]) - rep.restart_torque) ** 2))
                      if "restart" in pred and rep.restart_torque is not None else float("nan"))
    out["restart_after_reversal"] = (
        float(np.mean((np.asarray(pred["restart_after_reversal"])
                       - np.concatenate([rs.torque for rs in rep.restarts_after])) ** 2))
        if "restart_after_reversal" in pred and rep.restarts_after else float("nan"))
    return out


def leave_one_out(reps: list, stz_nfev: int = 40, ngf_nfev: int = 10) -> list[dict]:
    """Per held-out replica: both models' training fits, their held-out MSEs and the paired log ratios."""
    if len(reps) < 2:
        raise ValueError(f"{len(reps)} replica(s): a held-out score needs >= 2 (one to train on, one to score)")
    folds = []
    for i, rep in enumerate(reps):
        train = [r for j, r in enumerate(reps) if j != i]
        sv, nv = fit_stz_training(train, stz_nfev), fit_ngf_training(train, ngf_nfev)
        ps, pn = predict_stz(sv, rep), predict_ngf(nv, rep)
        mse = {"stz": scores(ps, rep), "ngf": scores(pn, rep)}
        folds.append({"held_out": rep.name, "stz": sv, "ngf": nv, "mse": mse, "stz_mu_over_sf": ps["mu_over_sf"],
                      "ln_ratio": {k: math.log(mse["stz"][k] / mse["ngf"][k])
                                   if mse["stz"][k] > 0 and mse["ngf"][k] > 0 else float("nan") for k in OBSERVABLES},
                      "pred": {"stz": ps, "ngf": pn}})
    return folds


def _iv(values, log: bool, name: str):
    v = np.asarray(values, float)
    if v.size == 0 or not np.isfinite(v).all():
        return None
    return (ensemble.log_interval if log and np.all(v > 0) else ensemble.interval)(v, name=name)


def _row(quantity, unit, n, dem=None, stz_v=None, ngf_v=None, ratio=None, better="") -> dict:
    row = {"quantity": quantity, "ring": np.nan, "unit": unit, "n_replicas": n, "better": better,
           "training": "held-out"}
    for col, iv in (("dem", dem), ("stz", stz_v), ("ngf", ngf_v), ("ln_ratio", ratio)):
        row[col], row[f"{col}_lo"], row[f"{col}_hi"] = (iv.mean, iv.lo, iv.hi) if iv is not None else (np.nan,) * 3
    row["interval"] = "" if ratio is None else ratio.method + (" (n too small)" if n < SMALL_N else "")
    return row


def held_out_table(reps: list, folds: list) -> pd.DataFrame:
    """The contest's rows: per observable the held-out MSE of each model (geometric mean [95 %] over replicas),
    the paired ln(MSE_STZ/MSE_NGF) [95 %] and the votes; then G and the slope it comes from (DEM column)."""
    n = len(folds)
    rows = []
    for key, (label, unit) in OBSERVABLES.items():
        lr = [f["ln_ratio"][key] for f in folds]
        if not np.isfinite(lr).all():
            continue
        votes = {"ngf": sum(x > 0 for x in lr), "stz": sum(x < 0 for x in lr)}
        better = ", ".join(f"{m} {c}/{n}" for m, c in votes.items() if c)
        rows.append(_row(f"held-out MSE: {label}", unit, n,
                         stz_v=_iv([f["mse"]["stz"][key] for f in folds], True, f"{key} stz"),
                         ngf_v=_iv([f["mse"]["ngf"][key] for f in folds], True, f"{key} ngf"),
                         ratio=_iv(lr, False, f"ln ratio {key}"), better=better))
    rows.append(_row("reloading slope d(T/T_ss)/dTheta after the reversal", "1/rad", n,
                     dem=_iv([r.slope for r in reps], True, "slope")))
    rows.append(_row("G from the reloading slope (both models)", "Pa", n, dem=_iv([r.G for r in reps], True, "G")))
    return pd.DataFrame(rows)


def held_out_contest(runs: list, stz_nfev: int = 40, ngf_nfev: int = 10) -> dict:
    """The held-out contest over a scene's analysed replicas (compare.study.analysis.RunAnalysis): {"table":
    held_out_table's rows, "folds": each fold's fitted parameters and MSEs, "replicas": each replica's slope and
    G}, or {"error": why not} (fewer than 2 replicas, missing data, a failed fit)."""
    from compare.models.contest_data import ContestDataError, replica_of
    if len(runs) < 2:
        return {"error": f"{len(runs)} replica: a held-out score needs >= 2 (one to train on, one to score)"}
    try:
        reps = [replica_of(ra) for ra in runs]
        folds = leave_one_out(reps, stz_nfev, ngf_nfev)
    except (ContestDataError, NGFFitError, stz_fit.FitError, stz.SolverError, ngf.SolverError, ValueError) as exc:
        return {"error": f"held-out contest: {exc}"}
    return {"table": held_out_table(reps, folds),
            "folds": [{k: f[k] for k in ("held_out", "stz", "ngf", "mse", "ln_ratio", "stz_mu_over_sf")}
                      for f in folds],
            "replicas": [{"name": r.name, "slope": r.slope, "slope_se": r.slope_se, "G": r.G} for r in reps]}
