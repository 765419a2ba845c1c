"""The stiffness ladder (issue 18): twins of default_1mm_lid at kappa 1e3, 3e3, 1e4 (and dt/2 at 1e3) that
differ from it only in Young's modulus, the servo gain of the rule (dem_inputs.lid.servo_kp), the wall forces
and restarts with the lid on; the rule itself and the refusal of a gain at which the lid oscillates."""
from __future__ import annotations

import math
import tomllib

import pytest

from dem_inputs import load_scene, plan
from dem_inputs.lid import SERVO_GAIN, kappa_of, servo_gain, servo_kp, youngs_for_kappa
from dem_inputs.scene import SCENES_DIR, SceneError, load_sets, validate

LADDER = {"lid_k1e3": 1e3, "lid_k3e3": 3e3, "lid_k1e4": 1e4, "lid_k1e3_dt2": 1e3}


def _but(section: dict, key: str) -> dict:
    """The scene section without one key (the one a twin changes)."""
    return {k: v for k, v in section.items() if k != key}


@pytest.mark.parametrize("name", sorted(LADDER))
def test_ladder_scene_is_the_lid_cell_at_another_stiffness(name):
    a, b = load_scene("default_1mm_lid"), load_scene(name)
    gr = b["grains"]
    assert kappa_of(b["confinement"]["pressure"], gr["youngs_modulus"], gr["poisson"]) == pytest.approx(
        LADDER[name], rel=1e-9)
    assert gr["youngs_modulus"] == pytest.approx(youngs_for_kappa(LADDER[name], 100.0, 0.3), rel=1e-9)
    for sec in ("geometry", "walls", "seeds", "phases"):
        assert a[sec] == b[sec], sec
    assert _but(a["grains"], "youngs_modulus") == _but(gr, "youngs_modulus")
    dt2 = name.endswith("_dt2")
    assert b["numerics"]["timestep_rayleigh_fraction"] == (0.1 if dt2 else a["numerics"]["timestep_rayleigh_fraction"])
    assert _but(a["numerics"], "timestep_rayleigh_fraction") == _but(b["numerics"], "timestep_rayleigh_fraction")
    assert _but(a["confinement"], "kp") == _but(b["confinement"], "kp")
    assert b["outputs"] == a["outputs"]
    assert b["outputs"]["wall_forces"] and b["run"]["restarts_with_lid"]
    assert b["scene"]["convergence_of"] == ("lid_k1e3" if dt2 else "default_1mm_lid")
    # the servo gain of the rule (to the 3 digits the scene file gives)
    kp = servo_kp(b["numerics"]["wall_speed"], 100.0, gr["density"], LADDER[name])
    assert b["confinement"]["kp"] == pytest.approx(float(f"{kp:.3g}"))
    p = plan(b)
    assert p["lid"]["restarts"] and p["wall_forces"] == ["plate", "lid"]


def test_stiffness_set():
    assert load_sets()["stiffness"] == ["default_1mm_lid", "lid_k1e3", "lid_k3e3", "lid_k1e4", "lid_k1e3_dt2"]
    raw = tomllib.loads((SCENES_DIR / "sets.toml").read_text())
    assert raw["stiffness"]["replicas"] == 3


def test_the_servo_rule_keeps_the_gain_number_and_leaves_the_default_alone():
    # default_1mm_lid: wall speed 0.0025 m/s, rho 2500, P 100 Pa, kappa 390: G = 1.23, kp stays 5
    assert servo_gain(5.0, 0.0025, 100.0, 2500.0, 390.0) == pytest.approx(1.234, abs=1e-3)
    assert servo_kp(0.0025, 100.0, 2500.0, 390.0) == 5.0
    kp = servo_kp(0.0025, 100.0, 2500.0, 1e4)
    assert kp == pytest.approx(3.2) and servo_gain(kp, 0.0025, 100.0, 2500.0, 1e4) == pytest.approx(SERVO_GAIN)
    # the smoke twins measured: kappa 1e3 and 1e4 at P = 50 Pa, wall speed 0.008 m/s
    assert servo_kp(0.008, 50.0, 2500.0, 1e3) == pytest.approx(4.0 / (0.008 * math.sqrt(50000.0)))


def test_a_servo_gain_at_which_the_lid_oscillates_is_refused():
    raw = tomllib.loads((SCENES_DIR / "lid_k1e4.toml").read_text())
    raw["confinement"]["kp"] = 5.0                         # G = 6.25 at kappa 1e4
    with pytest.raises(SceneError, match=r"x.toml: confinement.kp = 5: at kappa = 1e\+04 the servo's gain .* = 6.25 "
                                         r"is above 6, where the lid oscillates .* gives kp = 3.2"):
        validate(raw, "x", "x.toml")


def test_the_default_stiffness_twin_differs_from_the_default_in_stiffness_alone():
    # default_1mm_k1e4: the ladder's top rung on the default's protocol (stops at rest, contact dumps without pos)
    a, b = load_scene("default_1mm"), load_scene("default_1mm_k1e4")
    gr = b["grains"]
    assert kappa_of(b["confinement"]["pressure"], gr["youngs_modulus"], gr["poisson"]) == pytest.approx(1e4, rel=1e-9)
    for sec in ("geometry", "walls", "seeds", "phases", "numerics", "outputs", "run", "stops", "timestep_check"):
        assert a[sec] == b[sec], sec
    assert _but(a["grains"], "youngs_modulus") == _but(gr, "youngs_modulus")
    assert _but(a["confinement"], "kp") == _but(b["confinement"], "kp")
    assert b["confinement"]["kp"] == pytest.approx(servo_kp(b["numerics"]["wall_speed"], 100.0, gr["density"], 1e4))
    assert b["scene"]["convergence_of"] == "default_1mm"
    pa, pb = plan(a), plan(b)
    assert pb["total_steps"] / pa["total_steps"] == pytest.approx(5.62, abs=0.01)
    assert pb["lid"]["kp"] == 3.2 and pb["lid"]["vel_max"] == pa["lid"]["vel_max"]
    assert load_sets()["kappa"] == ["default_1mm", "default_1mm_k1e4"]
