"""Run directory -> tables with known truth; the cache; open_run's refusals."""
import json
import os

import numpy as np
import pandas as pd
import pytest
from synth import make_run, ring_grains, write_dump_custom, write_dump_local, write_fix_print

from compare.geometry import cylindrical_basis
from compare.observables.stress import branch_pieces, ring_stress
from compare.runs import tables
from compare.runs.run import RunError, open_run

COLS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius"]
KW = ["pos", "id", "force", "contactPoint"]
GEOM = {"center": [0.001, -0.002], "r_in": 0.01, "r_out": 0.02, "r_mobile_lo": 0.011, "r_mobile_hi": 0.019,
        "z_bottom": 0.0, "fill_height": 0.006, "z_top": 0.01}
C = GEOM["center"]
OMEGA = np.array([40.0, 20.0, 10.0, 5.0])      # rad/s per ring (4 rings); large so angles cross +-pi
DT, EVERY = 1e-4, 100


@pytest.fixture(scope="module")
def synthetic_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("run")
    rng = np.random.default_rng(3)
    edges = np.linspace(0.011, 0.019, 5)
    x0, y0, z0, ring = ring_grains(rng, edges, 25, center=C)
    # glued inner-wall grains (type 2) inside the rings' range must be ignored by type
    xw, yw, zw, _ = ring_grains(rng, edges[:2], 10, center=C)
    n_mob = len(x0)
    om = np.concatenate([OMEGA[ring], np.zeros(len(xw))])
    X0, Y0 = np.concatenate([x0, xw]) - C[0], np.concatenate([y0, yw]) - C[1]
    ids = np.arange(1, len(X0) + 1)
    types = np.r_[np.ones(n_mob), np.full(len(xw), 2)]
    frames = []
    for k in range(6):
        t = k * EVERY * DT
        th = om * t
        x = C[0] + X0 * np.cos(th) - Y0 * np.sin(th)
        y = C[1] + X0 * np.sin(th) + Y0 * np.cos(th)
        vx, vy = -om * (y - C[1]), om * (x - C[0])
        d = np.column_stack([ids, types, x, y, np.concatenate([z0, zw]), vx, vy, np.zeros_like(x),
                             np.full_like(x, 5e-4)])
        frames.append((k * EVERY, COLS, d[rng.permutation(len(d))]))     # shuffled ids
    (root / "dump").mkdir()
    write_dump_custom(root / "dump" / "particles.txt", frames[:3], fmt="%.17g")
    write_dump_custom(root / "dump" / "particles2.txt", frames[3:], fmt="%.17g")
    # contacts: in ring i all branch vectors along e_r (i even) or e_theta (i odd), force P along l
    cx, cy, cz, cring = ring_grains(rng, edges, 20, center=C)
    cp = np.column_stack([cx, cy, cz])
    er, et = cylindrical_basis(cx, cy, C)
    nvec = np.where((cring % 2 == 0)[:, None], er, et)
    L, P = 1e-3, 0.5
    x1, x2 = cp + 0.5 * L * nvec, cp - 0.5 * L * nvec
    cid = np.column_stack([np.arange(len(cp)) + 1, np.arange(len(cp)) + 2, np.zeros(len(cp))])
    cdata = np.column_stack([x1, x2, cid, P * nvec, cp])
    write_dump_local(root / "dump" / "contacts.txt", [(s, cdata) for s in (0, 100, 200)], fmt="%.17g")
    write_fix_print(root / "torque.txt", [(s, s * DT, 0.001 * s, 2.0 + s / 1000) for s in (0, 100, 200, 300)])
    phases = [{"name": "settle", "kind": "settle", "drive": 0, "step_start": 0, "step_end": 200,
               "theta_start": 0.0, "theta_end": 0.0},
              {"name": "shear", "kind": "shear", "drive": 1, "step_start": 200, "step_end": 1200,
               "theta_start": 0.0, "theta_end": 1.0}]
    make_run(root, particles=["dump/particles.txt", "dump/particles2.txt"], particle_columns=COLS,
             contacts=["dump/contacts.txt"], keywords=KW, torque=["torque.txt"], geometry=GEOM, phases=phases,
             timestep=DT, types={"mobile": [1], "inner_wall": 2, "outer_wall": 3})
    return root, {"L": L, "P": P, "n_per_ring": 20, "x1": x1, "l": x1 - x2, "f": P * nvec}


