"""Kinematically driven STZ and the relax null on strain histories: the exact update against a fine-step ODE,
the flip formula, the backward-increment rule, and the coverage of the relax null's eps_c interval."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from compare.models import kinematic as K


def test_exact_step_matches_the_ode_at_constant_stress_for_any_step():
    # dm/d eps = (1 - s m)/lambda at constant s; steps up to 50 lambda (an explicit step would blow up)
    lam = 0.03
    for s in (2.0, 1.0, 0.4, 1e-9, 0.0):
        for d in (1e-4, 0.01, 1.5):
            ode = solve_ivp(lambda e, m, s=s: (1 - s * m) / lam, (0, d), [-0.7], rtol=1e-11, atol=1e-13)
            assert K.stz_step(-0.7, s, d, lam) == pytest.approx(ode.y[0, -1], abs=1e-8)


def test_kinematic_m_converges_to_the_ode_with_a_stress_history():
    # s varies along the strain; the midpoint stress per increment is second order in the frame spacing
    lam, m0 = 0.04, -0.8
    s_of = lambda e: 0.6 + 20.0 * e  # noqa: E731
    ode = solve_ivp(lambda e, m: (1 - s_of(e) * m) / lam, (0, 0.1), [m0], rtol=1e-11, atol=1e-13)
    errs = []
    for n in (11, 21, 41):
        e = np.linspace(0, 0.1, n)
        m = K.kinematic_m(e, s_of(e), m0, lam)
        errs.append(abs(m[-1, 0] - ode.y[0, -1]))
    assert errs[2] < 1e-3
    assert errs[0] / errs[1] > 3.0 and errs[1] / errs[2] > 3.0     # second order: ratio ~4


def test_flip_at_constant_stress_is_lambda_ln_1_minus_s_m0_over_s():
    lam, s, m0 = 0.035, 1.3, -1 / 1.3
    e_flip = lam / s * math.log(1 - s * m0)
    e = np.linspace(0, 3 * e_flip, 301)
    m = K.kinematic_m(e, np.full_like(e, s), m0, lam)[:, 0]
    i = np.nonzero(m > 0)[0][0]
    x = e[i - 1] - m[i - 1] * (e[i] - e[i - 1]) / (m[i] - m[i - 1])
    assert x == pytest.approx(e_flip, rel=1e-4)
    assert m[-1] == pytest.approx(1 / s + (m0 - 1 / s) * math.exp(-s * e[-1] / lam))


def test_m_never_passes_sign_s_in_a_jammed_ring():
    # s < 1: the fixed point 1/s is beyond 1; eq. 19 stops the flow at m = 1, so m saturates
    e = np.linspace(0, 1.0, 50)
    m = K.kinematic_m(e, np.full_like(e, 0.5), -1.0, 0.02)
    assert m.max() == 1.0 and np.all(np.diff(m[:, 0]) >= 0)


def test_backward_increments_signed_cancel_noise_hold_rectifies_it():
    rng = np.random.default_rng(1)
    e = 0.01 + 0.004 * rng.standard_normal(200)   # noise around a plateau
    e[0] = 0.0
    s = np.full_like(e, 1.5)
    signed = K.kinematic_m(e, s, -0.6, 0.03)[:, 0]
    hold = K.kinematic_m(e, s, -0.6, 0.03, backward="hold")[:, 0]
    exact = 1 / 1.5 + (-0.6 - 1 / 1.5) * np.exp(-1.5 * e / 0.03)
    assert np.allclose(signed, exact, atol=1e-12)          # a state function of the signed strain
    assert hold[-1] > 0.6                                  # the rectified clock ran far past the plateau
    with pytest.raises(ValueError, match="backward"):
        K.kinematic_m(e, s, -0.6, 0.03, backward="abs")


def test_plastic_strain_removes_the_elastic_swing_of_the_reversal():
    eps = np.array([[0.0], [0.02], [0.05]])
    s = np.array([[-1.0], [0.5], [1.0]])
    pl = K.plastic_strain(eps, s, 100.0)
    assert pl[:, 0] == pytest.approx([0.0, 0.02 - 0.015, 0.05 - 0.02])
    assert K.plastic_strain(eps, s, 100.0, s_ref=[-1.2])[0, 0] == pytest.approx(-0.002)


def test_signed_local_strain_of_a_rigid_rotation_is_zero_and_of_couette_is_right():
    r = np.linspace(0.1, 0.14, 9)
    phi = np.vstack([np.full_like(r, 0.3), 0.01 * (r[-1] ** 2 / r ** 2 - 1)])
    eps = K.local_strain_signed(r, phi)
    assert np.allclose(eps[0], 0, atol=1e-14)
    assert np.allclose(eps[1], 0.01 * r[-1] ** 2 / r ** 2, rtol=1.5e-2)  # -(r/2) d/dr of c/r^2 = c/r^2 (FD error ~1 %)


def test_relax_clock_from_signed_strain_does_not_accumulate_noise():
    rng = np.random.default_rng(2)
    e = np.clip(np.linspace(0, 0.05, 100), None, 0.02)[:, None] + 0.003 * rng.standard_normal((100, 1))
    assert K.relax_clock(e).max() < 0.03
    assert K.relax_clock(e, "ratchet")[-1, 0] == K.relax_clock(e).max()
    assert np.abs(np.diff(e, axis=0)).sum() > 0.3       # the old clock: sum |increments|, 10x the strain


def _relax_set(rng, eps_c=0.03, sigma=0.05, n_f=20, n_r=6):
    g = np.linspace(0, 0.12, n_f)[:, None] * np.linspace(1.0, 0.3, n_r)[None]
    m_pre = -np.linspace(0.6, 1.0, n_r)
    return g, m_pre, K.relax(m_pre, -m_pre, g, eps_c) + sigma * rng.standard_normal(g.shape)


def test_fit_eps_c_interval_covers_the_truth_at_the_nominal_rate():
    rng = np.random.default_rng(3)
    hits = 0
    for _ in range(200):
        g, m_pre, y = _relax_set(rng)
        hits += K.fit_eps_c(y, m_pre, -m_pre, g).covers(0.03)
    assert 180 <= hits <= 198, hits            # 95 % nominal: 90-99 % of 200 (measured 194)


def test_cluster_robust_interval_is_wider_with_frame_correlated_noise():
    rng = np.random.default_rng(4)
    g, m_pre, _ = _relax_set(rng)
    y = K.relax(m_pre, -m_pre, g, 0.03) + 0.05 * rng.standard_normal((g.shape[0], 1))  # shared per frame
    iid = K.fit_eps_c(y, m_pre, -m_pre, g)
    clu = K.fit_eps_c(y, m_pre, -m_pre, g, block=2)
    assert clu.se_log > 1.5 * iid.se_log and clu.n_cluster == 10


def test_fit_lambda_recovers_lambda_from_a_kinematic_series():
    rng = np.random.default_rng(5)
    e = np.linspace(0, 0.15, 30)[:, None] * np.linspace(1.0, 0.2, 6)[None]
    s = np.broadcast_to(np.linspace(1.8, 0.6, 6), e.shape)
    m0 = -np.minimum(1, 1 / s[0])
    y = K.kinematic_m(e, s, m0, 0.037) + 0.03 * rng.standard_normal(e.shape)
    fit = K.fit_lambda(y, e, s, m0)
    assert fit.covers(0.037) and fit.hi / fit.lo < 1.3


def test_local_stress_is_the_wall_stress_times_the_stress_law_shape():
    import stz
    cell = stz.CouetteCell(0.1, 0.14)
    r = np.array([0.1, 0.12, 0.14])
    s = K.local_stress([-1.0, 2.0], r, stz.Params(stress_law="power", k=2.14), cell)
    assert s.shape == (2, 3) and s[1] == pytest.approx(2.0 * (0.1 / r) ** 2.14) and s[0, 0] == -1.0


def test_kinematic_m_along_the_model_own_creep_strain_reproduces_its_m():
    # stz.steady.creep solves eqs. 19-20 in time at constant s; m as a function of its eps must be ours
    import stz
    for s, zeta in ((0.7, 3.0), (1.6, 30.0)):     # m runs -0.9 -> 0.44 (jammed, past the flip) and -> 1/s
        eps, m = stz.steady.creep(s, -0.9, 0.04, 18000.0, zeta, np.linspace(0, 2e-3, 200))
        assert K.kinematic_m(eps, np.full_like(eps, s), -0.9, 0.04)[:, 0] == pytest.approx(m, abs=1e-9)
        if s < 1:     # and the flip comes before eq. 21's final strain
            assert 0.04 / s * np.log(1 + 0.9 * s) < stz.steady.eps_inf(s, -0.9, 0.04)


def test_mirror_symmetry_of_the_drive_sign():
    # the paper's sign rule (stz.steady): s -> -s, m -> -m, eps -> -eps leaves eq. 20 unchanged
    e = np.linspace(0, 0.1, 30)[:, None]
    m = K.kinematic_m(e, np.full_like(e, 1.3), -0.7, 0.03)
    assert K.kinematic_m(-e, np.full_like(e, -1.3), 0.7, 0.03) == pytest.approx(-m)
    assert K.kinematic_m(-e, np.full_like(e, -1.3), 0.7, 0.03, backward="hold") == pytest.approx(-m)
