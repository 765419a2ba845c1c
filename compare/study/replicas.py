"""The replicas of one scene as a group, and every number of the report across them (no I/O).

Replicas are runs of the same scene that differ only in their seeds. Each is analysed on its own
(`compare.pipeline.analyse_run`); here their numbers become ensemble means with intervals
(`compare.stats.ensemble.interval`), the m-against-fabric series become skill scores against the null models
(`compare.stats.nulls.skill_scores`), and a convergence twin set (e.g. dt/2) is compared with its base on ensemble
means against the replica scatter (`compare.stats.ensemble.changed_beyond_scatter`).
"""
from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from dem_inputs.meta import liggghts_time_s
from compare.models.stz_fit import PARAMS
from compare.stats import ensemble, nulls
from compare.stats.stationarity import set_verdict
from compare.study import mflip, mverdict
from compare.study.analysis import RunAnalysis
from compare.study.sensitivity import quoted_interval


def scene_of(ra: RunAnalysis) -> str:
    """The scene a replica belongs to (meta.json scene.base, written for replicas; else the scene name)."""
    sc = ra.meta["scene"]
    return sc.get("base") or sc["name"]


def replica_index(ra: RunAnalysis) -> int:
    return int(ra.meta["scene"].get("replica", 0) or 0)


@dataclass(frozen=True)
class Group:
    """The replicas of one scene and what is computed across them; one panel (or row) of every figure.

    Frozen: `group_runs` builds it, and each stage across the replicas (`summarize`, `skill`, the pipeline's
    joint fit, sensitivity, stress laws, STZ vs NGF) returns a new one (`dataclasses.replace`).
    runs: the replicas' RunAnalysis (same cell, grain size, protocol and ring count; different seeds).
    curves: the joint fit's dense model curves (layout of ``analysis.model_curves``, at the first replica's
        fitted rings, or at ``curves["r"]``); None: the figures draw the mean of the replicas' own.
    m_track: the joint fit's m tracking (layout of ``tracking.m_tracking``); None: the replicas' own.
    """

    runs: tuple                                  # RunAnalysis, in replica order
    name: str = ""
    label: str = ""                              # panel title (default: the first replica's label)
    convergence_of: str | None = None
    joint: object = None                         # FitResult of the joint fit (shared parameters)
    curves: dict | None = None                   # model curves of the joint fit (first replica's protocol)
    m_track: dict | None = None                  # m tracking of the joint fit, for the figures (None: replicas')
    numbers: dict = field(default_factory=dict)  # quantity -> list of per-replica values
    summary: dict = field(default_factory=dict)  # quantity -> ensemble.Interval
    preparation: dict | None = None              # the preparation's stationarity over the replicas (summarize)
    skill: object = None                         # nulls.SkillReport, STZ with the kinematic fit
    skill_lam_fabric: object = None              # nulls.SkillReport, STZ with lambda fitted to the fabric
    mverdict: object = None                      # compare.study.mverdict.MVerdict: why STZ loses (or wins)
    slip: dict | None = None                     # compare.study.slip.slip_variant: the model driven at ring 1's rate
    sensitivity: object = None                   # DataFrame (compare.study.sensitivity), when computed
    stress_fits: object = None                   # STZ fits with 1/r, 1/r^2 and the measured power law
    model_runs: tuple = ()                       # compare.models.contest.compare_run per replica (STZ vs NGF)
    models: object = None                        # compare.models.contest.compare_group: the STZ-vs-NGF table

    def __post_init__(self):
        object.__setattr__(self, "runs", tuple(self.runs))
        if not self.runs:
            raise ValueError(f"Group {self.label or self.name!r}: no replicas (a group needs at least one "
                             "RunAnalysis)")
        if not self.label:
            object.__setattr__(self, "label", self.runs[0].label)
        if not self.name:
            object.__setattr__(self, "name", self.label)
        _check_replicas(self)

    @property
    def n(self) -> int:
        return len(self.runs)

    @property
    def first(self) -> RunAnalysis:
        """The replica whose protocol, cell and grain size label the axes (all replicas share them)."""
        return self.runs[0]


