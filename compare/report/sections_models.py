"""Report sections on the models: m against fabric, the stress law, STZ against NGF, convergence, error
against cost, run time per stage."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from compare.models.contest_data import SLOPE_TRAVEL_D
from compare.models.contest_heldout import B_FIXED, SIGMA_T
from compare.report.text import (
    beats,
    Doc,
    ERROR_COST_HEADER,
    error_cost_rows,
    numbers_text,
    numerical_settings_text,
    replica_text,
    num,
    interval_text,
    mean_interval_text,
    plus_minus,
    png_of,
    ReportInputs,
    skill_interval_text,
)


def section_m_fabric(doc: Doc, inputs: ReportInputs):
    groups, figs = inputs.groups, inputs.figs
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
                rows.append([label, name, skill_interval_text(r, rep.n_rep), beats(r, rep.n_rep),
                             f"{num(ar.mean, '.2f')} [{num(ar.lo, '.2f')}, {num(ar.hi, '.2f')}]",
                             ", ".join(f"{num(p.mean, '.2f')}" for p in r.per_ring),
                             num(r.eps_c, ".2g") if r.eps_c is not None else ""])
        doc.p(f"{g.label}: {g.skill.n_rep} replica(s), {g.skill.n_rings} rings, frames per replica "
              f"{g.skill.n_frames}, bootstrap blocks {numbers_text(g.skill.block_length)} frames.")
        doc.table(["model", "null", "skill [95 %] (quoted interval)", "STZ is", "skill across replicas [95 %]",
                   "skill per ring (inner to outer)", "eps_c (relax)"], rows)
        doc.table(["quantity", "mean [95 %] across replicas"],
                  [[k, interval_text(g, k)] for k in ("a*", "m-fabric Pearson r", "m-fabric rms", "lambda from fabric",
                                            "lambda from fabric / from kinematics")])
        mt = g.runs[0].m_track
        if mt:
            doc.p(f"Sign change of m after the reversal, {replica_text(g)} (d of wall travel, inner to outer ring): "
                  "DEM "
                  + ", ".join(num(v, ".2g") for v in mt["sign_change_dem_d"]) + "; STZ "
                  + ", ".join(num(v, ".2g") for v in mt["sign_change_model_d"]) + ".")
            doc.table(["fabric variant", "a* (ideal profile)", "Pearson r", "rms"],
                      [[k + (" (primary)" if k == mt["weighting"] else ""),
                        f"{num(v['a_star'])} ({num(v['a_star_ideal'])})", num(v["pearson_r"], ".3f"),
                        num(v["rms"], ".3f")] for k, v in mt["variants"].items()])
        if g.sensitivity is not None and len(g.sensitivity):
            doc.p(f"Sensitivity, {g.label}: one choice changed at a time from the primary analysis.")
            rows = []
            for r in g.sensitivity.itertuples(index=False):
                if r.is_primary and r.factor != "rings":
                    continue                       # the primary row once (under rings: 6)
                sk = [mean_interval_text(getattr(r, f"skill_{n}"), getattr(r, f"skill_{n}_lo"),
                                         getattr(r, f"skill_{n}_hi"), ".2f") for n in ("frozen", "instant", "relax")]
                rows.append([r.label, mean_interval_text(r.a_star, r.a_star_lo, r.a_star_hi), num(r.pearson_r, ".2f"),
                             *sk,
                             r.verdict if isinstance(r.verdict, str) else (r.note or "–"),
                             "yes" if r.verdict_holds else "NO"])
            doc.table(["row", "a* [95 %]", "Pearson r", "skill vs frozen", "skill vs instant", "skill vs relax",
                       "verdict", "same as primary"], rows)
    if png_of(figs.get("fig4")):
        doc.img(png_of(figs["fig4"]), "Fig. 4: m of the fitted STZ model (lines) and a_rt/a* of the DEM (points).")


def section_stress_law(doc: Doc, inputs: ReportInputs):
    groups, figs = inputs.groups, inputs.figs
    doc.h(2, "Stress law: 1/r (eq. 15), 1/r^2 (torque balance) or r^-k?")
    rows = []
    for g in groups:
        for ra in g.runs:
            sl = ra.stress_law
            if sl is None:
                continue
            better = "1/r" if sl["rms_1_over_r"] < sl["rms_1_over_r2"] else "1/r^2"
            rows.append([g.label, ra.meta["scene"].get("replica", 0), plus_minus(sl["k"], sl["k_se"]),
                         num(sl["rms_1_over_r"]), num(sl["rms_1_over_r2"]), better])
    if rows:
        doc.table(["scene", "replica", "exponent k (within-run SE)", "rms of A/r (Pa)", "rms of A/r^2 (Pa)",
                   "closer law"], rows)
        doc.p("Across replicas: " + "; ".join(f"{g.label}: k = {interval_text(g, 'stress exponent k', '.2f')}"
                                              for g in groups if "stress exponent k" in g.summary) + ".")
    for g in groups:
        if g.stress_fits:
            doc.p(f"{g.label}: the STZ fit (joint over {g.n} replica(s)) with each stress law; chi-square at the "
                  "1/r fit's noise level, AIC = chi2 + 2 x (fitted parameters); the law with delta AIC = 0 is the "
                  "one the data prefer (a difference below about 2 does not discriminate).")
            doc.table(["stress law", "lambda", "gamma", "zeta", "mu/s_f", "r_f (mm)", "displacement rms (d)",
                       "chi2", "delta AIC"],
                      [[r["law"], num(r.get("lam")), num(r.get("gamma")), num(r.get("zeta")), num(r.get("mu_over_sf")),
                        num(r.get("r_f_mm")), num(r.get("displacement_rms_d"), ".2g"), num(r.get("chi2"), ".4g"),
                        num(r.get("delta_aic"), ".3g") if "error" not in r else r["error"]] for r in g.stress_fits])
            best = [r for r in g.stress_fits if r.get("delta_aic") == 0]
            if best:
                doc.p(f"Preferred stress law for {g.label}: {best[0]['law']}.")
    if png_of(figs.get("fig6")):
        doc.img(png_of(figs["fig6"]), "Fig. 6: steady sigma_rtheta(r) from contacts against the laws.")


def section_models(doc: Doc, inputs: ReportInputs):
    groups, figs = inputs.groups, inputs.figs
    doc.h(2, "STZ against nonlocal granular fluidity (NGF)")
    doc.p("NGF (Kamrin & Koval 2012; Henann & Kamrin 2013; docs/ngf.md) has no orientation variable, so it has no "
          "memory of the shear direction. The contest is held out: leave one replica out, fit both models to the "
          "same training data, the other replicas' steady ring profile and first d of wall torque after the "
          f"reversal (STZ: lambda, gamma, zeta; NGF: mu_s and A, b fixed at {B_FIXED:g}), with one objective for "
          "both (each observable's mean square: the profile in noise units, the torque in units of "
          f"{100 * SIGMA_T:g} % of steady). "
          "Neither fits its stiffness: both take it from each replica's elastic reloading slope of the torque "
          "after the reversal (NGF as G, STZ as the mu/s_f that gives its wall the same slope). Each model then "
          "predicts the held-out replica, scored on data no training set contains: its steady profile, its ring "
          "displacements after the reversal and the torque of its restarts after a stop (the one before the "
          "reversal, and the one after it, which follows the reversal's history). MSE: geometric mean "
          "[95 %] over held-out replicas; ln(MSE_STZ/MSE_NGF) > 0 where NGF is closer, paired per replica, "
          "Student-t interval over replicas; 'closer' counts the held-out replicas. No AIC/BIC: a held-out score "
          "already charges a model for parameters the training data did not pin down.")
    for g in groups:
        tab = g.models
        if tab is None:
            errs = [p.get("error") for p in g.model_runs if p and "error" in p]
            doc.p(f"{g.label}: no comparison" + (f" ({errs[0]})" if errs else " (needs the torque and contact "
                                                                                "stress dumps)") + ".")
            continue
        _contest_table(doc, g, tab)
        fits = tab.attrs.get("ngf_fits", [])
        if fits:
            own = "; ".join(f"mu_s = {plus_minus(f['mu_s'], f.get('mu_s_stderr'))}, "
                            f"A = {plus_minus(f['A'], f.get('A_stderr'))}" for f in fits)
            doc.p("Fig. 7 draws each model on its own fit (in sample, not a contest): NGF fitted to each replica's "
                  f"steady profile alone, {own} (within-run standard errors); STZ as fitted above.")
    if png_of(figs.get("fig7")):
        doc.img(png_of(figs["fig7"]), "Fig. 7: steady ring profile (log scale) and the torque after the reversal: DEM, "
                "STZ, NGF, each model on its own fit.")


def _held_rows(tab):
    return tab[tab["training"] == "held-out"] if "training" in tab else tab.iloc[0:0]


def _contest_table(doc: Doc, g, tab):
    """The held-out table of one scene, the stiffness both models used, each fold's parameters, one sentence."""
    held, info = _held_rows(tab), tab.attrs.get("held_out", {})
    if not len(held):
        doc.p(f"{g.label}: no held-out contest ({info.get('error', 'no result')}).")
        return
    scored = held[held["ln_ratio"].notna()]
    doc.p(f"{g.label}, {g.n} replica(s), each held out once:")
    doc.table(["held-out observable", "MSE unit", "STZ", "NGF", "ln(MSE_STZ/MSE_NGF)", "closer"],
              [[r.quantity.removeprefix("held-out MSE: "), r.unit, mean_interval_text(r.stz, r.stz_lo, r.stz_hi),
                mean_interval_text(r.ngf, r.ngf_lo, r.ngf_hi),
                mean_interval_text(r.ln_ratio, r.ln_ratio_lo, r.ln_ratio_hi, ".2f") + _small_n(r.n_replicas),
                r.better] for r in scored.itertuples()])
    G = held[held["quantity"].str.startswith("G from")]
    reps = info.get("replicas", [])
    if len(G) and reps:
        r = G.iloc[0]
        g_iv = mean_interval_text(r["dem"], r["dem_lo"], r["dem_hi"], ".4g")
        doc.p(f"Stiffness of both models: G = {g_iv} Pa across replicas, from the slope of the torque over the "
              f"first {SLOPE_TRAVEL_D:g} d after the reversal (per replica: "
              + "; ".join(f"{plus_minus(x['slope'], x['slope_se'])} /rad, G = {num(x['G'], '.4g')} Pa" for x in reps)
              + "). Plastic flow within that window would make it a lower bound.")
    folds = info.get("folds", [])
    if folds:
        doc.p("Training fits (replica held out: STZ lambda, gamma, zeta, its mu/s_f from the slope; NGF mu_s, A): "
              + "; ".join(f"{f['held_out']}: STZ {num(f['stz']['lam'])}, {num(f['stz']['gamma'])}, "
                          f"{num(f['stz']['zeta'])}, {num(f['stz_mu_over_sf'])}; NGF {num(f['ngf']['mu_s'])}, "
                          f"{num(f['ngf']['A'])}" for f in folds) + ".")
    doc.p(contest_conclusion(held))


