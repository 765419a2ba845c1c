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
from pathlib import Path
from typing import NamedTuple

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from compare.observables.torque import wall_travel  # noqa: E402
from compare.runs.protocol import time_of_theta_acc
from compare.stats import ensemble  # noqa: E402
from compare.study.analysis import RunAnalysis  # noqa: E402

plt.rcParams.update({"font.size": 9, "axes.titlesize": 9, "legend.fontsize": 7, "figure.dpi": 110})

BAND_ALPHA = 0.25
LOG_FLOOR = 1e-6          # |omega| / omega_wall below this is off the log panel (its axis starts at 1e-5)


# --- groups of replicas ----------------------------------------------------------------------------------------


@dataclass
class Group:
    """The replicas of one scene, drawn as one panel (or one row) of every figure.

    runs: the replicas' RunAnalysis (same cell, grain size and protocol; different seeds).
    label: panel title (default: the first replica's label).
    curves: the joint fit's dense model curves in the layout of ``analysis.model_curves`` ({"tau", "s_in",
        "u" [tau, ring], "m", ...}), at the radii ``curves["r"]`` if given, else at the first replica's fitted
        rings (``data.r``). None: the figures draw the mean of the replicas' own ``curves``.
    m_track: the joint fit's m tracking in the layout of ``tracking.m_tracking``; None: the replicas' own.
    """

    runs: list
    label: str = ""
    curves: dict | None = None
    m_track: dict | None = None

    def __post_init__(self):
        self.runs = list(self.runs)
        if not self.runs:
            raise ValueError(f"Group {self.label!r}: no replicas (a group needs at least one RunAnalysis)")
        for i, ra in enumerate(self.runs):
            if not isinstance(ra, RunAnalysis):
                raise TypeError(f"Group {self.label!r}: replica {i} is a {type(ra).__name__}, not a RunAnalysis")
        if not self.label:
            self.label = self.runs[0].label
        _check_replicas(self)

    @property
    def n(self) -> int:
        return len(self.runs)

    @property
    def first(self) -> RunAnalysis:
        """The replica whose protocol, cell and grain size label the axes (all replicas share them)."""
        return self.runs[0]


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
            out.append(Group(g.runs, label=getattr(g, "label", "") or "", curves=getattr(g, "curves", None),
                             m_track=getattr(g, "m_track", None)))
        elif isinstance(g, list | tuple):
            out.append(Group(g))
        else:
            raise TypeError(f"figures: group {i} is a {type(g).__name__}; expected a Group, a list of RunAnalysis "
                            f"or a RunAnalysis")
    return out


def _check_replicas(g: Group):
    """Replicas must share what the figure's axes assume: the protocol's phases, the grain size, the rings."""
    ref = g.first

    def phases(ra):
        return [(p["kind"], p["drive"]) for p in ra.proto.phases]

    for ra in g.runs[1:]:
        if phases(ra) != phases(ref):
            raise ValueError(f"group {g.label!r}: replica {ra.name!r} has the phases (kind, drive) {phases(ra)}, "
                             f"replica {ref.name!r} has {phases(ref)}; replicas must share the protocol")
        d0, d1 = ref.meta["grains"]["d_mean"], ra.meta["grains"]["d_mean"]
        if not np.isclose(d0, d1, rtol=1e-9):
            raise ValueError(f"group {g.label!r}: replica {ra.name!r} has d_mean = {d1:g} m, replica {ref.name!r} "
                             f"{d0:g} m; replicas must share the grain size")
        n0, n1 = ref.rings["ring"].nunique(), ra.rings["ring"].nunique()
        if n0 != n1:
            raise ValueError(f"group {g.label!r}: replica {ra.name!r} has {n1} rings, replica {ref.name!r} {n0}; "
                             f"analyse all replicas with the same ring count")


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


def _fill(ax, b: ensemble.Band, color, floor=None, **kw):
    """Shade the replica band (nothing for one replica: its band is NaN)."""
    if b.n < 2:
        return None
    lo = b.lo if floor is None else np.maximum(b.lo, floor)
    return ax.fill_between(b.x, lo, b.hi, color=color, alpha=BAND_ALPHA, lw=0, **kw)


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
            d = ra.meta["grains"]["d_mean"]
            xs.append(ra.data.theta * ra.cell.r_in / d)
            ys.append(ra.data.u[:, c[k]] / d)
        dem.append(RingBand(k, float(runs[0].data.r[cols[0][k]]),
                            replica_band(xs, ys, f"{group.label}: fig 2, ring at r = {runs[0].data.r[cols[0][k]]:g}")))

    def model_u(ra, cv, r):
        d = ra.meta["grains"]["d_mean"]
        after = cv["tau"] >= ra.data.t_rev
        i0 = int(np.argmin(np.abs(cv["tau"] - ra.data.t_rev)))
        x = (cv["tau"][after] - ra.data.t_rev) * ra.cell.r_in / d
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


