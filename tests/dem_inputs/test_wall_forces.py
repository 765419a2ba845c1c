"""Wall forces in the particle dump (scene ``[outputs] wall_forces = true``): the deck, the names the tables
carry (formats.WALL_FORCE_COLUMNS, read by the stress closure), and on real LIGGGHTS (smoke_lid) that the
per-grain forces add up to the lid's force in lid.txt and, at rest, to the plate's."""
from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

from dem_inputs import ensure_run, load_scene, plan, render
from dem_inputs.formats import (
    PARTICLE_COLUMNS,
    WALL_FORCE_COLUMNS,
    particle_table_columns,
    wall_force_dump_column,
)
from dem_inputs.lid import read_lid
from dem_inputs.scene import SCENES_DIR, SceneError, validate

TEST_RUNS = Path(__file__).resolve().parents[2] / "runs" / "test"


def _raw(name):
    return tomllib.loads((SCENES_DIR / f"{name}.toml").read_text())


def test_the_names_the_stress_closure_reads():
    assert WALL_FORCE_COLUMNS == {"plate": "f_plate_z", "lid": "f_lid_z"}
    assert wall_force_dump_column("plate") == "f_force_wall_bot[3]"
    assert wall_force_dump_column("lid") == "f_force_lid_wall[3]"
    header = PARTICLE_COLUMNS + ["f_force_wall_bot[3]", "f_force_lid_wall[3]"]
    assert particle_table_columns(header) == PARTICLE_COLUMNS + ["f_plate_z", "f_lid_z"]


def test_wall_forces_store_the_force_and_add_dump_columns():
    sc = load_scene("smoke_lid")
    p, deck = plan(sc), render(sc)
    lines = deck.splitlines()
    bot = next(ln for ln in lines if ln.startswith("fix             wall_bot "))
    lid = next(ln for ln in lines if ln.startswith("fix             lid_wall "))
    assert bot.endswith("zplane 0 store_force yes") and lid.endswith("meshes lid store_force yes")
    dump = next(ln for ln in lines if ln.startswith("dump            particles "))
    assert dump.endswith("radius f_force_wall_bot[3] f_force_lid_wall[3]")
    assert p["dumps"]["particles"]["columns"][-2:] == ["f_plate_z", "f_lid_z"]
    # the lid's wall (and its store_force) exists before the dump that names its force
    assert deck.index("fix             lid_wall ") < deck.index("dump            particles ")


def test_wall_forces_off_or_without_a_lid():
    raw = _raw("smoke")
    assert "store_force" not in render(validate(copy.deepcopy(raw), "smoke", "smoke.toml"))
    raw["outputs"]["wall_forces"] = True
    sc = validate(raw, "smoke_wf", "smoke.toml + wall_forces")
    deck = render(sc)
    assert deck.count("store_force yes") == 1 and "f_force_lid_wall" not in deck
    assert plan(sc)["dumps"]["particles"]["columns"][-1] == "f_plate_z"


def test_bad_wall_forces_are_named():
    raw = _raw("smoke_lid")
    raw["outputs"]["wall_forces"] = "yes"
    with pytest.raises(SceneError, match=r"x.toml: outputs.wall_forces = 'yes': expected bool"):
        validate(raw, "x", "x.toml")
    raw = _raw("smoke_lid")
    raw["phases"].insert(2, {"name": "early", "kind": "shear", "drive": -1, "travel_d": 0.5})
    raw["phases"].insert(3, {"name": "settle2", "kind": "settle", "travel_d": 0.5})
    raw["confinement"]["lid_phase"] = "settle2"
    with pytest.raises(SceneError, match=r"x.toml: outputs.wall_forces with confinement.lid_phase = 'settle2': "
                                         r"the lid must go on before the first shear"):
        validate(raw, "x", "x.toml")


# --- real LIGGGHTS -----------------------------------------------------------------------------------------

def test_summed_wall_forces_match_the_lid_and_balance_at_rest():
    """smoke_lid (cached under runs/test/): in every particle frame with a lid.txt row at the same step the
    grains' f_lid_z add up to minus the lid's fz (the force on the grains, the force on the lid) to 1e-6
    relative; the lid pushes grains down, the plate up; at rest (the last frame of each stop) the plate carries
    the lid's force to 6 % (gravity is off; the rest goes into the rough side walls)."""
    from compare.io.series import open_particles

    run = ensure_run("smoke_lid", TEST_RUNS, ranks=1, progress=lambda s: None)
    p = plan(load_scene("smoke_lid"))
    cols = p["dumps"]["particles"]["columns"]
    frames = open_particles(str(run / p["dumps"]["particles"]["files"][0]), columns=cols)
    lid = {int(s): fz for s, _t, fz, _z in read_lid(run / "lid.txt")}
    both = [s for s in frames.steps if int(s) in lid]
    assert len(both) > 50
    for s in both:
        fr = frames.at_step(int(s))
        # pushing, but for the viscous part of a contact coming apart (measured: up to 3.8 % of the largest)
        assert fr["f_lid_z"].max() < 0.05 * -fr["f_lid_z"].min()
        assert fr["f_plate_z"].min() > -0.05 * fr["f_plate_z"].max()
        assert -fr["f_lid_z"].sum() == pytest.approx(lid[int(s)], rel=1e-6)
    for ph in (ph for ph in p["phases"] if ph["kind"] == "stop"):
        s = max(int(x) for x in both if ph["step_start"] < x <= ph["step_end"])
        fr = frames.at_step(s)
        # measured 0.949, 1.045, 0.992 of the lid's force (stop1..3): the rough side walls carry the rest
        assert fr["f_plate_z"].sum() == pytest.approx(lid[s], rel=0.06), ph["name"]
