"""The report's Verdict: a table a reader takes in at a glance (the question, the answer in a word or two, the
number with its 95 % interval, what it rests on), then the paragraph that says it in full."""
from __future__ import annotations

import numpy as np

from compare.report.text import (
    Doc,
    ReportInputs,
    beats,
    interval_text,
    method_text,
    num,
    png_of,
    profile_drift,
    skill_interval_text,
    stationarity_sentence,
    stationarity_warning,
)
from compare.report.sections_models import slip_sentence
from compare.study import mflip, mverdict, replicas
from compare.study.sensitivity import conclusion

HEADER = ["question", "answer", "number [95 % interval]", "rests on"]
# beats(): STZ against a null -> the table's answer to "does STZ track the fabric better than that null?"
ANSWER = {"better": "yes", "worse": "no (the null is better)", "not distinguishable": "undecided (as good)"}


def _m_rows(g) -> list[list[str]]:
    if g.skill is None:
        return [["does m track the fabric?", "not measured", "–", "no contact dumps after the reversal"]]
    sk = g.skill
    frames = f"{g.n} replicas x {int(np.mean(sk.n_frames)):d} frames x {sk.n_rings} rings after the reversal"
    rows = []
    for name, res in sk.results.items():
        rows.append([f"does STZ's m track the fabric better than the {name} null?", ANSWER[beats(res, sk.n_rep)],
                     f"skill {skill_interval_text(res, sk.n_rep)}", frames])
    mv = g.mverdict
    if mv is not None:
        v = mv.rows["total"]
        answer = "yes" if v.hi < 0 else ("no (the null is better)" if v.lo > 0 else "undecided (as good)")
        rows.append(["the same against relax, scored on ln MSE_STZ/MSE_relax (out of sample)", answer,
                     f"{v.point:.2f} [{v.lo:.2f}, {v.hi:.2f}]", "the decomposition table above"])
    return rows


def _preferred_law(g) -> tuple[str, str] | None:
    """(the stress law with delta AIC = 0, 'law +delta, ...' of the others), or None when none was fitted."""
    best = [r for r in (g.stress_fits or []) if r.get("delta_aic") == 0]
    if not best:
        return None
    others = ", ".join(f"{r['law']} +{r['delta_aic']:.3g}" for r in g.stress_fits
                       if r.get("delta_aic") not in (None, 0))
    return best[0]["law"], others


def _law_row(g) -> list[str]:
    law = _preferred_law(g)
    k = interval_text(g, "stress exponent k", ".2f")
    if law is None:
        return ["which stress law?", "not compared", f"k = {k}" if "stress exponent k" in g.summary else "–",
                "no contact stress" if "stress exponent k" not in g.summary else "STZ fits failed"]
    return ["which stress law do the data prefer?", law[0], f"k = {k}; delta AIC {law[1]}",
            f"contact stress of {g.n} replicas; STZ fits with each law"]


def _steady_row(g) -> list[str]:
    st = replicas.stationarity(g)
    if st.get("stationary") is None:
        return ["is the preparation steady?", "not tested", "–", str(st.get("why", ""))]
    if st["stationary"] is False:
        answer = "no (drift)"
    elif st.get("within_margin") is None:
        answer = "no drift seen"
    else:
        answer = (f"yes, within {100 * st['margin']:.0f} %" if st["within_margin"]
                  else f"no drift seen; within {100 * st['margin']:.0f} % not shown")
    how = f"{g.n} replicas" if st["test"] == "replicas" else "1 run (within-run test)"
    return ["is the preparation steady?", answer, profile_drift(st) + " (90 %)" if st.get("profile_drift") else "–",
            f"{how}: drift between the preparation's last two quarters, every flowing ring and the profile"]


def _contest_row(g) -> list[str]:
    """The held-out STZ-vs-NGF contest in one row (compare.models.contest_heldout): per held-out observable the
    closer model, ln(MSE_STZ/MSE_NGF) [95 %] (> 0: NGF closer)."""
    tab = g.models
    held = tab[tab["training"] == "held-out"] if tab is not None and "training" in tab else None
    if held is None or "ln_ratio" not in held or not held["ln_ratio"].notna().any():
        why = (tab.attrs.get("held_out", {}).get("error") if tab is not None else None) or "not compared"
        return ["STZ or NGF, held out?", why, "–", "–"]
    parts, nums = [], []
    for r in held[held["ln_ratio"].notna()].itertuples():
        what = r.quantity.removeprefix("held-out MSE: ")
        decided = np.isfinite(r.ln_ratio_lo) and (r.ln_ratio_lo > 0 or r.ln_ratio_hi < 0)
        parts.append(f"{'NGF' if r.ln_ratio > 0 else 'STZ'} on the {what}" + ("" if decided else " (not resolved)"))
        nums.append(f"{what}: {num(r.ln_ratio, '.2f')} [{num(r.ln_ratio_lo, '.2f')}, {num(r.ln_ratio_hi, '.2f')}]")
    n = int(held["n_replicas"].iloc[0])
    return ["STZ or NGF: which predicts a held-out replica better?", "; ".join(parts),
            "ln(MSE_STZ/MSE_NGF): " + "; ".join(nums),
            f"leave one of {n} replicas out; both fitted to the same training data (see 'STZ against NGF')"
            + (" (n too small for a useful interval)" if n < 3 else "")]


