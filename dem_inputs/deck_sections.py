"""The deck's sections, one writer each: (scene, plan) -> deck lines (pure).

:func:`dem_inputs.deck.render` joins them in order. Each writer returns its own lines, the section banner
included, so a section can be read (and tested) on its own. Format helpers (:func:`f`, :func:`banner`) are
shared with the deck's restart and run lines.
"""
from __future__ import annotations

import math

from . import lid, stops
from .formats import PARTICLE_COLUMNS, TORQUE_COLUMNS, wall_force_dump_column
from .meta import TYPE_INNER_WALL as TYPE_INNER
from .meta import TYPE_MOBILE
from .meta import TYPE_OUTER_WALL as TYPE_OUTER

TYPE_BOTTOM = 4  # material of the bottom plate only (the grain types are in dem_inputs.meta)
N_TYPES = 4


def f(x: float) -> str:
    """A number as the deck writes it (10 significant digits)."""
    return f"{x:.10g}"


def n_types(p: dict) -> int:
    """Material types: the grain and plate types, and the lid's (type 5) when the scene has a lid."""
    return N_TYPES + 1 if p.get("lid") else N_TYPES


def lid_phase_index(p: dict) -> int | None:
    """1-based index of the phase at whose start the lid goes on (None without a lid)."""
    lid = p.get("lid")
    return next(k for k, ph in enumerate(p["phases"], 1) if ph["name"] == lid["phase"]) if lid else None


def banner(title: str) -> list[str]:
    return ["", "#" + "-" * 78, f"# {title}", "#" + "-" * 78]


def header(scene: dict, p: dict) -> list[str]:
    L = [f"# LIGGGHTS deck for the Couette scene '{scene['name']}' (written by dem_inputs; edit the scene, not this)."]
    if scene["scene"]["description"]:
        L.append(f"# {scene['scene']['description']}")
    return L + [
        "# SI units. z is the cylinder axis through (0,0); positive drive = inner cylinder counter-clockwise.",
        f"# Types: {TYPE_MOBILE} mobile grains, {TYPE_INNER} glued grains turning with the inner cylinder, "
        f"{TYPE_OUTER} glued grains on the outer cylinder.",
        "# Phases are separate runs between 'PHASE_BEGIN' / 'PHASE_END' prints (the runner follows them).",
    ]


def system(scene: dict, p: dict) -> list[str]:
    g, d = p["geometry"], p["d_mean"]
    L = banner("System") + [
        "atom_style      granular",
        "atom_modify     map array        # contact dumps carry atom ids",
        "boundary        f f f",
        "newton          off",
        "communicate     single vel yes   # granular contacts need ghost velocities",
        "units           si",
    ]
    if scene["grains"]["youngs_modulus"] < 5e6:
        L.append("soft_particles  yes              # Young's modulus below 5e6 Pa")
    if p["processors"]:
        L.append("processors      {} {} {}".format(*p["processors"]))
    elif p["ranks"] > 1:
        L.append("processors      * * 1            # thin bed: no split along z")
    m = d  # margin around the cell
    r = g["r_out"] + m
    return L + [
        f"region          box block {f(-r)} {f(r)} {f(-r)} {f(r)} {f(-m)} {f(g['z_top'] + m)} units box",
        f"create_box      {n_types(p)} box",
        f"neighbor        {f(p['skin'])} bin",
        "neigh_modify    delay 0",
        f"neigh_modify    exclude type {TYPE_INNER} {TYPE_INNER} exclude type {TYPE_OUTER} {TYPE_OUTER} "
        f"exclude type {TYPE_INNER} {TYPE_OUTER}   # glued layers do not interact",
    ]


def timestep_check(scene: dict, p: dict) -> str:
    """The check/timestep/gran line: warns when dt exceeds these fractions of the Rayleigh and Hertz times."""
    tc = scene.get("timestep_check")
    if not tc:
        w = scene["numerics"]["timestep_warn_fraction"]
        return f"fix             ts_check all check/timestep/gran {p['thermo_every']} {f(w)} {f(w)}"
    f_r = min(scene["numerics"]["timestep_rayleigh_fraction"], tc["rayleigh_max"]) * tc["rayleigh_margin"]
    f_h = min(p["dt"] / p["hertz_time"] * tc["hertz_speed_factor"] ** 0.2, tc["hertz_max"])
    return (f"fix             ts_check all check/timestep/gran {p['thermo_every']} {f(f_r)} {f(f_h)}   "
            "# limits from the scene's timestep ([timestep_check])")


