"""Command-line pieces shared by the table commands: geometry flags, inputs, output, error handling."""
from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np
import pandas as pd


def floats(text, n=None, what="value"):
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected comma-separated numbers, got {text!r}") from None
    if n is not None and len(vals) != n:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} numbers, got {text!r}")
    return vals


def names(text):
    return [t.strip() for t in text.replace(" ", ",").split(",") if t.strip()]


def table_arguments(p: argparse.ArgumentParser, inputs: str = "DUMP", input_help: str = "dump files or globs",
                    geometry: bool = True, columns_help: str | None = None, formats: bool = False,
                    keywords_help: str | None = None):
    """The header every table command shares: inputs, --run, --out, truncation flags, then (optional) the
    geometry group, --columns for particle dumps (with `columns_help`), --format, or --columns for the contact
    keywords (with `keywords_help`)."""
    add_common_arguments(p, inputs, input_help)
    if geometry:
        add_geometry_arguments(p)
    if columns_help is not None:
        p.add_argument("--columns", type=names, help=columns_help)
    if formats:
        p.add_argument("--format", choices=["custom_text", "custom_bin"], help="default: from the file name")
    if keywords_help is not None:
        add_contact_keywords(p, keywords_help)


def table_command(from_run, from_files):
    """The run(args) of a table command: with --run the run's cached table `from_run(run, args)`, else
    `from_files(args)` on the named inputs; the table goes to --out; known input errors are one line."""
    @guarded
    def run(args) -> int:
        if args.run:
            return emit(from_run(open_run_arg(args), args), args.out)
        need_inputs(args)
        return emit(from_files(args), args.out)
    return run


def parse_fixed_or_exit(items, names) -> dict:
    """`parse_fixed` for a fit command: a bad --fix prints one line and exits with code 2."""
    try:
        return parse_fixed(items, names)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def add_common_arguments(p: argparse.ArgumentParser, inputs: str = "DUMP", input_help: str = "dump files or globs"):
    p.add_argument("inputs", nargs="*", metavar=inputs, help=input_help + " (frames are ordered by timestep)")
    p.add_argument("--run", metavar="RUNDIR", help="a run directory: geometry, columns and timestep from "
                   "its meta.json (the table is cached under RUNDIR/analysis/tables)")
    p.add_argument("--out", default="-", help="output CSV (default: standard output)")
    p.add_argument("--allow-truncated", action="store_true", help="drop an incomplete last frame with a "
                   "warning instead of failing")
    p.add_argument("--allow-unfinished", action="store_true", help="with --run: read a run without DONE")


def add_geometry_arguments(p: argparse.ArgumentParser, rings: bool = True):
    g = p.add_argument_group("geometry (without --run)")
    g.add_argument("--r-in", type=float, help="inner cylinder radius (m)")
    g.add_argument("--r-out", type=float, help="outer cylinder radius (m)")
    g.add_argument("--center", type=lambda s: floats(s, 2, "--center"), default=[0.0, 0.0],
                   help="cylinder axis position X,Y (m), default 0,0")
    if rings:
        g.add_argument("--n-rings", type=int, default=6, help="number of equal-width rings (default 6)")
        g.add_argument("--r-range", type=lambda s: floats(s, 2, "--r-range"),
                       help="LO,HI radial range of the rings (m), default r_in,r_out (with --run: the mobile region)")
    g.add_argument("--dt", type=float, help="timestep (s) for the time column (NaN without it)")
    g.add_argument("--types", type=lambda s: [int(v) for v in s.split(",")],
                   help="atom types to use (needs a type column), e.g. the mobile grains")


def cell_and_rings(args):
    from compare.geometry import Cell
    if args.r_in is None or args.r_out is None:
        raise SystemExit("error: give --r-in and --r-out (m), or --run RUNDIR")
    cell = Cell(tuple(args.center), args.r_in, args.r_out)
    lo, hi = args.r_range if getattr(args, "r_range", None) else (None, None)
    return cell, cell.rings(getattr(args, "n_rings", 6), lo, hi)


def open_run_arg(args):
    from compare.runs.run import open_run
    return open_run(args.run, allow_unfinished=args.allow_unfinished, allow_truncated=args.allow_truncated)


def need_inputs(args):
    if not args.inputs:
        raise SystemExit("error: name input files (or globs), or give --run RUNDIR")


def emit(df, out: str) -> int:
    from compare.runs.table_cache import write_table
    if out == "-":
        try:
            df.to_csv(sys.stdout, index=False, float_format="%.10g")
        except BrokenPipeError:   # e.g. piped into head
            sys.stderr.close()
    else:
        write_table(df, out)
        print(f"wrote {out} ({len(df)} rows)", file=sys.stderr)
    return 0


def guarded(fn):
    """Run a command body; known input errors become one line on stderr and exit code 2 (as argparse's)."""
    from compare.io.errors import DumpFormatError
    from compare.runs.run import RunError

    def wrapper(args):
        warnings.simplefilter("default")
        try:
            return fn(args)
        except (DumpFormatError, RunError, FileNotFoundError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    return wrapper


def add_contact_keywords(p: argparse.ArgumentParser, help_extra: str = ""):
    p.add_argument("--columns", "--keywords", dest="keywords", type=names,
                   help="compute pair/gran/local keywords as typed" + help_extra)


def read_csv_columns(path, columns):
    """A CSV with the given columns, all finite; a clear error (the file, the line) otherwise."""
    try:
        df = pd.read_csv(path)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise SystemExit(f"error: cannot read {path}: {exc}") from exc
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise SystemExit(f"error: {path} lacks column(s) {missing}; it has {list(df.columns)}")
    bad = ~np.isfinite(df[columns].to_numpy(float)).all(axis=1)
    if bad.any():
        raise SystemExit(f"error: {path} line {int(np.nonzero(bad)[0][0]) + 2}: non-finite value")
    return df


def parse_fixed(items, names) -> dict:
    """--fix NAME=VALUE items as {name: float}; ValueError naming the item when the name or value is bad."""
    fixed = {}
    for item in items or []:
        name, _, val = item.partition("=")
        if name not in names:
            raise ValueError(f"--fix {item}: unknown parameter {name!r} (one of {', '.join(names)})")
        try:
            fixed[name] = float(val)
        except ValueError:
            raise ValueError(f"--fix {item}: {val!r} is not a number") from None
    return fixed
