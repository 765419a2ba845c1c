"""Report sections on the runs: the verdict, the DEM runs and their checks, the STZ fit, the observations."""
from __future__ import annotations

import numpy as np

from compare.models.stz_fit import PAPER
from compare.runs.checks import replica_table
from compare.study import replicas
from compare.report.text import (
    Doc,
    failing_text,
    num,
    interval_text,
    plus_minus,
    png_of,
    profile_drift,
    replica_text,
    ReportInputs,
    ring_text,
)


def section_dem_runs(doc: Doc, inputs: ReportInputs):
    doc.h(2, "DEM runs")
    rows = []
    for g in inputs.groups:
        for ra in g.runs:
            m = ra.meta
            perf, chk = m.get("performance", {}), ra.checks or {}
            rows.append([ra.label, m["scene"]["name"], m["scene"].get("replica", 0), m["grains"]["n_mobile"],
                         num(m["timestep"]), m["launch"]["ranks"], num(perf.get("wall_time_s"), ".0f"),
                         num(perf.get("grain_steps_per_s")), num(chk.get("max_overlap_over_d")),
                         num(chk.get("inertial_number_inner"))])
    doc.table(["scene", "run", "replica", "mobile grains", "dt (s)", "ranks", "wall time (s)", "grain-steps/s",
               "max overlap / d", "inertial number (inner)"], rows)
    for g in inputs.groups:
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
              [[r["run"]] + [num(r.get(c[0]), c[2]) for c in cols] for r in tab.to_dict(orient="records")])


def _stationarity_tables(doc: Doc, g):
    st = replicas.stationarity(g)
    if st.get("stationary") is None:
        doc.p(f"Stationarity of the preparation, {g.label}: not tested ({st.get('why')}).")
        return
    verdict = "stationary" if st["stationary"] else "NOT stationary, see the warning above"
    if st["test"] == "replicas":
        within = ("not tested (no profile rows)" if st["within_margin"] is None else
                  ("yes" if st["within_margin"] else "NO") + f" ({profile_drift(st)}, 90 % intervals)")
        doc.p(f"Stationarity of the preparation, {g.label}, per ring (omega / omega_wall and the fabric a_rt) and "
              f"for the profile as a whole (the flow beyond ring 1, the ring-mean fabric; {st['rule']}): "
              f"{verdict}. Steady within {100 * st['margin']:.0f} % per quarter: {within}. 'resolves' is the "
              "95 % half-width of the drift, the smallest drift the test sees; 'error / batch error' above 1 "
              "means the within-run batch errors are too small there (a slow wander), which this test does not "
              "rely on.")
        doc.table(["ring", "quantity", "drift Q4 - Q3 ± se", "resolves", "error / batch error", "p (Holm)", "test"],
                  [[ring_text(r["ring"]), r["quantity"], plus_minus(r["diff"], r["se_diff"], ".2g"),
                    num(r["tol"], ".2g"),
                    num(r["scatter_over_se"], ".2g"), num(r["p_holm"], ".2g"),
                    ("ok" if r["stationary"] else "FAILS") if r["flowing"] else "not flowing"] for r in st["table"]])
        rf = st["replica_failing"]
        doc.p("Within-run test of each replica (" + st["within_rule"] + "): " +
              ("passes in every replica." if not rf else
               "flags " + "; ".join(f"{n}: {failing_text(f)}" for n, f in rf.items()) +
               " (a diagnostic: its batch errors miss a wander slower than a batch, so it flags stationary "
               "rings too often; the verdict is the test over replicas)."))
    else:
        doc.p(f"Stationarity of the preparation, {g.label} (one replica, so the within-run test only: {st['rule']}; "
              f"its batch errors miss a wander slower than a batch): {verdict}.")
    rows = []
    for ra in g.runs:
        for r in (ra.checks or {}).get("stationarity", {}).get("table", []):
            rows.append([ra.meta["scene"]["name"], ring_text(r["ring"]), r["quantity"],
                         plus_minus(r["mean_q3"], r["sem_q3"]), plus_minus(r["mean_q4"], r["sem_q4"]),
                         num(r["tol"], ".2g"), num(r.get("p_holm"), ".2g"),
                         ("ok" if r["stationary"] else "FAILS") if r["flowing"] else "not flowing"])
    if rows:
        doc.table(["run", "ring", "quantity", "Q3 mean ± se", "Q4 mean ± se", "resolves", "p (Holm)",
                   "within-run test"], rows)


