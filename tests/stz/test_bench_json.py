"""make bench's stz.json carries the "laws" section the report's Fig. 5(a) reads (compare.report.figure_data.
scipy_best): without it the figure always says to run make bench (the section had been dropped from the bench)."""
import importlib.util
import json
from pathlib import Path

from compare.report import figure_data

_BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_stz.py"


def _bench_module():
    spec = importlib.util.spec_from_file_location("bench_stz_for_test", _BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _result(law, radii, t_default):
    err = lambda e: {"s_in": e, "u": e, "m": e, "max": e}  # noqa: E731
    scipy = [{"solver": "LSODA", "rtol": 1e-7, "grid": "Simpson 48", "nodes": 49, "time": 0.2, "err": err(2e-6)},
             {"solver": "LSODA", "rtol": 1e-8, "grid": "Lobatto 6 x1", "nodes": 41, "time": 0.3, "err": err(4e-7)}]
    return {"law": law, "radii": radii, "scipy": scipy,
            "default": {"time": t_default, "err": err(3e-7), "nodes": 70},
            "stz_on_scipy_grid": {"time": 0.03, "err": err(4e-7), "grid": "Lobatto 6 x1", "rtol": 1e-8, "nodes": 41}}


def test_laws_section_is_what_the_report_reads(tmp_path):
    bench = _bench_module()
    results = [_result("1/r", "7 radii", 0.005), _result("1/r", "23 radii", 0.012), _result("1/r2", "7 radii", 0.006)]
    laws = bench.laws_section(results)
    assert laws["1/r"]["radii"] == "23 radii" and laws["1/r2"]["radii"] == "7 radii"   # the case first
    (tmp_path / "stz.json").write_text(json.dumps({"results": results, "laws": laws}))
    front = figure_data.scipy_best(tmp_path)
    assert list(front["time_s"]) == [0.2, 0.3]                      # scipy's two points, the front
    ours = figure_data.scipy_best(tmp_path, ours=True)
    assert list(ours["time_s"]) == [0.012]                          # the default call dominates stz's other point
    assert "stz default" in ours["setting"][0]
