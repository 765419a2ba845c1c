"""Why STZ loses to the relax null: the loss split into flow, amplitude and m-dynamics parts (no I/O).

Four predictions of m on the same (frame, ring) points after the reversal, each replica's m_DEM = a_rt / a*:

    stz        the fitted STZ model, its own flow and its own steady amplitude;
    kin_own    kinematically driven STZ (eq. 18/20 along the MEASURED plastic strain) from STZ's own steady m;
    kin        the same from the measured steady m_pre (the DEM's per-ring amplitude);
    relax      the relax null on the measured strain (per-ring m_pre, m_post = -m_pre, one eps_c).

The loss L = ln(MSE_stz / MSE_relax) telescopes exactly (each step changes one thing):

    L = ln(MSE_stz/MSE_kin_own)   flow:       STZ's predicted strain -> the measured strain
      + ln(MSE_kin_own/MSE_kin)   amplitude:  STZ's steady m profile -> the measured per-ring m_pre
      + ln(MSE_kin/MSE_relax)     m dynamics: eq. 20's stress-dependent memory -> a generic strain memory.

Without kin_own the first two merge into "flow + amplitude". Two descriptive rows beside them:
"transient (normalised)" compares the per-ring normalised transients m/|m_pre| (DEM, relax) against
m_STZ/|m_STZ,steady| (amplitude removed from both sides), and each model's MSE is split exactly into a steady
bias (the ring's mean error over the frames, squared, averaged) and the transient remainder.

Intervals: one circular block bootstrap over frames within replicas (replicas resampled too when there are
>= 2), the SAME draws for every row, so the rows of one draw add up to its total; log ratios of positive MSEs
(``paired_interval`` for any pair). Positive part = that step makes the prediction worse.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

PARTS = ("flow", "amplitude", "m_dynamics")


@dataclass(frozen=True)
class Interval:
    """Point value (full data) with a two-sided bootstrap percentile interval."""

    point: float
    lo: float
    hi: float
    level: float = 0.95
    method: str = ""

    def covers(self, x: float) -> bool:
        return bool(self.lo <= x <= self.hi)

    @property
    def excludes_zero(self) -> bool:
        return bool(self.lo > 0 or self.hi < 0)


def default_block(n_frames: int) -> int:
    """Frames per block when the caller has no estimate: n^(1/3), rounded up (pass the Politis-White length
    of the loss differential when it is known)."""
    return max(1, math.ceil(n_frames ** (1.0 / 3.0)))


def bootstrap_draws(n_frames, block=None, n_boot: int = 2000, seed=0) -> list:
    """n_boot draws, each a list of (replica, frame indices): replicas with replacement (>= 2 replicas), then
    circular blocks of `block` frames within each drawn replica (block: one per replica, or one for all)."""
    n_frames = [int(n) for n in n_frames]
    if not n_frames or min(n_frames) < 1:
        raise ValueError(f"bootstrap_draws: frame counts {n_frames}; every replica needs >= 1 frame")
    if block is None:
        blocks = [default_block(n) for n in n_frames]
    else:
        blocks = list(np.broadcast_to(np.asarray(block, float), (len(n_frames),)))
    blocks = [min(max(1, math.ceil(b)), n) for b, n in zip(blocks, n_frames)]
    rng = np.random.default_rng(seed)
    n_rep = len(n_frames)
    draws = []
    for _ in range(int(n_boot)):
        reps = rng.integers(0, n_rep, n_rep) if n_rep >= 2 else np.zeros(1, int)
        pick = []
        for i in reps:
            n, b = n_frames[i], blocks[i]
            starts = rng.integers(0, n, math.ceil(n / b))
            idx = ((starts[:, None] + np.arange(b)[None]) % n).ravel()[:n]
            pick.append((int(i), idx))
        draws.append(pick)
    return draws


def draw_weights(pick, n_frames) -> list:
    """How often a draw picked each frame of each replica ([n_frames[i]] counts; 0 for undrawn replicas):
    the frame_weights with which a refit closure refits eps_c or lambda on that draw."""
    w = [np.zeros(int(n)) for n in n_frames]
    for i, ix in pick:
        w[i] += np.bincount(ix, minlength=w[i].size)
    return w


def _percentile(point, values, level, method) -> Interval:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    q = 0.5 * (1.0 - level)
    lo, hi = np.quantile(v, [q, 1.0 - q]) if v.size else (math.nan, math.nan)
    return Interval(float(point), float(lo), float(hi), level, method)


def _frame_losses(x, name) -> list:
    out = []
    for i, a in enumerate(x):
        a = np.asarray(a, float)
        a = a.mean(axis=1) if a.ndim == 2 else a
        if a.ndim != 1 or not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: replica {i}: expected finite per-frame losses [frame] or [frame, ring]")
        out.append(a)
    return out


def paired_interval(loss_a, loss_b, kind: str = "log_ratio", block=None, n_boot: int = 2000, level=0.95,
                    seed=0) -> Interval:
    """ln(MSE_a / MSE_b) ("log_ratio") or MSE_a - MSE_b ("difference") with a block-bootstrap interval.

    loss_a, loss_b: per replica, the squared errors per frame ([frame], or [frame, ring] averaged over rings)
    of two predictions on the same points; the same resampled frames enter both.
    """
    a = _frame_losses(loss_a, "loss_a")
    b = _frame_losses(loss_b, "loss_b")
    if [x.size for x in a] != [x.size for x in b]:
        raise ValueError("paired_interval: loss_a and loss_b must have the same frames per replica")
    if kind not in ("log_ratio", "difference"):
        raise ValueError(f"paired_interval: kind={kind!r}; choose 'log_ratio' or 'difference'")

    def stat(sa, sb, n):
        if kind == "difference":
            return (sa - sb) / n
        return math.log(sa / sb) if sa > 0 and sb > 0 else math.nan

    n_all = sum(x.size for x in a)
    point = stat(sum(x.sum() for x in a), sum(x.sum() for x in b), n_all)
    vals = []
    for pick in bootstrap_draws([x.size for x in a], block, n_boot, seed):
        vals.append(stat(sum(a[i][ix].sum() for i, ix in pick), sum(b[i][ix].sum() for i, ix in pick),
                         sum(ix.size for _, ix in pick)))
    return _percentile(point, vals, level, f"{kind}, circular block bootstrap, {n_boot} draws")


@dataclass
class Decomposition:
    """ln MSE ratios (rows) with intervals, each model's MSE and steady-bias share, and the verdict."""

    rows: dict                       # name -> Interval of a log ratio
    mse: dict                        # model -> pooled MSE
    bias_share: dict                 # model -> Interval of (steady bias / MSE)
    charged: str                     # the part the loss comes from ("flow", ...) or "undetermined"
    n_boot: int
    sentence: str = field(default="")