def material(scene: dict, p: dict) -> list[str]:
    gr, nu = scene["grains"], scene["numerics"]
    E, nu_p, e, mu = gr["youngs_modulus"], gr["poisson"], gr["restitution"], gr["friction"]
    mu_b = scene["walls"]["bottom_friction"]
    n_t = n_types(p)
    # Friction matrix: grains and glued grains mu; the bottom plate (type 4) mu_bottom against everything;
    # a lid (type 5) is frictionless.
    fr = [[f(0.0 if 5 in (i, j) else mu_b if TYPE_BOTTOM in (i, j) else mu) for j in range(1, n_t + 1)]
          for i in range(1, n_t + 1)]
    return banner("Material (Hertz with tangential history; one material for grains, glued grains and walls)") + [
        "fix             m1 all property/global youngsModulus peratomtype " + " ".join([f(E)] * n_t),
        "fix             m2 all property/global poissonsRatio peratomtype " + " ".join([f(nu_p)] * n_t),
        f"fix             m3 all property/global coefficientRestitution peratomtypepair {n_t} "
        + " ".join([f(e)] * n_t * n_t),
        f"fix             m4 all property/global coefficientFriction peratomtypepair {n_t} "
        + "  ".join(" ".join(row) for row in fr),
        "pair_style      gran model hertz tangential history",
        "pair_coeff      * *",
        f"timestep        {f(p['dt'])}   # {nu['timestep_rayleigh_fraction']:g} of the Rayleigh time of the "
        "smallest grain",
        timestep_check(scene, p),
    ]


def glued_layer(label: str, layer: dict, typ: int, density: float) -> list[str]:
    """create_atoms lines of one glued layer: one per grain (random) or a LIGGGHTS loop (lattice)."""
    if layer["model"] == "random_glued_grains":
        L = banner(f"Glued grain layer on the {label} cylinder: {layer['n']} grains at random positions "
                   f"(seeded deposit, {layer['n_holes_filled']} holes filled), centres on r = {layer['r']:.6g} m")
        L.append("echo            none   # one line per grain would flood the log")
        L += [f"create_atoms    {typ} single {f(layer['r'] * math.cos(phi))} {f(layer['r'] * math.sin(phi))} "
              f"{f(z)} units box" for phi, z in zip(layer["phi"], layer["z"])]
        L.append("echo            log")
    else:
        L = banner(f"Glued grain layer on the {label} cylinder: {layer['n_rows']} rows of {layer['n_phi']} grains, "
                   f"centres on r = {layer['r']:.6g} m")
        v, n_phi = f"i_{label}", layer["n_phi"]
        L += [
            "echo            none   # the loop would flood the log",
            f"variable        {v} loop {layer['n']}",
            f"label           loop_{label}",
            f"variable        row equal floor((v_{v}-1)/{n_phi})",
            f"variable        phi equal 2*PI*((v_{v}-1)-{n_phi}*v_row+0.5*(v_row-2*floor(v_row/2)))/{n_phi}",
            f"create_atoms    {typ} single $({f(layer['r'])}*cos(v_phi)) $({f(layer['r'])}*sin(v_phi)) "
            f"$({f(layer['z0'])}+v_row*{f(layer['dz'])}) units box",
            f"next            {v}",
            f"jump            SELF loop_{label}",
            "echo            log",
        ]
    return L + [f"set             type {typ} diameter {f(layer['d'])}",
                f"set             type {typ} density {f(density)}"]


def glued_layers(scene: dict, p: dict) -> list[str]:
    rho = scene["grains"]["density"]
    L = glued_layer("inner", p["inner_layer"], TYPE_INNER, rho)
    L += glued_layer("outer", p["outer_layer"], TYPE_OUTER, rho)
    return L + [f"group           inner type {TYPE_INNER}",
                f"group           outer type {TYPE_OUTER}",
                f"group           mobile type {TYPE_MOBILE}   # empty now; insert/pack adds the grains it inserts"]


