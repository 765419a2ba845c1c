"""Replicas (seeds from the replica index, collisions, run directories) and random rough walls.

The pure parts on shipped and hand-made scenes; the last tests run the smoke scene with 2 replicas in real
LIGGGHTS (cached under runs/test/ like the smoke_run fixture).
"""
from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from dem_inputs import SceneError, ensure_runs, is_finished, load_scene, plan, render
from dem_inputs.deck import glued_layer, random_layer
from dem_inputs.runner import plan_runs
from dem_inputs.scene import (SCENES_DIR, _prime, _set_entry, all_seeds, check_replica_count, check_replica_seeds,
                              expand_replicas, primes_after, replica_scene, replica_seeds, validate)

TEST_RUNS = Path(__file__).resolve().parents[2] / "runs" / "test"


def _raw(name="smoke"):
    return tomllib.loads((SCENES_DIR / f"{name}.toml").read_text())


def test_replica_one_keeps_the_scene_seeds_and_the_others_are_distinct_primes():
    sc = load_scene("default_1mm")
    reps = expand_replicas(sc, 5)
    assert reps[0]["seeds"] == sc["seeds"]
    seen = [v for r in reps for v in all_seeds(r).values()]
    assert len(seen) == len(set(seen)) and all(_prime(v) for v in seen)
    # reproducible from the scene and the index alone
    assert replica_seeds(sc["seeds"], 4) == reps[3]["seeds"]
    assert [r["name"] for r in reps] == [f"default_1mm_r{k}" for k in range(1, 6)]
    assert [r["replica"]["index"] for r in reps] == [1, 2, 3, 4, 5]
    # replicas differ in nothing but name, seeds and the replica table
    strip = [{k: v for k, v in r.items() if k not in ("name", "seeds", "replica")} for r in reps]
    assert all(s == strip[0] for s in strip)


def test_colliding_seeds_between_replicas_name_the_scene_and_key():
    raw = _raw()
    raw["seeds"] = {"insert": 10007, "distribution": primes_after(10007, 32)[-1], "templates": 49979687,
                    "walls": 67867979}
    sc = validate(raw, "clash", "clash.toml")          # distinct within one run: valid
    with pytest.raises(SceneError, match=r"seed \d+ collides: clash_r1: seeds.distribution and clash_r2: "
                                         r"seeds.insert|clash_r2: seeds.insert and clash_r1: seeds.distribution"):
        expand_replicas(sc, 2)
    check_replica_seeds(expand_replicas(load_scene("smoke"), 3))   # the shipped seeds are far apart


@pytest.mark.parametrize("bad", [0, -2, 2.5, "3", True])
def test_bad_replica_count_is_a_clear_error(bad):
    with pytest.raises(SceneError, match=r"sets.toml: default.replicas = .* must be an integer >= 1"):
        _set_entry(Path("sets.toml"), "default", {"scenes": ["default_1mm"], "replicas": bad})
    with pytest.raises(SceneError, match="must be an integer >= 1"):
        check_replica_count(bad, "x")


def test_bad_set_entries_are_named():
    with pytest.raises(SceneError, match=r"unknown key default.replica "):
        _set_entry(Path("sets.toml"), "default", {"scenes": ["a"], "replica": 3})
    with pytest.raises(SceneError, match=r"default.scenes must be a non-empty list"):
        _set_entry(Path("sets.toml"), "default", {"replicas": 3})


def test_replica_index_out_of_range():
    with pytest.raises(SceneError, match=r"smoke: replica index 3 must be an integer in 1..2"):
        replica_scene(load_scene("smoke"), 3, 2)


@pytest.mark.parametrize("key,value", [("model", "lattice_jitter"), ("bottom", "periodic")])
def test_wall_and_bottom_options_not_implemented_are_named(key, value):
    raw = _raw()
    raw.setdefault("walls", {})[key] = value
    with pytest.raises(SceneError, match=rf"x.toml: walls.{key} = '{value}' is not implemented \(implemented: "):
        validate(raw, "x", "x.toml")


def test_default_set_plans_three_replicas_with_distinct_hashes_and_twins_paired():
    _, scenes = plan_runs("default")
    assert [s["name"] for s in scenes] == ["default_1mm_r1", "default_1mm_r2", "default_1mm_r3"]
    _, scenes = plan_runs("gravity")
    _, conv = plan_runs("gravity_convergence")
    twins = [s for s in conv if s["scene"]["convergence_of"]]
    assert len(twins) == 6
    assert {s["scene"]["convergence_of"] for s in twins} == {"gravity_1mm_r1", "gravity_1mm_r2", "gravity_1mm_r3"}
    for tw in twins:                      # the twin of replica k has replica k's seeds
        k = tw["replica"]["index"]
        assert tw["seeds"] == scenes[k - 1]["seeds"] and tw["scene"]["convergence_of"].endswith(f"_r{k}")
    # --replicas overrides the set; a plain scene has no replica table
    _, one = plan_runs("smoke")
    assert "replica" not in one[0] and len(plan_runs("smoke", replicas=2)[1]) == 2


