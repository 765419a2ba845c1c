"""The one place that orchestrates: DEM runs -> tables -> fit -> m vs fabric -> figures -> report.

Each stage's result is cached by its inputs: DEM runs by scene hash (dem_inputs), tables by dump files and
options (compare.tables), the fit by a hash of its data and options (here). Figures and the report are
cheap and always redrawn. Stage wall times go into the report.
"""
from __future__ import annotations

import hashlib
import json
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

import stz

from . import analysis, fabric_to_m, figures, report, tracking
from .analysis import RunAnalysis
from .fit import FitError, FitResult, fit, initial_estimates

# fabric variants: the column of the fabric table holding each one's r-theta component
FABRIC_VARIANTS = {"number": "F_rt", "force": "fn_F_rt", "strong": "strong_F_rt"}
FIT_VERSION = 1


class Timer:
    def __init__(self):
        self.stages: dict[str, float] = {}

    def __call__(self, name):
        timer = self

        class _T:
            def __enter__(self):
                self.t0 = time.perf_counter()

            def __exit__(self, *exc):
                timer.stages[name] = timer.stages.get(name, 0.0) + time.perf_counter() - self.t0

        return _T()


def _label(meta: dict) -> str:
    g = meta["geometry"]
    d = meta["grains"]["d_mean"]
    return f"d = {d * 1e3:g} mm, gap {(g['r_out'] - g['r_in']) / d:.0f} d"


def load_tables(run, n_rings: int, proto: analysis.Protocol) -> dict:
    from . import tables

    dumps = run.meta["dumps"]
    rev = proto.phases[proto.i_rev]
    out = {"rings": tables.rings(run, n_rings=n_rings),
           "disp": tables.displacement(run, start_step=rev["step_start"], n_rings=n_rings),
           "torque": tables.torque(run) if "torque" in dumps else None,
           "fabric": None, "stress": None}
    if "contacts" in dumps:
        out["fabric"] = tables.fabric(run, n_rings=n_rings)
        out["stress"] = tables.stress(run, n_rings=n_rings)
    return out


def _fit_key(data, options: dict) -> str:
    h = hashlib.sha256()
    for a in (data.theta, data.r, data.u, data.torque_tau, data.torque_norm):
        if a is not None:
            h.update(np.ascontiguousarray(a, float).tobytes())
    h.update(json.dumps({"segments": data.segments, "t_rev": data.t_rev, "cell": [data.cell.r_in, data.cell.r_out],
                         "m0": data.m0, "law": data.stress_law, "v": FIT_VERSION, **options},
                        sort_keys=True, default=str).encode())
    return h.hexdigest()[:16]


def cached_fit(ra: RunAnalysis, cache_dir: Path, options: dict) -> FitResult:
    key = _fit_key(ra.data, options)
    path = cache_dir / f"fit-{key}.json"
    if path.exists():
        d = json.loads(path.read_text())
        return FitResult(values={k: d[k] for k in ("lam", "gamma", "zeta", "mu_over_sf")},
                         stderr={k: d[f"{k}_stderr"] for k in d["free"]},
                         corr=np.array(d["correlation"]["matrix"]), free=tuple(d["free"]), fixed=d["fixed"],
                         cost=d["cost"], n_data=d["n_data"], sigma_u=d["sigma_u"], sigma_torque=d["sigma_torque"],
                         ring_rms=np.array(d["ring_rms_u"]), torque_rms=d["torque_rms"], r_f=d["r_f"],
                         r_f_stderr=d["r_f_stderr"], starts=d["starts"], nfev=d["nfev"],
                         wall_time_s=d["wall_time_s"], message=d["message"])
    st = ra.steady
    starts = initial_estimates(ra.data, st["r_mid"].to_numpy(), st["omega_norm"].to_numpy())
    res = fit(ra.data, starts, fixed=options.get("fixed"), rtol=options.get("rtol", 1e-5))
    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(res.as_dict(), indent=1))
    tmp.replace(path)  # atomic: an interrupted fit leaves no half file
    return res


