"""Does the stationarity test see a real transient? The test over replicas on preparations cut short.

    python scripts/stationarity_power.py [--set default] [--runs runs] [--prepare-d 1 2 4 8]

For each length L (d of wall travel from the start of the preparation) the replicas' preparations are treated
as if they had ended at L, and both tests run on that window: the within-run test per replica and the test
over replicas (compare.stats.stationarity). Early windows hold the build-up of the flow profile and of the fabric
(a_rt grows for about 1.5 d), so a test with teeth fails there; the full preparation is the run's own verdict.
Prints one line per length: the failing (ring, quantity) pairs of the set test and how many replicas fail
their within-run test. Reuses the finished runs of `make dem` (runs what is missing); needs particle and
contact dumps.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from compare.runs import tables  # noqa: E402
from compare.runs.run import open_run  # noqa: E402
from compare.stats.stationarity import PROFILE, ensemble_stationarity, preparation_window, stationarity  # noqa: E402
from dem_inputs import ensure_runs  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", default="default")
    ap.add_argument("--runs", default="runs")
    ap.add_argument("--rings", type=int, default=6)
    ap.add_argument("--prepare-d", type=float, nargs="+", default=[1.0, 2.0, 4.0, 8.0, 12.0])
    args = ap.parse_args()
    runs = [open_run(p) for p in ensure_runs(args.set, runs_root=Path(args.runs))]   # finished runs are reused
    data = [(run, tables.rings(run, n_rings=args.rings), tables.fabric(run, n_rings=args.rings)) for run in runs]
    for length in args.prepare_d:
        tabs, within = [], 0
        for run, rings, fabric in data:
            start, end, omega_wall = preparation_window(run.meta)
            prep = next(ph for ph in run.meta["phases"] if ph["kind"] == "shear")
            cut = start + round(length * (end - start) / prep["wall_travel_d"])
            if cut > end:
                raise SystemExit(f"{run.path}: the preparation is shorter than {length} d")
            table, verdict = stationarity(rings, fabric, start, cut, omega_wall)
            tabs.append(table)
            within += not verdict["stationary"]
        _, v = ensemble_stationarity(tabs)
        fails = ", ".join(q if r == PROFILE else f"ring {r + 1} {q}" for r, q in v["failing"]) or "none"
        print(f"preparation cut to {length:g} d: over replicas {'stationary' if v['stationary'] else 'FAILS'} "
              f"(failing: {fails}); within-run test fails in {within} of {len(data)} replicas", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
