"""Do the run's stresses close? Torque and sigma_zz balance of the contact stress (docs/stress.md).

- Torque: in steady shear every cylinder between the walls carries the wall torque T, so each ring's
  depth-integrated sigma_rtheta (``observables.stress.ring_torque_from_stress``) over T is 1 (the brief: within
  2 % in every ring). Both are averaged over the steady window's contact frames, the torque at the same steps.
- sigma_zz: the virial of the mobile grains' z forces, sum_i z_i F_i = 0 on average, gives for the contact stress
  plus the walls' Love terms (``observables.stress.wall_sigma_zz``)
  V <sigma_zz> = F_plate (z_lid - z_plate) + sum_g f_g,z (z_lid - z_g)   (lid run, no gravity)
  where the sum runs over the glued walls' contacts (their vertical load, at the height z_g where their branch
  leaves the rings). Those are not in the tables, so the check brackets it: the glued walls carry
  G = |F_lid| - F_plate (``sigma_zz_walls_share`` = G / |F_lid|, 1-3 % in the lid cell), at a lever arm between 0
  and z_lid - z_plate, so V <sigma_zz> lies between F_plate H and |F_lid| H. The closure is tested against
  the lid's force per area (the applied pressure: the issue's criterion) and the plate's is reported beside it.
  Under gravity z_lid becomes the mobile grains' centre of mass (the weight acts there: <sigma_zz> is about half
  the plate force per area, not all of it) and the reference is the plate's. Without the walls' per-atom forces
  in the particle dump (columns ``WALL_FORCE_COLUMNS``) the wall term is missing and the check says so.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from compare.geometry import Rings
from compare.observables.stress import torque_closure, wall_sigma_zz
from compare.runs.protocol import steady_mask

try:        # the deck's per-atom wall force columns (another change adds them to dem_inputs.formats)
    from dem_inputs.formats import WALL_FORCE_COLUMNS
except ImportError:      # pragma: no cover - until that change is merged: the same names, defined here
    WALL_FORCE_COLUMNS = {"plate": "f_plate_z", "lid": "f_lid_z"}

CLOSURE_TOLERANCE = 0.02        # the "within 2 %"


def torque_closure_check(stress: pd.DataFrame, torque: pd.DataFrame, proto, rings: Rings, height: float) -> dict:
    """checks keys: ring_torque_over_wall (per ring), torque_closes (every ring within CLOSURE_TOLERANCE).

    stress, torque: the run's tables; the steady window is `protocol.steady_mask`; the torque is taken at the
    stress table's steps (the torque is printed at every contact-dump step). Pure."""
    st = stress[steady_mask(stress["step"], proto)]
    steps = np.unique(st["step"].to_numpy())
    tq = torque.set_index("step")["torque"]
    steps = steps[np.isin(steps, tq.index.to_numpy())]
    if not len(steps):
        return {"torque_closure_why_none": "no contact frame in the steady window at a torque step"}
    st = st[st["step"].isin(steps)]
    sig = st.groupby("ring")["sigma_rt"].mean().reindex(range(rings.n)).to_numpy(float)
    t_wall = float(tq.loc[steps].mean())
    ratio = torque_closure(sig, t_wall, rings, height)
    ok = bool(np.all(np.abs(ratio - 1) <= CLOSURE_TOLERANCE))
    return {"ring_torque_over_wall": [None if not np.isfinite(v) else float(v) for v in ratio],
            "torque_closes": ok, "torque_closure_frames": int(len(steps)), "torque_closure_wall": t_wall,
            "torque_closure_rule": "2 pi r^2 H sigma_rtheta per ring (ring mean of T/(2 pi r^2 H): "
                                   "sigma_rt V / ln(r_hi/r_lo)) over the wall torque, steady window, same steps; "
                                   f"closes within {CLOSURE_TOLERANCE:.0%} in every ring"}


def zz_reference(plate_force: float, z_plate: float, z_ref: float, volume: float) -> float:
    """The virial's mean sigma_zz: F_plate (z_ref - z_plate) / V (module docstring)."""
    return plate_force * (z_ref - z_plate) / volume