def _small_n(n) -> str:
    return " (n too small)" if n < 3 else ""


def contest_conclusion(held) -> str:
    """One sentence per held-out observable: which model is closer, and whether the interval says so."""
    out = []
    for r in held[held["ln_ratio"].notna()].itertuples():
        what = r.quantity.removeprefix("held-out MSE: ")
        w = "NGF" if r.ln_ratio > 0 else "STZ"
        if np.isfinite(r.ln_ratio_lo) and (r.ln_ratio_lo > 0 or r.ln_ratio_hi < 0):
            out.append(f"{what}: {w} is closer held out (ln MSE ratio {num(r.ln_ratio, '.2f')}, interval excludes 0).")
        else:
            out.append(f"{what}: {w} is closer on average ({num(r.ln_ratio, '.2f')}), but the interval includes 0"
                       + (f" (n = {r.n_replicas} too small)" if r.n_replicas < 3 else "") + ".")
    return " ".join(out) or "No held-out scores."


CHANGED = {True: "changed", False: "within scatter", None: "no scatter to judge (1 replica)"}


def convergence_rows(tab) -> list[list[str]]:
    """The convergence table's rows (pure): every number of the report and of the Verdict, twin against base."""
    def reps(r):
        nb, nt = getattr(r, "n_base", None), getattr(r, "n_twin", None)
        return f"{nb} / {nt}" if nb is not None else "–"
    return [[r.base, r.twin, r.change, r.quantity, reps(r), num(r.base_mean, ".4g"), num(r.twin_mean, ".4g"),
             f"{num(r.diff, '.3g')} [{num(r.lo, '.3g')}, {num(r.hi, '.3g')}]",
             CHANGED[r.changed] + (f" ({r.at_bound})" if isinstance(getattr(r, "at_bound", None), str)
                                   and r.at_bound else "")]
            for r in tab.itertuples()]


