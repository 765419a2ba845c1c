"""Benchmark of the sensitivity table (compare.study.sensitivity) on the smoke run.

Times, in one process on a copy of the smoke run whose table cache is empty:
- baseline: one ``nulls.skill_scores`` on the primary m series (the bootstrap of one row);
- the table for 1 and 2 replicas (the smoke run given twice) with a warm table cache;
- the table for 2 replicas with a cold cache (its fabric and displacement tables at 4, 8, 12 rings and without
  the wall contacts are parsed first).
Each is the fastest of --repeat; the table reports seconds and the ratio to the baseline.

    python benchmarks/bench_sensitivity.py --out DIR [--n-boot 500] [--repeat 2]

writes DIR/sensitivity.json and DIR/sensitivity.md.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from compare.pipeline import Timer, analyse_run
from compare.runs.run import open_run
from compare.stats import nulls
from compare.study import sensitivity
from dem_inputs import ensure_run

REPO = Path(__file__).resolve().parents[1]


def fastest(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--n-boot", type=int, default=sensitivity.N_BOOT)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    src = ensure_run("smoke", REPO / "runs" / "test", ranks=1, progress=lambda s: None)
    warnings.simplefilter("ignore")          # the group of one run twice warns, by design
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / src.name
        shutil.copytree(src, run_dir, ignore=shutil.ignore_patterns("tables", "vtk"))
        ra = analyse_run(open_run(run_dir), 6, Timer(), {})       # its 6-ring tables; the fit from the copy's cache
        nb = args.n_boot
        t0 = time.perf_counter()
        sensitivity.sensitivity_table([ra, ra], n_boot=nb)
        cold = time.perf_counter() - t0
        rep = ra.m_track["series"].replica("smoke")
        base = fastest(lambda: nulls.skill_scores([rep, rep], n_boot=nb), args.repeat)
        warm1 = fastest(lambda: sensitivity.sensitivity_table([ra], n_boot=nb), args.repeat)
        warm2 = fastest(lambda: sensitivity.sensitivity_table([ra, ra], n_boot=nb), args.repeat)
    rows_all = sensitivity.variations()
    n_rows, n_distinct = len(rows_all), len({v.key for v in rows_all})
    res = {"n_boot": nb, "rows": n_rows, "distinct_rows": n_distinct, "repeat": args.repeat,
           "baseline_skill_scores_2rep_s": base, "table_1rep_warm_s": warm1, "table_2rep_warm_s": warm2,
           "table_2rep_cold_s": cold}
    (out / "sensitivity.json").write_text(json.dumps(res, indent=1))
    rows = [("one skill_scores, 2 replicas (baseline)", base), ("table, 1 replica, warm cache", warm1),
            ("table, 2 replicas, warm cache", warm2), ("table, 2 replicas, cold cache (first call)", cold)]
    md = [f"Sensitivity table on the smoke run, {nb} bootstrap draws per row, {n_rows} rows ({n_distinct} distinct), "
          f"fastest of "
          f"{args.repeat} (the cold call once).", "", "| what | s | / baseline |", "|---|---|---|"]
    md += [f"| {w} | {s:.2f} | {s / base:.1f} |" for w, s in rows]
    (out / "sensitivity.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
