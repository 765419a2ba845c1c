"""Scene validation and deck writing (no LIGGGHTS needed)."""
from __future__ import annotations

import copy
import itertools
import tomllib

import numpy as np
import pytest

from dem_inputs import SceneError, list_scenes, load_scene, load_sets, plan, render, write_deck
from dem_inputs.scene import SCENES_DIR, scene_hash, set_replicas, validate


def _raw(name="smoke"):
    return tomllib.loads((SCENES_DIR / f"{name}.toml").read_text())


def _err(raw, match):
    with pytest.raises(SceneError, match=match):
        validate(raw, "x", "x.toml")


def test_every_shipped_scene_validates_and_renders():
    for name in list_scenes():
        deck = write_deck(name)
        n_phases = len(load_scene(name)["phases"])
        assert "PROTOCOL_DONE" in deck and deck.count("print           \"PHASE_BEGIN") == n_phases


def test_sets_name_existing_scenes():
    sets = load_sets()
    assert sets["smoke"] == ["smoke"]
    assert sets["default"] == ["default_1mm"] and set_replicas("default") >= 3
    for names in sets.values():
        for n in names:
            assert n in list_scenes()


def test_gravity_convergence_set_halves_dt_and_stiffens_with_the_default_replica_count():
    assert set_replicas("gravity_convergence") == set_replicas("gravity") == set_replicas("default")
    base = load_scene("gravity_1mm")
    dt2, stiff = load_scene("gravity_1mm_dt2"), load_scene("gravity_1mm_stiff")
    assert dt2["scene"]["convergence_of"] == stiff["scene"]["convergence_of"] == "gravity_1mm"
    assert dt2["numerics"]["timestep_rayleigh_fraction"] == base["numerics"]["timestep_rayleigh_fraction"] / 2
    assert stiff["grains"]["youngs_modulus"] == pytest.approx(10 * base["grains"]["youngs_modulus"])
    for tw in (dt2, stiff):   # nothing else differs: same cell, grains (but E), seeds, protocol
        for sec in ("geometry", "walls", "seeds", "phases", "outputs"):
            assert tw[sec] == base[sec], sec


def test_default_cell_is_the_ladders_kappa_1e3_rung_with_lighter_outputs_and_checks_that_fire():
    """The default's physics is lid_k1e3's (the ladder's rung that carries its convergence evidence): only the
    rest test of the stops, the contact dump's pos column and the timestep check's limits differ."""
    a, b = load_scene("default_1mm"), load_scene("lid_k1e3")
    assert a["confinement"]["mode"] == "lid" and a["confinement"]["pressure"] == 100.0
    for sec in ("geometry", "grains", "walls", "numerics", "seeds", "phases", "confinement", "run"):
        assert a[sec] == b[sec], sec
    assert {k: v for k, v in a["outputs"].items() if k != "contacts_pos"} == \
        {k: v for k, v in b["outputs"].items() if k != "contacts_pos"}
    assert a["outputs"]["contacts_pos"] is False and a.get("timestep_check") is not None
    assert a["stops"]["measure"] == "skeleton" and a["stops"]["ke_fraction"] == 0.1 and not b.get("stops")
    assert "convergence_of" not in a["scene"] or not a["scene"]["convergence_of"]
    g = a["grains"]
    kappa = (g["youngs_modulus"] / ((1 - g["poisson"] ** 2) * a["confinement"]["pressure"])) ** (2 / 3)
    assert kappa == pytest.approx(1e3, rel=1e-6)


def test_default_cell_has_the_paper_shape_and_a_torque_free_bottom():
    sc = load_scene("default_1mm")
    g, d = sc["geometry"], sc["grains"]["d_mean"]
    assert (g["r_in"] + g["gap"]) / g["r_in"] == pytest.approx(146 / 102, abs=0.005)
    assert g["r_in"] >= 20 * d and g["gap"] - 2 * d >= 8 * d
    assert sc["walls"]["bottom_friction"] == 0 and sc["walls"]["model"] == "random_glued_grains"
    deck = render(sc)
    # the friction matrix gives the bottom material (type 4) and the lid (type 5) zero friction against every type
    line = next(ln for ln in deck.splitlines() if "coefficientFriction" in ln).split("peratomtypepair")[1].split()
    n = int(line[0])
    fr = np.array([float(v) for v in line[1:]]).reshape(n, n)
    assert n == 5 and sc["confinement"]["mode"] == "lid"
    assert not fr[3:].any() and not fr[:, 3:].any() and np.all(fr[:3, :3] == sc["grains"]["friction"])