def section_fit(doc: Doc, inputs: ReportInputs):
    groups = inputs.groups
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
                joint = plus_minus(fit0.values[key], se) + ("" if se is not None else " (fixed)")
            elif key == "r_f (mm)":
                fit0 = j or g.runs[0].fit
                joint = plus_minus(1e3 * fit0.r_f, 1e3 * fit0.r_f_stderr)
            else:
                joint = ""
            cells.append(f"{interval_text(g, key)}; joint {joint}" if joint else interval_text(g, key))
        rows.append([key] + cells + [paper])
    doc.table(["parameter"] + [f"{g.label} ({g.n} replicas)" for g in groups] + ["paper"], rows)
    for g in groups:
        ra = g.runs[0]
        est = next((st for st in ra.fit.starts if st.get("zeta") == 100.0), None)
        if est:
            doc.p(f"Section-IV steady-state estimates, {g.label}, {replica_text(g)} (zeta = 100; r_f from the "
                  f"steady ring velocities, lambda from eq. 21 on the rings outside r_f, gamma from eq. 22): "
                  f"lam = {est['lam']:.3g}, gamma = {est['gamma']:.3g}. Each fit starts from these, one start per "
                  "zeta of a coarse scan; the joint fit starts from every replica's optimum.")
        fit0 = g.joint or ra.fit
        names = list(fit0.free)
        doc.p(f"Parameter correlations of the {'joint ' if g.joint else ''}fit, {g.label}:")
        doc.table([""] + names, [[n] + [num(c, ".2f") for c in row] for n, row in zip(names, fit0.corr)])


_OBS = [("rings jammed (< 1 % of wall)", "1. localisation: rings turning below 1 % of the wall"),
        ("torque on restart / steady", "2. restart in the same direction: torque / steady over the first d"),
        ("torque after reversal / steady", "3. after reversal: torque / steady over the first d"),
        ("travel to 90 % of steady torque (d)", "3. after reversal: wall travel back to 90 % of steady torque (d)")]


def section_observations(doc: Doc, inputs: ReportInputs):
    groups, figs = inputs.groups, inputs.figs
    doc.h(2, "The paper's four observations, in the DEM")
    doc.p("Mean [95 % interval] across replicas.")
    rows = [[label] + [interval_text(g, key) for g in groups] for key, label in _OBS]
    n_ring = max(len(g.runs[0].obs.get("steady_omega_norm", [])) for g in groups)
    for j in range(n_ring):
        key = f"steady omega / wall, ring {j + 1}"
        rows.append([key] + [interval_text(g, key, ".2g") for g in groups])
    for j in range(n_ring):
        rows.append([f"4. transient flow: omega over the first 0.5 d after reversal / steady, ring {j + 1}"]
                    + [interval_text(g, f"transient / steady omega, ring {j + 1}", ".2g") for g in groups])
    doc.table(["observation"] + [g.label for g in groups], rows)
    for k in ("fig1", "fig2", "fig3"):
        if png_of(figs.get(k)):
            doc.img(png_of(figs[k]), {"fig1": "Fig. 1: ring angular velocities (DEM), phases marked; reversal shaded.",
                                    "fig2": "Fig. 2: ring displacement after reversal, DEM points and STZ lines.",
                                    "fig3": "Fig. 3: normalised torque, DEM points and STZ line."}[k])
