"""Stops that end at rest (opt-in scene section ``[stops]``).

A stop phase keeps its planned step range (its ``travel_d`` is the maximum, so every phase's step_start /
step_end in the plan, meta.json, restarts and the analysis stays true), but runs in chunks of ``chunk_d``
wall travel; after each chunk LIGGGHTS compares a translational kinetic energy per grain, ``ke_grain``, with
the stop's limit. The first chunk end below it is the stop's rest step; the stop then runs on to its planned
end, where the energy must still be below the limit. A stop that is not at rest by its planned end prints an
ERROR naming the scene and the key and quits (the runner fails the run: no DONE).
Why not end the phase early: the step ranges would then depend on the run, and restarts, resumes and the
analysis all rely on the planned ones; nor reset the timestep to the planned end (``reset_timestep``): the
time origin of the glued walls' ``fix move`` and every time series would jump.

The measure (``stops.measure``):
- ``"mobile"`` (default, the deck of before the key): ``ke(mobile)/count(mobile)``, a group function (current
  between runs). Without gravity a few rattlers fly freely between rare collisions and carry the mean.
- ``"skeleton"``: the mean over the mobile grains with >= 2 grain contacts (without gravity a grain in static
  equilibrium needs two), from ``compute contact/atom`` and ``compute ke/atom`` summed by ``compute reduce``
  over the mobile group; with no such grain it falls back to the mobile mean. contact/atom counts overlaps
  (centre distance <= r_i + r_j) in the pair neighbour list: with the glued wall grains (atoms) yes, with the
  mesh walls (plate, lid) no, so a grain held between the lid and a single grain counts as a rattler (its
  energy leaves the skeleton mean; measured on smoke_lid in docs/liggghts.md). Computes evaluated between runs
  must have been invoked on the run's last step ("Compute used in variable between runs is not current"): the
  deck prints ``ke_grain`` and the skeleton count as thermo columns, and thermo always prints a run's last step.
  Those lines stand before the Protocol (thermo_style needs the variable to exist), so a resumed deck has them.

The limit: ``ke_threshold`` (J per grain), or ``ke_fraction`` of the same measure at the end of the last shear
phase before the stop: read right after that phase's last ``run`` (before write_restart or velocity, which
initialise the system and so mark every compute not current) with immediate ``${ke_grain}`` into the constant
``ke_ref_<stop>``, and written to stops.txt as the stop's ``ref`` row. A deck resumed from the restart between that
shear phase's end and the stop declares it again from that row (:func:`reference_restore_lines`).

``stops.txt`` (docs/contracts.md): per stop a ``ref`` row (with ke_fraction), a ``rest`` row (the rest step and
its kinetic energy) and an ``end`` row (the planned end and the kinetic energy there); with the skeleton measure a
fifth column, the skeleton's grain count. Read into meta.json ``stops`` by the runner (:func:`read_stops`).
"""
from __future__ import annotations

STOPS_FILE = "stops.txt"
STOPS_COLUMNS = ("phase", "event", "step", "ke_per_grain")
MEASURES = ("mobile", "skeleton")


def stops_plan(scene: dict, steps_of) -> dict | None:
    """The [stops] numbers for the plan (None without the section): the limit (ke_threshold in J per grain or
    ke_fraction), chunk (steps), and the measure only when it is not the default (old plans unchanged)."""
    s = scene.get("stops")
    if not s:
        return None
    out = {"ke_threshold": s["ke_threshold"], "chunk": steps_of(s["chunk_d"]), "file": STOPS_FILE,
           "columns": list(STOPS_COLUMNS)}
    if s.get("ke_fraction"):
        out["ke_fraction"] = s["ke_fraction"]
    if s.get("measure", "mobile") != "mobile":
        out["measure"] = s["measure"]
        out["columns"].append("n_skeleton")
    return out


def _skeleton(p: dict) -> bool:
    return bool(p.get("stops")) and p["stops"].get("measure") == "skeleton"


