"""Command line: ``python -m stz solve CASE.toml [--out torque.csv] [--profiles profiles.csv]``.

CASE.toml has the tables [model], [cell], [initial], [protocol], [output] and optionally [solver]; every key, its
unit and default is in SCHEMA below, printed by ``python -m stz solve --help``; docs/stz_case.md has a
complete example.

torque.csv: tau, theta, s_in.  profiles.csv: tau, theta, r, s, eps, m, phi, u (SI units, one row per
(tau, r)).  Without --out the torque table goes to standard output.  The estimated errors reached go to
standard error; a warning there (exit code still 0) names the case when rtol could not be met.
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import steady
from .model import CouetteCell, Params, SolverError
from .solver import MAX_INTERVALS, solve

GRIDS = ("auto", "uniform", "adaptive")
REQUIRED = "required"


@dataclass(frozen=True)
class Key:
    """One key of the case file: kind (how it is read and checked: "positive", "positive_or_inf", "string",
    "numbers", "m0", "segments", "rtol", "int_min"), unit, default (REQUIRED, the value used when the key is
    absent, or None: optional, used only where its help says), what it means; lo: the smallest value of an
    "int_min" key."""

    kind: str
    unit: str
    default: object
    help: str
    lo: int = 0


SCHEMA: dict[str, dict[str, Key]] = {
    "model": {
        "zeta": Key("positive_or_inf", "1", REQUIRED, "suppression of plastic activity below the flow stress "
                    "(eq. 12); inf is the sharp limit"),
        "gamma": Key("positive", "1/rad", REQUIRED, "STZ activation per radian of inner rotation (eq. 19)"),
        "lam": Key("positive", "1", REQUIRED, "strain scale lambda of the m dynamics (eqs. 19-21)"),
        "mu_over_sf": Key("positive", "1", REQUIRED, "shear modulus over flow stress mu/s_f (eq. 16)"),
        "stress_law": Key("string", "", "1/r", '"1/r" (eq. 15), "1/r2", "power" (needs k) or "table" '
                          "(needs table_r, table_g)"),
        "rate_form": Key("string", "", "paper", '"paper" (eq. 12) or "exact" (the integral eq. 12 approximates)'),
        "k": Key("positive", "1", None, 'stress_law = "power": s = s_in (r_in/r)^k, k >= 0.5'),
        "table_r": Key("numbers", "m", None, 'stress_law = "table": radii covering [r_in, r_out], increasing'),
        "table_g": Key("numbers", "1", None, 'stress_law = "table": s(r)/s_in at table_r; g(r_in) = 1, '
                       "positive, decreasing"),
    },
    "cell": {
        "r_in": Key("positive", "m", REQUIRED, "inner radius of the sheared gap"),
        "r_out": Key("positive", "m", REQUIRED, "outer radius (> r_in)"),
    },
    "initial": {
        "m0": Key("m0", "1", REQUIRED, "initial STZ orientation m in [-1, 1]: a number, or {r = [...], m = [...]} "
                  "(linear in r)"),
    },
    "protocol": {
        "segments": Key("segments", "rad", REQUIRED, 'signed inner-cylinder rotation per segment, or "stop"'),
    },
    "output": {
        "tau": Key("numbers", "rad", REQUIRED, "accumulated |Theta| at which to report, sorted, within the "
                   "protocol's total"),
        "radii": Key("numbers", "m", REQUIRED, "radii at which to report, in [r_in, r_out]"),
    },
    "solver": {
        "rtol": Key("rtol", "1", 1e-6, "accuracy met in time and space, in [1e-13, 0.1]"),
        "n_intervals": Key("int_min", "1", None, 'a fixed grid of this many intervals (no spatial error '
                           'control; not with grid = "auto")', lo=2),
        "grid": Key("string", "", "auto", '"auto" (refined until rtol is met), or a fixed "uniform" / '
                    '"adaptive" grid of n_intervals ("uniform" when only n_intervals is given)'),
        "max_intervals": Key("int_min", "1", MAX_INTERVALS, "the automatic grid's limit", lo=8),
    },
}
OPTIONAL_TABLES = {"solver"}


class CaseError(ValueError):
    """A problem with the case file, naming the file and the key."""


def _number(where: str, v, positive=False, inf_ok=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise CaseError(f"{where}: expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v) and not (inf_ok and v == math.inf):
        raise CaseError(f"{where}: must be finite, got {v!r}")
    if positive and not v > 0:
        raise CaseError(f"{where}: must be > 0, got {v!r}")
    return v


def _numbers(where: str, v) -> np.ndarray:
    if not isinstance(v, list) or not v:
        raise CaseError(f"{where}: expected a non-empty list of numbers, got {v!r}")
    return np.array([_number(f"{where}[{i}]", x) for i, x in enumerate(v)])


def _m0(where: str, m0):
    """A number in [-1, 1], or a profile {r = [...], m = [...]} as the pair (r, m)."""
    if isinstance(m0, dict):
        if set(m0) != {"r", "m"}:
            raise CaseError(f"{where} as a table needs exactly the keys 'r' and 'm'")
        m0 = (_numbers(f"{where}.r", m0["r"]), _numbers(f"{where}.m", m0["m"]))
        if m0[0].size != m0[1].size:
            raise CaseError(f"{where}.r and m0.m must have the same length")
        if np.any(np.abs(m0[1]) > 1):
            raise CaseError(f"{where}.m must lie in [-1, 1]")
        return m0
    m0 = _number(where, m0)
    if abs(m0) > 1:
        raise CaseError(f"{where} must lie in [-1, 1], got {m0}")
    return m0


def _segments(where: str, segs) -> list:
    if not isinstance(segs, list) or not segs:
        raise CaseError(f"{where}: expected a non-empty list")
    for i, s in enumerate(segs):
        if isinstance(s, str):
            if s != "stop":
                raise CaseError(f"{where}[{i}]: expected a number or \"stop\", got {s!r}")
        else:
            _number(f"{where}[{i}]", s)
    return segs


def _value(where: str, key: Key, v):
    """One value read and checked by its key's kind (the error names file, table and key)."""
    if key.kind in ("positive", "positive_or_inf"):
        return _number(where, v, positive=True, inf_ok=key.kind == "positive_or_inf")
    if key.kind == "string":
        if not isinstance(v, str):
            raise CaseError(f"{where}: expected a string, got {v!r}")
        return v
    if key.kind == "numbers":
        return _numbers(where, v)
    if key.kind == "m0":
        return _m0(where, v)
    if key.kind == "segments":
        return _segments(where, v)
    if key.kind == "rtol":
        v = _number(where, v, positive=True)
        if not 1e-13 <= v <= 0.1:
            raise CaseError(f"{where} must be in [1e-13, 0.1], got {v}")
        return v
    if isinstance(v, bool) or not isinstance(v, int) or v < key.lo:       # "int_min"
        raise CaseError(f"{where} must be an integer >= {key.lo}, got {v!r}")
    return v


