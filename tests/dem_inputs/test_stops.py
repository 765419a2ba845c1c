"""Stops that end at rest (scene section [stops], dem_inputs.stops): validation, the deck keeps the planned
step ranges, and on real LIGGGHTS a stop at rest is recorded and one that never gets there fails the run."""
from __future__ import annotations

import json
import tomllib

import pytest

from dem_inputs import RunError, ensure_run, plan, render
from dem_inputs.scene import SCENES_DIR, SceneError, validate

QUIET = {"progress": lambda s: None}


def _smoke(stops: dict, stop_travel: float | None = None, short: bool = False) -> dict:
    raw = tomllib.loads((SCENES_DIR / "smoke.toml").read_text())
    raw["stops"] = stops
    for ph in raw["phases"]:
        if short:
            ph["travel_d"] = 0.1
        if stop_travel and ph["kind"] == "stop":
            ph["travel_d"] = stop_travel
    return validate(raw, "smoke_rest", "smoke.toml (with [stops], in the test)")


@pytest.mark.parametrize("stops,match", [
    ({}, r"stops.ke_threshold or stops.ke_fraction: missing"),
    ({"ke_threshold": 1e-12, "ke_fraction": 0.1}, r"stops.ke_threshold or stops.ke_fraction: give only one"),
    ({"ke_fraction": 1.5}, r"stops.ke_fraction = 1.5 must be in \(0, 1\)"),
    ({"ke_fraction": 0.1, "measure": "median"}, r"stops.measure = 'median' must be one of \('mobile', 'skeleton'\)"),
    ({"ke_threshold": -1.0}, r"stops.ke_threshold = -1.0 must be > 0"),
    ({"ke_threshold": 1e-12, "chunk_d": 0.5}, r"stops.chunk_d = 0.5 is longer than the shortest stop"),
    ({"ke_threshold": 1e-12, "chunks": 3}, r"unknown key stops.chunks"),
])
def test_bad_stops_keys_are_named(stops, match):
    with pytest.raises(SceneError, match=match):
        _smoke(stops)


def test_a_fraction_needs_a_shear_phase_before_the_stop():
    raw = tomllib.loads((SCENES_DIR / "smoke.toml").read_text())
    k = next(i for i, ph in enumerate(raw["phases"]) if ph["kind"] == "shear")
    raw["phases"].insert(k, {"name": "stop0", "kind": "stop", "travel_d": 0.2})
    raw["stops"] = {"ke_fraction": 0.1}
    with pytest.raises(SceneError, match=r"stops.ke_fraction: stop 'stop0' has no shear phase before it"):
        validate(raw, "x", "x.toml")
    raw["stops"] = {"ke_threshold": 1e-12}
    validate(raw, "x", "x.toml")                       # an absolute threshold needs none


def test_stop_runs_in_chunks_to_its_planned_end():
    sc = _smoke({"ke_threshold": 1e-12, "chunk_d": 0.05})
    p, deck = plan(sc), render(sc)
    base = plan(validate(tomllib.loads((SCENES_DIR / "smoke.toml").read_text()), "smoke"))
    assert [(a["step_start"], a["step_end"]) for a in p["phases"]] == \
        [(b["step_start"], b["step_end"]) for b in base["phases"]]          # step ranges as without [stops]
    stop = next(ph for ph in p["phases"] if ph["kind"] == "stop")
    block = deck.split(f"PHASE_BEGIN {stop['name']}")[1].split("PHASE_END")[0]
    runs = [int(ln.split()[1]) for ln in block.splitlines() if ln.startswith("run ")]
    assert runs == sorted(runs) and runs[-1] == stop["step_end"] and runs[-2] == stop["step_end"]
    assert runs[0] - stop["step_start"] == p["stops"]["chunk"] == round(0.05 * p["steps_per_d"])
    assert block.count("jump SELF rest_stop1") == len(runs) - 1 and "label           rest_stop1" in block


