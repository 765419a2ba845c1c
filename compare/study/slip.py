"""Slip at the inner wall: the STZ model driven by ring 1's measured rotation (``compare.models.ring_drive``),
each replica refitted and the m verdict redone (issue: the wall slip charged to plasticity biases gamma and
lambda).

Why not a constant slip f at the wall (the variant before this one, ``compare.study.analysis.slipped``): a
boundary at r_in turning at ring 1's steady rate leaves the model's own ring 1 turning slower still (0.31-0.40
of the wall against the measured 0.47-0.53: the model's stress, and so its strain rate, is largest at the
wall), so no parameters fit it (displacement rms 0.37-0.47 d at every zeta and lambda, against 0.037 d without
slip; zeta at its bound or a singular Jacobian). A slip fraction fitted at the wall goes to almost no slip (rms
0.034 d at f = 0.95, 0.11 d at 0.8, no fit at 0.6): it cannot put ring 1 at half the wall's rate either
(``compare.study.slip_diagnosis``; docs/verdict.md). And
ring 1 does not turn at a constant fraction: 0.75 of the wall just after the reversal, 0.55 over it.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

import stz
from compare.models.ring_drive import BoundaryMap, ring_drive_of
from compare.models.strain_drive import strain_drive
from compare.models.stz_fit import FitError, initial_estimates
from compare.study import mverdict
from compare.study.fits import cached_fit, cached_starts

if TYPE_CHECKING:
    from compare.study.replicas import Group

KEYS = ("lam", "gamma", "zeta", "mu_over_sf")


def ring_rates(ra, bmap: BoundaryMap) -> dict:
    """Ring 1's rotation per wall rotation: over the steady phase before the reversal, over the reversal (from
    its start to its end or the last frame)."""
    before, rev = ra.proto.phase_before, ra.proto.phases[ra.proto.i_rev]
    return {"f_before": bmap.rate(before["step_start"], before["step_end"]),
            "f_reversal": bmap.rate(rev["step_start"], min(rev["step_end"], bmap.c_end))}


def ring_starts(ra, data, f_rev: float, cache_dir: Path | None = None) -> list[dict]:
    """The paper's steady procedure on rings 2..N (their rates over ring 1's), and the unslipped optimum with
    gamma per radian of ring 1 (gamma / f). cache_dir: keep the procedure's result there (``cached_starts``)."""
    st = ra.steady
    w = st["omega_norm"].to_numpy()
    r, om = st["r_mid"].to_numpy()[1:], w[1:] / w[0]
    starts = initial_estimates(data, r, om) if cache_dir is None else cached_starts(data, r, om, cache_dir)
    return starts + [{**ra.fit.values, "gamma": ra.fit.values["gamma"] / f_rev}]


def _row(ra, fit_b, rates: dict) -> dict:
    """Per replica: the parameters with and without slip with standard errors, the displacement rms of both on
    the same rings (2..N), gamma per radian of the wall."""
    fit0 = ra.fit
    row = {"replica": ra.name, **rates}
    for k in KEYS:
        row[f"{k}_no_slip"], row[f"{k}_no_slip_se"] = fit0.values[k], fit0.stderr.get(k, float("nan"))
        row[k], row[f"{k}_se"] = fit_b.values[k], fit_b.stderr.get(k, float("nan"))
        row[f"{k}_no_slip_at_bound"], row[f"{k}_at_bound"] = k in fit0.at_bound, k in fit_b.at_bound
    row["gamma_per_wall_radian"] = fit_b.values["gamma"] * rates["f_reversal"]
    row["displacement_rms_d_no_slip"] = float(np.sqrt(np.mean(np.square(fit0.ring_rms[1:])))) / ra.d_mean
    row["displacement_rms_d"] = fit_b.sigma_u / ra.d_mean
    row["torque_rms"], row["torque_rms_no_slip"] = fit_b.sigma_torque, fit0.sigma_torque
    # NaN rows belong to a parameter held on its bound (no correlation to give)
    row["max_abs_corr"] = (float(np.nanmax(np.abs(fit_b.corr - np.eye(len(fit_b.free)))))
                           if len(fit_b.free) - len(fit_b.at_bound) > 1 else 0.0)
    return row


def slip_variant(g: Group, cache_dir: Path, fit_options: dict, n_boot: int = 2000) -> dict | None:
    """Slip: each replica refitted with the model's domain from ring 1, driven by ring 1's measured rotation
    (``ring_drive``), and the m verdict redone with those fits when every replica's succeeds. Per replica: the
    parameters with and without slip with standard errors (or why the fit failed); None without an m verdict."""
    if g.mverdict is None:
        return None
    per, drives = [], []
    for ra in g.runs:
        try:
            data, bmap = ring_drive_of(ra)
            rates = ring_rates(ra, bmap)
            slip_dir = cache_dir / "slip"
            fit_b = cached_fit([data], ring_starts(ra, data, rates["f_reversal"], slip_dir), slip_dir, fit_options)
            d = strain_drive(dataclasses.replace(ra, data=data, fit=fit_b), boundary=bmap)
        except (FitError, stz.SolverError) as exc:     # one replica's failure is reported, not fatal
            per.append({"replica": ra.name, "error": str(exc),
                        **{f"{k}_no_slip": ra.fit.values[k] for k in KEYS}})
            continue
        per.append(_row(ra, fit_b, rates))
        if d is not None:
            drives.append(d)
    rows = mverdict.m_verdict(drives, n_boot=n_boot).rows if len(drives) == g.n else None
    return {"replicas": per, "rows": rows, "rows_no_slip": g.mverdict.rows, "n_boot": n_boot,
            "method": "ring-1 drive"}
