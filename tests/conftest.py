"""Shared fixtures. ``smoke_run``: the finished run directory of the smoke scene (real LIGGGHTS);
``smoke_analysis``: its whole ``compare.pipeline.analyse_run``, computed once per test session.

The run lives under ``runs/test/`` in the repository and is reused by later sessions (the runner reuses a
finished run with the same scene hash), so only the first session pays for LIGGGHTS (a few seconds).
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TEST_RUNS = REPO / "runs" / "test"

# The reports the tests build draw 200 bootstrap samples, not the 2000 of `make dem`: the tests check what the
# report holds and how it is wired; the intervals' coverage is tested on synthetic data (tests/compare/test_nulls.py,
# test_mverdict.py, test_decompose.py), where the truth is known.
REPORT_N_BOOT = 200

# Scheduling only, no test depends on it: `make test`'s workers (pytest-xdist, --dist loadgroup) take the tests
# in collection order after the groups, so a long test collected last keeps one worker busy while the other
# idles. So the longest go first (longest-processing-time first), in the order `pytest --durations=40`
# measured them (each 20-70 s on a quiet 2-core machine); a renamed or new test only loses its place.
LONGEST_FIRST = (
    "tests/compare/test_pipeline_smoke.py::test_report_over_real_replicas",
    "tests/compare/test_stationarity.py::test_false_alarms_on_slowly_wandering",
    "tests/compare/test_checks.py::test_checks_and_analysis_share",
    "tests/compare/test_fit_ngf.py::test_fit_ngf_command_on_a_synthetic_rings_csv",
    "tests/compare/test_mverdict.py::test_relax_and_decomposition_intervals",
    "tests/stz/test_extreme.py::test_m0_just_below_one",
    "tests/stz/test_integrator.py::test_integrator_matches_radau_oracle",
    "tests/stz/test_stress_law.py::test_default_solve_matches_an_independent_oracle",
    "tests/stz/test_integrator.py::test_cached_kernels_work_in_a_fresh_process",
    "tests/dem_inputs/test_lid_resume.py",
    "tests/dem_inputs/test_resume.py",
    "tests/dem_inputs/test_stops.py::test_a_skeleton_stop_at_rest_is_recorded_with_its_reference_and_resumes",
    "tests/compare/test_lid_cell_smoke.py",
    "tests/compare/test_pipeline_smoke.py::test_identical_replicas",
    "tests/dem_inputs/test_dem_cli.py",
    "tests/compare/test_fit_cli.py",
    "tests/compare/test_models.py::test_compare_group",
    "tests/dem_inputs/test_submit.py",
    "tests/compare/test_convergence_verdict.py::test_the_verdict_numbers_of_real_replicas",
)


def pytest_collection_modifyitems(config, items):
    """Put the LONGEST_FIRST tests first, in that order; the rest keep their order (a stable sort)."""
    def rank(item):
        return next((k for k, prefix in enumerate(LONGEST_FIRST) if item.nodeid.startswith(prefix)),
                    len(LONGEST_FIRST))
    items.sort(key=rank)


def liggghts_available() -> bool:
    return shutil.which("liggghts") is not None and shutil.which("mpirun") is not None


@pytest.fixture(scope="session")
def smoke_run() -> Path:
    """Path of the finished smoke run (runs it once if needed; fails if LIGGGHTS is missing)."""
    if not liggghts_available():
        pytest.fail("LIGGGHTS is not installed: run `make setup` (the smoke_run fixture needs `liggghts`)")
    from dem_inputs import ensure_run
    return ensure_run("smoke", TEST_RUNS, ranks=1, progress=lambda s: None)


@pytest.fixture(scope="session")
def smoke_replicas() -> list[Path]:
    """The smoke scene as 2 replicas (seeds differ only), real LIGGGHTS, cached under runs/test/."""
    if not liggghts_available():
        pytest.fail("LIGGGHTS is not installed: run `make setup` (the smoke_replicas fixture needs `liggghts`)")
    from dem_inputs import ensure_runs
    return ensure_runs("smoke", TEST_RUNS, ranks=1, replicas=2, progress=lambda s: None)


@pytest.fixture(scope="session")
def smoke_analysis(smoke_run):
    """``analyse_run`` of the smoke run (6 rings, default fit options), shared by every test that reads it:
    the tables and the fit are cached in the run directory, but the model curves and m tracking are not."""
    from compare.pipeline import Timer, analyse_run
    from compare.runs.run import open_run
    return analyse_run(open_run(smoke_run), 6, Timer(), {})


@pytest.fixture(scope="session")
def smoke_report(smoke_run, tmp_path_factory) -> Path:
    """report.md of the smoke run (``compare.pipeline.build_report``, no bench results), built once per test
    process: the tests that only read it share it (they carry ``xdist_group("smoke_report")`` so that
    ``make test``'s workers build it once, not once each)."""
    from compare.pipeline import build_report
    tmp = tmp_path_factory.mktemp("smoke_report")
    return build_report([smoke_run], "smoke", tmp / "report", bench_dir=tmp / "no-bench", n_boot=REPORT_N_BOOT)

