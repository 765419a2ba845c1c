"""Steady NGF solvers: finite differences (ngf's default) against scipy's solve_bvp, at matched accuracy.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/bench_ngf.py --out DIR

Case: the default small cell (mobile region 13-27 mm, d = 1 mm, rho 2500 kg/m^3, p = 40 Pa), HK13's
glass-bead parameters, tau_in = 0.5 p (creep over five decades), both forms; solve_bvp's g is sampled on 3201
nodes for the omega quadrature.  Error = max over 7 equal rings of |ln(omega_ring / omega_ref)| against finite
differences on 25601 nodes (second order: its own error is below 1e-7).  CPU time (time.process_time, best of
repeats) in the same run for every setting; the ratio column is solve_bvp's time at tol 1e-6 over each
setting's.  Also the time of one NGF fit (3 free parameters).
Writes DIR/ngf.json and DIR/ngf.md.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import ngf  # noqa: E402
from compare.models.ngf_fit import fit_ngf, predict_steady  # noqa: E402

PRM = ngf.Params(d=1e-3, rho=2500.0)
CELL = ngf.Cell(0.013, 0.027)
P = 40.0
TAU_IN = 0.5 * P
EDGES = np.linspace(CELL.r_in, CELL.r_out, 8)


def cpu(fn, min_time=0.2):
    best, total, out = float("inf"), 0.0, None
    while total < min_time or best == float("inf"):
        t = time.process_time()
        out = fn()
        dt = time.process_time() - t
        best, total = min(best, dt), total + dt
    return best, out


def rings(prof):
    return prof.omega_rings(EDGES[:-1], EDGES[1:])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", required=True)
    out = Path(ap.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for form in ("linear", "kh15"):
        ref = rings(ngf.solve_steady(PRM, CELL, P, tau_in=TAU_IN, n=25601, form=form))
        settings = [("bvp", {"solver": "bvp", "tol": tol, "n": 3201}) for tol in (1e-4, 1e-6)]
        settings += [("fd", {"solver": "fd", "n": n}) for n in (101, 201, 401, 801, 1601)]
        base = None
        for name, kw in settings:
            t, prof = cpu(lambda kw=kw, form=form: ngf.solve_steady(PRM, CELL, P, tau_in=TAU_IN, form=form, **kw))
            err = float(np.max(np.abs(np.log(rings(prof) / ref))))
            if name == "bvp" and kw["tol"] == 1e-6:
                base = t
            rows.append({"form": form, "solver": name, "setting": {k: v for k, v in kw.items() if k != "solver"},
                         "cpu_s": t, "error": err})
        for r in rows:
            if r["form"] == form:
                r["speedup_vs_bvp_1e-6"] = base / r["cpu_s"]
    true = {"mu_s": 0.3819, "b": 0.9377, "A": 0.48}
    om, _ = predict_steady(true, CELL, PRM.d, PRM.rho, P, tau_in=TAU_IN, r_lo=EDGES[:-1], r_hi=EDGES[1:])
    rm = 0.5 * (EDGES[1:] + EDGES[:-1])
    t_fit, fit = cpu(lambda: fit_ngf(rm, om, 0.03 * om, TAU_IN, P, CELL.r_in, CELL.r_out, PRM.d, PRM.rho,
                                     r_lo=EDGES[:-1], r_hi=EDGES[1:]), min_time=0.0)
    result = {"case": {"r_in": CELL.r_in, "r_out": CELL.r_out, "p": P, "tau_in": TAU_IN, "d": PRM.d},
              "steady": rows, "fit": {"cpu_s": t_fit, "nfev": fit.nfev}}
    (out / "ngf.json").write_text(json.dumps(result, indent=1))
    lines = ["| form | solver | setting | CPU (ms) | max ring error in ln omega | speed-up vs solve_bvp tol 1e-6 |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['form']} | {r['solver']} | {r['setting']} | {1e3 * r['cpu_s']:.3g} | {r['error']:.2g} | "
                     f"{r['speedup_vs_bvp_1e-6']:.3g} |")
    lines.append(f"\nOne NGF fit (mu_s, b, A free, 7 rings, fd n=401): {t_fit:.3g} s CPU, {fit.nfev} profiles.")
    (out / "ngf.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
