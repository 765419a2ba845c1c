"""Post-run checks the runner records in meta.json (overlap, inertial number, steady ring profile).

These are sanity checks of the DEM run, not the analysis: the full observables live in ``compare``.
The minimal readers here (binary particle dump, contact dump) exist so that the runner does not depend
on the analysis package; they read the formats written by ``dem_inputs.deck``.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


class DumpError(ValueError):
    """A dump file that does not parse; names file and frame."""


def read_particles_bin(path: str | Path, columns: list[str]):
    """Yield (step, array[n, len(columns)]) per frame of a LIGGGHTS ``dump custom`` binary (.bin) file.

    Layout per frame (dump_custom.cpp header_binary): int64 step, int64 n, int32 triclinic, 6 int32
    boundary flags, 6 float64 box bounds (+3 if triclinic), int32 size_one, int32 nchunk, then per chunk
    int32 count and count float64.
    """
    path = Path(path)
    data = path.read_bytes()
    off, frame = 0, 0
    while off < len(data):
        try:
            step, n = np.frombuffer(data, "<i8", 2, off)
            off += 16
            tri = int(np.frombuffer(data, "<i4", 1, off)[0])
            off += 4 + 24 + 48 + (24 if tri else 0)
            size_one, nchunk = (int(v) for v in np.frombuffer(data, "<i4", 2, off))
            off += 8
            if size_one != len(columns):
                raise DumpError(f"{path}: frame {frame} (step {step}) has {size_one} columns, meta.json lists "
                                f"{len(columns)}: {columns}")
            parts = []
            for _ in range(nchunk):
                cnt = int(np.frombuffer(data, "<i4", 1, off)[0])
                off += 4
                parts.append(np.frombuffer(data, "<f8", cnt, off))
                off += 8 * cnt
        except ValueError as e:
            if isinstance(e, DumpError):
                raise
            raise DumpError(f"{path}: frame {frame} is truncated at byte {off} (run unfinished?)") from None
        arr = np.concatenate(parts).reshape(-1, size_one) if parts else np.zeros((0, size_one))
        if arr.shape[0] != n:
            raise DumpError(f"{path}: frame {frame} (step {step}) holds {arr.shape[0]} rows, header says {n}")
        yield int(step), arr
        frame += 1


def read_contacts_local(path: str | Path, n_columns: int):
    """Yield (step, array[n, n_columns]) per frame of a ``dump local`` text file."""
    path = Path(path)
    with open(path) as fh:
        lines = fh.read().split("\n")
    i, frame = 0, 0
    while i < len(lines):
        if not lines[i].strip():
            i += 1
            continue
        if lines[i] != "ITEM: TIMESTEP":
            raise DumpError(f"{path}: line {i + 1}: expected 'ITEM: TIMESTEP', got {lines[i][:60]!r}")
        step, n = int(lines[i + 1]), int(lines[i + 3])
        body = lines[i + 9:i + 9 + n]
        if len(body) < n:
            raise DumpError(f"{path}: frame {frame} (step {step}) truncated (run unfinished?)")
        arr = np.loadtxt(body, ndmin=2) if n else np.zeros((0, n_columns))
        if n and arr.shape[1] != n_columns:
            raise DumpError(f"{path}: frame {frame} (step {step}) has {arr.shape[1]} columns, expected {n_columns}")
        yield step, arr
        i += 9 + n
        frame += 1


def ring_edges(r_lo: float, r_hi: float, n_rings: int = 6) -> np.ndarray:
    """Equal-width ring edges across the mobile region (docs/contracts.md)."""
    return np.linspace(r_lo, r_hi, n_rings + 1)


def ring_omega(xy: np.ndarray, v_xy: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean angular velocity omega_z = (x v_y - y v_x) / r^2 of the grains in each ring (axis at 0,0)."""
    r2 = (xy**2).sum(axis=1)
    om = (xy[:, 0] * v_xy[:, 1] - xy[:, 1] * v_xy[:, 0]) / r2
    idx = np.digitize(np.sqrt(r2), edges) - 1
    out = np.full(len(edges) - 1, np.nan)
    for k in range(len(edges) - 1):
        sel = idx == k
        if sel.any():
            out[k] = om[sel].mean()
    return out


