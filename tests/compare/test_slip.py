"""Slip at the inner wall: the model's boundary turning at f times the wall (compare.study.analysis.slipped)."""
import numpy as np
import pytest

import stz
from compare.models.stz_fit import FitData
from compare.study.analysis import slipped


def _data():
    cell = stz.CouetteCell(r_in=0.024, r_out=0.034)
    return FitData(cell=cell, segments=[-3.0, "stop", -1.0, "stop", 2.0], t_rev=4.0, theta=np.linspace(0, 2, 5),
                   r=np.array([0.025, 0.028, 0.031]), u=np.zeros((5, 3)), torque_theta_acc=np.linspace(0, 6, 7),
                   torque_norm=np.ones(7))


def test_slipped_scales_every_rotation_the_model_sees_and_not_the_measured_displacements():
    d = slipped(_data(), 0.5)
    assert d.segments == [-1.5, "stop", -0.5, "stop", 1.0] and d.t_rev == 2.0
    np.testing.assert_allclose(d.theta, np.linspace(0, 1, 5))
    np.testing.assert_allclose(d.torque_theta_acc, np.linspace(0, 3, 7))
    np.testing.assert_array_equal(d.u, _data().u)
    assert slipped(_data(), 1.0).segments == _data().segments
    for f in (0.0, 1.5, -0.2):
        with pytest.raises(ValueError, match="in \\(0, 1\\]"):
            slipped(_data(), f)


def _row(**kw):
    base = {"replica": "r1", "f_before": 0.54, "f_reversal": 0.56, "lam_no_slip": 0.048, "lam_no_slip_se": 0.0015,
            "lam": 0.025, "lam_se": 0.0012, "gamma_no_slip": 753.0, "gamma_no_slip_se": 14.0, "gamma": 1558.0,
            "gamma_se": 40.0, "gamma_per_wall_radian": 872.0, "zeta_no_slip": 101.0, "zeta": 138.0,
            "mu_over_sf_no_slip": 76.0, "mu_over_sf": 94.0, "displacement_rms_d_no_slip": 0.039,
            "displacement_rms_d": 0.027, "max_abs_corr": 0.66}
    return {**base, **kw}


def test_the_slip_sentence_says_what_moved_and_which_fits_failed():
    from types import SimpleNamespace

    from compare.models.decompose import Interval
    from compare.report.sections_models import slip_sentence
    bad = {"replica": "r2", "error": "singular Jacobian", "lam_no_slip": 0.1}
    no_slip = {"total": Interval(1.43, 1.12, 1.82), "m_dynamics": Interval(1.23, 0.51, 1.78)}
    g = SimpleNamespace(slip={"replicas": [_row(), bad], "rows": None, "rows_no_slip": no_slip, "n_boot": 10})
    text = slip_sentence(g)
    assert "driven by ring 1's measured rotation (ring 1 turns at 0.56 of the wall" in text
    assert "lambda 0.048 -> 0.025" in text and "gamma per wall radian 753 -> 872" in text
    assert "rings 2..N 0.039 -> 0.027 d" in text and "fails for 1 of 2" in text
    assert "no verdict" not in text
    g.slip["replicas"] = [_row()]
    g.slip["rows"] = {"total": Interval(1.09, 0.65, 1.41), "m_dynamics": Interval(0.64, -0.01, 1.12)}
    text = slip_sentence(g)
    assert "ln MSE_STZ/MSE_relax 1.43 -> 1.09 [0.65, 1.41]" in text and "m dynamics 1.23 -> 0.64 [-0.01, 1.12]" in text
    # a slip fit twice as bad on the displacements is flagged as no verdict
    g.slip["replicas"] = [_row(displacement_rms_d=0.09)]
    assert "more than twice" in slip_sentence(g) and "no verdict" in slip_sentence(g)
    assert slip_sentence(SimpleNamespace(slip=None)) == ""


def test_the_slip_section_tables_the_parameters_with_their_errors():
    from types import SimpleNamespace

    from compare.models.decompose import Interval
    from compare.report.sections_models import section_slip

    class Doc:
        def __init__(self):
            self.out = []

        def h(self, level, text):
            self.out.append(text)

        def p(self, text):
            self.out.append(text)

        def table(self, header, rows):
            self.out.append((header, rows))

    rows = {k: Interval(1.0, 0.5, 1.5) for k in ("total", "flow", "amplitude", "m_dynamics", "m_dynamics_fabric")}
    g = SimpleNamespace(label="1 mm", slip={"replicas": [_row()], "rows": rows, "rows_no_slip": rows, "n_boot": 10})
    doc = Doc()
    section_slip(doc, SimpleNamespace(groups=[g]))
    header, body = doc.out[2]
    assert "gamma per wall radian" in header
    assert body[0][2] == "0.048 +- 0.0015 -> 0.025 +- 0.0012" and body[0][1] == "0.540 / 0.560"
    assert len(doc.out[3][1]) == 5


def test_a_replica_without_ring_data_is_reported_and_leaves_no_slip_verdict(tmp_path):
    from types import SimpleNamespace

    from compare.study.slip import slip_variant
    fit = SimpleNamespace(values={"lam": 0.05, "gamma": 700.0, "zeta": 100.0, "mu_over_sf": 80.0})
    ra = SimpleNamespace(name="r1", fit=fit, data=None, disp=None, rings=None)
    g = SimpleNamespace(mverdict=SimpleNamespace(rows={"total": 1.0}), runs=[ra], n=1)
    out = slip_variant(g, tmp_path, {})
    assert out["rows"] is None and out["method"] == "ring-1 drive"
    assert "no displacement or ring table" in out["replicas"][0]["error"] and out["replicas"][0]["lam_no_slip"] == 0.05
    assert slip_variant(SimpleNamespace(mverdict=None), tmp_path, {}) is None


def test_ring_rates_are_ring_1s_rotation_per_wall_rotation_over_the_phase_before_and_the_reversal():
    from types import SimpleNamespace

    from compare.models.ring_drive import boundary_map
    from compare.study.slip import ring_rates
    # prepare 0.5 rad, stop, restart 0.1, stop, reverse 0.2 (1e-4 rad per step); ring 1 at 0.6 then 0.5 of the wall
    segments, clocks = [-0.5, "stop", -0.1, "stop", 0.2], [0, 5000, 5500, 6500, 7000, 9000]
    phases = [{"kind": "stop" if s == "stop" else "shear", "step_start": a, "step_end": b}
              for s, a, b in zip(segments, clocks[:-1], clocks[1:])]
    frames = np.arange(7000, 9001, 100)
    bm = boundary_map(segments, clocks, [0.6, 0.6], frames, 0.5 * (frames - 7000) * 1e-4)
    ra = SimpleNamespace(proto=SimpleNamespace(phases=phases, phase_before=phases[2], i_rev=4))
    assert ring_rates(ra, bm) == pytest.approx({"f_before": 0.6, "f_reversal": 0.5})
