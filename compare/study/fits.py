"""The STZ fits the study runs, cached by their inputs: one replica's fit, the joint fit of a scene's replicas,
the fits under each stress law (eq. 15's 1/r, 1/r^2, the measured r^-k), and the primary fit's law (no I/O but the
fit cache: a JSON file per fit, named by a hash of its data and options, written atomically)."""
from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from compare.models import contest
from compare.models.stz_fit import FitError, FitResult, chi2, fit, initial_estimates
from dem_inputs.meta import atomic_write_text

if TYPE_CHECKING:
    from compare.study.replicas import Group

FIT_VERSION = 4   # 2: lmfit, grid held fixed, joint fits; 3: each start on its own grid, basins ranked at one
# noise scale, a parameter on its bound held there; 4: reweighted to the fixed point, basins ranked by the
# likelihood with each set's noise concentrated out, each start also explored with zeta held first


def fit_key(datas, options: dict, starts) -> str:
    h = hashlib.sha256()
    for data in datas:
        for a in (data.theta, data.r, data.u, data.torque_theta_acc, data.torque_norm):
            if a is not None:
                h.update(np.ascontiguousarray(a, float).tobytes())
        h.update(json.dumps({"segments": data.segments, "t_rev": data.t_rev,
                             "cell": [data.cell.r_in, data.cell.r_out], "m0": data.m0, "law": data.stress_law,
                             **({"k": data.k} if data.k is not None else {})},
                            sort_keys=True, default=str).encode())
    h.update(json.dumps({"v": FIT_VERSION, "starts": starts, **options}, sort_keys=True, default=str).encode())
    return h.hexdigest()[:16]


STARTS_VERSION = 1   # bump when compare.models.stz_fit.initial_estimates changes what it returns


def cached_starts(data, steady_r, steady_omega, cache_dir: Path) -> list[dict]:
    """`compare.models.stz_fit.initial_estimates` (the paper's steady-state procedure on a zeta scan: a few
    seconds of quadratures), cached by its inputs beside the fits: every later analysis of the run reuses it."""
    h = hashlib.sha256(fit_key([data], {"starts_version": STARTS_VERSION}, None).encode())
    for a in (steady_r, steady_omega):
        h.update(np.ascontiguousarray(a, float).tobytes())
    path = cache_dir / f"starts-{h.hexdigest()[:16]}.json"
    if path.exists():
        return json.loads(path.read_text())
    starts = initial_estimates(data, steady_r, steady_omega)
    atomic_write_text(path, json.dumps(starts, indent=1))
    return starts


def cached_fit(datas, starts: list[dict], cache_dir: Path, options: dict) -> FitResult:
    """`compare.models.stz_fit.fit` of one run's data (or a joint fit of several), cached by its inputs."""
    key = fit_key(datas, options, starts)
    path = cache_dir / f"fit-{key}.json"
    if path.exists():
        return FitResult.from_dict(json.loads(path.read_text()))
    res = fit(list(datas), starts, fixed=options.get("fixed"), rtol=options.get("rtol", 1e-5))
    atomic_write_text(path, json.dumps(res.as_dict(), indent=1))   # an interrupted fit leaves no half file
    return res


def primary_law(stress_law: dict | None) -> tuple[str, float | None]:
    """The primary fit's stress law: the run's measured power law r^-k (its steady contact stress), eq. 15's
    1/r when no contact stress was measured or k < 0.5 (stz.Params' range)."""
    k = (stress_law or {}).get("k")
    if k is None or not np.isfinite(k) or k < 0.5:
        return "1/r", None
    return "power", float(k)


def stress_law_fits(g: Group, cache_dir: Path, fit_options: dict) -> list[dict] | None:
    """The STZ fit (joint over the replicas) with eq. 15's 1/r (the paper's row), torque balance's 1/r^2, the
    power law r^-k with the replicas' mean measured k, and the primary fit (each replica's own measured k);
    chi-square at one noise scale (the 1/r fit's) and AIC = chi2 + 2 n_parameters, so the laws are compared on
    the same footing."""
    if "stress exponent k" not in g.summary:
        return None
    k = float(g.summary["stress exponent k"].mean)
    if not k >= 0.5:
        return None
    base = g.joint or g.runs[0].fit
    fits = []
    for law, kk in (("1/r", None), ("1/r2", None), ("power", k)):
        datas = [dataclasses.replace(ra.data, stress_law=law, k=kk) for ra in g.runs]
        starts = [base.values] + [ra.fit.values for ra in g.runs]
        try:
            fits.append((law, kk, datas, cached_fit(datas, starts, cache_dir / "laws", fit_options)))
        except FitError as exc:
            fits.append((law, kk, datas, exc))
    if g.first.data.stress_law == "power":                  # the primary fit: each replica's own measured k
        fits.append(("primary", None, [ra.data for ra in g.runs], base))
    scale = fits[0][3] if not isinstance(fits[0][3], FitError) else base     # the 1/r fit's noise level
    label = {"1/r": "1/r (eq. 15, the paper's)", "1/r2": "1/r2", "power": f"r^-{k:.2f} (measured, mean k)",
             "primary": "r^-k per replica (measured; primary fit)"}
    rows = []
    for law, kk, datas, res in fits:
        if isinstance(res, FitError):
            rows.append({"law": label[law], "k": kk, "error": str(res)})
            continue
        c2 = chi2(res.values, datas, scale.sigma_u, scale.sigma_torque, rtol=fit_options.get("rtol", 1e-5))
        rows.append({"law": label[law], "k": kk, **res.values,
                     "r_f_mm": 1e3 * res.r_f, "chi2": c2, "n_data": res.n_data, "n_params": len(res.free),
                     "aic": contest.aic(c2, res.n_data, len(res.free)),
                     "displacement_rms_d": res.sigma_u / g.runs[0].d_mean})
    ok = [r for r in rows if "aic" in r]
    if ok:
        best = min(r["aic"] for r in ok)
        for r in ok:
            r["delta_aic"] = r["aic"] - best
    return rows
