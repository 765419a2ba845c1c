"""Work-precision benchmark of the STZ Couette solver against scipy's solve_ivp, per stress law and output
grid: the default call's achieved error and its speed-up over scipy's best setting at equal error.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_stz.py --out DIR [--quick] [--laws L] [--radii R]

Case (issue 20): the paper's 1 mm parameters (zeta 100, gamma 18000, lambda 0.04, mu/s_f 100), m0 = -1, one
drive segment Theta in [0, 1], 8 output angles from 0.005 to 1 rad (geometric), at 7 radii (equal steps) and
at 23 radii (every 2 mm) across the gap, for the stress laws "1/r" (eq. 15), "1/r2", a power law k = 3 and a
table (r^-6 sampled at 13 radii).  Error = max of (relative error in s_in, error in u relative to max_r |u| at
each tau, absolute error in m) -- the solver's own norm -- and the m error alone, against a converged
reference (stz.solve at rtol 1e-11 on Gauss-Lobatto panels of 8 nodes, 8x the automatic grid's base panels,
scipy's P at every node instead of the engine's P table; its own error, against 4x the panels, is printed).
Solvers, all timed in the same run (CPU time, best of repeats; the default call's repeats before and after
scipy's scan): stz.solve at default settings (rtol 1e-6,
automatic grid) and scipy's LSODA, BDF and Radau (dense analytic Jacobian) with a numpy right-hand side, each
at ITS OWN best grid: every (method, grid, rtol) of a scan over composite-Simpson grids (uniform, and zoned
with a node at the steady yield radius) and the automatic grid's Gauss-Lobatto rungs, rtol 1e-4 ... 1e-10
(LSODA on every grid; BDF and Radau, slower per step, on LSODA's two best grids).
"best scipy at equal error" is the fastest scan point whose error is at most the default call's.
Writes DIR/stz.json, DIR/stz.md, DIR/stz_work_precision.png.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import stz  # noqa: E402
import stz.solver as stz_solver  # noqa: E402
from stz import autogrid  # noqa: E402
from stz.rate import RateTable  # noqa: E402
from stz.steady import elastic_phi, stress_shape, wall_stiffness  # noqa: E402

BASE = dict(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
CELL = stz.CouetteCell(0.102, 0.146)
_TR = np.linspace(0.100, 0.148, 13)
LAWS = {"1/r": stz.Params(**BASE), "1/r2": stz.Params(**BASE, stress_law="1/r2"),
        "power k=3": stz.Params(**BASE, stress_law="power", k=3.0),
        "table r^-6": stz.Params(**BASE, stress_law="table", table_r=tuple(_TR), table_g=tuple((0.102 / _TR) ** 6))}
TAU = np.geomspace(0.005, 1.0, 8)
R7 = np.linspace(CELL.r_in, CELL.r_out, 7)
R23 = np.round(np.arange(0.102, 0.14601, 0.002), 6)
RADII = {"7 radii": R7, "23 radii": R23}
SEGMENTS = [1.0]
SCIPY_METHODS = ("LSODA", "BDF", "Radau")


def errors(sol, ref):
    es = float(np.max(np.abs(sol.s_in - ref.s_in)) / np.max(np.abs(ref.s_in)))
    scale = np.max(np.abs(ref.u), axis=1)
    ok = scale > 0
    eu = float(np.max(np.abs(sol.u - ref.u)[ok] / scale[ok, None]))
    em = float(np.max(np.abs(sol.m - ref.m)))
    return {"s_in": es, "u": eu, "m": em, "max": max(es, eu, em)}


def timed(fn, min_time=0.3, max_rep=20):
    """Best CPU time of repeated calls (at least two, more while the total stays under min_time)."""
    best, total, res = np.inf, 0.0, None
    for i in range(max_rep):
        t0 = time.process_time()
        res = fn()
        dt = time.process_time() - t0
        best = min(best, dt)
        total += dt
        if total > min_time and i >= 1:
            break
    return res, best


class Out:
    """Outputs in the layout of stz.Solution (s_in, m, u) for the error metric."""

    def __init__(self, s_in, m, u):
        self.s_in, self.m, self.u = s_in, m, u


_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np, stz
t1 = time.perf_counter()
stz.solve(stz.Params(), stz.CouetteCell(), -1.0, [0.5, -0.5], rtol=1e-3, n_intervals=32)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def first_call_times():
    """(import s, first solve s) in fresh processes: cold (empty numba cache: compiles) and warm (cache)."""
    root = Path(__file__).resolve().parents[1]
    res = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(root)}
        for label in ("cold", "warm"):
            out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True,
                                 check=True, cwd=root)
            t_imp, t_first = map(float, out.stdout.split())
            res[label] = {"import": t_imp, "first_solve": t_first}
    return res


def call_overhead():
    """Wall time of a solve that takes one step (a 1e-9 rad segment): the per-call Python + dispatch cost."""
    f = lambda: stz.solve(LAWS['1/r'], CELL, -1.0, [1e-9], tau=TAU * 1e-9, radii=R7, rtol=1e-3, n_intervals=32)  # noqa: E731
    f()
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(200):
            f()
        best = min(best, (time.perf_counter() - t0) / 200)
    return best


class TooMuchWork(Exception):
    pass


class CouetteRHS:
    """The Couette equations (eqs. 12, 15-20, generalised eq. 16) in numpy for solve_ivp: the state
    [s_in, eps_i, m_i] on the grid's nodes, f(y) and the dense analytic Jacobian."""

    def __init__(self, p, grid):
        self.p, self.grid, self.n = p, grid, grid.n
        self.g = stress_shape(grid.r, p, CELL)
        self.K = wall_stiffness(p, CELL)
        self.wr2K = 2.0 * self.K * grid.w / grid.r
        self.rate = RateTable(p.zeta, p.rate_form)
        self.gl = p.gamma * p.lam

    def f(self, t, y, d=1.0):
        n, g = self.n, self.g
        s = y[0] * g
        m = y[1 + n:]
        c = self.rate.value(np.abs(s)) if y[0] != 0 else np.zeros(n)
        fe = self.gl * c * (np.sign(y[0]) - m)
        return np.concatenate([[self.K * d - self.wr2K @ fe], fe, fe * (1.0 - s * m) / self.p.lam])

    def jac(self, t, y, d=1.0):
        n, g = self.n, self.g
        sg = np.sign(y[0])
        s = y[0] * g
        m = y[1 + n:]
        c, cp = self.rate.value_and_slope(np.abs(s)) if y[0] != 0 else (np.zeros(n), np.zeros(n))
        dm = sg - m
        jes = self.gl * cp * sg * dm * g
        jem = -self.gl * c
        fe = self.gl * c * dm
        J = np.zeros((2 * n + 1, 2 * n + 1))
        i = np.arange(n)
        J[0, 0] = -self.wr2K @ jes
        J[0, 1 + n:] = -self.wr2K * jem
        J[1 + i, 0] = jes
        J[1 + i, 1 + n + i] = jem
        J[1 + n + i, 0] = (jes * (1.0 - s * m) - fe * g * m) / self.p.lam
        J[1 + n + i, 1 + n + i] = (jem * (1.0 - s * m) - fe * s) / self.p.lam
        return J


