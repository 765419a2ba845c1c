"""dem_inputs.layout: grains per rank over the annulus — exact geometry on synthetic cells, then LIGGGHTS'
own per-rank counts (the log's Nlocal line) on a real, short run at 4 ranks."""
from __future__ import annotations

import copy
import json
import math
import re
import tomllib

import numpy as np
import pytest

from dem_inputs import layout
from dem_inputs.deck import glued_layer, plan
from dem_inputs.scene import load_scene, scene_path, validate


def _cell(r_in=0.10, r_out=0.14, d=0.002, n_mobile=10000) -> dict:
    """A plan-like dict: the keys layout reads."""
    return {"geometry": {"r_out": r_out, "r_mobile_lo": r_in + d, "r_mobile_hi": r_out - d}, "d_mean": d,
            "d_max": 1.2 * d, "skin": 0.25 * d, "n_mobile_target": n_mobile,
            "inner_layer": glued_layer(r_in + d / 2, d, 0.01, 0.0),
            "outer_layer": glued_layer(r_out - d / 2, d, 0.01, 0.0)}


def test_ring_area_matches_the_analytic_area():
    big = 1.0
    assert layout.ring_rect_area(0.3, 0.5, -big, big, -big, big) == pytest.approx(math.pi * (0.25 - 0.09), rel=1e-5)
    # one quadrant holds a quarter; a strip through the centre: 2 * integral of the chord
    assert layout.ring_rect_area(0.3, 0.5, 0, big, 0, big) == pytest.approx(math.pi * 0.16 / 4, rel=1e-5)
    assert layout.ring_rect_area(0.3, 0.5, 0.6, big, -big, big) == 0.0


def test_counts_sum_to_all_grains_and_follow_the_symmetry():
    p = _cell()
    total = p["n_mobile_target"] + p["inner_layer"]["n"] + p["outer_layer"]["n"]
    lo, hi = layout.box_xy(p)
    for px, py in [(1, 1), (2, 2), (4, 4), (8, 2), (16, 1)]:
        c = layout.rank_counts(p, layout.uniform_cuts(lo, hi, px), layout.uniform_cuts(lo, hi, py))
        assert c.shape == (px, py) and c.sum() == pytest.approx(total, rel=1e-5)
    c = layout.layout(p, (2, 2))["counts"]
    assert np.ptp(c) / c.mean() < 0.01                  # four quadrants: balanced
    assert np.allclose(layout.layout(p, (8, 2))["counts"], layout.layout(p, (2, 8))["counts"].T, rtol=0.01)


def test_central_subdomains_inside_r_in_are_empty():
    # r_in large against the box: the central 2x2 of a 4x4 grid lie inside r_in (corner radius < r_in)
    p = _cell(r_in=0.12, r_out=0.14)
    lay = layout.layout(p, (4, 4))
    assert lay["idle_ranks"] == 4 and np.all(lay["counts"][1:3, 1:3] == 0)
    assert lay["imbalance"] > 1.3
    # idle ranks are not the whole story: on this thin ring the 8x2 strips' middle cells hold longer arcs,
    # so 4x4 still has the lightest busiest rank, and choose_grid keeps it
    loads = {g: layout.layout(p, g) for g in layout.grids(16)}
    best = layout.choose_grid(p, 16)
    assert best["max"] + best["ghosts_of_busiest"] == min(v["max"] + v["ghosts_of_busiest"] for v in loads.values())
    assert best["processors"] == [4, 4, 1]


def test_on_the_papers_cell_strips_beat_the_square_grid():
    p = plan(load_scene("large_1mm"))
    square, best = layout.layout(p, (4, 4)), layout.choose_grid(p, 16)
    assert best["processors"] == [8, 2, 1]
    assert best["imbalance"] < 0.85 * square["imbalance"]        # 1.28 against 1.62


def test_choose_grid_and_liggghts_default():
    assert layout.grids(8) == [(1, 8), (2, 4), (4, 2), (8, 1)]
    assert layout.liggghts_default_grid(4) == (2, 2) and layout.liggghts_default_grid(8) == (4, 2)
    assert layout.liggghts_default_grid(16) == (4, 4)
    assert layout.choose_grid(_cell(), 1)["processors"] == [1, 1, 1]
    with pytest.raises(ValueError, match="ranks = 0"):
        layout.choose_grid(_cell(), 0)
    with pytest.raises(ValueError, match="cuts must be increasing"):
        layout.rank_counts(_cell(), [0.0, 0.0, 1.0], [0.0, 1.0])


def test_balanced_cuts_equalise_the_slabs():
    p = _cell()
    cx, cy = layout.balanced_cuts(p, (4, 1))
    lo, hi = layout.box_xy(p)
    slabs = layout.rank_counts(p, cx, [lo, hi]).ravel()
    assert np.ptp(slabs) < 10                                  # equal up to a few whole glued grains
    assert np.allclose(cx, -cx[::-1], atol=1e-6)             # symmetric about the axis


