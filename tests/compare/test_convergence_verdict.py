"""The convergence table carries every Verdict number (skills, the m verdict's decomposition, its out-of-sample
parameters, the flip ratios) per replica, twin against base; the twins' Verdict sentences reach the report; a
set reported part-way says what is missing; the finished runs of a set are found without running DEM."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from compare.models.decompose import Interval
from compare.report.sections_models import convergence_rows, set_status, twin_verdicts
from compare.stats import ensemble
from compare.study import mverdict, replicas

N = 5


def _ra(name="x"):
    meta = {"scene": {"name": f"{name}_r1", "base": name}, "timestep": 1e-4, "grains": {"youngs_modulus": 7e5},
            "performance": {"loop_time_s": 10.0}}
    return SimpleNamespace(meta=meta, checks={}, name=f"{name}_r1", label=name, d_mean=1e-3,
                           proto=SimpleNamespace(phases=[]), rings=pd.DataFrame({"ring": [0, 1]}))


def _skill(per_null: dict):
    def res(v):
        iv = ensemble.interval(v, name="skill")
        return SimpleNamespace(per_replica=list(v), across_replicas=iv, pooled=iv)
    return SimpleNamespace(results={k: res(v) for k, v in per_null.items()}, n_rep=N)


def _mverdict(per_row: dict, flip_measured: list, flip_pred: dict):
    rows = {k: Interval(float(np.mean(v)), float(np.min(v)), float(np.max(v))) for k, v in per_row.items()}
    flip = SimpleNamespace(measured=flip_measured, predicted=flip_pred, misfit={})
    return SimpleNamespace(rows=rows, per_replica=per_row, flip=flip,
                           params={"a*": list(0.03 + 0.001 * np.arange(N)), "eps_c": [0.1] * N})


def _group(name, rng, skill_frozen, total, flip_scale, conv=None):
    """A group of N replicas whose Verdict numbers scatter by 0.02 around the given centres; skill vs relax and
    the flow row are the same numbers in every group (shuffled), so they must never count as changed."""
    relax = rng.permutation([0.1, 0.12, 0.08, 0.11, 0.09])
    flow = rng.permutation([0.2, 0.22, 0.18, 0.21, 0.19])
    noise = 0.02 * np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    meas = [flip_scale * np.array([0.05, 0.08, np.nan]) * (1 + 0.02 * k) for k in range(N)]
    pred = {"stz": [np.array([0.05, 0.08, 0.1])] * N, "relax": [np.full(3, 0.07)] * N}
    return replicas.Group(runs=[_ra(name) for _ in range(N)], name=name, label=name, convergence_of=conv,
                          numbers={"lam": list(0.03 + 0.001 * rng.permutation(N))},
                          skill=_skill({"frozen": skill_frozen + noise, "relax": relax}),
                          mverdict=_mverdict({"total": list(total + rng.permutation(noise)), "flow": list(flow)},
                                             meas, pred))


def test_every_verdict_number_is_compared_and_a_known_change_is_flagged():
    rng = np.random.default_rng(0)
    base = _group("x", rng, 0.3, 0.5, 1.0)
    twin = _group("x_stiff", rng, 0.6, 1.0, 2.0, conv="x")
    rows = {r["quantity"]: r for r in replicas.convergence(base, twin)}
    moved = ["skill vs frozen", "m verdict: total: ln MSE_STZ / MSE_relax", "flip strain measured / stz",
             "flip strain measured / relax"]
    same = ["skill vs relax", "m verdict: flow: STZ vs kinematic STZ (own m0)", "lam",
            "m verdict parameter a* (out of sample)"]
    for q in moved:
        assert rows[q]["changed"] is True, q
    for q in same:
        assert rows[q]["changed"] is False, q
    # the flip ratio: geometric mean over the flipped rings only (ring 3 does not flip), twice the base's
    assert rows["flip strain measured / stz"]["twin_mean"] == pytest.approx(2 * rows["flip strain measured / stz"][
        "base_mean"])
    assert rows["skill vs frozen"]["diff"] == pytest.approx(0.3) and rows["skill vs frozen"]["n_twin"] == N
    # picked from a log grid, compared in ln: all equal on both sides, no change
    assert rows["ln m verdict parameter eps_c (out of sample)"]["changed"] is False


def test_a_grid_picked_parameter_one_grid_step_apart_is_not_a_change():
    """eps_c is picked from mverdict.EPS_C_GRID: replicas on one grid point have zero scatter, so without the
    grid's resolution a single step (6.4 %) would count as a change (the ladder's eps_c_total_clock row did)."""
    rng = np.random.default_rng(2)
    g = mverdict.EPS_C_GRID
    base, twin, far = (_group(n, rng, 0.3, 0.5, 1.0, conv=c) for n, c in (("x", None), ("x_dt2", "x"), ("x_k", "x")))
    base.mverdict.params["eps_c"], twin.mverdict.params["eps_c"] = [g[40]] * N, [g[41]] * N
    far.mverdict.params["eps_c"] = [g[44]] * N
    key = "ln m verdict parameter eps_c (out of sample)"
    one = {r["quantity"]: r for r in replicas.convergence(base, twin)}[key]
    assert one["changed"] is False and one["diff"] == pytest.approx(1 / mverdict.GRID_PER_EFOLD)
    assert one["rel_change"] == pytest.approx(np.expm1(1 / mverdict.GRID_PER_EFOLD))
    assert {r["quantity"]: r for r in replicas.convergence(base, far)}[key]["changed"] is True


def test_a_twin_that_changes_nothing_is_never_flagged():
    rng = np.random.default_rng(1)
    base = _group("x", rng, 0.3, 0.5, 1.0)
    twin = _group("x_dt2", rng, 0.3, 0.5, 1.0, conv="x")       # the same numbers, replicas shuffled
    rows = replicas.convergence(base, twin)
    assert len(rows) == 9 and not any(r["changed"] for r in rows)


def test_the_twin_verdict_reaches_the_report():
    rng = np.random.default_rng(2)
    base, twin = _group("x", rng, 0.3, 0.5, 1.0), _group("x_stiff", rng, 0.6, 1.0, 2.0, conv="x")
    tab = pd.DataFrame(replicas.convergence(base, twin))
    (v,) = twin_verdicts(tab)
    assert v.startswith("x_stiff (5 replicas): Skill 1 - MSE_STZ/MSE_null against the nulls: frozen 0.60 [")
    assert "STZ loses to the relax null (ln MSE_STZ/MSE_relax 1.00" in v and "Flip test" in v
    r = next(r for r in convergence_rows(tab) if r[3] == "skill vs frozen")
    assert r[4] == "5 / 5" and r[-1] == "changed"


def test_a_set_reported_part_way_says_what_is_missing():
    g = replicas.Group(runs=[_ra("default_1mm_lid") for _ in range(2)], name="default_1mm_lid")
    lines = set_status("stiffness", [g], pd.DataFrame())
    assert lines[0].endswith("Not run yet (no finished replica): lid_k1e3, lid_k3e3, lid_k1e4, lid_k1e3_dt2 "
                             "(or its base lid_k1e3 has none).")
    assert lines[1] == "Fewer replicas than the set's 3 (used with their count): default_1mm_lid (2 of 3)."
    # a twin without its base: the base is what is missing
    tw = replicas.Group(runs=[_ra("lid_k1e3") for _ in range(3)], name="lid_k1e3", convergence_of="default_1mm_lid")
    assert "default_1mm_lid, lid_k3e3 (or its base default_1mm_lid has none)" in set_status("stiffness", [tw], None)[0]
    assert set_status("smoke", [], None) != [] and set_status("no_such_set", [], None) == []


def _finish(run_dir):
    from dem_inputs.meta import meta_hash
    run_dir.mkdir(parents=True)
    meta = {"status": "done", "scene": {"name": run_dir.parent.name}}
    (run_dir / "meta.json").write_text(json.dumps(meta))
    (run_dir / "DONE").write_text(meta_hash(meta) + "\n")


def test_finished_runs_of_a_set_are_found_without_running_dem(tmp_path):
    from compare.commands.finished import expected_run_dir, finished_runs
    from dem_inputs.runner import plan_runs

    _, scenes = plan_runs("stiffness")
    by = {sc["name"]: expected_run_dir(sc, tmp_path, 1, "3.8.0") for sc in scenes}
    for name in ("default_1mm_lid_r1", "default_1mm_lid_r2", "lid_k1e3_r2"):
        _finish(by[name])
    _finish(by["lid_k3e3_r1"].with_name("lid_k3e3_r1-000000000000"))     # an older deck's run
    dirs, notes = finished_runs("stiffness", tmp_path, ranks=1, version="3.8.0")
    assert dirs == [by["default_1mm_lid_r1"], by["default_1mm_lid_r2"], by["lid_k1e3_r2"]]
    assert "default_1mm_lid: 2 of 3 replicas finished; used with that count" in notes
    assert f"lid_k1e4: not run yet (no finished replica of 3 under {tmp_path})" in notes
    assert notes[-1] == "finished under an older deck (another hash), not used: lid_k3e3_r1-000000000000"
    # the rank count joins the hash: runs made at 1 rank are not taken for 2
    assert finished_runs("stiffness", tmp_path, ranks=2, version="3.8.0")[0] == []
    # a twin whose base has no finished replica has nothing to be compared with: left out, and said so
    other = tmp_path / "other"
    _finish(expected_run_dir(next(sc for sc in scenes if sc["name"] == "lid_k1e3_r1"), other, 1, "3.8.0"))
    dirs, notes = finished_runs("stiffness", other, ranks=1, version="3.8.0")
    assert dirs == [] and "lid_k1e3: 1 finished replica(s) left out: its base default_1mm_lid has none yet" in notes


def test_the_finished_smoke_run_is_the_one_ensure_run_made(smoke_run):
    """The hash finished_runs computes is the runner's (real LIGGGHTS version, deck and rank count)."""
    from compare.commands.finished import finished_runs
    from tests.conftest import TEST_RUNS

    assert finished_runs("smoke", TEST_RUNS, ranks=1) == ([smoke_run], [])