# The set `sizes` (the lid cells at equal kappa and inertial number): tests/dem_inputs/test_size_study.py.


def test_large_scenes_have_paper_geometry():
    for n in load_sets()["large"]:
        g = load_scene(n)["geometry"]
        assert g["r_in"] == pytest.approx(0.102) and g["gap"] == pytest.approx(0.044)


def test_unknown_key_is_named():
    raw = _raw()
    raw["grains"]["frcition"] = 0.4
    _err(raw, r"x.toml: unknown key grains.frcition")


def test_unknown_section_is_named():
    raw = _raw()
    raw["grainz"] = {}
    _err(raw, r"unknown section or key 'grainz'")


def test_missing_key_is_named():
    raw = _raw()
    del raw["geometry"]["gap"]
    _err(raw, r"x.toml: missing key geometry.gap")


def test_negative_gap_is_named():
    raw = _raw()
    raw["geometry"]["gap"] = -0.01
    _err(raw, r"geometry.gap = -0.01 must be > 0")


def test_fill_above_box_is_named():
    raw = _raw()
    raw["geometry"]["fill_height"] = raw["geometry"]["height"] * 1.5
    _err(raw, r"geometry.fill_height = .* is above the box")


def test_wrong_type_is_named():
    raw = _raw()
    raw["numerics"]["wall_speed"] = "fast"
    _err(raw, r"numerics.wall_speed = 'fast': expected float")


def test_phase_errors_are_named():
    raw = _raw()
    raw["phases"][2]["drive"] = 0
    _err(raw, r"phases\[2\].drive must be -1 or \+1")
    raw = _raw()
    raw["phases"][3]["drive"] = 1
    _err(raw, r"phases\[3\].drive must be 0 for a stop phase")
    raw = _raw()
    raw["phases"][1]["speed"] = 2
    _err(raw, r"unknown key phases\[1\].speed")


def test_seed_must_be_prime():
    raw = _raw()
    raw["seeds"] = {"insert": 20000}
    _err(raw, r"seeds.insert = 20000 must be a prime > 10000")


def test_load_scene_names_the_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[geometry\n")
    with pytest.raises(SceneError, match=r"bad.toml: not valid TOML"):
        load_scene(p)


def test_hash_depends_on_inputs_ranks_and_version():
    s = load_scene("smoke")
    h = scene_hash(s, 1, "v")
    assert h == scene_hash(copy.deepcopy(s), 1, "v")
    assert h != scene_hash(s, 2, "v") and h != scene_hash(s, 1, "w")
    s2 = copy.deepcopy(s)
    s2["grains"]["friction"] = 0.5
    assert scene_hash(s2, 1, "v") != h


def test_torque_only_scene_dumps_no_contacts_and_no_particles():
    s = load_scene("smoke")
    s["outputs"].update(particles=False, contacts=False, vtk=False, torque=True)
    deck = render(s)
    assert "dump " not in deck.replace("dump_modify", "") and "dump_modify" not in deck
    assert "pair/gran/local pos" not in deck          # only the delta-only compute of the overlap check
    assert "fix             torque_out" in deck
    assert set(plan(s)["dumps"]) == {"torque"}


def test_contacts_carry_only_the_needed_columns():
    s = load_scene("smoke")
    deck = render(s)
    assert "compute         contacts all pair/gran/local pos id force delta" in deck
    assert "c_contacts[13]" in deck and "c_contacts[14]" not in deck
    assert plan(s)["dumps"]["particles"]["files"][0].endswith(".bin")


def test_phase_plan_is_contiguous_and_theta_follows_drive():
    p = plan(load_scene("smoke"))
    ph = p["phases"]
    for a, b in itertools.pairwise(ph):
        assert a["step_end"] == b["step_start"] and a["theta_end"] == b["theta_start"]
    for x in ph:
        expect = x["drive"] * p["drive"]["omega"] * x["steps"] * p["dt"]
        assert x["theta_end"] - x["theta_start"] == pytest.approx(expect)
        if x["kind"] == "shear":   # wall travel at r_drive equals the scene's travel in d (to one step)
            travel = abs(x["theta_end"] - x["theta_start"]) * p["drive"]["r_drive"] / p["d_mean"]
            assert travel == pytest.approx(x["wall_travel_d"], rel=1e-3)


def test_stop_phases_hold_the_wall_cleanly():
    deck = render(load_scene("smoke"))
    stop = deck.split("Phase 4/9 'stop1'")[1].split("run ")[0]
    assert "move linear 0 0 0" in stop and "omegaz 0" in stop and "velocity        inner set 0 0 0" in stop
