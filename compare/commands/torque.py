"""``python -m compare torque``: the wall torque series from fix print files, optionally normalised (Fig. 3).

    python -m compare torque FILE... [--columns step,time,theta,torque] [--dt DT]
                             [--steady STEP_LO,STEP_HI --omega W --r-drive R] --out torque.csv
    python -m compare torque --run RUNDIR --out torque.csv
"""
from __future__ import annotations

from compare.commands._common import (
    add_common_arguments,
    emit,
    floats,
    guarded,
    names,
    need_inputs,
    open_run_arg,
)

HELP = ("wall torque series (columns step,time,theta,torque; with --steady also wall_travel = omega r_drive t "
        "and torque_norm = torque / steady torque, the axes of the paper's Fig. 3)")


def add_arguments(parser):
    add_common_arguments(parser, "FILE", "fix print files, or globs")
    parser.add_argument("--columns", type=names, default=None,
                        help="names of the printed fields (default: the # title line), must include step "
                             "and torque")
    parser.add_argument("--dt", type=float, help="timestep (s) if the file has no time column")
    parser.add_argument("--steady", type=lambda s: [int(v) for v in floats(s, 2, "--steady")],
                        help="STEP_LO,STEP_HI: window of steady shear whose mean |torque| normalises")
    parser.add_argument("--omega", type=float, help="inner wall angular speed (rad/s), for wall_travel")
    parser.add_argument("--r-drive", type=float, help="radius where the wall speed is imposed (m; the centres "
                        "of the inner glued layer), for wall_travel")


@guarded
def run(args) -> int:
    import pandas as pd

    from compare.io.fix_print import read_fix_print
    from compare.io.series import expand_paths
    from compare.observables.torque import normalised_torque, steady_torque
    from compare.runs import tables
    if args.run:
        r = open_run_arg(args)
        df = tables.torque(r)
        omega, r_drive = (args.omega or r.omega), (args.r_drive or r.r_drive)
    else:
        need_inputs(args)
        series = pd.concat([read_fix_print(p, args.columns, args.allow_truncated) for p in expand_paths(args.inputs)],
                           ignore_index=True)
        df = tables.torque_table(series, args.dt)
        omega, r_drive = args.omega, args.r_drive
    if args.steady:
        lo, hi = args.steady
        mask = (df["step"] >= lo) & (df["step"] <= hi)
        st = steady_torque(df["torque"], mask)
        if omega is None or r_drive is None:
            raise SystemExit("error: --steady needs --omega and --r-drive (or --run)")
        df["wall_travel"], df["torque_norm"] = normalised_torque(df["time"], df["torque"], omega, r_drive, st)
    return emit(df, args.out)
