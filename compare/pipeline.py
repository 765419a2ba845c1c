"""The one place that orchestrates: DEM runs -> tables -> fit -> m vs fabric -> figures -> report.

Per run (`analyse_run`, a frozen compare.study.analysis.RunAnalysis): checks (compare.runs.checks), tables
(compare.runs.tables), observations and fit data (compare.study.analysis), the STZ fit (compare.models.stz_fit),
model curves, m tracking (compare.models.tracking), the stress law (compare.models.stress_law). Per group
(`analyse_group`, a frozen compare.study.replicas.Group): intervals, the joint fit, skill against the nulls,
sensitivity, stress-law fits, STZ against NGF (compare.models.contest). Then error against cost
(compare.study.error_cost), figures (compare.report.figures) and the report (compare.report.document). This
module only sequences the stages, caches and times them.

Each stage's result is cached by its inputs: DEM runs by scene hash (dem_inputs), tables by dump files and
options (compare.runs.tables), the fits by a hash of their data and options (compare.study.fits). Figures and
the report are cheap and always redrawn. Stage wall times go into the report.
"""
from __future__ import annotations

import dataclasses
import json
import time
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

from compare.models import contest
from compare.models.stress_law import stress_law_check
from compare.models.stz_fit import FitError
from compare.models.tracking import m_tracking
from compare.report import document
from compare.report import figures
from compare.runs import protocol
from compare.runs.checks import run_checks
from compare.study import analysis, replicas, sizes
from compare.study.analysis import RunAnalysis
from compare.study.fits import cached_fit, cached_starts, primary_law, stress_law_fits
from compare.study.slip import slip_variant
from compare.study.error_cost import dem_error_cost, solver_error_cost
from compare.study.sensitivity import N_BOOT as SENSITIVITY_N_BOOT
from compare.study.sensitivity import sensitivity_table
from dem_inputs.meta import atomic_write_text

N_BOOT = 2000        # the report's bootstrap draws (skills, m verdict); `compare pipeline --n-boot`
SLIP_N_BOOT = N_BOOT  # the slip variant's m verdict draws as many as the main one (500 -> 2000 costs 26 s more
# on the 4 g gravity cell's 3 replicas: 8.1 -> 34.6 s, all of it the draws, which refit only eps_c and lambda_fab)
CHECKS_VERSION = 11  # bump when compare.runs.checks / compare.stats.stationarity change what they compute
# (7: torque_steady_last_quarter; the steady profile and pressures from the tables; 9: wall terms in the end
# depth slices; 11: the stops' skeleton KE and their rest test's reference)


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
        fit_dir = Path(run.path) / "analysis" / "fit"
        starts = cached_starts(data, steady["r_mid"].to_numpy(), steady["omega_norm"].to_numpy(), fit_dir)
        try:
            fit_res = cached_fit([data], starts, fit_dir, fit_options)
        except FitError as exc:
            raise FitError(f"{run.path}: {exc}") from exc
    with timer("model curves", run_name):
        ra = dataclasses.replace(ra, fit=fit_res, curves=analysis.model_curves(fit_res.values, data, proto, data.r))
    with timer("m vs fabric", run_name):
        return dataclasses.replace(ra, m_track=m_tracking(ra))


def report_name(name: str) -> str:
    """The report folder's name for `name`: a set's or a scene's name; a scene file's path gives its stem."""
    return Path(name).stem if name.endswith(".toml") else name


def run_pipeline(name: str, runs_root="runs", ranks=None, launcher=None, jobs=None, n_rings=6,
                 out: str | None = None, fit_options: dict | None = None, say=None, n_boot: int = N_BOOT) -> Path:
    """`make dem`: ensure the DEM runs of scene set `name`, then analyse them and write the report.
    say: callable for one-line progress of the analysis stages (None: quiet)."""
    import dem_inputs

    timer = Timer(say)
    with timer("DEM"):
        run_dirs = dem_inputs.ensure_runs(name, runs_root=runs_root, ranks=ranks, launcher=launcher, jobs=jobs)
    out_dir = Path(out) if out else Path(runs_root) / "report" / report_name(name)
    return build_report(run_dirs, name, out_dir, n_rings=n_rings, fit_options=fit_options, timer=timer,
                        bench_dir=Path(runs_root) / "bench", n_boot=n_boot)


def analyse_group(g: replicas.Group, cache_dir: Path, timer: Timer, fit_options: dict,
                  n_boot: int = N_BOOT) -> replicas.Group:
    """Across the replicas of one scene: numbers with intervals, the joint fit, skill against the nulls, the
    stress-law fits and STZ against NGF; a new Group (the one given is not changed). n_boot: the bootstrap
    draws of the skills, the m verdict and the slip variant's m verdict (SLIP_N_BOOT = N_BOOT); the sensitivity
    rows take at most their own fewer (sensitivity.N_BOOT)."""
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
        g = dataclasses.replace(g, slip=slip_variant(g, cache_dir / g.name, fit_options,
                                                     n_boot=min(n_boot, SLIP_N_BOOT)))
    if g.skill is not None:
        with timer("sensitivity", g.name):
            g = dataclasses.replace(g, sensitivity=sensitivity_table(list(g.runs),
                                                                     n_boot=min(n_boot, SENSITIVITY_N_BOOT)))
    with timer("stress-law fits", g.name):
        g = dataclasses.replace(g, stress_fits=stress_law_fits(g, cache_dir / g.name, fit_options))
    with timer("STZ vs NGF", g.name):
        model_runs = tuple(contest.compare_run(ra) for ra in g.runs)
        return dataclasses.replace(g, model_runs=model_runs, models=contest.compare_group(list(g.runs),
                                                                                          list(model_runs)))


def build_report(run_dirs, name: str, out_dir: Path, n_rings=6, fit_options=None, timer: Timer | None = None,
                 bench_dir: Path | None = None, n_boot: int = N_BOOT) -> Path:
    """Tables, fits, m vs fabric per replica; then per scene across its replicas; figures and report.
    n_boot: bootstrap draws of the intervals (``analyse_group``; the report states the count it used)."""
    from compare.runs.run import open_run

    timer = timer or Timer()
    fit_options = fit_options or {}
    analysed = [analyse_run(open_run(p), n_rings, timer, fit_options) for p in run_dirs]
    groups = [analyse_group(g, Path(out_dir) / "fits", timer, fit_options, n_boot)
              for g in replicas.group_runs(analysed)]
    main = sorted((g for g in groups if not g.convergence_of), key=lambda g: g.runs[0].d_mean)
    conv_rows = [row for base, tw in replicas.convergence_pairs(groups) for row in replicas.convergence(base, tw)]
    # a cell against its copy scaled in d: the dimensionless numbers must stay (the DEM is scale-free)
    conv_rows += [row for a, b in sizes.scaled_pairs(main) for row in replicas.convergence(a, b)
                  if row["quantity"] not in sizes.DIMENSIONAL]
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