def run_scipy(method, rtol, p, grid, radii, max_fev=60000):
    """solve_ivp on a given radial grid (stz.grid.RadialGrid) with the analytic dense Jacobian."""
    sysm = CouetteRHS(p, grid)
    n = grid.n
    y0 = np.zeros(2 * n + 1)
    y0[1 + n:] = -1.0
    atol = np.full(2 * n + 1, rtol)
    atol[1:1 + n] = rtol * (p.lam + 1.0 / p.mu_over_sf)
    count = [0]

    def f(t, y):
        count[0] += 1
        if count[0] > max_fev:
            raise TooMuchWork
        return sysm.f(t, y, 1.0)

    with np.errstate(all="ignore"):
        r = solve_ivp(f, (0.0, SEGMENTS[0]), y0, method=method, t_eval=TAU, rtol=rtol, atol=atol,
                      jac=lambda t, y: sysm.jac(t, y, 1.0))
    if not r.success:
        raise TooMuchWork
    bidx = np.searchsorted(grid.breaks, radii)
    idx, s_in = grid.break_index[bidx], r.y[0]
    phi = 2.0 * (r.y[1:1 + n].T / grid.r) @ grid.tail[bidx].T + elastic_phi(p, CELL, radii, s_in)
    return Out(s_in, r.y[1 + n:][idx].T, phi * radii), count[0]


