"""Paper-style figures, PNG and PDF: per scene the DEM ensemble mean with a replica band, and the STZ lines.

Reads nothing. Every figure takes *groups*: one group per scene (cell, grain size, protocol) holding its
replicas, the RunAnalysis of runs that differ only in their random packing. A plain list of RunAnalysis is
read as one single-replica group per run, a list of lists as one group per inner list (``as_groups``).

Per group a figure draws the ensemble mean of the DEM data and the band mean +- one replica standard
deviation (``ensemble.band``, kind "sd": the scatter of a single run, not the interval of the mean), and says
"mean ± sd of N replicas" or "1 replica" (then the single run is drawn as it is, without a band). The STZ
lines are the group's joint-fit curves when the group carries them (``Group.curves``, ``Group.m_track``),
else the mean of the replicas' own fit curves (thin).

The numbers behind each figure come from the ``*_bands`` functions (pure, no drawing), so that the tests can
check the band against a known truth; the ``fig_*`` functions only draw what those return.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from compare.observables.torque import wall_travel_d
from compare.runs.protocol import time_of_theta_acc
from compare.stats import ensemble
from compare.study.analysis import RunAnalysis
from compare.study.replicas import Group

def as_groups(groups) -> list[Group]:
    """Groups from what a caller has: Group objects, any object with ``.runs`` (and optional ``.label``,
    ``.curves``, ``.m_track``), lists of RunAnalysis (one group each), or bare RunAnalysis (a group of one)."""
    if isinstance(groups, Group | RunAnalysis):
        groups = [groups]
    out = []
    for i, g in enumerate(groups):
        if isinstance(g, Group):
            out.append(g)
        elif isinstance(g, RunAnalysis):
            out.append(Group([g]))
        elif hasattr(g, "runs"):
            out.append(Group(tuple(g.runs), label=getattr(g, "label", "") or "", curves=getattr(g, "curves", None),
                             m_track=getattr(g, "m_track", None)))
        elif isinstance(g, list | tuple):
            out.append(Group(g))
        else:
            raise TypeError(f"figures: group {i} is a {type(g).__name__}; expected a Group, a list of RunAnalysis "
                            f"or a RunAnalysis")
    return out


def replicas_text(n: int) -> str:
    return "1 replica" if n == 1 else f"mean ± sd of {n} replicas"


class RingBand(NamedTuple):
    """One ring's curve across replicas: its index, mid radius (m) and Band (mean, lo, hi on x)."""

    ring: int
    r: float
    band: ensemble.Band


def replica_band(xs, ys, what: str = "curve") -> ensemble.Band:
    """Ensemble mean and sd band of one curve y_i(x_i) per replica.

    Frames that align (every replica has the same x) are stacked as they are, dropping the x where any
    replica has no finite value; otherwise each replica's finite points are interpolated onto the x range
    they all cover (``ensemble.on_common_grid``, linear, no extrapolation). One replica: its finite points.
    ``what`` names the curve in errors.
    """
    xs = [np.asarray(x, float) for x in xs]
    ys = [np.asarray(y, float) for y in ys]
    if not xs:
        raise ValueError(f"{what}: no replicas")
    if all(x.shape == xs[0].shape and np.array_equal(x, xs[0]) for x in xs):
        x = xs[0]
        c = np.vstack(ys)
        ok = np.isfinite(x) & np.isfinite(c).all(axis=0)
        if ok.sum() < 1:
            raise ValueError(f"{what}: no x where every replica has a finite value")
        return ensemble.band(c[:, ok], x[ok])
    clean = []
    for i, (x, y) in enumerate(zip(xs, ys)):
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.sum() < 2:
            raise ValueError(f"{what}: replica {i} has {int(ok.sum())} finite point(s); need 2 to interpolate")
        clean.append((x[ok], y[ok]))
    try:
        grid, curves = ensemble.on_common_grid([c[0] for c in clean], [c[1] for c in clean])
    except ValueError as exc:
        raise ValueError(f"{what}: {exc}") from None
    return ensemble.band(curves, grid)


