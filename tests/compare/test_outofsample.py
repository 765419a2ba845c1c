"""Leave-one-replica-out fits: the left-out replica never enters its own parameter."""
import numpy as np
import pytest

from compare.models import kinematic as K
from compare.models import outofsample as O


def test_leave_one_out_never_trains_on_the_scored_replica():
    seen = []
    res = O.leave_one_out(4, lambda tr: seen.append(tuple(tr)) or sum(tr), lambda i, p: p)
    assert seen == [(1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2)]
    assert [r.score for r in res] == [6, 5, 4, 3]
    with pytest.raises(ValueError, match=">= 2"):
        O.leave_one_out(1, lambda tr: 0, lambda i, p: 0)


def test_loo_a_star_uses_the_others_scale():
    m = [np.array([-1.0, -0.5])] * 3
    a = [0.1 * m[0], 0.2 * m[0], 0.3 * m[0]]
    assert O.loo_a_star(a, m) == pytest.approx([0.25, 0.2, 0.15])


def _relax_reps(rng, eps_cs):
    reps = []
    for ec in eps_cs:
        g = np.linspace(0, 0.12, 25)[:, None] * np.linspace(1.0, 0.3, 5)[None]
        pre = -np.linspace(0.6, 1.0, 5)
        reps.append((K.relax(pre, -pre, g, ec) + 0.03 * rng.standard_normal(g.shape), pre, -pre, g))
    return reps


def test_loo_eps_c_out_of_sample_scores_are_worse_for_an_outlying_replica():
    reps = _relax_reps(np.random.default_rng(21), [0.03, 0.03, 0.03, 0.09])
    res = O.loo_eps_c(reps)
    assert res[3].param.value < 0.045 < K.fit_eps_c(*reps[3]).value      # fitted without the outlier
    in_sample = np.mean((K.relax(reps[3][1], reps[3][2], reps[3][3], K.fit_eps_c(*reps[3]).value) - reps[3][0]) ** 2)
    assert res[3].score > 1.5 * in_sample


def test_loo_lambda_recovers_a_shared_lambda():
    rng = np.random.default_rng(22)
    reps = []
    for _ in range(3):
        e = np.linspace(0, 0.15, 20)[:, None] * np.linspace(1.0, 0.2, 5)[None]
        s = np.broadcast_to(np.linspace(1.8, 0.6, 5), e.shape)
        m0 = -np.minimum(1, 1 / s[0])
        reps.append((K.kinematic_m(e, s, m0, 0.037) + 0.03 * rng.standard_normal(e.shape), e, s, m0))
    res = O.loo_lambda(reps, block=4)
    for r in res:
        assert r.param.covers(0.037) and r.param.n_cluster == 10
        assert r.score == pytest.approx(0.03 ** 2, rel=0.4)