def scipy_grids(p, radii, quick):
    """The grids scipy is scanned on: (label, stz.GridSpec) -- uniform and zoned Simpson, and the automatic
    grid's Gauss-Lobatto rungs."""
    zones = stz_solver._adaptive_zones(p, CELL, snap=False)
    r_f, width = autogrid._zones(p, CELL)
    n_min = 2 * (radii.size - 1)
    out = []
    for n in ([n_min, 4 * n_min] if quick else [max(16, n_min), 2 * n_min, 4 * n_min, 8 * n_min]):
        out.append((f"Simpson {n}", stz.GridSpec(n)))
        if n > n_min:
            out.append((f"Simpson {n} zoned", stz.GridSpec(n, *zones)))
    rungs = [(1, 4), (1, 6), (1, 8), (2, 7), (4, 7)] if not quick else [(1, 6), (2, 7)]
    if radii.size > 10:   # many output radii: the pieces are short, higher rungs only add nodes
        rungs = rungs[:4]
    for refine, q in rungs:
        out.append((f"Lobatto {q} x{refine}", stz.GridSpec(autogrid.N_BASE, r_f, width, order=q, refine=refine)))
    return out


def grid_of(p, radii, spec):
    return stz_solver._layout(stz_solver._law_only(p), CELL, tuple(radii.tolist()), spec)[0]


def reference(p, radii):
    r_f, width = autogrid._zones(p, CELL)
    stz_solver._USE_P_TABLE = False   # the reference uses scipy's P at every node
    try:
        ref = stz.solve(p, CELL, -1.0, SEGMENTS, TAU, radii, rtol=1e-11,
                        grid=stz.GridSpec(autogrid.N_BASE, r_f, width, order=8, refine=8))
        chk = stz.solve(p, CELL, -1.0, SEGMENTS, TAU, radii, rtol=1e-11,
                        grid=stz.GridSpec(autogrid.N_BASE, r_f, width, order=8, refine=2))
    finally:
        stz_solver._USE_P_TABLE = True
    return ref, errors(chk, ref)["max"]


def scan_scipy(p, radii, ref, e_goal, quick):
    """Every (method, grid, rtol) point: LSODA on every grid, then BDF and Radau on the two grids that were
    fastest for LSODA at the goal error (they are slower per step; this keeps the bench to minutes).  On each
    (method, grid) the rtol scan stops once the error is far below the goal or stops falling (then the grid's
    spatial error dominates)."""
    points, failures = [], []
    rtols = [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10]
    grids = scipy_grids(p, radii, quick)

    def scan(method, label, spec):
        grid = grid_of(p, radii, spec)
        last = np.inf
        for rtol in rtols:
            try:
                (o, nfev), t = timed(lambda m=method, r=rtol, g=grid: run_scipy(m, r, p, g, radii), min_time=0.3,
                                     max_rep=3)
            except TooMuchWork:
                failures.append({"solver": method, "rtol": rtol, "grid": label})
                return
            e = errors(o, ref)
            points.append({"solver": method, "rtol": rtol, "grid": label, "nodes": grid.n, "time": t, "err": e,
                           "nfev": nfev})
            print(f"    {method:5s} {label:22s} rtol {rtol:.0e} {t * 1e3:8.1f} ms  err {e['max']:.1e} "
                  f"(m {e['m']:.1e})", flush=True)
            if e["max"] < 0.1 * e_goal or e["max"] > 0.7 * last:
                return
            last = e["max"]

    for label, spec in grids:
        scan("LSODA", label, spec)
    if not quick:
        def best_time(label):
            ok = [q["time"] for q in points if q["grid"] == label and q["err"]["max"] <= e_goal]
            return min(ok) if ok else np.inf
        ranked = sorted(grids, key=lambda g: best_time(g[0]))[:2]
        for method in ("BDF", "Radau"):
            for label, spec in ranked:
                scan(method, label, spec)
    return points, failures


