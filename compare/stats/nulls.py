"""Null models for "does m track the fabric", and skill scores against them with block-bootstrap intervals.

All on the same (frame, ring) points after the reversal, in the reversal's sign frame (prepared negative,
reversed positive), with m_DEM = a_rt / a* the fabric's orientation variable and m_STZ the fitted model's:

- frozen:  m stays at its pre-reversal value, m(t, r) = m_pre(r) (no dynamics at all);
- instant: m jumps to its new steady value at the reversal, m(t, r) = m_post(r) (no memory, no transient);
- relax:   m relaxes from the old to the new value with the ring's own (signed, >= 0) local shear strain since
           the reversal, m = m_post + (m_pre - m_post) exp(-gamma_loc / eps_c), one eps_c fitted to the
           fabric over all rings and replicas: a generic strain memory with a fitted scale but no STZ dynamics
           (no stress dependence, no coupling between rings). It contains frozen (eps_c -> inf) and instant
           (eps_c -> 0) as limits, so it is the hardest of the three to beat.

skill = 1 - MSE_model / MSE_null (the mean-squared-error skill score of forecast verification): 1 is perfect,
0 is no better than the null, < 0 is worse. Intervals come from a circular block bootstrap over frames
(``compare.stats.blockboot``), the same resampled frames for model and null, and over replicas as well when there are
several. Pure functions.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

from compare.stats import blockboot
from compare.stats.ensemble import Interval, interval

NULLS = ("frozen", "instant", "relax")
# eps_c search range (strain units): below any resolvable strain to far beyond any run's strain
EPS_C_BOUNDS = (1e-6, 1e3)


# --- the nulls ------------------------------------------------------------------------------------------------


def _frames_rings(a, name: str) -> np.ndarray:
    x = np.asarray(a, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"{name}: expected an array [frame, ring], got shape {x.shape}")
    if x.shape[0] < 2:
        raise ValueError(f"{name}: {x.shape[0]} frame(s) after the reversal; at least 2 are needed")
    if x.shape[1] < 1:
        raise ValueError(f"{name}: no ring")
    bad = np.argwhere(~np.isfinite(x))
    if bad.size:
        f, r = bad[0]
        raise ValueError(f"{name}: non-finite value at frame {f}, ring {r} ({bad.shape[0]} in all); drop empty "
                         f"rings or frames before scoring")
    return x


def _per_ring(a, n_ring: int, name: str) -> np.ndarray:
    x = np.asarray(a, dtype=float).ravel()
    if x.shape != (n_ring,):
        raise ValueError(f"{name}: expected one value per ring ({n_ring}), got shape {np.shape(a)}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: non-finite value for ring {int(np.nonzero(~np.isfinite(x))[0][0])}")
    return x


def frozen(m_pre, n_frames: int) -> np.ndarray:
    """Frozen null: m(t, r) = m_pre(r), the pre-reversal value, at every frame after the reversal."""
    m_pre = np.asarray(m_pre, float).ravel()
    return np.broadcast_to(m_pre, (int(n_frames), m_pre.size)).copy()


def instant(m_post, n_frames: int) -> np.ndarray:
    """Instant null: m(t, r) = m_post(r), the new steady value, from the first frame after the reversal."""
    return frozen(m_post, n_frames)


def relax(m_pre, m_post, strain, eps_c: float) -> np.ndarray:
    """Relax null: m = m_post + (m_pre - m_post) exp(-gamma_loc / eps_c), gamma_loc[frame, ring] the ring's
    local shear strain since the reversal (>= 0, signed: `local_strain`)."""
    eps_c = float(eps_c)
    if not eps_c > 0 or not math.isfinite(eps_c):
        raise ValueError(f"relax: eps_c must be a finite strain > 0, got {eps_c!r}")
    g = np.asarray(strain, float)
    m_pre = np.asarray(m_pre, float).ravel()
    m_post = np.asarray(m_post, float).ravel()
    return m_post + (m_pre - m_post) * np.exp(-g / eps_c)


def local_strain(r, phi) -> np.ndarray:
    """Accumulated local shear strain since the reversal from ring rotations, the relax null's clock.

    r: ring radii (m, increasing); phi[frame, ring]: ring rotation since the reversal (rad, the reversal's sign
    frame). The model's ring rotation is phi(r) = int_r^r_out 2 eps / r' dr' (eq. 17 with the elastic part
    included), so the local strain is eps = -(r / 2) d phi / d r (second-order differences across rings);
    the clock is the SIGNED strain since the reversal, max(eps, 0): a state function of the strain, so noise
    around a plateau cancels (the former clock, the sum of |increments|, grew with the gradients' noise at
    every frame). It includes the elastic strain; ``compare.models.kinematic.relax_clock`` of the plastic
    strain is the primary clock wherever the stress is measured.
    """
    r = np.asarray(r, float).ravel()
    ph = _frames_rings(phi, "phi")
    if r.size != ph.shape[1]:
        raise ValueError(f"local_strain: {r.size} radii for {ph.shape[1]} rings in phi")
    if r.size < 3:
        raise ValueError(f"local_strain: {r.size} ring(s); at least 3 are needed for a radial derivative")
    if not np.all(np.isfinite(r)) or np.any(np.diff(r) <= 0):
        raise ValueError("local_strain: ring radii must be finite and strictly increasing")
    eps = -0.5 * r * np.gradient(ph, r, axis=1, edge_order=2)
    return np.maximum(eps, 0.0)


def _relax_sse(log_eps, m_dem, m_pre, m_post, strain):
    """Sum of squared misfits of the relax null for each log eps_c (vectorised over log_eps)."""
    log_eps = np.atleast_1d(log_eps)
    decay = np.exp(-strain[None] / np.exp(log_eps)[:, None, None])
    pred = m_post[None] + (m_pre - m_post)[None] * decay
    return ((pred - m_dem[None]) ** 2).sum(axis=(1, 2))


def fit_eps_c(m_dem, m_pre, m_post, strain, bounds=EPS_C_BOUNDS, n_grid=46) -> float:
    """Least-squares eps_c of the relax null: one strain scale for all rings (and, stacked, all replicas).

    m_dem, strain: [frame, ring] (replicas may be stacked along frames); m_pre, m_post: per ring or
    broadcastable to m_dem. A coarse log grid first (the misfit need not be unimodal in eps_c), then a bounded
    scalar search in the bracket around the best grid point.
    """
    m_dem = np.asarray(m_dem, float)
    strain = np.asarray(strain, float)
    m_pre = np.broadcast_to(np.asarray(m_pre, float), m_dem.shape)
    m_post = np.broadcast_to(np.asarray(m_post, float), m_dem.shape)
    lo, hi = math.log(bounds[0]), math.log(bounds[1])
    grid = np.linspace(lo, hi, n_grid)
    sse = _relax_sse(grid, m_dem, m_pre, m_post, strain)
    i = int(np.argmin(sse))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, n_grid - 1)]
    res = minimize_scalar(lambda v: float(_relax_sse(v, m_dem, m_pre, m_post, strain)[0]), bounds=(a, b),
                          method="bounded", options={"xatol": 1e-3})
    best = res.x if res.fun <= sse[i] else grid[i]
    return float(math.exp(best))


# --- skill --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Skill:
    """1 - MSE_model / MSE_null, pooled over all points and per ring (nan for a ring the null fits exactly)."""

    pooled: float
    per_ring: np.ndarray
    mse_model: float
    mse_null: float


def skill(m_dem, m_model, m_null) -> Skill:
    """Skill of the model over a null on the same [frame, ring] points: 1 - MSE_model / MSE_null.

    Raises if the null reproduces the data exactly (MSE_null = 0: nothing left for a model to explain).
    """
    d = _frames_rings(m_dem, "m_dem")
    mo = _frames_rings(m_model, "m_model")
    nu = _frames_rings(m_null, "m_null")
    if mo.shape != d.shape or nu.shape != d.shape:
        raise ValueError(f"skill: m_dem {d.shape}, m_model {mo.shape} and m_null {nu.shape} must have the same "
                         f"[frame, ring] shape")
    e_mod = (mo - d) ** 2
    e_nul = (nu - d) ** 2
    mse_mod, mse_nul = float(e_mod.mean()), float(e_nul.mean())
    if mse_nul == 0.0:
        raise ValueError("skill: the null reproduces m_dem exactly (MSE_null = 0); the skill is undefined")
    ring_nul = e_nul.mean(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        per_ring = np.where(ring_nul > 0, 1.0 - e_mod.mean(axis=0) / ring_nul, np.nan)
    return Skill(1.0 - mse_mod / mse_nul, per_ring, mse_mod, mse_nul)


# --- replicas and the bootstrap -------------------------------------------------------------------------------


@dataclass
class Replica:
    """One run's points after the reversal, in the reversal's sign frame.

    m_dem, m_model: [frame, ring]; m_pre: m_DEM per ring in the steady state before the reversal; m_post: the
    new steady value per ring (e.g. the late-time m_DEM, or the model's steady m); strain: [frame, ring]
    local shear strain since the reversal (>= 0: the signed clock of `local_strain`), needed only for the relax null.
    """

    m_dem: np.ndarray
    m_model: np.ndarray
    m_pre: np.ndarray
    m_post: np.ndarray
    strain: np.ndarray | None = None
    name: str = ""

    def __post_init__(self):
        tag = f"replica {self.name!r}: " if self.name else ""
        self.m_dem = _frames_rings(self.m_dem, tag + "m_dem")
        self.m_model = _frames_rings(self.m_model, tag + "m_model")
        if self.m_model.shape != self.m_dem.shape:
            raise ValueError(f"{tag}m_model has shape {self.m_model.shape}, m_dem {self.m_dem.shape}; they must "
                             f"be on the same [frame, ring] points")
        n_ring = self.m_dem.shape[1]
        self.m_pre = _per_ring(self.m_pre, n_ring, tag + "m_pre")
        self.m_post = _per_ring(self.m_post, n_ring, tag + "m_post")
        if self.strain is not None:
            self.strain = _frames_rings(self.strain, tag + "strain")
            if self.strain.shape != self.m_dem.shape:
                raise ValueError(f"{tag}strain has shape {self.strain.shape}, m_dem {self.m_dem.shape}")
            if self.strain.min() < 0:
                f, r = np.argwhere(self.strain < 0)[0]
                raise ValueError(f"{tag}strain is negative at frame {f}, ring {r} ({self.strain[f, r]:g}); give "
                                 f"a clock >= 0, e.g. local_strain (max of the signed strain and 0)")

    @property
    def n_frames(self) -> int:
        return self.m_dem.shape[0]

    @property
    def n_rings(self) -> int:
        return self.m_dem.shape[1]


@dataclass
class SkillResult:
    """Skill of the model against one null.

    pooled: full-data skill (``mean``) with the block-bootstrap percentile interval (frames in blocks, replicas
    resampled too when n_rep >= 2). per_ring: the same per ring. per_replica: each replica's own skill;
    across_replicas: ``ensemble.interval`` of those (Student-t for 2-9 replicas; no interval for one).
    eps_c: the relax null's fitted strain scale (full data), None for the others. n_eff: per replica, the
    effective number of independent frames of the loss differential (MSE_model - MSE_null per frame).
    """

    null: str
    pooled: Interval
    per_ring: list
    per_replica: list
    across_replicas: Interval
    mse_model: float
    mse_null: float
    n_eff: list
    eps_c: float | None = None
    undefined_draws: int = 0

    def to_dict(self) -> dict:
        return {"null": self.null, "pooled": self.pooled.to_dict(), "per_ring": [i.to_dict() for i in self.per_ring],
                "per_replica": [float(v) for v in self.per_replica], "across_replicas": self.across_replicas.to_dict(),
                "mse_model": self.mse_model, "mse_null": self.mse_null, "n_eff": [float(v) for v in self.n_eff],
                "eps_c": self.eps_c, "undefined_draws": self.undefined_draws}


@dataclass
class SkillReport:
    results: dict
    block_length: list          # frames per bootstrap block, per replica
    n_frames: list
    n_rings: int
    n_rep: int
    n_boot: int
    level: float
    method: str = field(default="")

    def to_dict(self) -> dict:
        return {"results": {k: v.to_dict() for k, v in self.results.items()}, "block_length": self.block_length,
                "n_frames": self.n_frames, "n_rings": self.n_rings, "n_rep": self.n_rep, "n_boot": self.n_boot,
                "level": self.level, "method": self.method}


def _null_prediction(name, rep: Replica, eps_c=None) -> np.ndarray:
    if name == "frozen":
        return frozen(rep.m_pre, rep.n_frames)
    if name == "instant":
        return instant(rep.m_post, rep.n_frames)
    if name == "relax":
        return relax(rep.m_pre, rep.m_post, rep.strain, eps_c)
    raise ValueError(f"unknown null {name!r}; choose from {NULLS}")


def _stack(reps, picks):
    """Stack the picked (replica, frame-index) rows: m_dem, m_pre, m_post (per row), strain."""
    d = np.concatenate([reps[r].m_dem[ix] for r, ix in picks])
    pre = np.concatenate([np.broadcast_to(reps[r].m_pre, (ix.size, reps[r].n_rings)) for r, ix in picks])
    post = np.concatenate([np.broadcast_to(reps[r].m_post, (ix.size, reps[r].n_rings)) for r, ix in picks])
    g = np.concatenate([reps[r].strain[ix] for r, ix in picks])
    return d, pre, post, g


def _checked(replicas, nulls, level, n_boot) -> tuple[list, list]:
    """The replicas and nulls of `skill_scores`, checked; ValueError/TypeError naming what is wrong."""
    reps = list(replicas)
    if not reps:
        raise ValueError("skill_scores: no replica")
    if not all(isinstance(r, Replica) for r in reps):
        raise TypeError("skill_scores: replicas must be compare.stats.nulls.Replica")
    n_ring = reps[0].n_rings
    for i, r in enumerate(reps):
        if r.n_rings != n_ring:
            raise ValueError(f"skill_scores: replica {i} has {r.n_rings} rings, replica 0 has {n_ring}")
    has_strain = all(r.strain is not None for r in reps)
    if nulls is None:
        nulls = [n for n in NULLS if n != "relax" or has_strain]
    for n in nulls:
        if n not in NULLS:
            raise ValueError(f"skill_scores: unknown null {n!r}; choose from {NULLS}")
    if "relax" in nulls and not has_strain:
        raise ValueError("skill_scores: the relax null needs every replica's local strain (Replica.strain)")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    if int(n_boot) < 10:
        raise ValueError(f"skill_scores: n_boot must be >= 10 bootstrap draws (2000 for a report), got {n_boot!r}")
    return reps, list(nulls)


def _bootstrap_sums(reps, e_mod, e_nul, nulls, b_int, n_boot, refit_eps_c, seed):
    """Per draw: the model's and each null's squared errors summed per ring, and the points drawn."""
    n_rep, n_ring = len(reps), reps[0].n_rings
    rng = np.random.default_rng(seed)
    sums_mod = np.empty((n_boot, n_ring))
    sums_nul = {n: np.empty((n_boot, n_ring)) for n in nulls}
    counts = np.empty(n_boot)
    for k in range(n_boot):
        chosen = rng.integers(0, n_rep, n_rep) if n_rep >= 2 else np.zeros(1, int)
        picks = [(int(i), blockboot.circular_block_indices(reps[i].n_frames, b_int[i], 1, rng)[0]) for i in chosen]
        sums_mod[k] = sum(e_mod[i][ix].sum(axis=0) for i, ix in picks)
        counts[k] = sum(ix.size for _, ix in picks)
        for n in nulls:
            if n == "relax" and refit_eps_c:
                d, pre, post, g = _stack(reps, picks)
                ec = fit_eps_c(d, pre, post, g)
                sums_nul[n][k] = ((post + (pre - post) * np.exp(-g / ec) - d) ** 2).sum(axis=0)
            else:
                sums_nul[n][k] = sum(e_nul[n][i][ix].sum(axis=0) for i, ix in picks)
    return sums_mod, sums_nul, counts


def _intervals(full, sums_mod, sums_nul_n, counts, n_rep, level) -> tuple[Interval, list, int]:
    """The pooled and per-ring skill intervals (percentile) of one null from the bootstrap sums, and the
    number of draws without a finite pooled skill."""
    q = 0.5 * (1.0 - level)
    n_boot, n_ring = sums_mod.shape
    with np.errstate(divide="ignore", invalid="ignore"):
        s_pool = 1.0 - sums_mod.sum(axis=1) / sums_nul_n.sum(axis=1)
        s_ring = 1.0 - sums_mod / sums_nul_n
    ok = np.isfinite(s_pool)
    lo, hi = np.quantile(s_pool[ok], [q, 1.0 - q]) if ok.any() else (math.nan, math.nan)
    pooled = Interval(full.pooled, float(lo), float(hi), n_rep, "block-bootstrap", level,
                      float(np.std(s_pool[ok], ddof=1)) if ok.sum() > 1 else math.nan,
                      f"{int(counts.mean())} points per draw")
    per_ring = []
    for j in range(n_ring):
        okj = np.isfinite(s_ring[:, j])
        if not np.isfinite(full.per_ring[j]) or okj.sum() < 0.99 * n_boot:
            per_ring.append(Interval(float(full.per_ring[j]), math.nan, math.nan, n_rep, "undefined", level,
                                     math.nan, "the null fits this ring exactly in some draws"))
            continue
        rl, rh = np.quantile(s_ring[okj, j], [q, 1.0 - q])
        per_ring.append(Interval(float(full.per_ring[j]), float(rl), float(rh), n_rep, "block-bootstrap", level,
                                 float(np.std(s_ring[okj, j], ddof=1))))
    return pooled, per_ring, int((~ok).sum())


def skill_scores(replicas: Sequence[Replica], level: float = 0.95, n_boot: int = 2000, block: float | None = None,
                 nulls: Sequence[str] | None = None, refit_eps_c: bool = True, seed=0) -> SkillReport:
    """Skill of m_model over each null, pooled and per ring, with block-bootstrap intervals.

    replicas: one ``Replica`` per run (all with the same rings; frame counts may differ). nulls: default all
    of NULLS, "relax" only if every replica has a strain. block: frames per block for every replica (default:
    Politis-White on each replica's loss-differential series, the largest over the nulls, rounded up).
    refit_eps_c: refit the relax null's eps_c in every bootstrap draw (its fitting uncertainty enters the
    interval). Each draw resamples the replicas with replacement (n_rep >= 2), then frames in circular blocks
    within each drawn replica; the same frames enter the model's and the null's MSE.
    """
    reps, nulls = _checked(replicas, nulls, level, n_boot)
    n_boot, n_rep, n_ring = int(n_boot), len(reps), reps[0].n_rings
    all_frames = [(i, np.arange(r.n_frames)) for i, r in enumerate(reps)]

    # full-data nulls (eps_c fitted once over everything)
    eps_c = fit_eps_c(*_stack(reps, all_frames)) if "relax" in nulls else None
    preds = {n: [_null_prediction(n, r, eps_c) for r in reps] for n in nulls}
    e_mod = [(r.m_model - r.m_dem) ** 2 for r in reps]
    e_nul = {n: [(p - r.m_dem) ** 2 for p, r in zip(preds[n], reps)] for n in nulls}

    # block length per replica: the most persistent loss differential over the nulls
    if block is None:
        blocks = [max(blockboot.block_length((e_mod[i] - e_nul[n][i]).mean(axis=1)) for n in nulls)
                  for i in range(n_rep)]
    else:
        if not float(block) >= 1:
            raise ValueError(f"skill_scores: block must be >= 1 frame, got {block!r}")
        blocks = [float(block)] * n_rep
    b_int = [min(math.ceil(b), r.n_frames) for b, r in zip(blocks, reps)]
    sums_mod, sums_nul, counts = _bootstrap_sums(reps, e_mod, e_nul, nulls, b_int, n_boot, refit_eps_c, seed)

    method = (f"circular block bootstrap over frames (block = {b_int} frames"
              f"{', Politis-White' if block is None else ''})" + (", replicas resampled" if n_rep >= 2 else "")
              + f", {n_boot} draws, percentile interval")
    d_all = np.concatenate([r.m_dem for r in reps])
    mo_all = np.concatenate([r.m_model for r in reps])
    results = {}
    for n in nulls:
        full = skill(d_all, mo_all, np.concatenate(preds[n]))
        pooled, per_ring, n_undefined = _intervals(full, sums_mod, sums_nul[n], counts, n_rep, level)
        per_rep = [skill(r.m_dem, r.m_model, p).pooled for r, p in zip(reps, preds[n])]
        n_eff = [blockboot.effective_sample_size((e_mod[i] - e_nul[n][i]).mean(axis=1)) for i in range(n_rep)]
        results[n] = SkillResult(n, pooled, per_ring, per_rep, interval(per_rep, level, name=f"skill vs {n}"),
                                 full.mse_model, full.mse_null, n_eff, eps_c if n == "relax" else None, n_undefined)
    return SkillReport(results, blocks, [r.n_frames for r in reps], n_ring, n_rep, n_boot, level, method)
