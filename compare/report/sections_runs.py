"""Report sections on the runs: the verdict, the DEM runs and their checks, the STZ fit, the observations."""
from __future__ import annotations

import numpy as np

from dem_inputs.meta import liggghts_time_s
from compare.models.stz_fit import PAPER
from compare.runs.checks import STRAIN_MIN, replica_table
from compare.stats import ensemble
from compare.study import replicas
from compare.report.text import (
    Doc,
    failing_text,
    estimate_text,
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
                         num(m["timestep"]), m["launch"]["ranks"], _dem_time(m),
                         num(perf.get("grain_steps_per_s")), num(chk.get("max_overlap_over_d")),
                         num(chk.get("inertial_number_inner"))])
    doc.table(["scene", "run", "replica", "mobile grains", "dt (s)", "ranks", "LIGGGHTS time (s)", "grain-steps/s",
               "max overlap / d", "inertial number (inner)"], rows)
    for g in inputs.groups:
        _replica_checks(doc, g)
        _stationarity_tables(doc, g)


def _dem_time(meta: dict) -> str:
    """The run's LIGGGHTS loop time summed over every sitting (a resumed run's last sitting alone would pass a
    part for the whole), with the number of sittings when it was resumed."""
    n = len(meta.get("resumed", []))
    return num(liggghts_time_s(meta), ".0f") + (f" ({n + 1} sittings)" if n else "")


def _replica_checks(doc: Doc, g):
    """Per replica, then mean and scatter: what the DEM cell is (checks.replica_table) and its stress exponent."""
    if g.n < 2:
        return
    tab = replica_table([ra.meta for ra in g.runs], [ra.checks or {} for ra in g.runs])
    k = [ra.stress_law["k"] if ra.stress_law else np.nan for ra in g.runs]
    tab["stress exponent k"] = k + [np.nanmean(k), np.nanstd(k, ddof=1) if len(k) > 1 else np.nan]
    rings = sorted(c for c in tab.columns if c.startswith("omega_ring"))
    cols = [("n_mobile", "mobile grains", ".0f"), ("steps", "steps", ".0f"),
            ("loop_time_s", "LIGGGHTS time (s)", ".0f"), ("grain_steps_per_s", "grain-steps/s", ".3g"),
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


def _strain_cell(strains, ring) -> str:
    """A ring's preparation strain gamma (mean over the replicas given) with the mark of a ring below 1."""
    if not isinstance(ring, int | np.integer) or ring < 0 or not strains:      # PROFILE rows: the whole profile
        return ""
    vals = [s[ring] for s in strains if s and ring < len(s) and s[ring] is not None]
    if not vals:
        return "–"
    v = float(np.mean(vals))
    return f"{v:.2g}" + ("" if v >= STRAIN_MIN else " (below 1: not strained)")


def _strain_sentence(doc: Doc, g):
    per = [(ra.meta["scene"]["name"], (ra.checks or {}).get("rings_strained"), (ra.checks or {}).get("ring_strained"))
           for ra in g.runs]
    per = [p for p in per if p[1] is not None]
    if not per:
        doc.p(f"Strain gating, {g.label}: not measured (no ring strain in the checks).")
        return
    doc.p(f"Strain gating, {g.label}: a ring qualifies when its shear strain over the preparation, gamma = "
          f"2 |integral of eps_rtheta dt| with eps_rtheta = -(r/2) d omega/dr, is at least {STRAIN_MIN:g} (a fabric "
          "reorients over a strain of order 1); below it the ring's 'steady' fabric is the pouring fabric. Rings "
          "that qualify: " + "; ".join(f"{n}: {k} of {len(ok)}" for n, k, ok in per) + ".")


def _stationarity_tables(doc: Doc, g):
    _strain_sentence(doc, g)
    strains = [(ra.checks or {}).get("ring_strain_prepare") for ra in g.runs]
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
        doc.table(["ring", "quantity", "drift Q4 - Q3 ± se", "resolves", "error / batch error", "p (Holm)", "test",
                   "strain (prep.)"],
                  [[ring_text(r["ring"]), r["quantity"], plus_minus(r["diff"], r["se_diff"], ".2g"),
                    num(r["tol"], ".2g"),
                    num(r["scatter_over_se"], ".2g"), num(r["p_holm"], ".2g"),
                    ("ok" if r["stationary"] else "FAILS") if r["flowing"] else "not flowing",
                    _strain_cell(strains, r["ring"])] for r in st["table"]])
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
                         ("ok" if r["stationary"] else "FAILS") if r["flowing"] else "not flowing",
                         _strain_cell([(ra.checks or {}).get("ring_strain_prepare")], r["ring"])])
    if rows:
        doc.table(["run", "ring", "quantity", "Q3 mean ± se", "Q4 mean ± se", "resolves", "p (Holm)",
                   "within-run test", "strain (prep.)"], rows)


