"""Tidy tables (pandas) from LIGGGHTS output, with the columns of docs/contracts.md, SI units.

Two layers:
- ``*_table(frames, cell, ...)`` build a table from any frame series (files named on the command line);
- ``rings(run)``, ``displacement(run, start_step)``, ``torque(run)``, ``fabric(run)``, ``stress(run)`` do the
  same for a run directory and cache the result under ``<run>/analysis/tables/`` as CSV plus a columnar
  ``.npz`` (one array per column), keyed by a hash of the inputs (dump files' size and mtime, options,
  geometry, CACHE_VERSION: compare.runs.table_cache). A cache hit reads the ``.npz`` only.

Empty rings give NaN and one warning per table (never a shortened table).
"""
from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from compare.geometry import COMPONENTS, Cell, Rings
from compare.observables.displacement import align_by_id, angle_increment, ring_displacement
from compare.observables.fabric import (
    branch_vectors,
    contact_points,
    contact_products,
    contacts_touching,
    coordination_number,
    fabric_deviator,
    fabric_from_products,
    normal_force,
    strong_mask,
)
from compare.observables.rings import ring_omega
from compare.observables.stress import ring_stress
from compare.runs.table_cache import CACHE_VERSION, cached_table, read_cached, write_table
from dem_inputs.formats import TORQUE_COLUMNS

__all__ = [
    "CACHE_VERSION",
    "DISPLACEMENT_COLUMNS",
    "RINGS_COLUMNS",
    "STRESS_COLUMNS",
    "TORQUE_COLUMNS",
    "displacement",
    "displacement_table",
    "fabric",
    "fabric_columns",
    "fabric_table",
    "read_cached",
    "rings",
    "rings_table",
    "stress",
    "stress_table",
    "torque",
    "torque_table",
    "wall_ids",
    "write_table",
]

RINGS_COLUMNS = ["step", "time", "ring", "r_lo", "r_hi", "r_mid", "n", "omega", "omega_sem"]
DISPLACEMENT_COLUMNS = ["step", "time", "theta_wall", "ring", "r_lo", "r_hi", "r_mid", "n", "phi", "u"]
STRESS_COLUMNS = ["step", "time", "ring", "r_lo", "r_hi", "r_mid", "volume", "n_contacts"] + \
    [f"sigma_{c}" for c in COMPONENTS] + ["pressure"]
_INT_COLUMNS = {"step", "ring", "n", "n_contacts", "n_strong", "n_grains"}
# fabric variants: column prefix -> (weighting, strong); FABRIC_NAMES names them for the report
FABRIC_VARIANTS = {"": ("number", False), "fn_": ("force", False), "strong_": ("number", True)}
FABRIC_NAMES = {"number": "", "force": "fn_", "strong": "strong_"}


def fabric_columns() -> list[str]:
    cols = ["step", "time", "ring", "r_lo", "r_hi", "r_mid", "n_contacts", "n_strong", "n_grains"]
    for prefix in FABRIC_VARIANTS:
        cols += [f"{prefix}F_{c}" for c in COMPONENTS]
    for prefix in FABRIC_VARIANTS:
        if prefix:
            cols += [f"{prefix}a_rt", f"{prefix}a_norm", f"{prefix}a_angle"]
    # unprefixed a_*: the variant chosen by weighting/strong (number-weighted by default)
    return cols + ["a_rt", "a_norm", "a_angle", "z_coord"]


# ---------------------------------------------------------------------------------------------------------
# helpers

def _ring_block(step, time, rings: Rings, **cols) -> dict:
    n = rings.n
    out = {"step": np.full(n, step, np.int64), "time": np.full(n, time, float), "ring": np.arange(n),
           "r_lo": rings.r_lo, "r_hi": rings.r_hi, "r_mid": rings.r_mid}
    out.update(cols)
    return out


def _concat(blocks, columns) -> pd.DataFrame:
    if not blocks:
        return pd.DataFrame({c: pd.Series(dtype=np.int64 if c in _INT_COLUMNS else float) for c in columns})
    data = {c: np.concatenate([b[c] for b in blocks]) for c in columns}
    return pd.DataFrame(data, columns=columns)