def _by_radius(rs_per_replica, what: str) -> list[list[int]]:
    """Column indices, per replica, of the rings every replica has (matched by radius to 1e-9 m), in the
    first replica's order. A ring one replica lacks (e.g. dropped for NaN) is left out of the ensemble."""
    keys = [[int(round(float(r) * 1e9)) for r in rs] for rs in rs_per_replica]
    shared = [k for k in keys[0] if all(k in ks for ks in keys[1:])]
    if not shared:
        raise ValueError(f"{what}: the replicas share no ring radius ({[list(r) for r in rs_per_replica]})")
    return [[ks.index(k) for k in shared] for ks in keys]


# --- the numbers behind each figure (pure) ---------------------------------------------------------------------


def omega_bands(group: Group, absolute: bool = False) -> list[RingBand]:
    """Fig. 1: per ring, omega_ring / omega_wall (|omega| if ``absolute``: the mean of |omega|, whose band
    the log panel needs) against time since the first shear (s), across the replicas."""
    per_ring: dict[int, list] = {}
    for ra in group.runs:
        dt = ra.meta["timestep"]
        t_first = ra.proto.phases[0]["step_start"] * dt
        rings = ra.rings[ra.rings["step"] * dt >= t_first]
        for ring, g in rings.groupby("ring"):
            g = g.sort_values("step")
            w = g["omega"].to_numpy(float) / ra.proto.omega
            per_ring.setdefault(int(ring), []).append((g["time"].to_numpy(float) - t_first,
                                                       np.abs(w) if absolute else w, float(g["r_mid"].iloc[0])))
    out = []
    for ring, items in sorted(per_ring.items()):
        if len(items) != group.n:
            continue    # a ring with no frame in some replica has no ensemble
        b = replica_band([i[0] for i in items], [i[1] for i in items], f"{group.label}: fig 1, ring {ring}")
        out.append(RingBand(ring, items[0][2], b))
    return out


def displacement_bands(group: Group) -> tuple[list[RingBand], list[RingBand] | None]:
    """Fig. 2: per ring, the displacement u / d since the reversal against the inner wall's travel
    r_in Theta / d, across replicas (DEM), and the model's (the joint fit's, else the mean of the replicas'
    own fits; None without any fit)."""
    runs = [ra for ra in group.runs if ra.data is not None]
    if not runs:
        return [], None
    cols = _by_radius([ra.data.r for ra in runs], f"{group.label}: fig 2")
    dem = []
    for k in range(len(cols[0])):
        xs, ys = [], []
        for ra, c in zip(runs, cols):
            d = ra.d_mean
            xs.append(ra.data.theta * ra.cell.r_in / d)
            ys.append(ra.data.u[:, c[k]] / d)
        dem.append(RingBand(k, float(runs[0].data.r[cols[0][k]]),
                            replica_band(xs, ys, f"{group.label}: fig 2, ring at r = {runs[0].data.r[cols[0][k]]:g}")))

    def model_u(ra, cv, r):
        d = ra.d_mean
        after = cv["theta_acc"] >= ra.data.t_rev
        i0 = int(np.argmin(np.abs(cv["theta_acc"] - ra.data.t_rev)))
        x = (cv["theta_acc"][after] - ra.data.t_rev) * ra.cell.r_in / d
        return x, (np.asarray(cv["u"])[after] - np.asarray(cv["u"])[i0]) / d, np.asarray(r, float)

    if group.curves is not None:
        x, u, r = model_u(runs[0], group.curves, group.curves.get("r", runs[0].data.r))
        if u.shape[1] != r.size:
            raise ValueError(f"group {group.label!r}: curves['u'] has {u.shape[1]} rings but the curves' radii "
                             f"are {r.size}; give curves['r']")
        dem_c, cv_c = _by_radius([[rb.r for rb in dem], r], f"{group.label}: fig 2 joint-fit curves")
        return dem, [RingBand(k, dem[k].r, ensemble.band(u[None, :, j], x)) for k, j in zip(dem_c, cv_c)]
    fitted = [(ra, c) for ra, c in zip(runs, cols) if ra.curves is not None]
    if not fitted:
        return dem, None
    lines = [model_u(ra, ra.curves, ra.data.r) for ra, _ in fitted]
    model = []
    for k in range(len(cols[0])):
        b = replica_band([ln[0] for ln in lines], [ln[1][:, c[k]] for ln, (_, c) in zip(lines, fitted)],
                         f"{group.label}: fig 2 model, ring {k}")
        model.append(RingBand(k, dem[k].r, b))
    return dem, model


