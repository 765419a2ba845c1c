"""Stops that end at rest (opt-in scene section ``[stops]``).

A stop phase keeps its planned step range (its ``travel_d`` is the maximum, so every phase's step_start /
step_end in the plan, meta.json, restarts and the analysis stays true), but runs in chunks of ``chunk_d``
wall travel; after each chunk LIGGGHTS compares the translational kinetic energy per mobile grain,
``ke(mobile)/count(mobile)`` (a group function: current between runs), with ``ke_threshold``. The first chunk
end below it is the stop's rest step; the stop then runs on to its planned end, where the energy must still be
below the threshold. A stop that is not at rest by its planned end prints an ERROR naming the scene and the
key and quits (the runner fails the run: no DONE).
Why not end the phase early: the step ranges would then depend on the run, and restarts, resumes and the
analysis all rely on the planned ones; nor reset the timestep to the planned end (``reset_timestep``): the
time origin of the glued walls' ``fix move`` and every time series would jump.

``stops.txt`` (docs/contracts.md): per stop a ``rest`` row (the rest step and its kinetic energy) and an
``end`` row (the planned end and the kinetic energy there), read into meta.json ``stops`` by the runner.
"""
from __future__ import annotations

STOPS_FILE = "stops.txt"
STOPS_COLUMNS = ("phase", "event", "step", "ke_per_grain")


def stops_plan(scene: dict, steps_of) -> dict | None:
    """The [stops] numbers for the plan (None without the section): threshold (J per grain), chunk (steps)."""
    s = scene.get("stops")
    if not s:
        return None
    return {"ke_threshold": s["ke_threshold"], "chunk": steps_of(s["chunk_d"]), "file": STOPS_FILE,
            "columns": list(STOPS_COLUMNS)}


def header_lines(p: dict) -> list[str]:
    """Protocol lines before phase 1: the stops file with its header (a resumed deck skips them: no truncation)."""
    if not p.get("stops"):
        return []
    return ["variable        ke_grain equal ke(mobile)/count(mobile)   # J per mobile grain, translational",
            f"print           \"# {' '.join(STOPS_COLUMNS)}\" file {STOPS_FILE} screen no"]


def run_lines(scene_name: str, p: dict, k: int) -> list[str]:
    """The runs of stop phase k (1-based) in chunks, with the rest test after each (see the module docstring)."""
    ph, st = p["phases"][k - 1], p["stops"]
    thr, name = st["ke_threshold"], ph["name"]
    ends = list(range(ph["step_start"] + st["chunk"], ph["step_end"], st["chunk"])) + [ph["step_end"]]
    out = []
    for s in ends:
        out += [f"run             {s} upto",
                f"if              \"${{ke_grain}} < {thr:.10g}\" then \"jump SELF rest_{name}\""]
    out += [f"print           \"ERROR: scene {scene_name}: stop {name} did not come to rest by its planned end (step "
            f"{ph['step_end']}): kinetic energy ${{ke_grain}} J per grain >= stops.ke_threshold = {thr:.10g}; "
            "lengthen its travel_d or raise stops.ke_threshold\"",
            "quit",
            f"label           rest_{name}",
            f"print           \"{name} rest ${{stp}} ${{ke_grain}}\" append {STOPS_FILE} screen no",
            f"run             {ph['step_end']} upto",
            f"print           \"{name} end ${{stp}} ${{ke_grain}}\" append {STOPS_FILE} screen no",
            f"if              \"${{ke_grain}} >= {thr:.10g}\" then &",
            f"                \"print 'ERROR: scene {scene_name}: stop {name} was at rest but its kinetic energy rose "
            f"again to ${{ke_grain}} J per grain (>= stops.ke_threshold) by its planned end (step {ph['step_end']}); "
            "lengthen its travel_d'\" \"quit\""]
    return out


def read_stops(path) -> list[dict]:
    """stops.txt as [{"phase", "rest_step", "ke_rest", "end_step", "ke_end"}] in phase order."""
    out: dict[str, dict] = {}
    with open(path) as fh:
        for ln in fh:
            w = ln.split()
            if len(w) != 4 or ln.startswith("#"):
                continue
            row = out.setdefault(w[0], {"phase": w[0]})
            row[f"{w[1]}_step"], row[f"ke_{w[1]}"] = int(w[2]), float(w[3])
    return list(out.values())