def inertial_number(shear_rate: float, d: float, pressure: float, density: float) -> float:
    """I = gamma_dot d / sqrt(P / rho_s): below ~1e-2 the flow is quasi-static (GDR MiDi 2004)."""
    return shear_rate * d / math.sqrt(pressure / density)


def contact_pressure(contacts: np.ndarray, r_lo: float, r_hi: float, z_top: float) -> float:
    """Mean pressure tr(sigma)/3 with sigma = (1/V) sum f (x) l, over contacts whose midpoint lies in the
    annulus r_lo..r_hi below z_top (columns x1 y1 z1 x2 y2 z2 id1 id2 periodic fx fy fz ...)."""
    x1, x2, f = contacts[:, 0:3], contacts[:, 3:6], contacts[:, 9:12]
    mid = (x1 + x2) / 2
    r = np.hypot(mid[:, 0], mid[:, 1])
    sel = (r >= r_lo) & (r < r_hi) & (mid[:, 2] < z_top)
    vol = math.pi * (r_hi**2 - r_lo**2) * z_top
    return float(((f[sel] * (x1[sel] - x2[sel])).sum()) / (3 * vol))


def overlap_over_own_d(contacts: np.ndarray, radius: np.ndarray, mobile: np.ndarray) -> float:
    """Largest overlap / d of a mobile grain in one contact frame: delta / (2 r_k) over the mobile grains k
    of each pair. radius and mobile are indexed by atom id (columns: ... id1 id2 (7, 8) ... delta (13))."""
    if not len(contacts):
        return 0.0
    i1, i2, delta = contacts[:, 6].astype(int), contacts[:, 7].astype(int), contacts[:, 12]
    r1 = np.where(mobile[i1], radius[i1], np.inf)
    r2 = np.where(mobile[i2], radius[i2], np.inf)
    return float((delta / (2 * np.minimum(r1, r2))).max())


