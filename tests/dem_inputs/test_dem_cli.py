"""The command line ``python -m dem_inputs`` (no LIGGGHTS needed)."""
from __future__ import annotations

import subprocess
import sys

from dem_inputs.__main__ import main


def test_list_names_sets_and_scenes(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "set default: default_1mm (x3 replicas)" in out and "scene smoke:" in out


def test_deck_writes_a_file(tmp_path):
    f = tmp_path / "in.couette"
    assert main(["deck", "smoke", "-o", str(f)]) == 0
    text = f.read_text()
    assert text.startswith("# LIGGGHTS deck for the Couette scene 'smoke'") and "PROTOCOL_DONE" in text


def test_unknown_name_is_a_clear_error(capsys):
    assert main(["run", "no_such_scene", "--runs", "/nonexistent"]) == 2
    err = capsys.readouterr().err
    assert "'no_such_scene' is neither a scene set" in err and "default" in err


def test_bad_scene_file_error_names_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text((__import__("dem_inputs.scene", fromlist=["x"]).SCENES_DIR / "smoke.toml").read_text()
                   .replace("gap = 0.010", "gap = -0.010"))
    assert main(["deck", str(bad)]) == 2
    assert "geometry.gap = -0.01 must be > 0" in capsys.readouterr().err


def test_module_entry_point_runs():
    r = subprocess.run([sys.executable, "-m", "dem_inputs", "list"], capture_output=True, text=True, check=False)
    assert r.returncode == 0 and "scene default_1mm" in r.stdout