def m_tracking(ra: RunAnalysis) -> dict | None:
    """m_STZ against m_DEM = a_rt / a* per ring after reversal, for each fabric variant; the best is kept."""
    if ra.fabric is None or ra.fit is None:
        return None
    proto, meta = ra.proto, ra.meta
    d = meta["grains"]["d_mean"]
    values = ra.fit.values
    params = stz.Params(**values, stress_law=ra.data.stress_law)
    ph = proto.phase_before
    rev = proto.phases[proto.i_rev]
    fab = ra.fabric
    steps_all = np.array(sorted(fab["step"].unique()))
    steady = analysis.steady_mask(steps_all, proto)
    after = steps_all >= rev["step_start"]
    if not steady.any():
        warnings.warn(f"{ra.name}: no contact frame in the steady window of {ph['name']}; m tracking skipped",
                      stacklevel=2)
        return None
    use = steady | after
    tau = analysis.tau_of_steps(proto, steps_all[use])
    r = fab.groupby("ring")["r_mid"].first().sort_index().to_numpy()
    sol = stz.solve(params, ra.data.cell, m0=ra.data.m0, segments=ra.data.segments, tau=tau, radii=r)
    m_ss = sol.m[steady[use]].mean(axis=0)      # the model's m in the steady window (prepared negative)
    m_model = sol.m[after[use]]
    travel = (tau[after[use]] - proto.t_rev) * ra.cell.r_in / d
    variants = {}
    for name, column in FABRIC_VARIANTS.items():
        piv = fab.pivot_table(index="step", columns="ring", values=column, dropna=False).reindex(steps_all)
        a = piv.to_numpy() * proto.sign
        a_ss = np.nanmean(a[steady], axis=0)
        a_star = fabric_to_m.a_star_from_steady(a_ss, m_ss)
        a_star_ideal = fabric_to_m.a_star_from_steady(a_ss, fabric_to_m.m_steady(r, ra.fit.r_f, -1,
                                                                                  ra.data.stress_law))
        m_dem = fabric_to_m.m_dem(a[after], a_star)
        ag = tracking.agreement(m_model, m_dem)
        sc_dem = [tracking.sign_change_travel(travel, m_dem[:, j]) for j in range(r.size)]
        sc_model = [tracking.sign_change_travel(travel, m_model[:, j]) for j in range(r.size)]
        variants[name] = {"weighting": name, "a_star": a_star, "a_star_ideal": a_star_ideal, "r": r,
                          "travel_d": travel, "m_dem": m_dem, "m_model": m_model, "agreement": ag,
                          "sign_change_dem_d": sc_dem, "sign_change_model_d": sc_model, "tau": tau[after[use]]}
    best = min(variants.values(), key=lambda v: v["agreement"]["rms"])
    # lambda from the fabric alone (other parameters at the kinematic fit; a* does not depend on lambda)
    from scipy.optimize import minimize_scalar

    def cost(loglam):
        p = stz.Params(**{**values, "lam": float(np.exp(loglam))}, stress_law=ra.data.stress_law)
        s = stz.solve(p, ra.data.cell, m0=ra.data.m0, segments=ra.data.segments, tau=best["tau"],
                      radii=best["r"], rtol=1e-4)
        return float(np.nanmean((s.m - best["m_dem"]) ** 2))

    res = minimize_scalar(cost, bounds=(np.log(1e-4), np.log(0.5)), method="bounded", options={"xatol": 1e-3})
    best["lam_fabric"] = float(np.exp(res.x))
    # dense model lines for the figure
    tau_dense = proto.t_rev + np.linspace(0, best["tau"].max() - proto.t_rev, 200)
    sd = stz.solve(params, ra.data.cell, m0=ra.data.m0, segments=ra.data.segments, tau=tau_dense, radii=best["r"])
    best["m_model_dense"] = sd.m
    best["travel_model_d"] = (tau_dense - proto.t_rev) * ra.cell.r_in / d
    best["variants"] = {k: {"a_star": v["a_star"], "a_star_ideal": v["a_star_ideal"], **v["agreement"],
                            "sign_change_dem_d": v["sign_change_dem_d"],
                            "sign_change_model_d": v["sign_change_model_d"]} for k, v in variants.items()}
    return best


