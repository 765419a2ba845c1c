"""Paper-style figures, PNG and PDF: the drawing of what compare.report.figure_data computes.

Every ``fig_*`` function takes groups (``figure_data.as_groups``) and only draws the bands and lines the
``*_bands`` functions of ``figure_data`` return; ``draw_all`` gives every figure of the report.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from compare.report import figure_data  # noqa: E402
from compare.report.figure_data import (  # noqa: E402
    torque_frame,
    as_groups,
    displacement_bands,
    m_bands,
    omega_bands,
    replicas_text,
    stress_band,
    torque_bands,
)
from compare.stats import ensemble  # noqa: E402
from compare.study.analysis import RunAnalysis  # noqa: E402

plt.rcParams.update({"font.size": 9, "axes.titlesize": 9, "legend.fontsize": 7, "figure.dpi": 110})

BAND_ALPHA = 0.25
LOG_FLOOR = 1e-6          # |omega| / omega_wall below this is off the log panel (its axis starts at 1e-5)


def _fill(ax, b: ensemble.Band, color, floor=None, **kw):
    """Shade the replica band (nothing for one replica: its band is NaN)."""
    if b.n < 2:
        return None
    lo = b.lo if floor is None else np.maximum(b.lo, floor)
    return ax.fill_between(b.x, lo, b.hi, color=color, alpha=BAND_ALPHA, lw=0, **kw)


# --- drawing ---------------------------------------------------------------------------------------------------


def save(fig, out: Path, name: str) -> list[Path]:
    """Write a figure as PNG and PDF; returns the paths (none for a figure that was not drawn)."""
    if fig is None:
        return []
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}.png", out / f"{name}.pdf"]
    # bbox_inches="tight" draws the figure once to measure it and again to write it, per file: measure once
    fig.draw_without_rendering()
    bbox = fig.get_tightbbox(fig.canvas.get_renderer()).padded(plt.rcParams["savefig.pad_inches"])
    for p in paths:
        fig.savefig(p, bbox_inches=bbox)
    plt.close(fig)
    return paths


def _ring_colors(n):
    return plt.cm.viridis(np.linspace(0.0, 0.9, n))


LABEL_GAP = 0.07          # axes fraction between phase-label centres below which a label moves up a row


def _shade_phases(ax, ra: RunAnalysis, x0_step: float, x_per_step: float) -> int:
    """Grey stops, pink reversal, a +/- label per phase; x = (step - x0_step) * x_per_step.

    A label closer than LABEL_GAP to the one before it in its row goes one row up (short stops between
    shear phases), so no two labels overlap; returns the number of label rows (for the title's pad)."""
    lo, hi = ax.get_xlim()
    last: list[float] = []          # x (axes fraction) of the last label in each row
    for i, p in enumerate(ra.proto.phases):
        x0, x1 = ((p["step_start"] - x0_step) * x_per_step, (p["step_end"] - x0_step) * x_per_step)
        if p["kind"] == "stop":
            ax.axvspan(x0, x1, color="0.88", lw=0)
        elif i == ra.proto.i_rev:
            ax.axvspan(x0, x1, color="#fde0dd", lw=0)
        xm = (x0 + x1) / 2
        if xm < lo or xm > hi:
            continue
        f = (xm - lo) / (hi - lo)
        row = next((k for k, x in enumerate(last) if f - x >= LABEL_GAP), len(last))
        if row == len(last):
            last.append(f)
        last[row] = f
        ax.text(f, 1.0 + 0.075 * row, {"stop": "stop", "shear": "+" if p["drive"] > 0 else "−"}[p["kind"]],
                transform=ax.transAxes, ha="center", va="bottom", fontsize=7)
    return max(len(last), 1)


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
            rows = _shade_phases(a, ra, t_first / dt, dt)
            a.set_xlabel("time since the first shear (s)")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel(r"$\omega_{ring}/\omega_{wall}$")
        axl.set_ylabel(r"$|\omega_{ring}|/\omega_{wall}$")
        axl.set_ylim(1e-5, 2)
        ax.set_title(f"{g.label} ({replicas_text(g.n)})", loc="left", pad=4 + 9 * rows)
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
        t0, scale = torque_frame(ra)
        # the mean is the axis' first line (its x is the one wall-travel definition the tests compare)
        ax.plot(dem.x, dem.mean, ".", ms=1.5, color="tab:blue", label=f"DEM, {replicas_text(g.n)}")
        _fill(ax, dem, "tab:blue")
        if model is not None:
            ax.plot(model.x, model.mean, "-", color="tab:red", lw=1.0, label="STZ")
        ax.set_xlim(0, dem.x.max())
        rows = _shade_phases(ax, ra, t0 / dt, dt * scale)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel(r"$\omega r_{in} t$ ($d$)")
        if k == 0:
            ax.set_ylabel("torque / steady torque")
        ax.set_title(f"({chr(97 + k)}) {g.label}", loc="left", pad=4 + 9 * rows)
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
        ax.set_title(f"{g.label}, {replicas_text(g.n)}\n{wtxt} fabric, a* = {_spread(mb.a_star, '.3g')}{etxt}",
                     loc="left")
        ax.legend(ncol=2, loc="lower right")
        lim = [-big, big]
        axs.plot(lim, lim, "k--", lw=0.6)
        axs.set_xlim(lim)
        axs.set_ylim(lim)
        axs.set_xlabel(r"$m_{STZ}$")
        axs.set_ylabel(r"$m_{DEM}$")
        axs.set_title(f"Pearson r = {_spread(mb.pearson_r)}\nrms = {_spread(mb.rms)}", loc="left")
    return fig


def fig_error_cost(solver_table, dem_points, conv_table=None, scipy_front=None, groups=(), stz_front=None):
    """Fig. 5: error against run time, (a) the STZ solver beside scipy's best setting from ``make bench``
    (``figure_data.scipy_best``; None: the panel says to run it; ``stz_front`` the stz solver on the bench's
    own case), (b) DEM observables' standard error, one line per replica (``figure_data.with_replicas``
    names them) and, with a convergence set, stars."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(8.0, 3.8), layout="constrained")
    for method, g in solver_table.groupby("method"):
        g = g.sort_values("time_s")
        a.loglog(g["time_s"], g["error"], "o-", ms=3, label=f"{method} (this run)")
    if scipy_front is not None and len(scipy_front):
        if stz_front is not None and len(stz_front):
            a.loglog(stz_front["time_s"], stz_front["error"], "o:", ms=3, color="tab:blue", alpha=0.6,
                     label="stz.solve, best setting (make bench case)")
        a.loglog(scipy_front["time_s"], scipy_front["error"], "s--", ms=3, color="tab:gray",
                 label="scipy, best setting (make bench case)")
    else:
        a.text(0.03, 0.03, "run make bench for scipy's best setting", transform=a.transAxes, fontsize=7,
               color="0.3", va="bottom")
    a.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    a.set_xlabel("CPU time per solve (s)")
    a.set_ylabel("max relative error")
    a.set_title("(a) STZ solve, paper 1 mm case", loc="left")
    a.legend(loc="upper right", fontsize=6)
    pts = figure_data.with_replicas(dem_points, groups)
    colors = dict(zip(sorted(pts["observable"].unique()) if len(pts) else [], ("tab:blue", "tab:orange", "tab:green")))
    markers = "osD^v<>p"
    for k, ((label, rep), g) in enumerate(pts.groupby(["run", "replica"], sort=False) if len(pts) else []):
        for obs, go in g.groupby("observable"):
            b.loglog(go["cost_s"], go["sem_rel"], "-", marker=markers[k % len(markers)], ms=3, lw=0.8,
                     color=colors.get(obs), label=f"{rep}: {obs}" + (f" ({label})" if pts["run"].nunique() > 1
                                                                      else ""))
    stars = False
    if conv_table is not None and len(conv_table):
        for (label, q), g in conv_table.groupby(["run", "quantity"]):
            if q not in ("torque after reversal / steady", "steady omega / wall, ring 1"):
                continue
            stars = True
            b.loglog(g["cost_base_s"], np.abs(g["rel_change"]), "*", ms=9,
                     label=f"{label}: |change of {q}| ({g['twin'].iloc[0]})")
    b.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    b.set_xlabel("DEM cost (CPU s): averaging window" + ("; stars: whole run" if stars else ""))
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
    groups = [g for g in as_groups(groups) if any(p and "table" in p for p in g.model_runs)]
    if not groups:
        return None
    fig, axes = plt.subplots(len(groups), 2, figsize=(8.0, 3.0 * len(groups)), squeeze=False, layout="constrained")
    for (a, b), g in zip(axes, groups):
        per = [p for p in g.model_runs if p and "table" in p]
        w = g.runs[0].proto.omega
        d = g.runs[0].d_mean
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


FLIP_STYLE = {"stz": ("-", "tab:red", "STZ along the measured strain"),
              "stz_fabric": ("--", "tab:orange", "the same, lambda from the fabric (out of sample)"),
              "stz_model": (":", "tab:purple", "fitted STZ model, its own strain"),
              "relax": ("-.", "tab:blue", "relax null: eps_c ln 2")}


def fig_flip(groups):
    """Fig. 8: (a) the plastic strain since the reversal at which a_rt changes sign, per ring and replica
    (points; a*-free), against each model's prediction (lines: replica means); (b) the decomposition of
    STZ's loss to the relax null (ln MSE ratios, 95 % intervals; > 0: that step makes STZ worse)."""
    drawn = [(g, fp) for g in as_groups(groups) if (fp := figure_data.flip_points(g)) is not None]
    if not drawn:
        return None
    fig, axes = plt.subplots(len(drawn), 2, figsize=(8.5, 3.2 * len(drawn)), squeeze=False, layout="constrained",
                             gridspec_kw={"width_ratios": [1.2, 1]})
    for k, ((a, b), (g, fp)) in enumerate(zip(axes, drawn)):
        for i, (r, y) in enumerate(zip(fp.r, fp.measured)):
            a.plot(np.asarray(r) * 1e3, y, "o", ms=3.5, color="k", alpha=0.7,
                   label="DEM: a_rt flips (per replica)" if i == 0 else None)
        r_mm = np.asarray(fp.r[0]) * 1e3
        for key, (ls, c, lab) in FLIP_STYLE.items():
            ys = fp.predicted.get(key)
            if ys:
                y = np.asarray(ys, float)
                n_ok = np.isfinite(y).sum(axis=0)            # a ring no replica's model flips in: not drawn
                mean = np.where(n_ok > 0, np.nansum(y, axis=0) / np.maximum(n_ok, 1), np.nan)
                a.plot(r_mm, mean, ls, color=c, lw=1.2, label=lab)
        a.axhline(0, color="0.5", lw=0.5)
        a.set_xlabel("r (mm)")
        a.set_ylabel("plastic strain at the flip")
        lt = ""
        if fp.lambda_flip is not None:
            lf = fp.lambda_flip
            lt = f"\nlambda from the flips {lf.value:.3g} [{lf.lo:.3g}, {lf.hi:.3g}]"
        a.set_title(f"({chr(97 + 2 * k)}) {g.label}, {g.n} replica(s); lines: replica means{lt}", loc="left")
        a.legend(fontsize=6, loc="upper right", framealpha=0.6)
        names = [row[0].replace("_", " ") for row in fp.rows]
        pts = np.array([row[1] for row in fp.rows])
        err = np.array([[row[1] - row[2], row[3] - row[1]] for row in fp.rows]).T
        yy = np.arange(len(names))[::-1]
        b.errorbar(pts, yy, xerr=np.abs(err), fmt="o", ms=4, color="k", capsize=2)
        b.axvline(0, color="0.5", lw=0.6)
        b.set_yticks(yy, names)
        b.set_xlabel("ln MSE ratio (> 0: STZ side worse)")
        b.set_title(f"({chr(98 + 2 * k)}) decomposition of STZ's loss to relax", loc="left")
    return fig


def draw_all(groups, solver_table, dem_points, conv_table=None, bench_dir=None):
    """(key, file name, Figure or None) for every figure of the report; groups as ``as_groups`` reads them;
    ``bench_dir``: where ``make bench`` wrote stz.json (Fig. 5(a) draws scipy's best setting from it)."""
    groups = as_groups(groups)
    return [("fig1", "fig1_ring_omega", fig_ring_omega(groups)),
            ("fig2", "fig2_displacement", fig_displacement(groups)),
            ("fig3", "fig3_torque", fig_torque(groups)),
            ("fig4", "fig4_m_fabric", fig_m_fabric(groups)),
            ("fig5", "fig5_error_cost", fig_error_cost(solver_table, dem_points, conv_table,
                                                                 figure_data.scipy_best(bench_dir), groups,
                                                                 figure_data.scipy_best(bench_dir, ours=True))),
            ("fig6", "fig6_stress", fig_stress(groups)),
            ("fig7", "fig7_stz_vs_ngf", fig_models(groups)),
            ("fig8", "fig8_flip", fig_flip(groups))]