def test_open_run_reads_meta(synthetic_run):
    root, _ = synthetic_run
    run = open_run(root)
    assert run.cell.r_in == 0.01 and run.cell.center == (0.001, -0.002)
    assert run.timestep == DT and [p.name for p in run.phases] == ["settle", "shear"]
    assert run.theta_wall(100) == 0.0 and run.theta_wall(700) == pytest.approx(0.5)
    np.testing.assert_allclose(run.theta_wall([0, 1200, 5000]), [0, 1, 1])
    assert run.particles().steps.tolist() == [0, 100, 200, 300, 400, 500]


def test_rings_table_is_exact_and_ignores_wall_grains(synthetic_run):
    root, _ = synthetic_run
    df = tables.rings(open_run(root), n_rings=4)
    assert list(df.columns) == tables.RINGS_COLUMNS
    assert len(df) == 6 * 4
    np.testing.assert_allclose(df["omega"].to_numpy().reshape(6, 4), np.tile(OMEGA, (6, 1)), rtol=1e-12)
    assert (df["n"] == 25).all()
    np.testing.assert_allclose(df["time"], df["step"] * DT)


def test_displacement_tracks_ids_through_wraps(synthetic_run):
    root, _ = synthetic_run
    df = tables.displacement(open_run(root), start_step=100, n_rings=4)
    assert list(df.columns) == tables.DISPLACEMENT_COLUMNS
    assert df["step"].unique().tolist() == [100, 200, 300, 400, 500]
    last = df[df["step"] == 500]
    t = 400 * DT
    np.testing.assert_allclose(last["phi"], OMEGA * t, rtol=1e-10)   # 40 rad/s * 0.04 s = 1.6 rad, crossing pi
    assert (last["u"] > 0).all()
    # theta_wall relative to the start frame: 0 until step 200, then 1 rad per 1000 steps
    np.testing.assert_allclose(df.groupby("step")["theta_wall"].first(), [0, 0, 0.1, 0.2, 0.3])


