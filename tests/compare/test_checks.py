"""Pure functions of dem_inputs.checks on hand-made arrays."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from compare.runs.checks import inertial_number, overlap_over_own_d, steady_ring_pressure


class _Frame:
    """The part of a compare.io Frame the checks use (named columns)."""

    def __init__(self, **cols):
        self.cols = {k: np.atleast_1d(np.asarray(v, float)) for k, v in cols.items()}

    def __contains__(self, name):
        return name in self.cols

    def vectors(self, *names):
        return np.column_stack([self.cols[n] for n in names])


def test_overlap_over_own_d_uses_the_mobile_grain():
    radius = np.array([np.inf, 1.0, 0.5, 2.0])
    mobile = np.array([False, False, True, True])          # id 1 glued, ids 2, 3 mobile
    i1, i2, delta = np.array([1, 3]), np.array([2, 2]), np.array([0.05, 0.08])
    # glued-mobile: 0.05 / d(2) = 0.05; mobile-mobile: 0.08 / min d = 0.08
    assert overlap_over_own_d(i1, i2, delta, radius, mobile) == pytest.approx(0.08)
    assert overlap_over_own_d(i1[:1], i2[:1], delta[:1], radius, mobile) == pytest.approx(0.05)


def test_steady_ring_pressure_weights_rings_1_2_by_volume_and_skips_empty_frames():
    from compare.runs.protocol import protocol_of
    meta = {"drive": {"omega": 1.0}, "phases": [
        {"kind": "shear", "drive": -1, "step_start": 0, "step_end": 100, "theta_start": 0.0, "theta_end": -1.0},
        {"kind": "shear", "drive": 1, "step_start": 100, "step_end": 200, "theta_start": -1.0, "theta_end": 0.0}]}
    proto = protocol_of(meta)
    rows = []
    for step, p in ((60, (1.0, 4.0, 9.0)), (80, (3.0, 6.0, np.nan)), (90, (np.nan,) * 3), (150, (99.0,) * 3)):
        for ring in range(3):
            rows.append({"step": step, "ring": ring, "pressure": p[ring], "volume": (1.0, 3.0, 1.0)[ring],
                         "n_contacts": 0 if np.isnan(p[ring]) else 5})
    per_ring, inner = steady_ring_pressure(pd.DataFrame(rows), proto, 4)
    np.testing.assert_allclose(per_ring[:3], [2.0, 5.0, 9.0])      # steady frames only (second half of phase 1)
    assert np.isnan(per_ring[3])                                   # a ring without any contact
    assert inner == pytest.approx(0.5 * ((1 + 12) / 4 + (3 + 18) / 4))


def test_inertial_number():
    assert inertial_number(2.0, 1e-3, 100.0, 2500.0) == pytest.approx(2e-3 / 0.2)


@pytest.fixture(scope="module")
def smoke_checks(smoke_run):
    """run_checks of the smoke run, once for this module (it reads the contact dump for the overlaps)."""
    from compare.runs.checks import run_checks
    from compare.runs.run import open_run
    return run_checks(open_run(smoke_run))


def test_run_checks_on_the_smoke_run(smoke_checks):
    chk = smoke_checks
    assert 0 < chk["max_overlap_over_d"] < 0.2
    assert 0 < chk["max_overlap_over_own_d_contact_frames"] <= chk["max_overlap_over_d"] * 1.5
    rel = chk["steady_ring_omega_over_wall"]
    assert len(rel) == 6 and 0 < rel[0] < 1 and abs(rel[-1]) < rel[0]


def test_checks_and_analysis_share_the_steady_profile_and_jammed_rings(smoke_checks, smoke_analysis):
    """One steady profile (protocol.steady_profile of the rings table) and one 1 % rule for both consumers."""
    chk = smoke_checks
    np.testing.assert_allclose(chk["steady_ring_omega_over_wall"], smoke_analysis.steady["omega_norm"], rtol=1e-12)
    assert chk["steady_rings_below_1pct"] == smoke_analysis.obs["rings_jammed"]
    assert 0 < chk["inertial_number_inner"] < 0.1


def test_inertial_numbers_at_the_wall_and_per_ring():
    from compare.runs.checks import inertial_numbers
    r_mid = np.array([0.021, 0.023, 0.025])
    omega = np.array([0.5, 0.3, 0.1])            # linear in r: d omega / dr = -100 /s/m
    pressure = np.array([100.0, 100.0, 0.0])     # no contact in ring 3
    i_wall, i_rings, rates = inertial_numbers(r_mid, omega, 1.0, 0.020, pressure, 1e-3, 2500.0)
    assert rates == pytest.approx(r_mid * 100.0)
    assert i_rings[:2] == pytest.approx(r_mid[:2] * 100.0 * 1e-3 / 0.2) and np.isnan(i_rings[2])
    # wall layer at r 0.020 turning at 1 rad/s, ring 1 at 0.5 rad/s: rate 0.0205 * 0.5 / 0.001
    assert i_wall == pytest.approx(0.0205 * 0.5 / 0.001 * 1e-3 / 0.2)


def test_run_checks_give_the_wall_inertial_number(smoke_checks):
    chk = smoke_checks
    assert 0 < chk["inertial_number_wall"] < 0.5
    rings = chk["inertial_number_rings"]
    assert len(rings) == 6 and rings[0] is not None and rings[0] > 0
    assert chk["torque_steady_last_quarter"] > 0 and chk["torque_end_of_reversal_over_steady"] > 0
    assert "verdict" in chk["stationarity"] and chk["stationarity"]["table"]
    json.dumps(chk)                     # checks.json must be writable


def test_torque_recovery_finds_the_travel_to_95_percent():
    from compare.runs.checks import torque_recovery
    spd = 100.0                                           # steps per d of wall travel
    drive = {"omega": 1.0, "r_drive": 1.0, "d": 1.0, "timestep": 0.01}   # omega r dt / d = 1 / spd
    before = {"step_start": 0, "step_end": 400, "drive": -1, "wall_travel_d": 4.0}
    rev = {"step_start": 400, "step_end": 1000, "drive": 1, "wall_travel_d": 6.0}
    step = np.arange(0, 1001)
    travel = np.clip((step - 400) / spd, 0, None)
    # steady -2 N m; after the reversal +2 (1 - exp(-travel / 1 d)): 95 % at 3 d
    torque = np.where(step <= 400, -2.0, 2.0 * (1 - np.exp(-travel)))
    out = torque_recovery(pd.DataFrame({"step": step, "torque": torque}), before, rev, **drive)
    assert out["torque_steady_last_quarter"] == pytest.approx(2.0)
    assert out["torque_end_of_reversal_over_steady"] == pytest.approx(1 - np.exp(-5.25), abs=0.01)
    # the first 0.25 d window whose mean reaches 1.9 ends a little after 3 d
    assert 3.0 <= out["travel_d_to_95pct_of_steady"] <= 3.0 + 0.25 + 0.06
    short = torque_recovery(pd.DataFrame({"step": step[:700], "torque": torque[:700]}), before,
                            {**rev, "step_end": 700, "wall_travel_d": 3.0}, **drive)
    assert short["travel_d_to_95pct_of_steady"] is None and short["torque_end_of_reversal_over_steady"] < 0.95


def test_replica_table_pools_replicas_by_base():
    from compare.runs.checks import replica_table
    metas = [{"scene": {"name": f"a_r{k}", "base": "a", "replica": k}, "grains": {"n_mobile": 100 + k},
              "total_steps": 1000, "performance": {"wall_time_s": 10.0 * k, "grain_steps_per_s": 1e6}}
             for k in (1, 2, 3)]
    from test_replica_groups import _prep_checks
    checks = [{"inertial_number_wall": v, "steady_ring_omega_over_wall": [0.5, v],
               **_prep_checks(-0.2 if k == 3 else 0.0, k)} for k, v in ((1, 0.1), (2, 0.2), (3, 0.3))]
    tab = replica_table(metas, checks).set_index("run")
    assert tab.loc["mean", "inertial_number_wall"] == pytest.approx(0.2)
    assert tab.loc["scatter", "inertial_number_wall"] == pytest.approx(0.1)
    assert tab.loc["mean", "omega_ring2_over_wall"] == pytest.approx(0.2) and tab.loc["mean", "n_mobile"] == 102
    assert tab.loc["a_r1", "stationary"] and not tab.loc["a_r3", "stationary"]    # each run's own test
    # the set's test asks for a drift common to the replicas: one replica's own drift counts as their scatter
    assert tab.loc["mean", "stationary"] is True


def test_replica_table_does_not_call_an_untested_ensemble_stationary():
    from compare.runs.checks import replica_table
    metas = [{"scene": {"name": f"a_r{k}", "base": "a", "replica": k}, "grains": {"n_mobile": 1},
              "total_steps": 1, "performance": {}} for k in (1, 2)]
    tab = replica_table(metas, [{"stationarity": {"error": "too few frames"}}, {}]).set_index("run")
    assert pd.isna(tab.loc["mean", "stationary"])           # unknown, not True
