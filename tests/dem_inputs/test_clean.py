"""clean-dumps: a finished run loses its dumps and restarts, keeps what the report needs, and is redone on demand."""
import json
from pathlib import Path

import pytest

from dem_inputs.__main__ import main
from dem_inputs.clean import MARKER, clean_dumps, dumps_removed, set_run_dirs
from dem_inputs.meta import is_finished, meta_hash


def fake_run(root: Path, name: str, finished: bool = True) -> Path:
    run = root / name / f"{name}-0123456789ab"
    for rel, size in (("dump/particles.bin", 1000), ("dump/contacts.txt", 500), ("restart/couette.10.restart", 300),
                      ("analysis/tables/rings-x.npz", 40), ("torque.txt", 20), ("log.liggghts", 10)):
        (run / rel).parent.mkdir(parents=True, exist_ok=True)
        (run / rel).write_bytes(b"x" * size)
    meta = {"status": "done" if finished else "running", "scene": {"name": name}}
    (run / "meta.json").write_text(json.dumps(meta))
    if finished:
        (run / "DONE").write_text(meta_hash(meta))
    return run


def test_clean_removes_dumps_and_restarts_and_keeps_the_rest(tmp_path):
    run = fake_run(tmp_path, "smoke")
    assert clean_dumps(run) == 1800
    assert not list((run / "dump").rglob("*.*")) and not list((run / "restart").rglob("*.*"))
    for kept in ("analysis/tables/rings-x.npz", "torque.txt", "log.liggghts", "meta.json", "DONE"):
        assert (run / kept).exists(), kept
    assert is_finished(run) and dumps_removed(run)
    assert json.loads((run / MARKER).read_text())["bytes"] == 1800


def test_an_unfinished_run_keeps_its_dumps(tmp_path):
    run = fake_run(tmp_path, "smoke", finished=False)
    with pytest.raises(ValueError, match="not a finished run"):
        clean_dumps(run)
    assert (run / "dump/particles.bin").exists()
    assert set_run_dirs(["smoke"], tmp_path) == []


def test_the_command_cleans_a_sets_finished_runs(tmp_path, capsys):
    runs = [fake_run(tmp_path, f"smoke_r{k}") for k in (1, 2)]
    assert main(["clean-dumps", "smoke", "--replicas", "2", "--runs", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "2 finished runs of smoke" in out and "MB freed" in out
    assert all(dumps_removed(r) and not (r / "dump/particles.bin").exists() for r in runs)


def test_a_run_whose_dumps_were_removed_is_run_again(tmp_path, monkeypatch):
    """The runner does not reuse an emptied run: it moves it aside (tables kept there) and runs the scene."""
    from dem_inputs import load_scene, plan, render, runner

    sc = load_scene("smoke")
    p = plan(sc)
    run = fake_run(tmp_path, "smoke")
    clean_dumps(run)
    launched = []
    monkeypatch.setattr(runner, "_launch", lambda *a, **k: launched.append(a[1]) or a[1])
    said = []
    out = runner._ensure_locked(sc, "smoke", run, "h", p, render(sc, p), None, "v", "exe", "", 1, said.append, None)
    assert launched == [run] and out == run
    assert any("were removed" in s for s in said)
    assert (run.with_name(run.name + ".unfinished-1") / "analysis/tables/rings-x.npz").exists()
