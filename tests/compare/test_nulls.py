"""compare.stats.nulls and compare.stats.blockboot: null models for m against the fabric, skill scores, block bootstrap.

Synthetic data with a known truth throughout (fixed seeds): m follows a relaxation in the local strain,
plus AR(1) noise of known size and memory, the kind of frame-to-frame correlation dump frames have.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from compare.stats import blockboot, nulls

N_FRAMES, N_RINGS = 30, 6


def ar1(rng, n, phi, sd, shape=()):
    """Stationary AR(1) noise with marginal standard deviation sd along axis 0."""
    x = np.empty((n, *shape))
    x[0] = rng.normal(0.0, sd, shape)
    e = rng.normal(0.0, sd * np.sqrt(1.0 - phi ** 2), (n, *shape))
    for t in range(1, n):
        x[t] = phi * x[t - 1] + e[t]
    return x


@pytest.fixture
def cell_points():
    """Strain grows fastest in the inner rings; m flips from its prepared (negative) value to the new one."""
    strain = np.outer(np.linspace(0.0, 0.3, N_FRAMES), np.linspace(1.0, 0.1, N_RINGS))
    m_pre = -np.linspace(0.9, 0.5, N_RINGS)
    m_post = -m_pre
    return strain, m_pre, m_post


# --- each null is exact on data built to follow it ------------------------------------------------------------


def test_frozen_and_instant_are_exact_on_their_own_data(cell_points):
    strain, m_pre, m_post = cell_points
    for build, value in ((nulls.frozen, m_pre), (nulls.instant, m_post)):
        data = build(value, N_FRAMES)
        assert data.shape == (N_FRAMES, N_RINGS)
        assert np.array_equal(data, np.broadcast_to(value, data.shape))
        # MSE 0 against itself: no skill can be defined, and the error says why
        with pytest.raises(ValueError, match="reproduces m_dem exactly"):
            nulls.skill(data, data + 0.1, data)


def test_relax_null_recovers_eps_c_and_is_exact(cell_points):
    strain, m_pre, m_post = cell_points
    data = nulls.relax(m_pre, m_post, strain, 0.037)
    eps_c = nulls.fit_eps_c(data, m_pre, m_post, strain)
    assert eps_c == pytest.approx(0.037, rel=1e-3)
    assert np.max(np.abs(nulls.relax(m_pre, m_post, strain, eps_c) - data)) < 1e-3
    # its limits are the other two nulls
    np.testing.assert_allclose(nulls.relax(m_pre, m_post, strain, 1e9), nulls.frozen(m_pre, N_FRAMES), atol=1e-8)
    late = strain > 0
    np.testing.assert_allclose(nulls.relax(m_pre, m_post, strain, 1e-9)[late],
                               nulls.instant(m_post, N_FRAMES)[late])


def test_skill_is_zero_against_itself_and_matches_its_definition(cell_points):
    strain, m_pre, m_post = cell_points
    rng = np.random.default_rng(0)
    data = nulls.relax(m_pre, m_post, strain, 0.05) + rng.normal(0, 0.05, (N_FRAMES, N_RINGS))
    null = nulls.frozen(m_pre, N_FRAMES)
    sk = nulls.skill(data, null, null)
    assert sk.pooled == 0.0 and np.all(sk.per_ring == 0.0)
    model = nulls.relax(m_pre, m_post, strain, 0.06)
    sk = nulls.skill(data, model, null)
    mse_m, mse_n = np.mean((model - data) ** 2), np.mean((null - data) ** 2)
    assert sk.pooled == pytest.approx(1.0 - mse_m / mse_n)
    np.testing.assert_allclose(sk.per_ring, 1.0 - ((model - data) ** 2).mean(0) / ((null - data) ** 2).mean(0))


def test_skill_scores_of_a_null_against_itself_is_exactly_zero(cell_points):
    """The model equal to the null: every bootstrap draw gives 0, so the interval is [0, 0]."""
    strain, m_pre, m_post = cell_points
    rng = np.random.default_rng(1)
    data = nulls.instant(m_post, N_FRAMES) + ar1(rng, N_FRAMES, 0.5, 0.1, (N_RINGS,))
    rep = nulls.Replica(data, nulls.instant(m_post, N_FRAMES), m_pre, m_post, strain)
    res = nulls.skill_scores([rep], n_boot=200, nulls=("instant",)).results["instant"]
    assert res.pooled.mean == 0.0 and res.pooled.lo == 0.0 and res.pooled.hi == 0.0


def test_skill_scores_sees_a_good_model_and_a_frozen_ring(cell_points):
    """Model = the truth the data follow: skill > 0 with an interval above 0 against frozen and instant; in
    the outermost ring, which the data leave frozen (no strain), the model is no better than the frozen null."""
    strain, m_pre, m_post = cell_points
    strain = strain.copy()
    strain[:, -1] = 0.0
    rng = np.random.default_rng(2)
    reps = []
    for i in range(3):
        truth = nulls.relax(m_pre, m_post, strain, 0.05)
        data = truth + ar1(rng, N_FRAMES, 0.6, 0.08, (N_RINGS,))
        reps.append(nulls.Replica(data, truth, m_pre, m_post, strain, name=f"r{i}"))
    report = nulls.skill_scores(reps, n_boot=500, seed=3)
    assert report.n_rep == 3 and len(report.block_length) == 3 and "replicas resampled" in report.method
    for name in ("frozen", "instant"):
        res = report.results[name]
        assert res.pooled.lo > 0.0, (name, format(res.pooled))
        assert res.across_replicas.method == "student-t" and res.across_replicas.n == 3
        assert len(res.per_ring) == N_RINGS and all(1 <= n <= N_FRAMES for n in res.n_eff)
    relax = report.results["relax"]
    assert relax.eps_c == pytest.approx(0.05, rel=0.3)
    # the truth is a relax curve and the null's eps_c is fitted to these very points, so in-sample the null is
    # at least as good as the truth: the model adds nothing over it (skill <= 0, by a little)
    assert -0.1 < relax.pooled.mean <= 0.0
    assert relax.pooled.hi < 0.01
    # the frozen ring: the frozen null is the truth there, so the model gains exactly nothing on it; against
    # the instant null the same ring is where the model gains most
    last = report.results["frozen"].per_ring[-1]
    assert last.mean == last.lo == last.hi == 0.0
    assert report.results["instant"].per_ring[-1].lo > 0.9
    json.dumps(report.to_dict(), allow_nan=False)


def test_a_model_with_ring_dependent_memory_beats_the_relax_null(cell_points):
    """Data whose strain scale differs ring by ring (as a stress-dependent dynamics gives) cannot be fitted by
    the relax null's single eps_c: the model that has the right scales scores > 0 against it, interval too."""
    strain, m_pre, m_post = cell_points
    eps_ring = np.geomspace(0.01, 0.3, N_RINGS)
    truth = m_post + (m_pre - m_post) * np.exp(-strain / eps_ring)
    rng = np.random.default_rng(4)
    reps = [nulls.Replica(truth + ar1(rng, N_FRAMES, 0.6, 0.03, (N_RINGS,)), truth, m_pre, m_post, strain)
            for _ in range(2)]
    res = nulls.skill_scores(reps, n_boot=300, nulls=("relax",), seed=1).results["relax"]
    assert res.pooled.lo > 0.0, format(res.pooled)
    assert eps_ring[0] < res.eps_c < eps_ring[-1]


