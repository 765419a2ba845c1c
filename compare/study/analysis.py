"""From one run's tables and metadata to what the fit and the report need (no file I/O here)."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pandas as pd

import stz
from compare.models.stz_fit import FitData, make_params
from compare.observables.torque import accumulated_rotation, recovery_first_sample, wall_travel_d
from compare.runs.protocol import JAM_THRESHOLD, Protocol, in_phase, rings_below, steady_torque_of


def fit_data(meta, disp: pd.DataFrame, torque: pd.DataFrame | None, proto: Protocol, cell: stz.CouetteCell,
             stress_law="1/r", torque_from="phase_before") -> FitData:
    """Assemble the fit's data: ring displacements since the reversal, torque from the phase before it."""
    d = disp.copy()
    piv_u = proto.paper_frame(d.pivot_table(index="step", columns="ring", values="u"))
    piv_th = proto.paper_frame(d.groupby("step")["theta_wall"].first())
    r_mid = d.groupby("ring")["r_mid"].first().to_numpy()
    keep = piv_u.columns[np.isfinite(piv_u.to_numpy()).all(axis=0)]
    theta = piv_th.loc[piv_u.index].to_numpy()
    after = theta > 0
    u = piv_u[keep].to_numpy()[after]
    r = r_mid[np.searchsorted(piv_u.columns, keep)]
    t_theta_acc = t_norm = None
    if torque is not None and len(torque):
        tq = torque.sort_values("step")
        theta_acc = accumulated_rotation(tq["theta"].to_numpy())
        ph = proto.phase_before
        t_ss = steady_torque_of(tq, proto)
        start = tq["step"].to_numpy() > ph["step_start"] if torque_from == "phase_before" else np.ones(len(tq), bool)
        t_theta_acc = theta_acc[start]
        t_norm = proto.paper_frame(tq["torque"].to_numpy()[start]) / t_ss
    return FitData(cell=cell, segments=proto.segments, t_rev=proto.t_rev, theta=theta[after], r=r, u=u,
                   torque_theta_acc=t_theta_acc, torque_norm=t_norm, m0=0.0, stress_law=stress_law)

def slipped(data: FitData, f: float) -> FitData:
    """The fit's data with the model's boundary turning at f times the wall (a slip layer between the wall
    and the first ring: f = ring 1's measured steady rotation rate over the wall's). Every rotation the model
    is driven or sampled at is scaled by f (segments, t_rev, theta, the torque's accumulated rotation); the
    measured displacements are not."""
    if not 0 < f <= 1:
        raise ValueError(f"slipped: the boundary's rotation per wall rotation must be in (0, 1], got {f!r}")
    seg = [x if isinstance(x, str) else float(x) * f for x in data.segments]
    tq = None if data.torque_theta_acc is None else np.asarray(data.torque_theta_acc, float) * f
    return dataclasses.replace(data, segments=seg, t_rev=data.t_rev * f, theta=np.asarray(data.theta) * f,
                               torque_theta_acc=tq)


def observations(rings: pd.DataFrame, torque: pd.DataFrame | None, meta: dict, proto: Protocol,
                 steady: pd.DataFrame, jam_threshold=JAM_THRESHOLD, window_d=1.0, transient_d=0.5) -> dict:
    """The paper's four observations, each as a number from the DEM.

    torque_steady is `protocol.steady_torque_of` (second half of every same-drive shear phase before the
    reversal): it normalises fig. 3, the fit's torque and the wall stress. Wall travel is
    `observables.torque.wall_travel_d`; the recovery is `recovery_first_sample` (90 %, one sample)."""
    d = meta["grains"]["d_mean"]
    r_drive = meta["drive"]["r_drive"]
    out = {"rings_jammed": rings_below(steady["omega_norm"], jam_threshold),
           "steady_omega_norm": steady["omega_norm"].tolist(), "jam_threshold": jam_threshold}
    rev = proto.phases[proto.i_rev]
    if torque is not None and len(torque):
        out.update(_torque_observations(torque, proto, d, r_drive, window_d))
    # transient flow after the reversal, in every ring, against the steady state before it
    sub = rings[in_phase(rings["step"].to_numpy(), rev)]
    if not sub.empty:
        t0 = rev["step_start"] * meta["timestep"]
        early_sub = sub[wall_travel_d(sub["time"] - t0, proto.omega, r_drive, d) <= transient_d]
        per_ring = []
        for _, row in steady.iterrows():
            w = proto.omega_norm(early_sub[early_sub["ring"] == row["ring"]]["omega"].to_numpy(), rev)
            per_ring.append({"ring": int(row["ring"]), "steady": float(row["omega_norm"]),
                             "transient": float(np.mean(w)) if w.size else float("nan"),
                             "jammed": bool(abs(row["omega_norm"]) < jam_threshold)})
        out["rings_after_reversal"] = per_ring
        out["transient_window_d"] = transient_d
    return out


