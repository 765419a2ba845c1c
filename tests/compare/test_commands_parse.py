"""The command line on foreign files (flags) and on a run directory (--run)."""
import numpy as np
import pandas as pd
import pytest
from synth import make_run, ring_grains, write_binary, write_dump_custom, write_dump_local, write_fix_print

from compare.__main__ import main

COLS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius"]


@pytest.fixture()
def files(tmp_path):
    rng = np.random.default_rng(5)
    x, y, z, ring = ring_grains(rng, np.linspace(1.0, 2.0, 4), 10, center=(0.5, 0.5))
    om = np.array([3.0, 2.0, 1.0])[ring]
    vx, vy = -om * (y - 0.5), om * (x - 0.5)
    ids = np.arange(1, len(x) + 1)
    d = np.column_stack([ids, np.ones_like(x), x, y, z, vx, vy, np.zeros_like(x), np.full_like(x, 0.01)])
    write_dump_custom(tmp_path / "p.0.txt", [(0, COLS, d)], fmt="%.17g")
    write_dump_custom(tmp_path / "p.1.txt", [(10, COLS, d[::-1])], fmt="%.17g")
    write_binary(tmp_path / "p.bin", [(0, d), (10, d)])
    cp = np.column_stack([x, y, z])
    l = np.column_stack([x - 0.5, y - 0.5, np.zeros_like(x)])
    l = 0.01 * l / np.linalg.norm(l, axis=1)[:, None]
    c = np.column_stack([cp + l / 2, cp - l / 2, ids, ids + 1, np.zeros_like(x), 2 * l])
    write_dump_local(tmp_path / "c.txt", [(0, c), (10, c)], fmt="%.17g")
    write_fix_print(tmp_path / "t.txt", [(0, 0.0, 0.0, 1.0), (10, 0.1, 0.2, 3.0), (20, 0.2, 0.4, 3.0)])
    return tmp_path


def test_rings_on_text_globs_and_binary(files, capsys):
    out = files / "rings.csv"
    assert main(["rings", str(files / "p.*.txt"), "--r-in", "1", "--r-out", "2", "--center", "0.5,0.5",
                 "--n-rings", "3", "--dt", "0.5", "--out", str(out)]) == 0
    df = pd.read_csv(out)
    assert list(df.columns) == ["step", "time", "ring", "r_lo", "r_hi", "r_mid", "n", "omega", "omega_sem"]
    np.testing.assert_allclose(df["omega"], [3, 2, 1, 3, 2, 1], rtol=1e-12)
    assert df["time"].tolist() == [0, 0, 0, 5, 5, 5]
    assert main(["rings", str(files / "p.bin"), "--columns", ",".join(COLS), "--r-in", "1", "--r-out", "2",
                 "--center", "0.5,0.5", "--n-rings", "3"]) == 0
    csv = capsys.readouterr().out
    assert csv.startswith("step,time,ring") and len(csv.strip().split("\n")) == 7


def test_fabric_stress_displacement_torque(files):
    geo = ["--r-in", "1", "--r-out", "2", "--center", "0.5,0.5", "--n-rings", "3"]
    assert main(["fabric", str(files / "c.txt"), "--columns", "pos,id,force", *geo, "--out", str(files / "f.csv")]) == 0
    f = pd.read_csv(files / "f.csv")
    for c in ["step", "ring", "n_contacts", "F_rr", "F_rt", "F_tt", "F_zz", "F_rz", "F_tz"]:
        assert c in f.columns
    np.testing.assert_allclose(f["F_rr"], 1, rtol=1e-12)
    assert main(["stress", str(files / "c.txt"), "--columns", "id,force,pos", *geo, "--height", "0.1",
                 "--out", str(files / "s.csv")]) == 0
    s = pd.read_csv(files / "s.csv")
    assert (s["sigma_rr"] > 0).all() and (s["pressure"] > 0).all()
    assert main(["displacement", str(files / "p.*.txt"), *geo, "--dt", "0.01", "--wall-omega", "2",
                 "--out", str(files / "d.csv")]) == 0
    d = pd.read_csv(files / "d.csv")
    np.testing.assert_allclose(d[d["step"] == 10]["theta_wall"], 0.2)
    np.testing.assert_allclose(d["phi"], 0, atol=1e-12)        # same positions in both frames
    assert main(["torque", str(files / "t.txt"), "--steady", "10,20", "--omega", "2", "--r-drive", "0.5",
                 "--out", str(files / "tq.csv")]) == 0
    t = pd.read_csv(files / "tq.csv")
    np.testing.assert_allclose(t["torque_norm"], [1 / 3, 1, 1])
    np.testing.assert_allclose(t["wall_travel"], [0, 0.1, 0.2])


