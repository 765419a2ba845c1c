"""Fit the STZ model to ring displacements after reversal and to the normalised torque (section IV).

The layering is lmfit's, and lmfit does the bookkeeping: `predict` is the model (parameters -> observables,
through `stz.solve`), `FitData` holds what it is compared with, `parameters` the lmfit Parameters (log
transform, bounds, fixed), `fit` the minimiser (lmfit's least_squares from several starts), and `FitResult`
carries estimates with standard errors and correlations from lmfit's covariance.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import lmfit
import numpy as np

import stz
from compare.models import estimates
from compare.models.stz_fit_result import (  # noqa: F401  (PAPER: the fit's public names)
    BOUNDS,
    PAPER,
    PARAMS,
    FitError,
    FitResult,
    on_bound,
)

HOLD_FIRST = ("zeta",)      # the parameter the section-IV starts scan (initial_estimates)
SETTLE_RTOL, SETTLE_MAX = 1e-4, 25      # the noise reweighting's fixed point: scales' relative change, passes
RANK_PASSES = 1                         # reweightings before the basins are ranked


@dataclass
class FitData:
    """What the model is fitted to.

    segments: the protocol as signed inner-cylinder rotations (rad) or "stop", from the prepared state m0.
    t_rev: accumulated |Theta| at the start of the reversal; displacement data are measured from there.
    theta: (n_theta,) inner rotation since the reversal (rad, >= 0); r: (n_r,) ring radii (m);
    u: (n_theta, n_r) ring displacement r*phi since the reversal (m).
    torque_theta_acc, torque_norm: optional normalised torque (torque / steady torque, signed) at accumulated |Theta|.
    """

    cell: stz.CouetteCell
    segments: list
    t_rev: float
    theta: np.ndarray
    r: np.ndarray
    u: np.ndarray
    torque_theta_acc: np.ndarray | None = None
    torque_norm: np.ndarray | None = None
    m0: float = 0.0
    stress_law: str = "1/r"       # stz.Params.stress_law: "1/r", "1/r2" or "power" (with k)
    k: float | None = None        # power-law exponent (the DEM's measured one), held fixed unless "k" is fitted

    def __post_init__(self):
        self.theta = np.asarray(self.theta, float)
        self.r = np.asarray(self.r, float)
        self.u = np.asarray(self.u, float)
        if self.u.shape != (self.theta.size, self.r.size):
            raise FitError(f"displacement table shape {self.u.shape} != (n_theta={self.theta.size}, n_r={self.r.size})")
        if self.r.size < 3:
            raise FitError(f"only {self.r.size} ring(s) with displacement data; the fit needs at least 3")
        if self.theta.size < 4:
            raise FitError(f"only {self.theta.size} frame(s) after the reversal; the fit needs at least 4")
        if not np.all(np.isfinite(self.u)):
            raise FitError("displacement data contain NaN or inf (an empty ring?); drop those rings first")
        if np.any((self.r <= self.cell.r_in) | (self.r >= self.cell.r_out)):
            raise FitError(f"ring radii must lie strictly inside the cell ({self.cell.r_in}, {self.cell.r_out}) m")
        if self.torque_theta_acc is not None:
            self.torque_theta_acc = np.asarray(self.torque_theta_acc, float)
            self.torque_norm = np.asarray(self.torque_norm, float)
            if not np.all(np.isfinite(self.torque_norm)):
                raise FitError("torque data contain NaN or inf")


@dataclass
class Prediction:
    u: np.ndarray                 # (n_theta, n_r)
    torque_norm: np.ndarray | None
    s_in_steady: float
    solution: object = field(repr=False, default=None)


def make_params(values: dict, data: FitData) -> stz.Params:
    """stz.Params of parameter values with the data's stress law."""
    return stz.Params(zeta=values["zeta"], gamma=values["gamma"], lam=values["lam"],
                      mu_over_sf=values["mu_over_sf"], stress_law=data.stress_law, k=law_k(data))


def law_k(data: FitData) -> float | None:
    return {"1/r": 1.0, "1/r2": 2.0}.get(data.stress_law, data.k)


def _theta_acc(data: FitData, extra_theta_acc=None):
    """The accumulated |Theta| the model is sampled at (reversal, displacement frames, torque), sorted, and
    the order that sorts them."""
    parts = [np.array([data.t_rev]), data.t_rev + data.theta]
    if data.torque_theta_acc is not None:
        parts.append(data.torque_theta_acc)
    if extra_theta_acc is not None:
        parts.append(np.asarray(extra_theta_acc, float))
    theta_acc = np.concatenate(parts)
    order = np.argsort(theta_acc, kind="stable")
    return theta_acc[order], order


