"""Does the verdict "m tracks the fabric" survive the analysis choices? One table, one variation per row.

The verdict is read from the skill of m_STZ against the three null models of ``compare.stats.nulls`` (frozen, instant,
relax): for each null, whether the skill's 95 % interval lies above 0, below 0, or contains 0. The primary
choices are fixed in advance (``tracking.PRIMARY``: number-weighted fabric, a* from the steady state; 6 rings;
contacts with the glued wall grains included). Each row changes one of them:

=================  ====================================================================================
factor             settings
=================  ====================================================================================
rings              4, 6, 8, 12 equal-width rings (fabric and displacement tables at that ring count)
weighting          number, force (normal-force weighted), strong (contacts above the frame's mean force)
wall contacts      included, excluded (every contact that involves a glued wall grain left out)
a*                 steady (scales the steady fabric before the reversal onto the model's m there),
                   record (minimises the misfit over the whole record, steady state and transient)
=================  ====================================================================================

The rows whose setting is the primary one (6 rings, number, included, steady) are the primary row itself:
computed once and repeated in each block (``is_primary``), so every factor reads as a complete block.

Per row and replica the m series is ``tracking.m_series`` on the tables of ``compare.runs.tables`` (cached per run),
with the replica's own kinematic fit; the skills are ``nulls.skill_scores`` over all replicas of the group.
Which interval is quoted follows docs/statistics.md: across replicas (Student-t) with >= 3 replicas, the pooled
block-bootstrap interval with 1 or 2 (with 1 or 2 it speaks of these runs' frames, not of other packings).
Nothing here reads or writes files except through ``compare.runs.tables``' cache.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from compare.models import tracking
from compare.runs import tables
from compare.stats import ensemble, nulls

RING_COUNTS = (4, 6, 8, 12)
WEIGHTINGS = ("number", "force", "strong")
PRIMARY_RINGS = 6
N_BOOT = 500                    # draws per row: the table has 8 distinct rows, each a full bootstrap
SIGNS = {1: "> 0", -1: "< 0", 0: "contains 0"}


@dataclass(frozen=True)
class Variation:
    """One row's analysis choices; ``factor`` and ``setting`` name the one that differs from the primary."""

    factor: str
    setting: str
    n_rings: int = PRIMARY_RINGS
    variant: str = tracking.PRIMARY["variant"]
    exclude_wall: bool = False
    a_star_rule: str = tracking.PRIMARY["a_star"]

    @property
    def key(self) -> tuple:
        return (self.n_rings, self.variant, self.exclude_wall, self.a_star_rule)

    @property
    def is_primary(self) -> bool:
        return self.key == PRIMARY.key

    @property
    def label(self) -> str:
        return f"{self.factor}: {self.setting}" + (" (primary)" if self.is_primary else "")


PRIMARY = Variation("primary", "primary")


def variations(ring_counts: Sequence[int] = RING_COUNTS, weightings: Sequence[str] = WEIGHTINGS) -> list[Variation]:
    """The rows of the table, in order: ring counts, weightings, wall contacts, a* rule."""
    rows = [Variation("rings", str(n), n_rings=int(n)) for n in ring_counts]
    rows += [Variation("weighting", w, variant=w) for w in weightings]
    rows += [Variation("wall contacts", "included"), Variation("wall contacts", "excluded", exclude_wall=True)]
    rows += [Variation("a*", rule, a_star_rule=rule) for rule in tracking.A_STAR_RULES]
    return rows


# --- per replica ----------------------------------------------------------------------------------------------


def _n_rings_of(df: pd.DataFrame | None) -> int | None:
    return None if df is None or df.empty else int(df["ring"].nunique())


