"""Groups of replicas: intervals on the right scale, the stationarity verdict, convergence on ensemble means."""
import numpy as np
import pytest

from compare.study import replicas


def _ra(meta_extra=None, checks=None):
    """The parts of a RunAnalysis that these functions (and the Group's replica check) read."""
    from types import SimpleNamespace

    import pandas as pd
    meta = {"scene": {"name": "x_r1", "base": "x"}, "timestep": 1e-4, "grains": {"youngs_modulus": 7e5},
            "performance": {"loop_time_s": 10.0}, **(meta_extra or {})}
    return SimpleNamespace(meta=meta, checks=checks or {}, name="x_r1", label="x", d_mean=1e-3,
                           proto=SimpleNamespace(phases=[]), rings=pd.DataFrame({"ring": [0, 1]}))


def test_scale_parameters_get_a_multiplicative_interval_that_stays_positive():
    iv = replicas.interval_of("lam", [0.01, 0.04, 0.02])
    assert iv.lo > 0 and iv.lo < iv.mean < iv.hi and "on log" in iv.method
    assert iv.mean == pytest.approx(np.exp(np.mean(np.log([0.01, 0.04, 0.02]))))
    lin = replicas.interval_of("torque after reversal / steady", [0.2, 0.3, 0.25])
    assert lin.mean == pytest.approx(0.25) and lin.method == "student-t"


def _prep_checks(drift: float, seed: int, fail_within: bool = False) -> dict:
    """A replica's checks["stationarity"]: the within-run test of a synthetic preparation whose ring 0 drifts."""
    import pandas as pd

    from compare.stats.stationarity import stationarity
    rng = np.random.default_rng(seed)
    steps = np.arange(80) * 10 + 5
    t = steps / 800
    rings = pd.DataFrame({"step": np.tile(steps, 2), "ring": np.repeat([0, 1], 80),
                          "r_mid": np.repeat([0.02, 0.021], 80),
                          "omega": -np.concatenate([0.3 + drift * t, 0.1 + 0 * t]) - 0.003 * rng.normal(size=160)})
    table, verdict = stationarity(rings, None, 0, 800, -1.0)
    if fail_within:
        verdict = {**verdict, "stationary": False, "failing": [[1, "omega_over_wall"]]}
    return {"stationarity": {"verdict": verdict, "table": table.to_dict(orient="records")}}


def test_stationarity_of_a_group_is_the_test_over_replicas():
    g = replicas.Group(name="x", label="x", runs=[_ra(checks=_prep_checks(0.0, k)) for k in range(3)])
    st = replicas.stationarity(g)
    assert st["stationary"] is True and st["test"] == "replicas" and st["replica_failing"] == {}
    # one replica's within-run test flags a ring: kept as a diagnostic, the set's verdict stays with the replicas
    g = replicas.Group(name="x", label="x", runs=[*g.runs[:2], _ra(checks=_prep_checks(0.0, 2, fail_within=True))])
    st = replicas.stationarity(g)
    assert st["stationary"] is True and st["replica_failing"] == {"x_r1": [(1, "omega_over_wall")]}
    # ring 0 drifts in every replica: the set is not stationary, and says where
    g = replicas.Group(name="x", label="x", runs=[_ra(checks=_prep_checks(-0.2, k)) for k in range(3)])
    st = replicas.stationarity(g)
    assert st["stationary"] is False and st["failing"] == [(0, "omega_over_wall")]
    assert replicas.stationarity(replicas.Group(name="x", label="x", runs=[*g.runs, _ra()]))["stationary"] is None


def test_a_single_replica_falls_back_to_its_within_run_test():
    st = replicas.stationarity(replicas.Group(name="x", label="x", runs=[_ra(checks=_prep_checks(-0.2, 0))]))
    assert st["test"] == "within-run" and st["stationary"] is False and st["failing"] == [(0, "omega_over_wall")]


