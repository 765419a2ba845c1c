"""The stops and the lid of one run, for checks.json and the report (issue 18).

- Stops: the kinetic energy per mobile grain at each stop's rest step and at its planned end, from meta.json
  ``stops`` (stops.txt of a ``[stops] ke_threshold`` scene), beside the energy of the last particle frame of the
  stop (1/2 m v^2 per mobile grain, the dump's velocities) that every run has. Without a threshold the stop's
  end is "not measured" by LIGGGHTS: only the dump's value is given.
- Lid: ``dem_inputs.lid.servo_check`` over lid.txt (the servo holds P within hold_tolerance in the shear
  phases), with the lid's mean force over its target and mean height per shear phase.
"""
from __future__ import annotations

import json

import numpy as np

from dem_inputs.lid import servo_check


def _ke_per_grain(fr, mobile_types, density: float) -> tuple[float, float]:
    """(mean, median) of 1/2 m v^2 over the mobile grains of a particle frame (J). The median is the force
    skeleton's: without gravity a rattler keeps its speed between rare collisions and carries most of the mean."""
    m = np.isin(fr["type"], list(mobile_types))
    if not m.any():
        return float("nan"), float("nan")
    mass = density * 4.0 / 3.0 * np.pi * np.asarray(fr["radius"][m], float) ** 3
    ke = 0.5 * mass * sum(np.asarray(fr[c][m], float) ** 2 for c in ("vx", "vy", "vz"))
    return float(np.mean(ke)), float(np.median(ke))


def _threshold(run) -> float | None:
    path = run.path / "scene.json"
    if not path.is_file():
        return None
    return (json.loads(path.read_text()).get("stops") or {}).get("ke_threshold")


def stops_check(run) -> dict:
    """checks key stops: per stop phase {phase, step_end, dump_step, ke_dump and ke_dump_median (J per grain at the
    last particle frame of the stop: mean and median), ke_shear (the mean at the last particle frame of the shear
    phase before it), ke_over_shear and ke_median_over_shear (the stop's over that: how far it came to rest),
    ke_rest, rest_step, ke_end (from stops.txt, None when not measured)}; stops_ke_threshold (J per grain, None:
    not measured)."""
    meta = run.meta
    phases = meta["phases"]
    stops = [p for p in phases if p["kind"] == "stop"]
    if not stops:
        return {}
    measured = {s["phase"]: s for s in meta.get("stops") or []}
    before = {p["name"]: _shear_before(phases, p) for p in stops}
    wanted = set(before) | set(before.values())
    last = {}
    if "particles" in run.dumps:
        for fr in run.particles():
            ph = next((p for p in phases if p["step_start"] < fr.step <= p["step_end"]), None)
            if ph is not None and ph["name"] in wanted:
                last[ph["name"]] = (fr.step, *_ke_per_grain(fr, meta["types"]["mobile"], meta["grains"]["density"]))
    rows = []
    for p in stops:
        s = measured.get(p["name"], {})
        step, ke, ke_med = last.get(p["name"], (None, None, None))
        ke_shear = last.get(before[p["name"]], (None, None, None))[1]
        rows.append({"phase": p["name"], "step_end": p["step_end"], "dump_step": step, "ke_dump": ke,
                     "ke_dump_median": ke_med, "ke_shear": ke_shear, "ke_over_shear": _over(ke, ke_shear),
                     "ke_median_over_shear": _over(ke_med, ke_shear),
                     "rest_step": s.get("rest_step"), "ke_rest": s.get("ke_rest"), "ke_end": s.get("ke_end")})
    return {"stops": rows, "stops_ke_threshold": _threshold(run) if measured else None}


def _over(value, scale):
    return value / scale if value is not None and scale else None


def _shear_before(phases: list[dict], stop: dict) -> str | None:
    """The name of the last shear phase before a stop (None when the stop comes first)."""
    k = phases.index(stop)
    return next((p["name"] for p in reversed(phases[:k]) if p["kind"] == "shear"), None)


def lid_check(run, lid_rows) -> dict:
    """checks key lid: the servo check (dem_inputs.lid.servo_check) and per shear phase the lid's mean force
    over its target and mean height (m); {} for a run without a lid."""
    conf = run.meta.get("confinement")
    if not lid_rows or not conf:
        return {}
    d, v, dt = run.meta["grains"]["d_mean"], run.meta["drive"]["wall_speed"], run.timestep
    servo = servo_check(lid_rows, run.meta["phases"], conf, d / (v * dt))
    phases = []
    for p in run.meta["phases"]:
        sel = [(fz, z) for s, _t, fz, z in lid_rows if p["step_start"] < s <= p["step_end"]]
        if p["kind"] == "shear" and sel:
            fz, z = np.array(sel).T
            phases.append({"phase": p["name"], "force_over_target": float(fz.mean() / conf["target_force"]),
                           "z_mean": float(z.mean()), "z_sd": float(z.std())})
    return {"lid": {"servo": servo, "phases": phases, "pressure_target": conf.get("pressure"),
                    "area": conf.get("area")}}
