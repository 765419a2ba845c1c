"""The readers on real LIGGGHTS 3.8 output: a tiny deck (372 grains in an annulus, 300 steps, 2 ranks,
about a second) writes dump custom text and .bin, dump local of compute pair/gran/local and fix print.

Skipped only when the liggghts binary is absent (make setup installs it; CI has it).
"""
import os
import shutil
import subprocess

import numpy as np
import pytest

from compare.geometry import Cell
from compare.io import (
    DumpCustomBinary,
    DumpCustomText,
    DumpLocal,
    open_contacts,
    open_particles,
    read_fix_print,
)
from compare.runs import tables

pytestmark = pytest.mark.slow     # subprocesses

COLS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius"]
KW_TYPED = ["contactPoint", "pos", "delta", "force", "id"]     # typed out of order on purpose
R = 0.001

DECK = """
atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
processors {px} 1 1
region box block -0.02 0.02 -0.02 0.02 -0.001 0.01 units box
create_box 1 box
neighbor 0.0004 bin
neigh_modify delay 0
soft_particles yes
fix m1 all property/global youngsModulus peratomtype 2.e5
fix m2 all property/global poissonsRatio peratomtype 0.3
fix m3 all property/global coefficientRestitution peratomtypepair 1 0.5
fix m4 all property/global coefficientFriction peratomtypepair 1 0.4
pair_style gran model hertz tangential history
pair_coeff * *
timestep 5e-5
fix wb all wall/gran model hertz tangential history primitive type 1 zplane 0.0
fix wo all wall/gran model hertz tangential history primitive type 1 zcylinder 0.016 0 0
fix wi all wall/gran model hertz tangential history primitive type 1 zcylinder 0.008 0 0
region rout cylinder z 0 0 0.0150 0.0011 0.006 units box
region rin cylinder z 0 0 0.0090 0.0011 0.006 side out units box
region ann intersect 2 rout rin
# a simple-cubic lattice closer than one diameter: every neighbour pair overlaps by 0.1 mm at step 0
lattice sc 0.0019
create_atoms 1 region ann
set group all diameter 0.002 density 2500
# rigid rotation at 2 rad/s about z as the initial velocity
variable vx atom -2.0*y
variable vy atom 2.0*x
velocity all set v_vx v_vy 0.0
fix grav all gravity 9.81 vector 0 0 -1
fix integr all nve/sphere
compute cpg all pair/gran/local {keywords}
compute ke all ke
fix pr all print 50 "$(step) $(step*dt) $(c_ke) $(atoms)" file print.txt screen no title "# step time ke n"
thermo 100
dump dt all custom 50 dump.txt id type x y z vx vy vz radius
dump db all custom 50 dump.bin id type x y z vx vy vz radius
dump dl all local 50 contacts.txt {entries}
run 300
"""


