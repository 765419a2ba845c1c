"""Figures of replica groups: the ensemble mean and the mean +- sd band against a known truth.

Real data: the smoke run (LIGGGHTS), analysed once. Its "replicas" are the same analysis twice (the band must
have zero width and the mean must be the single run) and a copy whose DEM tables are the first's scaled by C
(for two replicas y and C y: mean (1 + C) y / 2, sd |C - 1| |y| / sqrt(2), exactly).
"""
import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from figure_checks import _finite_artists, overlapping_texts
from matplotlib.collections import PolyCollection

from compare.report import figure_data, figures
from compare.report.figure_data import Group
from compare.study.error_cost import dem_error_cost, solver_error_cost

C = 1.5
SD_OF_PAIR = abs(C - 1.0) / np.sqrt(2.0)     # sd (ddof 1) of {y, C y} per unit |y|


@pytest.fixture()
def ra(smoke_analysis):
    return smoke_analysis


def scaled(ra, c=C):
    """A replica whose DEM data are ra's times c (omega, torque, displacement, m_DEM, sigma_rtheta); its fit,
    model curves and the steady torque it is normalised by stay ra's."""
    rings = ra.rings.copy()
    rings["omega"] *= c
    torque = ra.torque.copy()
    torque["torque"] *= c
    return replace(ra, name=f"{ra.name} x{c}", rings=rings, torque=torque, data=replace(ra.data, u=ra.data.u * c),
                   m_track={**ra.m_track, "m_dem": np.asarray(ra.m_track["m_dem"]) * c},
                   stress_law={**ra.stress_law, "sigma_rt": [c * s for s in ra.stress_law["sigma_rt"]],
                               "k": ra.stress_law["k"] + 0.2})


def _ring_bands(group):
    """Every DEM band of every figure of a group, by name, for comparisons between groups."""
    out = {}
    for rb in figure_data.omega_bands(group):
        out[f"fig1 ring {rb.ring}"] = rb.band
    for rb in figure_data.omega_bands(group, absolute=True):
        out[f"fig1 |omega| ring {rb.ring}"] = rb.band
    dem, _ = figure_data.displacement_bands(group)
    for rb in dem:
        out[f"fig2 ring {rb.ring}"] = rb.band
    out["fig3"] = figure_data.torque_bands(group)[0]
    for rb in figure_data.m_bands(group).dem:
        out[f"fig4 ring {rb.ring}"] = rb.band
    out["fig6"] = figure_data.stress_band(group).band
    return out


def _model_lines(group):
    _, model = figure_data.displacement_bands(group)
    mb = figure_data.m_bands(group)
    return {"fig2": [rb.band.mean for rb in model], "fig3": figure_data.torque_bands(group)[1].mean,
            "fig4 dense": [rb.band.mean for rb in mb.model_dense], "fig4 frames": mb.model_at_frames}


def test_two_identical_replicas_give_a_zero_band_and_the_single_run(ra):
    single = _ring_bands(Group([ra]))
    twice = _ring_bands(Group([ra, ra]))
    assert len(single) == 2 * 6 + 6 + 1 + 6 + 1          # 6 rings in figs 1 (two panels), 2 and 4
    for key, b1 in single.items():
        b2 = twice[key]
        assert b1.n == 1 and np.isnan(b1.lo).all(), key            # one replica: no band
        assert b2.n == 2, key
        np.testing.assert_array_equal(b2.x, b1.x, err_msg=key)
        np.testing.assert_allclose(b2.mean, b1.mean, rtol=1e-12, atol=0, err_msg=key)
        np.testing.assert_array_equal(b2.hi - b2.lo, 0.0, err_msg=key)
    # the single run's band means are its own data
    np.testing.assert_allclose(single["fig2 ring 0"].mean, ra.data.u[:, 0] / ra.meta["grains"]["d_mean"])
    np.testing.assert_allclose(single["fig6"].mean, ra.stress_law["sigma_rt"])
    m1, m2 = _model_lines(Group([ra])), _model_lines(Group([ra, ra]))
    for key in m1:
        np.testing.assert_allclose(np.asarray(m2[key]), np.asarray(m1[key]), rtol=1e-12, err_msg=key)


