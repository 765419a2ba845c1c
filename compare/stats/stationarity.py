"""Is the prepared state steady? The last two quarters of the preparation, ring by ring.

The preparation (the first shear phase) must bring every flowing ring to a stationary flow profile and a
stationary fabric before the stop-restart-reversal protocol starts: the STZ analysis reads the steady state
from it (the paper's "steady state" before the reversal, sec. III). Split the preparation into four quarters
of equal wall travel; for each ring and each quantity (the ring's angular velocity over the wall's,
omega / omega_wall, and the r-theta contact anisotropy a_rt of the fabric) the drift is the difference of the
means of quarters 4 and 3, D = m_4 - m_3. Stationary means D = 0, tested two ways:

- per replica (`stationarity`): Welch's t test of D with each quarter's standard error from `n_batches`
  batch means (consecutive frames are correlated; the error of n_b batch means has n_b - 1 degrees of
  freedom, combined by Welch-Satterthwaite). The critical value is Student's t at those degrees of freedom,
  not a normal 2: with 5 batches per quarter the drift has about 8 degrees of freedom (95 % point 2.31);
  a normal 2 with 3 batches per quarter (about 4 degrees of freedom) flags one stationary ring in nine.
- over replicas (`ensemble_stationarity`, the set's verdict): a replica x quarter analysis of the quarter
  means of quarters 2, 3 and 4, m_kq = mu_k + b_q + e_kq. The contrast b_4 - b_3 (the mean drift) is tested
  against the replica-by-quarter residual, (R - 1)(3 - 1) degrees of freedom. That residual is made of whole
  quarter means, so it carries the slow wander of a ring (the outer, creeping rings' fabric decorrelates over
  about a d of wall travel, longer than a batch) that batch errors miss: on AR(1) series the per-replica test
  flags 55 % of stationary preparations at a lag-1 correlation of 0.87 (83 % at 0.95), this one about 10 %
  at every correlation, as designed for its two families (`make bench`, docs/statistics.md). `se_within`
  beside it is the batch error of the same drift; `scatter_over_se` = se_diff / se_within > 1 says the batch
  errors are too small.

Two families per test are corrected for multiple testing by Holm's step-down method, each at level `alpha`:
the flowing rings x the quantities (twelve tests at 5 % each would flag at least one in two stationary
preparations), and the two profile rows (the flow beyond ring 1 and the ring-mean fabric, which see a band
that narrows as one event instead of a dozen small ones; on the default runs cut to their first 1.5 d only
they fail). A ring is flowing when |omega / omega_wall| > `flowing_min` in quarter 4 (of any replica, for
the ensemble); only flowing rings enter the verdict (a jammed ring neither flows nor has a reason to change
its fabric). `tol` is the unadjusted 95 % half-width t * se, the drift the test can resolve.

Pure: tables in, a table and a verdict out (no I/O).
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats

COLUMNS = ["ring", "r_mid", "quantity", "n_q2", "mean_q2", "n_q3", "mean_q3", "sem_q3", "n_q4", "mean_q4", "sem_q4",
           "diff", "se_diff", "df", "tol", "p", "p_holm", "flowing", "stationary"]
ENSEMBLE_COLUMNS = ["ring", "r_mid", "quantity", "n_rep", "mean_q3", "diff", "se_diff", "df", "tol", "se_within",
                    "scatter_over_se", "p", "rel_lo", "rel_hi", "p_holm", "flowing", "stationary"]
MARGIN = 0.10   # "steady within": the profile's drift per quarter, relative to its level, inside +-10 % (90 % CI)


PROFILE = -1    # the "ring" of the rows that test the whole profile (omega_beyond_ring1, a_rt_ring_mean)


class StationarityError(ValueError):
    """The preparation cannot be tested (too few frames in a quarter, bad step range, NaN values)."""


def _quarter_stats(values: np.ndarray, n_batches: int) -> tuple[int, float, float, float]:
    """(frames, mean, standard error of the mean, its degrees of freedom). With at least 2 frames per batch the
    error is that of n_batches batch means (n_batches - 1 degrees of freedom: consecutive frames are correlated,
    their own scatter / sqrt(n) is too small); with fewer frames, the frames' scatter / sqrt(n) (n - 1)."""
    n = int(values.size)
    if n == 0:
        return 0, math.nan, math.nan, math.nan
    if n_batches > 1 and n >= 2 * n_batches:
        b = np.array([c.mean() for c in np.array_split(values, n_batches)])
        return n, float(values.mean()), float(b.std(ddof=1) / math.sqrt(n_batches)), float(n_batches - 1)
    sem = float(values.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return n, float(values.mean()), sem, float(n - 1)


def satterthwaite(se: np.ndarray, df: np.ndarray) -> tuple[float, float]:
    """(sqrt(sum se^2), its Welch-Satterthwaite degrees of freedom (sum se^2)^2 / sum(se^4 / df))."""
    se, df = np.asarray(se, float), np.asarray(df, float)
    v = float(np.sum(se ** 2))
    den = float(np.sum(se ** 4 / df))
    return math.sqrt(v), (v * v / den if den > 0 else math.inf)


def two_sided_p(diff: float, se: float, df: float) -> float:
    """p of |t| >= |diff / se| under Student's t with df degrees of freedom (1 for a zero drift of zero error)."""
    return float(two_sided_ps(np.array([diff], float), np.array([se], float), np.array([df], float))[0])


def two_sided_ps(diff: np.ndarray, se: np.ndarray, df: np.ndarray) -> np.ndarray:
    """``two_sided_p`` of each (diff, se, df), in one call."""
    ok = se > 0
    out = np.where(diff == 0, 1.0, 0.0)
    out[ok] = 2 * stats.t.sf(np.abs(diff[ok]) / se[ok], df[ok])
    return out


def half_width(se: float, df: float, level: float = 0.95) -> float:
    """The unadjusted confidence half-width t_{(1+level)/2, df} * se: the drift the test resolves."""
    return float(half_widths(np.array([se], float), np.array([df], float), level)[0])


def half_widths(se: np.ndarray, df: np.ndarray, level: float = 0.95) -> np.ndarray:
    """``half_width`` of each (se, df) pair, in one call (0 where se is not positive)."""
    ok = se > 0
    out = np.zeros(se.shape)
    out[ok] = stats.t.ppf(0.5 + level / 2, df[ok]) * se[ok]
    return out


def holm(p) -> np.ndarray:
    """Holm's step-down adjusted p values (family-wise error control; reject where p_holm < alpha):
    p_(i) * (n - i + 1) in ascending order, made monotone, capped at 1.

    The same numbers as statsmodels' ``multipletests(method="holm")`` (tests/compare/test_stationarity.py checks
    it), written out because that function runs a full ``gc.collect()`` on every call (statsmodels 0.15): the
    bench's AR(1) sets call it thousands of times, and in a large process each collection takes seconds."""
    p = np.asarray(p, float)
    if p.size == 0:
        return p
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(np.maximum.accumulate(p[order] * np.arange(p.size, 0, -1)), 1.0)
    out = np.empty_like(p)
    out[order] = adjusted
    return out


def _judge(table: pd.DataFrame, alpha: float) -> pd.DataFrame:
    """p_holm over the flowing rows (NaN elsewhere), in two families, each at alpha: the profile rows and the
    ring rows. A band that narrows moves every ring the same way; Holm over a dozen ring rows would spend its
    level on tests that all see one event, so the profile's two rows keep their own (the verdict's
    family-wise error is then at most 2 alpha; `make bench` measures it). Non-flowing rows are tested
    unadjusted, for the record."""
    fl = table["flowing"].to_numpy(bool)
    prof = table["ring"].to_numpy() == PROFILE
    p_holm = np.full(len(table), np.nan)
    for fam in (fl & prof, fl & ~prof):
        p_holm[fam] = holm(table["p"].to_numpy()[fam])
    table["p_holm"] = p_holm
    table["stationary"] = np.where(fl, p_holm >= alpha, table["p"].to_numpy() >= alpha)
    return table


def quarter_of(step: np.ndarray, step_start: int, step_end: int) -> np.ndarray:
    """Quarter 1..4 of each step within [step_start, step_end] (0 outside); the end step belongs to quarter 4."""
    step = np.asarray(step, float)
    frac = (step - step_start) / (step_end - step_start)
    q = np.floor(4 * frac).astype(int) + 1
    q = np.where(step == step_end, 4, q)
    return np.where((step >= step_start) & (step <= step_end), q, 0)


def stationarity(rings: pd.DataFrame, fabric: pd.DataFrame | None, step_start: int, step_end: int,
                 omega_wall: float, alpha: float = 0.05, flowing_min: float = 0.01,
                 min_frames: int = 3, n_batches: int = 5) -> tuple[pd.DataFrame, dict]:
    """Stationarity of one run's preparation (steps step_start..step_end) per ring.

    rings: the rings table (step, ring, r_mid, omega); fabric: the fabric table (step, ring, a_rt) or None;
    omega_wall: the wall's signed angular velocity in the preparation (rad/s). Returns the table (COLUMNS, one
    row per ring and quantity) and the verdict {"stationary": bool, "failing": [(ring, quantity)...],
    "flowing_rings": [...], "alpha", "rule"}. Raises StationarityError when a quarter of a flowing ring has
    fewer than min_frames frames (make the outputs denser) or the values are not finite.
    """
    if not step_end > step_start:
        raise StationarityError(f"preparation step range {step_start}..{step_end} is empty")
    if not (math.isfinite(omega_wall) and omega_wall != 0):
        raise StationarityError(f"omega_wall = {omega_wall!r}: the preparation must turn the wall")
    series = {"omega_over_wall": rings.assign(value=rings["omega"] / omega_wall)}
    if fabric is not None and len(fabric):
        series["a_rt"] = fabric.assign(value=fabric["a_rt"])
    r_mid = rings.groupby("ring")["r_mid"].first()
    rows = []

    def add(quantity: str, ring: int, r: float, step: np.ndarray, value: np.ndarray):
        q = quarter_of(step, step_start, step_end)
        v2, v3, v4 = (value[q == k].astype(float) for k in (2, 3, 4))
        if not (np.isfinite(v2).all() and np.isfinite(v3).all() and np.isfinite(v4).all()):
            where = "the profile" if ring == PROFILE else f"ring {ring}"
            raise StationarityError(f"{where}: {quantity} has non-finite values in the preparation (a ring with "
                                    "no grains or contacts in a frame?)")
        n3, m3, s3, d3 = _quarter_stats(v3, n_batches)
        n4, m4, s4, d4 = _quarter_stats(v4, n_batches)
        se, df = satterthwaite([s3, s4], [d3, d4]) if min(n3, n4) > 1 else (math.nan, math.nan)
        rows.append({"ring": ring, "r_mid": r, "quantity": quantity, "n_q2": int(v2.size),
                     "mean_q2": float(v2.mean()) if v2.size else math.nan, "n_q3": n3, "mean_q3": m3,
                     "sem_q3": s3, "n_q4": n4, "mean_q4": m4, "sem_q4": s4, "diff": m4 - m3, "se_diff": se,
                     "df": df})

    for quantity, tab in series.items():
        ring_of, step_of, value_of = (tab[c].to_numpy() for c in ("ring", "step", "value"))
        for ring, r in r_mid.items():
            sel = ring_of == ring
            add(quantity, int(ring), float(r), step_of[sel], value_of[sel])
    om = pd.DataFrame(rows).query("quantity == 'omega_over_wall'").set_index("ring")["mean_q4"]
    flowing = om.abs() > flowing_min
    # The profile as a whole (ring PROFILE), over the flowing rings: a band that narrows moves every outer ring
    # the same way, each by less than its own error; their sum beyond the first ring, and the fabric averaged
    # over the flowing rings, see it as one event. (A jammed ring's creep is left out, as from the verdict.)
    moving = [int(r) for r in flowing.index[flowing.to_numpy()]]
    beyond = [r for r in moving if r != r_mid.index[0]]
    for quantity, (name, members) in {"omega_over_wall": ("omega_beyond_ring1", beyond),
                                      "a_rt": ("a_rt_ring_mean", moving)}.items():
        if quantity in series and members:
            tab = series[quantity]
            wide = tab.pivot_table(index="step", columns="ring", values="value", aggfunc="mean")[members]
            prof = wide.sum(axis=1, skipna=False) if name.startswith("omega") else wide.mean(axis=1, skipna=False)
            add(name, PROFILE, math.nan, prof.index.to_numpy(), prof.to_numpy())
    table = pd.DataFrame(rows, columns=COLUMNS[:14])
    flowing[PROFILE] = bool(flowing.any())          # the profile rows count when anything flows
    table["flowing"] = table["ring"].map(flowing).astype(bool)
    n_min = table[["n_q2", "n_q3", "n_q4"]].min(axis=1)
    short = table[table["flowing"] & (n_min < min_frames)]
    if len(short):
        r0 = short.iloc[0]
        raise StationarityError(f"ring {r0['ring']}: {r0['quantity']} has {n_min[short.index[0]]} frames in "
                                f"a quarter of the preparation (need {min_frames}); make its dump interval "
                                "shorter or the preparation longer")
    se, df, diff = (table[c].to_numpy(float) for c in ("se_diff", "df", "diff"))
    table["tol"] = half_widths(se, df)
    table["p"] = two_sided_ps(diff, se, df)
    table = _judge(table, alpha)[COLUMNS]
    failing = table[table["flowing"] & ~table["stationary"]]
    verdict = {"stationary": bool(len(failing) == 0),
               "failing": [(int(r), q) for r, q in zip(failing["ring"], failing["quantity"])],
               "flowing_rings": [int(r) for r in flowing.index[flowing.to_numpy()] if r != PROFILE],
               "alpha": alpha, "flowing_min": flowing_min, "n_batches": n_batches,
               "rule": f"Welch t test of mean(Q4) - mean(Q3), {n_batches} batch means per quarter, Holm-adjusted "
                       f"p >= {alpha:g} over the rings with |omega/omega_wall| > {flowing_min:g} and, apart, over "
                       "the two profile rows"}
    return table, verdict


def ensemble_stationarity(tables: list[pd.DataFrame], alpha: float = 0.05,
                          margin: float = MARGIN) -> tuple[pd.DataFrame, dict]:
    """Stationarity over R >= 2 independent replicas (the replicas' `stationarity` tables): per ring and
    quantity, the quarter means m_kq (q = 2, 3, 4) as replica + quarter + residual; the mean drift
    mean_k(m_k4 - m_k3) with standard error sqrt(2 s^2 / R), s^2 the residual mean square on (R - 1) * 2
    degrees of freedom. A ring enters the family when it flows in any replica; Holm over that family at
    `alpha`. Returns (table with ENSEMBLE_COLUMNS, verdict like `stationarity`'s, with "n_rep").

    A test that finds no drift has not shown that there is none. The verdict's "within_margin" is the
    stronger claim, for the two profile rows (PROFILE): the 90 % interval of the drift over the level,
    (rel_lo, rel_hi), lies inside +-margin (two one-sided tests at 5 %), i.e. the band neither narrows nor
    widens, nor the fabric changes, by more than `margin` per quarter."""
    if len(tables) < 2:
        raise StationarityError(f"{len(tables)} replica(s): the test over replicas needs at least 2 (with one, "
                                "only the within-run test is available)")
    allt = pd.concat([t.assign(_rep=k) for k, t in enumerate(tables)], ignore_index=True)
    rows = []
    for (ring, quantity), g in allt.groupby(["ring", "quantity"], sort=True):
        if len(g) != len(tables):
            raise StationarityError(f"ring {ring}: {quantity} is tested in {len(g)} of {len(tables)} replicas "
                                    "(the replicas must have the same rings and dumps)")
        m = g[["mean_q2", "mean_q3", "mean_q4"]].to_numpy(float)
        r = m.shape[0]
        resid = m - m.mean(axis=1, keepdims=True) - m.mean(axis=0, keepdims=True) + m.mean()
        dof = float((r - 1) * 2)
        s = math.sqrt(2 * float(np.sum(resid ** 2)) / dof / r)
        s_w, df_w = satterthwaite(g["se_diff"], g["df"])
        s_w /= r
        if not s > 0:           # identical replicas (copies) carry no scatter: fall back to the within-run error
            s, dof = s_w, df_w
        diff = float(m[:, 2].mean() - m[:, 1].mean())
        level = abs(float(m[:, 1].mean()))
        h90 = half_width(s, dof, level=0.90)
        rows.append({"ring": int(ring), "r_mid": float(g["r_mid"].iloc[0]), "quantity": quantity, "n_rep": r,
                     "mean_q3": float(m[:, 1].mean()), "diff": diff, "se_diff": s, "df": dof,
                     "tol": half_width(s, dof), "se_within": s_w,
                     "scatter_over_se": s / s_w if s_w > 0 else math.nan, "p": two_sided_p(diff, s, dof),
                     "rel_lo": (diff - h90) / level if level > 0 else math.nan,
                     "rel_hi": (diff + h90) / level if level > 0 else math.nan,
                     "flowing": bool(g["flowing"].any())})
    table = _judge(pd.DataFrame(rows), alpha)[ENSEMBLE_COLUMNS]
    failing = table[table["flowing"] & ~table["stationary"]]
    prof = table[(table["ring"] == PROFILE) & table["flowing"]]
    # None: no profile rows to judge (tables from before they existed, or a single ring)
    within = bool(((prof["rel_lo"] > -margin) & (prof["rel_hi"] < margin)).all()) if len(prof) else None
    verdict = {"stationary": bool(len(failing) == 0),
               "failing": [(int(r), q) for r, q in zip(failing["ring"], failing["quantity"])],
               "flowing_rings": sorted({int(r) for r in table.loc[table["flowing"], "ring"]} - {PROFILE}),
               "within_margin": within, "margin": margin,
               "profile_drift": {q: [lo, hi] for q, lo, hi in zip(prof["quantity"], prof["rel_lo"], prof["rel_hi"])},
               "alpha": alpha, "n_rep": len(tables),
               "rule": f"mean drift mean(Q4) - mean(Q3) over {len(tables)} replicas against the replica x quarter "
                       f"residual of quarters 2-4, Holm-adjusted p >= {alpha:g} over the rings that flow in any "
                       "replica and, apart, over the two profile rows"}
    return table, verdict


def set_verdict(per_replica: list[dict], names: list[str] | None = None, alpha: float = 0.05) -> dict:
    """The stationarity of a set of replicas from their checks' {"verdict", "table" (records)} dicts.

    With two or more tested replicas the set's verdict is `ensemble_stationarity` (test "replicas"); with one,
    that replica's within-run test (test "within-run"). Either way "replica_failing" keeps each replica's
    within-run failures {name: [(ring, quantity), ...]} as a diagnostic. A replica without a test (no dumps, or
    an error) makes the verdict None with the reason."""
    names = names or [f"replica {k + 1}" for k in range(len(per_replica))]
    if not per_replica or any("verdict" not in p for p in per_replica):
        why = next((p.get("error") for p in per_replica if p.get("error")), None)
        return {"stationary": None, "why": why or "no stationarity test for some replica (no particle or "
                                                     "contact dumps)"}
    replica_failing = {n: [tuple(f) for f in p["verdict"]["failing"]] for n, p in zip(names, per_replica)
                       if not p["verdict"]["stationary"]}
    if len(per_replica) == 1:
        v = per_replica[0]["verdict"]
        return {"stationary": v["stationary"], "test": "within-run", "failing": [tuple(f) for f in v["failing"]],
                "replica_failing": replica_failing, "rule": v["rule"], "table": None}
    try:
        table, v = ensemble_stationarity([pd.DataFrame(p["table"]) for p in per_replica], alpha=alpha)
    except StationarityError as exc:
        return {"stationary": None, "why": f"the test over replicas cannot run: {exc}"}
    return {"stationary": v["stationary"], "test": "replicas", "failing": v["failing"],
            "within_margin": v["within_margin"], "margin": v["margin"], "profile_drift": v["profile_drift"],
            "replica_failing": replica_failing, "rule": v["rule"], "within_rule": per_replica[0]["verdict"]["rule"],
            "table": table.to_dict(orient="records")}


def preparation_window(meta: dict) -> tuple[int, int, float]:
    """(step_start, step_end, signed omega_wall) of the preparation: the first shear phase of meta.json."""
    ph = next((p for p in meta["phases"] if p["kind"] == "shear"), None)
    if ph is None:
        raise StationarityError(f"{meta['scene']['name']}: no shear phase, nothing prepared")
    return int(ph["step_start"]), int(ph["step_end"]), float(ph["drive"] * meta["drive"]["omega"])


def preparation_stationarity(rings: pd.DataFrame, fabric: pd.DataFrame | None, meta: dict,
                             **options) -> tuple[pd.DataFrame, dict]:
    """stationarity() over the preparation of a run (meta.json): the pipeline's call."""
    step_start, step_end, omega_wall = preparation_window(meta)
    return stationarity(rings, fabric, step_start, step_end, omega_wall, **options)