def _surface_distances(layer):
    s = np.asarray(layer["phi"]) * layer["r"]
    z = np.asarray(layer["z"])
    circ = 2 * math.pi * layer["r"]
    ds = np.abs(s[:, None] - s[None, :])
    ds = np.minimum(ds, circ - ds)
    dist = np.hypot(ds, z[:, None] - z[None, :])
    np.fill_diagonal(dist, np.inf)
    return dist


def test_random_layer_keeps_the_coverage_the_spacing_and_leaves_no_hole():
    d, r = 0.001, 0.0150
    lat = glued_layer(r, d, 0.004, 0.0)
    z_top = (lat["n_rows"] - 1) * lat["dz"]
    lay = random_layer(r, d, z_top, 0.0, lat["n"], 15485863, 0.7 * d, 0.8 * d)
    assert lat["n"] <= lay["n"] <= 1.05 * lat["n"]
    dist = _surface_distances(lay)
    dep = dist[: lay["n_deposit"], : lay["n_deposit"]]
    assert dep.min() >= 0.7 * d * (1 - 1e-9)              # the deposit respects the minimum distance
    assert lay["largest_hole"] <= 0.8 * d
    # no lattice: the heights are spread, not on a few rows
    assert len(np.unique(np.round(np.asarray(lay["z"]) / d, 3))) > lay["n"] / 2
    assert min(lay["z"]) == 0.0 and max(lay["z"]) <= z_top
    again = random_layer(r, d, z_top, 0.0, lat["n"], 15485863, 0.7 * d, 0.8 * d)
    other = random_layer(r, d, z_top, 0.0, lat["n"], 15485867, 0.7 * d, 0.8 * d)
    assert again["phi"] == lay["phi"] and other["phi"] != lay["phi"]


def test_random_wall_deck_places_every_grain_and_the_two_walls_differ():
    sc = load_scene("smoke")
    p = plan(sc)
    deck = render(sc, p)
    n = p["inner_layer"]["n"] + p["outer_layer"]["n"]
    assert deck.count("create_atoms    2 single") == p["inner_layer"]["n"]
    assert deck.count("create_atoms    2 single") + deck.count("create_atoms    3 single") == n
    zi, zo = (p[k]["z"][p[k]["n_phi_bottom"]:p[k]["n_phi_bottom"] + 10] for k in ("inner_layer", "outer_layer"))
    assert len(zi) == 10 and zi != zo              # the two walls draw from distinct random streams
    # a replica's walls come from its own seed
    q = plan(replica_scene(sc, 2, 2))
    assert q["inner_layer"]["phi"] != p["inner_layer"]["phi"]


# --- real LIGGGHTS: the smoke scene with 2 replicas -------------------------------------------------------------

# the smoke_replicas fixture is in tests/conftest.py (the analysis tests pool the same two runs)

def test_two_replicas_are_two_finished_runs_that_differ_only_in_seeds(smoke_replicas):
    a, b = smoke_replicas
    assert a != b and is_finished(a) and is_finished(b)
    ma, mb = (json.loads((p / "meta.json").read_text()) for p in (a, b))
    assert [ma["scene"]["replica"], mb["scene"]["replica"]] == [1, 2]
    assert ma["scene"]["base"] == mb["scene"]["base"] == "smoke"
    assert "replicas" not in ma["scene"]     # the set's count is no property of a run (it may grow)
    assert ma["scene"]["name"] == "smoke_r1" and a.parent.name == "smoke_r1"
    assert set(ma["seeds"].values()).isdisjoint(mb["seeds"].values())
    assert ma["walls"]["model"] == "random_glued_grains"
    assert [p["step_end"] for p in ma["phases"]] == [p["step_end"] for p in mb["phases"]]   # same protocol
    # different realisations: the torque series are not the same numbers
    ta, tb = (np.loadtxt(p / "torque.txt") for p in (a, b))
    assert ta.shape == tb.shape and not np.allclose(ta[:, 3], tb[:, 3])
    assert "replica 2 of the scene below" in (b / "scene.toml").read_text()


def test_replicas_are_reused_when_finished(smoke_replicas):
    again = ensure_runs("smoke", TEST_RUNS, ranks=1, replicas=2, progress=lambda s: None)
    assert again == smoke_replicas
    for p in again:
        assert not list(p.parent.glob(p.name + ".unfinished-*"))


def test_raising_the_replica_count_reuses_the_finished_runs(tmp_path):
    """A replica's run directory (its hash) depends on its scene and index only: the set's count may grow."""
    from dem_inputs.runner import run_dir_for

    base = load_scene("smoke")

    def dirs(count):
        return [run_dir_for(sc, tmp_path, 1, "3.8.0", render(sc))[0] for sc in expand_replicas(base, count)]

    three, five = dirs(3), dirs(5)
    assert five[:3] == three and len(set(five)) == 5
    # the index does join the hash
    assert len({d.name.rsplit("-", 1)[1] for d in five}) == 5
