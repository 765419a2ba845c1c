"""The setup the README promises: LIGGGHTS and MPI on PATH, the packages importable."""
import shutil
import subprocess


def test_liggghts_and_mpirun_installed():
    assert shutil.which("liggghts"), "liggghts not on PATH: run `make setup`"
    assert shutil.which("mpirun"), "mpirun not on PATH: run `make setup`"
    out = subprocess.run(["liggghts", "-h"], capture_output=True, text=True, timeout=60).stdout
    assert "LIGGGHTS" in out and "3." in out


def test_compare_cli_rejects_unknown_command():
    from compare.__main__ import main

    assert main(["no-such-command"]) == 2


def _setup_with_stubs(tmp_path, extras: str) -> tuple[str, str]:
    """Run scripts/setup.sh with stub apt-get and a stub venv python that only log their arguments, on a PATH
    without /usr/sbin (so Slurm's daemons look absent): what would it install for these extras?"""
    import os
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    stubs, venv = tmp_path / "stubs", tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    stubs.mkdir()
    log = tmp_path / "calls.log"
    for path in (stubs / "apt-get", venv / "bin" / "python"):
        path.write_text(f'#!/bin/sh\necho "$(basename "$0") $*" >> {log}\n')
        path.chmod(0o755)
    env = dict(os.environ, PATH=f"{stubs}:/usr/bin:/bin")
    proc = subprocess.run(["bash", "scripts/setup.sh", "python3", str(venv), extras], cwd=repo, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return (log.read_text() if log.exists() else ""), proc.stdout


def test_make_dem_setup_installs_no_scheduler(tmp_path):
    import os

    calls, out = _setup_with_stubs(tmp_path, "")
    assert "pip install" in calls and "-e ." in calls and "[test" not in calls
    assert "slurm" not in calls and "apt-get" not in calls, calls
    if os.geteuid() == 0:   # as root the test extras bring Slurm, and say why before installing it
        calls_t, out_t = _setup_with_stubs(tmp_path / "t", "test")
        assert "slurm-wlm" in calls_t and "submission test" in out_t


def test_make_dem_calls_setup_without_test_extras():
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    out = subprocess.run(["make", "-n", "dem"], cwd=repo, capture_output=True, text=True, timeout=60).stdout
    setup = next(ln for ln in out.splitlines() if "scripts/setup.sh" in ln)
    assert setup.split()[-1] == '""' and "pytest" not in out
    out_t = subprocess.run(["make", "-n", "test"], cwd=repo, capture_output=True, text=True, timeout=60).stdout
    assert next(ln for ln in out_t.splitlines() if "scripts/setup.sh" in ln).split()[-1] == "test"