def choose_grid(values: dict, data: FitData, rtol: float):
    """The radial grid a fit holds fixed (stz.choose_grid at these parameters) and its estimated error."""
    theta_acc, _ = _theta_acc(data)
    return stz.choose_grid(make_params(values, data), data.cell, m0=data.m0, segments=data.segments, tau=theta_acc,
                           radii=data.r, rtol=rtol)


def predict(values: dict, data: FitData, rtol: float = 1e-5, radii=None, extra_theta_acc=None, grid=None) -> Prediction:
    """The model: STZ ring displacements after reversal and the normalised torque for parameter `values`.
    grid: a stz.GridSpec to hold fixed (a fit), or None for the solver's automatic grid."""
    theta_acc, order = _theta_acc(data, extra_theta_acc)
    radii = data.r if radii is None else np.asarray(radii, float)
    kw = {} if grid is None else {"grid": grid}
    sol = stz.solve(make_params(values, data), data.cell, m0=data.m0, segments=data.segments,
                    tau=theta_acc, radii=radii, rtol=rtol, **kw)
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    u = sol.u[inv]
    s_in = sol.s_in[inv]
    n_th = data.theta.size
    s_ref = abs(s_in[0])  # steady stress just before the reversal
    if not np.isfinite(s_ref) or s_ref == 0:
        raise FitError(f"model gives no steady stress before the reversal for {values}")
    du = u[1:1 + n_th, : data.r.size] - u[0, : data.r.size]
    tq = s_in[1 + n_th: 1 + n_th + data.torque_theta_acc.size] / s_ref if data.torque_theta_acc is not None else None
    return Prediction(u=du, torque_norm=tq, s_in_steady=s_ref, solution=(sol, inv))


def initial_estimates(data: FitData, steady_r, steady_omega, zetas=(3.0, 10.0, 30.0, 100.0, 300.0, 1000.0),
                      mu_over_sf: float = 100.0) -> list[dict]:
    """Starts from the paper's steady-state procedure, one per zeta on a coarse scan."""
    phi_end = data.u[-1] / data.r
    starts = []
    for zeta in zetas:
        law = estimates.law_params(data.stress_law, law_k(data))
        sf = estimates.fit_steady_profile(steady_r, steady_omega, data.cell, zeta, law)
        try:
            lam = estimates.lambda_from_reversal(data.r, phi_end, sf.r_f, data.cell, law)
        except ValueError:
            lam = 0.02
        lam = float(np.clip(lam, *BOUNDS["lam"]))
        gamma = float(np.clip(sf.lam_gamma / lam, *BOUNDS["gamma"]))
        starts.append({"lam": lam, "gamma": gamma, "zeta": zeta, "mu_over_sf": mu_over_sf})
    return starts


def _clip(values: dict) -> dict:
    return {k: float(np.clip(v, *BOUNDS[k])) for k, v in values.items()}


def parameters(start: dict, free=PARAMS, fixed: dict | None = None) -> lmfit.Parameters:
    """lmfit Parameters: each STZ parameter p is exp(log_p), fitted in log_p within BOUNDS (a parameter
    spans decades); fixed ones do not vary. Standard errors of p follow from log_p's by lmfit's propagation
    through the expression (the delta method)."""
    fixed = dict(fixed or {})
    v0 = _clip({**start, **fixed})
    ps = lmfit.Parameters()
    for p in PARAMS:
        if p in free and p not in fixed:
            lo, hi = BOUNDS[p]
            ps.add(f"log_{p}", value=float(np.log(v0[p])), min=float(np.log(lo)), max=float(np.log(hi)))
            ps.add(p, expr=f"exp(log_{p})")
        else:
            ps.add(p, value=float(fixed.get(p, v0[p])), vary=False)   # held exactly at the value given
    return ps


def _values(params: lmfit.Parameters) -> dict:
    return {p: float(params[p].value) for p in PARAMS}


def _residuals(params, datas, scales, rtol, grid, n_data, nfev):
    """Residuals of every data set, each scaled by its own noise (displacement, torque); a solver failure gives
    a large constant so the minimiser keeps out of that region."""
    nfev[0] += 1
    parts = []
    for d, sc in zip(datas, scales):
        try:
            pr = predict(_values(params), d, rtol=rtol, grid=grid[0])
        except (stz.SolverError, FitError):
            return np.full(n_data, 1e3)
        parts.append(((pr.u - d.u) / sc["u"]).ravel())
        if pr.torque_norm is not None:
            parts.append((pr.torque_norm - d.torque_norm) / sc["t"])
    res = np.concatenate(parts)
    return np.where(np.isfinite(res), res, 1e3)


