"""The sensitivity table of the m-vs-fabric verdict: on the real smoke run, and its verdict logic on known input.

The smoke scene has one run, so the group of "replicas" is the same analysis twice: that exercises the
machinery (replicas resampled, intervals over replicas, the common rings) but measures no run-to-run scatter
(a* comes out with method "no scatter"); the table warns about it.
"""
import dataclasses
import math

import numpy as np
import pandas as pd
import pytest

from compare.stats import nulls
from compare.stats.ensemble import Interval
from compare.study import sensitivity

N_BOOT = 200          # the default is 500; fewer keep the test short, the machinery is the same
FINITE = ["n_frames", "a_star", "a_star_lo", "a_star_hi", "pearson_r", "rms", "eps_c"] + \
    [f"skill_{n}{s}" for n in nulls.NULLS for s in ("", "_lo", "_hi")]


@pytest.fixture(scope="module")
def smoke_table(smoke_analysis):
    with pytest.warns(UserWarning, match="more than once"):
        return sensitivity.sensitivity_table([smoke_analysis, smoke_analysis], n_boot=N_BOOT, seed=0)


def test_table_has_every_row_with_finite_values_and_intervals(smoke_table):
    t = smoke_table
    assert len(t) == 4 + 3 + 2 + 2
    assert list(zip(t["factor"], t["setting"])) == [
        ("rings", "4"), ("rings", "6"), ("rings", "8"), ("rings", "12"), ("weighting", "number"),
        ("weighting", "force"), ("weighting", "strong"), ("wall contacts", "included"),
        ("wall contacts", "excluded"), ("a*", "steady"), ("a*", "record")]
    assert t["rings_used"].tolist() == [4, 6, 8, 12] + [6] * 7
    for c in FINITE:
        assert np.isfinite(t[c].to_numpy(float)).all(), c
    for n in nulls.NULLS:
        assert (t[f"skill_{n}_lo"] <= t[f"skill_{n}"]).all() and (t[f"skill_{n}"] <= t[f"skill_{n}_hi"]).all()
    assert (t["n_replicas"] == 2).all() and (t["a_star"] > 0).all()
    assert (t["a_star_method"] == "no scatter").all()          # the same run twice
    assert t["skill_interval"].str.startswith("pooled").all()  # 2 replicas: the block-bootstrap interval


def test_primary_rows_are_one_row_repeated_and_hold_the_verdict(smoke_table):
    t = smoke_table
    prim = t[t["is_primary"]]
    assert prim["label"].tolist() == ["rings: 6 (primary)", "weighting: number (primary)",
                                      "wall contacts: included (primary)", "a*: steady (primary)"]
    num = prim[FINITE].to_numpy(float)
    np.testing.assert_array_equal(num, np.broadcast_to(num[0], num.shape))
    assert prim["verdict_holds"].all()
    assert (t["verdict"] == t.attrs["primary_verdict"]).eq(t["verdict_holds"]).all()
    assert sensitivity.verdict_survives(t) == bool(t["verdict_holds"].all())


def test_primary_row_is_what_skill_scores_gives_on_m_tracking(smoke_table, smoke_analysis):
    s = smoke_analysis.m_track["series"]
    rep = s.replica("smoke")
    direct = nulls.skill_scores([rep, rep], n_boot=N_BOOT, seed=0)
    row = smoke_table[smoke_table["is_primary"]].iloc[0]
    for n in nulls.NULLS:
        iv = direct.results[n].pooled
        assert (row[f"skill_{n}"], row[f"skill_{n}_lo"], row[f"skill_{n}_hi"]) == (iv.mean, iv.lo, iv.hi)
    assert row["a_star"] == smoke_analysis.m_track["a_star"]
    assert row["pearson_r"] == pytest.approx(smoke_analysis.m_track["agreement"]["pearson_r"], rel=1e-12)
    assert row["eps_c"] == direct.results["relax"].eps_c


def test_variations_change_what_they_say(smoke_table):
    t = smoke_table.set_index("label")
    prim = t.loc["a*: steady (primary)"]
    # a* record: another scale, the same fabric, so the same correlation and relax strain scale
    rec = t.loc["a*: record"]
    assert rec["a_star"] != prim["a_star"]
    assert rec["pearson_r"] == pytest.approx(prim["pearson_r"], rel=1e-9)
    assert rec["eps_c"] == pytest.approx(prim["eps_c"], rel=1e-6)
    # the other rows use other fabrics: other a* and agreement
    for lab in ("rings: 4", "rings: 8", "rings: 12", "weighting: force", "weighting: strong",
                "wall contacts: excluded"):
        assert t.loc[lab, "a_star"] != prim["a_star"] and t.loc[lab, "rms"] != prim["rms"], lab