def _warn_empty(df: pd.DataFrame, count_col: str, table: str, what: str):
    empty = df[df[count_col] == 0]
    if len(empty):
        steps = sorted(set(empty["step"].tolist()))
        warnings.warn(f"{table}: {len(empty)} (frame, ring) cells have no {what}, their values are NaN "
                      f"(rings {sorted(set(empty['ring'].tolist()))}, timesteps {steps[:5]}"
                      f"{' ...' if len(steps) > 5 else ''})", stacklevel=3)


def _time(step, dt):
    return step * dt if dt else np.nan


def _mobile(frame, types):
    """Row mask of mobile grains (by type when the dump has a type column and types are given)."""
    if types is None or "type" not in frame:
        return slice(None)
    return np.isin(frame["type"], list(types))


def _need(frame, cols, what):
    missing = [c for c in cols if c not in frame]
    if missing:
        raise ValueError(f"{frame.path}: {what} needs columns {missing}, the dump has {list(frame.columns)}; "
                         "add them to the dump command (or name them with --columns)")


# ---------------------------------------------------------------------------------------------------------
# builders on frame series

def rings_table(frames, cell: Cell, rings: Rings, dt: float | None = None, types=None) -> pd.DataFrame:
    """One row per (frame, ring): omega = <(x v_y - y v_x)/r^2> over the grains in the ring (Fig. 1)."""
    blocks = []
    for fr in frames:
        _need(fr, ["x", "y", "vx", "vy"], "the rings table")
        m = _mobile(fr, types)
        om, sem, n = ring_omega(fr["x"][m], fr["y"][m], fr["vx"][m], fr["vy"][m], rings, cell.center)
        blocks.append(_ring_block(fr.step, _time(fr.step, dt), rings, n=n, omega=om, omega_sem=sem))
    df = _concat(blocks, RINGS_COLUMNS)
    _warn_empty(df, "n", "rings", "grains")
    return df


def displacement_table(frames, cell: Cell, rings: Rings, start_step: int, dt: float | None = None,
                       theta_wall=None, types=None) -> pd.DataFrame:
    """Ring rotation phi and u = r0 phi since the first frame at or after start_step (Fig. 2).

    Grains are tracked by id (any atom order), their angles unwrapped frame to frame; each stays in the
    ring of its start-frame radius. theta_wall(step) -> inner-wall rotation (rad); the column holds it
    relative to the start frame (NaN without it). Ids missing in a later frame are an error.
    """
    blocks, ref = [], None
    for fr in frames:
        if fr.step < start_step:
            continue
        _need(fr, ["id", "x", "y"], "the displacement table")
        m = _mobile(fr, types)
        ids, x, y = fr["id"][m], fr["x"][m] - cell.center[0], fr["y"][m] - cell.center[1]
        if ref is None:
            order = np.argsort(ids, kind="stable")
            ref_ids = ids[order]
            if np.any(np.diff(ref_ids) == 0):
                raise ValueError(f"{fr.path}: frame {fr.index} (timestep {fr.step}) repeats atom ids")
            r0 = np.hypot(x[order], y[order])
            theta_prev = np.arctan2(y[order], x[order])
            phi = np.zeros_like(r0)
            ring = rings.assign(r0)
            step0 = fr.step
            th0 = theta_wall(step0) if theta_wall else np.nan
            ref = True
        else:
            idx, found = align_by_id(ref_ids, ids)
            if not found.all():
                lost = ref_ids[~found][:5].astype(np.int64).tolist()
                raise ValueError(f"{fr.path}: frame {fr.index} (timestep {fr.step}) lacks {int((~found).sum())}"
                                 f" grains of the start frame (ids {lost} ...); grains lost from the run? "
                                 "start later or restrict the types")
            theta = np.arctan2(y[idx], x[idx])
            dth = angle_increment(theta_prev, theta)
            if np.abs(dth).max(initial=0) > np.pi / 2:
                warnings.warn(f"{fr.path}: timestep {fr.step}: a grain turned by more than pi/2 since the "
                              "previous frame; the dump interval may be too coarse to unwrap angles",
                              stacklevel=2)
            phi = phi + dth
            theta_prev = theta
        ph, u, n = ring_displacement(phi, r0, ring, rings.n)
        tw = (theta_wall(fr.step) - th0) if theta_wall else np.nan
        blocks.append(_ring_block(fr.step, _time(fr.step, dt), rings, theta_wall=np.full(rings.n, tw), n=n,
                                  phi=ph, u=u))
    if ref is None:
        raise ValueError(f"no frame at or after timestep {start_step}")
    df = _concat(blocks, DISPLACEMENT_COLUMNS)
    _warn_empty(df, "n", "displacement", "grains")
    return df