def _check_replicas(g: Group):
    """Replicas must share what the figures' axes and the pooled numbers assume: the protocol's phases, the
    grain size, the rings."""
    ref = g.first

    def phases(ra):
        return [(p["kind"], p["drive"]) for p in ra.proto.phases]

    for ra in g.runs[1:]:
        if phases(ra) != phases(ref):
            raise ValueError(f"group {g.label!r}: replica {ra.name!r} has the phases (kind, drive) {phases(ra)}, "
                             f"replica {ref.name!r} has {phases(ref)}; replicas must share the protocol")
        d0, d1 = ref.d_mean, ra.d_mean
        if not np.isclose(d0, d1, rtol=1e-9):
            raise ValueError(f"group {g.label!r}: replica {ra.name!r} has d_mean = {d1:g} m, replica {ref.name!r} "
                             f"{d0:g} m; replicas must share the grain size")
        n0, n1 = ref.rings["ring"].nunique(), ra.rings["ring"].nunique()
        if n0 != n1:
            raise ValueError(f"group {g.label!r}: replica {ra.name!r} has {n1} rings, replica {ref.name!r} {n0}; "
                             f"analyse all replicas with the same ring count")


def group_runs(analysed: list[RunAnalysis]) -> list[Group]:
    """Replicas grouped by scene, in the order the scenes first appear; replicas sorted by index."""
    by: OrderedDict[str, list] = OrderedDict()
    for ra in analysed:
        by.setdefault(scene_of(ra), []).append(ra)
    groups = []
    for name, runs in by.items():
        runs = sorted(runs, key=replica_index)
        idx = [replica_index(ra) for ra in runs]
        if len(set(idx)) != len(idx):
            raise ValueError(f"scene {name}: replica indices {idx} repeat; two runs of one replica cannot be pooled")
        # a twin's replica k names replica k of its base (paired seeds); the scene it is a twin of is the base
        conv = {ra.meta["scene"].get("convergence_of_base", ra.meta["scene"].get("convergence_of")) for ra in runs}
        if len(conv) != 1:
            raise ValueError(f"scene {name}: replicas disagree on convergence_of ({sorted(map(str, conv))})")
        groups.append(Group(runs=tuple(runs), name=name, label=runs[0].label, convergence_of=conv.pop() or None))
    return groups


def stationarity(g: Group) -> dict:
    """The preparation's stationarity over the replicas (`compare.stats.stationarity.set_verdict` on the checks):
    the test over replicas from two, the within-run test for one; each replica's own failures beside."""
    if g.preparation is not None:
        return g.preparation                     # computed once by `summarize`
    return set_verdict([(ra.checks or {}).get("stationarity", {}) for ra in g.runs],
                       [ra.meta["scene"]["name"] for ra in g.runs])


def replica_numbers(ra: RunAnalysis) -> dict[str, float]:
    """Every number the report gives for one replica, flat (quantity -> value)."""
    q: dict[str, float] = {}
    d = ra.d_mean
    if ra.fit is not None:
        for p in PARAMS:
            q[p] = ra.fit.values[p]
        q["r_f (mm)"] = 1e3 * ra.fit.r_f
        q["r_f / r_in"] = ra.fit.r_f / ra.cell.r_in
        q["displacement rms (d)"] = ra.fit.sigma_u / d
        if ra.fit.sigma_torque is not None:
            q["torque rms (of steady)"] = ra.fit.sigma_torque
    o = ra.obs or {}
    q["rings jammed (< 1 % of wall)"] = o.get("rings_jammed", np.nan)
    for j, w in enumerate(o.get("steady_omega_norm", [])):
        q[f"steady omega / wall, ring {j + 1}"] = w
    for key, name in (("torque_restart_same_over_steady", "torque on restart / steady"),
                      ("torque_after_reversal_over_steady", "torque after reversal / steady"),
                      ("travel_to_recover_90pct_d", "travel to 90 % of steady torque (d)")):
        if key in o:
            q[name] = o[key]
    for rr in o.get("rings_after_reversal", []):
        if rr["steady"] != 0 and np.isfinite(rr["transient"]):
            q[f"transient / steady omega, ring {rr['ring'] + 1}"] = rr["transient"] / rr["steady"]
    if ra.stress_law:
        q["stress exponent k"] = ra.stress_law["k"]
    mt = ra.m_track
    if mt:
        q["a*"] = mt["a_star"]
        q["m-fabric Pearson r"] = mt["agreement"]["pearson_r"]
        q["m-fabric rms"] = mt["agreement"]["rms"]
        q["lambda from fabric"] = mt["lam_fabric"]
        if ra.fit is not None:
            q["lambda from fabric / from kinematics"] = mt["lam_fabric"] / ra.fit.values["lam"]
    chk = ra.checks or {}
    for key, name in (("max_overlap_over_d", "largest overlap / d"),
                      ("inertial_number_inner", "inertial number near the inner wall"),
                      ("inertial_number_wall", "inertial number at the wall layer")):
        if chk.get(key) is not None:
            q[name] = chk[key]
    perf = ra.meta.get("performance", {})
    if perf.get("grain_steps_per_s"):
        q["grain-steps/s"] = perf["grain_steps_per_s"]
    return {k: float(v) for k, v in q.items()}


