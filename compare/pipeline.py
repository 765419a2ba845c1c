"""The one place that orchestrates: DEM runs -> tables -> fit -> m vs fabric -> figures -> report.

Per run (`analyse_run`, a frozen compare.study.analysis.RunAnalysis): checks (compare.runs.checks), tables
(compare.runs.tables), observations and fit data (compare.study.analysis), the STZ fit (compare.models.stz_fit),
model curves, m tracking (compare.models.tracking), the stress law (compare.models.stress_law). Per group
(`analyse_group`, a frozen compare.study.replicas.Group): intervals, the joint fit, skill against the nulls,
sensitivity, stress-law fits, STZ against NGF (compare.models.contest). Then error against cost
(compare.study.error_cost), figures (compare.report.figures) and the report (compare.report.document). This
module only sequences the stages, caches and times them.

Each stage's result is cached by its inputs: DEM runs by scene hash (dem_inputs), tables by dump files and
options (compare.runs.tables), the fit by a hash of its data and options (here). Figures and the report are
cheap and always redrawn. Stage wall times go into the report.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pandas as pd

from compare.models import contest
from compare.models.strain_drive import strain_drive
from compare.models.stress_law import stress_law_check
from compare.models.stz_fit import FitError, FitResult, chi2, fit, initial_estimates
from compare.models.tracking import m_tracking
from compare.report import document
from compare.report import figures
from compare.runs import protocol
from compare.runs.checks import run_checks
from compare.study import analysis, mverdict, replicas
from compare.study.analysis import RunAnalysis
from compare.study.error_cost import dem_error_cost, solver_error_cost
from compare.study.sensitivity import sensitivity_table
from dem_inputs.meta import atomic_write_text

CHECKS_VERSION = 8   # bump when compare.runs.checks / compare.stats.stationarity change what they compute
# (7: torque_steady_last_quarter; the steady profile and pressures from the tables)
FIT_VERSION = 2   # 2: lmfit, grid held fixed, joint fits


class Timer:
    """Wall time per stage: `with timer("fit"): ...` adds to stages["fit"]. With `say` (a callable taking a
    line), each stage also says when it starts and how long it took, so a long analysis is not silent."""

    def __init__(self, say=None):
        self.stages: dict[str, float] = {}
        self.say = say

    @contextmanager
    def __call__(self, name, about: str = ""):
        what = f"{name} ({about})" if about else name
        if self.say:
            self.say(f"[pipeline] {what} ...")
        t0 = time.perf_counter()
        try:
            yield
        finally:
            dt = time.perf_counter() - t0
            self.stages[name] = self.stages.get(name, 0.0) + dt
            if self.say:
                self.say(f"[pipeline] {what}: {dt:.1f} s")


def _label(meta: dict) -> str:
    g = meta["geometry"]
    d = meta["grains"]["d_mean"]
    return f"d = {d * 1e3:g} mm, gap {(g['r_out'] - g['r_in']) / d:.0f} d"


def load_tables(run, n_rings: int, proto: protocol.Protocol) -> dict:
    from compare.runs import tables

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


def _fit_key(datas, options: dict, starts) -> str:
    h = hashlib.sha256()
    for data in datas:
        for a in (data.theta, data.r, data.u, data.torque_theta_acc, data.torque_norm):
            if a is not None:
                h.update(np.ascontiguousarray(a, float).tobytes())
        h.update(json.dumps({"segments": data.segments, "t_rev": data.t_rev,
                             "cell": [data.cell.r_in, data.cell.r_out], "m0": data.m0, "law": data.stress_law,
                             **({"k": data.k} if data.k is not None else {})},
                            sort_keys=True, default=str).encode())
    h.update(json.dumps({"v": FIT_VERSION, "starts": starts, **options}, sort_keys=True, default=str).encode())
    return h.hexdigest()[:16]


def cached_fit(datas, starts: list[dict], cache_dir: Path, options: dict) -> FitResult:
    """`compare.models.stz_fit.fit` of one run's data (or a joint fit of several), cached by its inputs."""
    key = _fit_key(datas, options, starts)
    path = cache_dir / f"fit-{key}.json"
    if path.exists():
        return FitResult.from_dict(json.loads(path.read_text()))
    res = fit(list(datas), starts, fixed=options.get("fixed"), rtol=options.get("rtol", 1e-5))
    atomic_write_text(path, json.dumps(res.as_dict(), indent=1))   # an interrupted fit leaves no half file
    return res


