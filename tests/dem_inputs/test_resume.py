"""Resuming a killed run (dem_inputs.resume) — real LIGGGHTS on the smoke scene, and the pure parts on
synthetic files whose truth is known exactly.

The LIGGGHTS test kills the runner and its LIGGGHTS (SIGKILL, as a node failure or a Slurm time limit
does) in the middle of the 'reverse' shear phase, starts the same run again and compares it with an
uninterrupted run of the same scene: the same frame steps, columns and grain ids in every dump and the torque
file; frames before the restart byte-identical; from it on the same values (rows re-ordered: read_restart
sorts atoms anew). What LIGGGHTS guarantees: the restart file holds the full double-precision state; the
deck puts a run boundary at every restart step so the uninterrupted run does the same setup there as the
resumed one (dem_inputs.resume docstring).
"""
from __future__ import annotations

import json
import struct
import tomllib
from pathlib import Path

import numpy as np
import pytest
from kill_run import kill_between

from dem_inputs import resume
from dem_inputs.deck import plan, render
from dem_inputs.scene import load_scene, scene_path, validate

REPO = Path(__file__).resolve().parents[2]
RESTART_EVERY_D = 0.5


def smoke_variant(restart_every_d: float = RESTART_EVERY_D) -> dict:
    raw = tomllib.loads(scene_path("smoke").read_text())
    raw.setdefault("run", {})["restart_every_d"] = restart_every_d
    return validate(raw, "smoke_restart", "smoke with periodic restarts (test variant)")


# -- pure parts ---------------------------------------------------------------------------------------------