def torque_table(series: pd.DataFrame, dt: float | None = None) -> pd.DataFrame:
    """step, time, theta, torque from a fix print series (docs/contracts.md names), sorted by step;
    a step printed twice (restart) is kept once."""
    missing = [c for c in ("step", "torque") if c not in series]
    if missing:
        raise ValueError(f"the torque series needs columns {missing}, it has {list(series.columns)}; "
                         "name them with --columns step,time,theta,torque")
    df = series.copy()
    if "time" not in df:
        df["time"] = df["step"] * dt if dt else np.nan
    if "theta" not in df:
        df["theta"] = np.nan
    df = df.sort_values("step", kind="stable")
    dup = df["step"].duplicated()
    if dup.any():
        warnings.warn(f"torque: {int(dup.sum())} repeated steps kept once (restart)", stacklevel=2)
        df = df[~dup]
    return df[TORQUE_COLUMNS].reset_index(drop=True)


def _contact_geometry(fr):
    _need(fr, ["x1", "y1", "z1", "x2", "y2", "z2"], "contact analysis (keyword pos, or a contact dump without pos "
          "joined to the particle dump: compare.io.contacts_join)")
    x1, x2 = fr.vectors("x1", "y1", "z1"), fr.vectors("x2", "y2", "z2")
    periodic = tuple(b.startswith("p") for b in fr.boundary) if fr.boundary else (False,) * 3
    l = branch_vectors(x1, x2, fr.box[:, :2], periodic)
    cp = fr.vectors("cpx", "cpy", "cpz") if "cpx" in fr else None
    return x1, x2, l, contact_points(x1, x2, cp, l)


def _force(fr):
    if "fx" not in fr:
        return None
    return fr.vectors("fx", "fy", "fz")


def _grains_per_ring(fr, rings, cell, particles_frame=None, types=None, keep=None):
    """Grains per ring: from the particle dump at the same step, else the distinct ids of the contacts
    (of the kept ones, when a mask is given)."""
    if particles_frame is not None:
        m = _mobile(particles_frame, types)
        r = np.hypot(particles_frame["x"][m] - cell.center[0], particles_frame["y"][m] - cell.center[1])
    else:
        if "id1" not in fr:
            return np.full(rings.n, np.nan)
        sel = slice(None) if keep is None else keep
        ids = np.concatenate([fr["id1"][sel], fr["id2"][sel]]).astype(np.int64)
        xs = np.concatenate([fr["x1"][sel], fr["x2"][sel]])
        ys = np.concatenate([fr["y1"][sel], fr["y2"][sel]])
        if len(ids) and 0 <= ids.min() and ids.max() < 4 * len(ids) + 1_000_000:
            # one row per distinct id by a scatter (every row of an id holds the same position): O(N),
            # measured several times faster than np.unique's sort
            where = np.full(ids.max() + 1, -1, np.int64)
            where[ids] = np.arange(len(ids))
            first = where[where >= 0]
        else:
            _, first = np.unique(ids, return_index=True)
        r = np.hypot(xs[first] - cell.center[0], ys[first] - cell.center[1])
    ring = rings.assign(r)
    return np.bincount(ring[ring >= 0], minlength=rings.n)[:rings.n].astype(np.int64)