def walls(scene: dict, p: dict) -> list[str]:
    r_wall_in, r_wall_out, wall_type = lid.side_walls(p)
    w = "wall/gran model hertz tangential history primitive"
    return banner("Smooth walls behind the glued layers and the bottom plate (static with the outer cylinder)") + [
        "# Only mobile grains feel them, so the torque on the inner layer is the grains' torque alone.",
        f"fix             wall_in mobile {w} type {wall_type} zcylinder {f(r_wall_in)} 0 0",
        f"fix             wall_out mobile {w} type {wall_type} zcylinder {f(r_wall_out)} 0 0",
        f"fix             wall_bot mobile {w} type {TYPE_BOTTOM} zplane 0" + store_force(p, "plate"),
    ]


def store_force(p: dict, wall: str) -> str:
    """`` store_force yes`` on a wall whose force on each grain the particle dump carries (formats)."""
    return " store_force yes" if wall in p.get("wall_forces", ()) else ""


def grains(scene: dict, p: dict) -> list[str]:
    g, gr, seeds, sizes = p["geometry"], scene["grains"], scene["seeds"], p["sizes"]
    L = banner(f"Grains: {len(sizes)} sizes, d = {p['d_min']:.4g}..{p['d_max']:.4g} m, equal numbers; "
               f"about {p['n_mobile_target']} grains")
    L += [f"fix             pts{i} all particletemplate/sphere {seed} atom_type {TYPE_MOBILE} "
          f"density constant {f(gr['density'])} radius constant {f(s / 2)}"
          for i, (s, seed) in enumerate(zip(sizes, p["template_seeds"]), 1)]
    w = 1.0 / len(sizes)
    pairs = " ".join(f"pts{i} {f(w)}" for i in range(1, len(sizes) + 1))
    L += [
        f"fix             pdd all particledistribution/discrete/numberbased {seeds['distribution']} "
        f"{len(sizes)} {pairs}",
        f"region          ins_out cylinder z 0 0 {f(g['r_mobile_hi'])} 0 {f(p['z_insert'])} units box",
        f"region          ins_in cylinder z 0 0 {f(g['r_mobile_lo'])} 0 {f(p['z_insert'])} side out units box",
        "region          ins_reg intersect 2 ins_out ins_in units box",
        f"fix             ins mobile insert/pack seed {seeds['insert']} distributiontemplate pdd "
        f"insert_every once overlapcheck yes all_in yes particles_in_region {p['n_mobile_target']} "
        f"region ins_reg ntry_mc {p['insert_ntry_mc']}",
        "fix             integrate mobile nve/sphere",
    ]
    if p["gravity"] > 0:
        L.append(f"fix             grav mobile gravity {f(p['gravity'])} vector 0 0 -1")
    return L


def observables(scene: dict, p: dict) -> list[str]:
    dumps = p["dumps"]
    L = banner("Observables") + [
        "variable        stp equal step",
        f"variable        time equal step*{f(p['dt'])}",
        "variable        theta equal 0   # signed cumulative inner-wall rotation (rad); redefined per phase",
    ]
    if "contacts" in dumps:
        dc = dumps["contacts"]      # keywords with or without pos (scene outputs.contacts_pos)
        L += [f"compute         contacts all pair/gran/local {' '.join(dc['keywords'])}   # defined before the "
              "first run",
              f"compute         overlap_max all reduce max c_contacts[{dc['columns'].index('delta') + 1}]"]
    else:
        L += ["compute         contact_delta all pair/gran/local delta   # only for the overlap check (thermo)",
              "compute         overlap_max all reduce max c_contact_delta[1]"]
    if "torque" in dumps:
        tq = dumps["torque"]
        L += [
            "# Torque the drive must supply: minus the z-torque of the grains on the inner glued layer",
            "# (lever arm x*fy - y*fx about the axis plus each grain's own torque).",
            "compute         tq_own inner property/atom tqz",
            "variable        tz_atom atom x*fy-y*fx+c_tq_own",
            "compute         tq_inner inner reduce sum v_tz_atom",
            "variable        torque equal -c_tq_inner",
            f"fix             torque_out all print {tq['every']} \"${{stp}} ${{time}} ${{theta}} ${{torque}}\" "
            f"file {tq['files'][0]} screen no title \"# {' '.join(TORQUE_COLUMNS)}\"",
        ]
    L += stops.observable_lines(p)     # the stops' skeleton measure (none by default: the deck unchanged)
    return L + [f"thermo_style    custom step atoms ke c_overlap_max{stops.thermo_columns(p)}",
                "thermo_modify   lost error norm no flush yes",
                f"thermo          {p['thermo_every']}"]


