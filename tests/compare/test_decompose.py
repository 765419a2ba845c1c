"""Synthetic truth for the decomposition: STZ dynamics along a deliberately wrong flow field must be charged
to flow, a pure strain memory to the m dynamics, a wrong steady amplitude to amplitude; the paired interval
and its bootstrap."""
import numpy as np
import pytest

from compare.models import decompose as D
from compare.models import kinematic as K

R = np.linspace(0.105, 0.14, 8)
S = 2.4 * (R[0] / R) ** 2.14                    # reversal stress per ring: 2.4 at the wall, ~1.3 outside
M_PRE = -np.minimum(1.0, 1.0 / S)               # STZ's steady m before the reversal (prepared negative)
LAM = 0.035


def _flow(n_f=40):
    """Measured plastic strain since the reversal [frame, ring]: localised at the inner wall."""
    t = np.linspace(0, 1, n_f)[:, None]
    return 0.25 * t * np.exp(-(R - R[0]) / 0.012)[None]


def _world(truth: str, rng, n_rep=3, noise=0.02):
    """Per replica: m_dem and the four predictions (stz, kin_own, kin, relax), each model fitted as the
    pipeline would (lambda to the fabric along the measured flow, eps_c to the fabric)."""
    out = {k: [] for k in ("m_dem", "stz", "kin_own", "kin", "relax", "m_pre", "m_stz_ss")}
    for _ in range(n_rep):
        e_true = _flow() * np.exp(0.05 * rng.standard_normal())          # packings differ a little
        s = np.broadcast_to(S, e_true.shape)
        # strain noise matters: at s ~ 2, lambda ~ 0.035 an error of 0.002 in eps_pl moves m by ~0.1 early on
        e_meas = e_true + 0.0005 * rng.standard_normal(e_true.shape)
        m_stz_ss = M_PRE.copy()
        if truth == "memory":
            m = K.relax(M_PRE, -M_PRE, e_true, 0.03)
        else:
            m = K.kinematic_m(e_true, s, M_PRE, LAM)
        if truth == "amplitude":
            m_stz_ss = np.clip(1.6 * M_PRE, -1.0, None) * np.linspace(1.0, 0.5, R.size)
        m_dem = m + noise * rng.standard_normal(m.shape)
        e_stz = e_true * (np.linspace(0.3, 4.0, R.size) if truth == "flow" else 1.0)
        lam = K.fit_lambda(m_dem, e_meas, s, M_PRE).value
        ec = K.fit_eps_c(m_dem, M_PRE, -M_PRE, K.relax_clock(e_meas)).value
        for k, v in (("m_dem", m_dem), ("stz", K.kinematic_m(e_stz, s, m_stz_ss, lam)),
                     ("kin_own", K.kinematic_m(e_meas, s, m_stz_ss, lam)),
                     ("kin", K.kinematic_m(e_meas, s, M_PRE, lam)),
                     ("relax", K.relax(M_PRE, -M_PRE, K.relax_clock(e_meas), ec)), ("m_pre", M_PRE),
                     ("m_stz_ss", m_stz_ss)):
            out[k].append(v)
    return out


def _decompose(w, **kw):
    return D.decompose(w["m_dem"], w["stz"], w["kin"], w["relax"], w["m_pre"], w["m_stz_ss"],
                       kin_own=w["kin_own"], n_boot=400, **kw)


def test_stz_along_a_wrong_flow_is_charged_to_flow():
    dec = _decompose(_world("flow", np.random.default_rng(11)))
    assert dec.charged == "flow", dec.sentence
    assert dec.rows["flow"].lo > 0.5
    assert dec.rows["amplitude"].point == pytest.approx(0.0, abs=1e-12)
    assert dec.rows["m_dynamics"].hi < 0          # the true dynamics beat the generic memory: no m loss
    parts = sum(dec.rows[k].point for k in ("flow", "amplitude", "m_dynamics"))
    assert parts == pytest.approx(dec.rows["total"].point)          # the split is exact


def test_a_pure_strain_memory_is_charged_to_the_m_dynamics():
    dec = _decompose(_world("memory", np.random.default_rng(12)))
    assert dec.charged == "m_dynamics", dec.sentence
    assert dec.rows["m_dynamics"].lo > 0
    assert abs(dec.rows["flow"].point) < 0.2 * dec.rows["m_dynamics"].point   # the right flow: no flow loss


def test_a_wrong_steady_amplitude_is_charged_to_amplitude():
    dec = _decompose(_world("amplitude", np.random.default_rng(13)))
    assert dec.charged == "amplitude", dec.sentence
    assert dec.rows["amplitude"].lo > 0
    assert dec.bias_share["stz"].point > dec.bias_share["kin"].point


def test_without_kin_own_flow_and_amplitude_merge():
    w = _world("flow", np.random.default_rng(14))
    dec = D.decompose(w["m_dem"], w["stz"], w["kin"], w["relax"], w["m_pre"], w["m_stz_ss"], n_boot=100)
    assert "flow+amplitude" in dec.rows and "flow" not in dec.rows
    assert dec.charged == "flow+amplitude"


def test_bias_share_is_the_ring_mean_error_part_of_the_mse():
    d = [np.zeros((4, 2))]
    pred = [np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 2.0], [1.0, -2.0]])]     # ring 0 offset, ring 1 transient
    dec = D.decompose(d, pred, pred, [np.full((4, 2), 0.5)], [np.ones(2)], [np.ones(2)], n_boot=20)
    assert dec.mse["stz"] == pytest.approx((4 * 1 + 8) / 8)
    assert dec.bias_share["stz"].point == pytest.approx(4 / 12)


