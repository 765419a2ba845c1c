"""python -m compare fit-ngf: fit nonlocal granular fluidity (mu_s, b, A) to a steady ring profile."""
from __future__ import annotations

import json
import math
import sys

from compare.commands._common import parse_fixed_or_exit, read_csv_columns

HELP = ("Fit nonlocal granular fluidity (Kamrin & Koval 2012; Henann & Kamrin 2013) to the steady ring angular "
        "velocities of a Couette run. Steady frames: the rows with step in --steps FIRST:LAST (inclusive), or "
        "every row of --rings if --steps is not given; each ring's omega is averaged over them. The stress: "
        "--tau-in (or --torque with --height) with the torque balance tau = tau_in (r_in/r)^2, and --pressure; "
        "or the ring stress table --stress (its pressure and, without --tau-in/--torque, its sigma_rt).")


def add_arguments(p):
    p.add_argument("--rings", required=True, help="rings table CSV (step, time, ring, r_lo, r_hi, r_mid, n, omega, "
                                                  "omega_sem; SI units)")
    p.add_argument("--steps", help="FIRST:LAST step range of the steady frames (default: all rows)")
    p.add_argument("--r-in", type=float, required=True, help="inner edge of the modelled region (m), e.g. the "
                                                             "mobile region's r_mobile_lo")
    p.add_argument("--r-out", type=float, required=True, help="outer edge (m), where omega = 0 (r_mobile_hi)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--pressure", type=float, help="uniform pressure p (Pa)")
    src.add_argument("--stress", help="stress table CSV (step, ring, r_mid, sigma_rt, pressure; Pa), averaged over "
                                      "the same steps")
    tq = p.add_mutually_exclusive_group()
    tq.add_argument("--tau-in", type=float, help="shear stress on the inner wall (Pa), signed like the drive")
    tq.add_argument("--torque", type=float, help="torque the drive supplies (N m, signed); needs --height")
    p.add_argument("--height", type=float, help="height of the grain column (m), for --torque")
    p.add_argument("--d", type=float, required=True, help="mean grain diameter (m)")
    p.add_argument("--rho", type=float, required=True, help="grain material density (kg/m^3)")
    p.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold mu_s, b or A fixed, e.g. --fix A=0.48 (repeatable)")
    p.add_argument("--bc", choices=["neumann", "local"], default="neumann",
                   help="fluidity at both walls: zero flux g' = 0 (default) or g = g_loc")
    p.add_argument("--form", choices=["linear", "kh15"], default="linear", help="steady fluidity equation")
    p.add_argument("--sigma-floor", type=float, default=0.05, help="relative model-error floor per ring")
    p.add_argument("--out", required=True, help="fit.json")


def _steps(text):
    if text is None:
        return None
    a, sep, b = text.partition(":")
    try:
        lo, hi = int(a), int(b)
    except ValueError:
        raise SystemExit(f"error: --steps {text!r}: expected FIRST:LAST with integer steps") from None
    if not sep or hi < lo:
        raise SystemExit(f"error: --steps {text!r}: expected FIRST:LAST with FIRST <= LAST")
    return lo, hi


def run(args) -> int:
    from compare.models.ngf_fit import PARAMS, NGFFitError, fit_ngf, steady_rings

    fixed = parse_fixed_or_exit(args.fix, PARAMS)
    if args.torque is not None and not args.height:
        print("error: --torque needs --height (m) to give the wall stress tau_in = T / (2 pi r_in^2 h)",
              file=sys.stderr)
        return 2
    steps = _steps(args.steps)
    rings = read_csv_columns(args.rings, ["step", "ring", "r_lo", "r_hi", "r_mid", "omega", "omega_sem"])
    tau_in = args.tau_in
    if args.torque is not None:
        tau_in = args.torque / (2.0 * math.pi * args.r_in**2 * args.height)
    tau_tab = None
    if args.stress:
        st = read_csv_columns(args.stress, ["step", "ring", "r_mid", "sigma_rt", "pressure"])
        if steps is not None:
            st = st[(st["step"] >= steps[0]) & (st["step"] <= steps[1])]
            if st.empty:
                print(f"error: {args.stress}: no rows with step in {args.steps}", file=sys.stderr)
                return 2
        mean = st.groupby("ring", sort=True)[["r_mid", "sigma_rt", "pressure"]].mean()
        p = (mean["r_mid"].to_numpy(), mean["pressure"].to_numpy())
        if tau_in is None:
            tau_tab = (mean["r_mid"].to_numpy(), mean["sigma_rt"].to_numpy())
    else:
        p = args.pressure
        if tau_in is None:
            print("error: with --pressure give the wall stress: --tau-in or --torque/--height", file=sys.stderr)
            return 2
    try:
        prof = steady_rings(rings, steps)
        fit = fit_ngf(prof["r_mid"].to_numpy(), prof["omega"].to_numpy(), prof["omega_sem"].to_numpy(), tau_in, p,
                      args.r_in, args.r_out, args.d, args.rho, fixed=fixed, r_lo=prof["r_lo"].to_numpy(),
                      r_hi=prof["r_hi"].to_numpy(), tau=tau_tab, bc=(args.bc, args.bc), form=args.form,
                      sigma_floor=args.sigma_floor)
    except (NGFFitError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = fit.as_dict()
    out["steady_frames"] = {"steps": list(steps) if steps else None, "n_frames": prof["n_frames"].tolist()}
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
    for k in PARAMS:
        se = fit.stderr.get(k)
        print(f"{k:>6} = {fit.values[k]:.6g}" + (f" ± {se:.2g}" if se is not None else " (fixed)"))
    print(f"r_yield = {fit.r_yield:.6g} m; chi2 = {fit.chi2:.4g} over {fit.n_data} rings; AIC = {fit.aic:.4g}")
    names = list(fit.free)
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(fit.corr[i, j]) > 0.98:
                print(f"warning: {names[i]} and {names[j]} are correlated ({fit.corr[i, j]:+.3f}): the rings fix "
                      f"a combination of them, not each; consider --fix", file=sys.stderr)
    if fit.at_bound:
        print(f"warning: {', '.join(fit.at_bound)} ended on a bound: not determined by these rings (fix it with "
              "--fix)", file=sys.stderr)
    return 0