def torque_frame(ra: RunAnalysis):
    """Fig. 3's frame of one run: t0 (s, start of the steady phase before the reversal) and the d of inner
    wall travel per second (``observables.torque.wall_travel_d`` with the drive radius)."""
    t0 = ra.proto.phase_before["step_start"] * ra.meta["timestep"]
    return t0, wall_travel_d(1.0, ra.proto.omega, ra.run.r_drive, ra.d_mean)


def torque_bands(group: Group) -> tuple[ensemble.Band | None, ensemble.Band | None]:
    """Fig. 3: torque / steady torque (paper's sign frame) against omega r_drive t / d from the start of the
    steady phase before the reversal, across replicas; and the model's s_in / s_in(reversal) on the same
    axis (joint fit, else the mean of the replicas' own fits). None where there is nothing to draw."""
    runs = [ra for ra in group.runs if ra.torque is not None and len(ra.torque)]
    if len(runs) != group.n:
        return None, None        # the torque was not dumped (in some replica): no ensemble to draw
    xs, ys = [], []
    for ra in runs:
        t0, scale = torque_frame(ra)
        tq = ra.torque[ra.torque["step"] >= ra.proto.phase_before["step_start"]].sort_values("step")
        xs.append((tq["time"].to_numpy(float) - t0) * scale)
        ys.append(ra.proto.paper_frame(tq["torque"].to_numpy(float)) / ra.torque_steady)
    dem = replica_band(xs, ys, f"{group.label}: fig 3 torque")

    def model_s(ra, cv):
        t0, scale = torque_frame(ra)
        t = time_of_theta_acc(cv["theta_acc"], ra.proto, ra.meta)
        s_ref = abs(np.interp(ra.data.t_rev, cv["theta_acc"], cv["s_in"]))
        ok = np.isfinite(t) & (t >= t0)
        return (t[ok] - t0) * scale, np.asarray(cv["s_in"])[ok] / s_ref

    if group.curves is not None:
        x, s = model_s(runs[0], group.curves)
        return dem, ensemble.band(s[None, :], x)
    fitted = [ra for ra in runs if ra.curves is not None and ra.data is not None]
    if not fitted:
        return dem, None
    lines = [model_s(ra, ra.curves) for ra in fitted]
    return dem, replica_band([ln[0] for ln in lines], [ln[1] for ln in lines], f"{group.label}: fig 3 model")


@dataclass
class MBands:
    """Fig. 4 data of one group: per ring m_DEM (band), the model's m on a dense grid and at the DEM's frames
    (interpolated onto the band's travel), plus what the titles quote."""

    dem: list[RingBand]
    model_dense: list[RingBand]
    model_at_frames: list[np.ndarray]
    weightings: list[str]          # fabric weighting each replica's tracking kept
    a_star: list[float]
    rms: list[float]
    pearson_r: list[float]
    empty_rings: list[float]       # radii (m) left out: no finite m_DEM in some replica


