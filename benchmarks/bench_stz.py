"""Work-precision benchmark of the STZ Couette solver against scipy's solve_ivp, plus grid convergence.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_stz.py --out DIR [--quick]

Case: the paper's 1 mm parameters (zeta 100, gamma 18000, lambda 0.04, mu/s_f 100, 1/r law), m0 = -1,
one drive segment Theta in [0, 1], output at 101 tau and 7 radii.  Error = max of (relative error in s_in,
error in u relative to max_r |u| at each tau, absolute error in m) against a converged reference (stz.solve,
rtol 1e-10, 512 Simpson intervals, scipy's P at every node instead of the engine's P table; its own error is
estimated against 256 intervals and printed).
Solvers: stz.solve with engine="numba" (the default) and engine="numpy" (the reference path), scipy's RK45,
DOP853, Radau, BDF, LSODA.  CPU time (time.process_time, best of several repeats for fast runs) in the same
run for every solver; the numba engine's compile time (cold, in a fresh process with an empty cache) and its
first-call time with a warm on-disk cache are measured once, separately.
Writes DIR/stz.json, DIR/stz.md, DIR/stz_work_precision.png, DIR/stz_grid_convergence.png.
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
from stz.couette import CouetteSystem  # noqa: E402
from stz.grid import make_grid  # noqa: E402
from stz.model import elastic_phi  # noqa: E402

P = stz.Params(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
CELL = stz.Cell(0.102, 0.146)
TAU = np.linspace(0.0, 1.0, 101)
RADII = np.linspace(CELL.r_in, CELL.r_out, 7)
SEGMENTS = [1.0]


class Out:
    """Outputs in the layout of stz.Solution (s_in, m, u) for the error metric."""

    def __init__(self, s_in, m, u):
        self.s_in, self.m, self.u = s_in, m, u


def errors(sol, ref):
    es = float(np.max(np.abs(sol.s_in - ref.s_in)) / np.max(np.abs(ref.s_in)))
    scale = np.max(np.abs(ref.u), axis=1)
    ok = scale > 0
    eu = float(np.max(np.abs(sol.u - ref.u)[ok] / scale[ok, None]))
    em = float(np.max(np.abs(sol.m - ref.m)))
    return {"s_in": es, "u": eu, "m": em, "max": max(es, eu, em)}


def timed(fn, min_time=0.3, max_rep=20):
    """Best CPU time of repeated calls (at least one, more while the total stays under min_time)."""
    best = np.inf
    total = 0.0
    res = None
    for _ in range(max_rep):
        t0 = time.process_time()
        res = fn()
        dt = time.process_time() - t0
        best = min(best, dt)
        total += dt
        if total > min_time:
            break
    return res, best


def run_stz(rtol, n_int, engine="numba"):
    return stz.solve(P, CELL, -1.0, SEGMENTS, tau=TAU, radii=RADII, rtol=rtol, n_intervals=n_int, engine=engine)


STZ_NUMBA = "stz numba (RODAS4)"
STZ_NUMPY = "stz numpy (RODAS4)"
OURS = (STZ_NUMBA, STZ_NUMPY)

_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np, stz
t1 = time.perf_counter()
stz.solve(stz.Params(), stz.Cell(), -1.0, [0.5, -0.5], rtol=1e-3)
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
    f = lambda: stz.solve(P, CELL, -1.0, [1e-9], tau=TAU * 1e-9, radii=RADII, rtol=1e-3)  # noqa: E731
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


def run_scipy(method, rtol, n_int, max_fev=60000):
    """solve_ivp on the same Simpson grid and equations (analytic dense Jacobian for implicit methods)."""
    grid = make_grid(CELL.r_in, CELL.r_out, RADII, n_int)
    sysm = CouetteSystem(P, CELL, grid)
    n = grid.n
    y0 = np.zeros(2 * n + 1)
    y0[1 + n:] = -1.0
    atol = np.empty(2 * n + 1)
    atol[0] = rtol
    atol[1:1 + n] = rtol * (P.lam + 1.0 / P.mu_over_sf)
    atol[1 + n:] = rtol
    count = [0]

    def f(t, y):
        count[0] += 1
        if count[0] > max_fev:
            raise TooMuchWork
        return sysm.f(t, y, 1.0)

    kw = {}
    if method in ("Radau", "BDF", "LSODA"):
        kw["jac"] = lambda t, y: sysm.jac_dense(t, y, 1.0)
    with np.errstate(all="ignore"):  # explicit methods overflow in rejected trial stages
        r = solve_ivp(f, (0.0, SEGMENTS[0]), y0, method=method, t_eval=TAU, rtol=rtol, atol=atol, **kw)
    if not r.success:
        raise TooMuchWork
    idx = grid.break_index[np.searchsorted(grid.breaks, RADII)]
    bidx = np.searchsorted(grid.breaks, RADII)
    s_in = r.y[0]
    eps_grid = r.y[1:1 + n].T
    m = r.y[1 + n:][idx].T
    phi = 2.0 * (eps_grid / grid.r) @ grid.tail[bidx].T + elastic_phi(P, CELL, RADII, s_in)
    return Out(s_in, m, phi * RADII), count[0]


def pareto(points):
    """Lower-left frontier of (time, error) points."""
    pts = sorted(points, key=lambda p: p["time"])
    front, best = [], np.inf
    for p in pts:
        if p["err"]["max"] < best:
            front.append(p)
            best = p["err"]["max"]
    return front


def fastest_at(points, target):
    ok = [p for p in points if p["err"]["max"] <= target]
    return min(ok, key=lambda p: p["time"]) if ok else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--quick", action="store_true", help="fewer settings (for a smoke run)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.time()

    print("numba compile / first call ...", flush=True)
    first = first_call_times()
    print(f"  cold: import {first['cold']['import']:.2f} s, first solve {first['cold']['first_solve']:.2f} s; "
          f"warm: import {first['warm']['import']:.2f} s, first solve {first['warm']['first_solve']:.2f} s",
          flush=True)
    run_stz(1e-3, None)  # compile/load in this process before any timing
    overhead = call_overhead()
    print(f"  per-call overhead (one-step solve): {overhead * 1e6:.0f} us", flush=True)

    print("reference ...", flush=True)
    import stz.solver as stz_solver
    stz_solver._USE_P_TABLE = False   # the reference uses scipy's P at every node
    ref = run_stz(1e-10, 512)
    ref_check = run_stz(1e-10, 256)
    stz_solver._USE_P_TABLE = True
    ref_err = errors(ref_check, ref)
    print(f"  reference vs 256 intervals: {ref_err['max']:.2e}", flush=True)

    # -- grid convergence (time-converged) ---------------------------------------------------------
    grid_rows = []
    for n_int in ([16, 32, 64, 128] if args.quick else [8, 16, 32, 64, 96, 128, 256]):
        s = run_stz(1e-10, n_int)
        e = errors(s, ref)
        grid_rows.append({"n_intervals": n_int, "n_nodes": s.n_grid, "err": e})
        print(f"  grid {n_int:4d}: {e['max']:.2e}", flush=True)

    # -- work-precision ------------------------------------------------------------------------------
    points = []
    rtols_stz = [1e-2, 3e-3, 1e-3, 1e-4, 1e-5, 3e-6, 1e-6, 1e-7, 1e-8]
    grids_stz = [None, 16, 24, 32, 48, 64, 80, 96, 128]
    if args.quick:
        rtols_stz, grids_stz = [1e-3, 1e-6], [None, 64]
    for engine, label in (("numba", STZ_NUMBA), ("numpy", STZ_NUMPY)):
        for n_int in grids_stz:
            for rtol in rtols_stz:
                s, t = timed(lambda rtol=rtol, n_int=n_int, engine=engine: run_stz(rtol, n_int, engine),
                             min_time=0.4 if engine == "numba" else 0.2, max_rep=400)
                e = errors(s, ref)
                points.append({"solver": label, "rtol": rtol, "n_intervals": s.info["n_intervals"],
                               "grid": "default" if n_int is None else n_int, "time": t, "err": e,
                               "steps": s.n_steps})
                print(f"  stz {engine} n={s.info['n_intervals']:4d} rtol={rtol:.0e}  {t * 1e3:8.2f} ms  "
                      f"err {e['max']:.2e}", flush=True)

    scipy_plan = {
        "LSODA": ([1e-3, 3e-4, 1e-4, 1e-5, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8], [16, 24, 32, 48, 64, 80, 88, 128]),
        "BDF": ([1e-4, 1e-5, 1e-6, 1e-7, 1e-8], [32, 64, 88, 128]),
        "Radau": ([1e-4, 1e-5, 1e-6, 1e-7], [32, 64, 88, 128]),
        "RK45": ([1e-4, 1e-6], [32, 88]),
        "DOP853": ([1e-4, 1e-6, 1e-8], [32, 88]),
    }
    if args.quick:
        scipy_plan = {"LSODA": ([1e-6, 1e-7], [88]), "Radau": ([1e-6], [88]), "BDF": ([1e-7], [88]),
                      "RK45": ([1e-4], [32]), "DOP853": ([1e-6], [32])}
    failures = []
    for method, (rtols, grids) in scipy_plan.items():
        for n_int in grids:
            for rtol in rtols:
                try:
                    (o, nfev), t = timed(lambda m=method, r=rtol, k=n_int: run_scipy(m, r, k), min_time=0.5, max_rep=5)
                except TooMuchWork:
                    failures.append({"solver": method, "rtol": rtol, "n_intervals": n_int})
                    print(f"  {method:6s} n={n_int:4d} rtol={rtol:.0e}  gave up (> 60000 f-evals or failed)",
                          flush=True)
                    continue
                e = errors(o, ref)
                points.append({"solver": method, "rtol": rtol, "n_intervals": n_int, "grid": n_int,
                               "time": t, "err": e, "nfev": nfev})
                print(f"  {method:6s} n={n_int:4d} rtol={rtol:.0e}  {t * 1e3:8.2f} ms  err {e['max']:.2e}",
                      flush=True)

    # -- fit-grade timing ----------------------------------------------------------------------------
    # as in a fit, where zeta changes on every call and the numba engine's P table is rebuilt (lazily)
    zcount = [0]

    def fresh_zeta():
        zcount[0] += 1
        p = stz.Params(zeta=P.zeta * (1.0 + 1e-9 * zcount[0]), gamma=P.gamma, lam=P.lam, mu_over_sf=P.mu_over_sf)
        return stz.solve(p, CELL, -1.0, SEGMENTS, tau=TAU, radii=RADII, rtol=1e-3)

    _, t_fresh = timed(fresh_zeta, min_time=1.0, max_rep=500)
    fit = {}
    for engine in ("numba", "numpy"):
        s, t_fit = timed(lambda engine=engine: run_stz(1e-3, None, engine), min_time=1.0, max_rep=500)
        fit[engine] = {"rtol": 1e-3, "time": t_fit, "err": errors(s, ref), "n_intervals": s.info["n_intervals"],
                       "steps": s.n_steps}

    # -- summary ---------------------------------------------------------------------------------------
    solvers = sorted({p["solver"] for p in points}, key=lambda x: (x not in OURS, OURS.index(x) if x in OURS else 0, x))
    targets = [1e-3, 1e-6]
    summary = {}
    for target in targets:
        row = {}
        for sv in solvers:
            best = fastest_at([p for p in points if p["solver"] == sv], target)
            row[sv] = best
        summary[target] = row

    def fmt_best(b):
        if b is None:
            return "not reached"
        ms = b["time"] * 1e3
        return (f"{ms:.{2 if ms < 10 else 1}f} ms (n={b['n_intervals']}, rtol={b['rtol']:.0e}, "
                f"err {b['err']['max']:.1e})")

    lines = ["# STZ Couette solver: work-precision", "",
             "Case: paper's 1 mm parameters, m0 = -1, Theta in [0, 1], 101 output tau, 7 radii. "
             "Error = max(rel. s_in, u rel. to max_r|u|, abs. m) vs. reference "
             f"(stz rtol 1e-10, 512 intervals; its own error ~{ref_err['max']:.0e}). CPU time, one thread, "
             "same run for all solvers (shared 2-core machine: absolute times are noisy, ratios less so). "
             "All solvers integrate the same equations on the same Simpson grids with the same right-hand side "
             "(stz.couette.CouetteSystem.f) and, for the implicit scipy methods, the analytic Jacobian.", ""]
    lines += ["## Fastest setting reaching a target error", "",
              "| solver | error <= 1e-3 | error <= 1e-6 |", "|---|---|---|"]
    for sv in solvers:
        lines.append(f"| {sv} | {fmt_best(summary[1e-3][sv])} | {fmt_best(summary[1e-6][sv])} |")
    lines.append("")
    ratio = {}
    for target in targets:
        others = [b for k, b in summary[target].items() if k not in OURS and b is not None]
        best_scipy = min(others, key=lambda b: b["time"]) if others else None
        ratio[target] = {"scipy": best_scipy and {k: best_scipy[k] for k in ("solver", "rtol", "n_intervals", "time")}}
        for label in OURS:
            ours = summary[target].get(label)
            if ours and best_scipy:
                ratio[target][label] = best_scipy["time"] / ours["time"]
        if best_scipy and summary[target].get(STZ_NUMBA):
            lines.append(f"- error <= {target:.0e}: the numba engine is **{ratio[target][STZ_NUMBA]:.1f}x** faster "
                         f"than the best scipy setting ({best_scipy['solver']}, n={best_scipy['n_intervals']}, "
                         f"rtol={best_scipy['rtol']:.0e}, {best_scipy['time'] * 1e3:.1f} ms); the numpy engine "
                         f"{ratio[target].get(STZ_NUMPY, float('nan')):.1f}x.")
    for engine in ("numba", "numpy"):
        fe = fit[engine]
        lines.append(f"- fit-grade solve, {engine} engine (rtol 1e-3, default grid n={fe['n_intervals']}): "
                     f"**{fe['time'] * 1e3:.2f} ms**, error {fe['err']['max']:.1e} ({fe['steps']} steps).")
    lines.append(f"- fit-grade solve, numba engine, with a new zeta on every call (its P table rebuilt, as in a fit "
                 f"over zeta): **{t_fresh * 1e3:.2f} ms**.")
    lines.append(f"- numba engine, once per process: cold compile (empty cache) import "
                 f"{first['cold']['import']:.2f} s + first solve {first['cold']['first_solve']:.2f} s; with the "
                 f"on-disk cache import {first['warm']['import']:.2f} s + first solve "
                 f"{first['warm']['first_solve']:.2f} s (wall time, fresh processes).")
    lines.append(f"- per-call overhead of `stz.solve` (a one-step solve, wall time): {overhead * 1e6:.0f} us.")
    lines += ["", "## All runs", "", "| solver | n_intervals | rtol | CPU ms | err s_in | err u | err m | err max |",
              "|---|---|---|---|---|---|---|---|"]
    for p in sorted(points, key=lambda p: (solvers.index(p["solver"]), p["n_intervals"], -p["rtol"])):
        e = p["err"]
        nlab = f"{p['n_intervals']} (default)" if p.get("grid") == "default" else f"{p['n_intervals']}"
        lines.append(f"| {p['solver']} | {nlab} | {p['rtol']:.0e} | {p['time'] * 1e3:.2f} | "
                     f"{e['s_in']:.1e} | {e['u']:.1e} | {e['m']:.1e} | {e['max']:.1e} |")
    for fl in failures:
        lines.append(f"| {fl['solver']} | {fl['n_intervals']} | {fl['rtol']:.0e} | gave up | | | | |")
    lines += ["", "## Grid convergence (rtol 1e-10)", "", "| n_intervals | nodes | err s_in | err u | err m |",
              "|---|---|---|---|---|"]
    for g in grid_rows:
        e = g["err"]
        lines.append(f"| {g['n_intervals']} | {g['n_nodes']} | {e['s_in']:.1e} | {e['u']:.1e} | {e['m']:.1e} |")
    lines += ["", f"Benchmark wall time {time.time() - t_start:.0f} s."]
    (out / "stz.md").write_text("\n".join(lines) + "\n")

    (out / "stz.json").write_text(json.dumps({
        "case": {"params": P.__dict__, "cell": CELL.__dict__, "segments": SEGMENTS, "n_tau": TAU.size,
                 "radii": RADII.tolist()},
        "reference_error": ref_err, "grid_convergence": grid_rows, "points": points, "failures": failures,
        "fastest": {str(k): {sv: b for sv, b in v.items()} for k, v in summary.items()},
        "speedup_vs_best_scipy": {str(k): v for k, v in ratio.items()}, "fit_grade": fit,
        "first_call": first, "call_overhead": overhead, "fit_grade_fresh_zeta": t_fresh,
    }, indent=1, default=float))

    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7.5, 5.5))
        colors = dict(zip(solvers, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 3))
        for sv in solvers:
            pts = [p for p in points if p["solver"] == sv]
            ax.scatter([p["time"] for p in pts], [p["err"]["max"] for p in pts], s=12, alpha=0.35,
                       color=colors[sv])
            fr = pareto(pts)
            ax.plot([p["time"] for p in fr], [p["err"]["max"] for p in fr], "-o", ms=4, color=colors[sv],
                    label=sv)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("CPU time per solve (s)")
        ax.set_ylabel("max error (s_in rel., u rel., m abs.)")
        ax.axhline(1e-6, color="0.6", lw=0.8, ls="--")
        ax.axhline(1e-3, color="0.6", lw=0.8, ls=":")
        ax.set_title("STZ Couette cell, paper 1 mm case, Theta in [0, 1]\n(lines: best over grid and tolerance)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "stz_work_precision.png", dpi=120)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(5.5, 4))
        ns = [g["n_intervals"] for g in grid_rows]
        for key in ("s_in", "u", "m"):
            ax.loglog(ns, [g["err"][key] for g in grid_rows], "-o", ms=4, label=key)
        ax.loglog(ns, [grid_rows[0]["err"]["u"] * (ns[0] / n) ** 4 for n in ns], "k--", lw=0.8, label="h^4")
        ax.set_xlabel("Simpson intervals across the gap")
        ax.set_ylabel("error vs. 512 intervals")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "stz_grid_convergence.png", dpi=120)
        plt.close(fig)
    except Exception as exc:  # the numbers are written; a missing figure is reported, not fatal
        print(f"figure not written: {exc}", file=sys.stderr)
    print(f"wrote {out}/stz.md, stz.json, stz_work_precision.png ({time.time() - t_start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