def _noise(values, datas, rtol, grid):
    """Per data set: displacement and torque RMS residuals, and the displacement RMS per ring."""
    out = []
    for d in datas:
        pr = predict(values, d, rtol=rtol, grid=grid)
        tq = None if pr.torque_norm is None else float(np.sqrt(np.mean((pr.torque_norm - d.torque_norm) ** 2)))
        out.append((float(np.sqrt(np.mean((pr.u - d.u) ** 2))), tq, np.sqrt(np.mean((pr.u - d.u) ** 2, axis=0))))
    return out


def _grid_info(values, data, grid, rtol) -> dict:
    """The held grid and its error at the optimum: the same solve on the automatic (error-controlled) grid."""
    pr_auto = predict(values, data, rtol=rtol)
    pr_held = predict(values, data, rtol=rtol, grid=grid)
    scale_u = max(float(np.max(np.abs(pr_auto.u))), 1e-300)
    return {"n_intervals": grid.n_intervals, "r_f": grid.r_f, "width": grid.width,
            "err_space_at_choice": float(grid.err_space),
            "u_diff_vs_auto_rel": float(np.max(np.abs(pr_held.u - pr_auto.u)) / scale_u)}


def _log_covariance(best, free, held=()):
    """lmfit's covariance of the log-parameters ((J^T J)^-1 scaled by the reduced chi-square) and correlations,
    over ``free``; a parameter in ``held`` (fixed on its bound for the last pass) has NaN rows."""
    varying = [p for p in free if p not in held]
    order = [best.var_names.index(f"log_{p}") for p in varying]
    cov_v = np.array(best.covar)[np.ix_(order, order)]
    idx = [free.index(p) for p in varying]
    cov_log = np.full((len(free), len(free)), np.nan)
    cov_log[np.ix_(idx, idx)] = cov_v
    se_log = np.sqrt(np.clip(np.diag(cov_log), 0, None))
    with np.errstate(invalid="ignore"):
        return cov_log, cov_log / np.outer(se_log, se_log)


def _hold(params: lmfit.Parameters, held, vary: bool = False) -> lmfit.Parameters:
    """A copy of ``params`` with the log-parameters of ``held`` fixed where they are (``vary=True``: freed)."""
    out = params.copy()
    for p in held:
        out[f"log_{p}"].set(vary=vary)
    return out


def _count_data(datas, free) -> int:
    if not datas:
        raise FitError("no data to fit")
    if not free:
        raise FitError("no free parameter to fit")
    n_data = sum(d.u.size + (d.torque_norm.size if d.torque_norm is not None else 0) for d in datas)
    if n_data <= len(free):
        raise FitError(f"{n_data} data points cannot determine {len(free)} parameters")
    return n_data


