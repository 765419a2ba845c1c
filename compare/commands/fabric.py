"""``python -m compare fabric``: contact fabric per ring from dump local files of compute pair/gran/local.

    python -m compare fabric LOCAL... --columns pos,id,force[,...] --r-in R1 --r-out R2 [--center X,Y]
                             [--n-rings 6] [--particles DUMP...] --out fabric.csv
    python -m compare fabric --run RUNDIR --out fabric.csv

--columns are the compute's keywords in any order (the source's fixed order maps them to columns).
"""
from __future__ import annotations

from compare.commands._common import cell_and_rings, names, table_arguments, table_command

HELP = ("contact fabric F = <n n> per ring in cylindrical components (number-, force-weighted, strong "
        "network), deviator and coordination (columns step,time,ring,...,n_contacts,F_rr,F_rt,F_tt,F_zz,F_rz,F_tz,...)")


def add_arguments(parser):
    table_arguments(parser, "LOCAL", "dump local files of compute pair/gran/local, or globs",
                    keywords_help=", e.g. pos,id,force,contactPoint (default: the compute's defaults)")
    parser.add_argument("--particles", nargs="+", metavar="DUMP", help="dump custom files for grains per "
                        "ring (coordination); default: the contacts' distinct ids")
    parser.add_argument("--particle-columns", type=names, help="column names of .bin particle dumps")
    parser.add_argument("--weighting", choices=["number", "force"], default="number",
                        help="variant the a_rt, a_norm, a_angle columns describe")
    parser.add_argument("--strong", action="store_true", help="a_* of the strong network (normal force > mean)")


def _from_run(r, args):
    from compare.runs import tables
    return tables.fabric(r, args.n_rings, args.weighting, args.strong)


def _from_files(args):
    from compare.io.series import open_contacts, open_particles
    from compare.runs import tables
    cell, rg = cell_and_rings(args)
    contacts = open_contacts(args.inputs, keywords=args.keywords, allow_truncated=args.allow_truncated)
    parts = (open_particles(args.particles, args.particle_columns, allow_truncated=args.allow_truncated)
             if args.particles else None)
    return tables.fabric_table(contacts, cell, rg, args.dt, args.weighting, args.strong, parts, args.types)


run = table_command(_from_run, _from_files)
