"""``python -m compare rings``: ring angular velocity from dump custom files (text or .bin).

    python -m compare rings DUMP... --r-in R1 --r-out R2 [--center X,Y] [--n-rings 6] [--dt DT]
                            [--columns id,type,x,...] --out rings.csv
    python -m compare rings --run RUNDIR [--n-rings 6] --out rings.csv
"""
from __future__ import annotations

import argparse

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

HELP = ("ring angular velocity omega(ring, t) = <(x vy - y vx)/r^2> with SEM, from dump custom files "
        "(columns step,time,ring,r_lo,r_hi,r_mid,n,omega,omega_sem)")


def add_arguments(parser: argparse.ArgumentParser):
    add_common_arguments(parser)
    add_geometry_arguments(parser)
    parser.add_argument("--columns", type=names, help="column names, needed for .bin dumps "
                        "(e.g. id,type,x,y,z,vx,vy,vz,radius); checked against text headers")
    parser.add_argument("--format", choices=["custom_text", "custom_bin"], help="default: from the file name")


@guarded
def run(args) -> int:
    from compare.io.series import open_particles
    from compare.runs import tables
    if args.run:
        r = open_run_arg(args)
        return emit(tables.rings(r, args.n_rings), args.out)
    need_inputs(args)
    cell, rg = cell_and_rings(args)
    frames = open_particles(args.inputs, args.columns, args.format, args.allow_truncated)
    return emit(tables.rings_table(frames, cell, rg, args.dt, args.types), args.out)
