"""The protocol, its sign frame and the paper's observations on tables built with known answers."""
import numpy as np
import pandas as pd
import pytest

from compare.runs import protocol
from compare.study import analysis

OMEGA = 0.5


def _meta(drive_first=-1):
    """fill, prepare (drive_first), stop, restart (same), stop, reverse, stop, forward; 1000 steps a phase."""
    kinds = [("fill", "fill", 0), ("prepare", "shear", drive_first), ("stop1", "stop", 0),
             ("restart", "shear", drive_first), ("stop2", "stop", 0), ("reverse", "shear", -drive_first),
             ("stop3", "stop", 0), ("forward", "shear", -drive_first)]
    phases, th, step = [], 0.0, 0
    for name, kind, drive in kinds:
        dth = drive * OMEGA * 1e-3 * 1000          # dt 1e-3 s, 1000 steps
        phases.append({"name": name, "kind": kind, "drive": drive, "step_start": step, "step_end": step + 1000,
                       "theta_start": th, "theta_end": th + dth})
        th += dth
        step += 1000
    return {"phases": phases, "drive": {"omega": OMEGA, "r_drive": 0.011}, "timestep": 1e-3,
            "grains": {"d_mean": 0.001}}


def test_protocol_segments_reversal_and_sign():
    for first in (-1, 1):
        p = protocol.protocol_of(_meta(first))
        assert [ph["name"] for ph in p.phases][0] == "prepare"     # fill dropped
        assert p.phases[p.i_rev]["name"] == "reverse" and p.sign == -first
        # in the paper's frame the preparation is always negative and the reversal positive
        assert p.segments == [-0.5, "stop", -0.5, "stop", 0.5, "stop", 0.5]
        np.testing.assert_allclose(p.theta_acc_start, [0, 0.5, 0.5, 1.0, 1.0, 1.5, 1.5])
        assert p.t_rev == pytest.approx(1.0)
        assert p.paper_frame(np.array([1.0, -2.0])).tolist() == [-first, 2.0 * first]
        np.testing.assert_allclose(p.omega_norm(first * OMEGA * 0.3, p.phase_before), 0.3)


def test_a_run_without_reversal_is_refused():
    m = _meta()
    m["phases"] = m["phases"][:4]
    with pytest.raises(ValueError, match="no reversal"):
        protocol.protocol_of(m)


def test_steady_mask_is_the_second_half_of_prepare_and_restart():
    p = protocol.protocol_of(_meta())
    steps = np.arange(0, 8001, 100)
    got = steps[protocol.steady_mask(steps, p)]
    assert got.tolist() == list(range(1600, 2001, 100)) + list(range(3600, 4001, 100))


def _torque(first):
    """Torque = drive x 2 in steady shear; after reversal 0.5 of steady for the first 0.5 rad, then steady."""
    m = _meta(first)
    rows = []
    for ph in m["phases"]:
        for s in range(ph["step_start"] + 10, ph["step_end"] + 1, 10):
            f = (s - ph["step_start"]) / 1000
            th = ph["theta_start"] + f * (ph["theta_end"] - ph["theta_start"])
            val = 2.0 * ph["drive"]
            if ph["name"] == "reverse" and f * OMEGA < 0.2:
                val *= 0.5
            rows.append({"step": s, "time": s * 1e-3, "theta": th, "torque": val})
    return m, pd.DataFrame(rows)


def test_observations_are_the_same_for_a_mirrored_protocol():
    obs = []
    for first in (-1, 1):
        m, tq = _torque(first)
        p = protocol.protocol_of(m)
        rings = pd.DataFrame({"step": [1900, 1900, 5050, 5050], "time": [1.9, 1.9, 5.05, 5.05], "ring": [0, 1, 0, 1],
                              "r_mid": [0.012, 0.014] * 2,
                              "omega": [first * 0.1 * OMEGA, first * 0.001 * OMEGA, -first * 0.2 * OMEGA,
                                        -first * 0.01 * OMEGA]})
        steady = protocol.steady_profile(rings, m, p)
        np.testing.assert_allclose(steady["omega_norm"], [0.1, 0.001])
        o = analysis.observations(rings, tq, m, p, steady, window_d=1.0)
        obs.append(o)
        assert o["torque_steady"] == pytest.approx(2.0)
        assert o["torque_restart_same_over_steady"] == pytest.approx(1.0)
        # first d of travel (1 mm at r_drive 11 mm: 0.0909 rad) lies inside the 0.2 rad at half torque
        assert o["torque_after_reversal_over_steady"] == pytest.approx(0.5)
        assert o["rings_jammed"] == 1
        assert [r["transient"] for r in o["rings_after_reversal"]] == pytest.approx([0.2, 0.01])
    assert obs[0]["travel_to_recover_90pct_d"] == pytest.approx(obs[1]["travel_to_recover_90pct_d"])
    assert obs[0]["travel_to_recover_90pct_d"] == pytest.approx(0.2 * 11, abs=0.1)


def test_observations_and_checks_take_wall_travel_from_the_one_function(monkeypatch):
    """A consumer that computed the travel itself would not see a changed observables.torque.wall_travel_d."""
    from compare.observables import torque
    from compare.runs import checks

    m, tq = _torque(-1)
    p = protocol.protocol_of(m)
    rings = pd.DataFrame({"step": [1900, 1900], "time": [1.9, 1.9], "ring": [0, 1], "r_mid": [0.012, 0.014],
                          "omega": [-0.1 * OMEGA, -0.001 * OMEGA]})
    steady = protocol.steady_profile(rings, m, p)
    d, r_drive = m["grains"]["d_mean"], m["drive"]["r_drive"]

    def run():
        o = analysis.observations(rings, tq, m, p, steady, window_d=1.0)
        rev = {**p.phases[p.i_rev], "wall_travel_d": 1.0}      # written by dem_inputs into meta.json
        c = checks.torque_recovery(tq, p.phases[0], rev, p.omega, r_drive, d, 1e-3, window_d=0.5)
        return o["travel_to_recover_90pct_d"], c["travel_d_to_95pct_of_steady"]

    base = run()
    doubled = lambda *a: 2.0 * torque.wall_travel(*a[:3]) / a[3]   # noqa: E731
    for mod in (analysis, checks):
        monkeypatch.setattr(mod, "wall_travel_d", doubled)
    new = run()
    assert new[0] == pytest.approx(2 * base[0])
    assert new[1] != base[1] and base[1] is not None
