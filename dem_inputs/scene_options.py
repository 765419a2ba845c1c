"""Opt-in scene sections (dem_inputs.scene): their schema and the checks of each against the rest of the scene.

An opt-in section is in the canonical scene (and so in the run's hash) only when the scene file has it, every
key then filled in; a scene without it validates, renders and hashes exactly as before the section existed.
"""
from __future__ import annotations

from .stops import MEASURES


def _pos(v):
    return v > 0


def _nonneg(v):
    return v >= 0


CONFINEMENT_MODES = ("gravity", "lid")
OPTIONAL_SCHEMA: dict[str, dict[str, tuple]] = {
    "confinement": {
        # "gravity": the bed's own weight (a free surface); "lid": gravity off after the settle and a frictionless
        # servo lid holding the pressure (dem_inputs.lid).
        "mode": ((str,), "gravity", lambda v: v in CONFINEMENT_MODES, f"must be one of {CONFINEMENT_MODES}"),
        # The lid's pressure (Pa), or the stiffness number kappa = (E / ((1 - nu^2) P))^(2/3) that sets it:
        # exactly one of the two (0 = not given).
        "pressure": ((float, int), 0.0, _pos, "must be > 0 (Pa, the lid's pressure on the bed)"),
        "kappa": ((float, int), 0.0, _pos, "must be > 0 (stiffness number (E / ((1 - nu^2) P))^(2/3))"),
        # The settle phase at whose start gravity goes off and the lid goes on (after a settle under gravity).
        "lid_phase": ((str,), "", None, ""),
        # The lid starts this far (in d) above the highest grain centre: more than a grain radius.
        "lid_gap_d": ((float, int), 1.0, _pos, "must be > 0 (d, lid start above the highest grain centre)"),
        # Servo: the fastest the lid moves (m/s; 0 = the wall speed) and its PID gains (LIGGGHTS mesh module
        # servo; tuned on the smoke cell, docs/liggghts.md).
        "vel_max": ((float, int), 0.0, _nonneg, "must be >= 0 (m/s; 0 = numerics.wall_speed)"),
        "kp": ((float, int), 5.0, _nonneg, "must be >= 0"),
        "ki": ((float, int), 0.0, _nonneg, "must be >= 0"),
        "kd": ((float, int), 0.0, _nonneg, "must be >= 0"),
        # The lid force averaged over windows of servo_window_d wall travel in the shear phases: within
        # hold_tolerance of P A it holds P; beyond servo_tolerance the servo failed (the run is marked failed).
        "servo_window_d": ((float, int), 1.0, _pos, "must be > 0 (wall travel in d)"),
        "hold_tolerance": ((float, int), 0.02, lambda v: 0 < v < 1, "must be in (0, 1)"),
        "servo_tolerance": ((float, int), 0.10, lambda v: 0 < v < 1, "must be in (0, 1)"),
    },
    "timestep_check": {
        # check/timestep/gran limits from the scene's own timestep (numerics.timestep_warn_fraction is then
        # unused), capped by the largest fractions the suite accepts: LIGGGHTS warns when dt exceeds
        # rayleigh_margin x min(the scene's dt / t_R, rayleigh_max) (a timestep larger than accepted, or a grain
        # smaller or softer than planned), or min(the planned dt / t_H at hertz_speed_factor x the fastest planned
        # speed, hertz_max) (grains faster than the fill's fall or the wall: t_H ~ v^-1/5).
        "rayleigh_max": ((float, int), 0.2, lambda v: 0 < v <= 0.5, "must be in (0, 0.5]"),
        "rayleigh_margin": ((float, int), 1.02, lambda v: v > 1, "must be > 1"),
        # 0.15: at least about 7 steps per Hertz contact at the fastest speed (the default plans 9 at its fall)
        "hertz_max": ((float, int), 0.15, lambda v: 0 < v <= 0.5, "must be in (0, 0.5]"),
        "hertz_speed_factor": ((float, int), 3.0, lambda v: v > 1, "must be > 1"),
    },
    "stops": {
        # Stops that end at rest (dem_inputs.stops): a stop runs in chunks of chunk_d wall travel until the
        # translational kinetic energy per mobile grain is below ke_threshold (J); its travel_d is the maximum.
        # ke_threshold (J per grain) or, in OPTIONAL_KEYS, ke_fraction: exactly one (0 = not given).
        "ke_threshold": ((float, int), 0.0, _pos, "must be > 0 (J per mobile grain)"),
        "chunk_d": ((float, int), 0.02, _pos, "must be > 0 (wall travel in d)"),
    },
}

# Opt-in keys of the always-present sections and of [confinement]: in the canonical scene only when the file
# gives them (read with .get(key, default)), so the decks and hashes of scenes without them do not move.
OPTIONAL_KEYS: dict[str, dict[str, tuple]] = {
    "outputs": {
        # The z force of the bottom plate and of the lid on each grain as particle-dump columns
        # (formats.WALL_FORCE_COLUMNS; store_force on their fix wall/gran): the stress closure's wall terms.
        "wall_forces": ((bool,), False, None, ""),
        # false: the contact dump without pos, the analysis takes the positions from the particle dump by id
        # (dem_inputs.contacts_pos: its interval must then be on the particle dump's grid).
        "contacts_pos": ((bool,), True, None, ""),
    },
    "run": {
        # Restart files also once the servo lid is on (resumed with the lid re-declared, dem_inputs.resume).
        # Absent = false: the lid decks written before resuming with a lid existed keep their text (and hash).
        "restarts_with_lid": ((bool,), False, None, ""),
    },
    "stops": {
        # What is at rest (dem_inputs.stops): "mobile", the mean over the mobile grains (the deck of before the
        # key), or "skeleton", the mean over the mobile grains with >= 2 grain contacts (rattlers left out).
        "measure": ((str,), "mobile", lambda v: v in MEASURES, f"must be one of {MEASURES}"),
        # At rest below this fraction of the same measure at the end of the last shear phase before the stop.
        "ke_fraction": ((float, int), 0.0, lambda v: 0 < v < 1, "must be in (0, 1) (of the shear phase's energy)"),
    },
}


