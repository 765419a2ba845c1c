"""Post-run checks the runner records in meta.json (overlap, inertial number, steady ring profile).

These are sanity checks of the DEM run, not the analysis; they read the dumps with the suite's own readers
(compare.io, one module per format) and use its observables (compare.observables), so that each format and
each observable is implemented once.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from compare.geometry import Rings
from compare.io.dump_binary import DumpCustomBinary
from compare.io.dump_local import DumpLocal
from compare.observables.fabric import branch_vectors, contact_points
from compare.observables.rings import ring_omega
from compare.observables.stress import ring_stress


def _contact_frames(run_dir: Path, spec: dict):
    return DumpLocal(run_dir / spec["files"][0], keywords=spec.get("keywords"), columns=spec["columns"])


def _particle_frames(run_dir: Path, spec: dict):
    return DumpCustomBinary(run_dir / spec["files"][0], spec["columns"])


def inertial_number(shear_rate: float, d: float, pressure: float, density: float) -> float:
    """I = gamma_dot d / sqrt(P / rho_s): below ~1e-2 the flow is quasi-static (GDR MiDi 2004)."""
    return shear_rate * d / math.sqrt(pressure / density)


def contact_pressure(frame, rings: Rings, height: float) -> float:
    """Mean Love-Weber pressure tr(sigma)/3 over `rings` (compression positive) in one contact frame."""
    x1, x2 = frame.vectors("x1", "y1", "z1"), frame.vectors("x2", "y2", "z2")
    l = branch_vectors(x1, x2)
    cp = contact_points(x1, x2, frame.vectors("cpx", "cpy", "cpz") if "cpx" in frame else None, l)
    _, pressure, volume, _ = ring_stress(frame.vectors("fx", "fy", "fz"), l, cp, rings, height)
    ok = np.isfinite(pressure)
    return float((pressure[ok] * volume[ok]).sum() / volume[ok].sum())


def overlap_over_own_d(i1, i2, delta, radius: np.ndarray, mobile: np.ndarray) -> float:
    """Largest overlap / d of a mobile grain in one contact frame: delta / (2 r_k) over the mobile grains k
    of each pair; radius and mobile are indexed by atom id."""
    if not len(delta):
        return 0.0
    i1, i2 = np.asarray(i1).astype(int), np.asarray(i2).astype(int)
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
    rings = Rings.equal_width(g["r_mobile_lo"], g["r_mobile_hi"], 6)
    edges = np.append(rings.r_lo, rings.r_hi[-1])
    checks["ring_edges"] = edges.tolist()
    dumps = plan["dumps"]
    steady = _steady_window(plan)
    if "particles" in dumps and "contacts" in dumps and dumps["particles"]["format"] == "custom_bin":
        # Exact overlap / own d in every contact frame (radii by id from the last particle frame).
        parts = _particle_frames(run_dir, dumps["particles"])
        last = parts[len(parts) - 1] if len(parts) else None
        if last is not None and len(last):
            ids = last["id"].astype(int)
            radius = np.full(ids.max() + 1, np.inf)
            mobile = np.zeros(ids.max() + 1, bool)
            radius[ids] = last["radius"]
            mobile[ids] = last["type"] == 1
            per_frame = [(c.step, overlap_over_own_d(c["id1"], c["id2"], c["delta"], radius, mobile))
                         for c in _contact_frames(run_dir, dumps["contacts"])]
            if per_frame:
                s_max, v_max = max(per_frame, key=lambda t: t[1])
                checks["max_overlap_over_own_d_contact_frames"] = v_max
                checks["max_overlap_over_own_d_step"] = s_max
                checks["contact_frames"] = len(per_frame)
    if "particles" in dumps and steady and dumps["particles"]["format"] == "custom_bin":
        prof, n = np.zeros(rings.n), 0
        for a in _particle_frames(run_dir, dumps["particles"]):
            if not steady[0] <= a.step <= steady[1]:
                continue
            mob = a["type"] == 1
            prof += ring_omega(a["x"][mob], a["y"][mob], a["vx"][mob], a["vy"][mob], rings)[0]
            n += 1
        if n:
            w = steady[2] * plan["drive"]["omega"]          # signed wall angular velocity
            rel = prof / n / w
            checks["steady_window_steps"] = [steady[0], steady[1]]
            checks["steady_ring_omega_over_wall"] = rel.tolist()
            checks["steady_rings_below_1pct"] = int((np.abs(rel) < 0.01).sum())
            # Local shear rate r d(omega)/dr at the boundary of rings 1 and 2 (the wall-ring-1 difference
            # would count the slip at the rough wall as shear).
            r_mid = rings.r_mid
            shear_rate = edges[1] * abs(rel[0] - rel[1]) * abs(w) / (r_mid[1] - r_mid[0])
            pressure, how = None, None
            if "contacts" in dumps:
                inner = Rings(edges[:3])
                ps = [contact_pressure(c, inner, g["fill_height"]) for c in _contact_frames(run_dir, dumps["contacts"])
                      if steady[0] <= c.step <= steady[1] and len(c)]
                if ps:
                    pressure, how = float(np.mean(ps)), "contact stress in rings 1-2 (steady window)"
            if pressure is None or not pressure > 0:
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
