"""The size study (set `sizes`, issue 18): 1 mm grains in the default (lid) cell and in the cell doubled in metres,
2 mm grains in the doubled cell; equal kappa and inertial number at the wall, gap/d as intended, the 2 mm cell
the 1 mm one scaled (every dimensionless number equal), decks that render with timestep checks that can fire."""
from __future__ import annotations

import math

import pytest

from dem_inputs import load_scene, load_sets, plan, render
from dem_inputs.lid import kappa_of

SIZES = ("default_1mm", "size_1mm_x2", "size_2mm_x2")


@pytest.fixture(scope="module")
def plans():
    return {n: (load_scene(n), plan(load_scene(n))) for n in SIZES}


def _kappa(sc):
    return kappa_of(sc["confinement"]["pressure"], sc["grains"]["youngs_modulus"], sc["grains"]["poisson"])


def _inertial_wall(sc):
    """I = gamma_dot d / sqrt(P / rho) with gamma_dot = wall speed / d (the wall's band is a few d in any gap)."""
    return sc["numerics"]["wall_speed"] / math.sqrt(sc["confinement"]["pressure"] / sc["grains"]["density"])


def _mobile_gap_d(p):
    g = p["geometry"]
    return (g["r_mobile_hi"] - g["r_mobile_lo"]) / p["d_mean"]


def test_the_sizes_set_is_the_three_lid_cells():
    assert load_sets()["sizes"] == list(SIZES)


def test_equal_kappa_and_inertial_number_at_the_wall(plans):
    ref = plans["default_1mm"][0]
    for n, (sc, p) in plans.items():
        assert _kappa(sc) == pytest.approx(_kappa(ref)) == pytest.approx(1e3, rel=1e-6), n
        assert p["lid"]["kappa"] == pytest.approx(_kappa(ref)), n
        assert _inertial_wall(sc) == pytest.approx(_inertial_wall(ref)), n
        assert sc["confinement"]["mode"] == "lid" and sc["confinement"]["pressure"] == 100.0, n


def test_gap_over_d_is_what_the_study_asks(plans):
    (a, pa), (b, pb), (c, pc) = (plans[n] for n in SIZES)
    assert _mobile_gap_d(pa) == pytest.approx(8.1) and _mobile_gap_d(pb) == pytest.approx(18.2)
    assert _mobile_gap_d(pc) == pytest.approx(_mobile_gap_d(pa))
    # the doubled cell in metres: the same bed depth in d, about 4x the grains (the annulus 4.5x)
    assert b["geometry"]["r_in"] == 2 * a["geometry"]["r_in"] and b["geometry"]["gap"] == 2 * a["geometry"]["gap"]
    assert b["geometry"]["fill_height"] == a["geometry"]["fill_height"]
    assert 4.0 < pb["n_mobile_target"] / pa["n_mobile_target"] < 5.0


def test_the_2mm_cell_is_the_default_scaled(plans):
    """Every length x 2, g / 2, the same speed and stresses: the same run in units of d and d / v."""
    (a, pa), (c, pc) = plans["default_1mm"], plans["size_2mm_x2"]
    for k in ("r_in", "gap", "fill_height", "height"):
        assert c["geometry"][k] == pytest.approx(2 * a["geometry"][k]), k
    assert c["grains"]["d_mean"] == 2 * a["grains"]["d_mean"]
    assert c["numerics"]["gravity"] * c["grains"]["d_mean"] == pytest.approx(a["numerics"]["gravity"] *
                                                                             a["grains"]["d_mean"])
    assert pc["dt"] == pytest.approx(2 * pa["dt"])               # dt ~ the Rayleigh time ~ d
    assert pc["n_mobile_target"] == pa["n_mobile_target"] and pc["total_steps"] == pa["total_steps"]
    assert pc["inner_layer"]["n"] == pa["inner_layer"]["n"] and pc["outer_layer"]["n"] == pa["outer_layer"]["n"]
    assert [ph["steps"] for ph in pc["phases"]] == [ph["steps"] for ph in pa["phases"]]
    assert pc["lid"]["target_force"] == pytest.approx(4 * pa["lid"]["target_force"])   # P A, A ~ s^2
    # the rest of the scene is default_1mm's (grains, walls, outputs, protocol)
    for sec in ("walls", "outputs", "phases", "seeds", "timestep_check", "stops"):
        assert c.get(sec) == a.get(sec), sec
    assert {k: v for k, v in c["grains"].items() if k != "d_mean"} == \
        {k: v for k, v in a["grains"].items() if k != "d_mean"}


def test_decks_render_with_a_timestep_check_that_can_fire(plans):
    for n in SIZES:
        sc, p = plans[n]
        line = next(ln for ln in render(sc, p).splitlines() if "check/timestep/gran" in ln)
        f_r, f_h = float(line.split()[5]), float(line.split()[6])
        assert f_r == pytest.approx(1.02 * 0.2) and f_h < 0.15, n
        assert p["dt"] / p["rayleigh_time"] < f_r and p["dt"] / p["hertz_time"] < f_h, n