def _read(path: Path) -> dict:
    """The case file's tables, each key read by SCHEMA: {table: {key: value}} with only the keys given."""
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise CaseError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise CaseError(f"{path}: not valid TOML ({e})") from None
    for table in data:
        if table not in SCHEMA:
            raise CaseError(f"{path}: unknown table [{table}] (expected {', '.join(SCHEMA)})")
    out = {}
    for table, keys in SCHEMA.items():
        given = data.get(table, {} if table in OPTIONAL_TABLES else None)
        if given is None:
            raise CaseError(f"{path}: missing table [{table}]")
        if not isinstance(given, dict):
            raise CaseError(f"{path}: [{table}] must be a table")
        for k in given:
            if k not in keys:
                raise CaseError(f"{path}: [{table}] unknown key {k!r} (expected {', '.join(keys)})")
        for k, key in keys.items():
            if key.default is REQUIRED and k not in given:
                raise CaseError(f"{path}: [{table}] missing key {k!r}")
        out[table] = {k: _value(f"{path}: [{table}] {k}", keys[k], v) for k, v in given.items()}
    return out


def _model_and_cell(path: Path, case: dict) -> tuple[Params, CouetteCell]:
    mdl = dict(case["model"])
    for k in ("table_r", "table_g"):
        if k in mdl:
            mdl[k] = tuple(mdl[k])
    try:
        p = Params(**mdl)
    except ValueError as e:
        raise CaseError(f"{path}: [model] {e}") from None
    r_in, r_out = case["cell"]["r_in"], case["cell"]["r_out"]
    if not r_out > r_in:
        raise CaseError(f"{path}: [cell] r_out must be > r_in (got r_in={r_in}, r_out={r_out})")
    cell = CouetteCell(r_in, r_out)
    if p.stress_law == "table":
        try:
            steady.shape(p, cell)
        except ValueError as e:
            raise CaseError(f"{path}: [model] {e}") from None
    return p, cell