def twin_verdicts(tab) -> list[str]:
    """Each twin's own Verdict sentence, once per twin, in the table's order."""
    if "twin_verdict" not in tab:
        return []
    seen = dict.fromkeys(zip(tab["twin"], tab["twin_verdict"]))
    return [v for _, v in seen if isinstance(v, str) and v]


def set_status(name: str, groups, conv_tab) -> list[str]:
    """What of scene set `name` this report lacks (a study reported part-way, `pipeline --finished-only`): the
    scenes with no replica here ("not run yet") and those with fewer replicas than the set asks. [] for a
    scene, an unknown name or a complete set."""
    from dem_inputs import SceneError, load_scene, resolve
    from dem_inputs.scene import set_replicas

    try:
        set_name, scenes = resolve(name)
        want = set_replicas(name) or 1
    except (SceneError, OSError):
        return []
    if set_name is None:
        return []
    have = {g.name: g.n for g in groups}
    if conv_tab is not None and len(conv_tab) and "replicas_twin" in conv_tab:
        have |= dict(zip(conv_tab["twin"], conv_tab["replicas_twin"])) | dict(zip(conv_tab["base"],
                                                                                  conv_tab["replicas_base"]))
    missing = [s for s in scenes if s not in have]
    fewer = [f"{s} ({have[s]} of {want})" for s in scenes if s in have and have[s] < want]
    out = []
    if missing:
        why = {s: load_scene(s)["scene"].get("convergence_of") for s in missing}
        out.append(f"Set {set_name} is reported part-way. Not run yet (no finished replica): " + ", ".join(
            s + (f" (or its base {why[s]} has none)" if why[s] in missing else "") for s in missing) + ".")
    if fewer:
        out.append(f"Fewer replicas than the set's {want} (used with their count): " + ", ".join(fewer) + ".")
    return out


