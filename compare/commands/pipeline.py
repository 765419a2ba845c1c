"""python -m compare pipeline NAME: DEM runs, tables, fit, figures and report for a scene or scene set."""
from __future__ import annotations

import sys

HELP = ("Run the whole chain for a scene or scene set (DEM runs reused when finished, tables and fits cached) "
        "and write the report; prints its path.")


def add_arguments(p):
    p.add_argument("name", help="scene or scene set (dem_inputs/scenes/sets.toml), e.g. default or smoke")
    p.add_argument("--runs", default="runs", help="root of run directories (default: runs)")
    p.add_argument("--ranks", type=int, default=None, help="MPI ranks per LIGGGHTS run")
    p.add_argument("--launcher", default=None, help="launcher template, e.g. 'srun -n {ranks}'")
    p.add_argument("--jobs", type=int, default=None, help="LIGGGHTS runs at once (default: by cores)")
    p.add_argument("--n-rings", type=int, default=6)
    p.add_argument("--out", default=None, help="report folder (default: RUNS/report/NAME, NAME the set's or the "
                                               "scene's name, also when a scene file's path is given)")


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run(args) -> int:
    from compare.pipeline import run_pipeline

    # The suite's errors (unknown scene, failed run, failed fit) become one line in compare.__main__.
    path = run_pipeline(args.name, runs_root=args.runs, ranks=args.ranks, launcher=args.launcher,
                        jobs=args.jobs, n_rings=args.n_rings, out=args.out, say=_stderr)
    print(f"report: {path}")
    print(f"report (HTML, figures inline): {path.with_suffix('.html')}")
    return 0
