"""The size study (set `sizes`): the fitted STZ parameters against the mobile gap in grain diameters.

The paper fitted lambda = 0.04 to 1 mm grains and 0.005 to 2 mm grains in one cell (r_in 102 mm, gap 44 mm):
gap/d = 44 and 22. Read as a power law of gap/d, its two points give lambda ~ (gap/d)^p with
p = ln(0.04 / 0.005) / ln(44 / 22) = 3. The suite's set puts 1 mm grains in two cells (mobile gap 8.1 d and
18.2 d: a size effect at fixed grains) and 2 mm grains in the doubled cell (the 8.1 d cell scaled: every
dimensionless number equal, so nothing may change: a check that the DEM is scale-free).

Pure: summarized groups (compare.study.replicas.Group) in, rows out; no I/O.
"""
from __future__ import annotations

import math

import numpy as np

from compare.stats import ensemble

PAPER_GAP = 0.044                                   # m, r_out - r_in of the paper's cell (146 - 102 mm)
PAPER_LAMBDA = {0.001: 0.04, 0.002: 0.005}          # d (m) -> the paper's fitted lambda
PAPER_EXPONENT = math.log(PAPER_LAMBDA[0.001] / PAPER_LAMBDA[0.002]) / math.log(2.0)   # = 3
PARAMETERS = ("lam", "gamma", "zeta", "mu_over_sf")
DIMENSIONAL = ("r_f (mm)",)                         # not for the scale-free check: a length
_REL = 1e-6                                         # two cells "share" a number within this relative distance


def mobile_gap_d(g) -> float:
    """The mobile gap (between the glued layers) in mean grain diameters, from the first replica's meta.json."""
    ra = g.runs[0]
    geo = ra.meta["geometry"]
    lo, hi = geo.get("r_mobile_lo", geo["r_in"]), geo.get("r_mobile_hi", geo["r_out"])
    return (float(hi) - float(lo)) / ra.d_mean


def paper_lambda_at(gap_d: float) -> float:
    """The paper's two points as a power law of gap/d (its cell's full gap over d), read at this gap/d."""
    return PAPER_LAMBDA[0.001] * (gap_d / (PAPER_GAP / 0.001)) ** PAPER_EXPONENT


def is_size_study(groups) -> bool:
    """Two or more groups that differ in gap/d or in d: the set is a size study."""
    keys = {(round(mobile_gap_d(g), 3), round(g.runs[0].d_mean, 6)) for g in groups}
    return len(groups) >= 2 and len(keys) >= 2


def size_rows(groups) -> list[dict]:
    """Per group: d, gap/d, r_in/d, the replica count and each fitted parameter's interval across replicas
    (geometric: the parameters are scale parameters), beside the paper's lambda at that gap/d."""
    rows = []
    for g in groups:
        ra = g.runs[0]
        row = {"scene": g.name, "d_mm": 1e3 * ra.d_mean, "gap_d": mobile_gap_d(g),
               "r_in_d": float(ra.meta["geometry"]["r_in"]) / ra.d_mean, "n": g.n,
               "paper_lam": paper_lambda_at(mobile_gap_d(g))}
        for k in PARAMETERS:
            row[k] = g.summary.get(k)
        rows.append(row)
    return rows


def _log_values(g, key):
    v = np.asarray(g.numbers.get(key, []), float)
    v = v[np.isfinite(v) & (v > 0)]
    return np.log(v)


def pair_kind(a, b) -> str | None:
    """"size" (same d, other gap/d), "scaled" (same gap/d, other d: one cell in units of d) or None (both
    differ, or neither: no single reading)."""
    same_gap = math.isclose(mobile_gap_d(a), mobile_gap_d(b), rel_tol=_REL)
    same_d = math.isclose(a.runs[0].d_mean, b.runs[0].d_mean, rel_tol=_REL)
    return None if same_gap == same_d else ("scaled" if same_gap else "size")


def scaled_pairs(groups) -> list[tuple]:
    """(a, b), smaller grains first, for every two groups that are one cell in units of d: every
    dimensionless number of the report must then agree within the replica scatter, so the pair enters the
    convergence table (``replicas.convergence``) beside the numerical twins."""
    return [(a, b) if a.runs[0].d_mean < b.runs[0].d_mean else (b, a)
            for i, a in enumerate(groups) for b in groups[i + 1:] if pair_kind(a, b) == "scaled"]


def size_contrasts(groups, level: float = 0.95) -> list[dict]:
    """Pairs of groups: the ln ratio of each fitted parameter, b over a, with its Welch interval across replicas
    (`ensemble.changed_beyond_scatter` on log values), and what is expected of it:

    - same d, different gap/d ("size"): the paper's power law predicts ln(lambda_b / lambda_a) =
      p ln(gap_b / gap_a), p = 3;
    - same gap/d, different d ("scaled"): the same cell in units of d, so every ln ratio must contain 0.
    Pairs that differ in both are left out (no single reading)."""
    out = []
    for i, a in enumerate(groups):
        for b in groups[i + 1:]:
            kind = pair_kind(a, b)
            if kind is None:
                continue
            ga, gb = mobile_gap_d(a), mobile_gap_d(b)
            for k in PARAMETERS:
                la, lb = _log_values(a, k), _log_values(b, k)
                if not (la.size and lb.size):
                    continue
                ch = ensemble.changed_beyond_scatter(la, lb, level=level, name=f"ln {k}")
                expect = (PAPER_EXPONENT * math.log(gb / ga) if (kind == "size" and k == "lam") else
                          0.0 if kind == "scaled" else math.nan)
                out.append({"a": a.name, "b": b.name, "kind": kind, "gap_a": ga, "gap_b": gb, "parameter": k,
                            "ln_ratio": ch.diff, "lo": ch.lo, "hi": ch.hi, "method": ch.method,
                            "n_a": ch.n_base, "n_b": ch.n_twin, "expected": expect,
                            "consistent": (None if not (math.isfinite(expect) and math.isfinite(ch.lo))
                                           else bool(ch.lo <= expect <= ch.hi))})
    return out
