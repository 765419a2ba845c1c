"""The stops and the lid of one run, for checks.json and the report (issue 18).

- Stops: the kinetic energy per grain at each stop's rest step and at its planned end, from meta.json
  ``stops`` (stops.txt of a ``[stops]`` scene, with the shear phase's reference for ``ke_fraction``), beside the
  energy of the last particle frame of the stop (1/2 m v^2 per mobile grain, the dump's velocities: mean,
  median and the skeleton's mean, grains with >= 2 grain contacts) that every run has. Without ``[stops]`` the
  stop's end is "not measured" by LIGGGHTS: only the dump's values are given.
- Lid: ``dem_inputs.lid.servo_check`` over lid.txt (the servo holds P within hold_tolerance in the shear
  phases), with the lid's mean force over its target and mean height per shear phase.
"""
from __future__ import annotations

import json

import numpy as np

from dem_inputs.lid import servo_check


def contact_numbers(x: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Grain contacts per grain as LIGGGHTS' compute contact/atom counts them: overlaps, centre distance
    <= r_i + r_j, with every atom of the frame (glued wall grains included; mesh walls are not atoms)."""
    from scipy.spatial import cKDTree
    if len(x) < 2:
        return np.zeros(len(x), int)
    i, j = cKDTree(x).query_pairs(2.0 * float(radius.max()), output_type="ndarray").T
    touch = np.linalg.norm(x[i] - x[j], axis=1) <= radius[i] + radius[j]
    return np.bincount(i[touch], minlength=len(x)) + np.bincount(j[touch], minlength=len(x))


def _ke_per_grain(fr, mobile_types, density: float) -> tuple[float, float, float, int]:
    """(mean, median, skeleton mean, skeleton count) of 1/2 m v^2 over the mobile grains of a particle frame (J).
    The skeleton: the mobile grains with >= 2 grain contacts (:func:`contact_numbers`; dem_inputs.stops' skeleton
    measure). Without gravity a rattler keeps its speed between rare collisions and carries most of the mean."""
    m = np.isin(fr["type"], list(mobile_types))
    if not m.any():
        return float("nan"), float("nan"), float("nan"), 0
    r = np.asarray(fr["radius"], float)
    mass = density * 4.0 / 3.0 * np.pi * r[m] ** 3
    ke = 0.5 * mass * sum(np.asarray(fr[c][m], float) ** 2 for c in ("vx", "vy", "vz"))
    skel = contact_numbers(np.column_stack([np.asarray(fr[c], float) for c in "xyz"]), r)[m] >= 2
    return float(np.mean(ke)), float(np.median(ke)), float(np.mean(ke[skel])) if skel.any() else float("nan"), \
        int(skel.sum())


def _measure(run) -> dict:
    """The scene's [stops] limit and measure (scene.json): {} without [stops]."""
    path = run.path / "scene.json"
    return (json.loads(path.read_text()).get("stops") or {}) if path.is_file() else {}


def stops_check(run) -> dict:
    """checks key stops: per stop phase {phase, step_end, dump_step, ke_dump, ke_dump_median, ke_dump_skeleton,
    n_skeleton (J per grain at the last particle frame of the stop: mean, median, skeleton mean and count),
    ke_shear, ke_shear_skeleton (the mean and skeleton mean at the last particle frame of the shear phase before
    it), ke_over_shear, ke_median_over_shear (over the shear's mean), ke_skeleton_over_shear (over the shear's
    skeleton mean): how far it came to rest; from stops.txt (None when not measured): rest_step, ke_rest,
    ke_end, ke_ref (LIGGGHTS' measure at the shear phase's end, with ke_fraction), ke_limit, ke_end_over_ref};
    stops_ke_threshold (J per grain, None: not measured, or a ke_fraction), stops_ke_fraction, stops_measure."""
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
                last[ph["name"]] = fr
    ke = {n: (fr.step, *_ke_per_grain(fr, meta["types"]["mobile"], meta["grains"]["density"]))
          for n, fr in last.items()}
    rows = [_stop_row(p, measured.get(p["name"], {}), ke.get(p["name"]), ke.get(before[p["name"]])) for p in stops]
    st = _measure(run) if measured else {}
    return {"stops": rows, "stops_ke_threshold": st.get("ke_threshold") or None,
            "stops_ke_fraction": st.get("ke_fraction"), "stops_measure": st.get("measure", "mobile") if st else None}


def _stop_row(p: dict, s: dict, ke, ke_shear) -> dict:
    step, mean, med, skel, n = ke or (None,) * 5
    _, sh_mean, _, sh_skel, _ = ke_shear or (None,) * 5
    return {"phase": p["name"], "step_end": p["step_end"], "dump_step": step, "ke_dump": mean,
            "ke_dump_median": med, "ke_dump_skeleton": skel, "n_skeleton": n, "ke_shear": sh_mean,
            "ke_shear_skeleton": sh_skel, "ke_over_shear": _over(mean, sh_mean),
            "ke_median_over_shear": _over(med, sh_mean), "ke_skeleton_over_shear": _over(skel, sh_skel),
            "rest_step": s.get("rest_step"), "ke_rest": s.get("ke_rest"), "ke_end": s.get("ke_end"),
            "ke_ref": s.get("ke_ref"), "ke_limit": s.get("ke_limit"), "ke_end_over_ref": _over(s.get("ke_end"),
                                                                                              s.get("ke_ref"))}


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