def fabric_table(contacts, cell: Cell, rings: Rings, dt: float | None = None, weighting: str = "number",
                 strong: bool = False, particles=None, types=None, exclude_ids=None) -> pd.DataFrame:
    """Fabric per (frame, ring): number-weighted F_*, normal-force-weighted fn_F_*, strong-network strong_F_*
    (normal force above the frame's mean), their deviators, and a_rt/a_norm/a_angle of the variant chosen
    by weighting ("number" | "force") and strong; z_coord = 2 n_contacts / n_grains, grains from the
    particle series at the same step when given (mobile types), else the contacts' distinct ids.

    exclude_ids: atom ids (e.g. ``wall_ids(run)``) whose contacts are left out of every column, as if they
    were not in the dump: the strong network's mean force and n_contacts are then over the other contacts.
    Needs the contacts' id columns (keyword id).
    """
    if weighting not in ("number", "force"):
        raise ValueError(f"weighting must be 'number' or 'force', got {weighting!r}")
    chosen = {v: k for k, v in FABRIC_VARIANTS.items()}.get((weighting, strong))
    if chosen is None:
        raise ValueError("the force-weighted strong network is not a table variant; use strong with 'number'")
    psteps = set(particles.steps.tolist()) if particles is not None else set()
    cols = fabric_columns()
    blocks, warned = [], False
    if exclude_ids is not None:
        exclude_ids = np.asarray(exclude_ids, dtype=np.int64).ravel()
    for fr in contacts:
        _, _, l, cp = _contact_geometry(fr)
        f = _force(fr)
        keep = None
        if exclude_ids is not None:
            _need(fr, ["id1", "id2"], "leaving out the wall grains' contacts (keyword id)")
            keep = ~contacts_touching(fr["id1"], fr["id2"], exclude_ids)
            l, cp = l[keep], cp[keep]
            f = None if f is None else f[keep]
        if f is not None and len(f):
            fn = normal_force(f, l)
        else:
            fn = None
            if f is None and not warned:
                warnings.warn(f"{fr.path}: no force columns, force-weighted and strong fabric are NaN",
                              stacklevel=2)
                warned = True
        block = {}
        prod, ring = contact_products(l, cp, rings, cell.center)     # shared by the three variants
        for prefix, (w, s) in FABRIC_VARIANTS.items():
            if (w == "force" or s) and fn is None:
                F = {c: np.full(rings.n, np.nan) for c in COMPONENTS}
                cnt = np.zeros(rings.n, np.int64)
            else:
                F, cnt = fabric_from_products(prod, ring, rings.n, weights=fn if w == "force" else None,
                                              mask=strong_mask(fn) if s else None)
            for c in COMPONENTS:
                block[f"{prefix}F_{c}"] = F[c]
            a_rt, a_norm, a_angle = fabric_deviator(F)
            block[f"{prefix}a_rt"], block[f"{prefix}a_norm"], block[f"{prefix}a_angle"] = a_rt, a_norm, a_angle
            block[f"_{prefix}dev"] = (a_rt, a_norm, a_angle)
            if prefix == "":
                block["n_contacts"] = cnt
            if prefix == "strong_":
                block["n_strong"] = cnt
        block["a_rt"], block["a_norm"], block["a_angle"] = block[f"_{chosen}dev"]
        pf = particles.at_step(fr.step) if fr.step in psteps else None
        ng = _grains_per_ring(fr, rings, cell, pf, types, keep)
        block["n_grains"] = ng
        block["z_coord"] = coordination_number(block["n_contacts"], ng)
        blocks.append(_ring_block(fr.step, _time(fr.step, dt), rings, **block))
    df = _concat(blocks, cols)
    _warn_empty(df, "n_contacts", "fabric", "contacts")
    return df


def stress_table(contacts, cell: Cell, rings: Rings, height: float, dt: float | None = None) -> pd.DataFrame:
    """Love-Weber stress per (frame, ring), compression-positive, V = ring area x height; each contact's branch
    segment split between the rings it crosses (compare.observables.stress, docs/stress.md), so the contacts
    with glued grains count with their mobile half."""
    blocks = []
    for fr in contacts:
        x1, _, l, cp = _contact_geometry(fr)
        f = _force(fr)
        if f is None:
            raise ValueError(f"{fr.path}: the stress table needs the force columns (keyword force)")
        sig, p, vol, cnt = ring_stress(f, l, cp, rings, height, cell.center, x1=x1)
        blocks.append(_ring_block(fr.step, _time(fr.step, dt), rings, volume=vol, n_contacts=cnt,
                                  pressure=p, **{f"sigma_{c}": sig[c] for c in COMPONENTS}))
    df = _concat(blocks, STRESS_COLUMNS)
    _warn_empty(df, "n_contacts", "stress", "contacts")
    return df


def _types(run):
    t = run.meta.get("types", {}).get("mobile")
    return tuple(t) if t else None