def section_convergence(doc: Doc, inputs: ReportInputs):
    tab = inputs.conv_tab
    status = getattr(inputs, "set_status", None) or []
    if (tab is None or not len(tab)) and not status:
        return
    doc.h(2, "Numerical convergence on ensemble means")
    for line in status:                       # a partial set (a ladder still running): what is not here yet
        doc.p(line)
    if tab is None or not len(tab):
        return
    doc.p("Each twin set (same scene, one setting changed: the timestep, the stiffness or the wall speed) against "
          "its base, and in a size study each cell against its copy scaled in d (the same cell in units of d: every "
          "dimensionless number must stay; r_f in mm is left out), quantity by quantity (the run's speed, "
          "grain-steps/s, is a cost and in no row): the difference of the ensemble means with its 95 % interval "
          "(Welch). 'changed' only where the interval excludes 0: a change within the replica scatter is not a "
          "change. The quantities are every number of the report per replica, and the Verdict's: the skill of STZ's "
          "m against each null, the m verdict's decomposition rows (ln MSE ratios), its out-of-sample parameters "
          "and the flip test's measured / predicted flip strain. 'replicas' is the count on each side (base / twin) "
          "that has the number. A fit parameter that a replica's fit left on its bound is a bound there, not an "
          "estimate: the row says how many.")
    doc.table(["base", "twin", "change", "quantity", "replicas", "base mean", "twin mean", "difference [95 %]",
               "changed"], convergence_rows(tab))
    verdicts = twin_verdicts(tab)
    if verdicts:
        doc.p("The twins' own Verdicts (as the base's at the top of the report):")
        for v in verdicts:
            doc.p(v)


