"""NGF beside STZ: fit nonlocal granular fluidity to steady ring profiles (lmfit: Parameters with bounds, log
transform and fixed values, its least-squares minimiser and covariance, as in `compare.models.stz_fit`) and
predict the reversal transient with the steady parameters.  The STZ-against-NGF table is
`compare.models.contest`.  Pure functions on arrays and DataFrames.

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

import lmfit
import numpy as np
import pandas as pd

import ngf

PARAMS = ("mu_s", "b", "A")
BOUNDS = {"mu_s": (1e-3, 5.0), "b": (1e-4, 1e3), "A": (1e-3, 50.0)}
LINEAR = ("mu_s",)         # fitted as itself; the others in log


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
    r_yield: float             # radius where mu = mu_s (m); r_out if mu > mu_s across the cell
    setup: dict                # d, rho, bc, form, sigma_floor, n (what the fit was made with)
    at_bound: list             # free parameters that ended on a bound (not determined by the data)
    nfev: int
    wall_time_s: float
    message: str

    @property
    def aic(self) -> float:
        """chi^2 + 2 k of the steady fit (`compare.models.contest.aic`, the one definition)."""
        from compare.models.contest import aic       # contest imports this module: import at call time
        return aic(self.chi2, self.n_data, len(self.free))

    @property
    def bic(self) -> float:
        """chi^2 + k ln n of the steady fit (`compare.models.contest.bic`)."""
        from compare.models.contest import bic
        return bic(self.chi2, self.n_data, len(self.free))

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
                   r_yield=d["r_yield"], setup=d["setup"],
                   at_bound=list(d.get("at_bound", [])), nfev=d["nfev"],
                   wall_time_s=d["wall_time_s"], message=d["message"])


def finite(name, a):
    """a as a float array; NGFFitError naming `name` and the first index if any value is NaN or inf."""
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


def _checked_data(r, omega, omega_sem, free, fixed) -> tuple:
    """(r, omega, omega_sem, free, fixed) checked: known parameter names, each free or fixed, finite 1-d data
    of one shape with more rings than free parameters and a positive error on each."""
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
    r, omega, omega_sem = finite("r", r), finite("omega", omega), finite("omega_sem", omega_sem)
    if not (r.shape == omega.shape == omega_sem.shape and r.ndim == 1):
        raise NGFFitError(f"r {r.shape}, omega {omega.shape}, omega_sem {omega_sem.shape} must be equal 1-d")
    if r.size <= len(free):
        raise NGFFitError(f"{r.size} ring(s) cannot determine {len(free)} free parameter(s) {list(free)}: "
                          "fix some (fixed=) or use more rings")
    if np.any(omega_sem <= 0):
        raise NGFFitError(f"omega_sem must be > 0 (ring {int(np.argmin(omega_sem))} has {omega_sem.min()})")
    return r, omega, omega_sem, free, fixed


def _stress_fields(r, omega, r_in, r_out, p, tau_in, tau, n, fixed) -> tuple:
    """(cell, grid rr, mu(rr) = tau/p, drive sign) with the checks that the stress can drive these rings."""
    try:
        cell = ngf.Cell(r_in, r_out)
        rr = np.linspace(cell.r_in, cell.r_out, n)
        mu, _, tt = ngf.steady.fields_of(cell, p, tau_in, tau)(rr)
    except ValueError as exc:
        raise NGFFitError(str(exc)) from exc
    if np.any((r <= cell.r_in) | (r >= cell.r_out)):
        raise NGFFitError(f"ring radii must lie strictly inside the cell ({cell.r_in}, {cell.r_out}) m")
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
    return cell, rr, mu, drive


def parameters(start: dict, free, fixed: dict, mu_max: float) -> lmfit.Parameters:
    """lmfit Parameters of NGF: mu_s fitted as itself (its range is narrow) below mu_max, the largest tau/p
    (above it the whole cell is jammed); b and A as exp(log_b), exp(log_A) (they span decades), within BOUNDS;
    fixed ones do not vary."""
    bounds = {**BOUNDS, "mu_s": (BOUNDS["mu_s"][0], min(BOUNDS["mu_s"][1], mu_max * (1.0 - 1e-9)))}
    v0 = {k: float(np.clip({**start, **fixed}[k], *bounds[k])) for k in PARAMS}
    ps = lmfit.Parameters()
    for k in PARAMS:
        lo, hi = bounds[k]
        if k in fixed or k not in free:
            ps.add(k, value=float(fixed.get(k, v0[k])), vary=False)
        elif k in LINEAR:
            ps.add(k, value=v0[k], min=lo, max=hi)
        else:
            ps.add(f"log_{k}", value=math.log(v0[k]), min=math.log(lo), max=math.log(hi))
            ps.add(k, expr=f"exp(log_{k})")
    return ps


def _values(params: lmfit.Parameters) -> dict:
    return {k: float(params[k].value) for k in PARAMS}


def _var_name(k: str) -> str:
    return k if k in LINEAR else f"log_{k}"


def _errors(best, free, values: dict, chi2: float, dof: int) -> tuple[dict, np.ndarray]:
    """Standard errors and correlation from lmfit's covariance (J^T J)^-1 (unscaled), scaled by
    max(1, reduced chi^2): a poor fit widens them, a good one does not shrink them below the noise. b and A
    are fitted in log: se(p) = p se(log p)."""
    if best.covar is None:
        raise NGFFitError("singular Jacobian at the optimum: a parameter is not determined by these rings; fix it")
    order = [best.var_names.index(_var_name(k)) for k in free]
    cov = np.array(best.covar)[np.ix_(order, order)] * max(1.0, chi2 / dof)
    se_x = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se_x, se_x)
    return {k: float(se if k in LINEAR else values[k] * se) for k, se in zip(free, se_x)}, corr


def _at_bound(params: lmfit.Parameters, free) -> list:
    """Free parameters that ended on a bound (not determined by the data: their stderr means nothing)."""
    out = []
    for k in free:
        p = params[_var_name(k)]
        if min(p.value - p.min, p.max - p.value) < 1e-6 * (p.max - p.min):
            out.append(k)
    return out


def r_yield_of(mu: np.ndarray, rr: np.ndarray, mu_s: float) -> float:
    """Radius where mu = tau/p falls to mu_s (m), linear between grid points; rr[0] (the inner wall) if the
    whole cell is below mu_s, the outermost point above it if the whole cell is above."""
    above = mu > mu_s
    if not above.any():
        return float(rr[0])
    i = int(np.nonzero(above)[0][-1])
    if above.all():
        return float(rr[i])
    return float(np.interp(mu_s, [mu[i + 1], mu[i]], [rr[i + 1], rr[i]]))


def default_starts(mu: np.ndarray) -> list[dict]:
    """A grid of starts: mu_s a little to well below the inner wall's tau/p, b and A over a decade each."""
    mu_in = float(mu[0])
    return [{"mu_s": mu_in - f * (mu_in - float(mu[-1])), "b": b0, "A": a0}
            for f in (0.02, 0.1, 0.3, 0.6) for b0 in (0.3, 1.0, 3.0) for a0 in (0.2, 0.5, 1.2)]


