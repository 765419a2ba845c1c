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
    ({}, r"stops.ke_threshold: missing"),
    ({"ke_threshold": -1.0}, r"stops.ke_threshold = -1.0 must be > 0"),
    ({"ke_threshold": 1e-12, "chunk_d": 0.5}, r"stops.chunk_d = 0.5 is longer than the shortest stop"),
    ({"ke_threshold": 1e-12, "chunks": 3}, r"unknown key stops.chunks"),
])
def test_bad_stops_keys_are_named(stops, match):
    with pytest.raises(SceneError, match=match):
        _smoke(stops)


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
