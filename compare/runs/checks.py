"""Post-run checks of a DEM run (overlap, inertial number, steady ring profile): an analysis stage.

The pipeline runs them on every finished run and writes ``analysis/checks.json`` beside the run's tables;
the runner does not (it records only what LIGGGHTS' own log says). They read the run's cached tables
(compare.runs.tables: rings, stress) and the contact dump only for the overlaps, and use the protocol's windows
(compare.runs.protocol), so each observable is computed once.
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from dem_inputs.lid import read_lid
from dem_inputs.log import read_log
from dem_inputs.meta import liggghts_time_s

from compare.geometry import Rings
from compare.observables.rings import ring_shear_strain
from compare.observables.torque import recovery_window_mean, wall_travel_d
from compare.runs import tables
from compare.runs.closure import torque_closure_check, zz_closure_check
from compare.runs.slices import depth_profile, stress_slices, wall_terms
from compare.runs.stops_lid import lid_check, stops_check
from compare.runs.protocol import (
    JAM_THRESHOLD,
    protocol_of,
    rings_below,
    steady_mask,
    steady_profile,
    steady_torque_last_quarter,
)
from compare.runs.run import Run
from compare.stats.stationarity import (
    StationarityError,
    preparation_stationarity,
    preparation_window,
    set_verdict,
)


def inertial_number(shear_rate: float, d: float, pressure: float, density: float) -> float:
    """I = gamma_dot d / sqrt(P / rho_s): below ~1e-2 the flow is quasi-static (GDR MiDi 2004)."""
    return shear_rate * d / math.sqrt(pressure / density)


def inertial_numbers(r_mid: np.ndarray, omega: np.ndarray, omega_wall: float, r_wall: float,
                     pressure: np.ndarray, d: float, density: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Inertial number at the wall layer and per ring, I = gamma_dot d / sqrt(P / rho) (GDR MiDi 2004).

    At the wall: gamma_dot = r (omega_wall - omega_1) / (r_mid_1 - r_wall), from the rigid wall layer (its
    centres at r_wall) to the centre of ring 1, with ring 1's pressure; the slip at the wall counts as shear,
    so this is an upper bound. Per ring: gamma_dot = r |d omega / dr| (centred differences over the rings).
    Returns (I_wall, I_rings, gamma_dot_rings).
    """
    r_mid, omega, pressure = (np.asarray(a, float) for a in (r_mid, omega, pressure))
    r_edge = 0.5 * (r_wall + r_mid[0])
    rate_wall = r_edge * abs(omega_wall - omega[0]) / (r_mid[0] - r_wall)
    rates = r_mid * np.abs(np.gradient(omega, r_mid)) if len(r_mid) > 1 else np.full(len(r_mid), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        i_rings = np.where(pressure > 0, rates * d / np.sqrt(np.where(pressure > 0, pressure, 1.0) / density),
                           np.nan)
    i_wall = inertial_number(rate_wall, d, pressure[0], density) if pressure[0] > 0 else float("nan")
    return float(i_wall), i_rings, rates


def torque_recovery(torque: pd.DataFrame, before: dict, reverse: dict, omega: float, r_drive: float, d: float,
                    timestep: float, window_d: float = 0.25, within: float = 0.05) -> dict:
    """How the torque comes back after the reversal, against the steady torque before it.

    steady: `protocol.steady_torque_last_quarter` of `before` (a steady shear phase before the reversal); after:
    the same over `reverse`; the wall travel (`wall_travel_d`, d) from the reversal to the end of the first
    window of window_d d whose mean torque reaches (1 - within) of steady (`recovery_window_mean`). torque: the
    torque table (step, torque); phases are meta.json phase dicts. Pure.
    """
    steady = steady_torque_last_quarter(torque, before)
    after = steady_torque_last_quarter(torque, reverse)
    step, tq = torque["step"].to_numpy(float), torque["torque"].to_numpy(float)
    in_rev = (step >= reverse["step_start"]) & (step <= reverse["step_end"])
    travel = wall_travel_d((step[in_rev] - reverse["step_start"]) * timestep, omega, r_drive, d)
    # positive once the torque has turned with the drive
    reached = recovery_window_mean(travel, reverse["drive"] * tq[in_rev] / steady, window_d, 1 - within)
    return {"torque_steady_last_quarter": steady, "torque_end_of_reversal": after,
            "torque_end_of_reversal_over_steady": after / steady if steady > 0 else None,
            "reversal_travel_d": float(reverse["wall_travel_d"]),
            f"travel_d_to_{round(100 * (1 - within))}pct_of_steady": reached,
            "torque_recovery_rule": f"|mean| over the last quarter of each phase; travel to the first {window_d:g} d "
                                    f"window whose mean reaches {1 - within:g} of steady"}


def overlap_over_own_d(i1, i2, delta, radius: np.ndarray, mobile: np.ndarray) -> float:
    """Largest overlap / d of a mobile grain in one contact frame: delta / (2 r_k) over the mobile grains k
    of each pair; radius and mobile are indexed by atom id."""
    if not len(delta):
        return 0.0
    i1, i2 = np.asarray(i1).astype(int), np.asarray(i2).astype(int)
    r1 = np.where(mobile[i1], radius[i1], np.inf)
    r2 = np.where(mobile[i2], radius[i2], np.inf)
    return float((delta / (2 * np.minimum(r1, r2))).max())


def thermo_overlap_check(log_path: Path, phases: list, d_min: float) -> dict:
    """Largest pair overlap over d_min from the thermo column c_overlap_max of LIGGGHTS' log."""
    rows = read_log(log_path).thermo_column("c_overlap_max") if log_path.is_file() else []
    settle_end = next((ph.step_end for ph in phases if ph.kind == "settle"), 0)
    ovl = [v for _, v in rows if v > 0]
    after = [v for s, v in rows if v > 0 and s > settle_end]
    # every thermo step: max pair overlap / d_min, an upper bound of overlap / the grain's own d
    return {"max_overlap_over_d": max(ovl) / d_min if ovl else None,
            "max_overlap_over_d_after_settle": max(after) / d_min if after else None,
            "overlap_reference": "max pair overlap (thermo, every thermo step) / d_min"}


def run_checks(run: Run, n_rings: int = 6, proto=None) -> dict:
    """Overlap, inertial number near the inner wall and the steady ring profile of a finished run.
    proto: the run's `protocol_of(meta)` if the caller has it (the pipeline), else computed here."""
    meta = run.meta
    checks = thermo_overlap_check(run.path / "log.liggghts", run.phases, meta["grains"]["d_min"])
    rings = run.cell.rings(n_rings)
    checks["ring_edges"] = np.append(rings.r_lo, rings.r_hi[-1]).tolist()
    has_p, has_c = "particles" in run.dumps, "contacts" in run.dumps
    if has_p and has_c:
        checks.update(contact_overlap_check(run))
    try:
        proto = proto or protocol_of(meta)
    except ValueError:
        return checks            # no reversal: no steady window defined (protocol.steady_mask)
    if "torque" in run.dumps:
        # Steady torque from the preparation (its last quarter is 1.5 d of travel in the default cell; the
        # restart's is a quarter of a d, too short for a torque that comes in bursts).
        checks.update(torque_recovery(run.torque_series(), proto.phases[0], proto.phases[proto.i_rev],
                                      proto.omega, meta["drive"]["r_drive"], meta["grains"]["d_mean"],
                                      meta["timestep"], window_d=0.5))
    checks.update(stops_check(run))
    if not has_p:
        return checks
    checks["stationarity"] = stationarity_check(run, n_rings)
    checks.update(ring_strain_check(tables.rings(run, n_rings=n_rings), rings, meta))
    stress = tables.stress(run, n_rings=n_rings) if has_c else None
    checks.update(steady_flow_checks(run, rings, proto, tables.rings(run, n_rings=n_rings), stress))
    if stress is not None:
        checks.update(stress_closure_checks(run, rings, proto, stress))
    return checks


def stress_closure_checks(run: Run, rings: Rings, proto, stress: pd.DataFrame) -> dict:
    """The torque and sigma_zz closure of the contact stress (compare.runs.closure, docs/stress.md)."""
    out = {}
    if "torque" in run.dumps:
        out.update(torque_closure_check(stress, tables.torque(run), proto, rings, run.cell.fill_height))
    lid_rows = read_lid(run.path / run.meta["dumps"]["lid"]["files"][0]) if "lid" in run.dumps else None
    out.update(zz_closure_check(run, stress, proto, rings, lid_rows))
    slices = stress_slices(run, proto, rings.n, lid_rows=lid_rows)
    out.update(depth_profile(slices, proto, wall_terms(out, slices)))
    out.update(lid_check(run, lid_rows))
    return out


def contact_overlap_check(run: Run) -> dict:
    """Exact overlap / own d in every contact frame (radii by id from the last particle frame)."""
    parts = run.particles()
    last = parts[len(parts) - 1] if len(parts) else None
    if last is None or not len(last):
        return {}
    ids = last["id"].astype(int)
    radius = np.full(ids.max() + 1, np.inf)
    mobile = np.zeros(ids.max() + 1, bool)
    radius[ids] = last["radius"]
    mobile[ids] = np.isin(last["type"], run.meta["types"]["mobile"])
    per_frame = [(c.step, overlap_over_own_d(c["id1"], c["id2"], c["delta"], radius, mobile)) for c in run.contacts()]
    if not per_frame:
        return {}
    s_max, v_max = max(per_frame, key=lambda t: t[1])
    return {"max_overlap_over_own_d_contact_frames": v_max, "max_overlap_over_own_d_step": s_max,
            "contact_frames": len(per_frame)}


def steady_flow_checks(run: Run, rings: Rings, proto, ring_table: pd.DataFrame, stress: pd.DataFrame | None) -> dict:
    """The steady ring profile (`protocol.steady_profile` of the rings table, the one the analysis uses), the
    rings below 1 % of the wall, and the inertial numbers from the steady contact pressure (stress table)."""
    meta = run.meta
    gr, g = meta["grains"], meta["geometry"]
    d = gr["d_mean"]
    try:
        prof = steady_profile(ring_table, meta, proto)
    except ValueError:
        return {}
    rel = prof["omega_norm"].to_numpy(float)
    steps = ring_table["step"].to_numpy()[steady_mask(ring_table["step"], proto)]
    out = {"steady_window_steps": [int(steps.min()), int(steps.max())],
           "steady_ring_omega_over_wall": rel.tolist(), "steady_rings_below_1pct": rings_below(rel, JAM_THRESHOLD)}
    # Local shear rate r d(omega)/dr at the boundary of rings 1 and 2 (the wall-ring-1 difference would
    # count the slip at the rough wall as shear).
    r_mid = rings.r_mid
    shear_rate = rings.r_hi[0] * abs(rel[0] - rel[1]) * proto.omega / (r_mid[1] - r_mid[0])
    ring_p = steady_ring_pressure(stress, proto, rings.n) if stress is not None else None
    pressure, how = None, None
    if ring_p is not None:
        pressure, how = ring_p[1], "contact stress in rings 1-2 (steady window)"
    if (pressure is None or not pressure > 0) and "packing_fraction" in gr and "gravity" in meta:
        pressure = gr["packing_fraction"] * gr["density"] * meta["gravity"] * g["fill_height"] / 2
        how = "hydrostatic phi rho g H/2"
    if pressure is None or not pressure > 0:
        out["inertial_number_inner"] = None
        out["inertial_number_inputs"] = {"why_none": "no contact dump and no hydrostatic pressure in meta.json"}
        return out
    out["inertial_number_inner"] = inertial_number(shear_rate, d, pressure, gr["density"])
    out["inertial_number_inputs"] = {"shear_rate": shear_rate, "pressure": pressure, "pressure_from": how,
                                     "shear_rate_from": "rings 1-2: r (omega_1 - omega_2) / dr"}
    if ring_p is not None:
        w = proto.relative_to(proto.omega, proto.phase_before)      # signed wall angular velocity
        out.update(_wall_and_ring_inertial_numbers(ring_p[0], rings, rel * w, w, meta["drive"]["r_drive"], d,
                                                   gr["density"]))
    return out


def steady_ring_pressure(stress: pd.DataFrame, proto, n_rings: int) -> tuple[np.ndarray, float] | None:
    """Love-Weber pressure of every ring, mean over the steady frames (NaN where a ring has no contact), and the
    volume-weighted mean pressure of rings 1-2 averaged over those frames; None without a steady contact frame."""
    st = stress[steady_mask(stress["step"], proto) & (stress["n_contacts"] > 0)]
    if st.empty:
        return None
    piv = st.pivot_table(index="step", columns="ring", values="pressure").reindex(columns=range(n_rings))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # a ring without any contact: NaN, as documented
        per_ring = np.nanmean(piv.to_numpy(float), axis=0)
    inner = st[st["ring"] < 2]
    by_step = (inner["pressure"] * inner["volume"]).groupby(inner["step"]).sum()
    return per_ring, float((by_step / inner["volume"].groupby(inner["step"]).sum()).mean())


STRAIN_MIN = 1.0      # a fabric reorients over a shear strain of order 1 (Aarons, Sun & Sundaresan 2010)


def ring_strain_check(ring_table: pd.DataFrame, rings: Rings, meta: dict) -> dict:
    """checks keys ring_strain_prepare (each ring's shear strain gamma over the preparation,
    `observables.rings.ring_shear_strain`), ring_strained (gamma >= STRAIN_MIN per ring), rings_strained (how
    many). A ring below it hardly moved: its "steady" fabric is the pouring fabric. Pure."""
    try:
        s0, s1, _ = preparation_window(meta)
    except StationarityError as exc:
        return {"ring_strain_why_none": str(exc)}
    sel = ring_table[(ring_table["step"] >= s0) & (ring_table["step"] <= s1)]
    piv = sel.pivot_table(index="step", columns="ring", values="omega").reindex(columns=range(rings.n))
    if len(piv) < 2:
        return {"ring_strain_why_none": f"fewer than two particle frames in the preparation (steps {s0}..{s1})"}
    gamma = ring_shear_strain(rings.r_mid, piv.to_numpy(float), piv.index.to_numpy(float) * meta["timestep"])
    ok = [bool(g >= STRAIN_MIN) for g in gamma]
    return {"ring_strain_prepare": [None if not np.isfinite(g) else float(g) for g in gamma],
            "ring_strained": ok, "rings_strained": int(sum(ok)),
            "ring_strain_rule": f"gamma = 2 |integral of eps_rtheta dt| over the preparation, eps_rtheta = "
                                f"-(r/2) d omega/dr (the rings table, centred differences); strained: gamma >= "
                                f"{STRAIN_MIN:g}"}


def stationarity_check(run: Run, n_rings: int) -> dict:
    """compare.stats.stationarity over the run's preparation: {"verdict", "table" (records)} or {"error": why}."""
    fabric = tables.fabric(run, n_rings=n_rings) if "contacts" in run.dumps else None
    try:
        table, verdict = preparation_stationarity(tables.rings(run, n_rings=n_rings), fabric, run.meta)
    except StationarityError as exc:
        return {"error": f"{run.path}: the preparation cannot be tested for a steady state: {exc}"}
    return {"verdict": verdict, "table": table.to_dict(orient="records")}


REPLICA_KEYS = ("inertial_number_wall", "rings_strained", "max_overlap_over_d_after_settle",
                "torque_steady_last_quarter", "torque_end_of_reversal_over_steady", "travel_d_to_95pct_of_steady")


def replica_table(metas: list[dict], checks: list[dict], keys=REPLICA_KEYS) -> pd.DataFrame:
    """One row per run (replica) with grains, steps, wall time, grain-steps/s, the steady ring profile, the
    stationarity verdict (the run's within-run test) and `keys` of its checks; then rows "mean" and "scatter"
    (sample standard deviation) per base scene, the "mean" row's stationarity the set's verdict
    (`stationarity.set_verdict`: the test over replicas). Pure: meta.json dicts and checks dicts in."""

    rows = []
    for m, c in zip(metas, checks):
        perf = m.get("performance", {})
        row = {"base": m["scene"].get("base", m["scene"]["name"]), "run": m["scene"]["name"],
               "replica": m["scene"].get("replica"), "n_mobile": m["grains"]["n_mobile"],
               "steps": m["total_steps"], "wall_time_s": perf.get("wall_time_s"),
               "loop_time_s": liggghts_time_s(m),
               "grain_steps_per_s": perf.get("grain_steps_per_s")}
        for k in keys:
            row[k] = c.get(k)
        for i, v in enumerate(c.get("steady_ring_omega_over_wall") or []):
            row[f"omega_ring{i + 1}_over_wall"] = v
        st = c.get("stationarity", {})
        row["stationary"] = st["verdict"]["stationary"] if "verdict" in st else None
        row["_stationarity"] = st
        rows.append(row)
    tab = pd.DataFrame(rows)
    out = []
    for base, grp in tab.groupby("base", sort=False):
        out.append(grp.drop(columns="_stationarity"))
        num = grp.drop(columns=["base", "run", "replica", "stationary", "_stationarity"]).apply(pd.to_numeric,
                                                                                                errors="coerce")
        mean, sd = num.mean(), num.std(ddof=1) if len(grp) > 1 else num.mean() * float("nan")
        out.append(pd.DataFrame([{"base": base, "run": "mean", **mean.to_dict(),
                                  "stationary": set_verdict(list(grp["_stationarity"]))["stationary"]},
                                 {"base": base, "run": "scatter", **sd.to_dict()}]))
    return pd.concat(out, ignore_index=True)


def _wall_and_ring_inertial_numbers(pressure: np.ndarray, rings: Rings, omega: np.ndarray, omega_wall: float,
                                    r_wall: float, d: float, density: float) -> dict:
    """checks keys inertial_number_wall, inertial_number_rings (steady window, contact pressure per ring)."""
    i_wall, i_rings, rates = inertial_numbers(rings.r_mid, omega, omega_wall, r_wall, pressure, d, density)
    return {"inertial_number_wall": None if not np.isfinite(i_wall) else i_wall,
            "inertial_number_rings": [None if not np.isfinite(v) else float(v) for v in i_rings],
            "inertial_number_wall_inputs": {
                "shear_rate_from": "wall layer (centres at r_drive) to ring 1: r (omega_wall - omega_1) / dr, "
                                   "slip counted as shear (an upper bound)",
                "pressure_from": "contact stress of each ring (steady window)",
                "ring_pressure": [float(v) for v in pressure], "ring_shear_rate": [float(v) for v in rates]}}
