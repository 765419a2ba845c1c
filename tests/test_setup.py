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
