"""Leave-one-replica-out fitting: every parameter used in a replica's score is fitted on the OTHER replicas.

In-sample fitting flatters whichever model has a free parameter (the relax null's eps_c, the fabric lambda)
and ties the per-replica scores together (one eps_c pooled over all replicas enters every score), so the
across-replica interval of those scores is not over independent values. Here replica i's score uses
parameters fitted on replicas != i only; the scores are then out of sample and independent given the fits.
Pure functions; the fitters are ``compare.models.kinematic``'s (eps_c, lambda) and a least-squares a*.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from compare.models import kinematic


@dataclass(frozen=True)
class LeftOut:
    """Replica i left out: the parameter fitted on the others and replica i's score with it."""

    replica: int
    param: object
    score: float


def leave_one_out(n_rep: int, fit: Callable[[list], object], score: Callable[[int, object], float]) -> list:
    """For each replica i: param = fit([j != i]), then score(i, param). Needs >= 2 replicas (with one there
    is no other data to fit on: say so instead of scoring in sample)."""
    n_rep = int(n_rep)
    if n_rep < 2:
        raise ValueError(f"leave_one_out: {n_rep} replica(s); out-of-sample scores need >= 2")
    out = []
    for i in range(n_rep):
        train = [j for j in range(n_rep) if j != i]
        p = fit(train)
        out.append(LeftOut(i, p, float(score(i, p))))
    return out


def a_star_pooled(a_ss: Sequence, m_ref: Sequence) -> float:
    """a* with a_rt ~ a* m in steady shear, least squares pooled over the given replicas' rings
    (``compare.fabric_to_m.a_star_from_steady`` over several replicas)."""
    a = np.concatenate([np.asarray(x, float).ravel() for x in a_ss])
    m = np.concatenate([np.asarray(x, float).ravel() for x in m_ref])
    ok = np.isfinite(a) & np.isfinite(m)
    if not ok.any() or not np.any(m[ok] != 0):
        raise ValueError("a_star_pooled: no ring with a finite fabric and a nonzero reference m")
    return float(a[ok] @ m[ok] / (m[ok] @ m[ok]))


def loo_a_star(a_ss: Sequence, m_ref: Sequence) -> np.ndarray:
    """a* for each replica from the other replicas' steady fabric (a_ss: per replica, the steady a_rt per
    ring; m_ref: the reference m per ring, e.g. STZ's steady m)."""
    res = leave_one_out(len(a_ss), lambda tr: a_star_pooled([a_ss[j] for j in tr], [m_ref[j] for j in tr]),
                        lambda i, p: np.nan)
    return np.array([r.param for r in res])


def _mse(pred, y) -> float:
    return float(np.mean((np.asarray(pred, float) - np.asarray(y, float)) ** 2))


def loo_eps_c(replicas: Sequence, **fit_kw) -> list:
    """Relax null out of sample: replicas = [(m_dem, m_pre, m_post, clock)]; replica i's eps_c is fitted on
    the others and its score is the MSE of the relax null on replica i with it."""
    reps = list(replicas)
    return leave_one_out(
        len(reps), lambda tr: kinematic.fit_eps_c_replicas([reps[j] for j in tr], **fit_kw),
        lambda i, p: _mse(kinematic.relax(reps[i][1], reps[i][2], reps[i][3], p.value), reps[i][0]))


def loo_lambda(replicas: Sequence, **fit_kw) -> list:
    """Kinematic STZ out of sample: replicas = [(m_dem, eps_pl, s, m0)]; replica i's lambda is fitted to the
    other replicas' fabric and its score is the kinematic STZ's MSE on replica i with it."""
    reps = list(replicas)
    return leave_one_out(
        len(reps), lambda tr: kinematic.fit_lambda_replicas([reps[j] for j in tr], **fit_kw),
        lambda i, p: _mse(kinematic.kinematic_m(reps[i][1], reps[i][2], reps[i][3], p.value), reps[i][0]))