def test_a_scaled_replica_gives_the_known_mean_and_band(ra):
    single = _ring_bands(Group([ra]))
    pair = _ring_bands(Group([ra, scaled(ra)]))
    for key, b1 in single.items():
        b = pair[key]
        y = b1.mean
        np.testing.assert_allclose(b.mean, 0.5 * (1 + C) * y, rtol=1e-12, atol=1e-300, err_msg=key)
        sd = SD_OF_PAIR * np.abs(y)
        np.testing.assert_allclose(b.hi - b.mean, sd, rtol=1e-9, atol=1e-12 * np.abs(y).max(), err_msg=key)
        np.testing.assert_allclose(b.mean - b.lo, sd, rtol=1e-9, atol=1e-12 * np.abs(y).max(), err_msg=key)
        assert np.any(b.hi > b.lo), key
    # the model lines are the replicas' own fits, identical here, so their mean is the single run's
    m1, m2 = _model_lines(Group([ra])), _model_lines(Group([ra, scaled(ra)]))
    for key in m1:
        np.testing.assert_allclose(np.asarray(m2[key]), np.asarray(m1[key]), rtol=1e-12, err_msg=key)
    # the stress exponent across the two replicas: k and k + 0.2, Student-t with one degree of freedom
    k = figure_data.stress_band(Group([ra, scaled(ra)])).k
    assert k.n == 2 and k.method == "student-t"
    assert k.mean == pytest.approx(ra.stress_law["k"] + 0.1, rel=1e-12)
    assert k.half_width == pytest.approx(12.7062047 * 0.2 / np.sqrt(2) / np.sqrt(2), rel=1e-6)


def test_torque_ratio_does_not_see_a_common_scale(ra):
    """Torque and the steady torque it is divided by scaled alike: the ratio, and so the band, do not change."""
    tq = ra.torque.copy()
    tq["torque"] *= C
    twin = replace(ra, torque=tq, obs={**ra.obs, "torque_steady": ra.obs["torque_steady"] * C})
    b = figure_data.torque_bands(Group([ra, twin]))[0]
    np.testing.assert_allclose(b.hi - b.lo, 0.0, atol=1e-12)
    np.testing.assert_allclose(b.mean, figure_data.torque_bands(Group([ra]))[0].mean, rtol=1e-12)


def test_the_joint_fit_curves_replace_the_replicas_own(ra):
    cv = {**ra.curves, "u": 2.0 * np.asarray(ra.curves["u"])}
    mt = {**ra.m_track, "m_model_dense": -np.asarray(ra.m_track["m_model_dense"]),
          "m_model": -np.asarray(ra.m_track["m_model"])}
    own = _model_lines(Group([ra, scaled(ra)]))
    joint = _model_lines(Group([ra, scaled(ra)], curves=cv, m_track=mt))
    for a, b in zip(joint["fig2"], own["fig2"]):
        np.testing.assert_allclose(a, 2.0 * b, rtol=1e-12)
    for a, b in zip(joint["fig4 dense"], own["fig4 dense"]):
        np.testing.assert_allclose(a, -b, rtol=1e-12)
    for a, b in zip(joint["fig4 frames"], own["fig4 frames"]):
        np.testing.assert_allclose(a, -b, rtol=1e-12)
    # s_in is normalised by its own value at the reversal, so a scaled s_in gives the same fig. 3 line
    joint3 = figure_data.torque_bands(Group([ra], curves={**ra.curves, "s_in": 3.0 * np.asarray(ra.curves["s_in"])}))
    np.testing.assert_allclose(joint3[1].mean, own["fig3"], rtol=1e-12)


def _bands_drawn(ax):
    return [c for c in ax.collections if isinstance(c, PolyCollection)]


