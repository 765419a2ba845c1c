"""Which stress law do the grains follow: eq. 15 (1/r), torque balance (1/r^2), or a power r^-k? (no I/O)"""
from __future__ import annotations

import numpy as np
import pandas as pd

from compare.observables.stress import power_exponent, torque_balance_sigma_rt
from compare.runs import protocol


def steady_sigma_rt(stress: pd.DataFrame, proto: protocol.Protocol):
    """Ring radii, mean sigma_rtheta over the steady state (positive for its drive) and its batch-means SEM."""
    ph = proto.phase_before
    st = stress[protocol.steady_mask(stress["step"], proto)]
    if st.empty:
        return None
    g = st.groupby("ring")
    r = g["r_mid"].first().to_numpy()
    sig = proto.relative_to(g["sigma_rt"].mean().to_numpy(), ph)
    sem = np.array([protocol.batch_sem(proto.relative_to(x.to_numpy(), ph)) for _, x in g["sigma_rt"]])
    return r, sig, sem


def power_law_fit(r, sig) -> dict:
    """sigma = A r^-k by least squares in log-log (rings with sigma > 0), and the one-parameter fits of
    A/r (eq. 15) and A/r^2 (torque balance with a bottom that carries no torque) with their RMS."""
    r, sig = np.asarray(r, float), np.asarray(sig, float)
    ok = np.isfinite(sig) & (sig > 0)
    if ok.sum() < 3:
        raise ValueError(f"a stress law needs sigma_rtheta > 0 in at least 3 rings, got {int(ok.sum())}")
    r, sig = r[ok], sig[ok]
    A1 = float(np.sum(sig / r) / np.sum(1 / r ** 2))
    A2 = float(np.sum(sig / r ** 2) / np.sum(1 / r ** 4))
    k, k_se = power_exponent(r, sig)             # the one log-log fit (the depth slices use it too)
    return {"A1": A1, "A2": A2, "rms_1_over_r": float(np.sqrt(np.mean((sig - A1 / r) ** 2))),
            "rms_1_over_r2": float(np.sqrt(np.mean((sig - A2 / r ** 2) ** 2))), "k": k, "k_se": k_se}


def stress_law_check(ra) -> dict | None:
    """The steady sigma_rtheta(r) of a run against the laws, and the wall stress from the torque."""
    if ra.stress is None:
        return None
    prof = steady_sigma_rt(ra.stress, ra.proto)
    if prof is None:
        return None
    r, sig, sem = prof
    out = {"r": r.tolist(), "sigma_rt": sig.tolist(), "sigma_rt_sem": sem.tolist(), **power_law_fit(r, sig),
           "torque_sigma": None}
    if ra.torque_steady is not None:
        # at the STZ cell's inner edge (r_drive, the glued layer's centres), the radius fig. 6 scales from
        out["torque_sigma"] = float(torque_balance_sigma_rt(ra.torque_steady, ra.cell.r_in, ra.fill_height))
    return out
