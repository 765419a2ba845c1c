"""check/timestep/gran limits that can fire (scene section [timestep_check]): from the scene's own timestep,
capped by the largest fractions the suite accepts; on real LIGGGHTS a too-large timestep warns and fails the run."""
from __future__ import annotations

import json
import tomllib

import pytest

from dem_inputs import RunError, ensure_run, plan, render
from dem_inputs.scene import SCENES_DIR, SceneError, validate

QUIET = {"progress": lambda s: None}


def _smoke(fraction: float | None = None, check: dict | None = None, travel: float = 0.2) -> dict:
    raw = tomllib.loads((SCENES_DIR / "smoke.toml").read_text())
    raw["timestep_check"] = check if check is not None else {}
    if fraction is not None:
        raw["numerics"]["timestep_rayleigh_fraction"] = fraction
    for ph in raw["phases"]:
        ph["travel_d"] = min(ph["travel_d"], travel)
    return validate(raw, "smoke_ts", "smoke.toml (with [timestep_check], in the test)")


def _limits(sc):
    line = next(ln for ln in render(sc).splitlines() if "check/timestep/gran" in ln)
    return float(line.split()[5]), float(line.split()[6])


def test_limits_follow_the_scene_timestep_and_are_capped():
    sc = _smoke()
    p = plan(sc)
    f_r, f_h = _limits(sc)
    assert f_r == pytest.approx(0.18 * 1.02)
    assert f_h == pytest.approx(p["dt"] / p["hertz_time"] * 3 ** 0.2) and f_h < 0.15
    # too large a timestep: the Rayleigh limit stays at the accepted maximum, so LIGGGHTS warns
    assert _limits(_smoke(0.3))[0] == pytest.approx(0.2 * 1.02)
    assert _limits(_smoke(0.5))[1] == pytest.approx(0.15)


def test_bad_timestep_check_key_is_named():
    with pytest.raises(SceneError, match=r"timestep_check.hertz_speed_factor = 0.5 must be > 1"):
        _smoke(check={"hertz_speed_factor": 0.5})


def test_a_sound_timestep_does_not_warn(tmp_path):
    run = ensure_run(_smoke(), tmp_path, ranks=1, **QUIET)
    assert json.loads((run / "meta.json").read_text())["checks"]["timestep_warnings"] == 0


def test_a_too_large_timestep_warns_and_fails_the_run(tmp_path):
    """0.3 of the Rayleigh time (above the accepted 0.2): measured 18 warnings in this short protocol."""
    with pytest.raises(RunError, match=r"timestep warnings .*30.0+ % of rayleigh time"):
        ensure_run(_smoke(0.3), tmp_path, ranks=1, **QUIET)


def test_the_hertz_limit_fires_on_a_real_run(tmp_path):
    """The Hertz column fires too: the smoke fill's fall reaches 0.074 of the Hertz time (measured, thermo
    f_ts_check[2]); a limit of 0.05 must warn and fail the run."""
    sc = _smoke(check={"hertz_max": 0.05})
    assert _limits(sc)[1] == pytest.approx(0.05)
    with pytest.raises(RunError, match=r"timestep warnings .*% of hertz time"):
        ensure_run(sc, tmp_path, ranks=1, **QUIET)
