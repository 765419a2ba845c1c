"""Command line: ``python -m dem_inputs {run,deck,list} ...``.

    python -m dem_inputs run NAME [--runs DIR] [--ranks N] [--launcher TEMPLATE] [--jobs J] [--binary B]
                             [--replicas N]
    python -m dem_inputs deck NAME [-o FILE]
    python -m dem_inputs list
    python -m dem_inputs clean-dumps SET [--runs DIR] [--replicas N]
    python -m dem_inputs submit SET [--replicas N] --scheduler slurm [--partition P] [--time HH:MM:SS]
                                [--nodes K] [--ntasks-per-node M] [--runs DIR] [--launcher T] [--dry-run]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m dem_inputs", description="LIGGGHTS Couette scenes")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene or a scene set (reuses finished runs)")
    r.add_argument("name", help="scene set (sets.toml) or scene name or path to a .toml")
    r.add_argument("--runs", default="runs", help="runs root (default: runs)")
    r.add_argument("--ranks", type=int, default=None, help="MPI ranks per scene (default: the scene's)")
    r.add_argument("--launcher", default=None,
                   help='launcher template, e.g. "mpirun --bind-to none -np {ranks}" (default) or '
                        '"srun -n {ranks}"; "" = none')
    r.add_argument("--jobs", type=int, default=None, help="scenes run at once (default: min(scenes, cores))")
    r.add_argument("--binary", default=None, help="LIGGGHTS executable (default: $DEM_LIGGGHTS or liggghts)")
    r.add_argument("--replicas", type=int, default=None,
                   help="runs per scene that differ only in their seeds (default: the set's replicas)")
    r.add_argument("--replica", type=int, default=None,
                   help="run only this replica (1..N) of each scene, as one task of a batch array does")
    d = sub.add_parser("deck", help="print (or write) the LIGGGHTS deck of a scene")
    d.add_argument("name")
    d.add_argument("-o", "--output", default=None, help="file to write (default: stdout)")
    sub.add_parser("list", help="list scenes and scene sets")
    c = sub.add_parser("clean-dumps", help="delete the dumps of a set's finished runs, keeping tables, logs and "
                                           "meta.json (the runs are redone if a stage needs their dumps)")
    c.add_argument("name", help="scene set or scene")
    c.add_argument("--runs", default="runs", help="runs root (default: runs)")
    c.add_argument("--replicas", type=int, default=None, help="replicas per scene (default: the set's)")
    b = sub.add_parser("submit", help="submit a set as a batch job array (one task per scene x replica)")
    b.add_argument("name", help="scene set or scene")
    b.add_argument("--scheduler", required=True, choices=["slurm"])
    b.add_argument("--replicas", type=int, default=None, help="tasks per scene (replica index in DEM_REPLICA)")
    b.add_argument("--partition", default=None)
    b.add_argument("--time", default="24:00:00", help="wall-clock limit per task, HH:MM:SS (default 24:00:00)")
    b.add_argument("--nodes", type=int, default=1)
    b.add_argument("--ntasks-per-node", type=int, default=1, help="MPI ranks per node (ranks = nodes x this)")
    b.add_argument("--runs", default="runs", help="runs root on the shared filesystem (default: runs)")
    b.add_argument("--launcher", default="srun -n {ranks}", help='MPI launcher in a task (default "srun -n {ranks}")')
    b.add_argument("--dry-run", action="store_true", help="print the batch script, submit nothing")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    from .runner import RunError
    from .scene import SceneError
    from .submit import SubmitError
    try:
        if args.cmd == "submit":
            from .submit import submit
            print(submit(args.name, args.runs, dry_run=args.dry_run, replicas=args.replicas,
                         partition=args.partition, time=args.time, nodes=args.nodes,
                         ntasks_per_node=args.ntasks_per_node, launcher=args.launcher))
        elif args.cmd == "run":
            from .runner import ensure_runs
            for p in ensure_runs(args.name, args.runs, ranks=args.ranks, launcher=args.launcher, jobs=args.jobs,
                                 binary=args.binary, replicas=args.replicas, replica=args.replica):
                print(p)
        elif args.cmd == "clean-dumps":
            from .clean import clean_dumps, set_run_dirs
            from .runner import plan_runs
            _, scenes = plan_runs(args.name, args.replicas)
            dirs = set_run_dirs([s["name"] for s in scenes], Path(args.runs))
            total = 0
            for run_dir in dirs:
                freed = clean_dumps(run_dir)
                total += freed
                print(f"{run_dir}: {freed / 1e6:.1f} MB of dumps removed")
            print(f"{len(dirs)} finished runs of {args.name} under {args.runs}: {total / 1e6:.1f} MB freed")
        elif args.cmd == "deck":
            from . import write_deck
            text = write_deck(args.name)
            if args.output:
                Path(args.output).write_text(text)
            else:
                sys.stdout.write(text)
        else:
            from .deck import plan
            from .scene import list_scenes, load_scene, load_set_table
            for name, entry in load_set_table().items():
                reps = f" (x{entry['replicas']} replicas)" if entry["replicas"] else ""
                print(f"set {name}: {' '.join(entry['scenes'])}{reps}")
            for s in list_scenes():
                p = plan(load_scene(s))
                print(f"scene {s}: d={p['d_mean'] * 1e3:g} mm, ~{p['n_mobile_target']} grains, "
                      f"{p['total_steps']} steps, dt={p['dt']:.3g} s")
    except (RunError, SceneError, SubmitError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
