"""python -m compare pipeline NAME: DEM runs, tables, fit, figures and report for a scene or scene set."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = ("Run the whole chain for a scene or scene set (DEM runs reused when finished, tables and fits cached) "
        "and write the report; prints its path.")


def add_arguments(p):
    p.add_argument("name", help="scene or scene set (dem_inputs/scenes/sets.toml), e.g. default or smoke")
    p.add_argument("--runs", default="runs", help="root of run directories (default: runs)")
    p.add_argument("--ranks", type=int, default=None, help="MPI ranks per LIGGGHTS run")
    p.add_argument("--launcher", default=None, help="launcher template, e.g. 'srun -n {ranks}'")
    p.add_argument("--jobs", type=int, default=None, help="LIGGGHTS runs at once (default: by cores)")
    p.add_argument("--n-rings", type=int, default=6)
    p.add_argument("--n-boot", type=_draws, default=None,
                   help="bootstrap draws of the report's intervals (default 2000; fewer for a quick look)")
    p.add_argument("--out", default=None, help="report folder (default: RUNS/report/NAME, NAME the set's or the "
                                               "scene's name, also when a scene file's path is given)")
    p.add_argument("--finished-only", action="store_true",
                   help="run no DEM: report on the runs of the set already finished under RUNS (a study still "
                        "running, e.g. the stiffness ladder); a scene with none is listed as not run yet, one "
                        "with fewer replicas is used with its count shown. --ranks must be the runs' own")


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _finished_report(args) -> Path:
    from compare.commands.finished import finished_runs
    from compare.pipeline import Timer, build_report, report_name
    from dem_inputs import RunError

    run_dirs, notes = finished_runs(args.name, args.runs, ranks=args.ranks)
    for line in notes:
        _stderr(f"[finished-only] {line}")
    if not run_dirs:
        raise RunError(f"{args.name}: no finished run under {args.runs} (--finished-only runs no DEM; run the "
                       f"set with `python -m dem_inputs run {args.name} --runs {args.runs}` first)")
    out = Path(args.out) if args.out else Path(args.runs) / "report" / report_name(args.name)
    return build_report(run_dirs, args.name, out, n_rings=args.n_rings, timer=Timer(_stderr),
                        bench_dir=Path(args.runs) / "bench", **_n_boot(args))


def _draws(text: str) -> int:
    """--n-boot's value: an integer >= 50 (fewer draws cannot place a 95 % interval's ends)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if n < 50:
        raise argparse.ArgumentTypeError(f"{n}: the intervals need at least 50 bootstrap draws")
    return n


def _n_boot(args) -> dict:
    return {} if args.n_boot is None else {"n_boot": args.n_boot}


def run(args) -> int:
    from compare.pipeline import run_pipeline

    # The suite's errors (unknown scene, failed run, failed fit) become one line in compare.__main__.
    if args.finished_only:
        path = _finished_report(args)
    else:
        path = run_pipeline(args.name, runs_root=args.runs, ranks=args.ranks, launcher=args.launcher,
                            jobs=args.jobs, n_rings=args.n_rings, out=args.out, say=_stderr, **_n_boot(args))
    print(f"report: {path}")
    print(f"report (HTML, figures inline): {path.with_suffix('.html')}")
    return 0