def glance_rows(g) -> list[list[str]]:
    """The Verdict table's rows for one group of replicas (pure: reads the group, writes nothing)."""
    return _m_rows(g) + [_law_row(g), _steady_row(g), _contest_row(g)]


def fit_law(g) -> str:
    return str(g.first.data.stress_law) if g.first.data is not None else "1/r"


def _paragraph(g) -> str:
    fit = g.joint or g.runs[0].fit
    kind = f"joint fit over {g.n} replicas" if g.joint else "fit of the single run"
    law = ("the stress law measured in each replica, r^-k (eq. 15's 1/r is the paper's row under 'Stress law')"
           if g.first.data is not None and g.first.data.stress_law == "power" else f"the stress law {fit_law(g)}")
    s1 = (f"{g.label}: the STZ model, with {law}, fits the ring displacements after the reversal and the torque with "
          f"lambda = {interval_text(g, 'lam')}, gamma = {interval_text(g, 'gamma')}, "
          f"zeta = {interval_text(g, 'zeta')}, "
          f"mu/s_f = {interval_text(g, 'mu_over_sf')} (mean of the per-replica fits [95 % interval]; {kind}: "
          f"lambda {num(fit.values['lam'])}, r_f = {num(1e3 * fit.r_f)} mm = {num(fit.r_f / g.runs[0].cell.r_in)} "
          f"r_in), leaving a displacement rms of {interval_text(g, 'displacement rms (d)', '.2g')} d.")
    if g.skill is not None:
        res, n = g.skill.results, g.skill.n_rep
        parts = [f"{name}: {skill_interval_text(r, n)} (STZ {beats(r, n)})" for name, r in res.items()]
        lf = g.skill_lam_fabric.results if g.skill_lam_fabric else {}
        s2 = ("Against null models on the same (ring, frame) points after the reversal, the skill "
              "1 - MSE_STZ/MSE_null of m_STZ in tracking m_DEM = a_rt/a* is " + "; ".join(parts) +
              (f"; with lambda fitted to the fabric ({interval_text(g, 'lambda from fabric')}, one fitted number "
               "like the relax null's strain scale) it is " +
               "; ".join(f"{k}: {skill_interval_text(r, n)}" for k, r in lf.items()) if lf else "") + ".")
        if g.sensitivity is not None and len(g.sensitivity):
            s2 += " " + conclusion(g.sensitivity)
    else:
        s2 = "m against fabric: no contact dumps (or too few frames) in this scene, so no verdict."
    s3 = (f"The steady shear stress falls as r^-k with k = {interval_text(g, 'stress exponent k', '.2f')} "
          "(2 is torque balance with a bottom that carries no torque; eq. 15 assumes 1)"
          if "stress exponent k" in g.summary else "No contact stress measured")
    law = _preferred_law(g)
    if law is not None:
        s3 += f"; of the STZ fits with 1/r, 1/r^2 and the measured law, the AIC prefers {law[0]} ({law[1]})"
    return " ".join([s1, s2, s3 + ".", stationarity_sentence(g)])


WHY_HEADER = ["why STZ's m loses (or wins) against the relax null", "ln MSE ratio [95 %]", "per replica",
              "replicas for +-0.1 (wall time)"]
WHY_ORDER = ("total", "flow", "amplitude", "m_dynamics", "m_dynamics_fabric", "relax_on_stz_strain",
             "relax_total_clock", "transient_normalised")


def _needed_text(nd: dict | None) -> str:
    if not nd or nd.get("n") is None:
        return "–"
    return f"{nd['n']} ({nd['wall_s'] / 3600:.1f} h)"