def test_errors_are_one_clear_line(files, capsys):
    assert main(["fabric", str(files / "c.txt"), "--columns", "pos,id", "--r-in", "1", "--r-out", "2"]) == 2
    err = capsys.readouterr().err
    assert "c.txt" in err and "timestep 0" in err and "Traceback" not in err
    assert main(["rings", str(files / "p.bin"), "--r-in", "1", "--r-out", "2"]) == 2
    assert "give columns" in capsys.readouterr().err
    assert main(["rings", str(files / "nope*.txt"), "--r-in", "1", "--r-out", "2"]) == 2


def test_run_dir_takes_geometry_from_meta(files, tmp_path):
    root = tmp_path / "run"
    (root / "dump").mkdir(parents=True)
    for name in ("p.0.txt", "p.1.txt"):
        (root / "dump" / name).write_bytes((files / name).read_bytes())
    geom = {"center": [0.5, 0.5], "r_in": 0.9, "r_out": 2.1, "r_mobile_lo": 1.0, "r_mobile_hi": 2.0,
            "z_bottom": 0.0, "fill_height": 0.1, "z_top": 1.0}
    make_run(root, particles=["dump/p.0.txt", "dump/p.1.txt"], particle_columns=COLS, geometry=geom)
    out = tmp_path / "r.csv"
    assert main(["rings", "--run", str(root), "--n-rings", "3", "--out", str(out)]) == 0
    np.testing.assert_allclose(pd.read_csv(out)["omega"], [3, 2, 1, 3, 2, 1], rtol=1e-12)
    assert list((root / "analysis" / "tables").glob("rings-*.npz"))
    (root / "DONE").unlink()
    assert main(["rings", "--run", str(root), "--out", str(out)]) == 2


def test_run_dir_for_every_command(files, tmp_path):
    root = tmp_path / "run2"
    (root / "dump").mkdir(parents=True)
    for name in ("p.0.txt", "p.1.txt", "c.txt"):
        (root / "dump" / name).write_bytes((files / name).read_bytes())
    (root / "torque.txt").write_bytes((files / "t.txt").read_bytes())
    geom = {"center": [0.5, 0.5], "r_in": 0.9, "r_out": 2.1, "r_mobile_lo": 1.0, "r_mobile_hi": 2.0,
            "z_bottom": 0.0, "fill_height": 0.1, "z_top": 1.0}
    phases = [{"name": "reverse", "kind": "shear", "drive": 1, "step_start": 0, "step_end": 100,
               "theta_start": -1.0, "theta_end": 0.0}]
    make_run(root, particles=["dump/p.0.txt", "dump/p.1.txt"], particle_columns=COLS, contacts=["dump/c.txt"],
             keywords=["pos", "id", "force"], torque=["torque.txt"], geometry=geom, phases=phases, omega=2.0,
             r_drive_offset=0.05)
    for cmd, extra in (("fabric", ["--n-rings", "3"]), ("stress", ["--n-rings", "3"]),
                       ("torque", ["--steady", "10,20"]), ("displacement", ["--n-rings", "3", "--phase", "reverse"])):
        out = tmp_path / f"{cmd}.csv"
        assert main([cmd, "--run", str(root), "--out", str(out), *extra]) == 0, cmd
        assert len(pd.read_csv(out)) > 0
    np.testing.assert_allclose(pd.read_csv(tmp_path / "fabric.csv")["F_rr"], 1, rtol=1e-12)
    d = pd.read_csv(tmp_path / "displacement.csv")
    np.testing.assert_allclose(d[d["step"] == 10]["theta_wall"], 0.1)     # 1 rad over 100 steps, from step 0
    t = pd.read_csv(tmp_path / "torque.csv")
    # omega and the drive radius (glued-layer centres, not the smooth wall at r_in = 0.9) from meta.json
    np.testing.assert_allclose(t["wall_travel"], 2.0 * 0.95 * t["time"])
    s = pd.read_csv(tmp_path / "stress.csv")
    np.testing.assert_allclose(s["volume"], np.tile(np.pi * np.diff(np.linspace(1, 2, 4) ** 2) * 0.1, 2))


@pytest.mark.parametrize("value, why", [("10", "at least 50"), ("many", "not an integer")])
def test_pipeline_refuses_too_few_bootstrap_draws(value, why, capsys):
    with pytest.raises(SystemExit) as exc:                      # argparse: before any DEM run or analysis
        main(["pipeline", "smoke", "--n-boot", value])
    assert exc.value.code == 2 and why in capsys.readouterr().err