@pytest.mark.slow     # Monte-Carlo coverage
def test_skill_interval_covers_the_true_skill(cell_points):
    """95 % block-bootstrap intervals of the pooled skill from one replica of 30 strongly correlated frames
    (AR(1), phi = 0.8) cover the population skill 1 - E[MSE_model] / E[MSE_null] in >= 85 of 100 ensembles."""
    strain, m_pre, m_post = cell_points
    truth = nulls.relax(m_pre, m_post, strain, 0.05)
    model = nulls.relax(m_pre, m_post, strain, 0.08)
    sd = 0.5
    rng = np.random.default_rng(5)
    covered = {"frozen": 0, "instant": 0}
    for k in range(100):
        rep = nulls.Replica(truth + ar1(rng, N_FRAMES, 0.8, sd, (N_RINGS,)), model, m_pre, m_post, strain)
        report = nulls.skill_scores([rep], n_boot=400, nulls=("frozen", "instant"), seed=k)
        for name in covered:
            null = nulls.frozen(m_pre, N_FRAMES) if name == "frozen" else nulls.instant(m_post, N_FRAMES)
            s_true = 1.0 - (sd ** 2 + np.mean((model - truth) ** 2)) / (sd ** 2 + np.mean((null - truth) ** 2))
            covered[name] += report.results[name].pooled.covers(s_true)
    print(f"\nskill interval coverage (1 replica, 30 frames, AR(1) 0.8): {covered}")
    assert min(covered.values()) >= 85


