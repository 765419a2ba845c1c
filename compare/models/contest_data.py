"""What the held-out STZ-vs-NGF contest needs from one replica, as plain arrays (no I/O).

`replica_of(ra)` takes a `compare.study.analysis.RunAnalysis` apart into a `Replica`: the steady ring profile
(NGF's fitting data: omega, its SEM, the wall stress from the torque balance and the ring pressure), the wall
torque after the reversal (the first `TRAIN_TRAVEL_D` of wall travel is training data), the ring displacements
after the reversal and the torque of every restart after a stop, before and after the reversal (all held out),
and the elastic reloading slope of the wall torque at the reversal, from which both models take their stiffness
(`reloading_slope`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import ngf
from compare.models.stz_fit import FitData
from compare.observables.stress import torque_balance_sigma_rt
from compare.runs import protocol

TRAIN_TRAVEL_D = 1.0       # the reversal torque's training window (wall travel, grain diameters)
SLOPE_TRAVEL_D = 0.03      # the elastic reloading window after the reversal (grain diameters of wall travel)
SLOPE_MIN_SAMPLES = 3
PAPER_START = {"lam": 0.04, "gamma": 1000.0, "zeta": 100.0, "mu_over_sf": 100.0}


class ContestDataError(ValueError):
    """A replica lacks what the held-out contest needs (the error says what)."""


@dataclass(frozen=True)
class Restart:
    """A restart after a stop, in the direction of the shear before the stop. theta: wall rotation since its
    start (rad); torque: torque / steady torque, positive for its drive; theta_acc: accumulated |Theta| at its
    start (the STZ model's clock); sign: its drive in the paper frame; history: NGF's protocol from steady flow
    before the reversal up to its start (signed rotations in the paper frame and ("stop", seconds) pauses)."""

    theta: np.ndarray
    torque: np.ndarray
    theta_acc: float
    sign: int
    history: tuple


@dataclass(frozen=True)
class Replica:
    """One replica in the contest's units. Signs: every torque and omega is positive for the drive of the phase
    it belongs to (the steady profile: the drive before the reversal; the reversal torque: the new drive).

    r_in, r_out: NGF's domain (the mobile grains' edges, m); r, r_lo, r_hi: ring mids and edges (m); omega,
    omega_sem: steady ring angular velocity (rad/s); tau_in: steady wall stress at r_in (Pa, torque balance);
    p: (r, pressure) table (Pa); d, rho: grain diameter (m) and density (kg/m^3); omega_wall (rad/s).
    rev_theta, rev_torque: wall rotation since the reversal (rad) and torque / steady torque; train: the
    samples within TRAIN_TRAVEL_D. restart_theta, restart_torque: the same for the restart after a stop (None
    without one). stop_before_rev, stop_before_restart: those pauses (s). slope: the normalised elastic
    reloading slope d(T/T_ss)/dTheta at the reversal (1/rad) and slope_se its standard error; G (Pa) the
    shear modulus it implies in NGF's cell (`ngf.transient.shear_modulus_from_slope`). data: the STZ fit's
    FitData (cell, protocol segments, displacements since the reversal at data.r, data.theta)."""

    name: str
    r_in: float
    r_out: float
    r: np.ndarray
    r_lo: np.ndarray
    r_hi: np.ndarray
    omega: np.ndarray
    omega_sem: np.ndarray
    tau_in: float
    p: tuple
    d: float
    rho: float
    omega_wall: float
    rev_theta: np.ndarray
    rev_torque: np.ndarray
    train: np.ndarray
    restart_theta: np.ndarray | None
    restart_torque: np.ndarray | None
    restart_theta_acc: float | None      # accumulated |Theta| at the restart's start (the STZ model's clock)
    restart_sign: int                     # the restart's drive in the paper frame (-1 in the paper's protocol)
    stop_before_rev: float | None
    stop_before_restart: float | None
    slope: float
    slope_se: float
    G: float
    data: FitData
    stz_start: dict                       # the replica's own STZ fit (a start for the contest's fits, no more)
    restarts_after: tuple = ()            # every restart after a stop after the reversal (Restart), held out too

    @property
    def train_theta(self) -> np.ndarray:
        return self.rev_theta[self.train]

    @property
    def train_torque(self) -> np.ndarray:
        return self.rev_torque[self.train]


def reloading_slope(theta, torque_norm, window: float, min_samples: int = SLOPE_MIN_SAMPLES) -> tuple[float, float]:
    """The elastic reloading slope d(T/T_ss)/dTheta (1/rad) and its standard error: a least-squares line through
    the torque samples with wall rotation since the reversal theta <= window (rad), or through the first
    min_samples when fewer lie within it. Plastic flow within the window bends the curve down, so the slope, and
    any G from it, is a lower bound on the elastic stiffness (docs/ngf.md)."""
    theta, tq = np.asarray(theta, float), np.asarray(torque_norm, float)
    if theta.size < min_samples:
        raise ContestDataError(f"only {theta.size} torque sample(s) after the reversal; the reloading slope "
                               f"needs {min_samples}")
    n = max(int(np.sum(theta <= window)), min_samples)
    x, y = theta[:n], tq[:n]
    A = np.vstack([x - x.mean(), np.ones(n)]).T
    coef, res, *_ = np.linalg.lstsq(A, y, rcond=None)
    slope = float(coef[0])
    s2 = float(np.sum((y - A @ coef) ** 2)) / max(n - 2, 1)
    se = float(np.sqrt(s2 / np.sum((x - x.mean()) ** 2))) if n > 2 else float("nan")
    if not slope > 0:
        raise ContestDataError(f"the torque after the reversal does not rise in its first {n} samples (slope "
                               f"{slope:.3g} /rad): no elastic reloading slope to take G from")
    return slope, se


def steady_pressure(ra) -> tuple:
    """(r, pressure) per ring over the steady frames (the contact stress), the rings with a positive pressure;
    ContestDataError without a stress table or with fewer than 2 such rings."""
    if ra.stress is None:
        raise ContestDataError(f"{ra.name}: no contact stress table (NGF needs the ring pressure)")
    st = ra.stress[protocol.steady_mask(ra.stress["step"], ra.proto)]
    g = st.groupby("ring")
    p, r = g["pressure"].mean().to_numpy(), g["r_mid"].first().to_numpy()
    ok = np.isfinite(p) & (p > 0)
    if ok.sum() < 2:
        raise ContestDataError(f"{ra.name}: fewer than 2 rings with a positive steady pressure")
    return r[ok], p[ok]


def _restart(ra, data: FitData):
    """(theta since the restart, torque positive for its drive, accumulated |Theta| at its start, its sign in the
    paper frame, the pause before it) of the first shear phase before the reversal that follows a stop; Nones
    without one."""
    pr = ra.proto
    for i in range(1, pr.i_rev):
        if pr.phases[i]["kind"] == "shear" and pr.phases[i - 1]["kind"] == "stop":
            t0 = float(pr.theta_acc_start[i])
            t1 = t0 + abs(pr.phases[i]["theta_end"] - pr.phases[i]["theta_start"])
            x = data.torque_theta_acc
            sel = (x >= t0) & (x <= t1)
            if sel.sum() < 2:
                break
            sign = int(np.sign(pr.segments[i]))
            ph = pr.phases[i - 1]
            return (x[sel] - t0, sign * data.torque_norm[sel], t0, sign,
                    (ph["step_end"] - ph["step_start"]) * ra.meta["timestep"])
    return None, None, None, -1, None


def restarts_after_reversal(ra, data: FitData) -> tuple:
    """Every shear phase after the reversal that follows a stop and keeps the drive of the shear before the stop
    (the paper's protocol: one, "stop, positive again"), as Restarts with at least 2 torque samples."""
    pr, out = ra.proto, []
    history = [("stop", _pause(ra, pr.i_rev - 1))] if pr.phases[pr.i_rev - 1]["kind"] == "stop" else []
    for i in range(pr.i_rev, len(pr.phases)):
        ph = pr.phases[i]
        if ph["kind"] == "stop":
            history.append(("stop", _pause(ra, i)))
            continue
        t0 = float(pr.theta_acc_start[i])
        t1 = t0 + abs(ph["theta_end"] - ph["theta_start"])
        sign = int(np.sign(pr.segments[i]))
        prev = next((q for q in reversed(pr.phases[:i]) if q["kind"] == "shear"), None)
        if i > pr.i_rev and pr.phases[i - 1]["kind"] == "stop" and prev is not None and prev["drive"] == ph["drive"]:
            x = data.torque_theta_acc
            sel = (x >= t0) & (x <= t1)
            if sel.sum() >= 2:
                out.append(Restart(theta=x[sel] - t0, torque=sign * data.torque_norm[sel], theta_acc=t0, sign=sign,
                                   history=tuple(history)))
        history.append(sign * (t1 - t0))
    return tuple(out)


def _pause(ra, i: int) -> float:
    ph = ra.proto.phases[i]
    return (ph["step_end"] - ph["step_start"]) * ra.meta["timestep"]


def replica_of(ra) -> Replica:
    """The contest's view of one analysed replica (ContestDataError naming what is missing)."""
    data = ra.data
    if data is None or data.torque_theta_acc is None or ra.torque_steady is None:
        raise ContestDataError(f"{ra.name}: no torque series (the contest trains on the reversal torque)")
    g, gr = ra.meta["geometry"], ra.meta["grains"]
    r_in, r_out, d = float(g["r_mobile_lo"]), float(g["r_mobile_hi"]), ra.d_mean
    rings = ra.rings.groupby("ring")[["r_lo", "r_hi", "r_mid"]].first().sort_index()
    st = ra.steady.set_index("ring").loc[rings.index]
    w = ra.proto.omega
    after = data.torque_theta_acc >= data.t_rev
    rev_theta, rev_torque = data.torque_theta_acc[after] - data.t_rev, data.torque_norm[after]
    r_drive = float(ra.meta["drive"]["r_drive"])
    tau_in = float(torque_balance_sigma_rt(ra.torque_steady, r_in, ra.fill_height))
    slope, slope_se = reloading_slope(rev_theta, rev_torque, SLOPE_TRAVEL_D * d / r_drive)
    train = rev_theta <= TRAIN_TRAVEL_D * d / r_drive
    if train.sum() < 3:
        raise ContestDataError(f"{ra.name}: {int(train.sum())} torque sample(s) in the first {TRAIN_TRAVEL_D} d "
                               "after the reversal; the contest trains on them")
    rs_theta, rs_torque, rs_acc, rs_sign, rs_stop = _restart(ra, data)
    ph = ra.proto.phases[ra.proto.i_rev - 1]
    stop_rev = (ph["step_end"] - ph["step_start"]) * ra.meta["timestep"] if ph["kind"] == "stop" else None
    cell = ngf.Cell(r_in, r_out)
    return Replica(name=ra.name, r_in=r_in, r_out=r_out, r=rings["r_mid"].to_numpy(), r_lo=rings["r_lo"].to_numpy(),
                   r_hi=rings["r_hi"].to_numpy(), omega=st["omega_norm"].to_numpy() * w,
                   omega_sem=np.maximum(st["omega_norm_sem"].to_numpy() * w, 1e-12), tau_in=tau_in,
                   p=steady_pressure(ra), d=d, rho=float(gr["density"]), omega_wall=w, rev_theta=rev_theta,
                   rev_torque=rev_torque, train=train, restart_theta=rs_theta, restart_torque=rs_torque,
                   restart_theta_acc=rs_acc, restart_sign=rs_sign, stop_before_rev=stop_rev,
                   stop_before_restart=rs_stop, slope=slope, slope_se=slope_se,
                   G=ngf.transient.shear_modulus_from_slope(slope * tau_in, cell), data=data,
                   stz_start=dict(ra.fit.values) if ra.fit is not None else dict(PAPER_START),
                   restarts_after=restarts_after_reversal(ra, data))
