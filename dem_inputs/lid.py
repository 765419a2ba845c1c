"""Pressure from a servo lid instead of gravity (scene section ``[confinement]``, mode = "lid").

After the fill and the settle under gravity, at the start of the scene's ``lid_phase`` (a settle phase), the
deck turns gravity off and lays a frictionless annular lid (an ASCII STL annulus between the faces of the
glued layers, r_mobile_lo..r_mobile_hi, written by :func:`annulus_stl`) ``lid_gap_d`` grain diameters above
the highest grain centre. LIGGGHTS' servo (``fix mesh/surface/stress/servo ... ctrlPV force axis 0 0 1
target_val -P A``) moves it down at up to ``vel_max`` until the grains push back with the force P A, then
holds that force; the mobile grains feel it through ``fix wall/gran ... mesh``. The lid must not reach over
the glued layers: one spanning r_in..r_out met the glued grains (which reach above the bed) although its
``fix wall/gran`` is on the mobile group only, and the servo balanced on them (measured: the force at the
target from the first step, the lid never moved). A = pi (r_mobile_hi^2 - r_mobile_lo^2), the lid's area, is
also the area of the grain count. The bottom stays the scene's plate.

The lid's z force and centre z are printed every torque interval to ``lid.txt`` (columns
:data:`LID_COLUMNS`; docs/contracts.md); :func:`servo_check` judges them (pure).
"""
from __future__ import annotations

import math

from . import deck_sections  # imports this module: its helpers are looked up at call time


def f(x: float) -> str:
    return deck_sections.f(x)


LID_FILE = "lid.txt"
LID_COLUMNS = ("step", "time", "fz", "z")   # fz: z force of the grains on the lid (N, > 0 pushing up); z: its height
TYPE_LID = 5                                # material type of the lid (frictionless against everything)


def pressure_from_kappa(kappa: float, youngs_modulus: float, poisson: float) -> float:
    """P from the stiffness number kappa = (E / ((1 - nu^2) P))^(2/3) (GDR MiDi 2004; Silbert et al. 2001)."""
    return youngs_modulus / ((1 - poisson**2) * kappa**1.5)


def youngs_for_kappa(kappa: float, pressure: float, poisson: float) -> float:
    """Young's modulus E = (1 - nu^2) P kappa^(3/2) that gives stiffness number kappa at pressure P."""
    return (1 - poisson**2) * pressure * kappa**1.5


def kappa_of(pressure: float, youngs_modulus: float, poisson: float) -> float:
    """The stiffness number kappa = (E / ((1 - nu^2) P))^(2/3) of a bed at pressure P."""
    return (youngs_modulus / ((1 - poisson**2) * pressure)) ** (2 / 3)


# The servo's loop gain (LIGGGHTS' ctrlPV: lid velocity = vel_max kp (F_target - F) / F_target, the error
# normalised by the target, kp dimensionless) against the bed's stiffness. A lid displacement dz changes the
# force by about (kappa / d) F dz (Hertz: overlap / d ~ 1 / kappa), so the loop's rate is kappa vel_max kp / d,
# and it must stay below the rate of the grains' contacts, sqrt(kappa P / rho) / d (a contact period
# d sqrt(rho / (kappa P))): the dimensionless gain G = vel_max kp sqrt(rho kappa / P) sets whether the lid
# holds or oscillates, whatever the cell and the grain size. Measured on smoke_lid twins (docs/liggghts.md):
# G = 4.6 held at kappa 268, 1e3 and 1e4 (worst 1 d window 0.57 %, 0.87 %, 0.27 %), G = 7.4 and 8.9
# oscillated (5.8 %, 26 %). The rule keeps G at SERVO_GAIN (and kp at most KP_MAX, the tuned gain, where the
# bed is soft enough); the scene check refuses G above SERVO_GAIN_MAX.
SERVO_GAIN = 4.0
SERVO_GAIN_MAX = 6.0
KP_MAX = 5.0


def servo_gain(kp: float, vel_max: float, pressure: float, density: float, kappa: float) -> float:
    """G = vel_max kp sqrt(rho kappa / P): the servo's loop rate over the rate of the grains' contacts."""
    return vel_max * kp * math.sqrt(density * kappa / pressure)


def servo_kp(vel_max: float, pressure: float, density: float, kappa: float) -> float:
    """The proportional gain of the rule: G = SERVO_GAIN, at most KP_MAX (kp at kappa 390 in the default cell:
    G = 1.2, unchanged)."""
    return min(KP_MAX, SERVO_GAIN / (vel_max * math.sqrt(density * kappa / pressure)))