def _torque_frame(ra: RunAnalysis):
    """Fig. 3's frame of one run: t0 (s, start of the steady phase before the reversal) and the d of inner
    wall travel per second (``observables.torque.wall_travel`` with the drive radius)."""
    d = ra.meta["grains"]["d_mean"]
    t0 = ra.proto.phase_before["step_start"] * ra.meta["timestep"]
    return t0, wall_travel(1.0, ra.proto.omega, ra.run.r_drive) / d


def torque_bands(group: Group) -> tuple[ensemble.Band | None, ensemble.Band | None]:
    """Fig. 3: torque / steady torque (paper's sign frame) against omega r_drive t / d from the start of the
    steady phase before the reversal, across replicas; and the model's s_in / s_in(reversal) on the same
    axis (joint fit, else the mean of the replicas' own fits). None where there is nothing to draw."""
    runs = [ra for ra in group.runs if ra.torque is not None and len(ra.torque)]
    if len(runs) != group.n:
        return None, None        # the torque was not dumped (in some replica): no ensemble to draw
    xs, ys = [], []
    for ra in runs:
        t0, scale = _torque_frame(ra)
        tq = ra.torque[ra.torque["step"] >= ra.proto.phase_before["step_start"]].sort_values("step")
        xs.append((tq["time"].to_numpy(float) - t0) * scale)
        ys.append(ra.proto.paper_frame(tq["torque"].to_numpy(float)) / abs(ra.obs["torque_steady"]))
    dem = replica_band(xs, ys, f"{group.label}: fig 3 torque")

    def model_s(ra, cv):
        t0, scale = _torque_frame(ra)
        t = time_of_theta_acc(cv["tau"], ra.proto, ra.meta)
        s_ref = abs(np.interp(ra.data.t_rev, cv["tau"], cv["s_in"]))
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


# --- drawing ---------------------------------------------------------------------------------------------------


def save(fig, out: Path, name: str) -> list[Path]:
    """Write a figure as PNG and PDF; returns the paths (none for a figure that was not drawn)."""
    if fig is None:
        return []
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}.png", out / f"{name}.pdf"]
    for p in paths:
        fig.savefig(p, bbox_inches="tight")
    plt.close(fig)
    return paths


def _ring_colors(n):
    return plt.cm.viridis(np.linspace(0.0, 0.9, n))


def _shade_phases(ax, ra: RunAnalysis, x0_step: float, x_per_step: float):
    """Grey stops, pink reversal, a +/- label per phase; x = (step - x0_step) * x_per_step."""
    for p in ra.proto.phases:
        x0, x1 = ((p["step_start"] - x0_step) * x_per_step, (p["step_end"] - x0_step) * x_per_step)
        if p["kind"] == "stop":
            ax.axvspan(x0, x1, color="0.88", lw=0)
        elif ra.proto.phases.index(p) == ra.proto.i_rev:
            ax.axvspan(x0, x1, color="#fde0dd", lw=0)
        lo, hi = ax.get_xlim()
        if (x0 + x1) / 2 < lo or (x0 + x1) / 2 > hi:
            continue
        ax.text((x0 + x1) / 2, 1.0, {"stop": "stop", "shear": "+" if p["drive"] > 0 else "−"}[p["kind"]],
                transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=7)