def _check_output(path: Path, case: dict, cell: CouetteCell):
    """tau sorted within the protocol's accumulated |Theta|; radii inside the cell; a fixed grid not "auto"."""
    segs, tau, radii = case["protocol"]["segments"], case["output"]["tau"], case["output"]["radii"]
    total = sum(abs(s) for s in segs if not isinstance(s, str))
    if np.any(np.diff(tau) < 0):
        raise CaseError(f"{path}: [output] tau must be sorted")
    if tau[0] < 0 or tau[-1] > total * (1 + 1e-12):
        raise CaseError(f"{path}: [output] tau must lie in [0, {total:g}] (the protocol's accumulated |Theta|)")
    bad = radii[(radii < cell.r_in) | (radii > cell.r_out)]
    if bad.size:
        raise CaseError(f"{path}: [output] radii: {bad[0]:g} is outside the cell [{cell.r_in:g}, {cell.r_out:g}]")
    sv = case["solver"]
    if sv.get("grid") == "auto" and "n_intervals" in sv:
        raise CaseError(f"{path}: [solver] grid = \"auto\" chooses n_intervals itself; drop n_intervals "
                        "or give grid = \"uniform\"")
    if "grid" in sv and sv["grid"] not in GRIDS:
        raise CaseError(f"{path}: [solver] grid must be one of {GRIDS}, got {sv['grid']!r}")


def load_case(path: str | Path) -> dict:
    """Read and validate CASE.toml (keys: SCHEMA, `case_keys_text`); returns keyword arguments for
    ``stz.solve``."""
    path = Path(path)
    case = _read(path)
    p, cell = _model_and_cell(path, case)
    _check_output(path, case, cell)
    return dict(p=p, cell=cell, m0=case["initial"]["m0"], segments=case["protocol"]["segments"],
                tau=case["output"]["tau"], radii=case["output"]["radii"], **case["solver"])


def case_keys_text() -> str:
    """Every key of the case file with its unit and default, table by table (the --help epilog)."""
    lines = ["case file keys ([table] key (unit): meaning; default):"]
    for table, keys in SCHEMA.items():
        lines.append(f"  [{table}]" + ("  (optional table)" if table in OPTIONAL_TABLES else ""))
        for k, key in keys.items():
            unit = f" ({key.unit})" if key.unit else ""
            default = ("required" if key.default is REQUIRED else "optional" if key.default is None
                       else f"default {key.default!r}")
            lines.append(f"    {k}{unit}: {key.help}; {default}")
    lines.append("docs/stz_case.md has a complete example.")
    return "\n".join(lines)


def _write_csv(target, header, rows):
    w = csv.writer(target, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([repr(float(x)) for x in row])


def cmd_solve(args) -> int:
    try:
        case = load_case(args.case)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        sol = solve(**case, warn=False)
    except SolverError as e:
        print(f"error: {args.case}: the model could not be solved: {e}", file=sys.stderr)
        return 3
    except ValueError as e:
        print(f"error: {args.case}: {e}", file=sys.stderr)
        return 2
    info = sol.info
    if info["grid"] == "auto":
        print(f"{args.case}: estimated error: space {info['err_space']:.2g} ({info['n_intervals']} intervals), "
              f"time {info['err_time']:.2g}; rtol {info['rtol']:g}", file=sys.stderr)
        if not info["rtol_met"]:
            print(f"warning: {args.case}: rtol={info['rtol']:g} not met: estimated spatial error "
                  f"{info['err_space']:.3g} on the largest grid ({info['n_intervals']} intervals), time error "
                  f"{info['err_time']:.3g}; raise [solver] max_intervals or loosen rtol", file=sys.stderr)
    rows = zip(sol.tau, sol.theta, sol.s_in)
    if args.out:
        with open(args.out, "w", newline="") as fh:
            _write_csv(fh, ["tau", "theta", "s_in"], rows)
    else:
        _write_csv(sys.stdout, ["tau", "theta", "s_in"], rows)
    if args.profiles:
        nt, nr = sol.eps.shape
        prow = ((sol.tau[i], sol.theta[i], sol.radii[j], sol.s[i, j], sol.eps[i, j], sol.m[i, j],
                 sol.phi[i, j], sol.u[i, j]) for i in range(nt) for j in range(nr))
        with open(args.profiles, "w", newline="") as fh:
            _write_csv(fh, ["tau", "theta", "r", "s", "eps", "m", "phi", "u"], prow)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m stz", description="Athermal STZ model of the Couette cell")
    sub = ap.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("solve", help="solve a case file (its keys: python -m stz solve --help)",
                        description="Solve the STZ Couette model for the case file CASE.toml.",
                        epilog=case_keys_text(), formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("case", help="CASE.toml")
    sp.add_argument("--out", help="torque table (tau, theta, s_in); default: standard output")
    sp.add_argument("--profiles", help="profiles table (tau, theta, r, s, eps, m, phi, u)")
    args = ap.parse_args(argv)
    if args.command == "solve":
        return cmd_solve(args)
    return 2  # pragma: no cover