def m_bands(group: Group) -> MBands | None:
    """Fig. 4: per ring after the reversal, m_DEM = a_rt / a* against inner wall travel / d across replicas,
    and m_STZ (the joint fit's tracking, else the mean of the replicas' own). None if no replica has one."""
    runs = [ra for ra in group.runs if ra.m_track is not None]
    if not runs:
        return None
    mts = [ra.m_track for ra in runs]
    joint = [group.m_track] if group.m_track is not None else []
    allcols = _by_radius([mt["r"] for mt in mts + joint], f"{group.label}: fig 4")
    cols = allcols[:len(mts)]
    model_src, mcols = (joint, allcols[len(mts):]) if joint else (mts, cols)
    dem, dense, at_frames, empty = [], [], [], []
    for k in range(len(cols[0])):
        r = float(mts[0]["r"][cols[0][k]])
        if any(np.isfinite(np.asarray(mt["m_dem"])[:, c[k]]).sum() < 2 for mt, c in zip(mts, cols)):
            empty.append(r)     # a ring without contacts (NaN fabric) in some replica: no m_DEM to draw
            continue
        b = replica_band([mt["travel_d"] for mt in mts], [np.asarray(mt["m_dem"])[:, c[k]] for mt, c in zip(mts, cols)],
                         f"{group.label}: fig 4, m_DEM at r = {r:g}")
        dem.append(RingBand(k, r, b))
        bd = replica_band([mt["travel_model_d"] for mt in model_src],
                          [np.asarray(mt["m_model_dense"])[:, c[k]] for mt, c in zip(model_src, mcols)],
                          f"{group.label}: fig 4, m_STZ at r = {r:g}")
        dense.append(RingBand(k, r, bd))
        bf = replica_band([mt["travel_d"] for mt in model_src],
                          [np.asarray(mt["m_model"])[:, c[k]] for mt, c in zip(model_src, mcols)],
                          f"{group.label}: fig 4, m_STZ at the frames, r = {r:g}")
        at_frames.append(np.interp(b.x, bf.x, bf.mean))
    if not dem:
        return None
    return MBands(dem, dense, at_frames, [mt["weighting"] for mt in mts], [float(mt["a_star"]) for mt in mts],
                  [float(mt["agreement"]["rms"]) for mt in mts], [float(mt["agreement"]["pearson_r"]) for mt in mts],
                  empty)


@dataclass
class StressBand:
    """Fig. 6 data of one group: the steady sigma_rtheta(r) across replicas (band over r; ``sem`` the
    within-run batch-means error, shown for a single replica), the laws fitted to the mean profile, the
    exponent k across replicas (Interval), the fit's within-run k_se and the wall stress from the torque.
    law: {"A1", "A2"}, the 1/r and 1/r^2 amplitudes (mean over the replicas' own fits)."""

    band: ensemble.Band
    sem: np.ndarray
    law: dict
    k: ensemble.Interval
    k_se: float
    torque_sigma: float | None


def stress_band(group: Group) -> StressBand | None:
    """Fig. 6: the steady sigma_rtheta per ring, mean and sd across replicas; exponent k per replica and its
    ensemble interval (``ensemble.interval``: Student-t for 2-9 replicas, none for one). None without data."""
    runs = [ra for ra in group.runs if ra.stress_law is not None]
    if not runs:
        return None
    sls = [ra.stress_law for ra in runs]
    cols = _by_radius([sl["r"] for sl in sls], f"{group.label}: fig 6")
    r = np.asarray(sls[0]["r"], float)[cols[0]]
    sig = np.array([np.asarray(sl["sigma_rt"], float)[c] for sl, c in zip(sls, cols)])
    sem = np.array([np.asarray(sl["sigma_rt_sem"], float)[c] for sl, c in zip(sls, cols)]).mean(axis=0)
    b = replica_band([r] * len(sls), list(sig), f"{group.label}: fig 6 sigma_rtheta")
    k = ensemble.interval([sl["k"] for sl in sls], name=f"{group.label}: stress exponent k")
    ts = [sl["torque_sigma"] for sl in sls if sl.get("torque_sigma") is not None]
    # the 1/r and 1/r^2 amplitudes are linear least squares in sigma: the mean of the replicas' own fits
    # (stress_law.power_law_fit, once per replica) is the fit to the mean profile
    law = {a: float(np.mean([sl[a] for sl in sls])) for a in ("A1", "A2")}
    return StressBand(b, np.interp(b.x, r, sem), law, k,
                      float(np.mean([sl["k_se"] for sl in sls])), float(np.mean(ts)) if ts else None)