def run_checks(run_dir: Path, plan: dict, thermo_overlap: list[tuple[int, float]]) -> dict:
    """Overlap, inertial number near the inner wall and steady ring profile of a finished run."""
    checks: dict = {}
    d_min, d = plan["d_min"], plan["d_mean"]
    settle_end = next((ph["step_end"] for ph in plan["phases"] if ph["kind"] == "settle"), 0)
    ovl = [v for s, v in thermo_overlap if v > 0]
    ovl_after = [v for s, v in thermo_overlap if v > 0 and s > settle_end]
    # Thermo (every thermo step): max pair overlap / d_min, an upper bound of overlap / the grain's own d.
    checks["max_overlap_over_d"] = max(ovl) / d_min if ovl else None
    checks["max_overlap_over_d_after_settle"] = max(ovl_after) / d_min if ovl_after else None
    checks["overlap_reference"] = "max pair overlap (thermo, every thermo step) / d_min"
    g = plan["geometry"]
    edges = ring_edges(g["r_mobile_lo"], g["r_mobile_hi"])
    checks["ring_edges"] = edges.tolist()
    dumps = plan["dumps"]
    steady = _steady_window(plan)
    if "particles" in dumps and "contacts" in dumps and dumps["particles"]["format"] == "custom_bin":
        # Exact overlap / own d in every contact frame (radii by id from the last particle frame).
        cols = dumps["particles"]["columns"]
        ci = {c: i for i, c in enumerate(cols)}
        last = None
        for _, a in read_particles_bin(run_dir / dumps["particles"]["files"][0], cols):
            last = a
        if last is not None and len(last):
            ids = last[:, ci["id"]].astype(int)
            radius = np.full(ids.max() + 1, np.inf)
            mobile = np.zeros(ids.max() + 1, bool)
            radius[ids] = last[:, ci["radius"]]
            mobile[ids] = last[:, ci["type"]] == 1
            per_frame = [(s, overlap_over_own_d(c, radius, mobile)) for s, c in
                         read_contacts_local(run_dir / dumps["contacts"]["files"][0], len(dumps["contacts"]["columns"]))]
            if per_frame:
                s_max, v_max = max(per_frame, key=lambda t: t[1])
                checks["max_overlap_over_own_d_contact_frames"] = v_max
                checks["max_overlap_over_own_d_step"] = s_max
                checks["contact_frames"] = len(per_frame)
    if "particles" in dumps and steady and dumps["particles"]["format"] == "custom_bin":
        cols = dumps["particles"]["columns"]
        ci = {c: i for i, c in enumerate(cols)}
        prof, n = np.zeros(len(edges) - 1), 0
        for step, a in read_particles_bin(run_dir / dumps["particles"]["files"][0], cols):
            if not steady[0] <= step <= steady[1]:
                continue
            mob = a[:, ci["type"]] == 1
            prof += ring_omega(a[mob][:, [ci["x"], ci["y"]]], a[mob][:, [ci["vx"], ci["vy"]]], edges)
            n += 1
        if n:
            w = steady[2] * plan["drive"]["omega"]          # signed wall angular velocity
            rel = prof / n / w
            checks["steady_window_steps"] = [steady[0], steady[1]]
            checks["steady_ring_omega_over_wall"] = rel.tolist()
            checks["steady_rings_below_1pct"] = int((np.abs(rel) < 0.01).sum())
            # Local shear rate r d(omega)/dr at the boundary of rings 1 and 2 (the wall-ring-1 difference
            # would count the slip at the rough wall as shear).
            r_mid = 0.5 * (edges[:-1] + edges[1:])
            shear_rate = edges[1] * abs(rel[0] - rel[1]) * abs(w) / (r_mid[1] - r_mid[0])
            pressure, how = None, None
            if "contacts" in dumps:
                ps = [contact_pressure(c, g["r_mobile_lo"], edges[2], g["fill_height"])
                      for s, c in read_contacts_local(run_dir / dumps["contacts"]["files"][0],
                                                      len(dumps["contacts"]["columns"]))
                      if steady[0] <= s <= steady[1] and len(c)]
                if ps:
                    pressure, how = float(np.mean(ps)), "contact stress in rings 1-2 (steady window)"
            if pressure is None or pressure <= 0:
                pressure = plan["packing_fraction"] * plan["density"] * plan["gravity"] * g["fill_height"] / 2
                how = "hydrostatic phi rho g H/2"
            checks["inertial_number_inner"] = inertial_number(shear_rate, d, pressure, plan["density"])
            checks["inertial_number_inputs"] = {"shear_rate": shear_rate, "pressure": pressure,
                                                "pressure_from": how,
                                                "shear_rate_from": "rings 1-2: r (omega_1 - omega_2) / dr"}
    return checks


def _steady_window(plan: dict):
    """Second half of the longest shear phase before the first reversal: (step_lo, step_hi, drive)."""
    first = next((ph for ph in plan["phases"] if ph["kind"] == "shear"), None)
    if first is None:
        return None
    same = [ph for ph in plan["phases"] if ph["kind"] == "shear" and ph["drive"] == first["drive"]
            and ph["step_start"] < _first_reversal(plan)]
    ph = max(same, key=lambda p: p["steps"])
    return (ph["step_start"] + ph["steps"] // 2, ph["step_end"], ph["drive"])


def _first_reversal(plan: dict) -> int:
    last = 0
    for ph in plan["phases"]:
        if ph["kind"] == "shear":
            if last and ph["drive"] != last:
                return ph["step_start"]
            last = ph["drive"]
    return 1 << 62
