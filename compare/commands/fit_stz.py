"""python -m compare fit-stz: fit the STZ model to anyone's ring displacements after a reversal."""
from __future__ import annotations

import json
import sys

from compare.commands._common import parse_fixed_or_exit, read_csv_columns

HELP = ("Fit the STZ model (lam, gamma, zeta, mu_over_sf) to ring displacements after a shear reversal, "
        "optionally with the normalised torque. The material is taken as prepared by steady shear in the "
        "negative direction (--prep-theta rad of it), then reversed.")


def add_arguments(p):
    p.add_argument("--displacement", required=True,
                   help="CSV with columns theta (inner rotation since reversal, rad), r (m), u (m)")
    p.add_argument("--torque", help="CSV with columns theta (rad since reversal; < 0 before it) and torque_norm "
                                    "(torque / steady torque, positive in the reversed direction)")
    p.add_argument("--steady", help="CSV with columns r (m), omega_norm (steady ring angular velocity over the "
                                    "wall's) for the paper's steady-state first estimates")
    p.add_argument("--r-in", type=float, required=True, help="inner radius (m)")
    p.add_argument("--r-out", type=float, required=True, help="outer radius (m)")
    p.add_argument("--prep-theta", type=float, default=1.0, help="preparation rotation before reversal (rad)")
    p.add_argument("--stress-law", choices=["1/r", "1/r2"], default="1/r")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a parameter fixed, e.g. --fix mu_over_sf=100 (repeatable)")
    p.add_argument("--rtol", type=float, default=1e-5, help="solver tolerance inside the fit")
    p.add_argument("--out", required=True, help="fit.json")


def run(args) -> int:
    import stz
    from compare.models.stz_fit import PARAMS, FitData, FitError, fit, initial_estimates

    fixed = parse_fixed_or_exit(args.fix, PARAMS)
    disp = read_csv_columns(args.displacement, ["theta", "r", "u"])
    piv = disp.pivot_table(index="theta", columns="r", values="u")
    if piv.isna().any().any():
        print(f"error: {args.displacement}: every ring needs a value at every theta (a full grid)", file=sys.stderr)
        return 2
    tq_theta_acc = tq = None
    if args.torque:
        t = read_csv_columns(args.torque, ["theta", "torque_norm"]).sort_values("theta")
        tq_theta_acc = args.prep_theta + t["theta"].to_numpy()
        tq = t["torque_norm"].to_numpy()
    try:
        cell = stz.CouetteCell(r_in=args.r_in, r_out=args.r_out)
        data = FitData(cell=cell, segments=[-args.prep_theta, float(piv.index.max())], t_rev=args.prep_theta,
                       theta=piv.index.to_numpy(float), r=piv.columns.to_numpy(float), u=piv.to_numpy(float),
                       torque_theta_acc=tq_theta_acc, torque_norm=tq, m0=0.0, stress_law=args.stress_law)
        if args.steady:
            st = read_csv_columns(args.steady, ["r", "omega_norm"])
            starts = initial_estimates(data, st["r"].to_numpy(), st["omega_norm"].to_numpy())
        else:
            starts = [{"lam": lam, "gamma": 18000.0, "zeta": z, "mu_over_sf": 100.0}
                      for z in (10.0, 100.0, 1000.0) for lam in (0.005, 0.04)]
        res = fit(data, starts, fixed=fixed, rtol=args.rtol)
    except (FitError, stz.SolverError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with open(args.out, "w") as fh:
        json.dump(res.as_dict(), fh, indent=1)
    for k in PARAMS:
        se = res.stderr.get(k)
        tail = (" (on its bound: the data push it past; the others refitted with it held there)"
                if k in res.at_bound else f" ± {se:.2g}" if se is not None else " (fixed)")
        print(f"{k:>11} = {res.values[k]:.6g}{tail}")
    print(f"{'r_f':>11} = {res.r_f:.6g} ± {res.r_f_stderr:.2g} m")
    return 0