def bound_lines(groups) -> list[str]:
    """One sentence per scene whose fits (a replica's or the joint one) left a parameter on its bound (pure)."""
    out = []
    for g in groups:
        fits = [(f"replica {ra.meta['scene'].get('replica', i + 1)}", ra.fit) for i, ra in enumerate(g.runs)]
        fits += [("the joint fit", g.joint)] if g.joint is not None else []
        hits = [f"{p} in {who}" for who, f in fits for p in f.at_bound]
        if hits:
            out.append(f"{g.label}: on a bound of the fit ({', '.join(hits)}). The data push that parameter past "
                       "its bound, so its value there is a bound, not an estimate, and the mean across replicas "
                       "is one-sided; the other parameters were refitted with it held there.")
    return out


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
                joint = estimate_text(j or g.runs[0].fit, key)
            elif key == "r_f (mm)":
                fit0 = j or g.runs[0].fit
                joint = plus_minus(1e3 * fit0.r_f, 1e3 * fit0.r_f_stderr)
            else:
                joint = ""
            cells.append(f"{interval_text(g, key)}; joint {joint}" if joint else interval_text(g, key))
        rows.append([key] + cells + [paper])
    doc.table(["parameter"] + [f"{g.label} ({g.n} replicas)" for g in groups] + ["paper"], rows)
    for line in bound_lines(groups):
        doc.p(line)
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


def _runs(inputs: ReportInputs):
    return [ra for g in inputs.groups for ra in g.runs]


def section_cell(doc: Doc, inputs: ReportInputs, out_dir=None):
    """Does the cell hold together: stresses that close, P(z), sigma_rtheta per depth, stops at rest, the lid."""
    doc.h(2, "Stresses, depth profile, stops and lid")
    _stress_closure(doc, inputs)
    _depth_slices(doc, inputs)
    _stops(doc, inputs)
    _lid(doc, inputs, out_dir)


def _stress_closure(doc: Doc, inputs: ReportInputs):
    rows, zz = [], []
    for ra in _runs(inputs):
        c = ra.checks or {}
        ratio = c.get("ring_torque_over_wall")
        if ratio:
            rows.append([ra.meta["scene"]["name"]] + [num(v, ".3f") for v in ratio] +
                         [{True: "yes", False: "NO"}.get(c.get("torque_closes"), "–")])
        if "sigma_zz_contact" in c:
            closes = c.get("sigma_zz_closes")
            ratio_zz = c.get("sigma_zz_total_over_reference", c.get("sigma_zz_contact_over_reference"))
            share = c.get("sigma_zz_walls_share")
            zz.append([ra.meta["scene"]["name"], num(c["sigma_zz_contact"]), num(c.get("sigma_zz_wall")),
                       num(c.get("sigma_zz_reference")), num(c.get("lid_force_per_area")), num(ratio_zz, ".3f"),
                       num(c.get("sigma_zz_total_over_plate_reference"), ".3f"),
                       "–" if share is None else f"{100 * share:.1f} %",
                       "wall term missing" if closes is None else ("yes" if closes else "NO"),
                       c.get("sigma_zz_reference_from", "")])
    if rows:
        n = len(rows[0]) - 2
        doc.p("Torque closure (docs/stress.md): the torque each ring's depth-integrated sigma_rtheta carries, "
              "2 pi r^2 H sigma_rtheta, over the wall torque, steady window; each contact split along its branch "
              "between the rings it crosses, so the contacts with glued grains count. It closes within 2 % when "
              "every ring is within 2 % (a plate with friction takes torque: then the outer rings carry less).")
        doc.table(["run"] + [f"ring {i + 1}" for i in range(n)] + ["closes (2 %)"], rows)
    if zz:
        doc.p("sigma_zz closure (docs/stress.md): the mean contact sigma_zz plus the walls' Love term (plate, lid: "
              "the per-atom wall forces of the particle dump) against the virial reference. In a lid run that is "
              "the lid's force per area times the plate-lid gap over the bed height (the applied pressure); the "
              "glued walls carry the rest of the lid's load (their share: 1 - F_plate / F_lid), so the plate's "
              "reference is lower by that share and the exact value lies between the two. Under gravity it is "
              "F_plate (z_com - z_plate) / V. Without the wall-force columns the plate (and lid) term is missing "
              "and the ratio is the contact stress's shortfall.")
        doc.table(["run", "contact sigma_zz (Pa)", "wall term (Pa)", "reference (Pa)", "lid force / area (Pa)",
                   "ratio", "ratio to the plate's", "glued walls' share", "closes (2 %)", "reference from"], zz)