# --- Fig. 5: which replica a DEM error-cost row is, and scipy's best setting from the benchmark ----------------


def with_replicas(dem_points, groups=()):
    """``dem_points`` (rows of ``study.error_cost.dem_error_cost``, concatenated run by run in the order of the
    groups' runs) with a column "replica": the run's name where the rows match the groups' runs, else
    "replica k" counted from 1 within its scene label. A run's rows have each (observable, windows) once, so
    a pair seen again in the same label starts the next replica."""
    df = dem_points.copy()
    if not len(df):
        df["replica"] = []
        return df
    names = {}
    for g in as_groups(groups):
        for ra in g.runs:
            names.setdefault(ra.label, []).append(ra.name)
    idx, seen, count = [], {}, {}
    for run, obs, win in zip(df["run"], df["observable"], df["windows"]):
        k = count.setdefault(run, 0)
        if (obs, win) in seen.setdefault(run, set()):
            count[run] = k = k + 1
            seen[run] = set()
        seen[run].add((obs, win))
        idx.append(k)
    out = []
    for run, k in zip(df["run"], idx):
        known = names.get(run, [])
        out.append(known[k] if len(known) == count[run] + 1 else f"replica {k + 1}")
    df["replica"] = out
    return df


def scipy_best(bench_dir, law: str = "1/r", ours: bool = False):
    """Scipy's best setting per error from ``make bench`` (``bench_dir``/stz.json, written by
    benchmarks/bench_stz.py): the lower-left front of every scipy solver's (CPU time, max error) points for
    one stress law, as a DataFrame (time_s, error, setting), sorted by time; ``ours``: the front of the stz
    solver's points instead (the same benchmark case, so the two compare like with like). None when the file
    is absent, unreadable or has no usable rows (the figure then says to run make bench)."""
    import json
    from pathlib import Path

    import pandas as pd

    if bench_dir is None:
        return None
    path = Path(bench_dir) / "stz.json"
    try:
        points = json.loads(path.read_text())["laws"][law]["points"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    rows = []
    for q in points if isinstance(points, list) else []:
        try:
            solver, t = str(q["solver"]), float(q["time"])
            e = float(q["err"]["max"] if isinstance(q["err"], dict) else q["err"])
        except (KeyError, TypeError, ValueError):
            continue
        if solver.startswith("stz") != ours or not (np.isfinite(t) and np.isfinite(e) and t > 0 and e > 0):
            continue
        rows.append({"time_s": t, "error": e,
                     "setting": f"{solver}, rtol {q.get('rtol', '?'):.0e}, {q.get('n_intervals', '?')} intervals"
                     if isinstance(q.get("rtol"), float) else solver})
    if not rows:
        return None
    df = pd.DataFrame(rows).sort_values(["time_s", "error"])
    front = df[df["error"] < df["error"].cummin().shift(fill_value=np.inf)]   # each faster point is also better
    return front.reset_index(drop=True)


@dataclass(frozen=True)
class FlipPoints:
    """The numbers behind Fig. 8: flip strains per replica and ring (measured, each model's), and the
    decomposition rows (name, point, lo, hi) of the group's m verdict."""

    r: list                 # per replica, ring radii (m)
    measured: list          # per replica, plastic strain at the flip of a_rt
    predicted: dict         # model -> per replica
    rows: list              # (label, point, lo, hi)
    lambda_flip: object


def flip_points(group: Group) -> FlipPoints | None:
    """Fig. 8's data from the group's ``mverdict`` (None without one)."""
    mv = getattr(group, "mverdict", None)
    if mv is None or mv.flip is None:
        return None
    fr = mv.flip
    rows = [(k, v.point, v.lo, v.hi) for k, v in mv.rows.items()]
    return FlipPoints(fr.r, fr.measured, fr.predicted, rows, fr.lambda_flip)
