"""``python -m compare stress``: Love-Weber contact stress per ring (compression-positive).

    python -m compare stress LOCAL... --columns pos,id,force[,...] --r-in R1 --r-out R2 --height H --out s.csv
    python -m compare stress --run RUNDIR --out stress.csv
"""
from __future__ import annotations

from compare.commands._common import cell_and_rings, table_arguments, table_command

HELP = ("Love-Weber contact stress per ring, sigma = (1/V) sum f l, in cylindrical components, and the "
        "pressure (columns step,time,ring,r_lo,r_hi,r_mid,volume,n_contacts,sigma_rr,...,sigma_tz,pressure)")


def add_arguments(parser):
    table_arguments(parser, "LOCAL", "dump local files of compute pair/gran/local, or globs",
                    keywords_help=" (must include pos and force)")
    parser.add_argument("--height", type=float, help="granular bed height (m): ring volume = area x height")


def _from_run(r, args):
    from compare.runs import tables
    return tables.stress(r, args.n_rings)


def _from_files(args):
    from compare.io.series import open_contacts
    from compare.runs import tables
    if not args.height:
        raise SystemExit("error: give --height H (m), the bed height that sets the ring volume")
    cell, rg = cell_and_rings(args)
    contacts = open_contacts(args.inputs, keywords=args.keywords, allow_truncated=args.allow_truncated)
    return tables.stress_table(contacts, cell, rg, args.height, args.dt)


run = table_command(_from_run, _from_files)