def fig_ring_omega(groups):
    """Fig. 1: ring angular velocities through stop, restart and reverse (linear, and |omega| on a log scale)."""
    groups = as_groups(groups)
    fig, axes = plt.subplots(len(groups), 2, figsize=(10.0, 2.7 * len(groups)), squeeze=False,
                             layout="constrained")
    for (ax, axl), g in zip(axes, groups):
        ra = g.first
        dt = ra.meta["timestep"]
        t_first = ra.proto.phases[0]["step_start"] * dt
        lin, log = omega_bands(g), omega_bands(g, absolute=True)
        for c, rb, rbl in zip(_ring_colors(len(lin)), lin, log):
            _fill(ax, rb.band, c)
            ax.plot(rb.band.x, rb.band.mean, ".-", ms=2, lw=0.6, color=c,
                    label=f"ring {rb.ring + 1}, r = {1e3 * rb.r:.1f} mm")
            _fill(axl, rbl.band, c, floor=LOG_FLOOR)
            axl.semilogy(rbl.band.x, np.maximum(rbl.band.mean, LOG_FLOOR), "-", lw=0.7, color=c)
        t_end = max(rb.band.x.max() for rb in lin)
        for a in (ax, axl):
            a.set_xlim(0, t_end)
            _shade_phases(a, ra, t_first / dt, dt)
            a.set_xlabel("time since the first shear (s)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel(r"$\omega_{ring}/\omega_{wall}$")
        axl.set_ylabel(r"$|\omega_{ring}|/\omega_{wall}$")
        axl.set_ylim(1e-5, 2)
        ax.set_title(f"{g.label} ({replicas_text(g.n)})", loc="left", pad=12)
        axl.legend(*ax.get_legend_handles_labels(), loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=6)
    return fig


def fig_displacement(groups):
    """Fig. 2: ring displacement after reversal against the inner wall's displacement."""
    groups = as_groups(groups)
    fig, axes = plt.subplots(1, len(groups), figsize=(3.6 * len(groups), 3.3), squeeze=False, layout="constrained")
    for k, (ax, g) in enumerate(zip(axes[0], groups)):
        dem, model = displacement_bands(g)
        cols = _ring_colors(len(dem))
        for c, rb in zip(cols, dem):
            _fill(ax, rb.band, c)
            ax.plot(rb.band.x, rb.band.mean, "o", ms=2.5, color=c, label=f"r = {1e3 * rb.r:.1f} mm")
        for rb in model or []:
            ax.plot(rb.band.x, rb.band.mean, "-", lw=0.8, color=cols[rb.ring])   # ring = index of its DEM ring
        ax.set_xlabel(r"wall travel $r_{in}\Theta$ after reversal ($d$)")
        if k == 0:
            ax.set_ylabel(r"ring displacement $u$ after reversal ($d$)")
        ax.set_title(f"({chr(97 + k)}) {g.label}\nDEM {replicas_text(g.n)}", loc="left")
        ax.legend(loc="upper left")
    fig.suptitle("points and bands: DEM, lines: STZ fit" + _model_note(groups), fontsize=8)
    return fig


def _model_note(groups) -> str:
    if any(g.curves is None and g.n > 1 for g in groups):
        return " (mean of the replicas' own fits where no joint fit is given)"
    return ""


def fig_torque(groups):
    """Fig. 3: normalised torque against omega r_drive t through restart, stop, reverse, stop, restart."""
    groups = as_groups(groups)
    fig, axes = plt.subplots(1, len(groups), figsize=(3.8 * len(groups), 3.1), squeeze=False, layout="constrained")
    for k, (ax, g) in enumerate(zip(axes[0], groups)):
        dem, model = torque_bands(g)
        if dem is None:
            ax.set_axis_off()
            continue
        ra = g.first
        dt = ra.meta["timestep"]
        t0, scale = _torque_frame(ra)
        # the mean is the axis' first line (its x is the one wall-travel definition the tests compare)
        ax.plot(dem.x, dem.mean, ".", ms=1.5, color="tab:blue", label=f"DEM, {replicas_text(g.n)}")
        _fill(ax, dem, "tab:blue")
        if model is not None:
            ax.plot(model.x, model.mean, "-", color="tab:red", lw=1.0, label="STZ")
        ax.set_xlim(0, dem.x.max())
        _shade_phases(ax, ra, t0 / dt, dt * scale)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel(r"$\omega r_{in} t$ ($d$)")
        if k == 0:
            ax.set_ylabel("torque / steady torque")
        ax.set_title(f"({chr(97 + k)}) {g.label}", loc="left", pad=12)
        ax.legend(loc="lower right")
    return fig


def _spread(values, fmt=".2f") -> str:
    """One number per replica as 'x' (one) or 'mean ± sd' (several)."""
    v = np.asarray(values, float)
    if v.size == 1:
        return f"{v[0]:{fmt}}"
    return f"{v.mean():{fmt}} ± {v.std(ddof=1):{fmt}}"


def fig_m_fabric(groups):
    """Fig. 4: m_STZ (lines) and m_DEM (points and band) per ring after reversal, and their scatter."""
    drawn = [(g, mb) for g in as_groups(groups) if (mb := m_bands(g)) is not None]
    if not drawn:
        return None
    fig, axes = plt.subplots(len(drawn), 2, figsize=(7.5, 3.0 * len(drawn)), squeeze=False, layout="constrained",
                             gridspec_kw={"width_ratios": [2, 1]})
    for (ax, axs), (g, mb) in zip(axes, drawn):
        cols = _ring_colors(len(mb.dem))
        big = 1.2
        for c, rb, md, mf in zip(cols, mb.dem, mb.model_dense, mb.model_at_frames):
            _fill(ax, rb.band, c)
            ax.plot(rb.band.x, rb.band.mean, "o", ms=2.5, color=c, label=f"r = {1e3 * rb.r:.1f} mm")
            ax.plot(md.band.x, md.band.mean, "-", color=c, lw=1)
            if rb.band.n > 1:
                axs.errorbar(mf, rb.band.mean, yerr=rb.band.hi - rb.band.mean, fmt="o", ms=2.5, color=c, lw=0.5)
                big = max(big, float(np.max(np.abs(rb.band.hi))) * 1.05, float(np.max(np.abs(rb.band.lo))) * 1.05)
            else:
                axs.plot(mf, rb.band.mean, "o", ms=2.5, color=c)
            big = max(big, float(np.max(np.abs(rb.band.mean))) * 1.05)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel(r"inner wall travel after reversal ($d$)")
        ax.set_ylabel(r"$m$ (lines STZ, points $a_{r\theta}/a^*$)")
        weights = sorted(set(mb.weightings))
        wtxt = weights[0] if len(weights) == 1 else "/".join(weights) + " (differs between replicas)"
        etxt = ""
        if mb.empty_rings:
            etxt = f"; no contacts at r = {', '.join(f'{1e3 * r:.1f}' for r in mb.empty_rings)} mm"
        ax.set_title(f"{g.label}: {wtxt} fabric, a* = {_spread(mb.a_star, '.3g')}; {replicas_text(g.n)}{etxt}",
                     loc="left")
        ax.legend(ncol=2, loc="lower right")
        lim = [-big, big]
        axs.plot(lim, lim, "k--", lw=0.6)
        axs.set_xlim(lim)
        axs.set_ylim(lim)
        axs.set_xlabel(r"$m_{STZ}$")
        axs.set_ylabel(r"$m_{DEM}$")
        axs.set_title(f"r = {_spread(mb.pearson_r)}, rms = {_spread(mb.rms)}", loc="left")
    return fig


def fig_error_cost(solver_table, dem_points, conv_table=None):
    """Fig. 5: error against run time, (a) the STZ solver, (b) DEM observables' standard error."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(8.0, 3.8), layout="constrained")
    for method, g in solver_table.groupby("method"):
        g = g.sort_values("time_s")
        a.loglog(g["time_s"], g["error"], "o-", ms=3, label=method)
    a.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    a.set_xlabel("CPU time per solve (s)")
    a.set_ylabel("max relative error")
    a.set_title("(a) STZ solve, paper 1 mm case", loc="left")
    a.legend()
    for (label, obs), g in dem_points.groupby(["run", "observable"]):
        b.loglog(g["cost_s"], g["sem_rel"], "o-", ms=3, label=f"{label}: {obs}")
    if conv_table is not None and len(conv_table):
        for (label, q), g in conv_table.groupby(["run", "quantity"]):
            if q not in ("torque after reversal / steady", "steady omega / wall, ring 1"):
                continue
            b.loglog(g["cost_base_s"], np.abs(g["rel_change"]), "*", ms=9,
                     label=f"{label}: |change of {q}| ({g['twin'].iloc[0]})")
    b.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    b.set_xlabel("DEM cost (CPU s): averaging window; stars: whole run")
    b.set_ylabel("relative error of a window average")
    b.set_title("(b) DEM steady observables", loc="left")
    b.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    return fig


def fig_stress(groups):
    """Fig. 6: measured sigma_rtheta(r) against the 1/r (eq. 15) and 1/r^2 (torque balance) laws."""
    drawn = [(g, sb) for g in as_groups(groups) if (sb := stress_band(g)) is not None]
    if not drawn:
        return None
    fig, axes = plt.subplots(1, len(drawn), figsize=(3.8 * len(drawn), 3.2), squeeze=False, layout="constrained")
    for k, (ax, (g, sb)) in enumerate(zip(axes[0], drawn)):
        b = sb.band
        r_mm = b.x * 1e3
        if b.n > 1:
            ax.fill_between(r_mm, b.lo, b.hi, color="0.6", alpha=BAND_ALPHA, lw=0)
            ax.plot(r_mm, b.mean, "o", ms=3, color="k", label=f"DEM (Love-Weber), {replicas_text(b.n)}")
            ktxt = f"{sb.k:.2f}\n(95 % interval; within-run fit error ± {sb.k_se:.2f})"
        else:
            ax.errorbar(r_mm, b.mean, yerr=sb.sem, fmt="o", ms=3, color="k", label="DEM (Love-Weber), 1 replica")
            ktxt = f"{sb.k.mean:.2f} ± {sb.k_se:.2f} (within-run)"
        rr = np.linspace(b.x.min(), b.x.max(), 100)
        ax.plot(rr * 1e3, sb.law["A1"] / rr, "-", color="tab:red", label=r"$\propto 1/r$ (eq. 15)")
        ax.plot(rr * 1e3, sb.law["A2"] / rr ** 2, "--", color="tab:blue", label=r"$\propto 1/r^2$ (torque balance)")
        if sb.torque_sigma is not None:
            ax.plot(rr * 1e3, sb.torque_sigma * (g.first.cell.r_in / rr) ** 2, ":", color="0.4",
                    label="from wall torque")
        ax.set_xlabel("r (mm)")
        if k == 0:
            ax.set_ylabel(r"$\sigma_{r\theta}$ (Pa), steady")
        ax.set_title(f"({chr(97 + k)}) {g.label}\nfitted exponent k = {ktxt}", loc="left")
        ax.legend()
    return fig


def fig_models(groups):
    """Fig. 7: STZ against NGF over the DEM: (a) the steady ring profile on a log scale, (b) the torque after
    the reversal. Each group's replicas: DEM mean +- sd, and the mean of the models' predictions."""
    groups = [g for g in groups if any(p and "table" in p for p in (getattr(g, "model_runs", None) or []))]
    if not groups:
        return None
    fig, axes = plt.subplots(len(groups), 2, figsize=(8.0, 3.0 * len(groups)), squeeze=False, layout="constrained")
    for (a, b), g in zip(axes, groups):
        per = [p for p in g.model_runs if p and "table" in p]
        w = g.runs[0].proto.omega
        d = g.runs[0].meta["grains"]["d_mean"]
        r = per[0]["r"] * 1e3
        for key, style, label in (("omega_dem", "o", "DEM"), ("omega_stz", "-", "STZ"), ("omega_ngf", "--", "NGF")):
            y = np.abs(np.array([p[key] for p in per])) / w
            a.semilogy(r, y.mean(axis=0), style, ms=3, label=label + (" (mean ± sd)" if key == "omega_dem" else ""))
            if key == "omega_dem" and len(per) > 1:
                a.fill_between(r, np.maximum(y.mean(0) - y.std(0, ddof=1), 1e-6), y.mean(0) + y.std(0, ddof=1),
                               alpha=0.3, lw=0)
        a.set_xlabel("r (mm)")
        a.set_ylabel(r"steady $|\omega|/\omega_{wall}$")
        a.set_title(f"{g.label}: steady profile, {len(per)} replica(s)", loc="left")
        a.legend(fontsize=7)
        x = per[0]["theta"] * g.runs[0].data.cell.r_in / d
        for key, style, label in (("torque_dem", "o", "DEM"), ("torque_stz", "-", "STZ"), ("torque_ngf", "--", "NGF")):
            ys = [p[key] for p in per if p.get(key) is not None]
            if ys:
                b.plot(x, np.mean(ys, axis=0), style, ms=2.5, label=label)
        b.axhline(1.0, color="0.5", lw=0.5)
        b.set_xlabel(r"wall travel after reversal ($d$)")
        b.set_ylabel("torque / steady torque")
        b.set_title("after the reversal", loc="left")
        b.legend(fontsize=7)
    return fig


def draw_all(groups, solver_table, dem_points, conv_table=None):
    """(key, file name, Figure or None) for every figure of the report; groups as ``as_groups`` reads them."""
    given = groups if isinstance(groups, list | tuple) else [groups]
    groups = as_groups(groups)
    return [("fig1", "fig1_ring_omega", fig_ring_omega(groups)),
            ("fig2", "fig2_displacement", fig_displacement(groups)),
            ("fig3", "fig3_torque", fig_torque(groups)),
            ("fig4", "fig4_m_fabric", fig_m_fabric(groups)),
            ("fig5", "fig5_error_cost", fig_error_cost(solver_table, dem_points, conv_table)),
            ("fig6", "fig6_stress", fig_stress(groups)),
            ("fig7", "fig7_stz_vs_ngf", fig_models(given))]
