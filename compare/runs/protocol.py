"""The protocol of one run as the analysis sees it: its phases, wall travel, steady windows (pure, no I/O).

Read from the phases in meta.json; written for "prepared in one direction, then reversed", with all signs flipped
when the reversal is negative, so the STZ fit always sees the paper's case (prepared negative, reversed positive).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

import stz

from compare.observables.torque import steady_torque

JAM_THRESHOLD = 0.01    # |omega| / omega_wall below which a ring counts as jammed ("rings below 1 %")
DRIVEN_OR_STOPPED = ("shear", "stop")     # the phases the protocol keeps: the wall driven or held still

@dataclass
class Protocol:
    phases: list            # shear and stop phases, in order
    segments: list          # signed rotation per phase (rad) or "stop", in the reversal's sign frame
    theta_acc_start: np.ndarray   # accumulated |Theta| at the start of each phase
    i_rev: int              # index of the reversal phase in `phases`
    sign: int               # drive of the reversal (+1 in the paper's case)
    omega: float            # inner wall angular velocity magnitude (rad/s)

    def relative_to(self, x, phase: dict):
        """A signed quantity (omega, u, torque, sigma_rtheta, F_rtheta) made positive for `phase`'s drive."""
        return (x if isinstance(x, pd.Series | pd.DataFrame) else np.asarray(x, float)) * phase["drive"]

    def paper_frame(self, x):
        """A signed quantity in the paper's frame: prepared negative, reversed positive (the one sign flip)."""
        return (x if isinstance(x, pd.Series | pd.DataFrame) else np.asarray(x, float)) * self.sign

    def omega_norm(self, omega, phase: dict):
        """Angular velocity in units of the wall's, positive for `phase`'s drive."""
        return self.relative_to(omega, phase) / self.omega

    @property
    def t_rev(self) -> float:
        return float(self.theta_acc_start[self.i_rev])

    @property
    def phase_before(self) -> dict:
        """The steady shear phase just before the reversal (after stops)."""
        for ph in reversed(self.phases[: self.i_rev]):
            if ph["kind"] == "shear":
                return ph
        raise ValueError("no shear phase before the reversal")

def protocol_of(meta: dict) -> Protocol:
    phases = [p for p in meta["phases"] if p["kind"] in DRIVEN_OR_STOPPED]
    first = next((i for i, p in enumerate(phases) if p["kind"] == "shear"), None)
    if first is None:
        raise ValueError("the run has no shear phase")
    phases = phases[first:]
    drives = [p["drive"] for p in phases]
    i_rev = None
    last = None
    for i, p in enumerate(phases):
        if p["kind"] != "shear":
            continue
        if last is not None and p["drive"] != last:
            i_rev = i
            break
        last = p["drive"]
    if i_rev is None:
        raise ValueError(f"the run has no reversal (drives {drives}); the STZ fit needs one")
    sign = int(phases[i_rev]["drive"])
    segments, theta_acc = [], [0.0]
    for p in phases:
        dth = sign * (p["theta_end"] - p["theta_start"])
        segments.append("stop" if p["kind"] == "stop" or dth == 0 else float(dth))
        theta_acc.append(theta_acc[-1] + abs(p["theta_end"] - p["theta_start"]))
    return Protocol(phases=phases, segments=segments, theta_acc_start=np.array(theta_acc[:-1]), i_rev=i_rev,
                    sign=sign,
                    omega=float(meta["drive"]["omega"]))

def stz_cell(meta: dict) -> stz.CouetteCell:
    """The STZ cell spans the centres of the glued layers: grains there move with the walls."""
    g = meta["geometry"]
    r_drive = meta["drive"]["r_drive"]
    return stz.CouetteCell(r_in=r_drive, r_out=g["r_out"] - (r_drive - g["r_in"]))

def theta_acc_of_steps(proto: Protocol, steps) -> np.ndarray:
    """Accumulated |Theta| (rad since the first shear) at the given steps; linear within a phase."""
    steps = np.asarray(steps, float)
    out = np.zeros(steps.shape)
    for i, p in enumerate(proto.phases):
        lo, hi = p["step_start"], p["step_end"]
        L = abs(p["theta_end"] - p["theta_start"])
        sel = steps >= lo
        out[sel] = proto.theta_acc_start[i] + L * np.clip((steps[sel] - lo) / max(hi - lo, 1), 0.0, 1.0)
    return out

