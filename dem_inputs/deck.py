"""Scene -> one readable LIGGGHTS deck for the Couette cell.

:func:`plan` turns a validated scene into numbers (timestep, geometry, glued layers, phase step ranges,
output intervals, dump columns); :func:`render` writes the deck from a plan, one section writer each
(dem_inputs.deck_sections). Both are pure. Opt-in scene sections add to the plan and the deck only when
present: a servo lid (dem_inputs.lid), stops that end at rest (dem_inputs.stops), timestep-check limits
that can fire (deck_sections.timestep_check). The deck holds
only the computes and dumps the scene's outputs ask for; each phase is its own ``run`` between
``print "PHASE_BEGIN ..."`` / ``"PHASE_END ..."`` markers that the runner follows.

Cell: z is the cylinder axis, the axis through (0, 0). Behind the glued grain layers are smooth primitive
walls (zcylinder r_in and r_out); the bottom plate (zplane 0) is static with the outer cylinder. Atom types:
1 mobile grains, 2 glued grains of the inner cylinder (turn rigidly with it), 3 glued grains of the outer
cylinder (static). Glued layers do not interact with each other (neigh_modify exclude).
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy.spatial import cKDTree

from . import deck_sections as sections
from .formats import (
    PARTICLE_COLUMNS,
    TORQUE_COLUMNS,
    WALL_FORCE_COLUMNS,
    contact_keywords,
    pair_gran_local_columns,
)
from . import stops
from .lid import LID_COLUMNS, LID_FILE, lid_plan
from .stops import stops_plan
from .scene import INSERT_FRACTION, SceneError, primes_after


def rayleigh_time(radius: float, density: float, youngs_modulus: float, poisson: float) -> float:
    """Rayleigh time pi r sqrt(rho/G) / (0.1631 nu + 0.8766), as check/timestep/gran computes it."""
    shear_modulus = youngs_modulus / (2 * (1 + poisson))
    return math.pi * radius * math.sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766)


def hertz_time(radius: float, density: float, youngs_modulus: float, poisson: float, v_max: float) -> float:
    """Hertz contact time 2.87 (m_eff^2 / (r_eff Y_eff^2 v_max))^0.2 of two equal grains (check/timestep/gran)."""
    mass = density * 4.0 / 3.0 * math.pi * radius**3
    m_eff, r_eff = mass / 2, radius / 2
    y_eff = youngs_modulus / (2 * (1 - poisson**2))
    return 2.87 * (m_eff**2 / (r_eff * y_eff**2 * v_max)) ** 0.2


def grain_diameters(d_mean: float, polydispersity: float, n_sizes: int) -> list[float]:
    """Equally spaced diameters over d_mean (1 +- polydispersity), mixed in equal numbers."""
    if n_sizes == 1:
        return [d_mean]
    lo, hi = d_mean * (1 - polydispersity), d_mean * (1 + polydispersity)
    return [lo + (hi - lo) * i / (n_sizes - 1) for i in range(n_sizes)]


def glued_layer(r_centre: float, d: float, z_top: float, z0: float) -> dict:
    """Hexagonal layer of grains of diameter d with centres on a cylinder of radius r_centre.

    The lowest row is centred at z0. Centred on the bottom plate (z0 = 0, half buried; glued grains do not
    feel the plate), the layer's face meets the plate vertically: a grain resting on the plate is pushed
    level or upward, never wedged down into the corner and ground (a row resting on the plate, z0 = d/2,
    doubled the largest overlap there). Neighbours in a row are a chord >= d apart.
    """
    n_phi = math.floor(math.pi / math.asin(min(1.0, d / (2 * r_centre))))
    chord = 2 * r_centre * math.sin(math.pi / n_phi)
    dz = math.sqrt(max(d**2 - (chord / 2) ** 2, (0.5 * d) ** 2))
    n_rows = math.floor((z_top - z0) / dz) + 1
    return {"r": r_centre, "d": d, "n_phi": n_phi, "n_rows": n_rows, "dz": dz, "z0": z0,
            "n": n_phi * n_rows}


@functools.lru_cache(maxsize=16)
def random_layer(r_centre: float, d: float, z_top: float, z0: float, n_target: int, seed: int, min_dist: float,
                 hole_max: float) -> dict:
    """Glued grains of diameter d at random positions on the cylinder r = r_centre (a rough random wall).

    A random sequential deposit: a bottom row centred at z0 (evenly spaced, random phase: as the lattice's
    bottom row it meets the plate vertically, so no grain is wedged and ground in the corner), then grains
    at uniform random (phi, z) in [z0, z_top], each kept if no kept centre is closer than min_dist, until
    n_target grains (the lattice's count: the same coverage) or the deposit jams. Distances are taken in the
    unrolled surface (arc length r phi, z), a little above the chord. Then every hole is filled: while some
    point of the surface lies farther than hole_max from all centres, a grain is put there, so that no mobile
    grain reaches the smooth cylinder behind the layer. Deterministic in `seed`; pure.
    """
    rng = np.random.default_rng(seed)
    circ = 2 * math.pi * r_centre
    n_phi = math.floor(math.pi / math.asin(min(1.0, d / (2 * r_centre))))
    phase = rng.uniform(0, 2 * math.pi / n_phi)
    s_pts = [(phase + 2 * math.pi * k / n_phi) * r_centre for k in range(n_phi)]
    z_pts = [z0] * n_phi
    # Cell list over the unrolled surface, periodic in s.
    cell = min_dist
    n_s = max(1, math.floor(circ / cell))
    cs = circ / n_s
    grid: dict[tuple[int, int], list[int]] = {}

    def key(s_, z_):
        return int(s_ // cs) % n_s, int(math.floor((z_ - z0) / cell))

    def add(s_, z_):
        s_pts.append(s_)
        z_pts.append(z_)
        grid.setdefault(key(s_, z_), []).append(len(s_pts) - 1)

    for k in range(n_phi):
        grid.setdefault(key(s_pts[k], z_pts[k]), []).append(k)

    def free(s_, z_):
        i, j = key(s_, z_)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for m in grid.get(((i + di) % n_s, j + dj), ()):
                    ds = abs(s_pts[m] - s_)
                    ds = min(ds, circ - ds)
                    if ds * ds + (z_pts[m] - z_) ** 2 < min_dist * min_dist:
                        return False
        return True

    n_deposit, tries, batch = len(s_pts), 0, 4096
    while len(s_pts) < n_target and tries < 400 * n_target:
        cand_s = rng.uniform(0, circ, batch)
        cand_z = rng.uniform(z0, z_top, batch)
        for s_, z_ in zip(cand_s, cand_z):
            tries += 1
            if free(s_, z_):
                add(float(s_), float(z_))
                if len(s_pts) >= n_target:
                    break
    n_deposit = len(s_pts)
    # Hole filling on a test grid of spacing d/10 (periodic in s: centres copied one circumference either side).
    gs = np.linspace(0, circ, max(8, math.ceil(circ / (0.1 * d))), endpoint=False)
    gz = np.linspace(z0, z_top, max(2, math.ceil((z_top - z0) / (0.1 * d)) + 1))
    test = np.column_stack([np.repeat(gs, len(gz)), np.tile(gz, len(gs))])
    while True:
        c = np.column_stack([s_pts, z_pts])
        tree = cKDTree(np.vstack([c, c + [circ, 0], c - [circ, 0]]))
        dist, _ = tree.query(test)
        worst = int(np.argmax(dist))
        if dist[worst] <= hole_max:
            break
        add(float(test[worst, 0]), float(test[worst, 1]))
    s_arr, z_arr = np.asarray(s_pts), np.asarray(z_pts)
    return {"r": r_centre, "d": d, "model": "random_glued_grains", "n": len(s_pts), "n_target": n_target,
            "n_deposit": n_deposit, "n_holes_filled": len(s_pts) - n_deposit, "n_phi_bottom": n_phi,
            "z0": z0, "z_top": z_top, "min_distance": min_dist, "largest_hole": float(dist.max()),
            "phi": tuple((s_arr / r_centre).tolist()), "z": tuple(z_arr.tolist())}


def wall_layer(scene: dict, r_centre: float, d: float, z_top: float, z0: float, which: int) -> dict:
    """The glued layer the scene's walls.model asks for (which: 1 inner, 2 outer: distinct random streams)."""
    lattice = glued_layer(r_centre, d, z_top, z0)
    w = scene["walls"]
    if w["model"] == "glued_grains":
        return {**lattice, "model": "glued_grains"}
    gr = scene["grains"]
    d_min = gr["d_mean"] * (1 - gr["polydispersity"])
    # A mobile grain of d_min touches the smooth wall behind a layer of d-grains (centres d/2 off the wall)
    # only through a hole of radius sqrt(d d_min) in the unrolled layer; 0.9 of it leaves a margin.
    hole_max = 0.9 * math.sqrt(d * d_min)
    seed = primes_after(scene["seeds"]["walls"], which)[-1] if which > 1 else scene["seeds"]["walls"]
    return random_layer(r_centre, d, lattice["z0"] + (lattice["n_rows"] - 1) * lattice["dz"], z0, lattice["n"],
                        seed, w["random_min_distance_d"] * d, hole_max)


def _timescales(scene: dict, sizes: list[float]) -> dict:
    """Rayleigh and Hertz times of the smallest grain and the timestep (a fraction of the Rayleigh time)."""
    g, gr, nu = scene["geometry"], scene["grains"], scene["numerics"]
    t_ray = rayleigh_time(min(sizes) / 2, gr["density"], gr["youngs_modulus"], gr["poisson"])
    # Hertz time at the fastest grains expected: free fall through the insertion height.
    v_fall = math.sqrt(2 * max(nu["gravity"], 1e-9) * g["height"])
    t_hertz = hertz_time(min(sizes) / 2, gr["density"], gr["youngs_modulus"], gr["poisson"],
                         max(v_fall, nu["wall_speed"]))
    return {"dt": nu["timestep_rayleigh_fraction"] * t_ray, "rayleigh_time": t_ray, "hertz_time": t_hertz}


def _interval(steps_per_d: float, base: int):
    """(steps_of, every): wall travel in d -> steps, and -> an output interval that is a multiple of base."""
    def steps_of(travel_d: float) -> int:
        return max(1, round(travel_d * steps_per_d))

    def every(travel_d: float) -> int:
        return max(base, round(steps_of(travel_d) / base) * base)
    return steps_of, every


def _phase_plan(scene: dict, steps_of, every, omega: float, dt: float) -> list[dict]:
    """Step ranges, signed cumulative wall rotation and output intervals of every phase."""
    out = scene["outputs"]
    phases, step, theta = [], 0, 0.0
    for p in scene["phases"]:
        n = steps_of(p["travel_d"])
        dtheta = p["drive"] * omega * n * dt
        ph = {"name": p["name"], "kind": p["kind"], "drive": p["drive"], "steps": n,
              "step_start": step, "step_end": step + n, "theta_start": theta, "theta_end": theta + dtheta,
              "wall_travel_d": p["travel_d"] if p["kind"] == "shear" else 0.0,
              "every": {}}
        if out["particles"]:
            ph["every"]["particles"] = every(p["particles_every_d"] or out["particles_every_d"])
        if out["contacts"]:
            ph["every"]["contacts"] = every(p["contacts_every_d"] or out["contacts_every_d"])
        phases.append(ph)
        step, theta = step + n, theta + dtheta
    return phases


def _dump_plan(out: dict, every, base: int) -> dict:
    """The dumps the scene's outputs ask for (files, intervals, columns: meta.json's "dumps")."""
    dumps = {}
    if out["particles"]:
        ext = "bin" if out["particles_format"] == "bin" else "txt"
        dumps["particles"] = {"format": "custom_bin" if ext == "bin" else "custom_text",
                              "files": [f"dump/particles.{ext}"], "every": every(out["particles_every_d"]),
                              "columns": list(PARTICLE_COLUMNS)}
    if out["contacts"]:
        kws = contact_keywords(out.get("contacts_pos", True))   # opt-in: absent = with pos (deck unchanged)
        dumps["contacts"] = {"format": "local", "files": ["dump/contacts.txt"],
                             "every": every(out["contacts_every_d"]),
                             "keywords": kws, "columns": pair_gran_local_columns(kws)}
    if out["torque"]:
        dumps["torque"] = {"format": "fix_print", "files": ["torque.txt"], "every": base,
                           "columns": list(TORQUE_COLUMNS)}
    if out["vtk"]:
        dumps["vtk"] = {"format": "vtk", "files": ["dump/vtk/particles_*.vtk"], "every": every(out["vtk_every_d"])}
    return dumps


def _cell(scene: dict, sizes: list[float]) -> dict:
    """Radii, the glued layers and the mobile grain count of the cell."""
    g, gr = scene["geometry"], scene["grains"]
    d = gr["d_mean"]
    r_in, r_out = g["r_in"], g["r_in"] + g["gap"]
    z_layer = min(g["fill_height"] + scene["walls"]["layer_above_fill_d"] * d, g["height"] - d / 2)
    z0 = scene["walls"]["bottom_row_z_d"] * d
    inner = wall_layer(scene, r_in + d / 2, d, z_layer, z0, 1)
    outer = wall_layer(scene, r_out - d / 2, d, z_layer, z0, 2)
    r_lo, r_hi = r_in + d, r_out - d
    v_mean = sum(math.pi * s**3 / 6 for s in sizes) / len(sizes)
    n_mobile = round(gr["packing_fraction"] * math.pi * (r_hi**2 - r_lo**2) * g["fill_height"] / v_mean)
    return {"r_in": r_in, "r_out": r_out, "r_lo": r_lo, "r_hi": r_hi, "inner": inner, "outer": outer,
            "n_mobile": n_mobile}


def plan(scene: dict) -> dict:
    """Validated scene -> every number the deck and meta.json need (pure)."""
    g, gr, nu, out = scene["geometry"], scene["grains"], scene["numerics"], scene["outputs"]
    d = gr["d_mean"]
    sizes = grain_diameters(d, gr["polydispersity"], gr["n_sizes"])
    d_max = max(sizes)
    ts = _timescales(scene, sizes)
    dt = ts["dt"]
    c = _cell(scene, sizes)
    r_drive = c["inner"]["r"]
    omega = nu["wall_speed"] / r_drive
    steps_per_d = d / (nu["wall_speed"] * dt)
    # Every output interval is a multiple of the torque interval, so each particle and contact frame has a
    # torque row at the same step (the torque can be checked against the contact forces frame by frame).
    steps_of, _ = _interval(steps_per_d, 1)
    base = steps_of(out["torque_every_d"]) if out["torque"] else 1
    steps_of, every = _interval(steps_per_d, base)
    phases = _phase_plan(scene, steps_of, every, omega, dt)
    ranks = scene["run"]["ranks"]
    procs = scene["run"]["processors"] or None
    if procs is None and ranks > 1 and scene["run"]["layout"] == "annulus":
        procs = _annulus_grid(ranks, d, sizes, c["r_in"], c["r_out"], c["inner"], c["outer"], c["n_mobile"],
                              nu["skin_d"] * d)
    out = {
        "scene": scene["name"], **ts, "sizes": sizes, "d_mean": d, "d_min": min(sizes), "d_max": d_max,
        "template_seeds": primes_after(scene["seeds"]["templates"], len(sizes)),
        "geometry": {"center": [0.0, 0.0], "r_in": c["r_in"], "r_out": c["r_out"], "r_mobile_lo": c["r_lo"],
                     "r_mobile_hi": c["r_hi"], "z_bottom": 0.0, "fill_height": g["fill_height"],
                     "z_top": g["height"]},
        "inner_layer": c["inner"], "outer_layer": c["outer"], "n_mobile_target": c["n_mobile"],
        # Insert below the height the loose packing needs, not the box top: a shorter drop, softer impacts.
        "z_insert": min(g["height"], g["fill_height"] * gr["packing_fraction"] / INSERT_FRACTION + 2 * d_max),
        "drive": {"wall_speed": nu["wall_speed"], "r_drive": r_drive, "omega": omega},
        "steps_per_d": steps_per_d, "thermo_every": every(nu["thermo_every_d"]),
        "total_steps": phases[-1]["step_end"], "phases": phases, "dumps": _dump_plan(out, every, base),
        "ranks": ranks, "processors": procs,
        "skin": nu["skin_d"] * d, "density": gr["density"], "gravity": nu["gravity"],
        "packing_fraction": gr["packing_fraction"],
        # insert/pack gives each rank a share of the grains from a Monte-Carlo estimate of its part of the region
        # (ntry_mc points): with 1e4 points a rank of 16 got up to 8 % more than its area's share; with 1e6
        # the counts matched dem_inputs.layout to 0.8 % on 4-16 ranks. One rank needs no shares: deck unchanged.
        "insert_ntry_mc": 10000 if ranks == 1 else 1000000,
        # Periodic restart files (0 = only at phase ends); a multiple of the torque interval.
        "restart_every": every(scene["run"]["restart_every_d"]) if scene["run"]["restart_every_d"] > 0 else 0,
    }
    out = _with_lid(scene, out, base)
    out = _with_wall_forces(scene, out)
    if (st := stops_plan(scene, steps_of)) is not None:
        out["stops"] = st
    return out


def _with_lid(scene: dict, p: dict, base: int) -> dict:
    """The plan with the servo lid's numbers and its output file, when the scene has a lid (dem_inputs.lid)."""
    lp = lid_plan(scene, p["geometry"], base)
    if lp is None:
        return p
    if lp["vel_max"] >= p["skin"] / (2 * p["dt"]):
        raise SceneError(f"{scene['name']}: confinement.vel_max = {lp['vel_max']:g} m/s must be below skin / (2 dt) "
                         f"= {p['skin'] / (2 * p['dt']):.4g} m/s (LIGGGHTS' servo limit)")
    p["lid"] = lp
    p["dumps"]["lid"] = {"format": "fix_print", "files": [LID_FILE], "every": base, "columns": list(LID_COLUMNS)}
    return p


def _with_wall_forces(scene: dict, p: dict) -> dict:
    """With ``[outputs] wall_forces``: the walls whose z force on each grain the particle dump carries
    (formats.WALL_FORCE_COLUMNS; the plate, and the lid when there is one)."""
    if not scene["outputs"].get("wall_forces") or "particles" not in p["dumps"]:
        return p
    p["wall_forces"] = ["plate"] + (["lid"] if "lid" in p else [])
    p["dumps"]["particles"]["columns"] += [WALL_FORCE_COLUMNS[w] for w in p["wall_forces"]]
    return p


def _annulus_grid(ranks, d, sizes, r_in, r_out, inner, outer, n_mobile, skin) -> list[int]:
    """The processors grid dem_inputs.layout picks for the annulus (fewest grains on the busiest rank)."""
    from .layout import choose_grid
    p = {"geometry": {"r_out": r_out, "r_mobile_lo": r_in + d, "r_mobile_hi": r_out - d}, "d_mean": d,
         "d_max": max(sizes), "skin": skin, "inner_layer": inner, "outer_layer": outer, "n_mobile_target": n_mobile}
    return choose_grid(p, ranks)["processors"]


RESTART_DIR = "restart"


def restart_file(step: int | str) -> str:
    """Restart file of a step (``*`` = LIGGGHTS fills in the step); a ``.done`` marker beside it is written
    only after LIGGGHTS has finished writing it (dem_inputs.resume tells complete restarts by it)."""
    return f"{RESTART_DIR}/couette.{step}.restart"


def restart_commands(p: dict, k: int) -> list[str]:
    """Deck lines after phase k (1-based): a restart file at the phase end (none after the last phase: a
    finished run is never resumed), then its marker."""
    if k >= len(p["phases"]) or _lid_on(p, k):
        return []
    step = p["phases"][k - 1]["step_end"]
    return [f"write_restart   {restart_file(step)}",
            f"shell           touch {restart_file(step)}.done   # complete: resume may use it"]


def _lid_on(p: dict, k: int) -> bool:
    """Phase k runs with the servo lid on and the scene writes no restart files then (run.restarts_with_lid
    absent: the lid decks of before resuming with a lid, kept byte for byte); a killed run of such a deck
    resumes from the last restart before the lid phase. With run.restarts_with_lid = true the lid phases
    write restarts like any other, and dem_inputs.resume declares the lid again (lid.resume_lines)."""
    k_lid = sections.lid_phase_index(p)
    return k_lid is not None and k >= k_lid and not p["lid"]["restarts"]


def restart_setup(p: dict) -> list[str]:
    """Deck lines before the protocol: the restart directory."""
    return [f"shell           mkdir {RESTART_DIR}"]


def run_commands(p: dict, k: int) -> list[str]:
    """The ``run`` of phase k (1-based). With periodic restarts (run.restart_every_d) the phase runs in
    pieces ``run S upto`` ending on multiples of the interval, each followed by a restart file and its marker.
    Why pieces, not LIGGGHTS' ``restart N``: a resumed run starts with a ``run`` setup (forces recomputed,
    neighbour lists rebuilt) at its restart step; the uninterrupted run then has the same setup at the same
    step, so the two agree to round-off (1e-14 in the torque; measured on the smoke scene) instead of drifting
    apart at once (4e-5 within 57 steps without the pieces)."""
    ph = p["phases"][k - 1]
    if ph["kind"] == "stop" and p.get("stops"):
        return stops.run_lines(p["scene"], p, k)      # chunks to the planned end, at rest (no periodic restarts)
    every = p["restart_every"]
    if not every or _lid_on(p, k):
        return [f"run             {ph['steps']}"]
    out = []
    for s in range((ph["step_start"] // every + 1) * every, ph["step_end"], every):
        out += [f"run             {s} upto", f"write_restart   {restart_file(s)}",
                f"shell           touch {restart_file(s)}.done"]
    return out + [f"run             {ph['step_end']} upto"]


def render(scene: dict, p: dict | None = None) -> str:
    """The LIGGGHTS deck for a validated scene (pure). Run it with ``liggghts -in in.couette``."""
    p = p or plan(scene)
    L = []
    for writer in (sections.header, sections.system, sections.material, sections.glued_layers, sections.walls,
                   sections.grains, sections.observables):
        L += writer(scene, p)
    L += sections.banner("Protocol")
    L += restart_setup(p)
    L += stops.header_lines(p)
    L.append("fix             drive inner move linear 0 0 0   # the inner layer holds still until a shear phase")
    for k, ph in enumerate(p["phases"], 1):
        L += sections.phase_opening(p, k)
        L += run_commands(p, k) + stops.reference_lines(p, k)   # ke_fraction: the shear's KE before any init
        L += sections.phase_closing(p, k)
        L.append(f"print           \"PHASE_END {ph['name']}\"")
        L += restart_commands(p, k)
    L += ["", 'print           "PROTOCOL_DONE"']
    return "\n".join(L) + "\n"