def test_stops_at_rest_are_recorded():
    """smoke with 0.5 d stops (real LIGGGHTS, about 25 s): every stop falls below 3e-11 J per grain (0.2 d
    stops do not: measured 9.6e-12 J at the end of stop1 but 4.9e-11 J at the end of stop3)."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        run = ensure_run(_smoke({"ke_threshold": 3e-11}, stop_travel=0.5), tmp, ranks=1, **QUIET)
        meta = json.loads((run / "meta.json").read_text())
    stops = {s["phase"]: s for s in meta["stops"]}
    assert set(stops) == {"stop1", "stop2", "stop3"}
    for ph in meta["phases"]:
        if ph["kind"] == "stop":
            s = stops[ph["name"]]
            assert ph["step_start"] < s["rest_step"] <= s["end_step"] == ph["step_end"]
            assert s["ke_rest"] < 3e-11 and s["ke_end"] < 3e-11


def test_a_stop_that_never_comes_to_rest_fails_the_run(tmp_path):
    sc = _smoke({"ke_threshold": 1e-20, "chunk_d": 0.05}, short=True)
    with pytest.raises(RunError, match=r"scene smoke_rest: stop stop1 did not come to rest by its planned end "
                                       r".*stops.ke_threshold = 1e-20") as e:
        ensure_run(sc, tmp_path, ranks=1, **QUIET)
    assert not (e.value.run_dir / "DONE").exists()


def _smoke_lid(stops: dict) -> dict:
    """smoke_lid cut after stop1 with a 1 d prepare (real LIGGGHTS about 40 s): the lid comes down in compress,
    holds P in prepare (the servo check's window is 1 d), then the stop."""
    raw = tomllib.loads((SCENES_DIR / "smoke_lid.toml").read_text())
    k = next(i for i, ph in enumerate(raw["phases"]) if ph["kind"] == "stop")
    raw["phases"] = raw["phases"][:k + 1]
    raw["phases"][k - 1]["travel_d"] = 1.0
    raw["stops"] = stops
    return validate(raw, "smoke_lid_rest", "smoke_lid.toml (cut, with [stops], in the test)")


def test_the_skeleton_measure_is_a_thermo_column_and_the_reference_is_read_right_after_the_shear_run():
    sc = _smoke_lid({"measure": "skeleton", "ke_fraction": 0.3})
    p, lines = plan(sc), render(sc).splitlines()
    assert p["stops"]["measure"] == "skeleton" and p["stops"]["columns"][-1] == "n_skeleton"
    thermo = next(ln for ln in lines if ln.startswith("thermo_style"))
    assert thermo.split()[-2:] == ["v_ke_grain", "c_n_skeleton"]
    assert lines.index(thermo) > next(i for i, ln in enumerate(lines) if ln.startswith("variable        ke_grain"))
    shear = next(ph for ph in p["phases"] if ph["kind"] == "shear")
    last_run = max(i for i, ln in enumerate(lines) if ln.startswith("run ") and ln.split()[1] == str(shear["step_end"]))
    # nothing between the shear phase's last run and the reference (write_restart would make the computes stale)
    assert lines[last_run + 1].startswith("variable        ke_ref_stop1 equal ${ke_grain}")
    assert lines[last_run + 2] == "variable        ke_lim_stop1 equal 0.3*${ke_ref_stop1}"
    assert sum("${ke_grain} < ${ke_lim_stop1}" in ln for ln in lines) == len(range(0, 567, p["stops"]["chunk"]))
    assert not any("run             0" in ln for ln in lines)


def test_the_log_parser_reads_the_skeleton_columns_by_name():
    """LIGGGHTS prints thermo names cut to 8 characters (c_n_skeleton -> n_skelet): the parser takes the exact
    name first, then a cut one, never a shorter different column (KinEng is not ke_grain)."""
    from dem_inputs.log import parse_log
    text = ("PHASE_BEGIN stop1 kind=stop drive=0 steps=10 step_start=0 step_end=10\n"
            "    Step    Atoms         KinEng       overlap_       ke_grain       n_skelet \n"
            "       0     1185  1.0e-07  1.0e-5  1.05e-10  418\n      10     1185  2.0e-08  1.1e-5  6.1e-12  421\n"
            "Loop time of 0.1 on 1 procs for 10 steps with 1185 atoms\n")
    st = parse_log(text)
    assert st.thermo_column("v_ke_grain") == [(0, 1.05e-10), (10, 6.1e-12)]
    assert st.thermo_column("c_n_skeleton") == [(0, 418.0), (10, 421.0)]
    assert st.thermo_column("c_overlap_max")[1] == (10, 1.1e-5) and st.thermo_column("ke") == []


def test_a_skeleton_stop_at_rest_is_recorded_with_its_reference_and_resumes_with_it(tmp_path):
    """Measured on the whole smoke_lid: the skeleton's KE fell to 0.13 of the shear phase's within 0.06 d of
    stop1 and ended at 0.057 (the mobile mean at 0.11)."""
    run = ensure_run(_smoke_lid({"measure": "skeleton", "ke_fraction": 0.3}), tmp_path, ranks=1, **QUIET)
    meta = json.loads((run / "meta.json").read_text())
    (s,) = meta["stops"]
    ph = next(p for p in meta["phases"] if p["name"] == "stop1")
    assert s["measure"] == "skeleton" and s["ref_step"] == ph["step_start"]
    assert ph["step_start"] < s["rest_step"] <= s["end_step"] == ph["step_end"]
    assert s["ke_limit"] == pytest.approx(0.3 * s["ke_ref"]) and s["ke_rest"] < s["ke_limit"] > s["ke_end"] > 0
    assert 0 < s["n_end"] <= meta["grains"]["n_mobile"] and s["n_ref"] > 0
    rows = [ln.split() for ln in (run / "stops.txt").read_text().splitlines()]
    assert rows[0] == ["#", "phase", "event", "step", "ke_per_grain", "n_skeleton"]
    assert [r[:2] for r in rows[1:]] == [["stop1", "ref"], ["stop1", "rest"], ["stop1", "end"]]
    # Killed in the stop: the resume starts from the restart at the shear phase's end, where the deck read the
    # reference; the resumed deck takes it from stops.txt's ref row (the shear phase is not run again). With the
    # lid declared anew the resumed trajectory is not bit-identical (measured: 7e-5 relative in the rest row's KE,
    # the same rest step), so the rows match in events and steps and their energies closely.
    from dem_inputs.resume import restart_steps
    from dem_inputs.deck import restart_file
    (run / "DONE").unlink()
    meta["status"] = "running"                                  # as a killed run leaves it
    (run / "meta.json").write_text(json.dumps(meta))
    for st in restart_steps(run):
        if st > ph["step_start"]:
            for f in (run / restart_file(st), run / (restart_file(st) + ".done")):
                f.unlink()
    again = ensure_run(_smoke_lid({"measure": "skeleton", "ke_fraction": 0.3}), tmp_path, ranks=1, **QUIET)
    assert again == run and (run / "DONE").exists()
    resumed = (run / "in.resume").read_text()
    assert f"variable        ke_ref_stop1 equal {float(rows[1][3]):.17g}"[:40] in resumed
    assert json.loads((run / "meta.json").read_text())["resumed"][-1]["from_step"] == ph["step_start"]
    rows2 = [ln.split() for ln in (run / "stops.txt").read_text().splitlines()]
    assert rows2[:2] == rows[:2] and [r[:3] for r in rows2] == [r[:3] for r in rows]
    assert [float(r[3]) for r in rows2[2:]] == pytest.approx([float(r[3]) for r in rows[2:]], rel=0.02)


def test_a_fraction_never_reached_fails_the_run(tmp_path):
    sc = _smoke_lid({"measure": "skeleton", "ke_fraction": 1e-9})
    with pytest.raises(RunError, match=r"scene smoke_lid_rest: stop stop1 did not come to rest by its planned end "
                                       r".*stops.ke_fraction = 1e-09 x \S+ J at the end of the shear phase") as e:
        ensure_run(sc, tmp_path, ranks=1, **QUIET)
    assert not (e.value.run_dir / "DONE").exists()


def test_a_deck_resumed_at_a_stop_takes_its_reference_from_stops_txt(tmp_path):
    from dem_inputs.resume import ResumeError, resume_deck, stop_reference
    from dem_inputs.stops import cut_stops
    sc = _smoke_lid({"measure": "skeleton", "ke_fraction": 0.3})
    p, deck = plan(sc), render(sc)
    stop = next(ph for ph in p["phases"] if ph["kind"] == "stop")
    shear = next(ph for ph in p["phases"] if ph["kind"] == "shear")
    assert stop_reference(p, stop["step_start"]) == "stop1" and stop_reference(p, shear["step_start"]) is None
    text = resume_deck(deck, p, stop["step_start"], lid_z=0.01, stop_refs={"stop1": 1.25e-11})
    lines = text.splitlines()
    ref = lines.index("variable        ke_ref_stop1 equal 1.25e-11   # stops.txt's ref row (resumed after the shear)")
    assert lines[ref + 1] == "variable        ke_lim_stop1 equal 0.3*${ke_ref_stop1}"
    assert ref < next(i for i, ln in enumerate(lines) if ln.startswith("# Phase 5/"))
    assert "stop1 ref" not in text                               # the ref row is not written a second time
    # resumed inside the shear phase, the deck reads the reference itself as the uninterrupted run does
    mid = resume_deck(deck, p, shear["step_start"] + 10 * p["restart_every"] // 10, lid_z=0.01)
    assert "variable        ke_ref_stop1 equal ${ke_grain}" in mid
    with pytest.raises(ResumeError, match="stops.txt has no 'ref' row for stop stop1"):
        resume_deck(deck, p, stop["step_start"], lid_z=0.01, stop_refs={})
    f = tmp_path / "stops.txt"
    f.write_text("# phase event step ke_per_grain n_skeleton\nstop1 ref 100 1e-11 400\nstop1 rest 120 1e-12 401\n"
                 "stop1 end 150 9e-13 402\n")
    assert cut_stops(f, 100) == 1 and f.read_text().splitlines()[1:] == ["stop1 ref 100 1e-11 400"]


def test_a_mobile_measure_keeps_its_variable_in_a_resumed_deck():
    """The mobile measure's ke_grain is declared in the Protocol section: a resumed deck keeps it."""
    from dem_inputs.resume import resume_deck
    sc = _smoke({"ke_threshold": 3e-11})
    p, deck = plan(sc), render(sc)
    stop = next(ph for ph in p["phases"] if ph["kind"] == "stop")
    text = resume_deck(deck, p, stop["step_start"])
    assert "variable        ke_grain equal ke(mobile)/count(mobile)" in text
    assert "file stops.txt" not in text                          # the header is not written again (no truncation)