def check_stops(scene: dict) -> str | None:
    """The [stops] section: one limit, stop phases to apply it to (each after a shear phase for ke_fraction), chunks
    no longer than the shortest stop."""
    s = scene["stops"]
    if (s["ke_threshold"] > 0) == bool(s.get("ke_fraction")):
        return ("stops.ke_threshold or stops.ke_fraction: " + ("give only one" if s["ke_threshold"] > 0 else
                "missing") + " (the kinetic energy per grain a stop must fall below: in J, or as a fraction of "
                "the shear phase's before the stop)")
    phases = scene["phases"]
    stops = [p for p in phases if p["kind"] == "stop"]
    if not stops:
        return "stops: the scene has no stop phase to end at rest"
    first = next((p for p in phases if p["kind"] in ("stop", "shear")), None)
    if s.get("ke_fraction") and first is not None and first["kind"] == "stop":
        return (f"stops.ke_fraction: stop {first['name']!r} has no shear phase before it whose kinetic energy it "
                "could be a fraction of; give stops.ke_threshold (J per grain) instead")
    shortest = min(p["travel_d"] for p in stops)
    if s["chunk_d"] > shortest:
        return f"stops.chunk_d = {s['chunk_d']} is longer than the shortest stop (travel_d = {shortest})"
    return None


def check_confinement(scene: dict) -> str | None:
    """The [confinement] section against the rest of the scene (a lid: its pressure, phase and start):
    what is wrong, naming the key, or None."""
    c, gr, g = scene["confinement"], scene["grains"], scene["geometry"]
    if c["mode"] != "lid":
        return None
    if (c["pressure"] > 0) == (c["kappa"] > 0):
        return "confinement.pressure or confinement.kappa: give exactly one (> 0) for a lid"
    names = [p["name"] for p in scene["phases"]]
    if c["lid_phase"] not in names:
        return (f"confinement.lid_phase = {c['lid_phase']!r} names no phase (phases: {', '.join(names)}); "
                "give the settle phase at whose start the lid goes on")
    k = names.index(c["lid_phase"])
    kinds = [p["kind"] for p in scene["phases"]]
    if kinds[k] != "settle" or "settle" not in kinds[:k]:
        return (f"confinement.lid_phase = {c['lid_phase']!r} must be a settle phase after a settle under "
                "gravity (the bed settles before the lid presses it)")
    r_grain = gr["d_mean"] * (1 + gr["polydispersity"]) / 2
    if c["lid_gap_d"] * gr["d_mean"] <= r_grain:
        return (f"confinement.lid_gap_d = {c['lid_gap_d']}: the lid would start inside the grains (it starts "
                f"lid_gap_d d above the highest grain centre; the largest grain radius is "
                f"{r_grain / gr['d_mean']:g} d)")
    if g["fill_height"] + c["lid_gap_d"] * gr["d_mean"] + r_grain >= g["height"]:
        return (f"confinement.lid_gap_d = {c['lid_gap_d']}: a lid that far above the bed is above the box top "
                f"(geometry.height = {g['height']})")
    if scene["outputs"].get("wall_forces") and any(p["kind"] not in ("fill", "settle") for p in scene["phases"][:k]):
        return (f"outputs.wall_forces with confinement.lid_phase = {c['lid_phase']!r}: the lid must go on before "
                f"the first shear or stop phase (the particle dump, declared there, carries the lid's force)")
    if (why := _servo_gain_too_high(scene)):
        return why
    if c["servo_tolerance"] < c["hold_tolerance"]:
        return (f"confinement.servo_tolerance = {c['servo_tolerance']} is below confinement.hold_tolerance = "
                f"{c['hold_tolerance']}")
    return None


def _servo_gain_too_high(scene: dict) -> str | None:
    """A servo gain at which the lid oscillates (dem_inputs.lid.servo_gain above SERVO_GAIN_MAX)."""
    from .lid import SERVO_GAIN_MAX, kappa_of, pressure_from_kappa, servo_gain, servo_kp
    c, gr = scene["confinement"], scene["grains"]
    p = c["pressure"] or pressure_from_kappa(c["kappa"], gr["youngs_modulus"], gr["poisson"])
    kappa, v = kappa_of(p, gr["youngs_modulus"], gr["poisson"]), c["vel_max"] or scene["numerics"]["wall_speed"]
    g = servo_gain(c["kp"], v, p, gr["density"], kappa)
    if g <= SERVO_GAIN_MAX:
        return None
    return (f"confinement.kp = {c['kp']:g}: at kappa = {kappa:.4g} the servo's gain vel_max kp sqrt(rho kappa / P) "
            f"= {g:.3g} is above {SERVO_GAIN_MAX:g}, where the lid oscillates (measured); the rule "
            f"(dem_inputs.lid.servo_kp) gives kp = {servo_kp(v, p, gr['density'], kappa):.3g}")


# section -> check(scene) -> message naming the key, or None
OPTIONAL_CHECKS = {"confinement": check_confinement, "stops": check_stops}
