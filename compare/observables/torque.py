"""Wall torque and wall travel: the paper's Fig. 3 axes, the steady torque, how the torque recovers (pure)."""
from __future__ import annotations

import numpy as np

__all__ = ["accumulated_rotation", "normalised_torque", "recovery_first_sample", "recovery_window_mean",
           "steady_torque", "wall_travel", "wall_travel_d"]


def wall_travel(time, omega: float, r_drive: float):
    """The x-axis of Fig. 3: omega r t (m), omega the magnitude of the steady rotation rate and r the drive
    radius (the centres of the glued inner layer, where the wall speed is imposed; not the smooth wall behind
    them). Time-based like the paper's axis, so a stop takes up its duration."""
    return abs(omega) * r_drive * np.asarray(time, dtype=float)


def wall_travel_d(time, omega: float, r_drive: float, d: float):
    """Wall travel in grain diameters, omega r_drive t / d (`wall_travel` / d): the one travel axis of the
    observations, the checks and the figures (time-based, so within a shear phase it equals |Theta| r / d)."""
    return wall_travel(time, omega, r_drive) / d


def accumulated_rotation(theta):
    """Accumulated |Theta| along a series of signed wall angles (rad): the STZ model's clock (eqs. 19-20)."""
    theta = np.asarray(theta, float)
    return np.concatenate([[0.0], np.cumsum(np.abs(np.diff(theta)))]) if theta.size else theta


def steady_torque(torque, mask=None) -> float:
    """Mean torque over the rows in mask (the steady part of a shear phase); its magnitude."""
    t = np.asarray(torque, dtype=float)
    t = t if mask is None else t[np.asarray(mask)]
    if t.size == 0:
        raise ValueError("no torque samples in the steady window")
    return float(abs(np.mean(t)))


def normalised_torque(time, torque, omega: float, r_drive: float, steady: float):
    """(omega r_drive t, torque / steady torque): Fig. 3's axes."""
    if not steady > 0:
        raise ValueError(f"steady torque must be positive, got {steady}")
    return wall_travel(time, omega, r_drive), np.asarray(torque, dtype=float) / steady


def recovery_first_sample(travel_d, torque_norm, fraction: float = 0.9) -> float:
    """Travel (d) from the first sample to the first sample whose torque / steady reaches `fraction`
    (positive for the drive): the report's "travel to 90 % of steady torque". NaN if it never does."""
    travel_d, torque_norm = np.asarray(travel_d, float), np.asarray(torque_norm, float)
    hit = np.nonzero(torque_norm >= fraction)[0]
    return float(travel_d[hit[0]] - travel_d[0]) if hit.size else float("nan")


def recovery_window_mean(travel_d, torque_norm, window_d: float, fraction: float = 0.95) -> float | None:
    """Travel (d) to the end of the first window of `window_d` (sliding by window_d / 5 from travel 0) whose
    mean torque / steady reaches `fraction`: the checks' windowed recovery (robust to a torque that comes in
    bursts). travel_d counts from the reversal; None if no window does."""
    travel_d, torque_norm = np.asarray(travel_d, float), np.asarray(torque_norm, float)
    for t0 in np.arange(0.0, max(travel_d.max() - window_d, 0.0) + 1e-12, window_d / 5):
        w = (travel_d >= t0) & (travel_d < t0 + window_d)
        if w.any() and torque_norm[w].mean() >= fraction:
            return float(t0 + window_d)
    return None