def best_at(points, err, key):
    ok = [q for q in points if q["err"][key] <= err]
    return min(ok, key=lambda q: q["time"]) if ok else None


def bench_case(law, p, radii_label, quick):
    radii = RADII[radii_label]
    print(f"[{law}, {radii_label}] reference ...", flush=True)
    ref, ref_err = reference(p, radii)
    print(f"  reference vs 1/4 of its panels: {ref_err:.1e}", flush=True)
    run = lambda: stz.solve(p, CELL, -1.0, SEGMENTS, tau=TAU, radii=radii)  # noqa: E731
    sol, t_def = timed(run, min_time=1.0, max_rep=30)
    e_def = errors(sol, ref)
    info = sol.info
    default = {"time": t_def, "err": e_def, "nodes": sol.n_grid, "order": info.get("order"), "steps": sol.n_steps,
               "err_space": info["err_space"], "err_time": info["err_time"], "rtol_met": info["rtol_met"],
               "err_over_rtol": e_def["max"] / 1e-6}
    print(f"  stz default: {t_def * 1e3:.2f} ms, error {e_def['max']:.2e} (m {e_def['m']:.2e}) = "
          f"{e_def['max'] / 1e-6:.2f} rtol, {sol.n_grid} nodes", flush=True)
    points, failures = scan_scipy(p, radii, ref, e_def["max"], quick)
    # the load of a shared machine changes within a case: time the default call again after the scan
    # (the minimum over both sets of repeats, as scipy's times are minima over repeats within the scan)
    t_def = default["time"] = min(t_def, timed(run, min_time=1.0, max_rep=30)[1])
    best = {k: best_at(points, e_def[k], k) for k in ("max", "m")}
    speedup = {k: (b["time"] / t_def if b else None) for k, b in best.items()}
    # the kernel alone: stz on scipy's best grid at its rtol, same run
    kern = None
    if best["max"]:
        spec = dict(scipy_grids(p, radii, quick))[best["max"]["grid"]]
        s2, t2 = timed(lambda: stz.solve(p, CELL, -1.0, SEGMENTS, tau=TAU, radii=radii, rtol=best["max"]["rtol"],
                                         grid=spec), min_time=0.5, max_rep=30)
        kern = {"time": t2, "err": errors(s2, ref), "grid": best["max"]["grid"], "rtol": best["max"]["rtol"],
                "nodes": s2.n_grid}
    print(f"  speed-up at equal error: {speedup}", flush=True)
    return {"law": law, "radii": radii_label, "reference_error": ref_err, "default": default, "scipy": points,
            "failures": failures, "best_scipy": best, "speedup": speedup, "stz_on_scipy_grid": kern}


def fit_grade():
    """The fit's held grid (stz.choose_grid at rtol 1e-3, 7 radii) and the time of a solve on it."""
    p = LAWS["1/r"]
    spec, err = stz.choose_grid(p, CELL, -1.0, SEGMENTS, TAU, R7, rtol=1e-3)
    ref, _ = reference(p, R7)
    s, t = timed(lambda: stz.solve(p, CELL, -1.0, SEGMENTS, tau=TAU, radii=R7, rtol=1e-3, grid=spec),
                 min_time=1.0, max_rep=500)
    return {"time": t, "err": errors(s, ref), "nodes": s.n_grid, "order": spec.order, "err_space_estimate": err}


