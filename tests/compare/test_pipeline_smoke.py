"""The analysis chain on a real smoke-scene run: tables, fit, m vs fabric, figures, report."""
import numpy as np
import pytest
from conftest import REPORT_N_BOOT
from figure_checks import _finite_artists

from compare.pipeline import build_report
from compare.report import figures
from compare.study.error_cost import dem_error_cost, solver_error_cost


def test_every_figure_axis_has_finite_data(smoke_analysis):
    solver = solver_error_cost(rtols=(1e-3, 1e-5))
    dem = dem_error_cost(smoke_analysis)
    drawn = 0
    for key, _, fig in figures.draw_all([[smoke_analysis]], solver, dem):
        if fig is None:
            continue
        drawn += 1
        for ax in fig.axes:
            if ax.axison:
                assert _finite_artists(ax) > 0, f"{key}: axis {ax.get_title()!r} has no finite data"
    assert drawn == 6  # the smoke scene dumps everything, so every figure is drawn


def test_fit_on_smoke_gives_finite_parameters_and_errors(smoke_analysis):
    f = smoke_analysis.fit
    for k in ("lam", "gamma", "zeta", "mu_over_sf"):
        assert np.isfinite(f.values[k]) and f.values[k] > 0
        assert np.isfinite(f.stderr[k])
    assert smoke_analysis.cell.r_in < f.r_f
    assert smoke_analysis.m_track is not None
    assert np.isfinite(smoke_analysis.m_track["agreement"]["pearson_r"])


@pytest.mark.xdist_group("smoke_report")
def test_report_files(smoke_report):
    md = smoke_report
    html = md.with_suffix(".html")
    text = md.read_text()
    assert "Fitted STZ parameters" in text and "Does m track the contact anisotropy?" in text
    assert html.read_text().count("data:image/png;base64,") == 8
    # The Verdict opens with why STZ loses or wins against relax (one sentence, the decomposition table), then the
    # table at a glance: one row per question, the answer, the number, what it rests on
    blocks = text.split("## Verdict\n\n", 1)[1].split("\n## ", 1)[0].split("\n\n")
    assert blocks[0].startswith("| why STZ's m loses") and "ln MSE_STZ/MSE_relax" in blocks[1]
    assert "IN SAMPLE" in text.split("## DEM runs")[0]                # one replica: nothing is out of sample
    # summary.json carries the decomposition: the parts add up to the total, every row has a finite interval
    import json
    mv = json.loads((md.parent / "summary.json").read_text())["smoke"]["m_verdict"]
    rows = mv["rows"]
    assert mv["out_of_sample"] is False and mv["n_replicas"] == 1
    assert rows["flow"]["point"] + rows["amplitude"]["point"] + rows["m_dynamics"]["point"] == \
        pytest.approx(rows["total"]["point"], abs=1e-9)
    assert all(np.isfinite([r["point"], r["lo"], r["hi"]]).all() and r["lo"] <= r["hi"] for r in rows.values())
    verdict = next(b for b in blocks if b.startswith("| question |")).splitlines()
    assert verdict[0] == "| question | answer | number [95 % interval] | rests on |"
    questions = [row.split(" | ")[0].lstrip("| ") for row in verdict[2:]]
    assert len(questions) == 7 and [q.split()[0] for q in questions[4:]] == ["which", "is", "STZ"], questions
    assert all(row.count(" | ") == 3 for row in verdict[2:])
    for name in ("fig1_ring_omega", "fig2_displacement", "fig3_torque", "fig4_m_fabric", "fig5_error_cost",
                 "fig6_stress", "fig7_stz_vs_ngf", "fig8_flip"):
        assert (md.parent / "figures" / f"{name}.png").stat().st_size > 1000
        assert (md.parent / "figures" / f"{name}.pdf").exists()


def test_wall_travel_is_one_definition_for_the_command_line_and_fig3(smoke_analysis, smoke_run, tmp_path):
    """Fig. 3's x-axis and `python -m compare torque --run` use the drive radius (glued-layer centres)."""
    import pandas as pd

    from compare.__main__ import main
    ra = smoke_analysis
    out = tmp_path / "t.csv"
    ph = ra.proto.phase_before
    assert main(["torque", "--run", str(smoke_run), "--steady", f"{ph['step_start']},{ph['step_end']}",
                 "--out", str(out)]) == 0
    cli = pd.read_csv(out)
    d = ra.meta["grains"]["d_mean"]
    t0 = ph["step_start"] * ra.meta["timestep"]
    fig = figures.fig_torque([ra])
    x_fig = np.asarray(fig.axes[0].get_lines()[0].get_xdata(), float)
    x_cli = (cli["wall_travel"].to_numpy()[cli["step"] >= ph["step_start"]] - ra.proto.omega * ra.run.r_drive * t0) / d
    np.testing.assert_allclose(x_fig, x_cli, rtol=1e-9, atol=1e-12)
    assert ra.run.r_drive > ra.run.cell.r_in          # the smooth wall is behind the glued layer