def _errors(m_dem, preds: dict):
    """Per replica and model: the error e[frame, ring] (pred - m_DEM)."""
    out = {k: [] for k in preds}
    for i, d in enumerate(m_dem):
        d = np.asarray(d, float)
        for k, p in preds.items():
            e = np.asarray(p[i], float) - d
            if e.shape != d.shape or not np.all(np.isfinite(e)):
                raise ValueError(f"decompose: replica {i}: {k} must be finite on m_dem's [frame, ring] {d.shape}")
            out[k].append(e)
    return out


def _sums(err, pick):
    """Sum of squared errors and of the per-ring steady bias n_f * mean_t(e)^2 over the picked frames."""
    sq = sum(float((err[i][ix] ** 2).sum()) for i, ix in pick)
    bias = sum(ix.size * float((err[i][ix].mean(axis=0) ** 2).sum()) for i, ix in pick)
    return sq, bias


def _normalised(m, amp):
    return [np.asarray(x, float) / np.abs(np.asarray(a, float)) for x, a in zip(m, amp)]


def _all_errors(m_dem, preds, m_pre, m_stz_steady):
    """The models' errors and the normalised transients' (stz_n, relax_n) per replica."""
    err = _errors(m_dem, preds)
    d_n = _normalised(m_dem, m_pre)
    err["stz_n"] = [a - b for a, b in zip(_normalised(preds["stz"], m_stz_steady), d_n)]
    err["relax_n"] = [a - b for a, b in zip(_normalised(preds["relax"], m_pre), d_n)]
    return err


def _refitted(refit, pick, preds) -> dict:
    got = refit(pick)
    missing = [k for k in preds if k not in got]
    if missing:
        raise ValueError(f"decompose: refit returned no {missing}; it must return every prediction it is given")
    return {k: list(got[k]) for k in preds}


def _rows_of(sq: dict, has_own: bool) -> dict:
    """The log-ratio rows from the models' summed squared errors (one draw or the full data)."""
    def lr(a, b):
        return math.log(sq[a] / sq[b]) if sq[a] > 0 and sq[b] > 0 else math.nan

    rows = {"total": lr("stz", "relax")}
    if has_own:
        rows["flow"] = lr("stz", "kin_own")
        rows["amplitude"] = lr("kin_own", "kin")
    else:
        rows["flow+amplitude"] = lr("stz", "kin")
    rows["m_dynamics"] = lr("kin", "relax")
    rows["transient_normalised"] = lr("stz_n", "relax_n")
    return rows


