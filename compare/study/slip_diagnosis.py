"""Why a constant slip at the wall gives no fit: profiles of the fit of one replica with the model's boundary at
r_in turning at f times the wall (``compare.study.analysis.slipped``), and the model's own ring rates then.

``report_lines(ra)`` of an analysed run (``compare.pipeline.analyse_run``; docs/verdict.md gives the command)
lists: the measured steady ring rates; the unslipped fit; the constant-slip fit at f = ring 1's steady
rate with each of zeta and lambda held on a grid (the displacement rms and the model's ring rates at each); the
fit with f held on a grid (a fitted slip, profiled); and the ring-1 drive's fit (``compare.models.ring_drive``).
The rms is the comparable number (the fits' costs are scaled by each fit's own noise).
"""
from __future__ import annotations

import numpy as np

import stz
from compare.models.stz_fit import FitError, fit, make_params, predict
from compare.study.analysis import slipped

ZETAS = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
LAMBDAS = (1e-4, 1e-3, 0.005, 0.02, 0.05, 0.1, 0.3)
FS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.0)


def model_ring_rates(values: dict, data, r, scale: float = 1.0) -> np.ndarray:
    """The fitted model's steady ring rates omega(r)/omega_wall (stz.steady.omega_profile at its steady yield
    radius), times the boundary's rotation per wall rotation."""
    p = make_params(values, data)
    r_f = stz.steady.r_f_of(predict(values, data).s_in_steady, p, data.cell)
    return scale * np.asarray(stz.steady.omega_profile(np.asarray(r, float), r_f, p, data.cell)[0])


def _one(data, start: dict, fixed: dict | None, d_mean: float, r, f: float) -> dict:
    try:
        res = fit([data], [start], fixed=fixed)
    except FitError as exc:
        return {"error": str(exc)}
    return {"values": res.values, "stderr": res.stderr, "rms_d": res.sigma_u / d_mean,
            "max_abs_corr": float(np.max(np.abs(res.corr - np.eye(len(res.free))))),
            "ring_rates": model_ring_rates(res.values, data, r, f)}


def constant_slip_profiles(ra) -> dict:
    """The profiles of the module docstring for one analysed run (pure but for the fits' compute)."""
    f = float(ra.steady["omega_norm"].iloc[0])
    r = ra.steady["r_mid"].to_numpy()
    v0 = ra.fit.values
    data = slipped(ra.data, f)
    st = {**v0, "gamma": v0["gamma"] / f}
    out = {"f": f, "measured_rates": ra.steady["omega_norm"].to_numpy(), "rms_no_slip_d": ra.fit.sigma_u / ra.d_mean,
           "rates_no_slip": model_ring_rates(v0, ra.data, r), "free": _one(data, st, None, ra.d_mean, r, f)}
    for name, grid in (("zeta", ZETAS), ("lam", LAMBDAS)):
        out[name] = {x: _one(data, {**st, name: x}, {name: x}, ra.d_mean, r, f) for x in grid}
    out["f_profile"] = {x: _one(slipped(ra.data, x), {**v0, "gamma": v0["gamma"] / x}, None, ra.d_mean, r, x)
                        for x in FS}
    return out


def _line(tag: str, res: dict) -> str:
    if "error" in res:
        return f"  {tag}: no fit ({res['error']})"
    v = ", ".join(f"{k} {x:.3g}" for k, x in res["values"].items())
    return (f"  {tag}: {v}; rms {res['rms_d']:.3f} d; max|corr| {res['max_abs_corr']:.2f}; model ring rates "
            + " ".join(f"{x:.3f}" for x in res["ring_rates"]))


def report_lines(ra) -> list[str]:
    """The profiles of one analysed run as text lines, and the ring-1 drive's fit beside them."""
    from compare.models.ring_drive import ring_drive_of
    from compare.study.slip import ring_rates, ring_starts
    pr = constant_slip_profiles(ra)
    out = [f"{ra.name}: f = {pr['f']:.3f}; measured ring rates " + " ".join(f"{x:.3f}" for x in pr["measured_rates"]),
           f"  no slip: rms {pr['rms_no_slip_d']:.3f} d; model ring rates "
           + " ".join(f"{x:.3f}" for x in pr["rates_no_slip"]), _line("constant slip, all free", pr["free"])]
    out += [_line(f"{name} = {x:g}", res) for name in ("zeta", "lam", "f_profile") for x, res in pr[name].items()]
    data, bmap = ring_drive_of(ra)
    rates = ring_rates(ra, bmap)
    res = fit([data], ring_starts(ra, data, rates["f_reversal"]))
    out.append(f"  ring-1 drive (f before {rates['f_before']:.3f}, over the reversal {rates['f_reversal']:.3f}): "
               + ", ".join(f"{k} {x:.3g} +- {res.stderr[k]:.2g}" for k, x in res.values.items())
               + f"; rms (rings 2..N) {res.sigma_u / ra.d_mean:.3f} d")
    return out
