"""Does m track the contact anisotropy? The series and numbers the verdict is built on (no I/O).

`m_series` sets the fitted model's m(r, Theta) beside m_DEM = a_rt / a* per ring after the reversal, for one
fabric variant and one a* rule, together with what the null models need (m_DEM before the reversal, the
local strain since it). `m_tracking` does that for the primary variant and the others, and fits lambda to
the fabric alone. The primary variant is fixed in advance (number-weighted fabric, a* from the steady state):
choosing the variant that agrees best after looking would bias the verdict; the others go to the
sensitivity table.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.optimize import minimize_scalar

import stz
from compare.models import fabric_to_m, kinematic
from compare.models.strain_drive import strain_drive, torque_norm_at
from compare.models.stz_fit import FitData, make_params
from compare.runs import protocol
from compare.runs.tables import FABRIC_NAMES
from compare.stats import nulls

PRIMARY = {"variant": "number", "a_star": "steady"}
A_STAR_RULES = ("steady", "record")


def sign_change_travel(x, y) -> float:
    """First x at which y changes sign (linear interpolation between samples); NaN if it never does."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    if y.size < 2:
        return float("nan")
    s = np.sign(y)
    idx = np.nonzero(s[1:] * s[:-1] < 0)[0]
    if s[0] == 0:
        return float(x[0])
    if idx.size == 0:
        zero = np.nonzero(s == 0)[0]
        return float(x[zero[0]]) if zero.size else float("nan")
    i = idx[0]
    return float(x[i] - y[i] * (x[i + 1] - x[i]) / (y[i + 1] - y[i]))


def agreement(m_model, m_data) -> dict:
    """Pearson correlation and RMS difference over all rings and frames (descriptive: the frames are
    correlated, so neither carries an interval here; the skill scores against the nulls do)."""
    a = np.asarray(m_model, float).ravel()
    b = np.asarray(m_data, float).ravel()
    ok = np.isfinite(a) & np.isfinite(b)
    a, b = a[ok], b[ok]
    if a.size < 3:
        return {"n": int(a.size), "pearson_r": float("nan"), "rms": float("nan")}
    r = float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else float("nan")
    return {"n": int(a.size), "pearson_r": r, "rms": float(np.sqrt(np.mean((a - b) ** 2)))}


@dataclass
class MSeries:
    """m_DEM and m_STZ per (frame after the reversal, ring), in the paper's sign frame."""

    variant: str
    a_star_rule: str
    a_star: float
    a_star_ideal: float
    r: np.ndarray                 # ring radii (m)
    steps: np.ndarray             # contact frames after the reversal
    theta_acc: np.ndarray         # accumulated |Theta| at those frames
    travel_d: np.ndarray          # wall travel since the reversal (d)
    m_dem: np.ndarray             # [frame, ring]
    m_model: np.ndarray           # [frame, ring]
    m_pre: np.ndarray             # m_DEM per ring in the steady state before the reversal
    strain: np.ndarray | None     # accumulated local shear strain since the reversal [frame, ring]

    def replica(self, name: str = "", m_model=None) -> nulls.Replica:
        """The null models' view: the new steady value is the mirror of the old (-m_pre: no data after the
        reversal and no model go into it)."""
        return nulls.Replica(self.m_dem, self.m_model if m_model is None else m_model, self.m_pre, -self.m_pre,
                             self.strain, name)


def _pivot(df: pd.DataFrame, column: str, steps) -> np.ndarray:
    return df.pivot_table(index="step", columns="ring", values=column, dropna=False).reindex(steps).to_numpy()