def _depth_slices(doc: Doc, inputs: ReportInputs):
    rows = []
    for ra in _runs(inputs):
        c = ra.checks or {}
        for s in c.get("depth_slices") or []:
            rows.append([ra.meta["scene"]["name"], s["slice"] + 1, num(1e3 * s["z_mid"], ".2f"), num(s["pressure"]),
                         num(s["sigma_zz"]), plus_minus(s["sigma_rt_exponent"], s["sigma_rt_exponent_se"])])
    if not rows:
        return
    flat = [(ra.meta["scene"]["name"], (ra.checks or {}).get("pressure_depth_flatness"),
             (ra.checks or {}).get("pressure_depth_flatness_interior")) for ra in _runs(inputs)
            if (ra.checks or {}).get("depth_slices")]
    walls = {tuple((ra.checks or {}).get("depth_slices_walls") or ()) for ra in _runs(inputs)}
    with_walls = walls == {("bottom", "top")} or walls == {("bottom",)}
    doc.p("Pressure and sigma_rtheta in depth slices (steady window; slices from the plate up to the lid, or to "
          "the fill height; " + ("the contact stress plus, in the bottom and top slice, the plate's and the lid's "
                                 "Love terms from the dumped wall forces" if with_walls else
                                 "contact stress only, so the bottom and top slices miss the plate's and lid's "
                                 "contacts") + "): P(z) is flat within 10 % when max |P / mean - 1| <= 0.1, here "
          + "; ".join(f"{n}: {num(v, '.2f')} (without the top and bottom slice {num(w, '.2f')})" for n, v, w in flat)
          + ". Torque balance fixes only the depth-integrated "
          "sigma_rtheta ~ r^-2; k per slice (sigma_rtheta = A r^-k over the rings, ± its standard error) says "
          "whether every depth follows it; the last rows give each slice's mean over the replicas with the 95 % "
          "interval of k across them.")
    rows += _depth_slice_means(inputs)
    doc.table(["run", "slice", "z (mm)", "P (Pa)", "sigma_zz (Pa)", "k ± se"], rows)


def _depth_slice_means(inputs: ReportInputs) -> list[list]:
    """Per scene with >= 2 replicas and per slice: the replicas' mean P, sigma_zz and k with the 95 % interval
    of k across them (the per-run se above is within-run only; whether one depth departs from r^-2 is a
    replica question)."""
    rows = []
    for g in inputs.groups:
        per_run = [(ra.checks or {}).get("depth_slices") or [] for ra in g.runs]
        if g.n < 2 or not all(per_run) or len({len(s) for s in per_run}) != 1:
            continue
        for i in range(len(per_run[0])):
            sl = [s[i] for s in per_run]
            k = ensemble.interval([s["sigma_rt_exponent"] for s in sl], name=f"{g.label} slice {i + 1} k")
            rows.append([f"{g.label}: mean of {g.n}", i + 1, num(1e3 * np.mean([s["z_mid"] for s in sl]), ".2f"),
                         num(np.mean([s["pressure"] for s in sl])), num(np.mean([s["sigma_zz"] for s in sl])),
                         f"{k.mean:.2f} [{k.lo:.2f}, {k.hi:.2f}]"])
    return rows