# Scale parameters (positive, spread over decades across replicas): their interval is taken on log values
# (a geometric mean with a multiplicative interval), so it cannot reach below zero.
LOG_SCALE = {"lam", "gamma", "zeta", "mu_over_sf", "a*", "lambda from fabric", "lambda from fabric / from kinematics",
             "grain-steps/s"}


def interval_of(key: str, values, level: float = 0.95, name: str = "") -> ensemble.Interval:
    v = np.asarray(values, float)
    if key in LOG_SCALE and np.all(v > 0):
        return ensemble.log_interval(v, level=level, name=name)
    return ensemble.interval(v, level=level, name=name)


def summarize(g: Group, level: float = 0.95) -> Group:
    """The group with numbers (per replica), summary (mean and interval) of every quantity all replicas have,
    and the preparation's stationarity over the replicas."""
    per = [replica_numbers(ra) for ra in g.runs]
    keys = [k for k in per[0] if all(k in p for p in per)]
    numbers = {k: [p[k] for p in per] for k in keys}
    summary = {k: interval_of(k, v, level, name=f"{g.name}: {k}") for k, v in numbers.items()
               if np.all(np.isfinite(v))}
    return dataclasses.replace(g, numbers=numbers, summary=summary, preparation=stationarity(g))


def skill(g: Group, n_boot: int = 2000, seed: int = 0) -> Group:
    """Skill of m_STZ against the null models, pooled over the replicas (block bootstrap over frames and
    replicas), for the kinematic fit and for lambda fitted to the fabric (one fitted number, like the relax
    null's eps_c)."""
    series = [(ra.name, ra.m_track) for ra in g.runs if ra.m_track]
    if len(series) != g.n:
        return g
    shapes = {mt["series"].m_dem.shape[1] for _, mt in series}
    if len(shapes) != 1:
        return g                                 # rings dropped differently: no common pooling
    reps = [mt["series"].replica(f"{name}-{i}") for i, (name, mt) in enumerate(series)]
    reps_lf = [mt["series"].replica(f"{name}-{i}", m_model=mt["m_model_lam_fabric"])
               for i, (name, mt) in enumerate(series)]
    return dataclasses.replace(g, skill=nulls.skill_scores(reps, n_boot=n_boot, seed=seed),
                               skill_lam_fabric=nulls.skill_scores(reps_lf, n_boot=n_boot, seed=seed))


def m_verdict(g: Group, n_boot: int = 2000, seed: int = 0) -> Group:
    """The decomposition and flip test (``mverdict.m_verdict``) over the replicas with a strain drive."""
    drives = [ra.m_track["drive"] for ra in g.runs if ra.m_track and ra.m_track.get("drive") is not None]
    if len(drives) != g.n or len({d.r.size for d in drives}) != 1:
        return g
    wall = _cost(g) / g.n               # per replica: they run CONCURRENT at once, so each one's time is the wall's
    return dataclasses.replace(g, mverdict=mverdict.m_verdict(drives, n_boot=n_boot, seed=seed,
                                                              replica_wall_s=wall or mverdict.REPLICA_WALL_S))


def _cost(g: Group) -> float:
    """CPU seconds of LIGGGHTS' loops over the group's replicas."""
    return float(sum(liggghts_time_s(ra.meta) or 0.0 for ra in g.runs))


def _flip_ratio(measured, predicted) -> float:
    """One replica's geometric mean over its flipped rings of measured / predicted flip strain (NaN: none)."""
    y, p = np.asarray(measured, float), np.asarray(predicted, float)
    ok = np.isfinite(y) & np.isfinite(p) & (y > 0) & (p > 0)
    return float(np.exp(np.mean(np.log(y[ok] / p[ok])))) if ok.any() else float("nan")


