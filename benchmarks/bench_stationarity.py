"""How often the stationarity tests call a stationary preparation drifting, and how often they see a drift.

Synthetic preparations with a known truth: 3 replicas x 6 rings x (omega, a_rt), every series AR(1) with lag-1
correlation phi per frame (30 frames per quarter, as the default scene's 0.1 d frames in its 3 d quarters),
stationary or with a step of `drift` noise sds in the fourth quarter of every replica. For each case the
family-wise rejection rate of the within-run test (per replica) and of the test over replicas (per set), from
`n_sim` repetitions with a fixed seed. The default scene's fabric has phi about 0.6-0.85 at 0.1 d frames.

Writes stationarity.json and stationarity.md under --out.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from compare.stats.stationarity import ensemble_stationarity, stationarity  # noqa: E402

OMEGA_WALL = -0.1
N_RINGS, FRAMES_PER_QUARTER, N_REP = 6, 30, 3


def ar1(rng, phi: float, shape: tuple[int, int]) -> np.ndarray:
    """Unit-variance AR(1) rows (stationary from the first frame)."""
    x = np.empty(shape)
    x[:, 0] = rng.standard_normal(shape[0])
    e = rng.standard_normal(shape) * np.sqrt(1 - phi ** 2)
    for i in range(1, shape[1]):
        x[:, i] = phi * x[:, i - 1] + e[:, i]
    return x


def replica(rng, phi: float, drift: float):
    """(rings, fabric, end step) of one synthetic preparation; `drift` noise sds added in quarter 4."""
    n = 4 * FRAMES_PER_QUARTER
    steps = np.arange(n) * 10 + 5
    step_in_q4 = (np.arange(n) >= 3 * FRAMES_PER_QUARTER).astype(float)
    ring = np.repeat(np.arange(N_RINGS), n)
    om = (0.5 / (ring + 1) + 0.01 * (ar1(rng, phi, (N_RINGS, n)) + drift * step_in_q4).ravel()) * OMEGA_WALL
    art = -0.03 + 0.003 * (ar1(rng, phi, (N_RINGS, n)) + drift * step_in_q4).ravel()
    step = np.tile(steps, N_RINGS)
    rings = pd.DataFrame({"step": step, "ring": ring, "r_mid": 0.02 + 1e-3 * ring, "omega": om})
    fabric = pd.DataFrame({"step": step, "ring": ring, "a_rt": art})
    return rings, fabric, int(steps[-1] + 5)


def rates(phi: float, drift: float, n_sim: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    per = ens = 0
    for _ in range(n_sim):
        tables = []
        for _k in range(N_REP):
            rings, fabric, end = replica(rng, phi, drift)
            table, verdict = stationarity(rings, fabric, 0, end, OMEGA_WALL)
            tables.append(table)
            per += not verdict["stationary"]
        ens += not ensemble_stationarity(tables)[1]["stationary"]
    return {"phi": phi, "drift_sd": drift, "n_sim": n_sim, "within_run": per / (N_REP * n_sim),
            "over_replicas": ens / n_sim}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/bench")
    ap.add_argument("--n-sim", type=int, default=200)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = [(phi, 0.0) for phi in (0.0, 0.6, 0.87, 0.95)] + [(0.6, d) for d in (0.3, 0.6)] + \
            [(0.87, d) for d in (0.3, 0.6)]
    rows = []
    for k, (phi, drift) in enumerate(cases):
        rows.append(rates(phi, drift, args.n_sim, seed=k))
        r = rows[-1]
        print(f"phi {phi:4.2f} drift {drift:3.1f} sd: within-run {r['within_run']:.3f}, "
              f"over replicas {r['over_replicas']:.3f}", flush=True)
    (out / "stationarity.json").write_text(json.dumps(rows, indent=1) + "\n")
    md = ["### Stationarity tests on synthetic preparations", "",
          f"{N_REP} replicas x {N_RINGS} rings x (omega, a_rt), AR(1) series, {FRAMES_PER_QUARTER} frames per "
          f"quarter, {args.n_sim} sets per row; rejection rate of the verdict (Holm at alpha = 0.05 in each of "
          "its two families, rings and profile). Drift 0: the false-alarm rate (at most about 0.10 by design); "
          "drift > 0: a step of that many noise sds in quarter 4 of every series (the power).", "",
          "| lag-1 correlation | drift (noise sd) | within-run test (per replica) | test over replicas (per set) |",
          "|---|---|---|---|"]
    md += [f"| {r['phi']:.2f} | {r['drift_sd']:.1f} | {r['within_run']:.3f} | {r['over_replicas']:.3f} |"
           for r in rows]
    (out / "stationarity.md").write_text("\n".join(md) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