def _verdict(rows: dict) -> tuple[str, str]:
    tot = rows["total"]
    if tot.hi < 0:
        return "none", f"STZ beats the relax null (ln MSE_STZ/MSE_relax {tot.point:.2f} [{tot.lo:.2f}, {tot.hi:.2f}])."
    parts = {k: v for k, v in rows.items() if k in (*PARTS, "flow+amplitude") and v.lo > 0}
    if not parts:
        return "undetermined", (f"No part of STZ's loss to relax (ln MSE ratio {tot.point:.2f} [{tot.lo:.2f}, "
                                f"{tot.hi:.2f}]) is resolved: every part's interval includes 0.")
    k = max(parts, key=lambda n: parts[n].point)
    v = parts[k]
    return k, (f"STZ's loss to relax (ln MSE ratio {tot.point:.2f} [{tot.lo:.2f}, {tot.hi:.2f}]) comes mostly "
               f"from {k.replace('_', ' ')} ({v.point:.2f} [{v.lo:.2f}, {v.hi:.2f}]).")


def decompose(m_dem, stz, kin, relax, m_pre, m_stz_steady, kin_own=None, block=None, n_boot: int = 2000,
              level: float = 0.95, seed=0, refit=None) -> Decomposition:
    """The decomposition table (module docstring). Every argument but the scalars is a list with one entry per
    replica: m_dem, stz, kin, relax, kin_own [frame, ring] on the same points; m_pre (the measured steady m
    before the reversal) and m_stz_steady (STZ's steady m there) per ring, nonzero. block: frames per
    bootstrap block (per replica or one for all; default n^(1/3)).
    refit: optional callable(pick) -> {"stz": [...], "kin": [...], "relax": [...](, "kin_own")}, the
    predictions with every fitted parameter (eps_c, lambda_fabric, a*-scaled m_dem excepted) refitted on that
    draw (``draw_weights(pick, n_frames)`` gives the frame weights); its fitting uncertainty then enters the
    intervals. Without it the predictions are held fixed across draws.
    """
    m_dem = list(m_dem)
    has_own = kin_own is not None
    preds = {"stz": list(stz), "kin": list(kin), "relax": list(relax)}
    if has_own:
        preds["kin_own"] = list(kin_own)
    if any(len(v) != len(m_dem) for v in preds.values()) or len(m_pre) != len(m_dem) \
            or len(m_stz_steady) != len(m_dem):
        raise ValueError("decompose: every input needs one entry per replica")
    if any(np.any(np.asarray(a, float) == 0) for a in (*m_pre, *m_stz_steady)):
        raise ValueError("decompose: a steady amplitude (m_pre or m_stz_steady) is 0; drop that ring")
    err = _all_errors(m_dem, preds, m_pre, m_stz_steady)
    n_frames = [np.asarray(d).shape[0] for d in m_dem]
    full = [(i, np.arange(n)) for i, n in enumerate(n_frames)]
    sums = {k: _sums(e, full) for k, e in err.items()}
    n_pts = sum(np.asarray(d).size for d in m_dem)
    point_rows = _rows_of({k: v[0] for k, v in sums.items()}, has_own)
    draws_rows = {k: [] for k in point_rows}
    draws_bias = {k: [] for k in preds}
    for pick in bootstrap_draws(n_frames, block, n_boot, seed):
        e_k = err if refit is None else _all_errors(m_dem, _refitted(refit, pick, preds), m_pre, m_stz_steady)
        s = {k: _sums(e, pick) for k, e in e_k.items()}
        for k, v in _rows_of({k: v[0] for k, v in s.items()}, has_own).items():
            draws_rows[k].append(v)
        for k in preds:
            draws_bias[k].append(s[k][1] / s[k][0] if s[k][0] > 0 else math.nan)
    method = f"ln MSE ratio, circular block bootstrap over frames{', replicas resampled' if len(m_dem) > 1 else ''}"
    rows = {k: _percentile(point_rows[k], draws_rows[k], level, method) for k in point_rows}
    bias = {k: _percentile(sums[k][1] / sums[k][0] if sums[k][0] > 0 else math.nan, draws_bias[k], level,
                           "steady bias / MSE, same draws") for k in preds}
    charged, sentence = _verdict(rows)
    return Decomposition(rows, {k: sums[k][0] / n_pts for k in preds}, bias, charged, int(n_boot), sentence)