def laws_section(results):
    """stz.json's "laws" {law: {"radii", "points"}}, read by the report's Fig. 5(a) (compare.report.figure_data.
    scipy_best; solvers named "stz..." are ours): per law the 23-radii case (the issue's), else the first run."""
    out = {}
    for r in sorted(results, key=lambda r: r["radii"] != "23 radii"):
        d, k = r["default"], r["stz_on_scipy_grid"]
        pts = [{**q, "n_intervals": q["nodes"] - 1} for q in r["scipy"]] + [
            {"solver": "stz default", "rtol": 1e-6, "n_intervals": d["nodes"] - 1, "time": d["time"], "err": d["err"]}]
        if k:
            pts.append({"solver": "stz on scipy's best grid", "rtol": k["rtol"], "n_intervals": k["nodes"] - 1,
                        "time": k["time"], "err": k["err"]})
        out.setdefault(r["law"], {"radii": r["radii"], "points": pts})
    return out


def fmt_pt(b):
    if b is None:
        return "not reached"
    return f"{b['solver']} {b['grid']} rtol {b['rtol']:.0e}: {b['time'] * 1e3:.1f} ms (err {b['err']['max']:.1e})"


def report(results, fit, first, overhead, wall):
    lines = ["# STZ Couette solver: the default call against scipy's best setting", "",
             "Case: paper's 1 mm parameters, m0 = -1, Theta in [0, 1], 8 output angles 0.005-1 rad, 7 or 23 "
             "output radii. Error = max(rel. s_in, u rel. to max_r|u|, abs. m) against a converged reference; "
             "'m err' the m part alone. CPU time, one thread, all solvers in this run (shared machine: absolute "
             "times are noisy, ratios less so). scipy: LSODA/BDF/Radau with analytic Jacobian, each at its own "
             "best grid (Simpson uniform/zoned and the automatic grid's Lobatto rungs) and rtol.", "",
             "| law | radii | stz default ms | error / rtol | m err | nodes (order) | best scipy at <= that error "
             "| speed-up | speed-up (m err) |", "|---|---|---|---|---|---|---|---|---|"]
    goals = []
    for r in results:
        d, b, sp = r["default"], r["best_scipy"], r["speedup"]
        f = lambda x: f"{x:.1f}x" if x else "n/a"  # noqa: E731
        lines.append(f"| {r['law']} | {r['radii']} | {d['time'] * 1e3:.2f} | {d['err_over_rtol']:.2f} | "
                     f"{d['err']['m']:.1e} | {d['nodes']} ({d['order']}) | {fmt_pt(b['max'])} | {f(sp['max'])} | "
                     f"{f(sp['m'])} |")
        ok = d["err"]["max"] <= 1e-6 and sp["max"] and sp["max"] >= 10
        goals.append(f"- {r['law']}, {r['radii']}: error {d['err']['max']:.1e} (m {d['err']['m']:.1e}), "
                     f"{f(sp['max'])} faster than scipy's best at that error: goal (<= 1e-6, >= 10x) "
                     f"{'met' if ok else 'NOT met'}.")
    lines += ["", "## Goals", ""] + goals
    lines += ["", f"- fit-grade solve (rtol 1e-3, the grid of `stz.choose_grid` held, {fit['nodes']} nodes, order "
              f"{fit['order']}): **{fit['time'] * 1e3:.2f} ms** (goal <= 0.5 ms: "
              f"{'met' if fit['time'] <= 5e-4 else 'NOT met'}), error {fit['err']['max']:.1e}.",
              f"- once per process: cold compile import {first['cold']['import']:.2f} s + first solve "
              f"{first['cold']['first_solve']:.2f} s; warm cache import {first['warm']['import']:.2f} s + first "
              f"solve {first['warm']['first_solve']:.2f} s.",
              f"- per-call overhead of `stz.solve` (one-step solve, wall time): {overhead * 1e6:.0f} us."]
    for r in results:
        d = r["default"]
        lines += ["", f"## {r['law']}, {r['radii']}", "",
                  f"Reference error (vs 1/4 of its panels): {r['reference_error']:.1e}. Default: "
                  f"{d['time'] * 1e3:.2f} ms, {d['steps']} steps, estimated space {d['err_space']:.1e}, time "
                  f"{d['err_time']:.1e}, rtol met {d['rtol_met']}; on scipy's best grid and rtol stz takes "
                  + (f"{r['stz_on_scipy_grid']['time'] * 1e3:.2f} ms." if r["stz_on_scipy_grid"] else "n/a."), "",
                  "| solver | grid | nodes | rtol | CPU ms | err max | err m |", "|---|---|---|---|---|---|---|"]
        for q in sorted(r["scipy"], key=lambda q: (q["solver"], q["nodes"], -q["rtol"])):
            lines.append(f"| {q['solver']} | {q['grid']} | {q['nodes']} | {q['rtol']:.0e} | {q['time'] * 1e3:.1f} | "
                         f"{q['err']['max']:.1e} | {q['err']['m']:.1e} |")
        for fl in r["failures"]:
            lines.append(f"| {fl['solver']} | {fl['grid']} | | {fl['rtol']:.0e} | gave up | | |")
    lines += ["", f"Benchmark wall time {wall:.0f} s."]
    return "\n".join(lines) + "\n"


