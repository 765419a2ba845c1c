"""The rate twins (issue 18): default_1mm_v2 and default_1mm_v05 are the default cell with the wall twice and half
as fast, every other phase kept in seconds and the servo kept as it is, so that each twin asks one question:
does the answer move with the shear rate?"""
from __future__ import annotations

import pytest

from dem_inputs import load_scene, plan
from dem_inputs.scene import load_sets

NOT_SHEAR = ("fill", "settle", "stop")
TWINS = {"default_1mm_v2": 2.0, "default_1mm_v05": 0.5}      # wall speed over the default's
STEP_RATIO = {"default_1mm_v2": 0.587, "default_1mm_v05": 1.826}


@pytest.mark.parametrize("name", sorted(TWINS))
def test_the_rate_twin_differs_from_the_default_in_the_wall_speed_alone(name):
    a, b, f = load_scene("default_1mm"), load_scene(name), TWINS[name]
    assert b["numerics"]["wall_speed"] == pytest.approx(f * a["numerics"]["wall_speed"])
    assert {k: v for k, v in a["numerics"].items() if k != "wall_speed"} == \
        {k: v for k, v in b["numerics"].items() if k != "wall_speed"}
    for sec in ("geometry", "grains", "walls", "seeds", "outputs", "run", "timestep_check"):
        assert a[sec] == b[sec], sec
    assert b["scene"]["convergence_of"] == "default_1mm"
    assert b["confinement"] == {**a["confinement"], "vel_max": a["numerics"]["wall_speed"]}
    assert b["stops"] == {**a["stops"], "chunk_d": pytest.approx(f * a["stops"]["chunk_d"])}
    assert [(p["name"], p["kind"], p.get("drive")) for p in a["phases"]] == \
        [(p["name"], p["kind"], p.get("drive")) for p in b["phases"]]


@pytest.mark.parametrize("name", sorted(TWINS))
def test_the_rate_twin_keeps_every_other_phase_in_seconds_and_scales_the_shear(name):
    a, b, f = plan(load_scene("default_1mm")), plan(load_scene(name)), TWINS[name]
    assert a["dt"] == b["dt"]
    for pa, pb in zip(a["phases"], b["phases"], strict=True):
        if pa["kind"] in NOT_SHEAR:
            assert pb["steps"] == pa["steps"], pa["name"]
        else:
            assert abs(f * pb["steps"] - pa["steps"]) <= 1, pa["name"]
            assert pb["wall_travel_d"] == pytest.approx(pa["wall_travel_d"], rel=1e-4), pa["name"]
    assert b["stops"]["chunk"] == a["stops"]["chunk"]
    for key in ("vel_max", "kp", "ki", "kd", "target_force"):       # the same servo
        assert b["lid"][key] == a["lid"][key], key
    assert b["total_steps"] / a["total_steps"] == pytest.approx(STEP_RATIO[name], abs=0.001)


def test_rate_set():
    assert load_sets()["rate"] == ["default_1mm", "default_1mm_v2", "default_1mm_v05"]