def dump_definitions(p: dict) -> list[str]:
    """Dump commands, declared where the first shear phase begins: no figure or check uses frames of the
    pouring and settling (and a frame at step 0 would hold no grains)."""
    dumps = p["dumps"]
    L = []
    if set(dumps) & {"particles", "contacts", "vtk"}:
        L.append("shell           mkdir dump")
    if "particles" in dumps:
        dp = dumps["particles"]
        cols = PARTICLE_COLUMNS + [wall_force_dump_column(w) for w in p.get("wall_forces", ())]
        L.append(f"dump            particles all custom {dp['every']} {dp['files'][0]} {' '.join(cols)}")
    if "contacts" in dumps:
        dc = dumps["contacts"]
        cols = " ".join(f"c_contacts[{i}]" for i in range(1, len(dc["columns"]) + 1))
        L.append(f"dump            contacts all local {dc['every']} {dc['files'][0]} {cols}")
    if "vtk" in dumps:
        dv = dumps["vtk"]
        L += ["shell           mkdir dump/vtk",
              f"dump            vtk all custom/vtk {dv['every']} {dv['files'][0]} id type x y z vx vy vz radius"]
    return L


def drive_lines(p: dict, k: int) -> list[str]:
    """How the inner layer moves in phase k (1-based): turning in a shear phase, held still (a clean stop) after."""
    ph, dt, omega = p["phases"][k - 1], p["dt"], p["drive"]["omega"]
    L = []
    if ph["kind"] in ("shear", "stop") or k > 1:
        L.append("unfix           drive")
    if ph["kind"] == "shear":
        L += [f"fix             drive inner move rotate 0 0 0 0 0 {ph['drive']} {f(2 * math.pi / omega)}   "
              "# right-hand rule: axis +z turns counter-clockwise",
              f"variable        theta equal {f(ph['theta_start'])}+({ph['drive']})*{f(omega)}"
              f"*(step-{ph['step_start']})*{f(dt)}"]
    elif k > 1:
        L += ["fix             drive inner move linear 0 0 0",
              "# A clean stop: fix move leaves the last velocities on the grains, which keep driving contacts.",
              "velocity        inner set 0 0 0 units box",
              "set             group inner omegax 0 omegay 0 omegaz 0",
              f"variable        theta equal {f(ph['theta_start'])}"]
    return L


def first_dumped_phase(p: dict) -> int | None:
    """The 1-based index of the first phase after pouring and settling (where the dumps begin)."""
    return next((k for k, ph in enumerate(p["phases"], 1) if ph["kind"] not in ("fill", "settle")), None)


def phase_opening(p: dict, k: int) -> list[str]:
    """Phase k's comment, PHASE_BEGIN marker, drive and dump intervals (everything before its runs)."""
    ph, n_ph = p["phases"][k - 1], len(p["phases"])
    L = ["",
         f"# Phase {k}/{n_ph} '{ph['name']}': {ph['kind']}, drive {ph['drive']:+d}, {ph['steps']} steps "
         f"(steps {ph['step_start']}..{ph['step_end']})",
         f"print           \"PHASE_BEGIN {ph['name']} kind={ph['kind']} drive={ph['drive']} steps={ph['steps']} "
         f"step_start={ph['step_start']} step_end={ph['step_end']} index={k} of={n_ph}\""]
    L += drive_lines(p, k)
    if k == lid_phase_index(p):
        L += lid.engage_lines(p)
    first = first_dumped_phase(p)
    if k == first:
        L.append("# Outputs from here on (the first phase after pouring and settling)")
        L += dump_definitions(p)
    if first is not None and k >= first:
        L += [f"dump_modify     {kind} every {every}" for kind, every in ph["every"].items()]
    return L


def phase_closing(p: dict, k: int) -> list[str]:
    """After phase k's runs: with a lid on, stop with an ERROR if the servo ran away."""
    k_lid = lid_phase_index(p)
    return lid.runaway_lines(p, p["phases"][k - 1]["name"]) if k_lid is not None and k >= k_lid else []
