"""The servo lid (scene section [confinement], dem_inputs.lid): validation, the STL, the servo verdict, the
deck, and on real LIGGGHTS that the lid holds P in the shear phases of the smoke cell."""
from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import pytest

from dem_inputs import RunError, ensure_run, load_scene, plan, render
from dem_inputs.lid import LID_COLUMNS, annulus_stl, kappa_of, pressure_from_kappa, read_lid, servo_check
from dem_inputs.scene import SCENES_DIR, SceneError, validate

QUIET = {"progress": lambda s: None}
TEST_RUNS = Path(__file__).resolve().parents[2] / "runs" / "test"   # as tests/conftest.py: reused across sessions


def _raw(name="smoke_lid"):
    return tomllib.loads((SCENES_DIR / f"{name}.toml").read_text())


def _err(raw, match):
    with pytest.raises(SceneError, match=match):
        validate(raw, "x", "x.toml")


def test_kappa_and_pressure_are_inverse():
    E, nu = 7e5, 0.3
    p = pressure_from_kappa(1e4, E, nu)
    assert p == pytest.approx(E / (1 - nu**2) / 1e6)
    assert kappa_of(p, E, nu) == pytest.approx(1e4)


@pytest.mark.parametrize("key,value,match", [
    ("pressure", 0.0, r"x.toml: confinement.pressure = 0.0 must be > 0"),
    ("pressure", -10.0, r"x.toml: confinement.pressure = -10.0 must be > 0"),
    ("kappa", -1.0, r"confinement.kappa = -1.0 must be > 0"),
    ("lid_gap_d", 0.5, r"confinement.lid_gap_d = 0.5: the lid would start inside the grains"),
    ("lid_gap_d", 20.0, r"confinement.lid_gap_d = 20.0: .* above the box top"),
    ("lid_phase", "prepare", r"confinement.lid_phase = 'prepare' must be a settle phase after a settle"),
    ("lid_phase", "settle", r"confinement.lid_phase = 'settle' must be a settle phase after a settle"),
    ("lid_phase", "nowhere", r"confinement.lid_phase = 'nowhere' names no phase"),
    ("mode", "piston", r"confinement.mode = 'piston' must be one of"),
    ("kp", -1.0, r"confinement.kp = -1.0 must be >= 0"),
])
def test_bad_lid_keys_are_named(key, value, match):
    raw = _raw()
    raw["confinement"][key] = value
    _err(raw, match)


def test_pressure_and_kappa_exclude_each_other():
    raw = _raw()
    raw["confinement"]["kappa"] = 300.0
    _err(raw, r"confinement.pressure or confinement.kappa: give exactly one")
    del raw["confinement"]["kappa"], raw["confinement"]["pressure"]
    _err(raw, r"confinement.pressure or confinement.kappa: give exactly one")


def test_a_lid_faster_than_the_skin_allows_is_refused():
    raw = _raw()
    raw["confinement"]["vel_max"] = 100.0
    raw["confinement"]["kp"] = 1e-5          # a servo gain G below the limit: the speed limit is what fails
    with pytest.raises(SceneError, match=r"x: confinement.vel_max = 100 m/s must be below skin / \(2 dt\)"):
        plan(validate(raw, "x", "x.toml"))


def test_gravity_mode_section_adds_no_lid():
    raw = _raw("smoke")
    raw["confinement"] = {"mode": "gravity"}
    sc = validate(raw, "smoke", "smoke.toml")
    assert "lid" not in plan(sc) and "mesh/surface" not in render(sc)


def test_annulus_stl_covers_the_gap_facing_down():
    stl = annulus_stl(0.018, 0.024, 40)
    lines = stl.splitlines()
    assert lines[0] == "solid lid" and lines[-1] == "endsolid lid"
    assert sum(ln.strip().startswith("facet normal 0 0 -1") for ln in lines) == 80
    verts = [tuple(map(float, ln.split()[1:])) for ln in lines if ln.strip().startswith("vertex")]
    r = sorted({round(math.hypot(x, y), 9) for x, y, _ in verts})
    assert r == [0.018, 0.024] and all(z == 0 for *_, z in verts)
    # each facet's vertices, in order, turn clockwise seen from +z: the right-hand normal is -z
    for k in range(0, len(verts), 3):
        (x0, y0, _), (x1, y1, _), (x2, y2, _) = verts[k:k + 3]
        assert (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0) < 0


def _phases():
    return [{"name": "compress", "kind": "settle", "step_start": 0, "step_end": 100},
            {"name": "shear", "kind": "shear", "step_start": 100, "step_end": 500}]


def test_servo_check_holds_fails_and_names_the_phase():
    lid = {"target_force": 2.0, "window_d": 1.0, "hold_tolerance": 0.02, "tolerance": 0.10}
    steady = [(s, 0.0, 2.0 * (1 + 0.05 * (-1) ** k), 0.01) for k, s in enumerate(range(0, 501, 10))]  # +-5 %
    r = servo_check(steady, _phases(), lid, steps_per_d=100)
    assert r["holds"] and not r["failed"] and r["worst_window_error"] < 0.01
    assert r["phases"][0]["phase"] == "shear" and r["phases"][0]["n_windows"] == 4
    drift = [(s, 0.0, 2.0 * (1 + 0.15 * (s > 300)), 0.01) for s in range(0, 501, 10)]        # 15 % off late on
    r = servo_check(drift, _phases(), lid, steps_per_d=100)
    assert r["failed"] and not r["holds"] and r["worst_window_error"] == pytest.approx(0.15)
    assert servo_check([], _phases(), lid, steps_per_d=100)["failed"]                        # no lid output