def annulus_stl(r_in: float, r_out: float, n_seg: int, name: str = "lid") -> str:
    """ASCII STL of a flat annulus at z = 0 (normals -z: it faces the grains below), n_seg trapezoids of two
    triangles each; the polygons are inscribed in the circles r_in and r_out (:func:`lid_segments` keeps the
    outer polygon's edges outside the mobile region)."""
    def v(r, a):
        return f"      vertex {f(r * math.cos(a))} {f(r * math.sin(a))} 0"

    out = [f"solid {name}"]
    for k in range(n_seg):
        a0, a1 = 2 * math.pi * k / n_seg, 2 * math.pi * (k + 1) / n_seg
        for tri in ((v(r_in, a0), v(r_in, a1), v(r_out, a1)), (v(r_in, a0), v(r_out, a1), v(r_out, a0))):
            # listed clockwise seen from +z: the right-hand normal is -z, as the facet line says
            out += ["  facet normal 0 0 -1", "    outer loop", *tri, "    endloop", "  endfacet"]
    out.append(f"endsolid {name}")
    return "\n".join(out) + "\n"


def stl_print_lines(stl: str, path: str) -> list[str]:
    """Deck lines that write a text file line by line (LIGGGHTS' print file/append): the deck stays the
    run's only input and can be run by hand."""
    lines = stl.splitlines()
    return [f"print           \"{ln}\" {'file' if k == 0 else 'append'} {path} screen no" for k, ln in enumerate(lines)]


def lid_segments(r_out: float, d: float) -> int:
    """Segments of the annulus: the inscribed outer polygon's edges (at r_out cos(pi/n)) within d/50 of the
    circle, a gap no grain passes."""
    return max(32, math.ceil(math.pi / math.acos(1 - 0.02 * d / r_out)))


def lid_plan(scene: dict, geometry: dict, every: int) -> dict | None:
    """The lid's numbers for the plan (None without a lid)."""
    c = scene.get("confinement")
    if not c or c["mode"] != "lid":
        return None
    gr = scene["grains"]
    p_target = c["pressure"] or pressure_from_kappa(c["kappa"], gr["youngs_modulus"], gr["poisson"])
    area = math.pi * (geometry["r_mobile_hi"] ** 2 - geometry["r_mobile_lo"] ** 2)
    d = gr["d_mean"]
    n_seg = lid_segments(geometry["r_mobile_hi"], d)
    vel_max = c["vel_max"] or scene["numerics"]["wall_speed"]
    return {"pressure": p_target, "kappa": kappa_of(p_target, gr["youngs_modulus"], gr["poisson"]),
            "area": area, "target_force": p_target * area, "phase": c["lid_phase"],
            "gap": c["lid_gap_d"] * d, "vel_max": vel_max, "kp": c["kp"], "ki": c["ki"], "kd": c["kd"],
            "n_segments": n_seg, "r_in": geometry["r_mobile_lo"], "r_out": geometry["r_mobile_hi"],
            "stl": "lid.stl", "every": every, "tolerance": c["servo_tolerance"],
            "hold_tolerance": c["hold_tolerance"], "window_d": c["servo_window_d"],
            "restarts": scene["run"].get("restarts_with_lid", False)}


def side_walls(p: dict) -> tuple[float, float, int]:
    """(inner radius, outer radius, material type) of the smooth cylinders behind the glued layers.

    Without a lid they stand at r_in and r_out (grains that slip through a hole of a glued layer are held by
    gravity). With the lid they stand through the glued grains' centres, r_in + d/2 and r_out - d/2, and are
    frictionless (the lid's type): between the lid's edge (r_mobile_lo, r_mobile_hi = r_in + d, r_out - d) and
    the cylinder there is then d/2, less than the smallest grain, so no grain can climb behind a glued layer
    past the lid (measured: with the cylinders at r_in and r_out one grain of default_1mm_lid replica 2 did,
    and left the box with gravity off). Frictionless, because a grain in a hole of the inner glued layer that
    touches the static cylinder would otherwise be braked by it."""
    g = p["geometry"]
    if not p.get("lid"):
        return g["r_in"], g["r_out"], 1
    d = p["d_mean"]
    return g["r_in"] + d / 2, g["r_out"] - d / 2, TYPE_LID


def engage_lines(p: dict) -> list[str]:
    """Deck lines at the start of the lid phase: gravity off, the lid above the highest grain, its output."""
    lid, g = p["lid"], p["geometry"]
    fz = lid["target_force"]
    title = (f"Servo lid: P = {lid['pressure']:.6g} Pa (kappa = {lid['kappa']:.4g}) over A = {lid['area']:.6g} "
             f"m^2, target force {fz:.6g} N")
    grav = ["unfix           grav             # pressure from the lid from here on, not from gravity"]
    return deck_sections.banner(title) + (grav if p["gravity"] > 0 else []) + [
        "echo            none   # the lid's STL, one print per line, would flood the log",
    ] + stl_print_lines(annulus_stl(lid["r_in"], lid["r_out"], lid["n_segments"]), lid["stl"]) + [
        "echo            log",
        f"variable        zlid equal bound(mobile,zmax)+{f(lid['gap'])}   # above the highest grain centre",
        f"if              \"${{zlid}} > {f(g['z_top'])}\" then &",
        f"                \"print 'ERROR: lid above the box top (z = ${{zlid}} m > {f(g['z_top'])} m)'\" \"quit\"",
    ] + fix_lines(p, "${zlid}", "file")