def section_error_cost(doc: Doc, inputs: ReportInputs):
    figs, solver_tab, dem_tab, bench_dir = inputs.figs, inputs.solver_tab, inputs.dem_tab, inputs.bench_dir
    doc.h(2, "Error against run time")
    doc.p("STZ solver, paper 1 mm case (prepared negative, reversed), error against a converged reference, "
          "timed in this run:")
    doc.table(["rtol", "CPU time per solve (s)", "max error"],
              [[num(r.rtol, ".0e"), num(r.time_s), num(r.error, ".2e")] for r in solver_tab.itertuples()])
    doc.p("DEM: the error of a steady observable averaged over a window (scatter of independent windows' means, "
          "relative to the mean) against the DEM cost of the window:")
    doc.table(ERROR_COST_HEADER, error_cost_rows(dem_tab, inputs.groups))
    doc.p(numerical_settings_text(inputs.conv_tab))
    if png_of(figs.get("fig5")):
        doc.img(png_of(figs["fig5"]), "Fig. 5: error against run time.")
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


def section_stages(doc: Doc, inputs: ReportInputs):
    stages = inputs.stages
    doc.h(2, "Run time per stage (this invocation; cached stages cost little)")
    doc.table(["stage", "wall time (s)"], [[k, num(v, ".2f")] for k, v in stages.items()])


SLIP_ROWS = ("total", "flow", "amplitude", "m_dynamics", "m_dynamics_fabric")


def _arrows(ok, key, fmt=".3g") -> str:
    return ", ".join(f"{p[key + '_no_slip']:{fmt}} -> {p[key]:{fmt}}" for p in ok)


def slip_sentence(g) -> str:
    """One sentence for the Verdict: what driving the model by ring 1's measured rotation does (pure)."""
    sl = getattr(g, "slip", None)
    if not sl:
        return ""
    per = sl["replicas"]
    ok = [p for p in per if "error" not in p]
    out = "Slip: with the model's domain from ring 1, driven by ring 1's measured rotation"
    if ok:
        out += (" (ring 1 turns at " + ", ".join(f"{p['f_reversal']:.2f}" for p in ok) + " of the wall over the "
                "reversal), lambda " + _arrows(ok, "lam") + ", gamma per wall radian "
                + ", ".join(f"{p['gamma_no_slip']:.3g} -> {p['gamma_per_wall_radian']:.3g}" for p in ok)
                + ", displacement rms on rings 2..N " + _arrows(ok, "displacement_rms_d", ".2g") + " d")
    if len(ok) < len(per):
        out += ("; " if ok else ", ") + f"the fit fails for {len(per) - len(ok)} of {len(per)} replicas"
    if sl.get("rows"):
        for key, name in (("total", "ln MSE_STZ/MSE_relax"), ("m_dynamics", "m dynamics")):
            t0, t1 = sl["rows_no_slip"][key], sl["rows"][key]
            out += f"; {name} {t0.point:.2f} -> {t1.point:.2f} [{t1.lo:.2f}, {t1.hi:.2f}]"
    worse = [p for p in ok if p["displacement_rms_d"] > 2 * p["displacement_rms_d_no_slip"]]
    if worse:      # a slip fit that describes the displacements far worse is no basis for a verdict
        out += (f"; but in {len(worse)} of {len(ok)} replicas the slip fit's displacement rms is more than twice the "
                "fit's without slip, and these numbers are no verdict")
    return out + " (section 'Slip at the inner wall')."


