"""compare.stats.stationarity on synthetic ring and fabric series whose truth is known."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from compare.stats.stationarity import (
    PROFILE,
    StationarityError,
    ensemble_stationarity,
    holm,
    preparation_window,
    quarter_of,
    satterthwaite,
    set_verdict,
    stationarity,
)

OMEGA_WALL = -0.1          # rad/s, a negative preparation


def _tables(levels, drift=(0.0, 0.0, 0.0), frames=40, noise=0.004, seed=1, start=1000, end=5000):
    """rings and fabric tables: ring k (from 0) holds omega/omega_wall = levels[k] + drift[k] * t (t 0..1) + noise."""
    rng = np.random.default_rng(seed)
    steps = np.linspace(start, end, frames).round().astype(int)
    rows, fab = [], []
    for k, lev in enumerate(levels):          # rings numbered from 0 at the inner wall, as compare.runs.tables does
        t = (steps - start) / (end - start)
        om = (lev + drift[k] * t + noise * rng.standard_normal(frames)) * OMEGA_WALL
        art = -0.03 - 0.05 * lev + noise * rng.standard_normal(frames)
        rows += [{"step": s, "ring": k, "r_mid": 0.02 + 0.002 * k, "omega": o} for s, o in zip(steps, om)]
        fab += [{"step": s, "ring": k, "a_rt": a} for s, a in zip(steps, art)]
    return pd.DataFrame(rows), pd.DataFrame(fab)


def test_quarters_cover_the_range_and_end_in_the_fourth():
    q = quarter_of(np.array([999, 1000, 1999, 2000, 4999, 5000, 5001]), 1000, 5000)
    assert q.tolist() == [0, 1, 1, 2, 4, 4, 0]


def test_stationary_profile_passes():
    rings, fab = _tables([0.3, 0.08, 0.0])
    table, verdict = stationarity(rings, fab, 1000, 5000, OMEGA_WALL)
    assert verdict["stationary"] and verdict["failing"] == []
    assert verdict["flowing_rings"] == [0, 1]                  # ring 2 does not flow
    assert set(table["quantity"]) == {"omega_over_wall", "a_rt", "omega_beyond_ring1", "a_rt_ring_mean"}
    assert len(table) == 8 and (table.loc[table.ring == PROFILE, "flowing"]).all()   # 3 rings x 2 + the profile
    row = table[(table.ring == 0) & (table.quantity == "omega_over_wall")].iloc[0]
    assert row["mean_q4"] == pytest.approx(0.3, abs=0.01) and row["n_q3"] == row["n_q4"] == 10


def test_a_narrowing_profile_fails_in_the_ring_that_drifts():
    rings, fab = _tables([0.3, 0.08, 0.0], drift=(0.0, -0.06, 0.0))
    _, verdict = stationarity(rings, fab, 1000, 5000, OMEGA_WALL)
    assert not verdict["stationary"] and (1, "omega_over_wall") in verdict["failing"]
    assert set(verdict["failing"]) <= {(1, "omega_over_wall"), (PROFILE, "omega_beyond_ring1")}  # and its profile


def test_a_jammed_ring_that_creeps_does_not_fail_the_verdict():
    rings, fab = _tables([0.3, 0.08, 0.002], drift=(0.0, 0.0, 0.004), noise=0.0005)
    table, verdict = stationarity(rings, fab, 1000, 5000, OMEGA_WALL)
    r3 = table[(table.ring == 2) & (table.quantity == "omega_over_wall")].iloc[0]
    assert not r3["flowing"] and not r3["stationary"] and verdict["stationary"]


def test_too_few_frames_in_a_quarter_is_an_error_naming_the_ring():
    rings, fab = _tables([0.3, 0.08, 0.0], frames=6)
    with pytest.raises(StationarityError, match=r"ring 0: omega_over_wall has 1 frames in a quarter"):
        stationarity(rings, fab, 1000, 5000, OMEGA_WALL)


def test_nan_and_bad_ranges_are_errors():
    rings, fab = _tables([0.3, 0.08, 0.0])
    rings.loc[rings.index[-1], "omega"] = np.nan
    with pytest.raises(StationarityError, match="non-finite"):
        stationarity(rings, fab, 1000, 5000, OMEGA_WALL)
    with pytest.raises(StationarityError, match="empty"):
        stationarity(rings, fab, 5000, 5000, OMEGA_WALL)
    with pytest.raises(StationarityError, match="must turn the wall"):
        stationarity(rings, fab, 1000, 5000, 0.0)


def test_preparation_window_is_the_first_shear_phase():
    meta = {"scene": {"name": "x"}, "drive": {"omega": 0.1},
            "phases": [{"kind": "fill", "step_start": 0, "step_end": 10, "drive": 0},
                       {"kind": "shear", "step_start": 10, "step_end": 90, "drive": -1},
                       {"kind": "shear", "step_start": 90, "step_end": 99, "drive": 1}]}
    assert preparation_window(meta) == (10, 90, -0.1)


def test_the_smoke_preparation_is_tested_ring_by_ring(smoke_run):
    from compare.runs import tables
    from compare.runs.run import open_run
    from compare.stats.stationarity import preparation_stationarity

    run = open_run(smoke_run)
    table, verdict = preparation_stationarity(tables.rings(run, n_rings=3), tables.fabric(run, n_rings=3), run.meta)
    assert sorted(set(table["ring"])) == [PROFILE, 0, 1, 2]
    assert {"omega_over_wall", "a_rt"} <= set(table["quantity"])
    assert 0 in verdict["flowing_rings"]           # the ring at the driven wall flows
    assert (table["n_q4"] >= 3).all()
    # the verdict is the table's: p from the drift over its error (Student t, Welch df), Holm by hand per family,
    # stationary where the adjusted p reaches alpha, and the verdict fails exactly on the failing flowing rows
    from scipy import stats
    p = 2 * stats.t.sf(np.abs(table["diff"] / table["se_diff"]), table["df"])
    assert table["p"].to_numpy() == pytest.approx(p, rel=1e-9)
    for fam in (table["flowing"] & (table["ring"] == PROFILE), table["flowing"] & (table["ring"] != PROFILE)):
        ps = np.sort(table.loc[fam, "p"].to_numpy())
        by_hand = np.minimum(1, np.maximum.accumulate((ps.size - np.arange(ps.size)) * ps))
        assert np.sort(table.loc[fam, "p_holm"].to_numpy()) == pytest.approx(by_hand)
    fl = table[table["flowing"]]
    assert (fl["stationary"] == (fl["p_holm"] >= verdict["alpha"])).all()
    failing = [(int(r), q) for r, q, st in zip(fl["ring"], fl["quantity"], fl["stationary"]) if not st]
    assert verdict["failing"] == failing and verdict["stationary"] is (not failing)


def test_standard_error_by_batch_means_when_the_quarter_has_frames_enough():
    from compare.stats.stationarity import _quarter_stats
    v = np.array([1.0, 1.0, 2.0, 2.0, 3.0, 3.0])           # three batches with means 1, 2, 3
    assert _quarter_stats(v, 3) == (6, 2.0, pytest.approx(1 / np.sqrt(3)), 2.0)   # 3 batches: 2 degrees of freedom
    assert _quarter_stats(v, 1)[2:] == (pytest.approx(v.std(ddof=1) / np.sqrt(6)), 5.0)   # frames' own scatter
    assert _quarter_stats(v[:5], 3)[2] == pytest.approx(v[:5].std(ddof=1) / np.sqrt(5))  # too few for batches


def test_holm_equals_statsmodels_on_random_families():
    # Holm is written out (statsmodels' multipletests runs gc.collect() per call); it must give its numbers,
    # ties and p values near 1 included.
    from statsmodels.stats.multitest import multipletests
    # (a few families only: every multipletests call collects the whole test process's garbage)
    rng = np.random.default_rng(3)
    for n in (1, 2, 5, 14, 40):
        p = rng.uniform(0, 1, n) ** 3
        p[rng.integers(0, n)] = p[0]
        assert holm(p) == pytest.approx(multipletests(p, method="holm")[1], abs=1e-15)


def test_holm_and_welch_satterthwaite_by_hand():
    assert holm([0.01, 0.04, 0.03]).tolist() == pytest.approx([0.03, 0.06, 0.06])   # 3p, max(2p, 3p_1), ...
    assert holm([0.5, 0.9]).tolist() == pytest.approx([1.0, 1.0])
    se, df = satterthwaite([0.1, 0.1], [4, 4])
    assert se == pytest.approx(np.sqrt(0.02)) and df == pytest.approx(8.0)     # equal halves add their df
    assert satterthwaite([0.1, 0.0], [4, 4])[1] == pytest.approx(4.0)


def test_the_critical_value_is_students_t_not_a_normal_two():
    # 5 batches per quarter: 4 degrees of freedom each, 8 for the drift (Welch-Satterthwaite, equal errors), so
    # the 95 % half-width is t_0.975(8) = 2.306 errors (a normal 2 would call about 1 stationary ring in 12 drifting)
    rings, fab = _tables([0.3, 0.0, 0.0], frames=400, noise=0.004)
    table, _ = stationarity(rings, fab, 1000, 5000, OMEGA_WALL, n_batches=5)
    row = table[(table.ring == 0) & (table.quantity == "omega_over_wall")].iloc[0]
    assert 7 < row["df"] <= 8 and row["tol"] == pytest.approx(2.306 * row["se_diff"], rel=0.01)


def _replicas(n_rep, common_drift=0.0, seed=0):
    """n_rep replica tables of two flowing rings and one jammed one; ring 1 drifts by common_drift in all."""
    out = []
    for k in range(n_rep):
        rings, fab = _tables([0.3, 0.08, 0.0], drift=(0.0, common_drift, 0.0), frames=80, seed=seed + k)
        out.append(stationarity(rings, fab, 1000, 5000, OMEGA_WALL)[0])
    return out


def test_ensemble_passes_a_stationary_set_and_fails_the_ring_that_drifts_in_every_replica():
    table, verdict = ensemble_stationarity(_replicas(3))
    assert verdict["stationary"] and verdict["n_rep"] == 3 and verdict["flowing_rings"] == [0, 1]
    assert (table["df"] == 4).all() and len(table) == 8
    table, verdict = ensemble_stationarity(_replicas(3, common_drift=-0.06))
    assert not verdict["stationary"] and (1, "omega_over_wall") in verdict["failing"]
    assert set(verdict["failing"]) <= {(1, "omega_over_wall"), (PROFILE, "omega_beyond_ring1")}
    row = table[(table.ring == 1) & (table.quantity == "omega_over_wall")].iloc[0]
    assert row["diff"] == pytest.approx(-0.015, abs=0.004)          # a quarter of the drift over the preparation


def test_steady_within_the_margin_is_a_claim_the_data_must_earn():
    # stationary replicas: the profile's 90 % drift interval lies inside +-10 % of its level
    _, verdict = ensemble_stationarity(_replicas(3))
    assert verdict["within_margin"] and set(verdict["profile_drift"]) == {"omega_beyond_ring1", "a_rt_ring_mean"}
    lo, hi = verdict["profile_drift"]["omega_beyond_ring1"]
    assert -0.1 < lo < 0 < hi < 0.1
    # ring 2 falls by 0.04 over the preparation (0.01 from quarter 3 to 4, 12 % of the flow beyond ring 1)
    _, verdict = ensemble_stationarity(_replicas(3, common_drift=-0.04))
    assert not verdict["within_margin"] and verdict["profile_drift"]["omega_beyond_ring1"][0] < -0.1


def test_ensemble_needs_two_replicas_and_the_same_rings():
    with pytest.raises(StationarityError, match="needs at least 2"):
        ensemble_stationarity(_replicas(1))
    a, b = _replicas(2)
    with pytest.raises(StationarityError, match="ring 2: .* in 1 of 2 replicas"):
        ensemble_stationarity([a, b[b.ring != 2]])


def test_set_verdict_uses_the_replicas_from_two_and_keeps_each_replicas_own_failures():
    tabs = _replicas(3)
    per = [{"verdict": {"stationary": True, "failing": [], "rule": "w"}, "table": t.to_dict(orient="records")}
           for t in tabs]
    per[1]["verdict"] = {"stationary": False, "failing": [[1, "a_rt"]], "rule": "w"}
    st = set_verdict(per, ["x_r1", "x_r2", "x_r3"])
    assert st["test"] == "replicas" and st["stationary"] is True and st["replica_failing"] == {"x_r2": [(1, "a_rt")]}
    one = set_verdict(per[1:2], ["x_r2"])
    assert one["test"] == "within-run" and one["stationary"] is False and one["failing"] == [(1, "a_rt")]
    assert set_verdict(per + [{"error": "too few frames"}])["stationary"] is None
    per[2]["table"] = [r for r in per[2]["table"] if r["ring"] != 2]        # replicas that disagree on the rings
    st = set_verdict(per)
    assert st["stationary"] is None and "cannot run" in st["why"] and "ring 2" in st["why"]


def test_false_alarms_on_slowly_wandering_stationary_series():
    # A fabric that wanders over about a d (lag-1 0.87 at 0.1 d frames): there the batch errors are too small
    # and the within-run test flags most stationary preparations; the test over replicas keeps its design rate
    # (two families at 5 %: about 10 %; docs/statistics.md gives the rates at other correlations).
    from benchmarks.bench_stationarity import rates, replica
    rings, fab, end = replica(np.random.default_rng(0), 0.87, 0.0)
    assert len(rings) == len(fab) == 6 * 120 and end == 1200         # 6 rings, 30 frames per quarter
    r = rates(0.87, 0.0, n_sim=100, seed=7)
    assert r["within_run"] > 0.3 and r["over_replicas"] <= 0.15
    assert rates(0.6, 0.6, n_sim=30, seed=8)["over_replicas"] > 0.8   # and it sees a step of 0.6 noise sds
