"""The size study's table and contrasts (compare.study.sizes, compare.report.sections_size) on synthetic groups
whose truth is known: lambda made to follow the paper's power law of gap/d, or not to move."""
from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from compare.report.sections_size import section_size
from compare.report.text import Doc
from compare.stats import ensemble
from compare.study import sizes


def _group(name, d, gap_d, lam, r_in_d=23.5):
    """A summarized group stand-in: what sizes reads (meta geometry, d, the per-replica fits and intervals)."""
    lo = r_in_d * d + d
    meta = {"geometry": {"r_in": r_in_d * d, "r_out": lo + gap_d * d + d, "r_mobile_lo": lo,
                         "r_mobile_hi": lo + gap_d * d}, "grains": {"d_mean": d}}
    ra = SimpleNamespace(meta=meta, d_mean=d)
    lam = np.asarray(lam, float)
    numbers = {"lam": list(lam), "gamma": list(800 * lam / lam.mean()), "zeta": [40.0, 42.0, 44.0][:lam.size],
               "mu_over_sf": [66.0, 69.0, 70.0][:lam.size]}
    summary = {k: ensemble.log_interval(v) for k, v in numbers.items()} if lam.size > 1 else {}
    return SimpleNamespace(name=name, runs=(ra,), n=lam.size, numbers=numbers, summary=summary)


BASE = np.array([0.046, 0.050, 0.055])


def test_the_papers_two_points_are_a_cube_law_of_gap_over_d():
    assert sizes.PAPER_EXPONENT == pytest.approx(3.0)
    assert sizes.paper_lambda_at(44.0) == pytest.approx(0.04) and sizes.paper_lambda_at(22.0) == pytest.approx(0.005)


def test_mobile_gap_and_which_sets_are_size_studies():
    a, c = _group("default_1mm", 0.001, 8.1, BASE), _group("size_2mm_x2", 0.002, 8.1, BASE)
    assert sizes.mobile_gap_d(a) == pytest.approx(8.1) and sizes.mobile_gap_d(c) == pytest.approx(8.1)
    assert not sizes.is_size_study([a]) and not sizes.is_size_study([a, _group("twin", 0.001, 8.1, BASE)])
    assert sizes.is_size_study([a, c])


def test_a_lambda_that_follows_the_paper_is_consistent_and_one_that_does_not_move_is_excluded():
    k = (18.2 / 8.1) ** 3
    a = _group("default_1mm", 0.001, 8.1, BASE)
    b_paper = _group("size_1mm_x2", 0.001, 18.2, BASE[::-1] * k)       # the paper's law, other scatter
    b_flat = _group("size_1mm_x2", 0.001, 18.2, BASE[[1, 2, 0]])       # no size effect
    c = _group("size_2mm_x2", 0.002, 8.1, BASE[[2, 0, 1]])             # the scaled cell: the same numbers
    cons = {(x["b"], x["kind"], x["parameter"]): x for x in sizes.size_contrasts([a, b_paper, c])}
    lam = cons[("size_1mm_x2", "size", "lam")]
    assert lam["ln_ratio"] == pytest.approx(math.log(k), rel=1e-9) and lam["expected"] == pytest.approx(math.log(k))
    assert lam["consistent"] is True and lam["method"] == "welch-t"
    sc = cons[("size_2mm_x2", "scaled", "lam")]
    assert sc["ln_ratio"] == pytest.approx(0.0, abs=1e-12) and sc["consistent"] is True
    # the 2 mm doubled cell against the 1 mm doubled one differs in both gap/d and d: no single reading
    assert not any(x["a"] == "size_1mm_x2" and x["b"] == "size_2mm_x2" for x in cons.values())
    flat = {(x["b"], x["parameter"]): x for x in sizes.size_contrasts([a, b_flat])}[("size_1mm_x2", "lam")]
    assert abs(flat["ln_ratio"]) < 1e-12 and flat["consistent"] is False       # 2.43 predicted, 0 [..] measured
    assert flat["hi"] < flat["expected"]


def test_the_report_section_gives_the_table_beside_the_paper_and_only_for_a_size_study():
    a, c = _group("default_1mm", 0.001, 8.1, BASE), _group("size_2mm_x2", 0.002, 8.1, BASE[[2, 0, 1]])
    doc = Doc()
    section_size(doc, SimpleNamespace(groups=[a, c]))
    md = doc.markdown(Path("."))
    assert "## Size: the STZ parameters against gap/d" in md and "| default_1mm | 1 | 8.1 | 23.5 | 3 |" in md
    assert "scale-free 0.00: consistent" in md and "paper's lambda at this gap/d" in md
    assert f"| {sizes.paper_lambda_at(8.1):.3g} |" in md
    doc2 = Doc()
    section_size(doc2, SimpleNamespace(groups=[a]))
    assert "Size" not in doc2.markdown(Path("."))


def test_one_replica_each_gives_no_interval_and_no_reading():
    a, b = _group("default_1mm", 0.001, 8.1, BASE[:1]), _group("size_1mm_x2", 0.001, 18.2, BASE[:1])
    lam = {x["parameter"]: x for x in sizes.size_contrasts([a, b])}["lam"]
    assert math.isnan(lam["lo"]) and lam["consistent"] is None


def test_only_a_cell_and_its_copy_scaled_in_d_are_a_scaled_pair_smaller_grains_first():
    a = _group("default_1mm", 0.001, 8.1, BASE)
    b = _group("size_1mm_x2", 0.001, 18.2, BASE)                       # same d, other gap/d: a size pair
    c = _group("size_2mm_x2", 0.002, 8.1, BASE)                        # the scaled copy of a
    assert sizes.scaled_pairs([c, b, a]) == [(a, c)]
    assert sizes.scaled_pairs([a, b]) == []
    assert sizes.DIMENSIONAL == ("r_f (mm)",)
