"""Slip at the inner wall: the STZ model's boundary turning at ring 1's measured rate instead of the wall's, each
replica refitted and the m verdict redone (issue: the wall slip charged to plasticity biases gamma and lambda)."""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING

from compare.models.strain_drive import strain_drive
from compare.models.stz_fit import FitError
from compare.study import analysis, mverdict
from compare.study.fits import cached_fit

if TYPE_CHECKING:
    from compare.study.replicas import Group


def _slip_fit(ra, data, f: float, cache_dir: Path, fit_options: dict):
    """The slip-driven fit of one replica, or the errors of every start. gamma is STZ activation per radian of
    the boundary: a boundary turning f times slower wants gamma/f; one start at a time (from the unslipped
    optimum the fit can end on a singular Jacobian)."""
    errors = []
    for st in ({**ra.fit.values, "gamma": ra.fit.values["gamma"] / f}, ra.fit.values):
        try:
            return cached_fit([data], [st], cache_dir / "slip", fit_options), ""
        except FitError as exc:
            errors.append(str(exc))
    return None, "; ".join(errors)


def slip_variant(g: Group, cache_dir: Path, fit_options: dict, n_boot: int = 500) -> dict | None:
    """Slip: each replica refitted with the model's boundary turning at ring 1's measured steady rotation rate
    (f = omega_ring1 / omega_wall before the reversal; ``analysis.slipped``) instead of the wall's, and the m
    verdict redone with those fits when every replica's fit succeeds. Per replica: the parameters with and
    without slip (or why the slip fit failed); None without an m verdict."""
    if g.mverdict is None:
        return None
    per, drives = [], []
    keys = ("lam", "gamma", "zeta", "mu_over_sf")
    for ra in g.runs:
        f = float(ra.steady["omega_norm"].iloc[0])
        row = {"replica": ra.name, "f": f, **{f"{k}_no_slip": ra.fit.values[k] for k in keys},
               "displacement_rms_d_no_slip": ra.fit.sigma_u / ra.d_mean}
        per.append(row)
        if not 0 < f <= 1:
            row["error"] = f"ring 1 turns at {f:.3g} of the wall"
            continue
        data = analysis.slipped(ra.data, f)
        fit_s, err = _slip_fit(ra, data, f, cache_dir, fit_options)
        if fit_s is None:
            row["error"] = err
            continue
        row.update({k: fit_s.values[k] for k in keys}, displacement_rms_d=fit_s.sigma_u / ra.d_mean)
        d = strain_drive(dataclasses.replace(ra, data=data, fit=fit_s), tau_scale=f)
        if d is not None:
            drives.append(d)
    rows = mverdict.m_verdict(drives, n_boot=n_boot).rows if len(drives) == g.n else None
    return {"replicas": per, "rows": rows, "rows_no_slip": g.mverdict.rows, "n_boot": n_boot}