def test_fabric_and_stress_tables_are_exact(synthetic_run):
    root, k = synthetic_run
    run = open_run(root)
    fab = tables.fabric(run, n_rings=4)
    for c in ("step", "time", "ring", "r_lo", "r_hi", "r_mid", "n_contacts", "F_rr", "F_rt", "F_tt", "F_zz",
              "F_rz", "F_tz", "a_rt", "a_norm", "a_angle", "z_coord"):
        assert c in fab.columns
    f0 = fab[fab["step"] == 0]
    np.testing.assert_allclose(f0["F_rr"], [1, 0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(f0["F_tt"], [0, 1, 0, 1], atol=1e-12)
    np.testing.assert_allclose(f0["fn_F_rr"], [1, 0, 1, 0], atol=1e-12)
    assert (f0["n_contacts"] == 20).all()
    np.testing.assert_allclose(f0["z_coord"], 2 * 20 / 25)          # grains from the particle dump
    st = tables.stress(run, n_rings=4)
    assert list(st.columns) == tables.STRESS_COLUMNS
    s0 = st[st["step"] == 0]
    rg = run.cell.rings(4)
    V = rg.area() * GEOM["fill_height"]
    # each branch segment split between the rings it crosses (docs/stress.md): the table is ring_stress's
    sig, _, _, _ = ring_stress(k["f"], k["l"], None, rg, GEOM["fill_height"], C, x1=k["x1"])
    for c in ("rr", "rt", "tt", "zz"):
        np.testing.assert_allclose(s0[f"sigma_{c}"], sig[c], rtol=1e-9, atol=1e-9)
    # the trace keeps P L times the part of each segment that lies inside the rings (all of it but the bits
    # of ring 1's and ring 4's radial branches beyond the edges)
    idx, lo, hi = branch_pieces(k["x1"] - k["l"], k["l"], rg.edges, C)
    mid = k["x1"][idx] - k["l"][idx] * (1 - 0.5 * (lo + hi))[:, None]
    inside = rg.assign(np.hypot(mid[:, 0] - C[0], mid[:, 1] - C[1])) >= 0
    np.testing.assert_allclose((3 * s0["pressure"] * V).sum(), k["P"] * k["L"] * (hi - lo)[inside].sum(), rtol=1e-9)
    assert (k["P"] * k["L"] * (hi - lo)[inside].sum()) < 80 * k["P"] * k["L"]      # some did reach out
    assert (s0["sigma_rr"].to_numpy()[[0, 2]] > 5 * s0["sigma_rr"].to_numpy()[[1, 3]]).all()


def test_torque_table(synthetic_run):
    root, _ = synthetic_run
    df = tables.torque(open_run(root))
    assert list(df.columns) == tables.TORQUE_COLUMNS
    assert df["torque"].tolist() == [2.0, 2.1, 2.2, 2.3]


def test_cache_is_reused_and_invalidated(synthetic_run, monkeypatch, tmp_path):
    root, _ = synthetic_run
    run = open_run(root)
    first = tables.rings(run, n_rings=4)
    cache = list((root / "analysis" / "tables").glob("rings-*.npz"))
    assert len(cache) == 1 and cache[0].with_suffix(".csv").is_file()
    monkeypatch.setattr(tables, "rings_table", lambda *a, **k: (_ for _ in ()).throw(AssertionError("reparsed")))
    again = tables.rings(run, n_rings=4)
    pd.testing.assert_frame_equal(first, again)
    assert again["step"].dtype == np.int64
    with pytest.raises(AssertionError, match="reparsed"):
        tables.rings(run, n_rings=3)               # other options: other key
    p = root / "dump" / "particles2.txt"
    st = p.stat()
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    with pytest.raises(AssertionError, match="reparsed"):
        tables.rings(run, n_rings=4)               # a dump changed: rebuilt
    csv = pd.read_csv(cache[0].with_suffix(".csv"))
    np.testing.assert_allclose(csv["omega"], first["omega"], rtol=1e-15)


def test_unfinished_and_broken_runs_are_refused(synthetic_run, tmp_path):
    root, _ = synthetic_run
    bad = tmp_path / "bad"
    bad.mkdir()
    with pytest.raises(RunError, match="no meta.json"):
        open_run(bad)
    meta = json.loads((root / "meta.json").read_text())
    (bad / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(RunError, match="unfinished run"):
        open_run(bad)
    (bad / "DONE").write_text("x")
    with pytest.raises(RunError, match="dumps.particles lists files that do not exist"):
        open_run(bad)
    r = open_run(root)
    with pytest.raises(RunError, match="no 'vtk' dump"):
        r.dump("vtk")


def test_empty_ring_gives_nan_and_a_warning(synthetic_run):
    root, _ = synthetic_run
    run = open_run(root)
    rg = run.cell.rings(2, 0.019, 0.05)    # outer ring beyond every grain
    with pytest.warns(UserWarning, match="no grains, their values are NaN"):
        df = tables.rings_table(run.particles(), run.cell, rg, DT, [1])
    assert len(df) == 12 and df[df["ring"] == 1]["omega"].isna().all()


def test_read_only_run_still_gives_the_table(synthetic_run, monkeypatch):
    root, _ = synthetic_run
    run = open_run(root)

    def refuse(*a, **k):
        raise PermissionError("read-only file system")
    from compare.runs import table_cache
    monkeypatch.setattr(table_cache, "write_table", refuse)
    with pytest.warns(UserWarning, match="cannot write the table cache"):
        df = tables.stress(run, n_rings=2)
    assert len(df) == 3 * 2


def test_grains_per_ring_from_contact_ids_without_a_particle_dump(tmp_path):
    from compare.geometry import Cell
    from compare.io import open_contacts
    # grains 1, 2 at r = 1.2 (ring 0), grain 7 at r = 1.8 (ring 1); contacts 1-2, 2-7, 7-1
    pos = {1: (1.2, 0.0, 0.0), 2: (0.0, 1.2, 0.0), 7: (-1.8, 0.0, 0.0)}
    pairs = [(1, 2), (2, 7), (7, 1)]
    rows = [[*pos[a], *pos[b], a, b, 0, *(np.subtract(pos[a], pos[b]))] for a, b in pairs]
    p = write_dump_local(tmp_path / "c.txt", [(0, np.array(rows))], fmt="%.17g")
    cell = Cell((0.0, 0.0), 1.0, 2.0)
    with pytest.warns(UserWarning, match="no contacts, their values are NaN"):
        df = tables.fabric_table(open_contacts(str(p), keywords=["pos", "id", "force"]), cell, cell.rings(2))
    assert np.isnan(df["F_rr"][1])
    assert df["n_grains"].tolist() == [2, 1]
    # contact points (branch midpoints) at r = 0.85, 1.08, 0.3: only 2-7 lies in a ring (ring 0)
    assert df["n_contacts"].tolist() == [1, 0]
    np.testing.assert_allclose(df["z_coord"], [1.0, 0.0])


@pytest.fixture(scope="module")
def walled_run(tmp_path_factory):
    """Two rings; glued wall grains (types 2 and 3) whose ids are scattered among the mobile ones. Ring 0 holds
    12 contacts along e_r between mobile grains and 8 along e_theta that touch a wall grain (as id1 or id2),
    ring 1 holds 10 mobile contacts along e_theta; normal forces 1 (ring 0, mobile), 3 (wall), 2 (ring 1)."""
    root = tmp_path_factory.mktemp("walled")
    rng = np.random.default_rng(11)
    edges = np.linspace(0.011, 0.019, 3)
    x, y, z, _ = ring_grains(rng, edges, 20, center=C)
    n = len(x)
    ids = rng.permutation(np.arange(1, n + 1) * 7)           # no id range to rely on
    types = np.ones(n)
    types[[3, 17]], types[[25, 31, 38]] = 2, 3
    wall, mobile = ids[types > 1], ids[types == 1]
    pdata = np.column_stack([ids, types, x, y, z, np.zeros((n, 3)), np.full(n, 5e-4)])
    (root / "dump").mkdir()
    write_dump_custom(root / "dump" / "p.txt", [(s, COLS, pdata) for s in (0, 100)], fmt="%.17g")
    rows = []
    for ring, count, tangential, touches, fn in ((0, 12, False, False, 1.0), (0, 8, True, True, 3.0),
                                                 (1, 10, True, False, 2.0)):
        cx, cy, cz, _ = ring_grains(rng, edges[ring:ring + 2], count, center=C)
        cp = np.column_stack([cx, cy, cz])
        er, et = cylindrical_basis(cx, cy, C)
        nvec = et if tangential else er
        pair = np.column_stack([rng.choice(wall if touches else mobile, count), rng.choice(mobile, count)])
        pair[1::2] = pair[1::2, ::-1]                  # the wall grain as id1 and as id2
        rows.append(np.column_stack([cp + 5e-4 * nvec, cp - 5e-4 * nvec, pair, np.zeros(count), fn * nvec, cp]))
    cdata = np.concatenate(rows)
    write_dump_local(root / "dump" / "c.txt", [(s, cdata) for s in (0, 100)], fmt="%.17g")
    make_run(root, particles=["dump/p.txt"], particle_columns=COLS, contacts=["dump/c.txt"], keywords=KW,
             geometry=GEOM, timestep=DT, types={"mobile": [1], "inner_wall": 2, "outer_wall": 3},
             phases=[{"name": "shear", "kind": "shear", "drive": 1, "step_start": 0, "step_end": 100,
                      "theta_start": 0.0, "theta_end": 0.1}])
    return root, np.sort(wall)


def test_wall_ids_are_read_from_the_particle_types(walled_run):
    root, wall = walled_run
    np.testing.assert_array_equal(tables.wall_ids(open_run(root)), wall)


def test_fabric_without_the_wall_contacts_is_exact(walled_run):
    root, _ = walled_run
    run = open_run(root)
    inc = tables.fabric(run, n_rings=2)
    exc = tables.fabric(run, n_rings=2, exclude_wall=True)
    for df in (inc, exc):
        assert df["step"].unique().tolist() == [0, 100]
    i0, e0 = inc[inc["step"] == 0], exc[exc["step"] == 0]
    assert i0["n_contacts"].tolist() == [20, 10] and e0["n_contacts"].tolist() == [12, 10]
    # ring 0 with the wall contacts: 12 radial + 8 tangential; without them: radial only
    np.testing.assert_allclose(i0["F_rr"], [12 / 20, 0], atol=1e-12)
    np.testing.assert_allclose(e0["F_rr"], [1, 0], atol=1e-12)
    np.testing.assert_allclose(i0["fn_F_tt"], [24 / 36, 1], atol=1e-12)      # wall contacts weigh 3
    np.testing.assert_allclose(e0["fn_F_tt"], [0, 1], atol=1e-12)
    # strong network = above the mean force of the contacts kept: with the walls (mean 56 / 30) the 8 wall
    # contacts and ring 1; without them (mean 32 / 22) ring 1 only, so ring 0 has no strong contact (NaN)
    assert i0["n_strong"].tolist() == [8, 10] and e0["n_strong"].tolist() == [0, 10]
    np.testing.assert_allclose(i0["strong_F_tt"], [1, 1], atol=1e-12)
    np.testing.assert_allclose(e0["strong_F_tt"], [np.nan, 1], atol=1e-12)
    # grains per ring from the particle dump (mobile type only): unchanged by the option
    assert i0["n_grains"].tolist() == e0["n_grains"].tolist() == [18, 17]
    # two cached tables, keyed apart
    assert len(list((root / "analysis" / "tables").glob("fabric-*.npz"))) == 2


def test_excluding_wall_contacts_needs_types_and_ids(walled_run, tmp_path):
    root, wall = walled_run
    run = open_run(root)
    run.meta = {**run.meta, "types": {"mobile": [1], "inner_wall": 2}}
    with pytest.raises(ValueError, match="types.outer_wall is missing"):
        tables.wall_ids(run)
    from compare.io import open_contacts
    no_ids = write_dump_local(tmp_path / "c.txt", [(0, np.array([[0.012, 0, 0, 0.013, 0, 0, 1, 0, 0]]))])
    with pytest.raises(ValueError, match=r"needs columns \['id1', 'id2'\]"):
        tables.fabric_table(open_contacts(str(no_ids), keywords=["pos", "force"]), run.cell, run.cell.rings(2),
                            exclude_ids=wall)


def test_smoke_run_without_wall_contacts_has_fewer_contacts_at_the_walls_only(smoke_run):
    run = open_run(smoke_run)
    wall = tables.wall_ids(run)
    types = run.meta["types"]
    fr = run.particles()[0]
    assert wall.size == np.isin(fr["type"], [types["inner_wall"], types["outer_wall"]]).sum() > 0
    inc = tables.fabric(run, n_rings=6).pivot(index="step", columns="ring", values="n_contacts")
    exc = tables.fabric(run, n_rings=6, exclude_wall=True).pivot(index="step", columns="ring", values="n_contacts")
    assert (exc[0] < inc[0]).all()                        # ring 1 touches the inner glued layer in every frame
    assert (exc[5] <= inc[5]).all() and (exc[5] < inc[5]).any()     # ring 6 the outer one
    pd.testing.assert_frame_equal(exc[[1, 2, 3, 4]], inc[[1, 2, 3, 4]])   # the interior rings keep every contact
