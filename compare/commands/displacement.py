"""``python -m compare displacement``: ring angular displacement phi and u = r phi since a start step.

    python -m compare displacement DUMP... --start-step S --r-in R1 --r-out R2 [--wall-omega W] --out d.csv
    python -m compare displacement --run RUNDIR [--start-step S | --phase NAME] --out d.csv
"""
from __future__ import annotations

from compare.commands._common import (
    add_common_arguments,
    add_geometry_arguments,
    cell_and_rings,
    emit,
    guarded,
    names,
    need_inputs,
    open_run_arg,
)

HELP = ("ring angular displacement phi and u = r0 phi tracked by id from a start step, against the inner "
        "wall's rotation (columns step,time,theta_wall,ring,r_lo,r_hi,r_mid,n,phi,u)")


def add_arguments(parser):
    add_common_arguments(parser)
    add_geometry_arguments(parser)
    parser.add_argument("--start-step", type=int, help="first timestep (e.g. the reversal); default the first frame")
    parser.add_argument("--phase", help="with --run: start at this phase's step_start")
    parser.add_argument("--wall-omega", type=float, help="without --run: the inner wall's signed angular "
                        "velocity (rad/s) for theta_wall = omega (t - t0); needs --dt")
    parser.add_argument("--columns", type=names, help="column names, needed for .bin dumps")
    parser.add_argument("--format", choices=["custom_text", "custom_bin"])


@guarded
def run(args) -> int:
    from compare.io.series import open_particles
    from compare.runs import tables
    if args.run:
        r = open_run_arg(args)
        start = args.start_step
        if args.phase:
            match = [p for p in r.phases if p.name == args.phase]
            if not match:
                raise ValueError(f"{r.path}: no phase {args.phase!r}; phases are {[p.name for p in r.phases]}")
            start = match[0].step_start
        if start is None:
            start = int(r.particles().steps[0])
        return emit(tables.displacement(r, start, args.n_rings), args.out)
    need_inputs(args)
    cell, rg = cell_and_rings(args)
    frames = open_particles(args.inputs, args.columns, args.format, args.allow_truncated)
    start = int(frames.steps[0]) if args.start_step is None else args.start_step
    theta = None
    if args.wall_omega is not None:
        if not args.dt:
            raise SystemExit("error: --wall-omega needs --dt")
        def theta(step):
            return args.wall_omega * args.dt * step
    return emit(tables.displacement_table(frames, cell, rg, start, args.dt, theta, args.types), args.out)