def observable_lines(p: dict) -> list[str]:
    """The skeleton measure's computes and variables, before the thermo line (see the module docstring)."""
    if not _skeleton(p):
        return []
    return ["# Stops' rest measure: translational KE per mobile grain with >= 2 grain contacts (dem_inputs.stops)",
            "compute         contacts_atom all contact/atom   # overlaps per atom: grains and glued grains, "
            "not mesh walls",
            "compute         ke_atom all ke/atom",
            "variable        skeleton_atom atom c_contacts_atom>=2",
            "variable        ke_skeleton_atom atom v_skeleton_atom*c_ke_atom",
            "compute         n_skeleton mobile reduce sum v_skeleton_atom",
            "compute         ke_skeleton mobile reduce sum v_ke_skeleton_atom",
            "variable        n_skel equal c_n_skeleton",
            "# no skeleton grain: the mobile mean (a bed without a skeleton is not at rest)",
            "variable        ke_grain equal (c_n_skeleton>0)*c_ke_skeleton/(c_n_skeleton+(c_n_skeleton<1))"
            "+(c_n_skeleton<1)*ke(mobile)/(count(mobile)+(count(mobile)<1))"]


def thermo_columns(p: dict) -> str:
    """Extra thermo columns: the skeleton measure and count (they make the computes current on a run's last step)."""
    return " v_ke_grain c_n_skeleton" if _skeleton(p) else ""


def header_lines(p: dict) -> list[str]:
    """Protocol lines before phase 1: the stops file with its header (a resumed deck skips them: no truncation)."""
    if not p.get("stops"):
        return []
    head = [] if _skeleton(p) else [
        "variable        ke_grain equal ke(mobile)/count(mobile)   # J per mobile grain, translational"]
    return head + [f"print           \"# {' '.join(p['stops']['columns'])}\" file {STOPS_FILE} screen no"]


def shear_before(phases: list[dict], k: int) -> int | None:
    """The 1-based index of the last shear phase before phase k (1-based), None when there is none."""
    return next((j for j in range(k - 1, 0, -1) if phases[j - 1]["kind"] == "shear"), None)


def reference_lines(p: dict, k: int) -> list[str]:
    """After the last run of phase k: with ke_fraction, for each stop whose shear phase k is, the reference
    ``ke_ref_<stop>`` (immediate ``${ke_grain}``: a constant), its limit and the ``ref`` row. Right after the run:
    any command that initialises the system (write_restart, velocity) marks every compute as not current."""
    st = p.get("stops") or {}
    if not st.get("ke_fraction") or p["phases"][k - 1]["kind"] != "shear":
        return []
    frac, extra, out = f"{st['ke_fraction']:.10g}", " ${n_skel}" if _skeleton(p) else "", []
    for j, ph in enumerate(p["phases"], 1):
        if ph["kind"] == "stop" and shear_before(p["phases"], j) == k:
            name = ph["name"]
            out += [f"variable        ke_ref_{name} equal ${{ke_grain}}   # the shear phase's last step (immediate)",
                    f"variable        ke_lim_{name} equal {frac}*${{ke_ref_{name}}}",
                    f"print           \"{name} ref ${{stp}} ${{ke_ref_{name}}}{extra}\" append {STOPS_FILE} screen no"]
    return out


def reference_restore_lines(p: dict, name: str, ke_ref: float) -> list[str]:
    """A deck resumed at the start of stop ``name`` (dem_inputs.resume): its reference and limit as the shear
    phase before it set them, from stops.txt's ``ref`` row (no row is written again)."""
    return [f"variable        ke_ref_{name} equal {ke_ref:.17g}   # stops.txt's ref row (resumed after the shear)",
            f"variable        ke_lim_{name} equal {p['stops']['ke_fraction']:.10g}*${{ke_ref_{name}}}"]