def test_local_strain_inverts_the_ring_rotation():
    """eps = c t (r_in / r)^2 gives phi = c t r_in^2 (r^-2 - r_out^-2) (phi = int_r^r_out 2 eps / r' dr')."""
    r_in, r_out = 0.102, 0.146
    r = np.linspace(0.104, 0.144, 12)
    t = np.linspace(0.0, 1.0, 8)[:, None]
    c = 0.3
    phi = c * t * r_in ** 2 * (r ** -2 - r_out ** -2)
    np.testing.assert_allclose(nulls.local_strain(r, phi), c * t * (r_in / r) ** 2, rtol=0.02, atol=1e-12)
    # the clock is the signed strain (>= 0): a rotation that goes back returns it to 0, and noise around a
    # plateau does not advance it (the old |increment| sum grew by the noise at every frame)
    back = np.concatenate([phi, phi[::-1]])
    g = nulls.local_strain(r, back)
    np.testing.assert_allclose(g[-1], 0.0, atol=1e-12)
    assert g.min() >= 0
    rng = np.random.default_rng(0)
    plateau = np.broadcast_to(phi[-1], (200, r.size)) + 1e-4 * rng.standard_normal((200, r.size))
    g = nulls.local_strain(r, plateau)
    assert abs(g[-1].mean() - g[0].mean()) < 5e-3
    with pytest.raises(ValueError, match="strictly increasing"):
        nulls.local_strain(r[::-1], phi)
    with pytest.raises(ValueError, match="12 radii for 5 rings"):
        nulls.local_strain(r, phi[:, :5])


@pytest.mark.slow     # Monte-Carlo coverage
def test_across_replica_skill_interval_covers_the_true_skill(cell_points):
    """Three replicas (30 frames, AR(1) 0.6, sd 0.15): the Student-t interval of the per-replica skills covers
    the population skill in >= 85 of 100 ensembles."""
    strain, m_pre, m_post = cell_points
    truth = nulls.relax(m_pre, m_post, strain, 0.05)
    model = nulls.relax(m_pre, m_post, strain, 0.08)
    sd = 0.15
    rng = np.random.default_rng(6)
    covered = {"frozen": 0, "instant": 0}
    for k in range(100):
        reps = [nulls.Replica(truth + ar1(rng, N_FRAMES, 0.6, sd, (N_RINGS,)), model, m_pre, m_post, strain)
                for _ in range(3)]
        report = nulls.skill_scores(reps, n_boot=20, nulls=("frozen", "instant"), seed=k)
        for name in covered:
            null = nulls.frozen(m_pre, N_FRAMES) if name == "frozen" else nulls.instant(m_post, N_FRAMES)
            s_true = 1.0 - (sd ** 2 + np.mean((model - truth) ** 2)) / (sd ** 2 + np.mean((null - truth) ** 2))
            covered[name] += report.results[name].across_replicas.covers(s_true)
    print(f"\nacross-replica skill coverage (3 replicas, 30 frames, AR(1) 0.6): {covered}")
    assert min(covered.values()) >= 85


# --- block bootstrap ----------------------------------------------------------------------------------------


def test_block_bootstrap_covers_an_ar1_mean_where_the_iid_bootstrap_does_not():
    """AR(1), phi = 0.5, 400 frames, mean 0: the circular block bootstrap (Politis-White block) covers in
    >= 85 of 100 series; resampling frames one by one covers far less (its interval is ~sqrt(3) too narrow)."""
    rng = np.random.default_rng(7)
    cov_block = cov_iid = 0
    blocks = []
    for k in range(100):
        x = ar1(rng, 400, 0.5, 1.0)
        r = blockboot.bootstrap_mean(x, n_boot=1000, seed=k)
        cov_block += r["lo"] <= 0.0 <= r["hi"]
        blocks.append(r["block"])
        r1 = blockboot.bootstrap_mean(x, n_boot=1000, seed=k, block=1)
        cov_iid += r1["lo"] <= 0.0 <= r1["hi"]
    print(f"\nAR(1) mean coverage: block {cov_block}/100 (median block {np.median(blocks)}), iid {cov_iid}/100")
    assert cov_block >= 85
    assert cov_iid < 85


