"""``python -m compare torque``: the wall torque series from fix print files, optionally normalised (Fig. 3).

    python -m compare torque FILE... [--columns step,time,theta,torque] [--dt DT]
                             [--steady STEP_LO,STEP_HI --omega W --r-drive R] --out torque.csv
    python -m compare torque --run RUNDIR --out torque.csv
"""
from __future__ import annotations

from compare.commands._common import floats, table_arguments, table_command

HELP = ("wall torque series (columns step,time,theta,torque; with --steady also wall_travel = omega r_drive t "
        "and torque_norm = torque / steady torque, the axes of the paper's Fig. 3)")


def add_arguments(parser):
    table_arguments(parser, "FILE", "fix print files, or globs", geometry=False,
                    columns_help="names of the printed fields (default: the # title line), must include step "
                                 "and torque")
    parser.add_argument("--dt", type=float, help="timestep (s) if the file has no time column")
    parser.add_argument("--steady", type=lambda s: [int(v) for v in floats(s, 2, "--steady")],
                        help="STEP_LO,STEP_HI: window of steady shear whose mean |torque| normalises")
    parser.add_argument("--omega", type=float, help="inner wall angular speed (rad/s), for wall_travel")
    parser.add_argument("--r-drive", type=float, help="radius where the wall speed is imposed (m; the centres "
                        "of the inner glued layer), for wall_travel")


def _normalised(df, args, omega, r_drive):
    """With --steady: the columns wall_travel and torque_norm (Fig. 3's axes) added to the torque table."""
    from compare.observables.torque import normalised_torque, steady_torque
    if args.steady:
        lo, hi = args.steady
        st = steady_torque(df["torque"], (df["step"] >= lo) & (df["step"] <= hi))
        if omega is None or r_drive is None:
            raise SystemExit("error: --steady needs --omega and --r-drive (or --run)")
        df["wall_travel"], df["torque_norm"] = normalised_torque(df["time"], df["torque"], omega, r_drive, st)
    return df


def _from_run(r, args):
    from compare.runs import tables
    return _normalised(tables.torque(r), args, args.omega or r.omega, args.r_drive or r.r_drive)


def _from_files(args):
    import pandas as pd

    from compare.io.fix_print import read_fix_print
    from compare.io.series import expand_paths
    from compare.runs import tables
    series = pd.concat([read_fix_print(p, args.columns, args.allow_truncated) for p in expand_paths(args.inputs)],
                       ignore_index=True)
    return _normalised(tables.torque_table(series, args.dt), args, args.omega, args.r_drive)


run = table_command(_from_run, _from_files)