def _texts(ax):
    leg = ax.get_legend()
    return " ".join([ax.get_title(loc="left")] + ([t.get_text() for t in leg.get_texts()] if leg else []))


def test_every_figure_draws_finite_data_and_says_how_many_replicas(ra):
    groups = [Group([ra, scaled(ra)], label="pair"), [ra]]
    drawn = {key: fig for key, _, fig in figures.draw_all(groups, solver_error_cost(rtols=(1e-3, 1e-5)),
                                                         dem_error_cost(ra))}
    # fig7 (STZ vs NGF) needs the groups' model comparison (compare.models.contest) and fig8 (flip test) their m
    # verdict (compare.study.mverdict), which these groups do not carry
    assert all(fig is not None for key, fig in drawn.items() if key not in ("fig7", "fig8"))
    assert drawn.pop("fig7") is None and drawn.pop("fig8") is None
    for key, fig in drawn.items():
        for ax in fig.axes:
            if ax.axison:
                assert _finite_artists(ax) > 0, f"{key}: axis {ax.get_title(loc='left')!r} has no finite data"
    # one row (figs 1, 4) or one column (figs 2, 3, 6) per group; the band only where there are replicas
    rows = {"fig1": (drawn["fig1"].axes[0], drawn["fig1"].axes[2]), "fig4": (drawn["fig4"].axes[0],
                                                                              drawn["fig4"].axes[2])}
    cols = {k: (drawn[k].axes[0], drawn[k].axes[1]) for k in ("fig2", "fig3", "fig6")}
    for key, (ax_pair, ax_single) in {**rows, **cols}.items():
        assert _bands_drawn(ax_pair), f"{key}: no band drawn for the pair"
        assert not _bands_drawn(ax_single), f"{key}: a band drawn for a single run"
        text = " ".join(_texts(a) for a in drawn[key].axes)
        assert "mean ± sd of 2 replicas" in text and "1 replica" in text, f"{key}: {text!r}"
    # the shaded band of fig. 3 is torque_bands' lo .. hi
    b = figure_data.torque_bands(Group([ra, scaled(ra)]))[0]
    verts = np.vstack([p.vertices for p in _bands_drawn(drawn["fig3"].axes[0])[0].get_paths()])
    assert verts[:, 1].min() == pytest.approx(b.lo.min(), rel=1e-9)
    assert verts[:, 1].max() == pytest.approx(b.hi.max(), rel=1e-9)
    assert "student-t, n = 2" in drawn["fig6"].axes[0].get_title(loc="left")
    assert "within-run" in drawn["fig6"].axes[1].get_title(loc="left")
    for fig in drawn.values():
        figures.plt.close(fig)