def in_phase(steps, phase, second_half=False) -> np.ndarray:
    steps = np.asarray(steps)
    lo, hi = phase["step_start"], phase["step_end"]
    if second_half:
        lo = (lo + hi) // 2
    return (steps > lo) & (steps <= hi)

def steady_mask(steps, proto: Protocol) -> np.ndarray:
    """The steady state before the reversal: the second half of every shear phase before it that has the
    drive of the phase just before it (the preparation and the restart in the paper's protocol)."""
    steps = np.asarray(steps)
    drive = proto.phase_before["drive"]
    mask = np.zeros(steps.shape, bool)
    for p in proto.phases[: proto.i_rev]:
        if p["kind"] == "shear" and p["drive"] == drive:
            mask |= in_phase(steps, p, second_half=True)
    return mask

def last_quarter(steps, phase: dict) -> np.ndarray:
    """Rows of the last quarter of a phase (a meta.json phase dict), its end included."""
    steps = np.asarray(steps, float)
    s0, s1 = phase["step_start"], phase["step_end"]
    return (steps >= s0 + 0.75 * (s1 - s0)) & (steps <= s1)


def steady_torque_last_quarter(torque: pd.DataFrame, phase: dict) -> float:
    """|mean torque| over the last quarter of `phase`: the checks' steady torque (key
    "torque_steady_last_quarter", of the preparation), the reference of the windowed 95 % recovery; the report's
    replica-check table shows it. The analysis' "torque_steady" is `steady_torque_of` (a longer window)."""
    return steady_torque(torque["torque"].to_numpy(), last_quarter(torque["step"].to_numpy(), phase))


def rings_below(omega_norm, threshold: float = JAM_THRESHOLD) -> int:
    """How many rings of a steady profile (omega / omega_wall) move slower than `threshold` of the wall."""
    return int((np.abs(np.asarray(omega_norm, float)) < threshold).sum())


def steady_torque_of(torque: pd.DataFrame, proto: Protocol) -> float:
    """Magnitude of the mean torque over the steady state before the reversal (`steady_mask`)."""
    return steady_torque(torque["torque"].to_numpy(), steady_mask(torque["step"].to_numpy(), proto))

def batch_sem(x, n_batches=5) -> float:
    """Standard error of a correlated time series' mean by batch means."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size < 2 * n_batches:
        return float(np.std(x, ddof=1) / np.sqrt(max(x.size, 1))) if x.size > 1 else float("nan")
    b = np.array([c.mean() for c in np.array_split(x, n_batches)])
    return float(b.std(ddof=1) / np.sqrt(n_batches))

def steady_profile(rings: pd.DataFrame, meta: dict, proto: Protocol) -> pd.DataFrame:
    """Mean ring angular velocity over the steady state before the reversal (`steady_mask`).

    omega_norm is in units of the wall's angular velocity and positive for the drive of that phase.
    """
    ph = proto.phase_before
    sel = rings[steady_mask(rings["step"], proto)]
    if sel.empty:
        raise ValueError(f"no particle frame in the steady state before the reversal (phase {ph['name']!r})")
    rows = []
    for ring, g in sel.groupby("ring"):
        w = proto.omega_norm(g["omega"].to_numpy(), ph)
        rows.append({"ring": ring, "r_mid": g["r_mid"].iloc[0], "omega_norm": np.nanmean(w),
                     "omega_norm_sem": batch_sem(w), "n_frames": len(g)})
    return pd.DataFrame(rows)

def time_of_theta_acc(theta_acc, proto: Protocol, meta: dict) -> np.ndarray:
    """DEM time (s) at accumulated |Theta| theta_acc during shear phases (stops take time but no rotation)."""
    dt = meta["timestep"]
    theta_acc = np.asarray(theta_acc, float)
    out = np.full(theta_acc.shape, np.nan)
    for i, p in enumerate(proto.phases):
        if p["kind"] != "shear":
            continue
        t0 = proto.theta_acc_start[i]
        L = abs(p["theta_end"] - p["theta_start"])
        sel = (theta_acc >= t0) & (theta_acc <= t0 + L) & np.isnan(out)
        out[sel] = p["step_start"] * dt + (theta_acc[sel] - t0) / proto.omega
    return out