def test_smoke_lid_deck_has_the_lid_only_from_its_phase_on():
    sc = load_scene("smoke_lid")
    p, deck = plan(sc), render(sc)
    assert "create_box      5 box" in deck
    head, tail = deck.split("# Phase 3/", 1)
    assert "mesh/surface" not in head and "unfix           grav" in tail
    assert tail.count("servo lid ran away") == len(sc["phases"]) - 2
    assert f"target_val {-p['lid']['target_force']:.10g}" in deck
    assert p["lid"]["area"] == pytest.approx(math.pi * (0.024**2 - 0.018**2))
    assert p["dumps"]["lid"]["columns"] == list(LID_COLUMNS)
    # the lid (type 5) is frictionless against every type
    fr = next(ln for ln in deck.splitlines() if "coefficientFriction" in ln).split("peratomtypepair 5")[1].split()
    assert [float(v) for v in fr[20:25]] == [0] * 5 and [float(fr[k]) for k in (4, 9, 14, 19)] == [0] * 4


def test_no_restart_file_is_written_with_the_lid_on():
    """Without run.restarts_with_lid (the lid decks of before, kept byte for byte) restarts stop where the lid
    goes on; test_lid_resume.py has the scenes that ask for them."""
    raw = _raw()
    raw["run"] = {"restart_every_d": 0.5}
    sc = validate(raw, "x", "x.toml")
    head, tail = render(sc).split("# Phase 3/", 1)
    assert "write_restart" in head and "write_restart" not in tail


def test_lid_scene_is_the_gravity_cell_with_a_lid():
    a, b = load_scene("gravity_1mm"), load_scene("default_1mm_lid")
    for sec in ("geometry", "grains", "walls", "seeds"):
        assert a[sec] == b[sec], sec
    # the lid cell adds the wall forces (its stress closure) to the 4 g cell's outputs, and restarts with the lid
    assert {**a["outputs"], "wall_forces": True} == b["outputs"] and b["run"]["restarts_with_lid"]
    assert b["confinement"]["mode"] == "lid" and "confinement" not in a


# --- real LIGGGHTS -----------------------------------------------------------------------------------------

def test_servo_lid_holds_the_pressure_in_the_shear_phases():
    """smoke_lid on real LIGGGHTS (about 20 s on a free core; cached under runs/test/ like the smoke run): the
    lid force averaged over 1 d of wall travel stays within 2 % of P A in every shear phase (measured 0.57 %),
    and the run records it."""
    run = ensure_run("smoke_lid", TEST_RUNS, ranks=1, **QUIET)
    meta = json.loads((run / "meta.json").read_text())
    assert meta["status"] == "done" and meta["servo"]["holds"]
    assert meta["servo"]["worst_window_error"] <= 0.02
    assert {ph["phase"] for ph in meta["servo"]["phases"]} == {"prepare", "restart", "reverse", "forward"}
    rows = read_lid(run / "lid.txt")
    p = plan(load_scene("smoke_lid"))
    every = p["dumps"]["lid"]["every"]
    assert p["phases"][2]["step_start"] < rows[0][0] <= p["phases"][2]["step_start"] + every
    assert rows[-1][0] > p["total_steps"] - every
    zs = [z for s, _t, _fz, z in rows if s > p["phases"][3]["step_start"]]
    assert max(zs) < p["geometry"]["fill_height"] + p["d_max"]          # the lid sits on the bed


def test_a_lid_that_never_reaches_the_bed_marks_the_run_failed(tmp_path):
    """A compress phase too short for the lid to come down: zero force in the shear phase, the run failed."""
    raw = _raw()
    for ph in raw["phases"]:
        ph["travel_d"] = 0.1
    raw["phases"] = raw["phases"][:4]
    sc = validate(copy.deepcopy(raw), "smoke_lid_short", "smoke_lid.toml (shortened in the test)")
    with pytest.raises(RunError, match=r"servo lid did not hold P = 50 Pa: .* was \d+\.\d% off") as e:
        ensure_run(sc, tmp_path, ranks=1, **QUIET)
    assert float(str(e.value).split("% off")[0].split()[-1]) > 10
    run = next(tmp_path.glob("smoke_lid_short/smoke_lid_short-*"))
    assert not (run / "DONE").exists() and json.loads((run / "meta.json").read_text())["status"] == "failed"


def test_lid_cell_side_walls_leave_no_path_past_the_lid():
    """With the lid the smooth cylinders stand through the glued centres and are frictionless: the gap between
    the lid's edge and a cylinder (d/2) is smaller than the smallest grain, so none can climb behind a glued
    layer past the lid (default_1mm_lid replica 2 lost a grain that way with the cylinders at r_in, r_out). The
    cell without a lid keeps its cylinders. After every lid phase the deck stops if a grain is above the lid."""
    from dem_inputs.lid import TYPE_LID, side_walls
    for name in ("smoke_lid", "default_1mm_lid"):
        p = plan(load_scene(name))
        g, d = p["geometry"], p["d_mean"]
        r_wall_in, r_wall_out, wall_type = side_walls(p)
        assert wall_type == TYPE_LID
        assert p["lid"]["r_in"] - r_wall_in < min(p["sizes"]) and r_wall_out - p["lid"]["r_out"] < min(p["sizes"])
        assert r_wall_in == pytest.approx(g["r_in"] + d / 2) and r_wall_out == pytest.approx(g["r_out"] - d / 2)
        deck = render(load_scene(name))
        assert f"type {TYPE_LID} zcylinder" in deck
        n_lid_phases = len(p["phases"]) - [ph["name"] for ph in p["phases"]].index(p["lid"]["phase"])
        assert deck.count("ERROR: a grain got out above the lid") == n_lid_phases
    p = plan(load_scene("smoke"))
    assert side_walls(p) == (p["geometry"]["r_in"], p["geometry"]["r_out"], 1)
