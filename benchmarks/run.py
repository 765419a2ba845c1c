"""Run every benchmark (``benchmarks/bench_*.py``) and collect its results under --out.

Each benchmark is a script taking ``--out DIR``; it writes ``DIR/<name>.json`` (numbers) and
``DIR/<name>.md`` (the table the report shows). Benchmarks run one after another, one BLAS thread,
and report ratios against a baseline timed in the same run.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/bench")
    ap.add_argument("only", nargs="*", help="benchmark names (default: all)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    here = Path(__file__).resolve().parent
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    failed = []
    for script in sorted(here.glob("bench_*.py")):
        name = script.stem.removeprefix("bench_")
        if args.only and name not in args.only:
            continue
        print(f"== benchmark {name}", flush=True)
        rc = subprocess.call([sys.executable, str(script), "--out", str(out)], env=env)
        if rc:
            failed.append(name)
    print(f"results in {out}/")
    if failed:
        print("failed: " + ", ".join(failed), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