def verdict_numbers(g: Group) -> dict[str, list[float]]:
    """The Verdict's numbers that are computed across the replicas (so not in ``g.numbers``), per replica:
    each replica's skill against each null (kinematic fit and lambda fitted to the fabric), the m verdict's
    decomposition rows (ln MSE ratios: total, flow, amplitude, m dynamics, ...), its out-of-sample parameters
    (a*, eps_c, lambda_fab), and the flip test's measured / predicted flip strain per model (geometric mean
    over the replica's flipped rings). Only lists with one value per replica."""
    out: dict[str, list[float]] = {}
    for tag, rep in (("", g.skill), (", lambda from the fabric", g.skill_lam_fabric)):
        for null, res in (rep.results.items() if rep is not None else ()):
            out[f"skill vs {null}{tag}"] = [float(v) for v in res.per_replica]
    mv = g.mverdict
    if mv is not None:
        for k, v in mv.per_replica.items():
            out[f"m verdict: {mverdict.ROW_NAMES.get(k, k)}"] = [float(x) for x in v]
        for k, v in mv.params.items():
            out[_param_label(k)] = [float(x) for x in v]
        fr = mv.flip
        for model, pred in ((fr.predicted.items()) if fr is not None else ()):
            out[f"flip strain measured / {model}"] = [_flip_ratio(m, p) for m, p in zip(fr.measured, pred)]
    return {k: v for k, v in out.items() if len(v) == g.n}


def all_numbers(g: Group) -> dict[str, list[float]]:
    """Every per-replica number of the report: ``g.numbers`` (fit, steady profile, observations, checks) and
    ``verdict_numbers`` (skills, m verdict, flip test)."""
    return {**g.numbers, **verdict_numbers(g)}


def _what_changed(base: Group, twin: Group) -> str:
    """The settings the twin changes, base -> twin: grain size, timestep, Young's modulus, wall speed (only those
    that differ; the timestep and E always when nothing else does, so a row never reads empty)."""
    ra, rt = base.runs[0], twin.runs[0]
    mb, mt = ra.meta, rt.meta
    items = [("d", 1e3 * ra.d_mean, 1e3 * rt.d_mean, "mm"), ("dt", mb["timestep"], mt["timestep"], "s"),
             ("E", mb["grains"]["youngs_modulus"], mt["grains"]["youngs_modulus"], "Pa"),
             ("wall speed", mb.get("drive", {}).get("wall_speed", math.nan),
              mt.get("drive", {}).get("wall_speed", math.nan), "m/s")]
    moved = [it for it in items if math.isfinite(it[1]) and not math.isclose(it[1], it[2], rel_tol=1e-6)]
    return ", ".join(f"{k} {a:.3g} -> {b:.3g} {u}" for k, a, b, u in (moved or items[1:3]))


def _stiffness_only(base: Group, twin: Group) -> bool:
    """The twin changes only the grains' stiffness: another E at the same timestep fraction of the Rayleigh time.
    The grain counts (n_mobile, n_inner_wall, ...) are left out: the random glued walls differ by replica."""
    mb, mt = base.runs[0].meta, twin.runs[0].meta

    def material(g):
        return {k: v for k, v in g.items() if k != "youngs_modulus" and not k.startswith("n_")}
    same_rest = material(mb["grains"]) == material(mt["grains"])
    frac_b, frac_t = mb["timestep"] / mb["rayleigh_time"], mt["timestep"] / mt["rayleigh_time"]
    return (same_rest and mb["grains"]["youngs_modulus"] != mt["grains"]["youngs_modulus"]
            and abs(frac_b - frac_t) <= 1e-9 * frac_b)


def convergence_pairs(groups) -> list[tuple[Group, Group]]:
    """(base, twin) pairs for the convergence table: each twin against the scene it names (``convergence_of``),
    and, on a stiffness ladder (twins of one base that change only E), each rung against the rung below it, so
    that the table says where the numbers stop moving (kappa 1e3 -> 3e3, not only 390 -> 3e3)."""
    by_name = {g.name: g for g in groups}
    pairs = []
    for tw in (g for g in groups if g.convergence_of):
        base = by_name.get(tw.convergence_of)
        if base is None:
            raise ValueError(f"{tw.name} is a convergence twin of {tw.convergence_of!r}, which is not in this set")
        pairs.append((base, tw))
    for base in groups:
        rungs = sorted((tw for b, tw in pairs if b is base and _stiffness_only(base, tw)),
                       key=lambda g: g.runs[0].meta["grains"]["youngs_modulus"])
        rungs = [r for r in rungs if r.runs[0].meta["grains"]["youngs_modulus"] >
                 base.runs[0].meta["grains"]["youngs_modulus"]]
        pairs += list(zip(rungs[:-1], rungs[1:]))
    return pairs


# How fast LIGGGHTS ran, not what it computed: it moves with the machine's load, so it is no convergence number
# (each row carries both sides' cost instead).
COST = ("grain-steps/s",)


