"""The contact stress in depth slices of one run: P(z) and sigma_rtheta(r) per slice (issue 18).

Torque balance fixes only the depth-integrated sigma_rtheta ~ r^-2; whether every depth follows it, and whether
the pressure is flat in depth (a lid run: it should be, within 10 %), needs the stress per (slice, ring):
``stress_slices`` (cached table, compare.observables.stress.slice_ring_stress) and ``depth_profile`` (pure: the
steady window's P per slice, its flatness and the exponent k of sigma_rtheta = A r^-k per slice).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from compare.geometry import COMPONENTS
from compare.observables.stress import flatness, power_exponent, slice_ring_stress
from compare.runs.protocol import steady_mask
from compare.runs.table_cache import cached_table
from compare.runs.tables import _contact_geometry, _force      # the contact columns, read once there

N_SLICES = 4          # 3.5 d bed: slices of about 0.9 d
SLICE_COLUMNS = ["step", "time", "slice", "z_lo", "z_hi", "ring", "r_lo", "r_hi", "r_mid", "volume",
                 "n_contacts"] + [f"sigma_{c}" for c in COMPONENTS] + ["pressure"]


def bed_top(run, proto, lid_rows=None) -> float:
    """Top of the slices: the lid's mean height over the steady window (lid run), else z_bottom + fill_height."""
    z0 = run.cell.z_bottom or 0.0
    if lid_rows:
        z = [zz for s, _t, _f, zz in lid_rows if steady_mask([s], proto)[0]]
        if z:
            return float(np.mean(z))
    if not run.cell.fill_height:
        raise ValueError(f"{run.path}/meta.json: geometry.fill_height is missing, needed for the depth slices")
    return z0 + run.cell.fill_height


def slices_table(contacts, rings, z_edges, center, dt) -> pd.DataFrame:
    """One row per (frame, slice, ring) of the contact frames."""
    n_sl, blocks = len(z_edges) - 1, []
    for fr in contacts:
        x1, _, l, _ = _contact_geometry(fr)
        f = _force(fr)
        if f is None:
            raise ValueError(f"{fr.path}: the depth slices need the force columns (keyword force)")
        sig, p, vol, cnt = slice_ring_stress(f, l, x1, rings, z_edges, center)
        sl, rg = np.meshgrid(np.arange(n_sl), np.arange(rings.n), indexing="ij")
        blk = {"step": np.full(sl.size, fr.step, np.int64), "time": np.full(sl.size, fr.step * dt if dt else np.nan),
               "slice": sl.ravel(), "z_lo": z_edges[sl.ravel()], "z_hi": z_edges[sl.ravel() + 1],
               "ring": rg.ravel(), "r_lo": rings.r_lo[rg.ravel()], "r_hi": rings.r_hi[rg.ravel()],
               "r_mid": rings.r_mid[rg.ravel()], "volume": vol.ravel(), "n_contacts": cnt.ravel(),
               "pressure": p.ravel(), **{f"sigma_{c}": sig[c].ravel() for c in COMPONENTS}}
        blocks.append(blk)
    if not blocks:
        return pd.DataFrame(columns=SLICE_COLUMNS)
    return pd.DataFrame({c: np.concatenate([b[c] for b in blocks]) for c in SLICE_COLUMNS})


def stress_slices(run, proto, n_rings: int = 6, n_slices: int = N_SLICES, lid_rows=None) -> pd.DataFrame:
    """The stress per (frame, depth slice, ring) of a run, n_slices equal slices from the plate to
    ``bed_top``, cached like the other tables."""
    rg = run.cell.rings(n_rings)
    z0 = run.cell.z_bottom or 0.0
    z_edges = np.linspace(z0, bed_top(run, proto, lid_rows), n_slices + 1)
    opts = {"n_rings": n_rings, "z_edges": [float(z) for z in z_edges]}
    return cached_table(run, "stress_slices", opts, run.contact_inputs(),
                        lambda: slices_table(run.contacts(), rg, z_edges, run.cell.center, run.timestep))