def zz_closure_frame(contact_zz, particles: dict, rings: Rings, height: float, center, z_plate: float,
                     z_lid: float | None, gravity: float | None) -> dict:
    """One frame's sigma_zz balance. contact_zz: the contact sigma_zz per ring; particles: the mobile grains'
    arrays x (n, 3), mass (n,) and, when dumped, the WALL_FORCE_COLUMNS names (n,). Pure.

    Returns contact (the contact stress' mean sigma_zz), wall (the plate + lid Love terms, None when missing),
    total, reference (zz_reference), plate_force, lid_force (N), and the plate's and the lid's Love terms per
    ring (wall_plate_rings, wall_lid_rings; on the volume ring area x height) when the columns are there."""
    vol = rings.area() * height
    vtot = float(vol.sum())
    contact = float(np.nansum(np.asarray(contact_zz, float) * vol) / vtot)
    x = particles["x"]
    f_plate = particles.get(WALL_FORCE_COLUMNS["plate"])
    f_lid = particles.get(WALL_FORCE_COLUMNS["lid"])
    out = {"contact": contact, "wall": None, "total": None, "reference": None,
           "plate_force": None if f_plate is None else float(np.sum(f_plate)),
           "lid_force": None if f_lid is None else float(np.sum(f_lid))}
    if f_plate is None or (z_lid is not None and f_lid is None):
        return out
    wall = out["wall_plate_rings"] = wall_sigma_zz(f_plate, x, z_plate, rings, height, center)
    if z_lid is not None:
        out["wall_lid_rings"] = wall_sigma_zz(f_lid, x, z_lid, rings, height, center)
        wall = wall + out["wall_lid_rings"]
    out["wall"] = float(np.sum(wall * vol) / vtot)
    out["total"] = contact + out["wall"]
    if z_lid is not None:       # the applied load: the lid's force on the grains (down, so minus)
        out["reference_plate"] = zz_reference(out["plate_force"], z_plate, z_lid, vtot)
        out["reference"] = zz_reference(-out["lid_force"], z_plate, z_lid, vtot)
    else:
        m = particles["mass"]
        z_ref = float(np.sum(m * x[:, 2]) / np.sum(m)) if gravity else float("nan")
        out["reference"] = zz_reference(out["plate_force"], z_plate, z_ref, vtot)
    return out


def _mobile_arrays(fr, mobile_types, density: float) -> dict:
    """A particle frame's mobile grains: x (n, 3), mass (n,), and any WALL_FORCE_COLUMNS it has."""
    m = np.isin(fr["type"], list(mobile_types))
    out = {"x": np.column_stack([fr["x"][m], fr["y"][m], fr["z"][m]]),
           "mass": density * 4.0 / 3.0 * np.pi * np.asarray(fr["radius"][m], float) ** 3}
    for col in WALL_FORCE_COLUMNS.values():
        if col in fr:
            out[col] = np.asarray(fr[col][m], float)
    return out