def figure(results, out):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        print(f"figure not written: {exc}", file=sys.stderr)
        return
    fig, axes = plt.subplots(2, 4, figsize=(16, 7.5), sharex=True, sharey=True)
    for ax, r in zip(axes.T.flat, results):
        for method in SCIPY_METHODS:
            pts = [q for q in r["scipy"] if q["solver"] == method]
            ax.scatter([q["time"] for q in pts], [q["err"]["max"] for q in pts], s=10, alpha=0.5, label=method)
        d = r["default"]
        ax.scatter([d["time"]], [d["err"]["max"]], marker="*", s=150, color="k", label="stz default", zorder=5)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.axhline(1e-6, color="0.6", lw=0.8, ls="--")
        ax.set_title(f"{r['law']}, {r['radii']}", fontsize=9)
        ax.legend(fontsize=6)
    for ax in axes[1]:
        ax.set_xlabel("CPU time per solve (s)")
    for ax in axes[:, 0]:
        ax.set_ylabel("max error")
    fig.tight_layout()
    fig.savefig(out / "stz_work_precision.png", dpi=100)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--quick", action="store_true", help="fewer settings (for a smoke run)")
    ap.add_argument("--laws", default=",".join(LAWS), help="comma-separated stress laws (default: all)")
    ap.add_argument("--radii", default=",".join(RADII), help="comma-separated output grids (default: all)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.time()
    print("numba compile / first call ...", flush=True)
    first = first_call_times()
    stz.solve(LAWS["1/r"], CELL, -1.0, SEGMENTS, TAU, R7, rtol=1e-3)   # load the kernels before any timing
    overhead = call_overhead()
    results = [bench_case(law, LAWS[law], rl, args.quick) for law in args.laws.split(",")
               for rl in args.radii.split(",")]
    fit = fit_grade()
    (out / "stz.md").write_text(report(results, fit, first, overhead, time.time() - t_start))
    (out / "stz.json").write_text(json.dumps({
        "case": {"params": {law: dict(p.__dict__) for law, p in LAWS.items()}, "cell": CELL.__dict__,
                 "segments": SEGMENTS, "tau": TAU.tolist(), "radii": {k: v.tolist() for k, v in RADII.items()}},
        "results": results, "laws": laws_section(results), "fit_grade": fit, "first_call": first,
        "call_overhead": overhead}, indent=1, default=lambda o: float(o) if np.isscalar(o) else str(o)))
    figure(results, out)
    print(f"wrote {out}/stz.md, stz.json, stz_work_precision.png ({time.time() - t_start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
