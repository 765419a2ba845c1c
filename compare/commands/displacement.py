"""``python -m compare displacement``: ring angular displacement phi and u = r phi since a start step.

    python -m compare displacement DUMP... --start-step S --r-in R1 --r-out R2 [--wall-omega W] --out d.csv
    python -m compare displacement --run RUNDIR [--start-step S | --phase NAME] --out d.csv
"""
from __future__ import annotations

from compare.commands._common import cell_and_rings, table_arguments, table_command

HELP = ("ring angular displacement phi and u = r0 phi tracked by id from a start step, against the inner "
        "wall's rotation (columns step,time,theta_wall,ring,r_lo,r_hi,r_mid,n,phi,u)")


def add_arguments(parser):
    table_arguments(parser, columns_help="column names, needed for .bin dumps", formats=True)
    parser.add_argument("--start-step", type=int, help="first timestep (e.g. the reversal); default the first frame")
    parser.add_argument("--phase", help="with --run: start at this phase's step_start")
    parser.add_argument("--wall-omega", type=float, help="without --run: the inner wall's signed angular "
                        "velocity (rad/s) for theta_wall = omega (t - t0); needs --dt")


def _from_run(r, args):
    from compare.runs import tables
    start = args.start_step
    if args.phase:
        match = [p for p in r.phases if p.name == args.phase]
        if not match:
            raise ValueError(f"{r.path}: no phase {args.phase!r}; phases are {[p.name for p in r.phases]}")
        start = match[0].step_start
    if start is None:
        start = int(r.particles().steps[0])
    return tables.displacement(r, start, args.n_rings)


def _from_files(args):
    from compare.io.series import open_particles
    from compare.runs import tables
    cell, rg = cell_and_rings(args)
    frames = open_particles(args.inputs, args.columns, args.format, args.allow_truncated)
    start = int(frames.steps[0]) if args.start_step is None else args.start_step
    theta = None
    if args.wall_omega is not None:
        if not args.dt:
            raise SystemExit("error: --wall-omega needs --dt")

        def theta(step):
            return args.wall_omega * args.dt * step
    return tables.displacement_table(frames, cell, rg, start, args.dt, theta, args.types)


run = table_command(_from_run, _from_files)