def why_rows(mv) -> list[list[str]]:
    """The decomposition table's rows (pure): each ln MSE ratio with its interval, the per-replica values and
    the replica count at which its interval would be within +-0.1."""
    rows = []
    for k in WHY_ORDER:
        v = mv.rows.get(k)
        if v is None:
            continue
        per = mv.per_replica.get(k)
        rows.append([mverdict.ROW_NAMES.get(k, k), f"{v.point:.2f} [{v.lo:.2f}, {v.hi:.2f}]",
                     ", ".join(f"{x:.2f}" for x in per) if per else "–", _needed_text(mv.needed.get(k))])
    return rows


MAKE_DEM_BUDGET_S = 2400.0      # make dem's budget here when nothing cheaper is converged (README)


def replicas_line(mv, budget_s: float = MAKE_DEM_BUDGET_S) -> str:
    """Enough replicas? The count at which the total's and each part's interval would be within +-0.1, from the
    measured scatter, its wall time, and whether it fits `make dem`'s 40-minute budget."""
    need = {k: v for k, v in mv.needed.items() if v.get("n") is not None}
    if not need:
        return ""
    tot = need.get("total")
    worst = max(need, key=lambda k: need[k]["n"])
    out = (f"Enough replicas? From the scatter of the {mv.n_rep} per-replica values, the total's interval would be "
           f"within +-0.1 at {tot['n']} replicas ({tot['wall_s'] / 3600:.1f} h of wall time here), "
           if tot else "Enough replicas? ")
    out += (f"every row's at {need[worst]['n']} ({worst.replace('_', ' ')}, {need[worst]['wall_s'] / 3600:.1f} h)")
    fits = tot is not None and tot["wall_s"] <= budget_s
    return out + ("; that fits the 40-minute make dem budget." if fits else
                  f"; beyond the 40-minute make dem budget, so the default stays at {mv.n_rep} replicas.")


def _section_why(doc: Doc, g, figs: dict):
    """The m verdict that says why (compare.study.mverdict): the sentence, the decomposition table, the flip
    test, what the numbers rest on and how many replicas would resolve them."""
    mv = g.mverdict
    if mv is None:
        return
    doc.table(WHY_HEADER, why_rows(mv))                      # first on the page: the decomposition at a glance
    doc.p(f"{g.label}: {mverdict.why_sentence(mv)}")
    doc.p(mflip.flip_sentence(mv.flip))
    p = mv.params
    doc.p(f"What this rests on: {mv.n_rep} replicas x {int(np.mean(mv.n_frames))} frames x {mv.n_rings} rings "
          f"after the reversal; {mv.method}. Out-of-sample parameters per replica: a* "
          f"{', '.join(num(x) for x in p['a*'])}; eps_c {', '.join(num(x) for x in p['eps_c'])}; lambda fitted to "
          f"the fabric {', '.join(num(x) for x in p['lambda_fab'])} (kinematic fit: "
          f"{', '.join(num(x) for x in p['lambda_kin'])}). Rows are ln MSE ratios (0: equal; ln 2 = 0.69: twice "
          "the error); flow + amplitude + m dynamics = total exactly. The last column: from the scatter of the "
          "per-replica values, the replica count at which a Student-t interval of their mean would be within "
          f"+-0.1, and its wall time at {mverdict.CONCURRENT} replicas at once ({mv.replica_wall_s:.0f} s each on "
          "this 2-core machine: these replicas' LIGGGHTS time).")
    for line in (replicas_line(mv), slip_sentence(g)):
        if line:
            doc.p(line)
    if png_of(figs.get("fig8")):
        doc.img(png_of(figs["fig8"]), "Fig. 8: (a) the plastic strain at which a_rt changes sign, per ring and "
                "replica, against each model's prediction; (b) the decomposition of STZ's loss to relax.")


def section_verdict(doc: Doc, inputs: ReportInputs):
    doc.h(2, "Verdict")
    for g in inputs.groups:
        _section_why(doc, g, inputs.figs)
    rows = [[f"{g.label}: {r[0]}" if len(inputs.groups) > 1 else r[0], *r[1:]]
            for g in inputs.groups for r in glance_rows(g)]
    doc.table(HEADER, rows)
    for g in inputs.groups:
        warning = stationarity_warning(g)
        if warning:
            doc.warn(warning)
        doc.p(_paragraph(g))
        doc.p(f"What the numbers rest on: {method_text(g)}. What would change them: more replicas narrow the "
              "intervals (they scale as 1/sqrt(n)); a longer reversal phase gives the relax null and the model more "
              "frames to separate; the sensitivity table below shows whether the m verdict depends on the ring "
              "count, the fabric weighting, the wall contacts or the a* rule.")