def cached_checks(run, proto: protocol.Protocol | None = None) -> dict:
    """compare.runs.checks on a finished run, written to analysis/checks.json and keyed by the run's DONE hash."""
    path = Path(run.path) / "analysis" / "checks.json"
    key = f"{(Path(run.path) / 'DONE').read_text().strip()} v{CHECKS_VERSION}"   # the run and the checks' code
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("done") == key:
            return old["checks"]
    out = run_checks(run, proto=proto)
    atomic_write_text(path, json.dumps({"done": key, "checks": out}, indent=1))
    return out


def analyse_run(run, n_rings: int, timer: Timer, fit_options: dict) -> RunAnalysis:
    meta = run.meta
    run_name = meta["scene"]["name"]
    proto = protocol.protocol_of(meta)        # once per run: the checks, tables and analysis share it
    with timer("checks", run_name):
        checks = {**meta.get("checks", {}), **cached_checks(run, proto)}
    cell = protocol.stz_cell(meta)
    with timer("tables", run_name):
        tb = load_tables(run, n_rings, proto)
    steady = protocol.steady_profile(tb["rings"], meta, proto)
    ra = RunAnalysis(name=meta["scene"]["name"], label=_label(meta), run=run, meta=meta, proto=proto, cell=cell,
                     rings=tb["rings"], steady=steady, disp=tb["disp"], torque=tb["torque"], fabric=tb["fabric"],
                     stress=tb["stress"], checks=checks,
                     obs=analysis.observations(tb["rings"], tb["torque"], meta, proto, steady))
    # the measured stress law first: the primary fit uses it (the 1/r fit is kept as the paper's row)
    ra = dataclasses.replace(ra, stress_law=stress_law_check(ra))
    law, k = primary_law(ra.stress_law)
    data = dataclasses.replace(analysis.fit_data(meta, tb["disp"], tb["torque"], proto, cell, stress_law=law), k=k)
    ra = dataclasses.replace(ra, data=data)
    with timer("fit", run_name):
        starts = initial_estimates(data, steady["r_mid"].to_numpy(), steady["omega_norm"].to_numpy())
        try:
            fit_res = cached_fit([data], starts, Path(run.path) / "analysis" / "fit", fit_options)
        except FitError as exc:
            raise FitError(f"{run.path}: {exc}") from exc
    with timer("model curves", run_name):
        ra = dataclasses.replace(ra, fit=fit_res, curves=analysis.model_curves(fit_res.values, data, proto, data.r))
    with timer("m vs fabric", run_name):
        return dataclasses.replace(ra, m_track=m_tracking(ra))


def primary_law(stress_law: dict | None) -> tuple[str, float | None]:
    """The primary fit's stress law: the run's measured power law r^-k (its steady contact stress), eq. 15's
    1/r when no contact stress was measured or k < 0.5 (stz.Params' range)."""
    k = (stress_law or {}).get("k")
    if k is None or not np.isfinite(k) or k < 0.5:
        return "1/r", None
    return "power", float(k)


def report_name(name: str) -> str:
    """The report folder's name for `name`: a set's or a scene's name; a scene file's path gives its stem."""
    return Path(name).stem if name.endswith(".toml") else name


def run_pipeline(name: str, runs_root="runs", ranks=None, launcher=None, jobs=None, n_rings=6,
                 out: str | None = None, fit_options: dict | None = None, say=None) -> Path:
    """`make dem`: ensure the DEM runs of scene set `name`, then analyse them and write the report.
    say: callable for one-line progress of the analysis stages (None: quiet)."""
    import dem_inputs

    timer = Timer(say)
    with timer("DEM"):
        run_dirs = dem_inputs.ensure_runs(name, runs_root=runs_root, ranks=ranks, launcher=launcher, jobs=jobs)
    out_dir = Path(out) if out else Path(runs_root) / "report" / report_name(name)
    return build_report(run_dirs, name, out_dir, n_rings=n_rings, fit_options=fit_options, timer=timer,
                        bench_dir=Path(runs_root) / "bench")