def _tables_for(ra, n_rings: int, exclude_wall: bool, memo: dict):
    """Fabric and displacement tables of one replica at a ring count; the pipeline's own tables when they are
    the ones asked for (so the primary row is exactly what ``tracking.m_tracking`` used)."""
    key = (id(ra), n_rings, exclude_wall)
    if key not in memo:
        if (not exclude_wall and _n_rings_of(ra.fabric) == n_rings and ra.disp is not None
                and _n_rings_of(ra.disp) == n_rings):
            memo[key] = (ra.fabric, ra.disp)
        else:
            rev = ra.proto.phases[ra.proto.i_rev]
            memo[key] = (tables.fabric(ra.run, n_rings=n_rings, exclude_wall=exclude_wall),
                         tables.displacement(ra.run, start_step=rev["step_start"], n_rings=n_rings))
    return memo[key]


def series_for(ra, v: Variation, memo: dict | None = None) -> tracking.MSeries | None:
    """m_DEM and m_STZ of one replica under one row's choices (None when the run has too few frames)."""
    memo = {} if memo is None else memo
    fabric, disp = _tables_for(ra, v.n_rings, v.exclude_wall, memo)
    d = ra.d_mean
    s = tracking.m_series(fabric, ra.fit.values, ra.data, ra.proto, d, ra.fit.r_f, disp, variant=v.variant,
                          a_star_rule=v.a_star_rule, torque=ra.torque)
    if s is not None and s.strain is None and disp is not None and not disp.empty:
        # m_series gives no strain when it dropped an empty ring; the relax null's clock still exists on
        # the rings kept (their ring rotations, radial derivative over the remaining radii)
        sub = disp[np.isclose(disp["r_mid"].to_numpy()[:, None], s.r[None]).any(axis=1)]
        if sub["ring"].nunique() == s.r.size >= 3:
            s.strain = tracking.local_strain_at(sub, ra.proto, s.r, s.steps, torque=ra.torque,
                                                plastic=(ra.fit.values, ra.data, ra.fit.r_f))
    return s


def _common_rings(series: list[tracking.MSeries]) -> list[np.ndarray]:
    """Per series, the columns of the rings every series has (replicas may drop different empty rings)."""
    common = series[0].r
    for s in series[1:]:
        common = common[np.isclose(common[:, None], s.r[None], rtol=1e-9, atol=0).any(axis=1)]
    if common.size == 0:
        raise ValueError("the replicas share no ring with contacts in every frame")
    return [np.nonzero(np.isclose(s.r[:, None], common[None], rtol=1e-9, atol=0).any(axis=1))[0] for s in series]


def _replica(s: tracking.MSeries, cols: np.ndarray, name: str) -> nulls.Replica:
    if cols.size == s.r.size:
        return s.replica(name)
    return nulls.Replica(s.m_dem[:, cols], s.m_model[:, cols], s.m_pre[cols], -s.m_pre[cols],
                         None if s.strain is None else s.strain[:, cols], name)


# --- one row --------------------------------------------------------------------------------------------------


def quoted_interval(res: nulls.SkillResult, n_rep: int) -> ensemble.Interval:
    """The interval the verdict reads (docs/statistics.md): across replicas with >= 3, else pooled."""
    return res.across_replicas if n_rep >= 3 else res.pooled


def side(iv: ensemble.Interval) -> int:
    """+1 if the interval lies above 0, -1 below 0, 0 if it contains 0 (or is undefined)."""
    if not (math.isfinite(iv.lo) and math.isfinite(iv.hi)):
        return 0
    return 1 if iv.lo > 0 else (-1 if iv.hi < 0 else 0)