def test_conclusion_names_the_rows_that_change(smoke_table):
    text = sensitivity.conclusion(smoke_table)
    assert smoke_table.attrs["primary_verdict"] in text and "2 replica(s)" in text
    bad = smoke_table[~smoke_table["verdict_holds"]]
    if bad.empty:
        assert "survives all 11 rows" in text
    else:
        assert f"changes in {len(bad)} of 11 rows" in text and all(lab in text for lab in bad["label"])


def test_bad_groups_are_refused(smoke_analysis):
    with pytest.raises(ValueError, match="no run"):
        sensitivity.sensitivity_table([])
    scene = {**smoke_analysis.meta["scene"], "name": "other", "base": "other"}
    other = dataclasses.replace(smoke_analysis, meta={**smoke_analysis.meta, "scene": scene})
    with pytest.raises(ValueError, match=r"different scenes \['other', 'smoke'\]"):
        sensitivity.sensitivity_table([smoke_analysis, other])
    with pytest.raises(ValueError, match="no fabric table"):
        sensitivity.sensitivity_table([dataclasses.replace(smoke_analysis, fabric=None)])
    with pytest.raises(ValueError, match="no STZ fit"):
        sensitivity.sensitivity_table([dataclasses.replace(smoke_analysis, fit=None)])


def _without_contacts(ra, ring: int):
    """The analysis with no contact in `ring` at one frame after the reversal (its fabric NaN there)."""
    fab = ra.fabric.copy()
    step = sorted(fab["step"].unique())[-2]
    sel = (fab["step"] == step) & (fab["ring"] == ring)
    fab.loc[sel, [c for c in fab.columns if "F_" in c or c.endswith(("a_rt", "a_norm", "a_angle"))]] = np.nan
    fab.loc[sel, "n_contacts"] = 0
    return dataclasses.replace(ra, fabric=fab)


def test_rings_dropped_by_some_replica_are_dropped_for_all_and_relax_keeps_its_strain(smoke_analysis):
    a, b = _without_contacts(smoke_analysis, 5), _without_contacts(smoke_analysis, 0)
    primary = [sensitivity.Variation("rings", "6", n_rings=6)]
    with pytest.warns(UserWarning, match="more than once"):
        t = sensitivity.sensitivity_table([a, b], n_boot=50, rows=primary)
    row = t.iloc[0]
    assert row["rings_used"] == 4 and "2 ring(s) without contacts in some frame, dropped" in row["note"]
    # the relax null is still scored: its strain comes from the displacement table on the rings kept
    assert np.isfinite(row[["skill_relax", "skill_relax_lo", "skill_relax_hi", "eps_c"]].to_numpy(float)).all()
    s = sensitivity.series_for(a, primary[0])
    assert s.r.size == 5 and s.strain.shape == s.m_dem.shape and (s.strain >= 0).all()
    full = smoke_analysis.m_track["series"]
    np.testing.assert_allclose(s.m_dem, full.m_dem[:, :5] * full.a_star / s.a_star, rtol=1e-12)


def test_replicas_of_one_scene_share_the_base_name():
    assert sensitivity.scene_of({"scene": {"name": "default_r2", "base": "default"}}) == "default"
    assert sensitivity.scene_of({"scene": {"name": "smoke"}}) == "smoke"


# --- the verdict logic on known input -------------------------------------------------------------------------


def _iv(lo, hi):
    return Interval(0.5 * (lo + hi), lo, hi, 2, "block-bootstrap")


def test_side_of_an_interval():
    assert sensitivity.side(_iv(0.1, 0.4)) == 1
    assert sensitivity.side(_iv(-0.4, -0.1)) == -1
    assert sensitivity.side(_iv(-0.1, 0.4)) == 0
    assert sensitivity.side(Interval(0.3, math.nan, math.nan, 1, "single run")) == 0


def test_quoted_interval_follows_the_replica_count():
    res = nulls.SkillResult("frozen", pooled=_iv(0.1, 0.2), per_ring=[], per_replica=[], across_replicas=_iv(0, 1),
                            mse_model=1.0, mse_null=2.0, n_eff=[])
    assert sensitivity.quoted_interval(res, 2) is res.pooled
    assert sensitivity.quoted_interval(res, 3) is res.across_replicas


def test_verdict_survives_and_conclusion_on_a_hand_made_table():
    t = pd.DataFrame({"label": ["rings: 6 (primary)", "rings: 12"], "is_primary": [True, False],
                      "n_replicas": [3, 3], "verdict": ["frozen > 0", "frozen contains 0"],
                      "verdict_holds": [True, False], "note": ["", ""]})
    assert not sensitivity.verdict_survives(t)
    assert sensitivity.conclusion(t) == ("Sensitivity: the verdict (skill of m_STZ against the nulls: frozen > 0) "
                                         "changes in 1 of 2 rows (3 replica(s)): rings: 12 -> frozen contains 0.")
    t.loc[1, "verdict_holds"] = True
    assert sensitivity.verdict_survives(t)
    assert "survives all 2 rows" in sensitivity.conclusion(t)
    with pytest.raises(ValueError, match="empty table"):
        sensitivity.verdict_survives(t.iloc[:0])