def stress_law_fits(g: replicas.Group, cache_dir: Path, fit_options: dict) -> list[dict] | None:
    """The STZ fit (joint over the replicas) with eq. 15's 1/r (the paper's row), torque balance's 1/r^2, the
    power law r^-k with the replicas' mean measured k, and the primary fit (each replica's own measured k);
    chi-square at one noise scale (the 1/r fit's) and AIC = chi2 + 2 n_parameters, so the laws are compared on
    the same footing."""
    if "stress exponent k" not in g.summary:
        return None
    k = float(g.summary["stress exponent k"].mean)
    if not k >= 0.5:
        return None
    base = g.joint or g.runs[0].fit
    fits = []
    for law, kk in (("1/r", None), ("1/r2", None), ("power", k)):
        datas = [dataclasses.replace(ra.data, stress_law=law, k=kk) for ra in g.runs]
        starts = [base.values] + [ra.fit.values for ra in g.runs]
        try:
            fits.append((law, kk, datas, cached_fit(datas, starts, cache_dir / "laws", fit_options)))
        except FitError as exc:
            fits.append((law, kk, datas, exc))
    if g.first.data.stress_law == "power":                  # the primary fit: each replica's own measured k
        fits.append(("primary", None, [ra.data for ra in g.runs], base))
    scale = fits[0][3] if not isinstance(fits[0][3], FitError) else base     # the 1/r fit's noise level
    label = {"1/r": "1/r (eq. 15, the paper's)", "1/r2": "1/r2", "power": f"r^-{k:.2f} (measured, mean k)",
             "primary": "r^-k per replica (measured; primary fit)"}
    rows = []
    for law, kk, datas, res in fits:
        if isinstance(res, FitError):
            rows.append({"law": label[law], "k": kk, "error": str(res)})
            continue
        c2 = chi2(res.values, datas, scale.sigma_u, scale.sigma_torque, rtol=fit_options.get("rtol", 1e-5))
        rows.append({"law": label[law], "k": kk, **res.values,
                     "r_f_mm": 1e3 * res.r_f, "chi2": c2, "n_data": res.n_data, "n_params": len(res.free),
                     "aic": contest.aic(c2, res.n_data, len(res.free)),
                     "displacement_rms_d": res.sigma_u / g.runs[0].d_mean})
    ok = [r for r in rows if "aic" in r]
    if ok:
        best = min(r["aic"] for r in ok)
        for r in ok:
            r["delta_aic"] = r["aic"] - best
    return rows


def _slip_fit(ra, data, f: float, cache_dir: Path, fit_options: dict):
    """The slip-driven fit of one replica, or the errors of every start. gamma is STZ activation per radian of
    the boundary: a boundary turning f times slower wants gamma/f; one start at a time (from the unslipped
    optimum the fit can end on a singular Jacobian)."""
    errors = []
    for st in ({**ra.fit.values, "gamma": ra.fit.values["gamma"] / f}, ra.fit.values):
        try:
            return cached_fit([data], [st], cache_dir / "slip", fit_options), ""
        except FitError as exc:
            errors.append(str(exc))
    return None, "; ".join(errors)


def slip_variant(g: replicas.Group, cache_dir: Path, fit_options: dict, n_boot: int = 500) -> dict | None:
    """Slip: each replica refitted with the model's boundary turning at ring 1's measured steady rotation rate
    (f = omega_ring1 / omega_wall before the reversal; ``analysis.slipped``) instead of the wall's, and the m
    verdict redone with those fits when every replica's fit succeeds. Per replica: the parameters with and
    without slip (or why the slip fit failed); None without an m verdict."""
    if g.mverdict is None:
        return None
    per, drives = [], []
    keys = ("lam", "gamma", "zeta", "mu_over_sf")
    for ra in g.runs:
        f = float(ra.steady["omega_norm"].iloc[0])
        row = {"replica": ra.name, "f": f, **{f"{k}_no_slip": ra.fit.values[k] for k in keys},
               "displacement_rms_d_no_slip": ra.fit.sigma_u / ra.d_mean}
        per.append(row)
        if not 0 < f <= 1:
            row["error"] = f"ring 1 turns at {f:.3g} of the wall"
            continue
        data = analysis.slipped(ra.data, f)
        fit_s, err = _slip_fit(ra, data, f, cache_dir, fit_options)
        if fit_s is None:
            row["error"] = err
            continue
        row.update({k: fit_s.values[k] for k in keys}, displacement_rms_d=fit_s.sigma_u / ra.d_mean)
        d = strain_drive(dataclasses.replace(ra, data=data, fit=fit_s), tau_scale=f)
        if d is not None:
            drives.append(d)
    rows = mverdict.m_verdict(drives, n_boot=n_boot).rows if len(drives) == g.n else None
    return {"replicas": per, "rows": rows, "rows_no_slip": g.mverdict.rows, "n_boot": n_boot}


