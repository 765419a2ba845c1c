"""checks.json keys of the stops (kinetic energy at their end) and of the servo lid."""
from types import SimpleNamespace

import numpy as np
import pytest

from compare.runs.stops_lid import _shear_before, _stop_row, contact_numbers, lid_check


def _lid_run():
    conf = {"target_force": 0.1453, "window_d": 1.0, "hold_tolerance": 0.02, "tolerance": 0.1, "pressure": 100.0,
            "area": 1.453e-3}
    meta = {"confinement": conf, "grains": {"d_mean": 1e-3}, "drive": {"wall_speed": 2.5e-3},
            "phases": [{"name": "compress", "kind": "settle", "step_start": 0, "step_end": 1000},
                       {"name": "prepare", "kind": "shear", "step_start": 1000, "step_end": 5000}]}
    return SimpleNamespace(meta=meta, timestep=1e-2)       # 1 d of travel = 40 steps


def test_lid_check_gives_the_servo_verdict_and_the_force_and_height_per_shear_phase():
    run = _lid_run()
    steps = np.arange(0, 5001, 10)
    rows = [(int(s), s * 1e-2, 0.1453 * (1 + 0.005 * np.sin(s / 7.0)), 3.7e-3 + 1e-6 * np.cos(s)) for s in steps]
    out = lid_check(run, rows)["lid"]
    assert out["servo"]["holds"] and not out["servo"]["failed"]
    (ph,) = out["phases"]
    assert ph["phase"] == "prepare" and ph["force_over_target"] == pytest.approx(1.0, abs=0.005)
    assert ph["z_mean"] == pytest.approx(3.7e-3, rel=1e-3)
    # a lid 15 % off in the shear phase: failed
    bad = [(s, t, 0.85 * f, z) for s, t, f, z in rows]
    assert lid_check(run, bad)["lid"]["servo"]["failed"]
    assert lid_check(run, []) == {} and lid_check(SimpleNamespace(meta={}, timestep=1.0), rows) == {}


def test_the_smoke_run_gives_each_stops_kinetic_energy_from_its_last_frame(smoke_analysis):
    chk = smoke_analysis.checks
    assert chk["stops_ke_threshold"] is None                 # the smoke scene has no [stops]: not measured
    assert [s["phase"] for s in chk["stops"]] == ["stop1", "stop2", "stop3"]
    for s in chk["stops"]:
        assert 0 < s["ke_dump"] < 1e-6 and s["ke_end"] is None and s["dump_step"] <= s["step_end"]
        assert s["ke_shear"] > 0 and s["ke_over_shear"] == pytest.approx(s["ke_dump"] / s["ke_shear"])
        assert s["ke_dump_median"] > 0
        assert s["ke_median_over_shear"] == pytest.approx(s["ke_dump_median"] / s["ke_shear"])
        assert 0 < s["n_skeleton"] and s["ke_skeleton_over_shear"] == pytest.approx(s["ke_dump_skeleton"] /
                                                                                     s["ke_shear_skeleton"])
    assert len(chk["ring_strain_prepare"]) == 6 and chk["rings_strained"] == sum(chk["ring_strained"])


def test_each_stop_is_measured_against_the_shear_phase_before_it():
    phases = [{"name": n, "kind": k} for n, k in [("fill", "fill"), ("stop0", "stop"), ("prepare", "shear"),
                                                  ("stop1", "stop"), ("restart", "shear"), ("stop2", "stop")]]
    assert [_shear_before(phases, p) for p in phases if p["kind"] == "stop"] == [None, "prepare", "restart"]


def test_contact_numbers_count_overlaps_as_lammps_contact_atom():
    """Centre distance <= r_i + r_j is a contact (touching exactly counts), a gap of 1e-9 is not."""
    r = np.array([0.5, 0.5, 0.5, 0.25, 0.5])
    x = np.array([[0, 0, 0], [0.99, 0, 0], [1.98, 0, 0], [2.73, 0, 0], [10, 0, 0]], float)
    assert contact_numbers(x, r).tolist() == [1, 2, 2, 1, 0]
    x[3, 0] = 2.73 + 1e-9
    assert contact_numbers(x, r).tolist() == [1, 2, 1, 0, 0]
    assert contact_numbers(x[:1], r[:1]).tolist() == [0]


def test_a_stop_row_gives_the_end_over_liggghts_reference():
    ke, ke_shear = (900, 2e-12, 1e-13, 1e-12, 40), (500, 4e-11, 1e-12, 2e-11, 45)
    row = _stop_row({"name": "stop1", "step_end": 1000}, {"rest_step": 800, "ke_rest": 5e-13, "end_step": 1000,
                                                            "ke_end": 4e-13, "ke_ref": 2e-11, "ke_limit": 1e-12},
                    ke, ke_shear)
    assert row["ke_over_shear"] == pytest.approx(0.05) and row["ke_skeleton_over_shear"] == pytest.approx(0.05)
    assert row["ke_end_over_ref"] == pytest.approx(0.02) and row["n_skeleton"] == 40 and row["ke_limit"] == 1e-12
    empty = _stop_row({"name": "stop1", "step_end": 1000}, {}, None, None)
    assert empty["ke_dump"] is None and empty["ke_end_over_ref"] is None