def test_paired_interval_covers_zero_for_equal_models_and_excludes_it_for_a_worse_one():
    rng = np.random.default_rng(15)
    a = [rng.chisquare(1, 60) for _ in range(3)]
    b = [rng.chisquare(1, 60) for _ in range(3)]
    same = D.paired_interval(a, b, n_boot=500)
    assert same.lo < 0 < same.hi
    worse = D.paired_interval([2 * x for x in a], a, n_boot=500)
    assert worse.point == pytest.approx(np.log(2)) and worse.lo == pytest.approx(np.log(2))
    diff = D.paired_interval([x + 1 for x in a], a, kind="difference", block=5, n_boot=200)
    assert diff.point == pytest.approx(1.0) and diff.covers(1.0)
    with pytest.raises(ValueError, match="same frames"):
        D.paired_interval(a, [x[:-1] for x in a])


def test_bootstrap_draws_keep_frame_counts_and_blocks():
    draws = D.bootstrap_draws([10, 7], block=3, n_boot=5, seed=1)
    for pick in draws:
        assert len(pick) == 2
        for i, ix in pick:
            assert ix.size == (10, 7)[i] and ix.max() < (10, 7)[i]
    assert D.default_block(27) == 3


def _ar1(rng, n, phi):
    z = np.empty(n)
    z[0] = rng.standard_normal()
    for t in range(1, n):
        z[t] = phi * z[t - 1] + np.sqrt(1 - phi ** 2) * rng.standard_normal()
    return z


def test_paired_log_ratio_interval_covers_the_true_ratio_with_correlated_frames():
    # per-frame losses with AR(1) memory (phi 0.6); E[loss_a]/E[loss_b] = 1.5 exactly. The decomposition's rows
    # use the same draws. Measured: 178/200 with one replica (the block percentile interval under-covers a
    # little at 150 frames), 193/200 with three (300 draws each; about 50 s, not run here).
    hits = 0
    for k in range(200):
        rng = np.random.default_rng(k)
        b = [_ar1(rng, 150, 0.6) ** 2]
        a = [b[0] + 0.5 * _ar1(rng, 150, 0.6) ** 2]
        hits += D.paired_interval(a, b, block=8, n_boot=200, seed=k).covers(np.log(1.5))
    assert 170 <= hits <= 198, hits


def test_refit_in_every_draw_feeds_the_fitting_uncertainty_into_the_intervals():
    rng = np.random.default_rng(16)
    w = _world("memory", rng)
    n_frames = [d.shape[0] for d in w["m_dem"]]
    e_meas = [_flow() for _ in n_frames]       # the measured strain the refit drives the models with
    s = np.broadcast_to(S, e_meas[0].shape)
    calls = []
    lam0 = K.fit_lambda_replicas([(d, e, s, M_PRE) for d, e in zip(w["m_dem"], e_meas)]).value
    ec0 = K.fit_eps_c_replicas([(d, M_PRE, -M_PRE, e) for d, e in zip(w["m_dem"], e_meas)]).value

    def refit(pick):      # within a factor 3 of the full-data values: a draw cannot move them further
        fw = D.draw_weights(pick, n_frames)
        calls.append(sum(x.sum() for x in fw))
        lam = K.fit_lambda_replicas([(d, e, s, M_PRE) for d, e in zip(w["m_dem"], e_meas)], frame_weights=fw,
                                    bounds=(lam0 / 3, 3 * lam0)).value
        ec = K.fit_eps_c_replicas([(d, M_PRE, -M_PRE, e) for d, e in zip(w["m_dem"], e_meas)], frame_weights=fw,
                                  bounds=(ec0 / 3, 3 * ec0)).value
        kin = [K.kinematic_m(e, s, M_PRE, lam) for e in e_meas]
        return {"stz": w["stz"], "kin": kin, "kin_own": kin, "relax": [K.relax(M_PRE, -M_PRE, e, ec) for e in e_meas]}

    fixed = _decompose(w)
    dec = D.decompose(w["m_dem"], w["stz"], w["kin"], w["relax"], w["m_pre"], w["m_stz_ss"], kin_own=w["kin_own"],
                      n_boot=20, refit=refit)
    assert len(calls) == 20 and all(c == sum(n_frames) for c in calls)
    assert dec.charged == "m_dynamics" and dec.rows["m_dynamics"].lo > 0
    assert dec.rows["m_dynamics"].point == pytest.approx(fixed.rows["m_dynamics"].point)


def test_zero_frame_weights_drop_frames_from_a_fit():
    rng = np.random.default_rng(17)
    g = np.linspace(0, 0.12, 20)[:, None] * np.linspace(1.0, 0.3, 4)[None]
    pre = -np.linspace(0.6, 1.0, 4)
    y = K.relax(pre, -pre, g, 0.03) + 0.03 * rng.standard_normal(g.shape)
    fw = np.r_[np.ones(12), np.zeros(8)]
    a = K.fit_eps_c_replicas([(y, pre, -pre, g)], frame_weights=[fw])
    b = K.fit_eps_c(y[:12], pre, -pre, g[:12])
    assert a.value == pytest.approx(b.value, rel=1e-5) and a.se_log == pytest.approx(b.se_log, rel=1e-3)
    assert D.draw_weights([(1, np.array([0, 0, 2]))], [2, 3])[1].tolist() == [2, 0, 1]