def test_convergence_says_changed_only_beyond_the_scatter():
    rng = np.random.default_rng(1)
    base = replicas.Group(name="x", label="x", runs=[_ra() for _ in range(5)],
                          numbers={"same": list(1 + 0.01 * rng.normal(size=5)),
                                   "moved": list(1 + 0.01 * rng.normal(size=5)),
                                   "grain-steps/s": list(1e6 + 1e3 * rng.normal(size=5))})
    twin = replicas.Group(name="x_dt2", label="x", runs=[_ra({"timestep": 5e-5}) for _ in range(5)], convergence_of="x",
                          numbers={"same": list(1 + 0.01 * rng.normal(size=5)),
                                   "moved": list(1.2 + 0.01 * rng.normal(size=5)),
                                   "grain-steps/s": list(2e6 + 1e3 * rng.normal(size=5))})
    rows = {r["quantity"]: r for r in replicas.convergence(base, twin)}
    assert set(rows) == {"same", "moved"}      # the run speed (doubled here) is a cost, not a convergence number
    assert rows["same"]["changed"] is False and rows["moved"]["changed"] is True
    assert rows["moved"]["lo"] < rows["moved"]["diff"] < rows["moved"]["hi"] and rows["moved"]["lo"] > 0
    assert rows["same"]["change"] == "dt 0.0001 -> 5e-05 s" and rows["same"]["cost_base_s"] == 50.0


def test_the_convergence_row_names_what_the_twin_changes():
    def group(name, conv=None, **meta):
        return replicas.Group(name=name, label="x", runs=[_ra(meta)], convergence_of=conv)
    base = group("x", drive={"wall_speed": 0.0025})
    fast = group("x_v2", "x", drive={"wall_speed": 0.005})
    assert replicas._what_changed(base, fast) == "wall speed 0.0025 -> 0.005 m/s"
    stiff = group("x_k", "x", drive={"wall_speed": 0.0025}, timestep=5e-5, grains={"youngs_modulus": 2.8e6})
    assert replicas._what_changed(base, stiff) == "dt 0.0001 -> 5e-05 s, E 7e+05 -> 2.8e+06 Pa"
    assert replicas._what_changed(base, base) == "dt 0.0001 -> 0.0001 s, E 7e+05 -> 7e+05 Pa"


def test_replicas_of_one_scene_are_grouped_and_repeated_indices_refused():
    def ra(name, base, k, conv=None):
        a = _ra()
        a.meta = {"scene": {"name": name, "base": base, "replica": k, "convergence_of_base": conv}}
        a.label, a.name = base, name
        return a
    groups = replicas.group_runs([ra("x_r2", "x", 2), ra("x_r1", "x", 1), ra("t_r1", "t", 1, "x")])
    assert [g.name for g in groups] == ["x", "t"] and [r.meta["scene"]["name"] for r in groups[0].runs] == \
        ["x_r1", "x_r2"]
    assert groups[1].convergence_of == "x"
    with pytest.raises(ValueError, match="repeat"):
        replicas.group_runs([ra("x_r1", "x", 1), ra("x_r1", "x", 1)])


def test_a_stiffness_ladder_is_compared_rung_by_rung_and_a_dt_twin_against_its_rung():
    def g(name, E, dt, conv=None):
        # the glued wall's grain count differs between replicas (random walls): not a change of material
        meta = {"timestep": dt, "rayleigh_time": 10 * dt * (1 if "dt2" not in name else 2),
                "grains": {"youngs_modulus": E, "poisson": 0.3, "n_inner_wall": 900 + len(name)}}
        return replicas.Group(name=name, label=name, runs=[_ra(meta) for _ in range(2)], convergence_of=conv)
    base = g("lid", 7e5, 2e-5)
    k1, k3, k10 = g("k1e3", 2.9e6, 1e-5, "lid"), g("k3e3", 1.5e7, 5e-6, "lid"), g("k1e4", 9e7, 2e-6, "lid")
    dt2 = g("k1e3_dt2", 2.9e6, 5e-6, "k1e3")
    pairs = [(a.name, b.name) for a, b in replicas.convergence_pairs([base, k10, k1, dt2, k3])]
    # declared pairs first (each twin against the scene it names), then the ladder's steps in E
    assert pairs[:4] == [("lid", "k1e4"), ("lid", "k1e3"), ("k1e3", "k1e3_dt2"), ("lid", "k3e3")]
    assert pairs[4:] == [("k1e3", "k3e3"), ("k3e3", "k1e4")]
    # a twin that changes the timestep fraction is not a rung; a twin of a scene not in the set is an error
    assert replicas._stiffness_only(k1, dt2) is False and replicas._stiffness_only(base, k3) is True
    with pytest.raises(ValueError, match="k3e3 is a convergence twin of 'lid', which is not in this set"):
        replicas.convergence_pairs([k3])