def local_strain_at(disp: pd.DataFrame | None, proto: protocol.Protocol, r, steps, keep=None, torque=None,
                    plastic: tuple | None = None) -> np.ndarray | None:
    """The relax null's clock at `steps`: the signed local strain since the reversal, from the ring rotations
    phi of the displacement table (measured from the reversal) interpolated in step onto the contact frames;
    keep: the rings used. With the torque table and plastic = (values, data, r_f) of the STZ fit, the clock is
    the signed PLASTIC strain (``kinematic.relax_clock`` of eps - (s - s_ref)/(mu/s_f), s from the measured torque
    times the fit's stress law, s_in,ss = 1/g(r_f)); else max(eps, 0) (``nulls.local_strain``)."""
    if disp is None or disp.empty:
        return None
    phi = proto.paper_frame(disp.pivot_table(index="step", columns="ring", values="phi"))
    if keep is not None and phi.shape[1] == len(keep):
        phi = phi.loc[:, np.asarray(keep, bool)]
    if phi.shape[1] != len(r) or len(phi) < 2:
        return None
    ph = np.column_stack([np.interp(steps, phi.index.to_numpy(), phi[c].to_numpy()) for c in phi.columns])
    if not np.all(np.isfinite(ph)):
        return None
    if torque is None or plastic is None or len(torque) == 0:
        return nulls.local_strain(r, ph)
    values, data, r_f = plastic
    p = make_params(values, data)
    g = np.asarray(stz.steady.stress_shape(np.asarray(r, float), p, data.cell))
    s_in_ss = 1.0 / float(stz.steady.stress_shape(np.array([r_f]), p, data.cell)[0])   # s(r_f) = 1: the yield
    step_rev = proto.phases[proto.i_rev]["step_start"]
    tn = torque_norm_at(torque, proto, np.concatenate([[step_rev], np.asarray(steps, float)]))
    s = tn[:, None] * s_in_ss * g[None]
    eps = kinematic.local_strain_signed(r, ph)
    return kinematic.relax_clock(kinematic.plastic_strain(eps, s[1:], float(values["mu_over_sf"]), s_ref=s[0]))


def m_series(fabric: pd.DataFrame, values: dict, data: FitData, proto: protocol.Protocol, d: float, r_f: float,
             disp: pd.DataFrame | None = None, variant: str = "number", a_star_rule: str = "steady",
             rtol: float = 1e-5, torque: pd.DataFrame | None = None) -> MSeries | None:
    """m_DEM = a_rt / a* against the model's m at the fabric's rings and frames (see the module docstring).

    a_star_rule "steady": a* scales the steady fabric before the reversal onto the model's m there;
    "record": a* minimises the misfit over the whole record (steady state and after the reversal).
    Rings without contacts in some frame are dropped (all the numbers use the same rings).
    """
    if variant not in FABRIC_NAMES:
        raise ValueError(f"fabric variant {variant!r}: expected one of {sorted(FABRIC_NAMES)}")
    if a_star_rule not in A_STAR_RULES:
        raise ValueError(f"a* rule {a_star_rule!r}: expected one of {A_STAR_RULES}")
    steps_all = np.array(sorted(fabric["step"].unique()))
    steady = protocol.steady_mask(steps_all, proto)
    after = steps_all >= proto.phases[proto.i_rev]["step_start"]
    if not steady.any() or after.sum() < 2:
        warnings.warn(f"{int(steady.sum())} contact frame(s) in the steady state and {int(after.sum())} after the "
                      "reversal: m against fabric needs >= 1 and >= 2", stacklevel=2)
        return None
    a = proto.paper_frame(_pivot(fabric, f"{FABRIC_NAMES[variant]}F_rt", steps_all))
    r = fabric.groupby("ring")["r_mid"].first().sort_index().to_numpy()
    keep = np.isfinite(a[steady | after]).all(axis=0)
    a, r = a[:, keep], r[keep]
    use = steady | after
    theta_acc = protocol.theta_acc_of_steps(proto, steps_all[use])
    sol = stz.solve(make_params(values, data), data.cell, m0=data.m0, segments=data.segments, tau=theta_acc,
                    radii=r, rtol=rtol)
    m_ss = sol.m[steady[use]].mean(axis=0)         # the model's m in the steady window (prepared negative)
    a_ss = np.nanmean(a[steady], axis=0)
    if a_star_rule == "steady":
        a_star = fabric_to_m.a_star_from_steady(a_ss, m_ss)
    else:
        a_star = fabric_to_m.a_star_from_transient(a[use], sol.m)
    m_ideal = fabric_to_m.m_steady(r, r_f, -1, data.cell, make_params(values, data))
    a_star_ideal = fabric_to_m.a_star_from_steady(a_ss, m_ideal)
    t_after = theta_acc[after[use]]
    strain = local_strain_at(disp, proto, r, steps_all[after], keep, torque, (values, data, r_f))
    return MSeries(variant=variant, a_star_rule=a_star_rule, a_star=a_star, a_star_ideal=a_star_ideal, r=r,
                   steps=steps_all[after], theta_acc=t_after, travel_d=(t_after - proto.t_rev) * data.cell.r_in / d,
                   m_dem=fabric_to_m.m_dem(a[after], a_star), m_model=sol.m[after[use]],
                   m_pre=fabric_to_m.m_dem(a_ss, a_star), strain=strain)