def zz_closure_check(run, stress: pd.DataFrame, proto, rings: Rings, lid_rows=None) -> dict:
    """checks keys sigma_zz_*: the steady window's mean contact sigma_zz, the walls' Love term and the virial
    reference (``zz_closure_frame``), averaged over the contact frames that have a particle frame at the same
    step. lid_rows: (step, time, fz, z) of lid.txt in a lid run (fz the grains' force on the lid), else None.

    Without the wall force columns the wall term is reported missing, with the shortfall of the contact stress
    against the reference built from the lid force (lid run) or the weight (gravity run: an upper bound, the
    glued walls carry part of it)."""
    meta, cell = run.meta, run.cell
    height, types, rho = cell.fill_height, meta["types"]["mobile"], meta["grains"]["density"]
    st = stress[steady_mask(stress["step"], proto)]
    zz = st.pivot_table(index="step", columns="ring", values="sigma_zz").reindex(columns=range(rings.n))
    lid = {int(s): (fz, z) for s, _t, fz, z in lid_rows} if lid_rows else None
    g = None if lid else meta.get("gravity")
    z_plate = cell.z_bottom or 0.0
    vtot = float((rings.area() * height).sum())
    frames = []
    for fr in run.particles():
        if fr.step not in zz.index or (lid is not None and fr.step not in lid):
            continue
        parts = _mobile_arrays(fr, types, rho)
        z_lid = None if lid is None else lid[fr.step][1]
        res = zz_closure_frame(zz.loc[fr.step].to_numpy(float), parts, rings, height, cell.center, z_plate,
                               z_lid, g)
        if lid is not None:
            load = -lid[fr.step][0]                 # the lid's force on the grains; the plate's balances it
            res["reference_load"] = zz_reference(-load, z_plate, z_lid, vtot)
            res["lid_force_per_area"] = -load / float(rings.area().sum())
        else:
            m, x = parts["mass"], parts["x"]
            res["reference_load"] = zz_reference(float(m.sum()) * g, z_plate, float(np.sum(m * x[:, 2]) / m.sum()),
                                                 vtot) if g else None
        frames.append(res)
    if not frames:
        return {"sigma_zz_why_none": "no steady contact frame with a particle frame (and lid row) at its step"}
    return _zz_summary(frames, lid is not None, height)


def _mean(frames, key):
    vals = [f[key] for f in frames if f.get(key) is not None]
    return float(np.mean(vals)) if vals else None


def _zz_summary(frames: list[dict], is_lid: bool, height: float) -> dict:
    contact, wall, total = _mean(frames, "contact"), _mean(frames, "wall"), _mean(frames, "total")
    ref, ref_load = _mean(frames, "reference"), _mean(frames, "reference_load")
    out = {"sigma_zz_frames": len(frames), "sigma_zz_contact": contact, "sigma_zz_wall": wall,
           "sigma_zz_total": total, "sigma_zz_reference": ref if ref is not None else ref_load,
           "sigma_zz_reference_from": ("lid force x (z_lid - z_plate) / V" if is_lid else
                                       "weight x (z_com - z_plate) / V (walls' support not subtracted)")
           if ref is None else ("lid force x (z_lid - z_plate) / V" if is_lid else
                                "plate force x (z_com - z_plate) / V"),
           "plate_force": _mean(frames, "plate_force"), "lid_force": _mean(frames, "lid_force"),
           "lid_force_per_area": _mean(frames, "lid_force_per_area"),
           "sigma_zz_height": height}
    for side in ("plate", "lid"):                  # per ring, for the depth slices that hold the wall contacts
        rings_zz = [f[f"wall_{side}_rings"] for f in frames if f.get(f"wall_{side}_rings") is not None]
        if rings_zz:
            out[f"sigma_zz_wall_{side}_by_ring"] = np.mean(rings_zz, axis=0).tolist()
    reference = out["sigma_zz_reference"]
    ref_plate = _mean(frames, "reference_plate")
    if ref_plate is not None and out["plate_force"] and out["lid_force"]:
        out["sigma_zz_reference_plate"] = ref_plate
        out["sigma_zz_walls_share"] = 1.0 - out["plate_force"] / -out["lid_force"]
        if total is not None:
            out["sigma_zz_total_over_plate_reference"] = total / ref_plate
    if wall is None:
        out["sigma_zz_wall_term"] = (f"missing: the particle dump has no {WALL_FORCE_COLUMNS['plate']}"
                                     f"{'/' + WALL_FORCE_COLUMNS['lid'] if is_lid else ''} column; "
                                     "sigma_zz is the contact stress only (the plate and lid contacts left out)")
        out["sigma_zz_contact_over_reference"] = contact / reference if reference else None
        out["sigma_zz_closes"] = None
    else:
        out["sigma_zz_total_over_reference"] = total / reference if reference else None
        out["sigma_zz_closes"] = bool(reference and abs(total / reference - 1) <= CLOSURE_TOLERANCE)
    return out