@pytest.fixture(scope="module")
def engine_run(tmp_path_factory):
    exe = shutil.which("liggghts")
    if exe is None:
        pytest.fail("liggghts is not installed: run `make setup` (it installs LIGGGHTS from Debian)")
    d = tmp_path_factory.mktemp("liggghts")
    ranks = 2 if shutil.which("mpirun") else 1
    entries = " ".join(f"c_cpg[{i}]" for i in range(1, 17))
    (d / "in.tiny").write_text(DECK.format(px=ranks, keywords=" ".join(KW_TYPED), entries=entries))
    cmd = ([shutil.which("mpirun"), "-np", str(ranks)] if ranks > 1 else []) + [exe, "-in", "in.tiny"]
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", OMP_NUM_THREADS="1")
    res = subprocess.run(cmd, cwd=d, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    return d, ranks


def test_text_and_binary_dumps_agree(engine_run):
    d, ranks = engine_run
    txt, binr = DumpCustomText(d / "dump.txt", COLS), DumpCustomBinary(d / "dump.bin", COLS)
    assert txt.steps.tolist() == binr.steps.tolist() == [0, 50, 100, 150, 200, 250, 300]
    assert len(binr.frames[0].chunks) == ranks              # one chunk per writing rank
    for ft, fb in zip(txt, binr):
        a, b = ft.sorted_by("id").data, fb.sorted_by("id").data
        assert len(a) == 372
        np.testing.assert_array_equal(a[:, :2], b[:, :2])   # id, type exact
        # text is %g: 6 significant digits
        np.testing.assert_allclose(a[:, 2:], b[:, 2:], rtol=6e-6, atol=1e-12)
        np.testing.assert_allclose(ft.box, fb.box)
    assert txt.frames[0].boundary == binr.frames[0].boundary == ("ff", "ff", "ff")


def test_dump_local_columns_mean_what_the_source_says(engine_run):
    d, _ = engine_run
    loc = DumpLocal(d / "contacts.txt", keywords=KW_TYPED)
    assert len(loc.frames[0].columns) == 16
    assert loc.columns == ("x1", "y1", "z1", "x2", "y2", "z2", "id1", "id2", "periodic", "fx", "fy", "fz",
                           "delta", "cpx", "cpy", "cpz")
    parts = DumpCustomText(d / "dump.txt", COLS)
    for k in (0, 6):
        c, p = loc[k], parts[k].sorted_by("id")
        assert c.step == p.step and len(c) > 0
        x1 = np.column_stack([c["x1"], c["y1"], c["z1"]])
        x2 = np.column_stack([c["x2"], c["y2"], c["z2"]])
        l = x1 - x2
        dist = np.linalg.norm(l, axis=1)
        np.testing.assert_allclose(c["delta"], 2 * R - dist, atol=2e-7)            # overlap
        np.testing.assert_allclose(np.column_stack([c["cpx"], c["cpy"], c["cpz"]]), 0.5 * (x1 + x2), atol=2e-7)
        # ids are real atoms, and x1 is atom id1's position
        idx = np.searchsorted(p["id"], c["id1"])
        np.testing.assert_array_equal(p["id"][idx], c["id1"])
        np.testing.assert_allclose(p["x"][idx], c["x1"], atol=2e-7)
        pairs = np.sort(np.column_stack([c["id1"], c["id2"]]), axis=1)
        assert len(np.unique(pairs, axis=0)) == len(c)    # each pair once, across the two ranks
    # step 0: fresh contacts, no tangential history, rigid rotation (no normal relative velocity, so no
    # damping): the force on 1 from 2 is repulsive along x1 - x2, up to the tangential damping of the
    # rotation's sliding (measured 0.7 %). (Later the Hertz damping makes some separating contacts attractive.)
    c = loc[0]
    f = np.column_stack([c["fx"], c["fy"], c["fz"]])
    l = np.column_stack([c["x1"] - c["x2"], c["y1"] - c["y2"], c["z1"] - c["z2"]])
    assert (np.einsum("ij,ij->i", f, l) > 0).all()
    cross = np.linalg.norm(np.cross(f, l), axis=1) / (np.linalg.norm(f, axis=1) * np.linalg.norm(l, axis=1))
    assert cross.max() < 0.02


def test_fix_print_series(engine_run):
    d, _ = engine_run
    df = read_fix_print(d / "print.txt")
    assert list(df.columns) == ["step", "time", "ke", "n"]
    assert df["step"].tolist() == [50, 100, 150, 200, 250, 300]
    np.testing.assert_allclose(df["time"], df["step"] * 5e-5)
    assert (df["n"] == 372).all() and (df["ke"] > 0).all()


def test_tables_on_engine_output(engine_run):
    d, _ = engine_run
    cell = Cell((0.0, 0.0), 0.008, 0.016)
    rg = cell.rings(4)
    rings = tables.rings_table(open_particles(str(d / "dump.txt")), cell, rg, 5e-5)
    r0 = rings[rings["step"] == 0]
    np.testing.assert_allclose(r0["omega"], 2.0, rtol=2e-5)    # the rigid rotation the deck set
    rings_b = tables.rings_table(open_particles(str(d / "dump.bin"), COLS), cell, rg, 5e-5)
    np.testing.assert_allclose(rings_b["omega"], rings["omega"], rtol=1e-4)
    assert rings["n"].sum() == 7 * 372
    con = open_contacts(str(d / "contacts.txt"), keywords=KW_TYPED)
    fab = tables.fabric_table(con, cell, rg, 5e-5, particles=open_particles(str(d / "dump.txt")))
    tr = fab["F_rr"] + fab["F_tt"] + fab["F_zz"]
    np.testing.assert_allclose(tr[fab["n_contacts"] > 0], 1.0, rtol=1e-12)
    st = tables.stress_table(con, cell, rg, 0.006, 5e-5)
    s0 = st[(st["step"] == 0) & (st["n_contacts"] > 0)]
    assert (s0["sigma_rr"] >= 0).all() and (s0["pressure"] > 0).all()    # step 0: purely repulsive contacts


def test_command_line_on_a_run_directory_around_engine_output(engine_run, tmp_path):
    import json

    import pandas as pd
    from synth import make_run

    from compare.__main__ import main
    d, _ = engine_run
    root = tmp_path / "run"
    (root / "dump").mkdir(parents=True)
    for name in ("dump.txt", "dump.bin", "contacts.txt"):
        shutil.copy(d / name, root / "dump" / name)
    # the fix print of this deck has no torque: rename its columns to the contract's (ke plays torque)
    shutil.copy(d / "print.txt", root / "torque.txt")
    geom = {"center": [0.0, 0.0], "r_in": 0.008, "r_out": 0.016, "r_mobile_lo": 0.009, "r_mobile_hi": 0.015,
            "z_bottom": 0.0, "fill_height": 0.006, "z_top": 0.01}
    cols = ["x1", "y1", "z1", "x2", "y2", "z2", "id1", "id2", "periodic", "fx", "fy", "fz", "delta", "cpx", "cpy",
            "cpz"]
    make_run(root, particles=["dump/dump.bin"], particle_format="custom_bin", particle_columns=COLS,
             contacts=["dump/contacts.txt"], keywords=KW_TYPED, contact_columns=cols, torque=["torque.txt"],
             geometry=geom, timestep=5e-5, omega=2.0,
             phases=[{"name": "spin", "kind": "shear", "drive": 1, "step_start": 0, "step_end": 300,
                      "theta_start": 0.0, "theta_end": 0.03}])
    meta = json.loads((root / "meta.json").read_text())
    meta["dumps"]["torque"]["columns"] = ["step", "time", "torque", "n"]
    (root / "meta.json").write_text(json.dumps(meta))
    for cmd in ("rings", "displacement", "fabric", "stress", "torque"):
        out = tmp_path / f"{cmd}.csv"
        assert main([cmd, "--run", str(root), "--out", str(out)]) == 0, cmd
        assert len(pd.read_csv(out)) > 0
    rings = pd.read_csv(tmp_path / "rings.csv")
    np.testing.assert_allclose(rings[rings["step"] == 0]["omega"], 2.0, rtol=1e-12)   # binary: exact
    fab = pd.read_csv(tmp_path / "fabric.csv")
    assert (fab["n_grains"] > 0).all() and np.isfinite(fab["z_coord"]).any()