def fix_lines(p: dict, z: str, mode: str) -> list[str]:
    """The lid's mesh fix at height ``z`` (a number or a deck variable), its wall and its output to lid.txt
    (``mode`` "file" starts it, "append" continues it in a resumed run)."""
    lid = p["lid"]
    title = f"title \"# {' '.join(LID_COLUMNS)}\"" if mode == "file" else "title none"
    return [
        f"fix             lid all mesh/surface/stress/servo file {lid['stl']} type {TYPE_LID} move 0 0 {z} "
        f"com 0 0 {z} ctrlPV force axis 0 0 1 target_val {f(-lid['target_force'])} vel_max {f(lid['vel_max'])} "
        f"kp {f(lid['kp'])} ki {f(lid['ki'])} kd {f(lid['kd'])}",
        "fix             lid_wall mobile wall/gran model hertz tangential history mesh n_meshes 1 meshes lid"
        + deck_sections.store_force(p, "lid"),
        "variable        lid_fz equal f_lid[3]",
        "variable        lid_z equal f_lid[9]",
        f"fix             lid_out all print {lid['every']} \"${{stp}} ${{time}} ${{lid_fz}} ${{lid_z}}\" "
        f"{mode} {LID_FILE} screen no {title}",
    ]


def resume_lines(p: dict, z: float) -> list[str]:
    """Deck lines of a run resumed after the lid went on: gravity off, the lid declared again under the same
    fix IDs at the height ``z`` it had at the restart (lid.txt's row), lid.txt appended.

    Measured (smoke_lid, LIGGGHTS 3.8): read_restart restores the mesh's nodes, centre and servo velocity
    into a ``fix lid`` of the same ID (its ``move``/``com`` are then ignored: declared 4 mm off, the lid went
    on from its restart height), and the wall contact histories into ``lid_wall``; the first steps differ from
    the uninterrupted run by 2e-5 in the force (the mesh node velocities are not in the restart)."""
    grav = ["unfix           grav"] if p["gravity"] > 0 else []
    return deck_sections.banner(f"Servo lid, resumed at z = {z:.10g} m (mesh and servo state from the restart)") \
        + grav + fix_lines(p, f(z), "append")


def runaway_lines(p: dict, phase_name: str) -> list[str]:
    """After a phase with the lid: stop with an ERROR if the lid has left the cell (the servo ran away) or a
    mobile grain centre is above it (a grain got past its edge; side_walls closes that path)."""
    g = p["geometry"]
    return [f"if              \"${{lid_z}} > {f(g['z_top'])} || ${{lid_z}} < 0\" then &",
            f"                \"print 'ERROR: servo lid ran away in phase {phase_name} (z = ${{lid_z}} m)'\" \"quit\"",
            "variable        zmob equal bound(mobile,zmax)",
            "if              \"${zmob} > ${lid_z}\" then &",
            f"                \"print 'ERROR: a grain got out above the lid in phase {phase_name} (grain centre z = "
            f"${{zmob}} m, lid z = ${{lid_z}} m)'\" \"quit\""]


def servo_check(rows: list[tuple[int, float, float, float]], phases: list[dict], lid: dict,
                steps_per_d: float) -> dict:
    """The lid's force against its target in the shear phases (pure).

    rows: (step, time, fz, z) of lid.txt. In each shear phase the force is averaged over windows of
    ``window_d`` wall travel (a single step's force is one contact network's, noisy at any pressure). The
    servo holds P when every window mean is within ``hold_tolerance`` of P A; it failed when a window mean is
    off by more than ``tolerance`` (runs away or oscillates). Returns the per-phase worst errors and a verdict.
    """
    target, win = lid["target_force"], max(1, round(lid["window_d"] * steps_per_d))
    out, worst = [], 0.0
    for ph in phases:
        if ph["kind"] != "shear":
            continue
        sel = [(s, fz) for s, _t, fz, _z in rows if ph["step_start"] < s <= ph["step_end"]]
        errs = []
        for w0 in range(ph["step_start"], ph["step_end"], win):
            vals = [fz for s, fz in sel if w0 < s <= w0 + win]
            if vals:
                errs.append(sum(vals) / len(vals) / target - 1)
        mean = sum(fz for _, fz in sel) / len(sel) / target - 1 if sel else None
        w = max((abs(e) for e in errs), default=None)
        out.append({"phase": ph["name"], "mean_error": mean, "worst_window_error": w, "n_windows": len(errs)})
        if w is not None:
            worst = max(worst, w)
    return {"phases": out, "worst_window_error": worst, "window_steps": win,
            "holds": worst <= lid["hold_tolerance"],
            # no lid output in a shear phase is a failure too (the lid was never there)
            "failed": worst > lid["tolerance"] or not out or any(ph["n_windows"] == 0 for ph in out)}


def read_lid(path) -> list[tuple[int, float, float, float]]:
    """lid.txt as rows (step, time, fz, z)."""
    rows = []
    with open(path) as fh:
        for ln in fh:
            w = ln.split()
            if len(w) == 4 and not ln.startswith("#"):
                rows.append((int(w[0]), float(w[1]), float(w[2]), float(w[3])))
    return rows
