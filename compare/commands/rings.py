"""``python -m compare rings``: ring angular velocity from dump custom files (text or .bin).

    python -m compare rings DUMP... --r-in R1 --r-out R2 [--center X,Y] [--n-rings 6] [--dt DT]
                            [--columns id,type,x,...] --out rings.csv
    python -m compare rings --run RUNDIR [--n-rings 6] --out rings.csv
"""
from __future__ import annotations

from compare.commands._common import cell_and_rings, table_arguments, table_command

HELP = ("ring angular velocity omega(ring, t) = <(x vy - y vx)/r^2> with SEM, from dump custom files "
        "(columns step,time,ring,r_lo,r_hi,r_mid,n,omega,omega_sem)")


def add_arguments(parser):
    table_arguments(parser, columns_help="column names, needed for .bin dumps "
                    "(e.g. id,type,x,y,z,vx,vy,vz,radius); checked against text headers", formats=True)


def _from_run(r, args):
    from compare.runs import tables
    return tables.rings(r, args.n_rings)


def _from_files(args):
    from compare.io.series import open_particles
    from compare.runs import tables
    cell, rg = cell_and_rings(args)
    frames = open_particles(args.inputs, args.columns, args.format, args.allow_truncated)
    return tables.rings_table(frames, cell, rg, args.dt, args.types)


run = table_command(_from_run, _from_files)