def convergence(base: Group, twin: Group, level: float = 0.95) -> list[dict]:
    """Twin against base, quantity by quantity (``all_numbers``: the Verdict's skills, decomposition and flip
    ratios included; the run speed, ``COST``, left out), on ensemble means against the replica scatter. A
    replica whose value is not finite (a null it cannot be scored against, a ring that does not flip) is left
    out of that quantity, and the counts say so. Each row carries the twin's own Verdict sentence
    (``twin_verdict``)."""
    rows = []
    what = _what_changed(base, twin)
    nb, nt = all_numbers(base), all_numbers(twin)
    verdict = twin_verdict(twin)
    for k in nb:
        if k not in nt or k in COST:
            continue
        a, b = np.asarray(nb[k], float), np.asarray(nt[k], float)
        a, b = a[np.isfinite(a)], b[np.isfinite(b)]
        if not (a.size and b.size):
            continue
        grid = _grid_param(k)
        if grid:
            # picked from a log grid: compare ln values, known to one grid step at best
            a, b, k = np.log(a), np.log(b), f"ln {k}"
            ch = ensemble.changed_beyond_scatter(a, b, level=level, name=k, resolution=grid)
            rel = math.expm1(ch.diff)
        else:
            ch = ensemble.changed_beyond_scatter(a, b, level=level, name=k)
            rel = ch.diff / abs(np.mean(a)) if np.mean(a) else np.nan
        rows.append({"base": base.name, "twin": twin.name, "run": base.label, "change": what, "quantity": k,
                     "rel_change": rel,
                     "cost_base_s": _cost(base), "cost_twin_s": _cost(twin),
                     "base_mean": float(np.mean(a)), "twin_mean": float(np.mean(b)),
                     "diff": ch.diff, "lo": ch.lo, "hi": ch.hi, "changed": ch.changed, "method": ch.method,
                     "n_base": ch.n_base, "n_twin": ch.n_twin, "replicas_base": base.n, "replicas_twin": twin.n,
                     "at_bound": _bound_text(k, base, twin), "twin_verdict": verdict})
    return rows


def _bound_text(quantity: str, base: Group, twin: Group) -> str:
    """'twin: 1 of 2 on its bound' for a fit parameter that some replicas' fits left on a bound of
    stz_fit.BOUNDS (their value is a bound, so the mean is one-sided), else ''."""
    out = []
    for side, g in (("base", base), ("twin", twin)):
        n = sum(quantity in getattr(getattr(ra, "fit", None), "at_bound", ()) for ra in g.runs)
        if n:
            out.append(f"{side}: {n} of {g.n} on its bound")
    return "; ".join(out)


def _param_label(p: str) -> str:
    return f"m verdict parameter {p} (out of sample)"


def _grid_param(quantity: str) -> float:
    """The ln step of the grid a Verdict parameter is picked from (``mverdict.GRID_PARAMS``), else 0."""
    return 1.0 / mverdict.GRID_PER_EFOLD if quantity in map(_param_label, mverdict.GRID_PARAMS) else 0.0


def _skill_text(rep) -> str:
    """'frozen 0.31 [0.12, 0.50], ...': the skill per null with the interval the Verdict quotes
    (``sensitivity.quoted_interval``: across replicas from 3, else the pooled bootstrap)."""
    def iv(res):
        q = quoted_interval(res, rep.n_rep)
        return f"{q.mean:.2f} [{q.lo:.2f}, {q.hi:.2f}]" if np.isfinite(q.lo) else f"{q.mean:.2f}"
    return ", ".join(f"{null} {iv(res)}" for null, res in rep.results.items())


def twin_verdict(g: Group) -> str:
    """The twin's own Verdict in sentences (pure): the skills of STZ's m against each null, the m verdict's
    why-sentence and the flip test, as the base's Verdict gives them."""
    out = []
    if g.skill is not None:
        out.append(f"Skill 1 - MSE_STZ/MSE_null against the nulls: {_skill_text(g.skill)}"
                   + (f"; with lambda fitted to the fabric: {_skill_text(g.skill_lam_fabric)}"
                      if g.skill_lam_fabric is not None else "") + ".")
    if g.mverdict is not None:
        out.append(mverdict.why_sentence(g.mverdict))
        out.append(mflip.flip_sentence(g.mverdict.flip))
    if not out:
        return f"{g.name}: no Verdict on m (no contact dumps after the reversal, or too few frames)."
    return f"{g.name} ({g.n} replica{'s' if g.n != 1 else ''}): " + " ".join(out)