@dataclass
class _Problem:
    """One least-squares problem: the data, each set's residual scales, and the radial grid held fixed inside a
    minimisation (the model stays smooth in the parameters)."""
    datas: list
    guess: list
    rtol: float
    n_data: int
    max_nfev: int
    grid: list = field(default_factory=lambda: [None])
    nfev: list = field(default_factory=lambda: [0])
    scales: list = field(default_factory=list)

    def __post_init__(self):
        self.scales = [dict(sc) for sc in self.guess]

    def residuals(self, params):
        return _residuals(params, self.datas, self.scales, self.rtol, self.grid, self.n_data, self.nfev)

    def minimise(self, params):
        return lmfit.minimize(_residuals, params, method="least_squares", diff_step=1e-4, max_nfev=self.max_nfev,
                              args=(self.datas, self.scales, self.rtol, self.grid, self.n_data, self.nfev))

    def regrid(self, params):
        self.grid[0], _ = choose_grid(_values(params), self.datas[0], self.rtol)

    def noise(self, params):
        return _noise(_values(params), self.datas, self.rtol, self.grid[0])

    def settle(self, params, passes: int | None = None):
        """Least squares reweighted to a fixed point: minimise at the current scales, set each data set's scales
        to its rms at the optimum, repeat until they change by less than ``SETTLE_RTOL``. The fixed point is a
        stationary point of the concentrated likelihood (``neg2_loglik``); stopping after one reweighting
        leaves the estimate wherever the first weights pulled it (a kappa-1e3 replica: lambda 0.057 after one,
        0.048 at the fixed point, which is exp(10.7) more likely). ``passes``: stop after that many, settled or
        not (enough to rank basins, whose likelihoods differ far more than the last passes move them).
        Returns (result, noise at it)."""
        cur = params
        for _ in range(passes or SETTLE_MAX):
            self.regrid(cur)
            res = self.minimise(cur)
            cur = res.params
            self.regrid(cur)
            noise = self.noise(cur)
            old = [dict(sc) for sc in self.scales]
            self.set_noise(noise)
            if all(abs(sc[k] / o[k] - 1.0) < SETTLE_RTOL for sc, o in zip(self.scales, old) for k in sc):
                return res, noise
        if passes:
            return res, noise
        raise FitError(f"the noise reweighting did not settle in {SETTLE_MAX} passes (scales still moving by more "
                       f"than {SETTLE_RTOL:g}): the weighting of torque against displacement has no fixed point "
                       "near this minimum; fit one data kind alone or fix a parameter with --fix")

    def explore(self, ps, hold: tuple = ()):
        """One start taken to a minimum of the concentrated likelihood: minimised at the guessed scales (with
        its ``hold`` parameters held at the start's values, then released at that optimum's own noise), then
        reweighted ``RANK_PASSES`` times (``settle``). Returns (-2 ln L, result, grid, scales)."""
        self.scales = [dict(sc) for sc in self.guess]
        held = [p for p in hold if f"log_{p}" in ps and ps[f"log_{p}"].vary]
        if held:
            self.regrid(ps)
            ps = _hold(self.minimise(_hold(ps, held)).params, held, vary=True)
            self.set_noise(self.noise(ps))
        res, noise = self.settle(ps, passes=RANK_PASSES)
        return neg2_loglik(noise, self.datas), res, self.grid[0], [dict(sc) for sc in self.scales]

    def set_noise(self, noise):
        """Each data set's scales: its displacement and torque rms in ``noise`` (``_noise`` of one parameter set)."""
        for sc, (su, st, _), d in zip(self.scales, noise, self.datas):
            sc["u"] = max(su, 1e-15)
            if d.torque_norm is not None:
                sc["t"] = max(st, 1e-12)

    def best_basin(self, pss):
        """The most likely minimum reached from the parameter sets ``pss``, each explored twice (``explore``):
        free from the guessed scales, and with zeta first held at the start's value (``HOLD_FIRST``). Settled to
        its fixed point; the problem keeps its grid and noise scales.

        Why both: the guessed scales can send every free start to the basin the guess favours (a dt/2 replica:
        all six starts to zeta's lower bound, though the likelihood is exp(121) higher at zeta 24); held, each
        start keeps its zeta's basin, and that basin's own noise then weighs the data as it fits them. But a
        held start far from the truth fits badly, and its own noise then misweighs the data (a synthetic fit
        from lambda 7x and zeta 1/12 of the truth went to lambda's bound): the free path finds that one."""
        paths = [self.explore(ps, hold) for ps in pss for hold in ((), HOLD_FIRST)]
        _, best, self.grid[0], self.scales = min(paths, key=lambda t: t[0])
        return self.settle(best.params)[0]


def neg2_loglik(noises, datas) -> float:
    """-2 ln L (up to a constant) of the Gaussian model in which every data set (each replica's displacements,
    its torque) has its own unknown noise, concentrated out (set to the set's rms at the parameters): the sum
    of N ln(rms^2). Least squares with each set scaled by its own rms is stationary where this is, so it ranks
    the minima without a chosen weighting of torque against displacement."""
    out = 0.0
    for d, (su, st, _) in zip(datas, noises):
        out += d.u.size * np.log(max(su, 1e-300) ** 2)
        if st is not None:
            out += d.torque_norm.size * np.log(max(st, 1e-300) ** 2)
    return float(out)


def _on_bound_refit(pb: _Problem, best, free):
    """An optimum on a bound is a one-sided minimum with no two-sided error there (and often a zero Jacobian
    column): hold those parameters on it and refit the rest, whose errors are then conditional on it."""
    held = on_bound(_values(best.params), free)
    if held:
        if len(held) == len(free):
            raise FitError(f"every free parameter ({', '.join(held)}) ended on a bound of {BOUNDS}: the data "
                           "determine none of them")
        best, _ = pb.settle(_hold(best.params, held))
        if not best.success:
            raise FitError(f"least squares with {', '.join(held)} held on its bound did not converge: {best.message}")
    if best.covar is None:
        raise FitError("singular Jacobian at the optimum: a parameter is not determined by the data"
                       + (f" (even with {', '.join(held)} held on its bound)" if held else "") + "; fix it with --fix")
    return best, held