def wall_terms(zz_checks: dict, table: pd.DataFrame) -> dict:
    """The plate's and the lid's Love terms of sigma_zz per ring (zz_closure_check's sigma_zz_wall_*_by_ring,
    on the volume ring area x sigma_zz_height) rescaled to the bottom and the top slice's volume: every grain
    touching the plate (the lid) has its centre and its whole branch to the wall inside the bottom (top)
    slice, as long as no grain radius exceeds the slice height. {} without the wall force columns."""
    out = {}
    dz = float(table["z_hi"].iloc[0] - table["z_lo"].iloc[0]) if len(table) else float("nan")
    for wall, where in (("plate", "bottom"), ("lid", "top")):
        by_ring = zz_checks.get(f"sigma_zz_wall_{wall}_by_ring")
        if by_ring is not None and dz > 0:
            out[where] = np.asarray(by_ring, float) * zz_checks["sigma_zz_height"] / dz
    return out


def depth_profile(table: pd.DataFrame, proto, walls: dict | None = None) -> dict:
    """checks keys of the steady window: per slice (z_mid, the volume-weighted pressure and sigma_zz over the
    rings, the exponent k of sigma_rtheta = A r^-k over the rings with its standard error), and the pressure's
    flatness (largest |P_slice / mean - 1|; "flat within 10 %" is <= 0.1). sigma_rtheta is made positive for
    the drive before the fit. walls (``wall_terms``): the plate's and the lid's sigma_zz per ring in the bottom
    and the top slice, added to sigma_zz and, a third of it, to P (a flat wall's force on a grain is along z,
    so it adds to sigma_zz only). Pure."""
    st = table[steady_mask(table["step"], proto)]
    if st.empty:
        return {"depth_slices_why_none": "no contact frame in the steady window"}
    drive = proto.phase_before["drive"]
    walls = walls or {}
    last = int(st["slice"].max())
    rows = []
    for sl, g in st.groupby("slice"):
        mean = g.groupby("ring")[["r_mid", "volume", "pressure", "sigma_zz", "sigma_rt"]].mean()
        wall = walls.get("bottom") if sl == 0 else walls.get("top") if sl == last else None
        if wall is not None:
            add = wall[mean.index.to_numpy()]
            mean["sigma_zz"] += add
            mean["pressure"] += add / 3.0
        w = mean["volume"].to_numpy()
        ok = np.isfinite(mean["pressure"].to_numpy())
        k, k_se = power_exponent(mean["r_mid"].to_numpy(), drive * mean["sigma_rt"].to_numpy())
        rows.append({"slice": int(sl), "z_mid": float(0.5 * (g["z_lo"].iloc[0] + g["z_hi"].iloc[0])),
                     "pressure": float(np.sum((mean["pressure"].to_numpy() * w)[ok]) / w[ok].sum()),
                     "sigma_zz": float(np.sum((mean["sigma_zz"].to_numpy() * w)[ok]) / w[ok].sum()),
                     "sigma_rt_exponent": k, "sigma_rt_exponent_se": k_se})
    p = [r["pressure"] for r in rows]
    # the slices that touch neither the plate nor the lid: their contacts are all in the contact dump
    inner = flatness(p[1:-1]) if len(p) > 3 else float("nan")
    return {"depth_slices": rows, "pressure_depth_flatness": flatness(p),
            "pressure_depth_flat": bool(flatness(p) <= 0.1),
            "pressure_depth_flatness_interior": None if not np.isfinite(inner) else inner,
            "depth_slices_walls": sorted(walls),
            "depth_slices_rule": "steady window; P = trace/3 of the contact stress (branches split at ring and slice "
                                 "edges), volume-weighted over the rings; k: log-log least squares of sigma_rtheta "
                                 "over the rings; flat: max |P/mean - 1| <= 0.1; " + (
                                     f"the {' and '.join(sorted(walls))} slice hold the walls' Love terms"
                                     if walls else "the plate and lid terms are not in the contact stress (no "
                                     "wall force columns): the bottom and top slices are short of them")}