def analyse_group(g: replicas.Group, cache_dir: Path, timer: Timer, fit_options: dict,
                  n_boot: int = 2000) -> replicas.Group:
    """Across the replicas of one scene: numbers with intervals, the joint fit, skill against the nulls, the
    stress-law fits and STZ against NGF; a new Group (the one given is not changed)."""
    g = replicas.summarize(g)
    joint = None
    if g.n >= 2:
        with timer("joint fit", g.name):
            starts = [ra.fit.values for ra in g.runs]      # every replica's own optimum is a start
            try:
                joint = cached_fit([ra.data for ra in g.runs], starts, cache_dir / g.name, fit_options)
            except FitError as exc:
                raise FitError(f"joint fit of {g.name} ({g.n} replicas): {exc}") from exc
    fit0 = joint or g.first.fit
    with timer("model curves", g.name):
        curves = analysis.model_curves(fit0.values, g.first.data, g.first.proto, g.first.data.r)
    g = dataclasses.replace(g, joint=joint, curves=curves)
    with timer("m vs fabric", g.name):
        g = replicas.skill(g, n_boot=n_boot)
    with timer("m verdict", g.name):
        g = replicas.m_verdict(g, n_boot=n_boot)
    with timer("slip", g.name):
        g = dataclasses.replace(g, slip=slip_variant(g, cache_dir / g.name, fit_options))
    if g.skill is not None:
        with timer("sensitivity", g.name):
            g = dataclasses.replace(g, sensitivity=sensitivity_table(list(g.runs)))
    with timer("stress-law fits", g.name):
        g = dataclasses.replace(g, stress_fits=stress_law_fits(g, cache_dir / g.name, fit_options))
    with timer("STZ vs NGF", g.name):
        model_runs = tuple(contest.compare_run(ra) for ra in g.runs)
        return dataclasses.replace(g, model_runs=model_runs, models=contest.compare_group(list(g.runs),
                                                                                          list(model_runs)))


def build_report(run_dirs, name: str, out_dir: Path, n_rings=6, fit_options=None, timer: Timer | None = None,
                 bench_dir: Path | None = None) -> Path:
    """Tables, fits, m vs fabric per replica; then per scene across its replicas; figures and report."""
    from compare.runs.run import open_run

    timer = timer or Timer()
    fit_options = fit_options or {}
    analysed = [analyse_run(open_run(p), n_rings, timer, fit_options) for p in run_dirs]
    groups = [analyse_group(g, Path(out_dir) / "fits", timer, fit_options) for g in replicas.group_runs(analysed)]
    main = sorted((g for g in groups if not g.convergence_of), key=lambda g: g.runs[0].d_mean)
    by_name = {g.name: g for g in groups}
    conv_rows = []
    for tw in (g for g in groups if g.convergence_of):
        base = by_name.get(tw.convergence_of)
        if base is None:
            raise ValueError(f"{tw.name} is a convergence twin of {tw.convergence_of!r}, which is not in this set")
        conv_rows += replicas.convergence(base, tw)
    conv_tab = pd.DataFrame(conv_rows)
    runs = [ra for g in main for ra in g.runs]
    fig_dir = Path(out_dir) / "figures"
    with timer("error vs cost"):
        solver_tab = solver_error_cost()
        dem_tab = pd.concat([dem_error_cost(ra) for ra in runs], ignore_index=True)
    with timer("figures"):
        figs = {key: figures.save(fig, fig_dir, fname)
                for key, fname, fig in figures.draw_all(main, solver_tab, dem_tab, conv_tab,
                                                        bench_dir or Path("runs/bench"))}
    with timer("report"):
        path = document.write(Path(out_dir), name, main, figs, solver_tab, dem_tab, timer.stages,
                            bench_dir or Path("runs/bench"), conv_tab)
    return path