def fit_ngf(r, omega, omega_sem, tau_in, p, r_in, r_out, d, rho, free=PARAMS, fixed=None, *, r_lo=None,
            r_hi=None, tau=None, bc=("neumann", "neumann"), form: str = "linear", n: int = 401,
            sigma_floor: float = 0.05, starts: list | None = None, max_nfev: int = 400) -> NGFFit:
    """Fit NGF's mu_s, b, A (the `free` ones) to a steady ring profile omega(r) +- omega_sem (rad/s, signed).

    tau_in: inner-wall shear stress (Pa, signed like the drive) with the torque balance, or None with tau a
    table (r, tau) (the DEM's ring sigma_rtheta); p: pressure (Pa), a number or a table (r, p).  r_lo, r_hi:
    ring edges (ring averages of the model; else point values at r).  d, rho: grain diameter (m) and material
    density (kg/m^3), fixed.  Weights: `steady_residuals`.  lmfit's least_squares (scipy's trf) from the three
    best of `starts`; standard errors from its covariance (`_errors`)."""
    t_start = time.perf_counter()
    r, omega, omega_sem, free, fixed = _checked_data(r, omega, omega_sem, free, fixed)
    cell, rr, mu, drive = _stress_fields(r, omega, r_in, r_out, p, tau_in, tau, n, fixed)
    if r_lo is not None:
        r_lo, r_hi = finite("r_lo", r_lo), finite("r_hi", r_hi)
    nfev = [0]

    def model(v):
        return predict_steady(v, cell, d, rho, p, tau_in=tau_in, tau=tau, r=r, r_lo=r_lo, r_hi=r_hi, bc=bc,
                              form=form, n=n)[0]

    def residuals(params):
        nfev[0] += 1
        try:
            om = model(_values(params))
        except ngf.SolverError:
            return np.full(r.size, 1e3)      # keeps the minimiser out of a region the solver cannot handle
        res, _, _ = steady_residuals(om, omega, omega_sem, drive, sigma_floor)
        return np.where(np.isfinite(res), res, 1e3)

    tried = sorted(((float(np.sum(residuals(ps) ** 2)), i, ps) for i, ps in
                    enumerate(parameters(s, free, fixed, float(np.max(mu))) for s in (starts or default_starts(mu)))),
                   key=lambda t: t[:2])
    best = None
    for _, _, ps in tried[:3]:
        sol = lmfit.minimize(residuals, ps, method="least_squares", scale_covar=False, x_scale="jac",
                             diff_step=1e-6, max_nfev=max_nfev)
        if best is None or sol.chisqr < best.chisqr:
            best = sol
    values = _values(best.params)
    if not best.success or not np.all(np.isfinite(list(values.values()))):
        raise NGFFitError(f"least squares did not converge ({best.message}); these rings may not determine all "
                          f"of {list(free)}: in quasi-static flow mu_s and b enter mostly as (mu - mu_s)/b, so fix "
                          "one, e.g. b = 0.9377 (HK13's glass beads)")
    om = model(values)
    res, resolved, log_ratio = steady_residuals(om, omega, omega_sem, drive, sigma_floor)
    chi2 = float(res @ res)
    stderr, corr = _errors(best, free, values, chi2, max(r.size - len(free), 1))
    return NGFFit(values=values, stderr=stderr, corr=corr, free=free, fixed=fixed, r=r, omega=omega,
                  omega_model=om, residuals=res, log_ratio=log_ratio, resolved=resolved, cost=0.5 * chi2,
                  chi2=chi2, n_data=int(r.size), r_yield=r_yield_of(mu, rr, values["mu_s"]),
                  setup={"d": float(d), "rho": float(rho), "bc": list(bc), "form": form,
                         "sigma_floor": sigma_floor, "n": int(n)},
                  at_bound=_at_bound(best.params, free), nfev=nfev[0], wall_time_s=time.perf_counter() - t_start,
                  message=str(best.message))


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