def _torque_observations(torque: pd.DataFrame, proto: Protocol, d: float, r_drive: float, window_d: float) -> dict:
    """Steady torque, torque on restart and after the reversal over their first window_d of travel, and the
    travel to 90 % of the steady torque after the reversal."""
    tq = torque.sort_values("step")
    steps = tq["step"].to_numpy()
    T = tq["torque"].to_numpy()
    travel = wall_travel_d(tq["time"].to_numpy(), proto.omega, r_drive, d)
    t_ss = steady_torque_of(tq, proto)

    def early(phase):
        """torque / steady (positive for the phase's drive) over its first window_d, travel, all of it"""
        sel = in_phase(steps, phase)
        tr = travel[sel] - travel[sel][0] if sel.any() else travel[sel]
        w = sel.copy()
        w[sel] = tr <= window_d
        norm = proto.relative_to(T, phase) / t_ss
        return norm[w], travel[sel], norm[sel]

    same, _, _ = early(proto.phase_before)
    rv_early, rv_travel, rv_all = early(proto.phases[proto.i_rev])
    return {"torque_steady": float(t_ss),
            "torque_restart_same_over_steady": float(np.mean(same)),
            "torque_after_reversal_over_steady": float(np.mean(rv_early)),
            "travel_to_recover_90pct_d": recovery_first_sample(rv_travel, rv_all, 0.9),
            "window_d": window_d}


def model_curves(values: dict, data: FitData, proto: Protocol, radii, n_per_phase=120) -> dict:
    """Dense STZ curves over the whole protocol at `radii` (for the figures): theta_acc (accumulated |Theta|),
    theta, s_in, u, m, s."""
    parts = []
    for i, p in enumerate(proto.phases):
        t0 = proto.theta_acc_start[i]
        t1 = t0 + abs(p["theta_end"] - p["theta_start"])
        parts.append(np.linspace(t0, t1, n_per_phase if t1 > t0 else 1))
    theta_acc = np.unique(np.concatenate(parts))
    sol = stz.solve(make_params(values, data), data.cell, m0=data.m0, segments=data.segments,
                    tau=theta_acc, radii=np.asarray(radii, float), rtol=1e-6)
    return {"theta_acc": theta_acc, "theta": sol.theta, "s_in": sol.s_in, "u": sol.u, "m": sol.m, "s": sol.s}

@dataclass(frozen=True)
class RunAnalysis:
    """Everything the figures and the report need from one run. Frozen: the pipeline builds it from the run's
    tables, and each later stage (fit, model curves, m tracking, stress law) returns a new one
    (`dataclasses.replace`), so no reader sees a half-filled result."""

    name: str
    label: str
    run: object                    # compare.runs.run.Run (paths, theta_wall)
    meta: dict
    proto: Protocol
    cell: stz.CouetteCell
    rings: pd.DataFrame
    steady: pd.DataFrame
    disp: pd.DataFrame
    torque: pd.DataFrame | None
    fabric: pd.DataFrame | None    # fabric table (all weightings, see compare.runs.tables)
    stress: pd.DataFrame | None
    data: FitData | None = None
    fit: object = None             # FitResult
    curves: dict | None = None     # model_curves at ring mids
    m_track: dict | None = None    # see compare.models.tracking / pipeline
    obs: dict | None = None        # `observations`
    stress_law: dict | None = None
    checks: dict | None = None     # compare.runs.checks (overlap, inertial number, steady profile) + the log's counts

    @property
    def d_mean(self) -> float:
        """Mean grain diameter (m), the unit of wall travel."""
        return float(self.meta["grains"]["d_mean"])

    @property
    def fill_height(self) -> float:
        """Height of the grain column (m), from meta.json's geometry."""
        return float(self.meta["geometry"]["fill_height"])

    @property
    def torque_steady(self) -> float | None:
        """|Steady torque| before the reversal (N m), `protocol.steady_torque_of`; None without a torque series."""
        v = (self.obs or {}).get("torque_steady")
        return None if v is None else abs(float(v))