def test_deck_writes_a_restart_and_marker_after_every_phase_but_the_last():
    sc = smoke_variant()
    p = plan(sc)
    deck = render(sc, p)
    for ph in p["phases"][:-1]:
        assert f"write_restart   restart/couette.{ph['step_end']}.restart" in deck
        assert f"touch restart/couette.{ph['step_end']}.restart.done" in deck
    assert f"couette.{p['phases'][-1]['step_end']}.restart" not in deck
    assert p["restart_every"] % p["dumps"]["torque"]["every"] == 0
    rev = next(ph for ph in p["phases"] if ph["name"] == "reverse")
    inside = range((rev["step_start"] // p["restart_every"] + 1) * p["restart_every"], rev["step_end"],
                   p["restart_every"])
    assert len(inside) >= 2
    for s in inside:      # the phase runs in pieces ending on the periodic restart steps
        assert f"run             {s} upto\nwrite_restart   restart/couette.{s}.restart\n" in deck
    assert f"run             {rev['step_end']} upto\nprint           \"PHASE_END reverse\"" in deck


def test_resume_deck_reads_the_restart_and_runs_the_phase_up_to_its_end():
    sc = smoke_variant()
    p = plan(sc)
    rev = next(ph for ph in p["phases"] if ph["name"] == "reverse")
    step = (rev["step_start"] // p["restart_every"] + 1) * p["restart_every"]
    text = resume.resume_deck(render(sc, p), p, step)
    assert f"read_restart    restart/couette.{step}.restart" in text
    before_protocol = text.split("# Protocol")[0]
    commands = [ln.split()[0] for ln in before_protocol.splitlines() if ln.strip() and not ln.startswith("#")]
    assert not set(commands) & resume.CELL_BUILDING, set(commands) & resume.CELL_BUILDING
    assert "read_restart" in commands and "region" in commands     # the insertion regions stay (harmless)
    assert not any(ln.startswith("fix             ins ") for ln in text.splitlines())   # no second insertion
    assert f"run             {rev['step_end']} upto" in text
    assert f"run             {step} upto" not in text and f"run             {step + p['restart_every']} upto" in text
    assert "PHASE_BEGIN prepare" not in text and "PHASE_BEGIN reverse" in text and "PHASE_BEGIN forward" in text
    assert "dump/particles.part.bin" in text and "dump/contacts.part.txt" in text
    assert "append torque.txt" in text and text.startswith("log             log.liggghts append")
    assert "fix             drive " not in text and "fix             drive_r inner move rotate" in text


def test_phase_of_and_rewritten_frames():
    p = plan(smoke_variant())
    ph = p["phases"]
    assert resume.phase_of(p, ph[2]["step_start"]) == 2
    assert resume.phase_of(p, ph[2]["step_end"]) == 3          # a phase end continues with the next phase
    with pytest.raises(resume.ResumeError, match="not inside the protocol"):
        resume.phase_of(p, p["total_steps"])
    every = ph[6]["every"]["particles"]
    multiple = (ph[6]["step_start"] // every + 1) * every          # LIGGGHTS dumps on multiples of the step
    assert resume.rewritten_at(p, multiple, "particles")
    assert not resume.rewritten_at(p, multiple + 1, "particles")
    assert not resume.rewritten_at(p, ph[0]["step_end"] - 1, "particles")      # no dumps during the fill


def _bin_frame(step: int, rows: np.ndarray, nchunk: int = 2) -> bytes:
    head = struct.pack("<qqi6i6dii", step, len(rows), 0, 1, 1, 1, 1, 1, 1, -1, 1, -1, 1, -1, 1, rows.shape[1],
                       nchunk)
    parts = np.array_split(rows, nchunk)
    return head + b"".join(struct.pack("<i", c.size) + c.astype("<f8").tobytes() for c in parts)


def test_binary_frames_and_cut(tmp_path):
    f = tmp_path / "particles.bin"
    frames = [_bin_frame(s, np.full((5, 3), float(s))) for s in (100, 200, 300)]
    f.write_bytes(b"".join(frames) + frames[0][:37])            # a frame cut by the kill at the end
    got = resume.binary_frames(f)
    assert [s for _, s in got] == [100, 200, 300]
    assert got[1][0] == len(frames[0])
    assert resume._cut(f, got, 200, keep_equal=True) == 2
    assert f.read_bytes() == frames[0] + frames[1]
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"ITEM: TIMESTEP\n100\n" * 10)
    with pytest.raises(resume.ResumeError, match="bad.bin: byte 0: not a LIGGGHTS binary dump"):
        resume.binary_frames(bad)


def test_text_frames_cut_and_torque_cut(tmp_path):
    f = tmp_path / "contacts.txt"
    block = "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ENTRIES\n1\nITEM: ENTRIES c_1\n{}.5\n"
    f.write_text("".join(block.format(s, s) for s in (10, 20, 30)) + "ITEM: TIMESTEP\n4")
    fr = resume.text_frames(f)
    assert [s for _, s in fr] == [10, 20, 30, 4]      # the kill cut "40" to "4": cut below it anyway
    resume._cut(f, fr[:3], 20, keep_equal=False)
    assert f.read_text() == block.format(10, 10)
    t = tmp_path / "torque.txt"
    t.write_text("# step time theta torque\n57 1 0 0.1\n114 2 0 0.2\n171 3 0 0.3\n22")
    assert resume.cut_torque(t, 114) == 2
    assert t.read_text() == "# step time theta torque\n57 1 0 0.1\n114 2 0 0.2\n"


def test_complete_restarts_and_prune(tmp_path):
    d = tmp_path / "restart"
    d.mkdir()
    for s in (100, 200, 300, 400):
        (d / f"couette.{s}.restart").write_bytes(b"x" * 10)
    for s in (100, 200, 300):
        (d / f"couette.{s}.restart.done").touch()
    # 400 has no marker: incomplete (killed while it was written)
    assert resume.last_complete(tmp_path) == 300
    (d / "couette.300.restart").write_bytes(b"")
    assert resume.last_complete(tmp_path) == 200                  # an empty file is never complete
    (d / "couette.300.restart").write_bytes(b"x")
    assert resume.prune(tmp_path) == [100]                        # keep the newest two complete: 200, 300
    assert resume.restart_steps(tmp_path) == [200, 300, 400]      # the newer incomplete one is left alone


# -- real LIGGGHTS ------------------------------------------------------------------------------------------

RUNNER = """
import sys, tomllib
sys.path.insert(0, {repo!r})
from dem_inputs.runner import ensure_run
from dem_inputs.scene import load_scene, scene_path, validate
raw = tomllib.loads(scene_path("smoke").read_text())
raw.setdefault("run", {{}})["restart_every_d"] = {every!r}
print(ensure_run(validate(raw, "smoke_restart", "test"), sys.argv[1], ranks=1, progress=lambda s: None))
"""


def _kill_mid_phase(root: Path, lo: int, hi: int, every: float = RESTART_EVERY_D) -> int:
    """Start the runner, SIGKILL it and its LIGGGHTS once the log is between steps lo and hi."""
    return kill_between(RUNNER.format(repo=str(REPO), every=every), root, "smoke_restart", lo, hi)


def _canonical_pairs(a: np.ndarray) -> np.ndarray:
    """Contact rows with id1 < id2 (after a re-sort LIGGGHTS may list a pair the other way round: the
    positions swap and the force on atom 1 from atom 2 changes sign)."""
    a = a.copy()
    flip = a[:, 6] > a[:, 7]
    a[flip] = np.column_stack([a[flip][:, 3:6], a[flip][:, 0:3], a[flip][:, 7], a[flip][:, 6], a[flip][:, 8],
                               -a[flip][:, 9:12], a[flip][:, 12]])
    return a


def _sorted_rows(a: np.ndarray) -> np.ndarray:
    return a[np.lexsort(a.T[::-1])]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    from dem_inputs.runner import ensure_run
    return ensure_run(smoke_variant(), tmp_path_factory.mktemp("ref"), ranks=1, progress=lambda s: None)


def test_killed_smoke_run_resumes_and_matches_an_uninterrupted_run(tmp_path, reference):
    from compare.io.fix_print import read_fix_print
    from compare.io.series import open_contacts, open_particles
    from dem_inputs.runner import ensure_run, is_finished

    p = plan(smoke_variant())
    rev = next(ph for ph in p["phases"] if ph["name"] == "reverse")
    every = p["restart_every"]
    first_periodic = (rev["step_start"] // every + 1) * every
    second = first_periodic + every
    assert second < rev["step_end"]
    killed = _kill_mid_phase(tmp_path, second + p["thermo_every"], rev["step_end"])
    run_dir = next(tmp_path.glob("smoke_restart/*/"))
    assert not is_finished(run_dir)
    assert run_dir.name == reference.name                        # same inputs, same run directory
    # The newest restart as a kill during its writing leaves it: cut short and without its marker.
    newest = run_dir / f"restart/couette.{second}.restart"
    assert Path(str(newest) + ".done").exists()
    Path(str(newest) + ".done").unlink()
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])

    said: list[str] = []
    out = ensure_run(smoke_variant(), tmp_path, ranks=1, progress=said.append)
    assert out == run_dir and is_finished(run_dir)
    meta = json.loads((run_dir / "meta.json").read_text())
    (res,) = meta["resumed"]
    r = res["from_step"]
    assert r == first_periodic and r < killed                    # mid-shear: the restart before the cut one
    # Progress counts from the restart, not from where the killed run's log had got to, and says so.
    lines = [s for s in said if " step " in s and "ETA" in s]
    assert lines, said
    steps = [int(s.split(" step ")[1].split("/")[0]) for s in lines]
    assert min(steps) >= r and steps[0] < killed and all(f"resumed at step {r}" in s for s in lines), lines
    assert not list(run_dir.glob("dump/*.part.*"))
    assert len(resume.restart_steps(run_dir)) <= 2

    for kind, opener in (("particles", open_particles), ("contacts", open_contacts)):
        cols = p["dumps"][kind]["columns"]
        a = opener(str(reference / p["dumps"][kind]["files"][0]), columns=cols)
        b = opener(str(run_dir / p["dumps"][kind]["files"][0]), columns=cols)
        assert list(a.steps) == list(b.steps), kind              # no frame lost or doubled
        assert list(a.columns) == list(b.columns)
        for k in range(len(a)):
            fa, fb = a[k], b[k]
            if kind == "particles" or fa.step <= r:   # contacts made and broken drift apart with the round-off
                assert fa.data.shape == fb.data.shape, (kind, fa.step)
            if fa.step < r:
                assert np.array_equal(fa.data, fb.data), (kind, fa.step)        # before the restart: the same bytes
            elif fa.step == r:
                # the restart's own state: the same values, rows in another order (read_restart re-sorts atoms)
                canon = _canonical_pairs if kind == "contacts" else (lambda x: x)
                assert np.array_equal(_sorted_rows(canon(fa.data)), _sorted_rows(canon(fb.data))), (kind, fa.step)
        if kind == "particles":
            # Next frame: equal to round-off (the force sums are added in another order after the re-sort);
            # measured 1e-12 m after 855 steps, growing tenfold per ~850 steps (a chaotic flow).
            s = int(a.steps[a.steps > r][0])
            fa, fb = a.at_step(s), b.at_step(s)
            ia, ib = np.argsort(fa["id"]), np.argsort(fb["id"])
            assert np.array_equal(fa["id"][ia], fb["id"][ib])
            dx = max(np.abs(fa[c][ia] - fb[c][ib]).max() for c in ("x", "y", "z"))
            assert dx < 1e-9 * p["d_mean"], (s, dx)
    ta, tb = read_fix_print(reference / "torque.txt"), read_fix_print(run_dir / "torque.txt")
    assert list(ta.columns) == list(tb.columns) and list(ta["step"]) == list(tb["step"])
    before = (ta["step"] <= r).to_numpy()
    assert np.array_equal(ta["torque"][before].to_numpy(), tb["torque"][before].to_numpy())
    # the next 300 steps: equal to round-off (measured 1e-13 relative)
    soon = ((ta["step"] > r) & (ta["step"] <= r + 300)).to_numpy()
    assert soon.sum() >= 5
    assert np.allclose(ta["torque"][soon], tb["torque"][soon], rtol=1e-9, atol=0)
    assert np.array_equal(ta["theta"], tb["theta"])           # set by the protocol, not by the dynamics
    # the log is appended: the killed run's lines stay, the resumed run's follow
    log = (run_dir / "log.liggghts").read_text()
    begins = [ln for ln in log.splitlines() if ln.startswith("PHASE_BEGIN reverse")]
    assert len(begins) == 2 and log.splitlines()[-1] == "PROTOCOL_DONE"
    assert meta["phases"][6]["name"] == "reverse" and meta["phases"][6]["wall_time_s"] > 0


def test_resumed_from_a_phase_end_restart_the_run_is_bit_identical(tmp_path):
    """Without periodic restarts a kill inside 'reverse' resumes from the end of 'stop2': every frame and
    torque row to the end of the protocol is the same as the uninterrupted run's (same rank count)."""
    from compare.io.fix_print import read_fix_print
    from compare.io.series import open_particles
    from dem_inputs.runner import ensure_run

    sc = smoke_variant(0.0)
    p = plan(sc)
    ref = ensure_run(sc, tmp_path / "ref", ranks=1, progress=lambda s: None)
    rev = next(ph for ph in p["phases"] if ph["name"] == "reverse")
    _kill_mid_phase(tmp_path / "k", rev["step_start"] + 2 * p["thermo_every"], rev["step_end"], every=0.0)
    run_dir = ensure_run(sc, tmp_path / "k", ranks=1, progress=lambda s: None)
    (res,) = json.loads((run_dir / "meta.json").read_text())["resumed"]
    assert res["from_step"] == rev["step_start"]
    ta, tb = read_fix_print(ref / "torque.txt"), read_fix_print(run_dir / "torque.txt")
    assert ta.equals(tb)
    cols = p["dumps"]["particles"]["columns"]
    a = open_particles(str(ref / "dump/particles.bin"), columns=cols)
    b = open_particles(str(run_dir / "dump/particles.bin"), columns=cols)
    assert list(a.steps) == list(b.steps)
    last = len(a) - 1
    fa, fb = a[last], b[last]
    assert np.array_equal(_sorted_rows(fa.data), _sorted_rows(fb.data))   # the last frame, 7000 steps on


def test_long_phases_write_restarts_by_default():
    """A run killed in the default's 12 d preparation loses at most 0.5 d of wall travel, not the whole phase."""
    p = plan(load_scene("default_1mm"))
    prep = next(ph for ph in p["phases"] if ph["name"] == "prepare")
    deck = render(load_scene("default_1mm"), p)
    inside = [s for s in range(prep["step_start"] + 1, prep["step_end"]) if f"couette.{s}.restart" in deck]
    assert p["restart_every"] > 0 and len(inside) >= 23
    gaps = np.diff([prep["step_start"], *inside, prep["step_end"]])
    assert gaps.max() <= p["restart_every"]
