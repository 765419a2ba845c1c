"""Which stress law do the grains follow: eq. 15 (1/r) or torque balance (1/r^2)? (no I/O)"""
from __future__ import annotations

import numpy as np

from . import analysis


def stress_law_check(ra) -> dict | None:
    """Steady sigma_rtheta(r) against A/r (eq. 15) and A/r^2 (torque balance); power-law exponent."""
    if ra.stress is None:
        return None
    ph = ra.proto.phase_before
    st = ra.stress[analysis.steady_mask(ra.stress["step"], ra.proto)]
    if st.empty:
        return None
    g = st.groupby("ring")
    r = g["r_mid"].first().to_numpy()
    sig = g["sigma_rt"].mean().to_numpy() * ph["drive"]
    sem = np.array([analysis.batch_sem(x.to_numpy() * ph["drive"]) for _, x in g["sigma_rt"]])
    ok = np.isfinite(sig) & (sig > 0)
    A1 = float(np.sum(sig[ok] / r[ok]) / np.sum(1 / r[ok] ** 2))
    A2 = float(np.sum(sig[ok] / r[ok] ** 2) / np.sum(1 / r[ok] ** 4))
    rms1 = float(np.sqrt(np.mean((sig[ok] - A1 / r[ok]) ** 2)))
    rms2 = float(np.sqrt(np.mean((sig[ok] - A2 / r[ok] ** 2) ** 2)))
    X = np.vstack([np.ones(ok.sum()), np.log(r[ok])]).T
    coef, *_ = np.linalg.lstsq(X, np.log(sig[ok]), rcond=None)
    resid = np.log(sig[ok]) - X @ coef
    dof = max(ok.sum() - 2, 1)
    cov = np.linalg.inv(X.T @ X) * (resid @ resid) / dof
    out = {"r": r.tolist(), "sigma_rt": sig.tolist(), "sigma_rt_sem": sem.tolist(), "A1": A1, "A2": A2,
           "rms_1_over_r": rms1, "rms_1_over_r2": rms2, "k": float(-coef[1]), "k_se": float(np.sqrt(cov[1, 1])),
           "torque_sigma": None}
    if ra.obs and "torque_steady" in ra.obs:
        H = ra.meta["geometry"]["fill_height"]
        out["torque_sigma"] = abs(ra.obs["torque_steady"]) / (2 * np.pi * ra.cell.r_in ** 2 * H)
    return out
