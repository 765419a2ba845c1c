"""Resuming a killed run with the servo lid on (dem_inputs.resume, dem_inputs.lid.resume_lines): the pure deck
transformation, and on real LIGGGHTS the smoke_lid run killed (SIGKILL) inside the lid phase and after it,
resumed, and compared with an uninterrupted run: lid.txt whole (every row once), the lid's force and height
continuous across the restart (no second descent), gravity off, the servo check passing at the end.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from kill_run import kill_between

from dem_inputs import ensure_run, load_scene, plan, render
from dem_inputs.lid import read_lid
from dem_inputs.resume import ResumeError, lid_engaged, lid_z_at, resume_deck

REPO = Path(__file__).resolve().parents[2]
TEST_RUNS = REPO / "runs" / "test"
QUIET = {"progress": lambda s: None}
RUNNER = """
import sys
sys.path.insert(0, {repo!r})
from dem_inputs import ensure_run
ensure_run("smoke_lid", sys.argv[1], ranks=1, progress=lambda s: None)
"""


def _phase(p, name):
    return next(ph for ph in p["phases"] if ph["name"] == name)


def test_lid_phases_write_restarts_when_the_scene_asks():
    """smoke_lid sets run.restarts_with_lid: restarts inside and after the lid phase (default_1mm_lid, whose
    deck is frozen, does not: tests/dem_inputs/test_lid.py)."""
    sc = load_scene("smoke_lid")
    p = plan(sc)
    tail = render(sc, p).split("# Phase 3/", 1)[1]
    assert "write_restart   restart/couette.4275.restart" in tail and "run             4275 upto" in tail
    assert p["lid"]["restarts"]


def test_resume_deck_declares_the_lid_again_after_its_phase():
    sc = load_scene("smoke_lid")
    p = plan(sc)
    deck = render(sc, p)
    comp, prep = _phase(p, "compress"), _phase(p, "prepare")
    assert not lid_engaged(p, comp["step_start"]) and lid_engaged(p, comp["step_start"] + 1)
    with pytest.raises(ResumeError, match=r"servo lid is on at the restart step 9975: give its height"):
        resume_deck(deck, p, 9975)
    for step in (4275, 9975, prep["step_end"]):          # inside the lid phase, inside a shear, at a phase end
        r = resume_deck(deck, p, step, lid_z=0.0056)
        lines = r.splitlines()
        assert sum(ln.startswith("fix             lid ") for ln in lines) == 1, step
        fix = next(ln for ln in lines if ln.startswith("fix             lid "))
        assert " move 0 0 0.0056 com 0 0 0.0056 " in fix
        assert sum(ln.startswith("fix             lid_wall ") for ln in lines) == 1
        out = next(ln for ln in lines if ln.startswith("fix             lid_out "))
        assert " append lid.txt " in out and out.endswith("title none")
        assert lines.index("unfix           grav") > lines.index(next(ln for ln in lines if "gravity" in ln))
        # the lid is not laid again above the grains; lid.stl (needed by LIGGGHTS) is not rewritten
        assert not any("zlid" in ln or (ln.startswith("print") and "lid.stl" in ln) for ln in lines), step
        # declared before the first run of the resumed deck
        assert lines.index(fix) < next(k for k, ln in enumerate(lines) if ln.startswith("run "))
    # restarted exactly where the lid phase begins: its own block lays the lid, as in the first run
    r = resume_deck(deck, p, comp["step_start"])
    assert "variable        zlid equal bound(mobile,zmax)" in r and "Servo lid, resumed" not in r


def test_lid_height_at_a_restart(tmp_path):
    f = tmp_path / "lid.txt"
    f.write_text("# step time fz z\n57 0.1 0.0 0.0100\n114 0.2 0.01 0.0090\n171 0.3 0.03 0.0080\n")
    assert lid_z_at(f, 114) == 0.009 and lid_z_at(f, 150) == 0.009        # a phase end between two rows
    with pytest.raises(ResumeError, match=r"lid.txt: no row up to the restart step 10"):
        lid_z_at(f, 10)


# --- real LIGGGHTS -----------------------------------------------------------------------------------------

def _kill_between(root: Path, lo: int, hi: int) -> int:
    """Start the runner on smoke_lid, SIGKILL it and everything in its run directory once its log is past
    step lo (and before hi)."""
    return kill_between(RUNNER.format(repo=str(REPO)), root, "smoke_lid", lo, hi)


@pytest.fixture(scope="module")
def reference():
    return ensure_run("smoke_lid", TEST_RUNS, ranks=1, **QUIET)


@pytest.mark.parametrize("where", ["compress", "reverse"])
def test_killed_lid_run_resumes_with_the_lid_where_it_was(tmp_path, reference, where):
    """Killed inside the lid phase ('compress', the lid coming down / settling on the bed) or after it (the
    'reverse' shear phase): resumed from the last complete restart, lid.txt holds every row of the
    uninterrupted run once; right after the restart the lid's height agrees with the uninterrupted run to
    1e-6 relative (measured 1.5e-7 on the bed; while it comes down, one step of lid motion) and its force to
    1e-3 (measured 2e-5: the mesh node velocities are not in the restart file); the lid does not come down
    again; the servo check passes."""
    p = plan(load_scene("smoke_lid"))
    ph, every = _phase(p, where), p["restart_every"]
    lo = (ph["step_start"] // every + 2) * every + p["thermo_every"]     # past a periodic restart in the phase
    _kill_between(tmp_path, lo, ph["step_end"])
    run_dir = ensure_run("smoke_lid", tmp_path, ranks=1, **QUIET)
    assert run_dir.name == reference.name
    meta = json.loads((run_dir / "meta.json").read_text())
    (res,) = meta["resumed"]
    r = res["from_step"]
    assert ph["step_start"] < r < ph["step_end"] and r % every == 0
    assert meta["status"] == "done" and meta["servo"]["holds"] and not meta["servo"]["failed"]
    a, b = np.array(read_lid(reference / "lid.txt")), np.array(read_lid(run_dir / "lid.txt"))
    assert np.array_equal(a[:, 0], b[:, 0])                             # every row once, none lost or doubled
    before = a[:, 0] <= r
    assert np.array_equal(a[before], b[before])
    soon = (a[:, 0] > r) & (a[:, 0] <= r + 5 * p["dumps"]["lid"]["every"])
    assert soon.sum() == 5
    # the lid's height: to 1e-6 relative, plus one step of the servo's fastest motion (measured while the lid
    # comes down at vel_max: the resumed lid 7.0e-7 m = vel_max dt behind, the first step's move is lost)
    assert np.allclose(a[soon, 3], b[soon, 3], rtol=1e-6, atol=1.01 * p["lid"]["vel_max"] * p["dt"])
    # its force: to 1e-3, or 1 % of P A where the lid makes its first contacts (one step late: measured 1.8e-3)
    assert np.allclose(a[soon, 2], b[soon, 2], rtol=1e-3, atol=0.01 * p["lid"]["target_force"])
    # no second descent: over the next row the lid moves less than vel_max allows (a re-laid lid starts a gap
    # above the grains and would fall at vel_max)
    z_r, z_next = b[before][-1, 3], b[soon][0, 3]
    assert abs(z_next - z_r) <= p["lid"]["vel_max"] * p["dumps"]["lid"]["every"] * p["dt"] * 1.01
    # the particle dump (with the wall-force columns, the lid's declared again before it) frame for frame
    from compare.io.series import open_particles
    cols = p["dumps"]["particles"]["columns"]
    pa = open_particles(str(reference / p["dumps"]["particles"]["files"][0]), columns=cols)
    pb = open_particles(str(run_dir / p["dumps"]["particles"]["files"][0]), columns=cols)
    assert list(pa.steps) == list(pb.steps) and cols[-1] == "f_lid_z"
    last = int(pb.steps[-1])
    assert -pb.at_step(last)["f_lid_z"].sum() == pytest.approx(b[b[:, 0] == last][0, 2], rel=1e-6)
    deck = (run_dir / "in.resume").read_text()
    assert deck.index("unfix           grav") < deck.index("\nrun ")        # gravity off before the first run