def _row(v: Variation, series: list, names: list, n_boot: int, seed, level: float) -> dict:
    row = {"factor": v.factor, "setting": v.setting, "label": v.label, "is_primary": v.is_primary,
           "n_rings": v.n_rings, "variant": v.variant, "exclude_wall": v.exclude_wall, "a_star_rule": v.a_star_rule}
    notes = []
    kept = [(s, n) for s, n in zip(series, names) if s is not None]
    if len(kept) < len(series):
        notes.append(f"{len(series) - len(kept)} replica(s) without enough contact frames, dropped")
    row["n_replicas"] = len(kept)
    if not kept:
        return {**row, "note": "; ".join(notes + ["no replica"])}
    ser = [s for s, _ in kept]
    cols = _common_rings(ser)
    row["rings_used"] = int(cols[0].size)
    if cols[0].size < v.n_rings:
        notes.append(f"{v.n_rings - cols[0].size} ring(s) without contacts in some frame, dropped")
    a_star = ensemble.interval([s.a_star for s in ser], level=level, name=f"a* ({v.label})")
    row.update(a_star=a_star.mean, a_star_lo=a_star.lo, a_star_hi=a_star.hi, a_star_method=a_star.method)
    reps = [_replica(s, c, n) for s, c, n in zip(ser, cols, [n for _, n in kept])]
    row["n_frames"] = int(sum(r.n_frames for r in reps))
    agree = tracking.agreement(np.concatenate([r.m_model for r in reps]), np.concatenate([r.m_dem for r in reps]))
    row.update(pearson_r=agree["pearson_r"], rms=agree["rms"])
    if any(r.strain is None for r in reps):
        notes.append("no local strain for some replica: relax null not scored")
    scores = nulls.skill_scores(reps, level=level, n_boot=n_boot, seed=seed)
    signs = []
    for n in nulls.NULLS:
        res = scores.results.get(n)
        if res is None:
            row.update({f"skill_{n}": math.nan, f"skill_{n}_lo": math.nan, f"skill_{n}_hi": math.nan})
            continue
        iv = quoted_interval(res, scores.n_rep)
        row.update({f"skill_{n}": iv.mean, f"skill_{n}_lo": iv.lo, f"skill_{n}_hi": iv.hi})
        signs.append(f"{n} {SIGNS[side(iv)]}")
    if "relax" in scores.results:
        row["eps_c"] = scores.results["relax"].eps_c
    row["skill_interval"] = ("across replicas (" + scores.results["frozen"].across_replicas.method + ")"
                             if scores.n_rep >= 3 else "pooled, " + scores.method)
    row["verdict"] = ", ".join(signs)
    row["note"] = "; ".join(notes)
    return row


# --- the table ------------------------------------------------------------------------------------------------


def scene_of(meta: dict) -> str:
    """The scene a run is a replica of (meta.json scene.base for replicas, else scene.name)."""
    sc = meta.get("scene") or {}
    return str(sc.get("base") or sc.get("name"))


def _check_group(runs) -> list:
    runs = list(runs)
    if not runs:
        raise ValueError("sensitivity_table: no run; give the analysed replicas of one scene")
    for ra in runs:
        where = getattr(ra.run, "path", ra.name)
        if ra.fabric is None:
            raise ValueError(f"sensitivity_table: {where} has no fabric table (the scene dumps no contacts); "
                             "m against fabric needs the contacts dump")
        if ra.fit is None or ra.data is None:
            raise ValueError(f"sensitivity_table: {where} has no STZ fit; analyse it first "
                             "(compare.pipeline.analyse_run)")
    scenes = sorted({scene_of(ra.meta) for ra in runs})
    if len(scenes) > 1:
        raise ValueError(f"sensitivity_table: the runs are of different scenes {scenes}; a group is the replicas "
                         "of one scene (call it once per scene)")
    paths = [str(Path(ra.run.path).resolve()) if hasattr(ra.run, "path") else id(ra) for ra in runs]
    dup = sorted({p for p in paths if paths.count(p) > 1}, key=str)
    if dup:
        warnings.warn(f"sensitivity_table: run {dup[0]} is in the group more than once; its packing is counted "
                      "as several replicas (intervals over replicas are then not about other packings)", stacklevel=3)
    return runs


