"""Contact dumps without ``pos`` (scene ``[outputs] contacts_pos = false``, default true).

The contact dump then carries ``id force delta`` only (dem_inputs.formats.CONTACT_KEYWORDS_NO_POS): the positions
of each contact's two atoms are the particle dump's at the same step (binary doubles; the analysis joins them by
id, compare.io.contacts_join). That needs a particle frame at every contact step: in every dumped phase the contact
interval (in steps) must be a whole multiple of the particle interval (LIGGGHTS writes a dump at the multiples of
its interval, so then every contact step is a particle step).

The scene check refuses a scene that breaks this rather than moving the contact interval onto the particle grid:
the scene's intervals stay what its file says (the frame counts of the stationarity test and the meta.json
intervals follow the file), and the message names the value that would do.
"""
from __future__ import annotations


def dump_intervals(scene: dict) -> list[dict]:
    """Per phase {name, kind, particles, contacts}: the dump intervals in steps, as dem_inputs.deck.plan sets
    them (the same helpers, without building the walls: cheap enough for the scene check)."""
    from .deck import _interval, _timescales, grain_diameters
    gr, nu, out = scene["grains"], scene["numerics"], scene["outputs"]
    sizes = grain_diameters(gr["d_mean"], gr["polydispersity"], gr["n_sizes"])
    steps_per_d = gr["d_mean"] / (nu["wall_speed"] * _timescales(scene, sizes)["dt"])
    steps_of, _ = _interval(steps_per_d, 1)
    base = steps_of(out["torque_every_d"]) if out["torque"] else 1
    _, every = _interval(steps_per_d, base)
    return [{"name": p["name"], "kind": p["kind"],
             "particles": every(p["particles_every_d"] or out["particles_every_d"]),
             "contacts": every(p["contacts_every_d"] or out["contacts_every_d"])} for p in scene["phases"]]


def check_contacts_pos(scene: dict) -> str | None:
    """What is wrong with ``outputs.contacts_pos = false`` in this scene (naming the keys), or None."""
    out = scene["outputs"]
    if out.get("contacts_pos", True) or not out["contacts"]:
        return None
    if not out["particles"]:
        return ("outputs.contacts_pos = false needs outputs.particles = true: the contacts' atom positions come "
                "from the particle dump")
    dumped = False
    for i, (p, iv) in enumerate(zip(scene["phases"], dump_intervals(scene))):
        dumped = dumped or p["kind"] not in ("fill", "settle")      # the dumps begin after pouring and settling
        if not dumped or iv["contacts"] % iv["particles"] == 0:
            continue
        c_key = f"phases[{i}].contacts_every_d" if p["contacts_every_d"] else "outputs.contacts_every_d"
        p_key = f"phases[{i}].particles_every_d" if p["particles_every_d"] else "outputs.particles_every_d"
        c_d = p["contacts_every_d"] or out["contacts_every_d"]
        p_d = p["particles_every_d"] or out["particles_every_d"]
        fix = p_d * max(1, round(c_d / p_d))
        # a whole multiple in d can still miss in steps (each interval is rounded to whole torque intervals)
        hint = (f"e.g. {fix:g}" if abs(fix - c_d) > 1e-9 * c_d else
                "in steps: both are rounded to whole torque intervals, so make the particle interval a whole "
                "multiple of outputs.torque_every_d too")
        return (f"outputs.contacts_pos = false: in phase {p['name']!r} the contact dump ({c_key} = {c_d:g}, every "
                f"{iv['contacts']} steps) is not on the particle dump's grid ({p_key} = {p_d:g}, every "
                f"{iv['particles']} steps), so some contact frames would have no particle frame to take the "
                f"positions from; make {c_key} a whole multiple of {p_key} ({hint}) or set outputs.contacts_pos = true")
    return None