def stress_law_check(ra: RunAnalysis) -> dict | None:
    """Steady sigma_rtheta(r) against A/r (eq. 15) and A/r^2 (torque balance); power-law exponent."""
    if ra.stress is None:
        return None
    ph = ra.proto.phase_before
    st = ra.stress[analysis.steady_mask(ra.stress["step"], ra.proto)]
    if st.empty:
        return None
    g = st.groupby("ring")
    r = g["r_mid"].first().to_numpy()
    sig = g["sigma_rt"].mean().to_numpy() * ph["drive"]
    sem = np.array([analysis.batch_sem(x.to_numpy() * ph["drive"]) for _, x in g["sigma_rt"]])
    ok = np.isfinite(sig) & (sig > 0)
    A1 = float(np.sum(sig[ok] / r[ok]) / np.sum(1 / r[ok] ** 2))
    A2 = float(np.sum(sig[ok] / r[ok] ** 2) / np.sum(1 / r[ok] ** 4))
    rms1 = float(np.sqrt(np.mean((sig[ok] - A1 / r[ok]) ** 2)))
    rms2 = float(np.sqrt(np.mean((sig[ok] - A2 / r[ok] ** 2) ** 2)))
    X = np.vstack([np.ones(ok.sum()), np.log(r[ok])]).T
    coef, *_ = np.linalg.lstsq(X, np.log(sig[ok]), rcond=None)
    resid = np.log(sig[ok]) - X @ coef
    dof = max(ok.sum() - 2, 1)
    cov = np.linalg.inv(X.T @ X) * (resid @ resid) / dof
    out = {"r": r.tolist(), "sigma_rt": sig.tolist(), "sigma_rt_sem": sem.tolist(), "A1": A1, "A2": A2,
           "rms_1_over_r": rms1, "rms_1_over_r2": rms2, "k": float(-coef[1]), "k_se": float(np.sqrt(cov[1, 1])),
           "torque_sigma": None}
    if ra.obs and "torque_steady" in ra.obs:
        H = ra.meta["geometry"]["fill_height"]
        out["torque_sigma"] = abs(ra.obs["torque_steady"]) / (2 * np.pi * ra.cell.r_in ** 2 * H)
    return out


def dem_error_cost(ra: RunAnalysis) -> pd.DataFrame:
    """Error of a steady observable averaged over a window against the DEM cost of that window.

    The error of a window of L frames is the scatter (standard deviation) of the means of the independent
    windows of L frames that fit in the steady state, relative to the overall mean; the cost is the CPU
    time LIGGGHTS spends on those steps (grains x steps / grain-steps per second of the run).
    """
    perf = ra.meta.get("performance", {})
    n = ra.meta["grains"]["n_mobile"]          # grain-steps/s of the runner count mobile grains
    gsps = perf.get("grain_steps_per_s")
    rows = []
    series = {}
    if ra.torque is not None:
        t = ra.torque[analysis.steady_mask(ra.torque["step"], ra.proto)]
        series["torque"] = (t["step"].to_numpy(), t["torque"].to_numpy())
    inner = ra.rings[(ra.rings["ring"] == 0) & analysis.steady_mask(ra.rings["step"], ra.proto)]
    series["omega ring 1"] = (inner["step"].to_numpy(), inner["omega"].to_numpy())
    for obs, (steps, x) in series.items():
        if len(x) < 4:
            continue
        dstep = np.median(np.diff(steps)) if len(steps) > 1 else 1
        mean = abs(np.mean(x))
        for n_win in (16, 8, 4, 2):
            L = len(x) // n_win
            if L < 1:
                continue
            means = x[: L * n_win].reshape(n_win, L).mean(axis=1)
            cost = L * dstep * n / gsps if gsps else float(L * dstep)
            rows.append({"run": ra.label, "observable": obs, "frames": L, "windows": n_win, "cost_s": cost,
                         "sem_rel": float(np.std(means, ddof=1) / mean)})
    return pd.DataFrame(rows)


