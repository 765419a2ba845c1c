"""The DEM benchmark's shortened scenes (benchmarks/bench_dem.py): they validate and plan for the lid default and
the 4 g cell, with and without outputs, and a lid cell keeps its lid phase before the timed shear phases."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from dem_inputs import plan, render

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_dem  # noqa: E402


@pytest.mark.parametrize("name", ["default_1mm", "gravity_1mm"])
@pytest.mark.parametrize("outputs", [True, False])
def test_short_scenes_plan_with_the_lid_phase_where_the_cell_has_a_lid(name, outputs):
    sc = bench_dem.short_scene(name, outputs, ranks=1)
    p = plan(sc)
    names = [ph["name"] for ph in p["phases"]]
    lid = sc.get("confinement", {}).get("mode") == "lid"
    assert names == (["fill", "settle", "compress", "prepare", "reverse"] if lid else
                     ["fill", "settle", "prepare", "reverse"])
    deck = render(sc, p)
    assert ("mesh/surface/stress/servo" in deck) == lid
    assert ("dump " in deck) == outputs
