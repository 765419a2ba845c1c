"""Error against run time for the numerical stages: the STZ solver's work-precision, the DEM observables'
error against the cost of averaging, and the change of everything under a halved DEM timestep (no I/O)."""
from __future__ import annotations

import time

import numpy as np
import pandas as pd

import stz
from compare.runs import protocol


def window_scatter(x, n_windows: int) -> tuple[int, float]:
    """(L, relative error of an L-frame mean): the standard deviation of the means of n_windows independent
    consecutive windows of L = len(x) // n_windows frames, over |mean(x)|."""
    x = np.asarray(x, float)
    L = len(x) // n_windows
    if L < 1 or n_windows < 2:
        raise ValueError(f"{len(x)} samples cannot make {n_windows} windows")
    means = x[: L * n_windows].reshape(n_windows, L).mean(axis=1)
    return L, float(np.std(means, ddof=1) / abs(np.mean(x)))


def dem_error_cost(ra) -> pd.DataFrame:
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
        t = ra.torque[protocol.steady_mask(ra.torque["step"], ra.proto)]
        series["torque"] = (t["step"].to_numpy(), t["torque"].to_numpy())
    inner = ra.rings[(ra.rings["ring"] == 0) & protocol.steady_mask(ra.rings["step"], ra.proto)]
    series["omega ring 1"] = (inner["step"].to_numpy(), inner["omega"].to_numpy())
    for obs, (steps, x) in series.items():
        if len(x) < 4:
            continue
        dstep = np.median(np.diff(steps)) if len(steps) > 1 else 1
        for n_win in (16, 8, 4, 2):
            if len(x) < n_win:
                continue
            L, err = window_scatter(x, n_win)
            cost = L * dstep * n / gsps if gsps else float(L * dstep)
            rows.append({"run": ra.label, "observable": obs, "frames": L, "windows": n_win, "cost_s": cost,
                         "sem_rel": err})
    return pd.DataFrame(rows)


def solver_error_cost(rtols=(1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)) -> pd.DataFrame:
    """Work-precision of stz.solve on the paper's 1 mm case (prepared negative, reversed), in this run."""
    p = stz.Params(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)
    cell = stz.CouetteCell(r_in=0.102, r_out=0.146)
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