def test_the_verdict_numbers_of_real_replicas_are_compared(smoke_replicas):
    """On the two smoke replicas (real LIGGGHTS, the real skill and m verdict objects): the skills, the m
    verdict's rows and parameters and the flip ratios are in the table; a twin equal to its base changes
    nothing."""
    import dataclasses

    from compare.pipeline import Timer, analyse_run
    from compare.runs.run import open_run

    (g,) = replicas.group_runs([analyse_run(open_run(p), 6, Timer(), {}) for p in smoke_replicas])
    g = replicas.m_verdict(replicas.skill(replicas.summarize(g), n_boot=50), n_boot=50)
    assert g.skill is not None and g.mverdict is not None
    twin = dataclasses.replace(g, name="smoke_twin", convergence_of="smoke")
    rows = {r["quantity"]: r for r in replicas.convergence(g, twin)}
    for q in ("skill vs frozen", "skill vs relax, lambda from the fabric", "m verdict: total: ln MSE_STZ / MSE_relax",
              "m verdict parameter a* (out of sample)", "lam", "steady omega / wall, ring 1"):
        assert q in rows and rows[q]["n_base"] == 2, q
    assert not any(r["changed"] for r in rows.values())
    assert rows["lam"]["twin_verdict"].startswith("smoke_twin (2 replicas): ")


def test_the_convergence_section_shows_status_table_and_twin_verdicts(tmp_path):
    from compare.report.sections_models import section_convergence
    from compare.report.text import Doc, ReportInputs

    rng = np.random.default_rng(3)
    base, twin = _group("x", rng, 0.3, 0.5, 1.0), _group("x_stiff", rng, 0.6, 1.0, 2.0, conv="x")
    tab = pd.DataFrame(replicas.convergence(base, twin))
    doc = Doc()
    section_convergence(doc, ReportInputs([base], {}, None, None, {}, tmp_path, tab, ["Set s is reported part-way."]))
    md = doc.markdown(tmp_path)
    assert md.index("Set s is reported part-way.") < md.index("| base | twin |") < md.index("x_stiff (5 replicas):")
    assert "| x | x_stiff |" in md and "skill vs frozen" in md
    # nothing to compare yet, but a set reported part-way: the section says what is missing
    doc = Doc()
    section_convergence(doc, ReportInputs([base], {}, None, None, {}, tmp_path, pd.DataFrame(), ["not run yet"]))
    assert "not run yet" in doc.markdown(tmp_path)