def _stops(doc: Doc, inputs: ReportInputs):
    rows = []
    for ra in _runs(inputs):
        c = ra.checks or {}
        thr, frac = c.get("stops_ke_threshold"), c.get("stops_ke_fraction")
        measured = thr is not None or frac is not None
        limit = num(thr, ".2g") if thr is not None else (f"{frac:g} x reference" if frac is not None else "–")
        for s in c.get("stops") or []:
            rows.append([ra.meta["scene"]["name"], s["phase"], num(s.get("ke_dump"), ".2g"),
                         num(s.get("ke_over_shear"), ".2g"), num(s.get("ke_median_over_shear"), ".2g"),
                         num(s.get("ke_end"), ".2g") if measured else "not measured", limit,
                         "–" if s.get("rest_step") is None else str(s["rest_step"]),
                         num(s.get("ke_skeleton_over_shear"), ".2g"),
                         num(s.get("ke_ref"), ".2g") if s.get("ke_ref") is not None else "–",
                         num(s.get("ke_end_over_ref"), ".2g") if s.get("ke_ref") is not None else "–",
                         (c.get("stops_measure") or "mobile") if measured else "–"])
    if rows:
        doc.p("Kinetic energy at the end of each stop (J per grain): from the last particle frame of the stop "
              "(1/2 m v^2), its mean and its median over the mobile grains against the mean of the shear phase's "
              "last frame before the stop, and the skeleton's mean (mobile grains with >= 2 grain contacts) against "
              "the shear frame's skeleton mean (without gravity a rattler keeps its speed between rare collisions "
              "and carries most of the mean); and from LIGGGHTS at the planned end where the scene sets [stops] "
              "('not measured' where it does not: such a stop ends by the clock), in the scene's measure (mobile: "
              "the mean over the mobile grains; skeleton: over those with >= 2 grain contacts), with the same "
              "measure at the shear phase's end as the reference of a ke_fraction limit.")
        doc.table(["run", "stop", "KE, last dump frame", "mean / shear", "median / shear", "KE at the end (LIGGGHTS)",
                   "limit", "at rest from step", "skeleton / shear skeleton", "reference (shear end, LIGGGHTS)",
                   "end / reference", "measure"], rows)


def _lid(doc: Doc, inputs: ReportInputs, out_dir=None):
    rows = []
    for ra in _runs(inputs):
        lid = (ra.checks or {}).get("lid")
        if not lid:
            continue
        sv = lid["servo"]
        for ph in lid["phases"]:
            err = next((p for p in sv["phases"] if p["phase"] == ph["phase"]), {})
            rows.append([ra.meta["scene"]["name"], ph["phase"], num(ph["force_over_target"], ".4f"),
                         num(err.get("worst_window_error"), ".2g"), num(1e3 * ph["z_mean"], ".3f"),
                         num(1e6 * ph["z_sd"], ".2g"),
                         "failed" if sv["failed"] else ("holds" if sv["holds"] else "NOT within tolerance")])
    if not rows:
        return
    doc.p("The servo lid (lid.txt; dem_inputs.lid.servo_check): per shear phase the lid's mean force over its "
          "target P A, the worst window-mean error (windows of the scene's window_d of wall travel), and its "
          "height; the servo holds P when every window is within the scene's hold_tolerance.")
    doc.table(["run", "phase", "force / target", "worst window error", "z mean (mm)", "z sd (um)", "servo"], rows)
    if out_dir is not None:
        from compare.report.figures_cell import lid_figure
        png = lid_figure([ra for ra in _runs(inputs) if (ra.checks or {}).get("lid")], out_dir)
        if png is not None:
            doc.img(png, "The lid's force over its target and its height over time, per run (shear phases shaded).")