def model_m(values: dict, data: FitData, theta_acc, r, rtol: float = 1e-5) -> np.ndarray:
    return stz.solve(make_params(values, data), data.cell, m0=data.m0, segments=data.segments, tau=theta_acc,
                     radii=r, rtol=rtol).m


def lambda_from_fabric(s: MSeries, values: dict, data: FitData) -> float:
    """lambda that best maps the model's m onto m_DEM, the other parameters and a* held at the kinematic fit."""

    def cost(loglam):
        m = model_m({**values, "lam": float(np.exp(loglam))}, data, s.theta_acc, s.r, rtol=1e-4)
        return float(np.mean((m - s.m_dem) ** 2))

    res = minimize_scalar(cost, bounds=(np.log(1e-4), np.log(0.5)), method="bounded", options={"xatol": 1e-3})
    return float(np.exp(res.x))


def m_tracking(ra) -> dict | None:
    """The primary series with its agreement, sign changes and lambda from fabric; the other variants'
    agreement; dense model lines for the figure."""
    if ra.fabric is None or ra.fit is None:
        return None
    d = ra.d_mean
    values, data = ra.fit.values, ra.data
    series = {}
    for v in FABRIC_NAMES:
        s = m_series(ra.fabric, values, data, ra.proto, d, ra.fit.r_f, ra.disp, variant=v, torque=ra.torque)
        if s is not None:
            series[v] = s
    best = series.get(PRIMARY["variant"])
    if best is None:
        return None
    out = {"weighting": best.variant, "a_star": best.a_star, "a_star_ideal": best.a_star_ideal, "r": best.r,
           "travel_d": best.travel_d, "m_dem": best.m_dem, "m_model": best.m_model, "theta_acc": best.theta_acc,
           "agreement": agreement(best.m_model, best.m_dem), "series": best,
           "sign_change_dem_d": [sign_change_travel(best.travel_d, best.m_dem[:, j]) for j in range(best.r.size)],
           "sign_change_model_d": [sign_change_travel(best.travel_d, best.m_model[:, j])
                                   for j in range(best.r.size)]}
    # the strain-driven view (kinematic STZ, relax on any strain, the flip test: compare.study.mverdict); the
    # skill table's relax clock is the signed plastic strain too (local_strain_at with the torque)
    out["drive"] = strain_drive(ra, PRIMARY["variant"])
    out["clock"] = "signed plastic strain" if ra.torque is not None and len(ra.torque) else "signed total strain"
    out["lam_fabric"] = lambda_from_fabric(best, values, data)
    out["m_model_lam_fabric"] = model_m({**values, "lam": out["lam_fabric"]}, data, best.theta_acc, best.r)
    theta_acc_dense = ra.proto.t_rev + np.linspace(0, best.theta_acc.max() - ra.proto.t_rev, 200)
    out["m_model_dense"] = model_m(values, data, theta_acc_dense, best.r)
    out["travel_model_d"] = (theta_acc_dense - ra.proto.t_rev) * data.cell.r_in / d
    out["variants"] = {k: {"a_star": s.a_star, "a_star_ideal": s.a_star_ideal, **agreement(s.m_model, s.m_dem)}
                       for k, s in series.items()}
    return out
