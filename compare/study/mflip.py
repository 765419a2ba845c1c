"""The flip test across the replicas of one scene, free of a* (no I/O): per ring, the strain since the
reversal at which a_rt changes sign, against what STZ and the relax null predict (``compare.models.flip``).

Measured: the plastic (and the total) strain at the flip of a_rt (no a*: a sign change is scale-free).
Predicted, per ring:
    stz            eq. 18/20 along the ring's measured plastic strain and stress, from the model's own steady m
                   (lambda of the kinematic fit);
    stz_fabric     the same with lambda fitted to the fabric on the other replicas;
    stz_model      the fitted STZ model's own flip, in its own predicted plastic strain (flow and m together);
    relax          eps_c ln 2, one constant (eps_c fitted on the other replicas).
lambda_flip: eps_flip = lambda f(s, m0) through the origin (f = ln(1 - s m0)/s, s the ring's median stress
before its flip, m0 the model's steady m): a second estimate of lambda; radial trends: does the flip strain
grow outward (STZ: yes, the stress falls outward), measured and STZ-predicted.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from compare.models import flip as F


@dataclass
class FlipResult:
    r: list                        # per replica, ring radii
    measured: list                 # per replica, plastic flip strain per ring (NaN: no flip in the record)
    measured_total: list
    measured_travel_d: list        # wall travel at the flip (d)
    predicted: dict                # model -> per replica, flip strain per ring
    misfit: dict                   # model -> flip.FlipMisfit (mean ln measured/predicted, interval)
    lambda_flip: object            # flip.FlipLambda or None
    trend_measured: object         # flip.RadialTrend or None
    trend_stz: object
    notes: list
    resolution: float = float("nan")   # median over flipped rings of (frame spacing in strain at the flip) / flip


def _spacing_at(eps_pl, flips) -> list:
    """Per ring, the plastic strain between the two frames that bracket its flip, over the flip strain."""
    out = []
    for j, y in enumerate(flips):
        if not (np.isfinite(y) and y > 0):
            continue
        e = eps_pl[:, j]
        k = int(np.clip(np.searchsorted(np.maximum.accumulate(e), y), 1, e.size - 1))
        out.append(abs(e[k] - e[k - 1]) / y)
    return out


def _s_before_flip(eps_pl, s, flips) -> np.ndarray:
    """Per ring, the median measured stress over the frames up to its flip (all frames when none)."""
    out = []
    for j in range(s.shape[1]):
        sel = eps_pl[:, j] <= flips[j] if np.isfinite(flips[j]) else np.ones(s.shape[0], bool)
        out.append(float(np.median(s[sel, j])) if sel.any() else float(np.median(s[:, j])))
    return np.array(out)


def _try(what, fn, notes):
    try:
        return fn()
    except ValueError as exc:
        notes.append(f"{what}: {exc}")
        return None


def flip_test(drives, params: dict, level: float = 0.95) -> FlipResult:
    """The flip test of the replicas' StrainDrives with the out-of-sample params of ``mverdict``."""
    meas, meas_tot, travel, f_all, spacing = [], [], [], [], []
    pred = {"stz": [], "stz_fabric": [], "stz_model": [], "relax": []}
    for i, d in enumerate(drives):
        e, s = d.eps_pl[1:], d.s[1:]
        y = F.flip_strains(e, d.a_rt)
        meas.append(y)
        spacing += _spacing_at(e, y)
        meas_tot.append(F.flip_strains(d.eps[1:], d.a_rt))
        travel.append(F.flip_strains(np.broadcast_to(d.travel_d[:, None], d.a_rt.shape), d.a_rt))
        pred["stz"].append(F.flip_strain_integrated(d.eps_pl, d.s, d.m_stz_steady, d.lam_kin))
        pred["stz_fabric"].append(F.flip_strain_integrated(d.eps_pl, d.s, d.m_stz_steady, params["lambda_fab"][i]))
        pred["stz_model"].append(F.flip_strains(d.eps_pl_stz[1:], d.m_stz, window=1, hold=0))
        pred["relax"].append(np.full(y.shape, F.flip_strain_relax(params["eps_c"][i])))
        f_all.append(F.flip_factor(_s_before_flip(e, s, y), d.m_stz_steady))
    groups = np.concatenate([np.full(d.a_rt.shape[1], i) for i, d in enumerate(drives)])
    g = groups if len(drives) >= 2 else None
    y_all, r_all = np.concatenate(meas), np.concatenate([d.r for d in drives])
    notes = []
    n_flip = int(np.isfinite(y_all).sum())
    if n_flip < y_all.size:
        notes.append(f"{y_all.size - n_flip} of {y_all.size} rings do not flip within the record")
    misfit = {}
    for k, v in pred.items():
        got = _try(f"misfit {k}", lambda k=k, v=v: F.compare_flips(y_all, {k: np.concatenate(v)}, g, level), notes)
        if got:
            misfit[k] = got[k]
    lam = _try("lambda from the flips", lambda: F.fit_flip_lambda(y_all, np.concatenate(f_all), g, level), notes)
    t_meas = _try("radial trend (measured)", lambda: F.radial_trend(r_all, y_all, g, level), notes)
    t_stz = _try("radial trend (STZ)", lambda: F.radial_trend(r_all, np.concatenate(pred["stz"]), g, level), notes)
    return FlipResult([d.r for d in drives], meas, meas_tot, travel, pred, misfit, lam, t_meas, t_stz, notes,
                      float(np.median(spacing)) if spacing else float("nan"))


def flip_sentence(fr: FlipResult) -> str:
    """One sentence: which model's flip strains match the measured ones, with intervals."""
    if fr is None or not fr.misfit:
        return "Flip test: too few rings flip within the record for a comparison."
    parts = []
    for k, lab in (("stz", "STZ along the measured strain"), ("stz_fabric", "the same, lambda from the fabric"),
                   ("relax", "relax"), ("stz_model", "the fitted STZ model")):
        m = fr.misfit.get(k)
        if m is not None:
            parts.append(f"{lab} {math.exp(m.mean_log):.2f}x [{math.exp(m.lo):.2f}, {math.exp(m.hi):.2f}]")
    y = np.concatenate(fr.measured)
    y = y[np.isfinite(y)]
    rng_txt = f"{y.min():.3f}-{y.max():.3f}" if y.size else "-"
    res = (f", resolved to one frame: {100 * fr.resolution:.0f} % of the flip strain (median; not in the "
           "intervals)") if np.isfinite(fr.resolution) else ""
    out = (f"Flip test (a*-free): a_rt changes sign at plastic strains {rng_txt}{res}; measured / predicted flip "
           "strain (geometric mean [95 %]): " + "; ".join(parts) + ".")
    if fr.lambda_flip is not None:
        lf = fr.lambda_flip
        out += f" lambda from the flips {lf.value:.3g} [{lf.lo:.3g}, {lf.hi:.3g}]."
    if fr.trend_measured is not None:
        t = fr.trend_measured
        grows = "grows" if t.lo > 0 else ("falls" if t.hi < 0 else "has no resolved trend")
        out += (f" Outward, the measured flip strain {grows} (slope {t.slope:.3g} [{t.lo:.3g}, {t.hi:.3g}] per m")
        if fr.trend_stz is not None:
            out += f"; STZ predicts {fr.trend_stz.slope:.3g} [{fr.trend_stz.lo:.3g}, {fr.trend_stz.hi:.3g}]"
        out += ")."
    return out