def _se(p, k, fmt=".3g") -> str:
    """'no slip +- se -> slip +- se' of one parameter."""
    if k not in p:
        return f"{num(p[k + '_no_slip'], fmt)}"
    def one(x):
        if p.get(x + "_at_bound"):
            return f"{num(p[x], fmt)} (on its bound)"
        return f"{num(p[x], fmt)} +- {num(p.get(x + '_se'), '.2g')}"
    return f"{one(k + '_no_slip')} -> {one(k)}"


def section_slip(doc: Doc, inputs: ReportInputs):
    """The STZ fit and the m verdict with the model driven by ring 1's measured rotation."""
    groups = [g for g in inputs.groups if getattr(g, "slip", None)]
    if not groups:
        return
    doc.h(2, "Slip at the inner wall")
    doc.p("The model's boundary turns with the wall, while the first ring of grains turns at about half its rate: "
          "the slip is then charged to plastic strain near the wall, which biases gamma and lambda. Here each "
          "replica is refitted with the model's domain starting at ring 1's radius, its boundary turning with ring "
          "1's measured rotation at each moment (the model is rate-independent: only the boundary's path enters), "
          "through the stops too, where the wall is still and ring 1 creeps on or springs back; the "
          "stress there from the measured torque by torque balance (T/(2 pi r_1^2 H), in units of its steady value "
          "the same normalised torque), the data rings 2..N (compare.models.ring_drive). gamma is then per radian "
          "of ring 1; times ring 1's rotation per wall rotation over the reversal (f) it is per wall radian. The m "
          "verdict is redone with those fits when every replica's fit succeeds. Parameters +- standard error; the "
          "displacement rms of both fits on the same rings 2..N.")
    for g in groups:
        sl = g.slip
        doc.table(["replica", "f (phase before / reversal)", "lambda (no slip -> slip)", "gamma (per ring-1 radian)",
                   "gamma per wall radian", "zeta", "mu/s_f", "displacement rms (d)", "max |corr|", "slip fit"],
                  [[p["replica"], f"{num(p.get('f_before'), '.3f')} / {num(p.get('f_reversal'), '.3f')}",
                    _se(p, "lam"), _se(p, "gamma"),
                    f"{num(p['gamma_no_slip'])} -> {num(p.get('gamma_per_wall_radian'))}", _se(p, "zeta"),
                    _se(p, "mu_over_sf"),
                    f"{num(p.get('displacement_rms_d_no_slip'), '.2g')} -> {num(p.get('displacement_rms_d'), '.2g')}",
                    num(p.get("max_abs_corr"), ".2f"), p.get("error", "ok")]
                   for p in sl["replicas"]])
        if sl.get("rows"):
            doc.table(["ln MSE ratio", "no slip [95 %]", f"slip [95 %] ({sl['n_boot']} draws)"],
                      [[k.replace("_", " "), mean_interval_text(sl["rows_no_slip"][k].point,
                                                                sl["rows_no_slip"][k].lo, sl["rows_no_slip"][k].hi,
                                                                ".2f"),
                        mean_interval_text(sl["rows"][k].point, sl["rows"][k].lo, sl["rows"][k].hi, ".2f")]
                       for k in SLIP_ROWS if k in sl["rows"]])
        else:
            doc.p(f"{g.label}: no m verdict with slip (a replica's slip fit failed).")
