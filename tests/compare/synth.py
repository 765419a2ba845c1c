"""Writers of synthetic LIGGGHTS files in the engine's exact layout, for tests and benchmarks.

Text dumps: header items as in src/dump_custom.cpp / src/dump_local.cpp, each value followed by one space
(``%d `` for id/type, ``%g `` otherwise; ``fmt="%.17g"`` keeps full precision for exactness tests, as
``dump_modify format`` can).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from compare.io.dump_binary import write_dump_binary

INT_COLUMNS = {"id", "type", "mol", "ix", "iy", "iz", "proc"}


def frame_text(step, columns, data, box=((-1, 1), (-1, 1), (0, 1)), boundary="ff ff ff", kind="custom",
               fmt="%g", label=None) -> str:
    data = np.asarray(data, dtype=float)
    lines = ["ITEM: TIMESTEP", str(step)]
    if label:
        lines += ["ITEM: LABEL", label]
    lines += ["ITEM: NUMBER OF ATOMS" if kind == "custom" else "ITEM: NUMBER OF ENTRIES", str(len(data))]
    lines += [f"ITEM: BOX BOUNDS {boundary}"] + ["%g %g" % tuple(b) for b in box]
    lines += [("ITEM: ATOMS " if kind == "custom" else "ITEM: ENTRIES ") + " ".join(columns) + " "]
    head = "\n".join(lines) + "\n"
    if kind == "custom":
        row = "".join("%d " if c in INT_COLUMNS else fmt + " " for c in columns) + "\n"
    else:
        row = (fmt + " ") * len(columns) + "\n"
    if len(data) == 0:
        return head
    vals = [tuple(int(v) if (kind == "custom" and c in INT_COLUMNS) else v for v, c in zip(r, columns))
            for r in data.tolist()]
    return head + "".join(row % v for v in vals)


def write_dump_custom(path, frames, **kw):
    """frames: iterable of (step, columns, data)."""
    with open(path, "w") as fh:
        fh.writelines(frame_text(step, columns, data, **kw) for step, columns, data in frames)
    return Path(path)


def write_dump_local(path, frames, compute="cpg", **kw):
    """frames: iterable of (step, data (n, ncols)); headers name c_<compute>[i] as LIGGGHTS does."""
    with open(path, "w") as fh:
        for step, data in frames:
            data = np.asarray(data, dtype=float)
            ncol = data.shape[1]
            cols = [f"c_{compute}[{i + 1}]" for i in range(ncol)]
            fh.write(frame_text(step, cols, data, kind="local", **kw))
    return Path(path)


def write_binary(path, frames, box=((-1, 1), (-1, 1), (0, 1)), nchunks=1):
    with open(path, "wb") as fh:
        for step, data in frames:
            write_dump_binary(fh, step, np.asarray(data, float), box, nchunks=nchunks)
    return Path(path)


def write_fix_print(path, rows, title="# step time theta torque"):
    with open(path, "w") as fh:
        if title:
            fh.write(title + "\n")
        fh.writelines(" ".join(repr(float(v)) if not float(v).is_integer() else str(int(v)) for v in r) + "\n"
                      for r in rows)
    return Path(path)


def ring_grains(rng, rings_edges, per_ring, center=(0.0, 0.0), z=(0.0, 0.01)):
    """Random grain positions: per_ring grains uniformly in each annulus."""
    xs, ys, zs, ring = [], [], [], []
    for i in range(len(rings_edges) - 1):
        lo, hi = rings_edges[i], rings_edges[i + 1]
        r = np.sqrt(rng.uniform(lo ** 2, hi ** 2, per_ring))
        # keep off the edges so rounding cannot move a grain to the next ring
        r = np.clip(r, lo + 1e-6 * (hi - lo) + 1e-9, hi - 1e-6 * (hi - lo) - 1e-9)
        th = rng.uniform(-np.pi, np.pi, per_ring)
        xs.append(center[0] + r * np.cos(th))
        ys.append(center[1] + r * np.sin(th))
        zs.append(rng.uniform(*z, per_ring))
        ring.append(np.full(per_ring, i))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(zs), np.concatenate(ring)


def ring_points(edges, center, n=60, seed=0):
    """Contact points spread over the rings (n per ring), their ring index and the generator used."""
    rng = np.random.default_rng(seed)
    x, y, z, ring = ring_grains(rng, edges, n, center=center)
    return np.column_stack([x, y, z]), ring, rng


def make_run(root, *, particles=None, contacts=None, torque=None, geometry=None, phases=None, timestep=1e-5,
             done=True, particle_columns=None, keywords=None, contact_columns=None, particle_format="custom_text",
             types=None, omega=1.0, r_drive_offset=0.0):
    """A run directory per docs/contracts.md around given dump files (paths inside root/dump)."""
    root = Path(root)
    (root / "dump").mkdir(parents=True, exist_ok=True)
    geometry = geometry or {"center": [0.0, 0.0], "r_in": 0.01, "r_out": 0.02, "r_mobile_lo": 0.011,
                            "r_mobile_hi": 0.019, "z_bottom": 0.0, "fill_height": 0.006, "z_top": 0.01}
    meta = {"schema": 1, "status": "done" if done else "running",
            "scene": {"name": "synthetic", "hash": "0" * 12, "set": None},
            "liggghts": {"version": "3.8.0", "binary": "liggghts"},
            "launch": {"command": ["liggghts"], "ranks": 1, "processors": [1, 1, 1]},
            "timestep": timestep, "rayleigh_time": 1e-4, "hertz_time": 1e-4, "geometry": geometry,
            "grains": {}, "types": types or {"mobile": [1], "inner_wall": 2, "outer_wall": 3},
            # the drive radius is the glued layer's centres, half a grain off the smooth wall (as in the decks)
            "drive": {"wall_speed": omega * (geometry["r_in"] + r_drive_offset),
                      "r_drive": geometry["r_in"] + r_drive_offset, "omega": omega},
            "phases": phases or [], "dumps": {}}
    if particles:
        meta["dumps"]["particles"] = {"format": particle_format, "files": particles, "every": 1,
                                      "columns": particle_columns}
    if contacts:
        meta["dumps"]["contacts"] = {"format": "local", "files": contacts, "every": 1, "keywords": keywords,
                                     "columns": contact_columns}
    if torque:
        meta["dumps"]["torque"] = {"format": "fix_print", "files": torque, "every": 1,
                                   "columns": ["step", "time", "theta", "torque"]}
    (root / "meta.json").write_text(json.dumps(meta, indent=1))
    if done:
        (root / "DONE").write_text("0" * 64 + "\n")
    return root


def ring_fabric(l, cp, rings, center=(0.0, 0.0), weights=None, mask=None):
    """Fabric per ring of one contact set, as compare.runs.tables forms it (contact_products, then
    fabric_from_products)."""
    from compare.observables.fabric import contact_products, fabric_from_products
    prod, ring = contact_products(l, cp, rings, center)
    return fabric_from_products(prod, ring, rings.n, weights, mask)