def test_frames_that_do_not_align_are_interpolated_onto_the_shared_range():
    x1 = np.linspace(0.0, 10.0, 41)
    x2 = np.linspace(1.0, 12.0, 23)
    b = figure_data.replica_band([x1, x2], [3.0 * x1 - 1.0, 3.0 * x2 + 1.0])     # lines: interpolation is exact
    assert b.x.min() == 1.0 and b.x.max() == 10.0 and b.x.size == 41
    np.testing.assert_allclose(b.mean, 3.0 * b.x, rtol=1e-12)
    np.testing.assert_allclose(b.hi - b.mean, np.sqrt(2.0), rtol=1e-12)       # sd of {y - 1, y + 1}
    # a NaN frame in one replica is dropped before the interpolation, not averaged
    y2 = 3.0 * x2 + 1.0
    y2[5] = np.nan
    np.testing.assert_allclose(figure_data.replica_band([x1, x2], [3.0 * x1 - 1.0, y2]).mean, 3.0 * b.x, rtol=1e-12)
    # aligned frames: a NaN drops that frame for every replica
    y = np.arange(5.0)
    yn = y.copy()
    yn[2] = np.nan
    ba = figure_data.replica_band([y, y], [y, yn])
    np.testing.assert_array_equal(ba.x, [0.0, 1.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="share no x range"):
        figure_data.replica_band([np.arange(3.0), np.arange(3.0) + 5.0], [np.ones(3), np.ones(3)], "test curve")
    with pytest.raises(ValueError, match="test curve: replica 1 has 1 finite point"):
        figure_data.replica_band([np.arange(3.0), np.arange(1.0, 4.0)], [np.ones(3), [np.nan, np.nan, 1.0]],
                             "test curve")


def test_groups_from_what_the_caller_has_and_replicas_that_are_not(ra):
    gs = figure_data.as_groups([ra, ra])
    assert [g.n for g in gs] == [1, 1] and gs[0].label == ra.label
    assert [g.n for g in figure_data.as_groups([[ra, ra], [ra]])] == [2, 1]
    lead = SimpleNamespace(runs=[ra, ra], label="joint", curves=ra.curves, m_track=None)
    (g,) = figure_data.as_groups([lead])
    assert g.n == 2 and g.label == "joint" and g.curves is ra.curves
    with pytest.raises(TypeError, match="group 0 is a str"):
        figure_data.as_groups(["smoke"])
    with pytest.raises(ValueError, match="no replicas"):
        Group([])
    flipped = replace(ra.proto, phases=[{**p, "drive": -p["drive"]} for p in ra.proto.phases])
    with pytest.raises(ValueError, match="replica 'other' has the phases"):
        Group([ra, replace(ra, name="other", proto=flipped)])
    meta = {**ra.meta, "grains": {**ra.meta["grains"], "d_mean": 2 * ra.meta["grains"]["d_mean"]}}
    with pytest.raises(ValueError, match="must share the grain size"):
        Group([ra, replace(ra, name="other", meta=meta)])


def test_no_text_overlaps_in_any_figure(ra):
    """Every figure, notably 1 and 3 (phase labels over short stops) and 4 (two panel titles side by side):
    no two text boxes overlap once drawn (the old Fig. 4 titles fail this on the smoke run)."""
    groups = [Group([ra, scaled(ra)], label="d = 1 mm, gap 10 d"), [ra]]
    twin = replace(ra, name=f"{ra.name}_b")
    pts = pd.concat([dem_error_cost(ra), dem_error_cost(twin)], ignore_index=True)
    drawn = figures.draw_all(groups, solver_error_cost(rtols=(1e-3, 1e-5)), pts)
    assert {k for k, _, fig in drawn if fig is not None} == {f"fig{i}" for i in range(1, 7)}
    for key, _, fig in drawn:
        if fig is not None:
            assert overlapping_texts(fig) == [], key
            figures.plt.close(fig)


def test_phase_labels_closer_than_the_gap_go_up_a_row(ra):
    fig, ax = figures.plt.subplots()
    ph = ra.proto.phases
    t_end = (ph[-1]["step_end"] - ph[0]["step_start"]) * ra.meta["timestep"]
    ax.set_xlim(0, 4 * t_end)          # the phases squeezed into a quarter of the axis: their labels crowd
    rows = figures._shade_phases(ax, ra, ph[0]["step_start"], ra.meta["timestep"])
    labels = [t for t in ax.texts]
    assert len(labels) == len(ph) and rows > 1
    assert rows == len({round(t.get_position()[1], 6) for t in labels})
    assert overlapping_texts(fig) == []
    figures.plt.close(fig)


def _bench_json(path, points):
    path.mkdir(parents=True, exist_ok=True)
    (path / "stz.json").write_text(json.dumps({"laws": {"1/r": {"points": points}}}))


def test_fig5_names_each_replica_and_draws_scipy_from_the_bench_or_says_to_run_it(ra, tmp_path):
    twin = replace(ra, name=f"{ra.name}_twin")
    pts = pd.concat([dem_error_cost(ra), dem_error_cost(twin)], ignore_index=True)
    solver = solver_error_cost(rtols=(1e-3, 1e-5))
    group = Group([ra, twin])

    def legend(fig, k):
        return [t.get_text() for t in fig.axes[k].get_legend().get_texts()]

    fig = figures.fig_error_cost(solver, pts, scipy_front=figure_data.scipy_best(tmp_path / "absent"), groups=[group])
    assert any(ra.name + ":" in s for s in legend(fig, 1)) and any(twin.name + ":" in s for s in legend(fig, 1))
    assert "stars" not in fig.axes[1].get_xlabel()             # no convergence set: no stars, none promised
    assert "run make bench for scipy's best setting" in [t.get_text() for t in fig.axes[0].texts]
    figures.plt.close(fig)
    bench = tmp_path / "bench"
    _bench_json(bench, [{"solver": "stz (numba RODAS4)", "rtol": 1e-6, "n_intervals": 64, "time": 1e-3,
                         "err": {"max": 1e-7}},
                        {"solver": "LSODA", "rtol": 1e-6, "n_intervals": 64, "time": 0.02, "err": {"max": 1e-6}},
                        {"solver": "LSODA", "rtol": 1e-8, "n_intervals": 128, "time": 0.08, "err": {"max": 1e-8}},
                        {"solver": "BDF", "rtol": 1e-6, "n_intervals": 64, "time": 0.05, "err": {"max": 1e-5}},
                        {"solver": "Radau", "time": "n/a"}])           # a row without numbers is left out
    front = figure_data.scipy_best(bench)
    assert list(front["time_s"]) == [0.02, 0.08] and list(front["error"]) == [1e-6, 1e-8]   # BDF is dominated
    assert list(figure_data.scipy_best(bench, ours=True)["time_s"]) == [1e-3]                # the stz point alone
    fig = figures.fig_error_cost(solver, pts, scipy_front=front, groups=[group])
    assert any("scipy" in s for s in legend(fig, 0)) and not fig.axes[0].texts
    figures.plt.close(fig)
    for bad in ("{not json", json.dumps({"laws": {}}), json.dumps({"laws": {"1/r": {"points": [{"x": 1}]}}})):
        (bench / "stz.json").write_text(bad)
        assert figure_data.scipy_best(bench) is None


def test_error_cost_rows_are_named_by_replica_counted_from_one(ra):
    pts = pd.concat([dem_error_cost(ra)] * 3, ignore_index=True)
    named = figure_data.with_replicas(pts)
    assert list(dict.fromkeys(named["replica"])) == ["replica 1", "replica 2", "replica 3"]
    assert (named["replica"] == "replica 1").sum() == len(dem_error_cost(ra))
    runs = [replace(ra, name=f"run_{k}") for k in range(3)]
    assert list(dict.fromkeys(figure_data.with_replicas(pts, [Group(runs)])["replica"])) == ["run_0", "run_1", "run_2"]


def test_report_text_names_replicas_from_one_formats_numbers_and_points_only_to_sections_that_exist(ra):
    from compare.report import text

    assert text.numbers_text([6.405965924791348, 5.522363556130178]) == "6.41, 5.52"
    runs = (ra, replace(ra, name="smoke_b"))
    assert text.replica_text(Group(runs)) == f"replica 1 ({ra.name})"
    assert text.replica_text(Group(runs), 1) == "replica 2 (smoke_b)"
    for missing in (None, pd.DataFrame()):
        s = text.numerical_settings_text(missing)
        assert "make dem SCENE=gravity_convergence" in s and "make dem SCENE=stiffness" in s and "SCENE=kappa" in s
        assert "see 'Numerical" not in s
    assert "see 'Numerical convergence on ensemble means'" in text.numerical_settings_text(pd.DataFrame([{"x": 1}]))
    pts = pd.concat([dem_error_cost(r) for r in runs], ignore_index=True)
    rows = text.error_cost_rows(pts, [Group(runs)])
    assert len(rows) == len(pts) and len(rows[0]) == len(text.ERROR_COST_HEADER)
    assert [r[1] for r in rows] == [ra.name] * len(dem_error_cost(ra)) + ["smoke_b"] * len(dem_error_cost(ra))
