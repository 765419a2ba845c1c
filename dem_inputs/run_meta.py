"""meta.json of a new run (docs/contracts.md, schema in dem_inputs.meta): what a run is, written before it starts;
and scene.toml, the scene file as the run used it. Pure: no process is started and nothing is written here."""
from __future__ import annotations

import json
import platform

from .meta import SCHEMA, TYPE_INNER_WALL, TYPE_MOBILE, TYPE_OUTER_WALL, phase_entry
from .scene import scene_path



def new_meta(scene: dict, p: dict, h: str, set_name: str | None, version: str, binary: str, command: list[str],
          ranks: int) -> dict:
    inner, outer = p["inner_layer"], p["outer_layer"]
    gr = scene["grains"]
    phases = [phase_entry(ph["name"], ph["kind"], ph["drive"], ph["step_start"], ph["step_end"], ph["theta_start"],
                          ph["theta_end"], ph["wall_travel_d"], dump_every=ph["every"]) for ph in p["phases"]]
    return {
        "schema": SCHEMA, "status": "running",
        "scene": {"name": scene["name"], "hash": h, "set": set_name,
                  "convergence_of": scene["scene"].get("convergence_of") or None, **replica_meta(scene)},
        "seeds": dict(scene["seeds"]),
        "walls": walls_meta(scene, p),
        "liggghts": {"version": version, "binary": binary},
        "launch": {"command": command, "ranks": ranks, "processors": p["processors"] or [0, 0, 1]},
        "timestep": p["dt"], "rayleigh_time": p["rayleigh_time"], "hertz_time": p["hertz_time"],
        "geometry": p["geometry"],
        "grains": {"d_mean": p["d_mean"], "d_min": p["d_min"], "d_max": p["d_max"], "density": gr["density"],
                   "youngs_modulus": gr["youngs_modulus"], "poisson": gr["poisson"],
                   "restitution": gr["restitution"], "friction": gr["friction"], "n_mobile": None,
                   "n_inner_wall": inner["n"], "n_outer_wall": outer["n"], "sizes": p["sizes"],
                   "wall_grain_d": inner["d"], "packing_fraction": p["packing_fraction"]},
        "types": {"mobile": [TYPE_MOBILE], "inner_wall": TYPE_INNER_WALL, "outer_wall": TYPE_OUTER_WALL},
        "drive": p["drive"],
        "gravity": p["gravity"],
        "phases": phases,
        "dumps": p["dumps"],
        "total_steps": p["total_steps"],
        "performance": {"wall_time_s": None, "grain_steps_per_s": None},
        "checks": {},
        "host": platform.node(),
        **({"confinement": p["lid"]} if p.get("lid") else {}),
    }


def replica_meta(scene: dict) -> dict:
    """meta["scene"] keys that let the analysis pool replicas: base (the scene file's name), replica (index
    1.., or None for a plain run). How many replicas a set asks for is not a property of a run (a run is
    reused when the set grows), so it is not recorded here."""
    rep = scene.get("replica") or {}
    return {"base": rep.get("base", scene["name"]), "replica": rep.get("index"),
            "convergence_of_base": rep.get("convergence_of_base", scene["scene"].get("convergence_of") or None)}


def walls_meta(scene: dict, p: dict) -> dict:
    w = scene["walls"]
    out = {"model": w["model"], "bottom": w["bottom"], "bottom_friction": w["bottom_friction"]}
    for side in ("inner", "outer"):
        layer = p[f"{side}_layer"]
        out[side] = {k: layer[k] for k in ("n", "n_target", "n_holes_filled", "largest_hole", "min_distance")
                     if k in layer}
    return out


def scene_text(sc: dict, scene) -> str:
    """What scene.toml of a run directory holds: the scene file (with a replica header) or the canonical dict."""
    rep = sc.get("replica")
    if rep and scene_path(rep["base"]).exists():
        seeds = " ".join(f"{k}={v}" for k, v in sc["seeds"].items())
        return (f"# replica {rep['index']} of the scene below; its seeds (derived from the "
                f"index): {seeds}\n" + scene_path(rep["base"]).read_text())
    if isinstance(scene, dict):
        return "# scene given as a dict; its canonical form (defaults filled in):\n# " + json.dumps(sc) + "\n"
    return scene_path(scene).read_text()