def cut_stops(path, step: int) -> int:
    """stops.txt cut back to restart ``step`` for a resume: the rows after it go (the resumed run writes them
    again); the header and the rows at or before it stay. Returns the rows kept."""
    lines = open(path).read().splitlines(keepends=True)
    keep = [ln for ln in lines if ln.startswith("#") or len(ln.split()) < 3 or int(ln.split()[2]) <= step]
    with open(path, "w") as fh:
        fh.writelines(keep)
    return sum(1 for ln in keep if not ln.startswith("#"))


def _limit(p: dict, name: str) -> tuple[str, str, str]:
    """(the stop's limit as deck text, the key, the limit's words in messages)."""
    st = p["stops"]
    if not st.get("ke_fraction"):
        thr = f"{st['ke_threshold']:.10g}"
        return thr, "stops.ke_threshold", f"stops.ke_threshold = {thr}"
    return (f"${{ke_lim_{name}}}", "stops.ke_fraction", f"stops.ke_fraction = {st['ke_fraction']:.10g} x "
            f"${{ke_ref_{name}}} J at the end of the shear phase = ${{ke_lim_{name}}}")


def run_lines(scene_name: str, p: dict, k: int) -> list[str]:
    """The runs of stop phase k (1-based) in chunks, with the rest test after each (see the module docstring)."""
    ph, st = p["phases"][k - 1], p["stops"]
    name = ph["name"]
    lim, key, words = _limit(p, name)
    out = []
    extra = " ${n_skel}" if _skeleton(p) else ""
    ends = list(range(ph["step_start"] + st["chunk"], ph["step_end"], st["chunk"])) + [ph["step_end"]]
    for s in ends:
        out += [f"run             {s} upto",
                f"if              \"${{ke_grain}} < {lim}\" then \"jump SELF rest_{name}\""]
    out += [f"print           \"ERROR: scene {scene_name}: stop {name} did not come to rest by its planned end (step "
            f"{ph['step_end']}): kinetic energy ${{ke_grain}} J per grain >= {words}; "
            f"lengthen its travel_d or raise {key}\"",
            "quit",
            f"label           rest_{name}",
            f"print           \"{name} rest ${{stp}} ${{ke_grain}}{extra}\" append {STOPS_FILE} screen no",
            f"run             {ph['step_end']} upto",
            f"print           \"{name} end ${{stp}} ${{ke_grain}}{extra}\" append {STOPS_FILE} screen no",
            f"if              \"${{ke_grain}} >= {lim}\" then &",
            f"                \"print 'ERROR: scene {scene_name}: stop {name} was at rest but its kinetic energy rose "
            f"again to ${{ke_grain}} J per grain (>= {key}) by its planned end (step {ph['step_end']}); "
            "lengthen its travel_d'\" \"quit\""]
    return out


def read_stops(path, plan_stops: dict | None = None) -> list[dict]:
    """stops.txt as [{"phase", "rest_step", "ke_rest", "end_step", "ke_end"}] in phase order; with ke_fraction
    also "ref_step", "ke_ref" (the shear phase's value); with the skeleton measure "n_rest", "n_end" (and
    "n_ref"). Given the plan's ``stops``, each row also has "measure" and "ke_limit" (J per grain: the threshold,
    or ke_fraction x ke_ref)."""
    out: dict[str, dict] = {}
    with open(path) as fh:
        for ln in fh:
            w = ln.split()
            if len(w) not in (4, 5) or ln.startswith("#"):
                continue
            row = out.setdefault(w[0], {"phase": w[0]})
            row[f"{w[1]}_step"], row[f"ke_{w[1]}"] = int(w[2]), float(w[3])
            if len(w) == 5:
                row[f"n_{w[1]}"] = int(float(w[4]))
    rows = list(out.values())
    if plan_stops:
        frac = plan_stops.get("ke_fraction")
        for r in rows:
            r["measure"] = plan_stops.get("measure", "mobile")
            r["ke_limit"] = frac * r["ke_ref"] if frac and "ke_ref" in r else (None if frac else
                                                                                plan_stops["ke_threshold"])
    return rows
