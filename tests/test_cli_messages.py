"""What a newcomer sees at the command line: help that lists every command, and the suite's errors as one line
naming the file or key, exit status 2, no traceback (the commands run as a user runs them, in a subprocess)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def run(*args, cwd=REPO):
    env = {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def errors_of(proc) -> list[str]:
    assert "Traceback" not in proc.stderr, proc.stderr
    return [ln for ln in proc.stderr.splitlines() if ln.startswith("error")]


def test_compare_help_lists_every_command_with_what_it_does():
    from compare.__main__ import COMMANDS
    proc = run("-m", "compare", "--help")
    assert proc.returncode == 0
    lines = {ln.split()[0]: ln for ln in proc.stdout.splitlines() if ln.startswith("  ")}
    assert set(lines) == set(COMMANDS)
    assert all(len(ln.split()) >= 4 for ln in lines.values()), lines      # a name and a sentence


def test_an_unknown_scene_is_one_line_that_lists_the_choices(tmp_path):
    proc = run("-m", "compare", "pipeline", "no_such_scene", "--runs", str(tmp_path))
    assert proc.returncode == 2
    (err,) = errors_of(proc)
    assert "no_such_scene" in err and "default" in err and "smoke" in err


def test_a_missing_dump_is_one_line_naming_it(tmp_path):
    proc = run("-m", "compare", "rings", str(tmp_path / "nope.txt"), "--r-in", "1", "--r-out", "2")
    assert proc.returncode == 2
    (err,) = errors_of(proc)
    assert "nope.txt" in err


def test_a_malformed_scene_file_names_the_file_and_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    import re
    text = (REPO / "dem_inputs/scenes/smoke.toml").read_text()
    bad.write_text(re.sub(r"^friction = .*$", "friction = -1", text, count=1, flags=re.M))
    for proc in (run("-m", "compare", "pipeline", str(bad), "--runs", str(tmp_path)),
                 run("-m", "dem_inputs", "deck", str(bad))):
        assert proc.returncode == 2
        errs = errors_of(proc)
        assert len(errs) == 1 and "bad.toml" in errs[0] and "friction" in errs[0], proc.stderr


def test_dem_inputs_errors_exit_2():
    proc = run("-m", "dem_inputs", "run", "no_such_scene", "--runs", "/nonexistent")
    assert proc.returncode == 2 and len(errors_of(proc)) == 1


def test_the_report_folder_is_named_by_the_scene_not_the_path(tmp_path, monkeypatch):
    import dem_inputs
    from compare import pipeline

    seen = {}
    monkeypatch.setattr(dem_inputs, "ensure_runs", lambda *a, **k: [])
    monkeypatch.setattr(pipeline, "build_report", lambda runs, name, out_dir, **k: seen.setdefault("out", out_dir))
    for arg in ("smoke", "dem_inputs/scenes/smoke.toml", str(REPO / "dem_inputs/scenes/smoke.toml")):
        seen.clear()
        pipeline.run_pipeline(arg, runs_root=tmp_path)
        assert seen["out"] == tmp_path / "report" / "smoke", arg


def test_every_analysis_stage_says_when_it_starts_and_how_long_it_took():
    from compare.pipeline import Timer

    said = []
    timer = Timer(said.append)
    with timer("fit", "smoke_r1"):
        pass
    with timer("figures"):
        pass
    assert said[0] == "[pipeline] fit (smoke_r1) ..." and said[1].startswith("[pipeline] fit (smoke_r1): ")
    assert said[1].endswith(" s") and said[2] == "[pipeline] figures ..." and len(said) == 4
    assert set(timer.stages) == {"fit", "figures"}
    quiet = Timer()
    with quiet("fit"):
        pass
    assert quiet.say is None
