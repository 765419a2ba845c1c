"""The report: Markdown, and HTML with the figures inline. Built from blocks so both say the same."""
from __future__ import annotations

import base64
import html
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from compare.models.stz_fit import PAPER
from compare.runs.checks import replica_table
from compare.stats.stationarity import PROFILE
from compare.study import replicas
from compare.study.sensitivity import conclusion, quoted_interval, side


def _f(x, fmt=".3g"):
    if x is None:
        return "–"
    try:
        if not np.isfinite(x):
            return "–"
    except TypeError:
        return str(x)
    return format(x, fmt)


def _pm(v, e, fmt=".3g"):
    return f"{_f(v, fmt)} ± {_f(e, '.2g')}" if e is not None else _f(v, fmt)


class Doc:
    def __init__(self):
        self.blocks = []

    def h(self, level, text):
        self.blocks.append(("h", level, text))

    def p(self, text):
        self.blocks.append(("p", text))

    def table(self, header, rows):
        self.blocks.append(("table", header, [[str(c) for c in r] for r in rows]))

    def img(self, path: Path, caption: str):
        self.blocks.append(("img", path, caption))

    def pre(self, text):
        self.blocks.append(("pre", text))

    def warn(self, text):
        """A finding that limits what the report may claim: bold in Markdown, red in HTML."""
        self.blocks.append(("warn", text))

    def markdown(self, base: Path) -> str:
        out = []
        for b in self.blocks:
            if b[0] == "h":
                out.append("#" * b[1] + " " + b[2])
            elif b[0] == "p":
                out.append(b[1])
            elif b[0] == "table":
                out.append("| " + " | ".join(b[1]) + " |")
                out.append("|" + "---|" * len(b[1]))
                out.extend("| " + " | ".join(r) + " |" for r in b[2])
            elif b[0] == "img":
                out.append(f"![{b[2]}]({Path(os.path.relpath(b[1], base)).as_posix()})\n\n*{b[2]}*")
            elif b[0] == "pre":
                out.append(b[1])
            elif b[0] == "warn":
                out.append(f"**WARNING: {b[1]}**")
            out.append("")
        return "\n".join(out)

    def html(self, title: str) -> str:
        out = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
               "<style>body{font-family:sans-serif;max-width:60em;margin:auto;padding:1em}"
               "table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #bbb;padding:2px 6px;"
               "font-size:90%}img{max-width:100%}figcaption{font-size:90%;color:#444}</style></head><body>"]
        for b in self.blocks:
            if b[0] == "h":
                out.append(f"<h{b[1]}>{html.escape(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                out.append(f"<p>{html.escape(b[1])}</p>")
            elif b[0] == "table":
                out.append("<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in b[1]) + "</tr>")
                out.extend("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in b[2])
                out.append("</table>")
            elif b[0] == "img":
                data = base64.b64encode(b[1].read_bytes()).decode()
                out.append(f"<figure><img src='data:image/png;base64,{data}'><figcaption>{html.escape(b[2])}"
                           "</figcaption></figure>")
            elif b[0] == "pre":
                out.append(f"<pre>{html.escape(b[1])}</pre>")
            elif b[0] == "warn":
                out.append(f"<p style='color:#b00;font-weight:bold'>WARNING: {html.escape(b[1])}</p>")
        out.append("</body></html>")
        return "\n".join(out)


@dataclass
class _Inputs:
    groups: list                  # compare.study.replicas.Group, one per scene (convergence twins excluded)
    figs: dict
    solver_tab: object
    dem_tab: object
    stages: dict
    bench_dir: Path
    conv_tab: object = None


def _png(paths):
    return next((p for p in paths if p.suffix == ".png"), None) if paths else None


def _iv(g, key, fmt=".3g"):
    """'mean [lo, hi]' of a quantity across the replicas of group g ('mean (1 replica)' for one)."""
    iv = g.summary.get(key)
    if iv is None:
        return "–"
    if not np.isfinite(iv.lo):
        return f"{_f(iv.mean, fmt)} (1 replica)"
    return f"{_f(iv.mean, fmt)} [{_f(iv.lo, fmt)}, {_f(iv.hi, fmt)}]"


def _method(g) -> str:
    iv = next(iter(g.summary.values()), None)
    if iv is None:
        return "no numbers"
    if iv.n == 1:
        return "one replica: no run-to-run scatter, so no interval; numbers are one realisation"
    return (f"{iv.n} replicas, 95 % intervals by {iv.method.replace(' on log (geometric mean)', '')} across replicas "
            "(on log values for the scale parameters lambda, gamma, zeta, mu/s_f and a*: a geometric mean with a "
            "multiplicative interval)")


def _skill_iv(res, n_rep: int) -> str:
    """The skill against one null with the interval the verdict reads (`sensitivity.quoted_interval`: across
    replicas with 3 or more, else the pooled block bootstrap)."""
    pi = quoted_interval(res, n_rep)
    return f"{_f(pi.mean, '.2f')} [{_f(pi.lo, '.2f')}, {_f(pi.hi, '.2f')}]"


def _beats(res, n_rep: int) -> str:
    return {1: "better", -1: "worse", 0: "not distinguishable"}[side(quoted_interval(res, n_rep))]


def _failing(f) -> str:
    return ", ".join(f"{_ring(r)} {q}" for r, q in f)


def _ring(r) -> str:
    """Rings are numbered from 1 at the inner wall in the report; PROFILE rows test the whole profile."""
    return "profile" if int(r) == PROFILE else f"ring {int(r) + 1}"


def _profile_drift(st) -> str:
    names = {"omega_beyond_ring1": "the flow beyond ring 1", "a_rt_ring_mean": "the ring-mean fabric a_rt"}
    return "; ".join(f"{names.get(q, q)} {100 * lo:+.0f} % to {100 * hi:+.0f} %"
                     for q, (lo, hi) in st.get("profile_drift", {}).items())


def _stationarity_warning(g) -> str | None:
    """Red: the preparation's drift test failed (the state is not called steady)."""
    st = replicas.stationarity(g)
    if st.get("stationary") is not False:
        return None
    where = "over the replicas" if st["test"] == "replicas" else "in the single run"
    return (f"{g.label}: the preparation did not reach a measured steady state {where} "
            f"({_failing(st['failing'])}; test: {st['rule']}). The 'steady state' below is the second half of "
            "the same-drive shear before the reversal, not a state shown to be stationary; numbers that rest on "
            "it (the steady profile, a*, m before the reversal) carry that caveat.")


def _stationarity_sentence(g) -> str:
    """What the stationarity tests show, for the Verdict: the drift test and how small a drift it excludes."""
    st = replicas.stationarity(g)
    if st.get("stationary") is None:
        return f"The preparation was not tested for a steady state ({st.get('why')})."
    if st["stationary"] is False:
        return "The preparation did not reach a measured steady state (the warning above)."
    how = "over the replicas" if st["test"] == "replicas" else "in the single run, within-run test only"
    s = (f"The preparation is steady as far as the test sees ({how}: no ring and neither profile measure drifts "
         "between its last two quarters)")
    if st.get("within_margin") is None:
        return s + "."
    drift = _profile_drift(st)
    if st["within_margin"]:
        return s + f", and steady within {100 * st['margin']:.0f} % per quarter ({drift}; 90 % intervals)."
    return (s + f"; steady within {100 * st['margin']:.0f} % per quarter is not shown ({drift}; 90 % intervals "
            "from quarter 3 to 4): a drift of that size is not excluded, and the intervals narrow as "
            "1/sqrt(replicas).")


def _section_verdict(doc: Doc, x: _Inputs):
    doc.h(2, "Verdict")
    for g in x.groups:
        warning = _stationarity_warning(g)
        if warning:
            doc.warn(warning)
        fit = g.joint or g.runs[0].fit
        kind = f"joint fit over {g.n} replicas" if g.joint else "fit of the single run"
        s1 = (f"{g.label}: the STZ model fits the ring displacements after the reversal and the torque with "
              f"lambda = {_iv(g, 'lam')}, gamma = {_iv(g, 'gamma')}, zeta = {_iv(g, 'zeta')}, "
              f"mu/s_f = {_iv(g, 'mu_over_sf')} (mean of the per-replica fits [95 % interval]; {kind}: "
              f"lambda {_f(fit.values['lam'])}, r_f = {_f(1e3 * fit.r_f)} mm = {_f(fit.r_f / g.runs[0].cell.r_in)} "
              f"r_in), leaving a displacement rms of {_iv(g, 'displacement rms (d)', '.2g')} d.")
        if g.skill is not None:
            res = g.skill.results
            n = g.skill.n_rep
            parts = [f"{name}: {_skill_iv(r, n)} (STZ {_beats(r, n)})" for name, r in res.items()]
            lf = g.skill_lam_fabric.results if g.skill_lam_fabric else {}
            s2 = ("Against null models on the same (ring, frame) points after the reversal, the skill "
                  "1 - MSE_STZ/MSE_null of m_STZ in tracking m_DEM = a_rt/a* is " + "; ".join(parts) +
                  (f"; with lambda fitted to the fabric ({_iv(g, 'lambda from fabric')}, one fitted number like the "
                   "relax null's strain scale) it is " +
                   "; ".join(f"{k}: {_skill_iv(r, n)}" for k, r in lf.items()) if lf else "") + ".")
            if g.sensitivity is not None and len(g.sensitivity):
                s2 += " " + conclusion(g.sensitivity)
        else:
            s2 = "m against fabric: no contact dumps (or too few frames) in this scene, so no verdict."
        s3 = (f"The steady shear stress falls as r^-k with k = {_iv(g, 'stress exponent k', '.2f')} "
              "(2 is torque balance with a bottom that carries no torque; eq. 15 assumes 1)"
              if "stress exponent k" in g.summary else "No contact stress measured")
        best = [r for r in (g.stress_fits or []) if r.get("delta_aic") == 0]
        if best:
            others = ", ".join(f"{r['law']} +{r['delta_aic']:.3g}" for r in g.stress_fits
                               if r.get("delta_aic") not in (None, 0))
            s3 += f"; of the STZ fits with 1/r, 1/r^2 and the measured law, the AIC prefers {best[0]['law']} ({others})"
        s3 += "."
        doc.p(" ".join([s1, s2, s3, _stationarity_sentence(g)]))
        doc.p(f"What the numbers rest on: {_method(g)}. What would change them: more replicas narrow the "
              "intervals (they scale as 1/sqrt(n)); a longer reversal phase gives the relax null and the model more "
              "frames to separate; the sensitivity table below shows whether the m verdict depends on the ring "
              "count, the fabric weighting, the wall contacts or the a* rule.")


def _section_dem_runs(doc: Doc, x: _Inputs):
    doc.h(2, "DEM runs")
    rows = []
    for g in x.groups:
        for ra in g.runs:
            m = ra.meta
            perf, chk = m.get("performance", {}), ra.checks or {}
            rows.append([ra.label, m["scene"]["name"], m["scene"].get("replica", 0), m["grains"]["n_mobile"],
                         _f(m["timestep"]), m["launch"]["ranks"], _f(perf.get("wall_time_s"), ".0f"),
                         _f(perf.get("grain_steps_per_s")), _f(chk.get("max_overlap_over_d")),
                         _f(chk.get("inertial_number_inner"))])
    doc.table(["scene", "run", "replica", "mobile grains", "dt (s)", "ranks", "wall time (s)", "grain-steps/s",
               "max overlap / d", "inertial number (inner)"], rows)
    for g in x.groups:
        _replica_checks(doc, g)
        _stationarity_tables(doc, g)


def _replica_checks(doc: Doc, g):
    """Per replica, then mean and scatter: what the DEM cell is (checks.replica_table) and its stress exponent."""
    if g.n < 2:
        return
    tab = replica_table([ra.meta for ra in g.runs], [ra.checks or {} for ra in g.runs])
    k = [ra.stress_law["k"] if ra.stress_law else np.nan for ra in g.runs]
    tab["stress exponent k"] = k + [np.nanmean(k), np.nanstd(k, ddof=1) if len(k) > 1 else np.nan]
    rings = sorted(c for c in tab.columns if c.startswith("omega_ring"))
    cols = [("n_mobile", "mobile grains", ".0f"), ("steps", "steps", ".0f"),
            ("wall_time_s", "wall time (s)", ".0f"), ("grain_steps_per_s", "grain-steps/s", ".3g"),
            ("max_overlap_over_d_after_settle", "max overlap / d", ".2g"),
            ("inertial_number_wall", "I at the wall", ".2g")] + \
           [(c, "ring " + c[len("omega_ring"):-len("_over_wall")], ".2g") for c in rings] + \
           [("stress exponent k", "k", ".3g"), ("torque_end_of_reversal_over_steady", "torque end / steady", ".3g"),
            ("travel_d_to_95pct_of_steady", "travel to 95 % (d)", ".2g")]
    doc.p(f"{g.label}, per replica with mean and scatter (sample sd): the cell's checks; rings give the steady "
          "omega / omega_wall (ring 1 is the slip at the wall layer); 'torque end / steady' is the torque at the "
          "end of the reversal over the steady one; k from the contact stress.")
    doc.table(["run"] + [c[1] for c in cols],
              [[r["run"]] + [_f(r.get(c[0]), c[2]) for c in cols] for r in tab.to_dict(orient="records")])


def _stationarity_tables(doc: Doc, g):
    st = replicas.stationarity(g)
    if st.get("stationary") is None:
        doc.p(f"Stationarity of the preparation, {g.label}: not tested ({st.get('why')}).")
        return
    verdict = "stationary" if st["stationary"] else "NOT stationary, see the warning above"
    if st["test"] == "replicas":
        within = ("not tested (no profile rows)" if st["within_margin"] is None else
                  ("yes" if st["within_margin"] else "NO") + f" ({_profile_drift(st)}, 90 % intervals)")
        doc.p(f"Stationarity of the preparation, {g.label}, per ring (omega / omega_wall and the fabric a_rt) and "
              f"for the profile as a whole (the flow beyond ring 1, the ring-mean fabric; {st['rule']}): "
              f"{verdict}. Steady within {100 * st['margin']:.0f} % per quarter: {within}. 'resolves' is the "
              "95 % half-width of the drift, the smallest drift the test sees; 'error / batch error' above 1 "
              "means the within-run batch errors are too small there (a slow wander), which this test does not "
              "rely on.")
        doc.table(["ring", "quantity", "drift Q4 - Q3 ± se", "resolves", "error / batch error", "p (Holm)", "test"],
                  [[_ring(r["ring"]), r["quantity"], _pm(r["diff"], r["se_diff"], ".2g"), _f(r["tol"], ".2g"),
                    _f(r["scatter_over_se"], ".2g"), _f(r["p_holm"], ".2g"),
                    ("ok" if r["stationary"] else "FAILS") if r["flowing"] else "not flowing"] for r in st["table"]])
        rf = st["replica_failing"]
        doc.p("Within-run test of each replica (" + st["within_rule"] + "): " +
              ("passes in every replica." if not rf else
               "flags " + "; ".join(f"{n}: {_failing(f)}" for n, f in rf.items()) +
               " (a diagnostic: its batch errors miss a wander slower than a batch, so it flags stationary "
               "rings too often; the verdict is the test over replicas)."))
    else:
        doc.p(f"Stationarity of the preparation, {g.label} (one replica, so the within-run test only: {st['rule']}; "
              f"its batch errors miss a wander slower than a batch): {verdict}.")
    rows = []
    for ra in g.runs:
        for r in (ra.checks or {}).get("stationarity", {}).get("table", []):
            rows.append([ra.meta["scene"]["name"], _ring(r["ring"]), r["quantity"],
                         _pm(r["mean_q3"], r["sem_q3"]), _pm(r["mean_q4"], r["sem_q4"]),
                         _f(r["tol"], ".2g"), _f(r.get("p_holm"), ".2g"),
                         ("ok" if r["stationary"] else "FAILS") if r["flowing"] else "not flowing"])
    if rows:
        doc.table(["run", "ring", "quantity", "Q3 mean ± se", "Q4 mean ± se", "resolves", "p (Holm)",
                   "within-run test"], rows)


def _section_fit(doc: Doc, x: _Inputs):
    groups = x.groups
    doc.h(2, "Fitted STZ parameters")
    doc.p("Per scene: the mean of the per-replica fits with its 95 % interval across replicas (the run-to-run "
          "scatter), the joint fit over the replicas (shared parameters, each replica's data with its own noise "
          "level), and the fit's own standard error (within-run: from the Jacobian, scaled by the reduced "
          "chi-square; it does not contain the run-to-run scatter).")
    rows = []
    for key in ("lam", "gamma", "zeta", "mu_over_sf", "r_f (mm)", "r_f / r_in", "displacement rms (d)",
                "torque rms (of steady)"):
        pv = PAPER.get(key)
        paper = ("" if pv is None else
                 " / ".join(f"{v:g} ({k})" for k, v in pv.items()) if isinstance(pv, dict) else f"{pv:g}")
        if key == "r_f / r_in":
            paper = "1.14 / 1.25"
        cells = []
        for g in groups:
            j = g.joint
            if key in ("lam", "gamma", "zeta", "mu_over_sf"):
                fit0 = j or g.runs[0].fit
                se = fit0.stderr.get(key)
                joint = _pm(fit0.values[key], se) + ("" if se is not None else " (fixed)")
            elif key == "r_f (mm)":
                fit0 = j or g.runs[0].fit
                joint = _pm(1e3 * fit0.r_f, 1e3 * fit0.r_f_stderr)
            else:
                joint = ""
            cells.append(f"{_iv(g, key)}; joint {joint}" if joint else _iv(g, key))
        rows.append([key] + cells + [paper])
    doc.table(["parameter"] + [f"{g.label} ({g.n} replicas)" for g in groups] + ["paper"], rows)
    for g in groups:
        ra = g.runs[0]
        est = next((st for st in ra.fit.starts if st.get("zeta") == 100.0), None)
        if est:
            doc.p(f"Section-IV steady-state estimates, {g.label}, replica 0 (zeta = 100; r_f from the steady ring "
                  f"velocities, lambda from eq. 21 on the rings outside r_f, gamma from eq. 22): "
                  f"lam = {est['lam']:.3g}, gamma = {est['gamma']:.3g}. Each fit starts from these, one start per "
                  "zeta of a coarse scan; the joint fit starts from every replica's optimum.")
        fit0 = g.joint or ra.fit
        names = list(fit0.free)
        doc.p(f"Parameter correlations of the {'joint ' if g.joint else ''}fit, {g.label}:")
        doc.table([""] + names, [[n] + [_f(c, ".2f") for c in row] for n, row in zip(names, fit0.corr)])


_OBS = [("rings jammed (< 1 % of wall)", "1. localisation: rings turning below 1 % of the wall"),
        ("torque on restart / steady", "2. restart in the same direction: torque / steady over the first d"),
        ("torque after reversal / steady", "3. after reversal: torque / steady over the first d"),
        ("travel to 90 % of steady torque (d)", "3. after reversal: wall travel back to 90 % of steady torque (d)")]


def _section_observations(doc: Doc, x: _Inputs):
    groups, figs = x.groups, x.figs
    doc.h(2, "The paper's four observations, in the DEM")
    doc.p("Mean [95 % interval] across replicas.")
    rows = [[label] + [_iv(g, key) for g in groups] for key, label in _OBS]
    n_ring = max(len(g.runs[0].obs.get("steady_omega_norm", [])) for g in groups)
    for j in range(n_ring):
        rows.append([f"steady omega / wall, ring {j + 1}"] + [_iv(g, f"steady omega / wall, ring {j + 1}", ".2g")
                                                              for g in groups])
    for j in range(n_ring):
        rows.append([f"4. transient flow: omega over the first 0.5 d after reversal / steady, ring {j + 1}"]
                    + [_iv(g, f"transient / steady omega, ring {j + 1}", ".2g") for g in groups])
    doc.table(["observation"] + [g.label for g in groups], rows)
    for k in ("fig1", "fig2", "fig3"):
        if _png(figs.get(k)):
            doc.img(_png(figs[k]), {"fig1": "Fig. 1: ring angular velocities (DEM), phases marked; reversal shaded.",
                                    "fig2": "Fig. 2: ring displacement after reversal, DEM points and STZ lines.",
                                    "fig3": "Fig. 3: normalised torque, DEM points and STZ line."}[k])


def _section_m_fabric(doc: Doc, x: _Inputs):
    groups, figs = x.groups, x.figs
    doc.h(2, "Does m track the contact anisotropy?")
    doc.p("m_DEM = a_rt / a* (number-weighted fabric, a* the least-squares scale between the steady fabric before the "
          "reversal and the fitted model's m there; fixed in advance, not chosen after looking). The skill "
          "1 - MSE_STZ / MSE_null says what the model's m adds over a null model on the same points: frozen (m "
          "keeps its value from before the reversal), instant (m jumps to the mirror of its old steady value at the "
          "reversal: no memory), relax (m relaxes from the old to the new value with the ring's own accumulated "
          "local strain, exp(-strain/eps_c), eps_c fitted: a memory with a fitted scale but no STZ dynamics). "
          "Intervals: block bootstrap over frames (blocks from the autocorrelation) and over replicas; never "
          "frames as independent points. Pearson r and rms are descriptive only.")
    for g in groups:
        if g.skill is None:
            doc.p(f"{g.label}: no m-against-fabric series (no contact dumps, or rings differ across replicas).")
            continue
        rows = []
        for label, rep in (("STZ, kinematic fit", g.skill), ("STZ, lambda from fabric", g.skill_lam_fabric)):
            if rep is None:
                continue
            for name, r in rep.results.items():
                ar = r.across_replicas
                rows.append([label, name, _skill_iv(r, rep.n_rep), _beats(r, rep.n_rep),
                             f"{_f(ar.mean, '.2f')} [{_f(ar.lo, '.2f')}, {_f(ar.hi, '.2f')}]",
                             ", ".join(f"{_f(p.mean, '.2f')}" for p in r.per_ring),
                             _f(r.eps_c, ".2g") if r.eps_c is not None else ""])
        doc.p(f"{g.label}: {g.skill.n_rep} replica(s), {g.skill.n_rings} rings, frames per replica "
              f"{g.skill.n_frames}, bootstrap blocks {g.skill.block_length}.")
        doc.table(["model", "null", "skill [95 %] (quoted interval)", "STZ is", "skill across replicas [95 %]",
                   "skill per ring (inner to outer)", "eps_c (relax)"], rows)
        doc.table(["quantity", "mean [95 %] across replicas"],
                  [[k, _iv(g, k)] for k in ("a*", "m-fabric Pearson r", "m-fabric rms", "lambda from fabric",
                                            "lambda from fabric / from kinematics")])
        mt = g.runs[0].m_track
        if mt:
            doc.p("Sign change of m after the reversal, replica 0 (d of wall travel, inner to outer ring): DEM "
                  + ", ".join(_f(v, ".2g") for v in mt["sign_change_dem_d"]) + "; STZ "
                  + ", ".join(_f(v, ".2g") for v in mt["sign_change_model_d"]) + ".")
            doc.table(["fabric variant", "a* (ideal profile)", "Pearson r", "rms"],
                      [[k + (" (primary)" if k == mt["weighting"] else ""),
                        f"{_f(v['a_star'])} ({_f(v['a_star_ideal'])})", _f(v["pearson_r"], ".3f"),
                        _f(v["rms"], ".3f")] for k, v in mt["variants"].items()])
        if g.sensitivity is not None and len(g.sensitivity):
            doc.p(f"Sensitivity, {g.label}: one choice changed at a time from the primary analysis.")
            rows = []
            for r in g.sensitivity.itertuples(index=False):
                if r.is_primary and r.factor != "rings":
                    continue                       # the primary row once (under rings: 6)
                sk = [_mean_iv(getattr(r, f"skill_{n}"), getattr(r, f"skill_{n}_lo"), getattr(r, f"skill_{n}_hi"),
                               ".2f") for n in ("frozen", "instant", "relax")]
                rows.append([r.label, _mean_iv(r.a_star, r.a_star_lo, r.a_star_hi), _f(r.pearson_r, ".2f"), *sk,
                             r.verdict if isinstance(r.verdict, str) else (r.note or "–"),
                             "yes" if r.verdict_holds else "NO"])
            doc.table(["row", "a* [95 %]", "Pearson r", "skill vs frozen", "skill vs instant", "skill vs relax",
                       "verdict", "same as primary"], rows)
    if _png(figs.get("fig4")):
        doc.img(_png(figs["fig4"]), "Fig. 4: m of the fitted STZ model (lines) and a_rt/a* of the DEM (points).")


def _section_stress_law(doc: Doc, x: _Inputs):
    groups, figs = x.groups, x.figs
    doc.h(2, "Stress law: 1/r (eq. 15), 1/r^2 (torque balance) or r^-k?")
    rows = []
    for g in groups:
        for ra in g.runs:
            sl = ra.stress_law
            if sl is None:
                continue
            better = "1/r" if sl["rms_1_over_r"] < sl["rms_1_over_r2"] else "1/r^2"
            rows.append([g.label, ra.meta["scene"].get("replica", 0), _pm(sl["k"], sl["k_se"]),
                         _f(sl["rms_1_over_r"]), _f(sl["rms_1_over_r2"]), better])
    if rows:
        doc.table(["scene", "replica", "exponent k (within-run SE)", "rms of A/r (Pa)", "rms of A/r^2 (Pa)",
                   "closer law"], rows)
        doc.p("Across replicas: " + "; ".join(f"{g.label}: k = {_iv(g, 'stress exponent k', '.2f')}"
                                              for g in groups if "stress exponent k" in g.summary) + ".")
    for g in groups:
        if g.stress_fits:
            doc.p(f"{g.label}: the STZ fit (joint over {g.n} replica(s)) with each stress law; chi-square at the "
                  "1/r fit's noise level, AIC = chi2 + 2 x (fitted parameters); the law with delta AIC = 0 is the "
                  "one the data prefer (a difference below about 2 does not discriminate).")
            doc.table(["stress law", "lambda", "gamma", "zeta", "mu/s_f", "r_f (mm)", "displacement rms (d)",
                       "chi2", "delta AIC"],
                      [[r["law"], _f(r.get("lam")), _f(r.get("gamma")), _f(r.get("zeta")), _f(r.get("mu_over_sf")),
                        _f(r.get("r_f_mm")), _f(r.get("displacement_rms_d"), ".2g"), _f(r.get("chi2"), ".4g"),
                        _f(r.get("delta_aic"), ".3g") if "error" not in r else r["error"]] for r in g.stress_fits])
            best = [r for r in g.stress_fits if r.get("delta_aic") == 0]
            if best:
                doc.p(f"Preferred stress law for {g.label}: {best[0]['law']}.")
    if _png(figs.get("fig6")):
        doc.img(_png(figs["fig6"]), "Fig. 6: steady sigma_rtheta(r) from contacts against the laws.")


def _section_models(doc: Doc, x: _Inputs):
    groups, figs = x.groups, x.figs
    doc.h(2, "STZ against nonlocal granular fluidity (NGF)")
    doc.p("NGF (Kamrin & Koval 2012; Henann & Kamrin 2013; docs/ngf.md) has no orientation variable, so it has no "
          "memory of the shear direction. It is fitted to each replica's steady ring profile (mu_s and A; b fixed "
          "at 0.9377, since in quasi-static flow only (mu - mu_s)/b enters), with the wall stress from the measured "
          "torque and the pressure from the ring stress, and then predicts the reversal with the STZ fit's elastic "
          "stiffness. STZ's parameters come from its fit to the displacements after the reversal and the torque. "
          "So each model predicts what the other was fitted to: NGF the reversal, STZ the steady profile. "
          "Values: mean [95 % interval] across replicas; 'closer' counts the replicas in which each model is "
          "closer to the DEM.")
    for g in groups:
        tab = g.models
        if tab is None:
            errs = [p.get("error") for p in g.model_runs if p and "error" in p]
            doc.p(f"{g.label}: no comparison" + (f" ({errs[0]})" if errs else " (needs the torque and contact "
                                                                                "stress dumps)") + ".")
            continue
        rows = []
        for r in tab.itertuples():
            ring = "" if not np.isfinite(r.ring) else f" (ring {int(r.ring) + 1})"
            cell = [_mean_iv(getattr(r, c), getattr(r, c + "_lo"), getattr(r, c + "_hi"))
                    for c in ("dem", "stz", "ngf")]
            rows.append([r.quantity + ring, r.unit or ""] + cell + [r.better])
        doc.p(f"{g.label}, {g.n} replica(s):")
        doc.table(["quantity", "unit", "DEM", "STZ", "NGF", "closer"], rows)
        fits = tab.attrs.get("ngf_fits", [])
        if fits:
            doc.p("NGF fits per replica (within-run standard errors): " + "; ".join(
                f"mu_s = {_pm(f['mu_s'], f.get('mu_s_stderr'))}, A = {_pm(f['A'], f.get('A_stderr'))}"
                for f in fits) + ".")
        doc.p(_models_conclusion(tab))
    if _png(figs.get("fig7")):
        doc.img(_png(figs["fig7"]), "Fig. 7: steady ring profile (log scale) and the torque after the reversal: DEM, "
                "STZ, NGF.")


def _mean_iv(m, lo, hi, fmt=".3g") -> str:
    return f"{_f(m, fmt)} [{_f(lo, fmt)}, {_f(hi, fmt)}]" if np.isfinite(lo) else _f(m, fmt)


def _models_conclusion(tab) -> str:
    """One sentence per kind of observation: which model is closer and by how much (means over replicas)."""
    def row(q):
        m = tab[tab["quantity"] == q]
        return None if m.empty else m.iloc[0]
    out = []
    chi = row("steady chi2 (pooled)")
    if chi is not None and np.isfinite(chi["stz"]) and np.isfinite(chi["ngf"]):
        w = "NGF" if chi["ngf"] < chi["stz"] else "STZ"
        out.append(f"Steady profile: {w} is closer (pooled chi2 {_f(chi['stz'], '.3g')} for STZ against "
                   f"{_f(chi['ngf'], '.3g')} for NGF).")
    rms = row("torque rms error after reversal (normalised)")
    if rms is not None and np.isfinite(rms["stz"]) and np.isfinite(rms["ngf"]):
        w = "STZ" if rms["stz"] < rms["ngf"] else "NGF"
        out.append(f"Reversal transient: {w} is closer (torque rms error {_f(rms['stz'], '.2g')} for STZ against "
                   f"{_f(rms['ngf'], '.2g')} for NGF, in units of the steady torque).")
    rec = row("recovery length (torque to 0.9)")
    if rec is not None:
        out.append(f"Torque back to 0.9 of steady after {_f(rec['dem'], '.2g')} rad of wall travel in the DEM, "
                   f"{_f(rec['stz'], '.2g')} in STZ, {_f(rec['ngf'], '.2g')} in NGF.")
    return " ".join(out) or "No comparison numbers."


def _section_convergence(doc: Doc, x: _Inputs):
    tab = x.conv_tab
    if tab is None or not len(tab):
        return
    doc.h(2, "Numerical convergence on ensemble means")
    doc.p("Each twin set (same scene, one numerical setting changed) against its base, quantity by quantity: the "
          "difference of the ensemble means with its 95 % interval (Welch). 'changed' only where the interval "
          "excludes 0: a change within the replica scatter is not a change.")
    doc.table(["base", "twin", "change", "quantity", "base mean", "twin mean", "difference [95 %]", "changed"],
              [[r.base, r.twin, r.change, r.quantity, _f(r.base_mean, ".4g"), _f(r.twin_mean, ".4g"),
                f"{_f(r.diff, '.3g')} [{_f(r.lo, '.3g')}, {_f(r.hi, '.3g')}]",
                {True: "changed", False: "within scatter", None: "no scatter to judge (1 replica)"}[r.changed]]
               for r in tab.itertuples()])


def _section_error_cost(doc: Doc, x: _Inputs):
    figs, solver_tab, dem_tab, bench_dir = x.figs, x.solver_tab, x.dem_tab, x.bench_dir
    doc.h(2, "Error against run time")
    doc.p("STZ solver, paper 1 mm case (prepared negative, reversed), error against a converged reference, "
          "timed in this run:")
    doc.table(["rtol", "CPU time per solve (s)", "max error"],
              [[_f(r.rtol, ".0e"), _f(r.time_s), _f(r.error, ".2e")] for r in solver_tab.itertuples()])
    doc.p("DEM: the error of a steady observable averaged over a window (scatter of independent windows' means, "
          "relative to the mean) against the DEM cost of the window:")
    doc.table(["run", "observable", "frames per window", "independent windows", "cost (CPU s)",
               "relative error of one window"],
              [[r.run, r.observable, r.frames, r.windows, _f(r.cost_s), _f(r.sem_rel)] for r in dem_tab.itertuples()])
    doc.p("DEM numerical settings (timestep, stiffness): see 'Numerical convergence on ensemble means'.")
    if _png(figs.get("fig5")):
        doc.img(_png(figs["fig5"]), "Fig. 5: error against run time.")
    bench = sorted(Path(bench_dir).glob("*.md")) if Path(bench_dir).exists() else []
    if bench:
        doc.p(f"Benchmarks (make bench, results in {bench_dir}):")
        for b in bench:
            doc.h(3, b.stem)
            # nest the benchmark's own headings under this section
            doc.pre(re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + 2) + " ", b.read_text(), flags=re.M))
            for png in sorted(b.parent.glob(f"{b.stem}*.png")):
                doc.img(png, f"make bench: {png.stem}")
    else:
        doc.p("No benchmark results yet: run `make bench` and then `make dem` again to include them.")


def _section_stages(doc: Doc, x: _Inputs):
    stages = x.stages
    doc.h(2, "Run time per stage (this invocation; cached stages cost little)")
    doc.table(["stage", "wall time (s)"], [[k, _f(v, ".2f")] for k, v in stages.items()])


def write(out_dir: Path, name: str, groups, figs: dict, solver_tab, dem_tab, stages: dict, bench_dir: Path,
          conv_tab=None) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = Doc()
    doc.h(1, f"STZ theory against DEM: shear reversal in a Taylor-Couette cell ({name})")
    doc.p("DEM: LIGGGHTS runs of the scenes below through the protocol: shear negative to steady state, stop, "
          "restart negative, stop, positive (the reversal), stop, positive again. STZ: the model of Falk, Toiya & "
          "Losert (eqs. 12-20) solved for the cell and fitted to the ring displacements after the reversal and to "
          "the normalised torque. Every number is the mean over independent replicas (seeds only differ) with its "
          "95 % interval across them, unless it says otherwise.")

    x = _Inputs(groups, figs, solver_tab, dem_tab, stages, Path(bench_dir), conv_tab)
    for section in (_section_verdict, _section_dem_runs, _section_fit, _section_observations, _section_m_fabric,
                    _section_stress_law, _section_models, _section_convergence, _section_error_cost, _section_stages):
        section(doc, x)

    md = out_dir / "report.md"
    md.write_text(doc.markdown(out_dir))
    (out_dir / "report.html").write_text(doc.html(f"STZ vs DEM ({name})"))
    (out_dir / "summary.json").write_text(json.dumps(summary(groups, conv_tab), indent=1, default=_json))
    return md


def _json(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.integer | np.floating | np.bool_):
        return o.item()
    return str(o)


def summary(groups, conv_tab=None) -> dict:
    """Machine-readable: every number with its interval and the replica count, per scene."""
    out = {}
    for g in groups:
        out[g.name] = {
            "label": g.label, "n_replicas": g.n, "interval": _method(g),
            "numbers": {k: iv.to_dict() for k, iv in g.summary.items()},
            "per_replica": g.numbers,
            "joint_fit": g.joint.as_dict() if g.joint else None,
            "replica_fits": [ra.fit.as_dict() for ra in g.runs],
            "skill": g.skill.to_dict() if g.skill else None,
            "skill_lam_fabric": g.skill_lam_fabric.to_dict() if g.skill_lam_fabric else None,
            "sensitivity": None if g.sensitivity is None else g.sensitivity.to_dict(orient="records"),
            "stress_law": [ra.stress_law for ra in g.runs],
            "stress_law_fits": g.stress_fits,
            "stz_vs_ngf": None if g.models is None else g.models.to_dict(orient="records"),
            "ngf_fits": None if g.models is None else g.models.attrs.get("ngf_fits"),
        }
    if conv_tab is not None and len(conv_tab):
        out["convergence"] = conv_tab.to_dict(orient="records")
    return out