def rings(run, n_rings: int = 6) -> pd.DataFrame:
    """Ring angular velocity of a run (particles dump), cached."""
    rg = run.cell.rings(n_rings)
    return cached_table(run, "rings", {"n_rings": n_rings}, run.input_files("particles"),
                   lambda: rings_table(run.particles(), run.cell, rg, run.timestep, _types(run)))


def displacement(run, start_step: int, n_rings: int = 6) -> pd.DataFrame:
    """Ring displacement since start_step (e.g. a reversal's step_start), against the wall's rotation."""
    rg = run.cell.rings(n_rings)
    return cached_table(run, "displacement", {"n_rings": n_rings, "start_step": int(start_step)},
                   run.input_files("particles"),
                   lambda: displacement_table(run.particles(), run.cell, rg, int(start_step), run.timestep,
                                              run.theta_wall, _types(run)))


def torque(run) -> pd.DataFrame:
    """The torque series (fix print) with the contract's columns, cached."""
    return cached_table(run, "torque", {}, run.input_files("torque"),
                   lambda: torque_table(run.torque_series(), run.timestep))


def wall_ids(run) -> np.ndarray:
    """Sorted ids of the glued wall grains (types meta.json types.inner_wall and types.outer_wall), read from
    the first frame of the particles dump: the walls are built before any mobile grain and never change,
    but their id range is not assumed."""
    types = run.meta.get("types") or {}
    missing = [k for k in ("inner_wall", "outer_wall") if types.get(k) is None]
    if missing:
        raise ValueError(f"{run.path}/meta.json: types.{missing[0]} is missing; the wall grains' contacts cannot "
                         "be told from the others (give the glued layers' atom types)")
    wall = [t for k in ("inner_wall", "outer_wall") for t in np.atleast_1d(types[k])]
    if "particles" not in run.dumps:
        raise ValueError(f"{run.path}/meta.json: no particles dump; leaving out the wall grains' contacts needs "
                         "one (columns id and type) to know which atoms are wall grains")
    ps = run.particles()
    if len(ps) == 0:
        raise ValueError(f"{run.path}: the particles dump has no frame; the wall grains are unknown")
    fr = ps[0]
    _need(fr, ["id", "type"], "finding the wall grains")
    ids = np.sort(np.asarray(fr["id"])[np.isin(fr["type"], wall)].astype(np.int64))
    if ids.size == 0:
        warnings.warn(f"{fr.path}: no atom of the wall types {wall} in the first particle frame (timestep "
                      f"{fr.step}); no contact is left out", stacklevel=2)
    return ids


def fabric(run, n_rings: int = 6, weighting: str = "number", strong: bool = False,
           exclude_wall: bool = False) -> pd.DataFrame:
    """Contact fabric per ring of a run (contacts dump; grains per ring from the particles dump), cached.

    exclude_wall: leave out every contact that involves a glued wall grain (``wall_ids``): ring 1's fabric
    is then the packing's own, not partly the wall roughness's."""
    rg = run.cell.rings(n_rings)
    inputs = run.input_files("contacts") + (run.input_files("particles") if "particles" in run.dumps else [])
    options = {"n_rings": n_rings, "weighting": weighting, "strong": bool(strong),
               "exclude_wall": bool(exclude_wall)}
    return cached_table(run, "fabric", options, inputs,
                   lambda: fabric_table(run.contacts(), run.cell, rg, run.timestep, weighting, strong,
                                        run.particles() if "particles" in run.dumps else None, _types(run),
                                        wall_ids(run) if exclude_wall else None))


def stress(run, n_rings: int = 6) -> pd.DataFrame:
    """Love-Weber stress per ring of a run; V = ring area x the fill height of meta.json."""
    rg = run.cell.rings(n_rings)
    h = run.cell.fill_height
    if not h:
        raise ValueError(f"{run.path}/meta.json: geometry.fill_height is missing, needed for the ring volume")
    # "binning" in the key: tables cached before the branch split (contact-point bins) are not reused
    return cached_table(run, "stress", {"n_rings": n_rings, "height": h, "binning": "branch"},
                        run.contact_inputs(),
                   lambda: stress_table(run.contacts(), run.cell, rg, h, run.timestep))