def _as_replicas(smoke_run, root, n=2):
    """n copies of the smoke run as replicas of one scene (same data: the machinery, not the scatter)."""
    import json
    import shutil

    from dem_inputs.meta import meta_hash
    dirs = []
    for i in range(n):
        d = root / f"r{i}"
        shutil.copytree(smoke_run, d, ignore=shutil.ignore_patterns("analysis"))
        if (smoke_run / "analysis" / "fit").is_dir():    # the fit caches are keyed by the data, not the run
            shutil.copytree(smoke_run / "analysis" / "fit", d / "analysis" / "fit")
        m = json.loads((d / "meta.json").read_text())
        m["scene"].update(replica=i, base="smoke")
        (d / "meta.json").write_text(json.dumps(m))
        (d / "DONE").write_text(meta_hash(m) + "\n")
        dirs.append(d)
    return dirs


def test_report_over_real_replicas_has_the_verdict_first_and_intervals(smoke_replicas, tmp_path):
    import json
    md = build_report(smoke_replicas, "smoke", tmp_path / "report", bench_dir=tmp_path / "nb", n_boot=REPORT_N_BOOT)
    text = md.read_text()
    assert text.index("## Verdict") < text.index("## DEM runs") < text.index("## Fitted STZ parameters")
    assert "joint fit over 2 replicas" in text and "frozen:" in text and "relax:" in text
    assert "STZ against nonlocal granular fluidity" in text and "Sensitivity:" in text
    s = json.loads((tmp_path / "report" / "summary.json").read_text())["smoke"]
    assert s["n_replicas"] == 2 and len(s["replica_fits"]) == 2 and s["joint_fit"]["n_replicas"] == 2
    for k in ("lam", "gamma", "zeta", "mu_over_sf", "r_f (mm)", "torque after reversal / steady", "a*",
              "stress exponent k", "lambda from fabric"):
        iv = s["numbers"][k]
        assert iv["n"] == 2 and iv["method"].startswith("student-t") and iv["lo"] < iv["mean"] < iv["hi"], k
    assert s["numbers"]["lam"]["lo"] > 0 and "on log" in s["numbers"]["lam"]["method"]   # a scale parameter
    # the joint fit lies within the spread of the replicas' own fits, give or take their errors
    lams = [f["lam"] for f in s["replica_fits"]]
    assert min(lams) * 0.5 < s["joint_fit"]["lam"] < max(lams) * 2
    for null in ("frozen", "instant", "relax"):
        pooled = s["skill"]["results"][null]["pooled"]
        assert all(np.isfinite(pooled[k]) for k in ("mean", "lo", "hi")) and pooled["lo"] < pooled["hi"]
    assert len(s["sensitivity"]) == 11 and s["stz_vs_ngf"]
    for row in s["sensitivity"]:                      # every row computed, with finite skills and intervals
        assert all(np.isfinite(row[f"skill_{n}{e}"]) for n in ("frozen", "instant") for e in ("", "_lo", "_hi"))
    assert {r["law"].split(" ")[0] for r in s["stress_law_fits"]} >= {"1/r", "1/r2"}
    assert md.with_suffix(".html").read_text().count("data:image/png;base64,") == 8   # every figure drawn
    verdict = text.split("## DEM runs")[0]           # the Verdict opens with the decomposition and the flip test
    assert verdict.index("ln MSE_STZ/MSE_relax") < verdict.index("| question |") and "Flip test" in verdict
    # the preparation's stationarity over the two real replicas, ring by ring and for the profile
    assert "over 2 replicas against the replica x quarter residual" in text
    assert "| profile | omega_beyond_ring1 |" in text
    assert "Within-run test of each replica" in text and "The preparation " in text.split("## DEM runs")[0]


def test_identical_replicas_give_no_scatter(smoke_run, tmp_path):
    """Two copies of one run through the group stages that make the numbers, the joint fit and the skill (the
    report around them is the test above's): no scatter, and the joint fit is the single fit."""
    from compare.pipeline import Timer, analyse_run
    from compare.runs.run import open_run
    from compare.study import replicas
    from compare.study.fits import cached_fit
    analysed = [analyse_run(open_run(p), 6, Timer(), {}) for p in _as_replicas(smoke_run, tmp_path)]
    (g,) = replicas.group_runs(analysed)
    g = replicas.summarize(g)
    joint = cached_fit([ra.data for ra in g.runs], [ra.fit.values for ra in g.runs], tmp_path / "fits", {})
    lam = g.summary["lam"]
    assert g.n == 2 and lam.n == 2 and lam.lo <= lam.mean <= lam.hi
    assert joint.values["lam"] == pytest.approx(g.runs[0].fit.values["lam"], rel=1e-3)
    assert lam.method.startswith("no scatter")
    sk = replicas.skill(g, n_boot=200).skill
    for null in ("frozen", "instant", "relax"):
        pooled = sk.results[null].pooled
        assert all(np.isfinite(x) for x in (pooled.mean, pooled.lo, pooled.hi)) and pooled.lo <= pooled.hi