def sensitivity_table(runs: Sequence, n_boot: int = N_BOOT, seed=0, level: float = 0.95,
                      rows: Sequence[Variation] | None = None) -> pd.DataFrame:
    """The sensitivity table of the m-vs-fabric verdict for a group of replicas of one scene.

    runs: ``analysis.RunAnalysis`` of each replica (with .run, .fit, .data, .proto, .meta, .disp, .fabric).
    rows: default ``variations()`` (4 + 3 + 2 + 2 rows; the primary setting's rows repeat the primary row).
    Columns: factor, setting, label, is_primary, the row's choices, n_replicas, rings_used, n_frames (over
    replicas), a_star with a_star_lo/hi/method (``ensemble.interval`` over replicas; no interval for one),
    pearson_r and rms (pooled, descriptive), skill_<null> with _lo/_hi for frozen, instant, relax (the quoted
    interval, ``quoted_interval``), eps_c (relax), skill_interval (which interval), verdict (per null: > 0,
    < 0 or contains 0), verdict_holds (the primary row's verdict unchanged), note.
    """
    runs = _check_group(runs)
    rows = list(variations() if rows is None else rows)
    names = [f"{ra.name} #{i + 1}" for i, ra in enumerate(runs)]
    memo: dict = {}
    done: dict = {}
    for v in [PRIMARY] + rows:
        if v.key in done:
            continue
        series = [series_for(ra, v, memo) for ra in runs]
        if v.is_primary and all(s is None for s in series):
            raise ValueError("sensitivity_table: no replica has the contact frames m against fabric needs "
                             "(>= 1 in the steady state before the reversal, >= 2 after it)")
        try:
            done[v.key] = _row(v, series, names, n_boot, seed, level)
        except ValueError as exc:
            if v.is_primary:
                raise
            done[v.key] = {"n_replicas": sum(s is not None for s in series), "note": f"not computed: {exc}"}
    primary = done[PRIMARY.key]["verdict"]
    out = []
    for v in rows:
        r = {**done[v.key], "factor": v.factor, "setting": v.setting, "label": v.label, "is_primary": v.is_primary,
             "n_rings": v.n_rings, "variant": v.variant, "exclude_wall": v.exclude_wall, "a_star_rule": v.a_star_rule}
        r["verdict_holds"] = bool(r.get("verdict") == primary)
        out.append(r)
    cols = ["factor", "setting", "label", "is_primary", "n_rings", "variant", "exclude_wall", "a_star_rule",
            "n_replicas", "rings_used", "n_frames", "a_star", "a_star_lo", "a_star_hi", "a_star_method",
            "pearson_r", "rms"] + [f"skill_{n}{s}" for n in nulls.NULLS for s in ("", "_lo", "_hi")] + \
        ["eps_c", "skill_interval", "verdict", "verdict_holds", "note"]
    df = pd.DataFrame(out).reindex(columns=cols)
    df.attrs.update(primary_verdict=primary, n_boot=int(n_boot), level=level, n_replicas=len(runs))
    return df


def verdict_survives(table: pd.DataFrame) -> bool:
    """True when every row of the table keeps the primary row's verdict."""
    if table.empty:
        raise ValueError("verdict_survives: empty table")
    return bool(table["verdict_holds"].all())


def conclusion(table: pd.DataFrame) -> str:
    """The table's conclusion in one line, for the report's Verdict section."""
    if table.empty:
        raise ValueError("conclusion: empty table")
    primary = table.attrs.get("primary_verdict") or table.loc[table["is_primary"], "verdict"].iloc[0]
    n_rep = table.attrs.get("n_replicas", int(table["n_replicas"].max()))
    what = f"the verdict (skill of m_STZ against the nulls: {primary})"
    if verdict_survives(table):
        return (f"Sensitivity: {what} survives all {len(table)} rows (ring counts, fabric weighting, wall contacts, "
                f"a* rule; {n_rep} replica(s)).")
    bad = table[~table["verdict_holds"]]
    changes = "; ".join(f"{r.label} -> {r.verdict if isinstance(r.verdict, str) else r.note}"
                        for r in bad.itertuples())
    return f"Sensitivity: {what} changes in {len(bad)} of {len(table)} rows ({n_rep} replica(s)): {changes}."