def fit(data: FitData | list[FitData], starts: list[dict], free=PARAMS, fixed: dict | None = None,
        rtol: float = 1e-5, n_refine: int = 3, max_nfev: int = 200) -> FitResult:
    """Bounded least squares (lmfit, scipy's trf) in log-parameters from several starts; the best is kept.

    ``data`` is one run's FitData, or a list of them (replicas of one scene): a joint fit with shared
    parameters, each replica's residuals scaled by its own noise. Residuals are scaled by each data set's
    noise (displacement and torque have different units and noise, and replicas different noise), which is
    not known: it is concentrated out of the likelihood (``neg2_loglik``), i.e. the fit is reweighted until
    each set's scale is its own rms at the optimum (``_Problem.settle``). Standard errors come from the
    Jacobian there, scaled by the reduced chi-square (lmfit's covariance). The ``n_refine`` starts of lowest
    initial cost at guessed scales are explored, and the most likely minimum kept (``_Problem.best_basin``);
    a parameter that ends on its bound is held there (``at_bound``, its stderr NaN).
    """
    t0 = time.perf_counter()
    datas = list(data) if isinstance(data, list | tuple) else [data]
    fixed = dict(fixed or {})
    free = tuple(p for p in free if p not in fixed)
    # pass-1 scales: displacement by its range, torque by 1 (it is normalised)
    pb = _Problem(datas, [{"u": max(np.ptp(d.u), 1e-12) * 0.01, "t": 0.05} for d in datas], rtol,
                  _count_data(datas, free), max_nfev)
    tried = []
    for st in starts:
        ps = parameters(st, free, fixed)
        r = pb.residuals(ps)
        tried.append((0.5 * float(r @ r), ps, _values(ps)))
    tried.sort(key=lambda t: t[0])
    best = pb.best_basin([ps for _, ps, _ in tried[:n_refine]])
    if not best.success or not np.all(np.isfinite([best.params[p].value for p in PARAMS])):
        raise FitError(f"least squares did not converge: {best.message}")
    best, held = _on_bound_refit(pb, best, free)
    values = _values(best.params)
    cov_log, corr = _log_covariance(best, free, held)
    final = _noise(values, datas, rtol, pb.grid[0])
    tq = [n[1] for n in final if n[1] is not None]
    r_f, r_f_se = _r_f_with_error(values, datas[0], free, np.nan_to_num(cov_log))
    stderr = {p: float("nan") if p in held else float(best.params[p].stderr) for p in free}
    return FitResult(values=values, stderr=stderr, corr=corr, free=free, at_bound=tuple(held),
                     fixed=fixed, cost=0.5 * float(best.chisqr), n_data=pb.n_data,
                     sigma_u=float(np.sqrt(np.mean([n[0] ** 2 for n in final]))),
                     sigma_torque=float(np.sqrt(np.mean(np.square(tq)))) if tq else None,
                     ring_rms=np.sqrt(np.mean([n[2] ** 2 for n in final], axis=0)), r_f=r_f, r_f_stderr=r_f_se,
                     starts=[t[2] for t in tried], nfev=pb.nfev[0], wall_time_s=time.perf_counter() - t0,
                     message=str(best.message), n_replicas=len(datas),
                     grid=_grid_info(values, datas[0], pb.grid[0], rtol))


def chi2(values: dict, datas: list[FitData], sigma_u: float, sigma_t: float | None, rtol: float = 1e-5) -> float:
    """Chi-square of parameter values against data at GIVEN noise levels: fits with different stress laws are
    compared at one noise scale (each fit's own settled scale would make every chi-square about n)."""
    out = 0.0
    for d in datas:
        pr = predict(values, d, rtol=rtol)
        out += float(np.sum(((pr.u - d.u) / sigma_u) ** 2))
        if pr.torque_norm is not None and sigma_t:
            out += float(np.sum(((pr.torque_norm - d.torque_norm) / sigma_t) ** 2))
    return out


def fitted_yield_radius(values: dict, data: FitData) -> float:
    """Yield radius of the fitted model in steady flow before the reversal: s_in g(r_f) = 1 (stz.steady)."""
    return float(stz.steady.r_f_of(predict(values, data).s_in_steady, make_params(values, data), data.cell))


def _r_f_with_error(values, data, free, cov_log):
    r_f = fitted_yield_radius(values, data)
    grad = np.empty(len(free))
    for i, p in enumerate(free):
        h = 1e-3
        v = dict(values)
        v[p] = values[p] * np.exp(h)
        grad[i] = (fitted_yield_radius(v, data) - r_f) / h
    return r_f, float(np.sqrt(max(grad @ cov_log @ grad, 0.0)))
