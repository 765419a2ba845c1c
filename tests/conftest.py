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
    return build_report([smoke_run], "smoke", tmp / "report", bench_dir=tmp / "no-bench")