def test_block_length_and_effective_sample_size_follow_the_memory():
    rng = np.random.default_rng(8)
    white = rng.normal(size=1000)
    assert blockboot.block_length(white) <= 2.0
    assert blockboot.effective_sample_size(white) > 700
    b5 = np.median([blockboot.block_length(ar1(rng, 1000, 0.5, 1.0)) for _ in range(20)])
    b9 = np.median([blockboot.block_length(ar1(rng, 1000, 0.9, 1.0)) for _ in range(20)])
    # Politis-White for AR(1): b = (1.5 G^2 / g0^2)^(1/3) n^(1/3), g0 = (1 + phi) / (1 - phi), G = 2 phi / (1 - phi)^2
    # (circular blocks): 13.9 for phi = 0.5, 51.2 for phi = 0.9 at n = 1000; the lag-window estimates land within
    # a factor 1.5 (medians of 20), and the long memory stays below the 3 sqrt(n) = 94.9 cap that would hide it
    def theory(phi):
        g0, big_g = (1 + phi) / (1 - phi), 2 * phi / (1 - phi) ** 2
        return (1.5 * big_g ** 2 / g0 ** 2) ** (1 / 3) * 1000 ** (1 / 3)
    assert theory(0.5) / 1.5 < b5 < theory(0.5) * 1.5
    assert theory(0.9) / 1.5 < b9 < min(theory(0.9) * 1.5, 3.0 * np.sqrt(1000))
    # n_eff for AR(1) is n (1 - phi) / (1 + phi): 333 for phi = 0.5
    ne = np.median([blockboot.effective_sample_size(ar1(rng, 1000, 0.5, 1.0)) for _ in range(20)])
    assert 200 < ne < 500
    assert blockboot.block_length(np.ones(50)) == 1.0 and blockboot.effective_sample_size(np.ones(50)) == 50


def test_block_length_is_archs_politis_white_estimate():
    """The block length is arch's circular Politis-White value (the wiring), also on a short series where the
    hand-written estimate it replaced (M could be 0) gave 3.4 frames for 19 frames of AR(1) 0.7; below arch's
    11-frame minimum it is n^(1/3)."""
    from arch.bootstrap import optimal_block_length
    rng = np.random.default_rng(11)
    for n, phi in ((19, 0.7), (60, 0.5), (400, 0.9)):
        x = ar1(rng, n, phi, 1.0)
        want = max(1.0, float(optimal_block_length(x)["circular"].iloc[0]))
        assert blockboot.block_length(x) == pytest.approx(want, rel=1e-12)
    short = ar1(rng, 8, 0.7, 1.0)
    assert blockboot.block_length(short) == pytest.approx(8 ** (1 / 3))


def test_circular_block_indices_wrap_and_cover_every_frame():
    rng = np.random.default_rng(9)
    idx = blockboot.circular_block_indices(10, 4, 500, rng)
    assert idx.shape == (500, 10) and idx.min() == 0 and idx.max() == 9
    # inside a block the frames are consecutive modulo n
    assert np.all((idx[:, 1:4] - idx[:, 0:3]) % 10 == 1)
    counts = np.bincount(idx.ravel(), minlength=10)
    assert counts.min() > 0.8 * counts.mean()      # wrapping: no frame is under-sampled at the ends


# --- bad input ---------------------------------------------------------------------------------------------------


def test_bad_input_gives_clear_errors(cell_points):
    strain, m_pre, m_post = cell_points
    good = nulls.relax(m_pre, m_post, strain, 0.05)
    with pytest.raises(ValueError, match="1 frame"):
        nulls.Replica(good[:1], good[:1], m_pre, m_post)
    bad = good.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="replica 'a': m_dem: non-finite value at frame 3, ring 2"):
        nulls.Replica(bad, good, m_pre, m_post, name="a")
    with pytest.raises(ValueError, match="m_model has shape"):
        nulls.Replica(good, good[:, :4], m_pre, m_post)
    with pytest.raises(ValueError, match="m_pre: expected one value per ring"):
        nulls.Replica(good, good, m_pre[:3], m_post)
    with pytest.raises(ValueError, match="strain is negative at frame 0, ring 0"):
        nulls.Replica(good, good, m_pre, m_post, -strain - 1e-3)
    rep = nulls.Replica(good + 0.01, good, m_pre, m_post)
    with pytest.raises(ValueError, match="relax null needs every replica's local strain"):
        nulls.skill_scores([rep], nulls=("relax",))
    assert set(nulls.skill_scores([rep], n_boot=50).results) == {"frozen", "instant"}
    with pytest.raises(ValueError, match="n_boot must be >= 10"):
        nulls.skill_scores([rep], n_boot=0)
    with pytest.raises(ValueError, match="unknown null"):
        nulls.skill_scores([rep], nulls=("persistence",))
    other = nulls.Replica(good[:, :4] + 0.01, good[:, :4], m_pre[:4], m_post[:4])
    with pytest.raises(ValueError, match="replica 1 has 4 rings"):
        nulls.skill_scores([rep, other])
    with pytest.raises(ValueError, match="same \\[frame, ring\\] shape"):
        nulls.skill(good, good[:-1], good)
    with pytest.raises(ValueError, match="eps_c"):
        nulls.relax(m_pre, m_post, strain, 0.0)
    with pytest.raises(ValueError, match="1 frame"):
        blockboot.block_length([1.0])
    with pytest.raises(ValueError, match="non-finite value at frame 1"):
        blockboot.bootstrap_mean([1.0, np.inf, 2.0])
