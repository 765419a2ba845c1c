"""Circular block bootstrap for serially correlated frame series, its automatic block length, and an effective
sample size. Pure functions.

Consecutive dump frames are strongly correlated: resampling frames one by one treats them as independent and
gives intervals that are too narrow. The circular block bootstrap (Politis & Romano 1992) resamples blocks
of ``b`` consecutive frames, wrapping round the end so that every frame is equally likely; ``b`` comes from
the autocorrelation of the series by the automatic rule of Politis & White (2004, Econometric Reviews 23, 53)
with the correction of Patton, Politis & White (2009, ibid. 28, 372), as `arch.bootstrap.optimal_block_length`
implements it:

    b_opt = (2 G^2 / D)^(1/3) n^(1/3),  G = sum_k lam(k/M) |k| R(k),  D = (4/3) (sum_k lam(k/M) R(k))^2,

with R the sample autocovariance, lam the flat-top lag window (1 up to 1/2, then linearly to 0 at 1) and
M = 2 m_hat from the first lag after which K_N autocorrelations in a row are insignificant.
(The hand-written estimate this replaced allowed M = 0 and capped and normalised differently: on 19 frames of
AR(1) 0.7 it gave 3.4 frames where arch gives 1.1.) The effective sample size keeps its own flat-top
long-run variance (`_lag_sums`; arch has none).
"""
from __future__ import annotations

import math

import numpy as np

MIN_FRAMES_PW = 11      # arch's optimal_block_length needs 11 frames


def _series(x, name: str = "series", min_len: int = 2) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-d series over frames, got shape {a.shape}")
    if a.size < min_len:
        raise ValueError(f"{name}: {a.size} frame(s); at least {min_len} are needed")
    if not np.all(np.isfinite(a)):
        i = int(np.nonzero(~np.isfinite(a))[0][0])
        raise ValueError(f"{name}: non-finite value at frame {i}")
    return a


def autocovariance(x, max_lag: int) -> np.ndarray:
    """Sample autocovariance R(k) = (1/n) sum_t (x_t - xbar)(x_{t+k} - xbar), k = 0..max_lag (biased form:
    a positive semi-definite sequence)."""
    a = _series(x)
    n = a.size
    d = a - a.mean()
    max_lag = int(min(max_lag, n - 1))
    return np.array([d[: n - k] @ d[k:] / n for k in range(max_lag + 1)])


def _flat_top(t: np.ndarray) -> np.ndarray:
    t = np.abs(t)
    return np.where(t <= 0.5, 1.0, np.where(t <= 1.0, 2.0 * (1.0 - t), 0.0))


def _bandwidth(rho: np.ndarray, n: int) -> int:
    """M = 2 m_hat: m_hat the smallest lag after which K_N consecutive autocorrelations are insignificant."""
    k_n = max(5, math.ceil(math.sqrt(math.log10(n))))
    m_max = rho.size - 1 - k_n
    thresh = 2.0 * math.sqrt(math.log10(n) / n)
    small = np.abs(rho[1:]) < thresh          # small[j] is lag j + 1
    m_max = max(m_max, 0)
    m_hat = m_max
    for m in range(0, m_max + 1):
        if small[m: m + k_n].all():
            m_hat = m
            break
    return int(min(2 * m_hat, rho.size - 1))


def _lag_sums(x) -> tuple[float, float, float, int]:
    """(R(0), sum lam R, sum lam |k| R, M) over k = -M..M for the series x."""
    a = _series(x, min_len=2)
    n = a.size
    k_n = max(5, math.ceil(math.sqrt(math.log10(max(n, 2)))))
    m_max = math.ceil(math.sqrt(n)) + k_n
    R = autocovariance(a, min(n - 1, m_max + k_n))
    if R[0] <= 0.0:
        return 0.0, 0.0, 0.0, 0
    M = _bandwidth(R / R[0], n)
    k = np.arange(1, M + 1)
    w = _flat_top(k / M) if M > 0 else np.zeros(0)
    g0 = R[0] + 2.0 * float(np.sum(w * R[1: M + 1]))
    G = 2.0 * float(np.sum(w * k * R[1: M + 1]))
    return float(R[0]), g0, G, M


def block_length(x) -> float:
    """Politis-White automatic block length for the circular block bootstrap of the mean of x (frames).

    arch's `optimal_block_length` (the published algorithm with the Patton-Politis-White correction: its own
    bandwidth M >= 1, cap and normalisation), column "circular". At least 1; 1 for a series without variance.
    Below MIN_FRAMES_PW frames (arch's minimum for the autocorrelation scan) n^(1/3) frames, the rate the
    rule has in n.
    """
    a = _series(x, "block_length")
    n = a.size
    if not np.ptp(a) > 0.0:
        return 1.0
    if n < MIN_FRAMES_PW:
        return float(max(1.0, n ** (1.0 / 3.0)))
    # imported here: arch.bootstrap loads arch's volatility models too (numba, matplotlib; ~2 s on a busy
    # machine), which only the callers of this function should pay for
    from arch.bootstrap import optimal_block_length
    b = float(optimal_block_length(a)["circular"].iloc[0])
    return max(b, 1.0) if math.isfinite(b) else 1.0


def effective_sample_size(x) -> float:
    """n_eff = n R(0) / (2 pi f(0)): the number of independent samples with the same variance of the mean.

    2 pi f(0) is the flat-top lag-window estimate of the long-run variance (the same lags as ``block_length``).
    Clipped to [1, n] (an anti-correlated series is not credited with more than n samples).
    """
    a = _series(x, "effective_sample_size")
    n = a.size
    r0, g0, _, _ = _lag_sums(a)
    if r0 == 0.0:
        return float(n)
    if g0 <= 0.0:
        return float(n)
    return float(min(max(n * r0 / g0, 1.0), n))


def circular_block_indices(n: int, block: int, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """(n_boot, n) frame indices: ceil(n / block) blocks of ``block`` consecutive frames, each starting at a
    uniformly drawn frame and wrapping round the end, cut to n."""
    n, block = int(n), int(block)
    if n < 1 or block < 1:
        raise ValueError(f"circular_block_indices: need n >= 1 and block >= 1, got n={n}, block={block}")
    block = min(block, n)
    k = -(-n // block)
    starts = rng.integers(0, n, size=(n_boot, k))
    idx = (starts[:, :, None] + np.arange(block)[None, None, :]) % n
    return idx.reshape(n_boot, k * block)[:, :n]


def bootstrap_mean(x, level: float = 0.95, n_boot: int = 2000, block: float | None = None, seed=0) -> dict:
    """Circular block bootstrap percentile interval of the mean of a correlated series.

    block: frames per block (default: ``block_length(x)``, rounded up); block=1 is the ordinary bootstrap.
    Returns {"mean", "lo", "hi", "block", "n", "n_eff"}.
    """
    a = _series(x, "bootstrap_mean")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    b = math.ceil(block_length(a) if block is None else float(block))
    rng = np.random.default_rng(seed)
    means = a[circular_block_indices(a.size, b, n_boot, rng)].mean(axis=1)
    q = 0.5 * (1.0 - level)
    lo, hi = np.quantile(means, [q, 1.0 - q])
    return {"mean": float(a.mean()), "lo": float(lo), "hi": float(hi), "block": int(b), "n": int(a.size),
            "n_eff": effective_sample_size(a)}