def test_the_scene_layout_key_picks_the_grid_in_the_deck():
    raw = tomllib.loads(scene_path("large_2mm").read_text())
    raw["run"] = {"ranks": 16, "processors": [], "layout": "annulus"}
    p = plan(validate(copy.deepcopy(raw), "x"))
    assert p["processors"] == [8, 2, 1]
    raw["run"]["layout"] = "liggghts"
    assert plan(validate(raw, "x"))["processors"] is None       # deck writes processors * * 1
    with pytest.raises(Exception, match="run.layout"):
        raw["run"]["layout"] = "hilbert"
        validate(raw, "x")


NLOCAL = re.compile(r"^Nlocal:\s+(\S+) ave (\S+) max (\S+) min", re.M)


def test_prediction_against_liggghts_counts_at_4_ranks(tmp_path):
    """~11.5k grains of bottom_1mm inserted (fill: 30 steps), 4x1 strips, 4 ranks oversubscribed.

    (a) LIGGGHTS' own Nlocal max/min are the counts of the dumped positions cut where layout cuts
    (uniform over the deck's box): the cut model is right. (b) The predicted counts (uniform bed) agree with
    them within 2 % (measured 0.3 %; Poisson noise of ~3000 grains is 1.8 %, but insert/pack's fill is more even
    than random). With insert/pack's old ntry_mc 10000 one strip came out 6 % over the prediction: its share of
    the grains per rank is a Monte-Carlo volume estimate (deck.plan: insert_ntry_mc)."""
    from compare.io.series import open_particles
    from dem_inputs.runner import ensure_run
    raw = tomllib.loads(scene_path("bottom_1mm").read_text())
    spd = plan(load_scene("bottom_1mm"))["steps_per_d"]
    raw["phases"] = [{"name": "fill", "kind": "fill", "travel_d": 30 / spd},
                     {"name": "prepare", "kind": "shear", "drive": -1, "travel_d": 2 / spd}]
    raw["outputs"] = {"particles": True, "particles_format": "text", "particles_every_d": 1 / spd,
                      "contacts": False, "vtk": False, "torque": False}
    raw["run"] = {"ranks": 4, "processors": [4, 1, 1]}
    sc = validate(raw, "layout_check")
    run = ensure_run(sc, tmp_path, ranks=4, launcher="mpirun --oversubscribe -np {ranks}", progress=lambda s: None)
    text = (run / "log.liggghts").read_text()
    assert "4 by 1 by 1 MPI processor grid" in text
    ave, mx, mn = (float(x) for x in NLOCAL.findall(text)[-1])
    p = plan(sc)
    frames = open_particles(str(run / "dump" / "particles.txt"))
    last = frames[len(frames) - 1]
    lo, hi = layout.box_xy(p)
    cuts = layout.uniform_cuts(lo, hi, 4)
    strips = np.bincount(np.clip(np.searchsorted(cuts, last["x"], side="right") - 1, 0, 3), minlength=4)
    # (a) to a few grains: LIGGGHTS moves a grain to its new rank only when it rebuilds the neighbour lists
    assert abs(strips.max() - mx) <= 10 and abs(strips.min() - mn) <= 10 and strips.mean() == ave
    meta = json.loads((run / "meta.json").read_text())
    pred = layout.layout(p, (4, 1), n_mobile=meta["grains"]["n_mobile"])
    assert ave == pytest.approx(pred["mean"], rel=1e-5)           # every grain counted once (quadrature 1e-6)
    assert np.all(np.abs(strips - pred["counts"].ravel()) / pred["mean"] < 0.02), (strips, pred["counts"])  # (b)
    assert pred["imbalance"] > 1.05 and mx / ave > 1.05        # strips over a ring: the middle ones hold more


def test_random_glued_walls_are_counted_where_the_deck_puts_them():
    # the default cell's walls are a seeded random deposit: the layout reads its grains' own angles (a plan at
    # 2 ranks once failed on the lattice's n_phi key)
    sc = load_scene("default_1mm")
    sc["run"]["ranks"] = 2
    p = plan(sc)
    assert p["inner_layer"]["model"] == "random_glued_grains" and p["processors"][:2] in ([2, 1], [1, 2])
    xy = layout.glued_positions(p["inner_layer"])
    assert xy.shape == (p["inner_layer"]["n"], 2)
    assert np.allclose(np.hypot(xy[:, 0], xy[:, 1]), p["inner_layer"]["r"])
    lo, hi = layout.box_xy(p)
    c = layout.rank_counts(p, layout.uniform_cuts(lo, hi, 2), layout.uniform_cuts(lo, hi, 2))
    total = p["n_mobile_target"] + p["inner_layer"]["n"] + p["outer_layer"]["n"]
    assert c.sum() == pytest.approx(total, rel=1e-5) and np.ptp(c) / c.mean() < 0.1   # four balanced quadrants