def solver_error_cost(rtols=(1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)) -> pd.DataFrame:
    """Work-precision of stz.solve on the paper's 1 mm case (prepared negative, reversed), in this run."""
    p = stz.Params(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
    cell = stz.Cell(r_in=0.102, r_out=0.146)
    tau = np.linspace(0, 2.0, 41)
    radii = np.linspace(0.102, 0.146, 7)
    ref = stz.solve(p, cell, m0=0.0, segments=[-1.0, 1.0], tau=tau, radii=radii, rtol=1e-10)
    rows = []
    for rtol in rtols:
        reps, t0 = 0, time.process_time()
        while True:
            s = stz.solve(p, cell, m0=0.0, segments=[-1.0, 1.0], tau=tau, radii=radii, rtol=rtol)
            reps += 1
            if time.process_time() - t0 > 0.2:
                break
        dt = (time.process_time() - t0) / reps
        err = max(np.max(np.abs(s.s_in - ref.s_in)) / np.max(np.abs(ref.s_in)),
                  np.max(np.abs(s.u - ref.u)) / np.max(np.abs(ref.u)), np.max(np.abs(s.m - ref.m)))
        rows.append({"method": "stz.solve", "rtol": rtol, "time_s": dt, "error": err})
    return pd.DataFrame(rows)


def analyse_run(run, n_rings: int, timer: Timer, fit_options: dict) -> RunAnalysis:
    meta = run.meta
    proto = analysis.protocol_of(meta)
    cell = analysis.stz_cell(meta)
    with timer("tables"):
        tb = load_tables(run, n_rings, proto)
    steady = analysis.steady_profile(tb["rings"], meta, proto)
    ra = RunAnalysis(name=meta["scene"]["name"], label=_label(meta), run=run, meta=meta, proto=proto, cell=cell,
                     rings=tb["rings"], steady=steady, disp=tb["disp"], torque=tb["torque"], fabric=tb["fabric"],
                     stress=tb["stress"])
    ra.obs = analysis.observations(ra.rings, ra.torque, meta, proto, steady)
    ra.data = analysis.fit_data(meta, ra.disp, ra.torque, proto, cell)
    with timer("fit"):
        try:
            ra.fit = cached_fit(ra, Path(run.path) / "analysis" / "fit", fit_options)
        except FitError as exc:
            raise FitError(f"{run.path}: {exc}") from exc
    with timer("model curves"):
        ra.curves = analysis.model_curves(ra.fit.values, ra.data, proto, ra.data.r)
    with timer("m vs fabric"):
        ra.m_track = m_tracking(ra)
    ra.stress_law = stress_law_check(ra)
    return ra


def run_pipeline(name: str, runs_root="runs", ranks=None, launcher=None, jobs=None, n_rings=6,
                 out: str | None = None, fit_options: dict | None = None) -> Path:
    """`make dem`: ensure the DEM runs of scene set `name`, then analyse them and write the report."""
    import dem_inputs

    timer = Timer()
    with timer("DEM"):
        run_dirs = dem_inputs.ensure_runs(name, runs_root=runs_root, ranks=ranks, launcher=launcher, jobs=jobs)
    out_dir = Path(out) if out else Path(runs_root) / "report" / name
    return build_report(run_dirs, name, out_dir, n_rings=n_rings, fit_options=fit_options, timer=timer,
                        bench_dir=Path(runs_root) / "bench")


def build_report(run_dirs, name: str, out_dir: Path, n_rings=6, fit_options=None, timer: Timer | None = None,
                 bench_dir: Path | None = None) -> Path:
    """Tables, fit, m vs fabric, figures and report for finished run directories."""
    from .run import open_run

    timer = timer or Timer()
    analysed = [analyse_run(open_run(p), n_rings, timer, fit_options or {}) for p in run_dirs]
    runs = sorted((ra for ra in analysed if not ra.meta["scene"].get("convergence_of")),
                  key=lambda ra: ra.meta["grains"]["d_mean"])
    twins = [ra for ra in analysed if ra.meta["scene"].get("convergence_of")]
    fig_dir = Path(out_dir) / "figures"
    with timer("error vs cost"):
        solver_tab = solver_error_cost()
        dem_tab = pd.concat([dem_error_cost(ra) for ra in runs], ignore_index=True)
        conv_tab = convergence_table(runs, twins)
    with timer("figures"):
        figs = {key: figures.save(fig, fig_dir, fname)
                for key, fname, fig in figures.draw_all(runs, solver_tab, dem_tab, conv_tab)}
    with timer("report"):
        path = report.write(Path(out_dir), name, runs, figs, solver_tab, dem_tab, timer.stages,
                            bench_dir or Path("runs/bench"), conv_tab)
    return path


def _run_cost(ra: RunAnalysis) -> float:
    return float(ra.meta.get("performance", {}).get("loop_time_s") or ra.meta["performance"]["wall_time_s"])


def convergence_table(runs: list[RunAnalysis], twins: list[RunAnalysis]) -> pd.DataFrame:
    """How the observables and fitted parameters of a run change in its convergence twin (e.g. dt/2).

    Each change is set against the base run's own standard error, so that a change within the noise reads as
    such; the cost is LIGGGHTS' loop time of each run.
    """
    by_name = {ra.name: ra for ra in runs}
    rows = []
    for tw in twins:
        base = by_name.get(tw.meta["scene"]["convergence_of"])
        if base is None:
            warnings.warn(f"{tw.name}: its base scene {tw.meta['scene']['convergence_of']!r} is not in this set",
                          stacklevel=2)
            continue
        what = f"dt {base.meta['timestep']:.3g} -> {tw.meta['timestep']:.3g} s"

        def quantities(ra):
            q = {"steady torque (N m)": (abs(ra.obs.get("torque_steady", np.nan)), None),
                 "torque after reversal / steady (first d)": (ra.obs.get("torque_after_reversal_over_steady"), None),
                 "steady omega ring 1 / wall": (ra.steady["omega_norm"].iloc[0], ra.steady["omega_norm_sem"].iloc[0]),
                 "steady omega ring 2 / wall": (ra.steady["omega_norm"].iloc[1], ra.steady["omega_norm_sem"].iloc[1]),
                 "r_f (m)": (ra.fit.r_f, ra.fit.r_f_stderr)}
            for k in ("lam", "gamma", "zeta", "mu_over_sf"):
                q[k] = (ra.fit.values[k], ra.fit.stderr.get(k))
            if ra.m_track:
                q["m-fabric Pearson r"] = (ra.m_track["agreement"]["pearson_r"], None)
            return q

        qb, qt = quantities(base), quantities(tw)
        if base.torque is not None:
            t = base.torque[analysis.steady_mask(base.torque["step"], base.proto)]
            qb["steady torque (N m)"] = (qb["steady torque (N m)"][0], analysis.batch_sem(t["torque"].to_numpy()))
        for k, (vb, se) in qb.items():
            vt = qt[k][0]
            rows.append({"run": base.label, "change": what, "quantity": k, "base": vb, "twin": vt,
                         "rel_change": (vt - vb) / abs(vb) if vb else np.nan,
                         "change_over_se": (vt - vb) / se if se else np.nan,
                         "cost_base_s": _run_cost(base), "cost_twin_s": _run_cost(tw)})
    return pd.DataFrame(rows)
