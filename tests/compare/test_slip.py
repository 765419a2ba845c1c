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



def test_the_slip_sentence_says_what_moved_and_which_fits_failed():
    from types import SimpleNamespace

    from compare.models.decompose import Interval
    from compare.report.sections_models import slip_sentence
    base = {"f": 0.5, "lam_no_slip": 0.049, "gamma_no_slip": 711.0, "zeta_no_slip": 95.0, "mu_over_sf_no_slip": 76.0,
            "displacement_rms_d_no_slip": 0.045}
    ok = {**base, "replica": "r1", "lam": 0.028, "gamma": 433.0, "zeta": 1.0, "mu_over_sf": 247.0,
          "displacement_rms_d": 0.38}
    bad = {**base, "replica": "r2", "error": "singular Jacobian"}
    g = SimpleNamespace(slip={"replicas": [ok, bad], "rows": None, "rows_no_slip": {"total": Interval(1.5, 1.2, 1.9)},
                              "n_boot": 10})
    text = slip_sentence(g)
    assert "lambda 0.049 -> 0.028" in text and "0.045 -> 0.38 d" in text and "fails for 1 of 2" in text
    g.slip["replicas"] = [ok]
    g.slip["rows"] = {"total": Interval(1.0, 0.5, 1.4)}
    assert "ln MSE_STZ/MSE_relax 1.50 -> 1.00 [0.50, 1.40]" in slip_sentence(g)
    # a slip fit 8x worse on the displacements is flagged as no verdict; one as good is not
    assert "in 1 of 1 replicas the slip fit's displacement rms is more than twice" in slip_sentence(g)
    g.slip["replicas"] = [{**ok, "displacement_rms_d": 0.05}]
    assert "no verdict" not in slip_sentence(g)
    assert slip_sentence(SimpleNamespace(slip=None)) == ""
