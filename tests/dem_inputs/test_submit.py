"""dem_inputs.submit: the Slurm batch script (pure), and the smoke set with 2 replicas through a real
one-node Slurm (Debian's slurm-wlm + munge, started here by the test as root on private ports)."""
from __future__ import annotations

import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest

from dem_inputs.__main__ import main
from dem_inputs.submit import SubmitError, slurm_script, submit, tasks

REPO = Path(__file__).resolve().parents[2]


def test_tasks_cover_scenes_times_replicas():
    assert tasks("smoke") == [("smoke", None)]
    assert tasks("smoke", 3) == [("smoke", 1), ("smoke", 2), ("smoke", 3)]
    assert [s for s, _ in tasks("large", 2)] == ["large_1mm", "large_1mm", "large_2mm", "large_2mm"]
    with pytest.raises(SubmitError, match="--replicas 0"):
        tasks("smoke", 0)


def test_script_is_a_job_array_calling_the_runner(tmp_path):
    text = slurm_script("large", str(tmp_path), replicas=2, partition="compute", time="12:00:00", nodes=2,
                        ntasks_per_node=32, python="/venv/bin/python", repo="/repo")
    lines = text.splitlines()
    assert lines[0] == "#!/bin/bash"
    for want in ["#SBATCH --array=0-3", "#SBATCH --nodes=2", "#SBATCH --ntasks-per-node=32",
                 "#SBATCH --time=12:00:00", "#SBATCH --partition=compute", "#SBATCH --job-name=dem-large",
                 f"#SBATCH --output={tmp_path.resolve()}/slurm/%x-%A_%a.out", "cd /repo",
                 "SCENES=(large_1mm large_1mm large_2mm large_2mm)", "REPLICAS=(1 2 1 2)"]:
        assert want in lines, want
    run = lines[-1]
    assert run.startswith("exec /venv/bin/python -m dem_inputs run \"$scene\" --runs ") and "--ranks 64" in run
    assert "--launcher 'srun -n {ranks}'" in run and run.endswith('"${replica[@]}"')
    assert '    replica=(--replicas 2 --replica "$DEM_REPLICA")' in lines
    # every #SBATCH line comes before the first command (sbatch stops reading options there)
    first_cmd = next(i for i, ln in enumerate(lines) if ln and not ln.startswith("#"))
    assert all(i < first_cmd for i, ln in enumerate(lines) if ln.startswith("#SBATCH"))


@pytest.mark.parametrize("kw, msg", [({"time": "90"}, "--time '90'"), ({"nodes": 0}, "--nodes 0"),
                                     ({"partition": "a b"}, "--partition 'a b'"),
                                     ({"launcher": "srun"}, "must contain {ranks}")])
def test_bad_options_are_named(kw, msg, tmp_path):
    with pytest.raises(SubmitError, match=msg.replace("{", r"\{").replace("}", r"\}")):
        slurm_script("smoke", str(tmp_path), **kw)


def test_cli_dry_run_prints_and_unknown_set_fails(tmp_path, capsys):
    assert main(["submit", "smoke", "--scheduler", "slurm", "--replicas", "2", "--runs", str(tmp_path),
                 "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "#SBATCH --array=0-1" in out and not (tmp_path / "slurm").exists()     # nothing written
    assert main(["submit", "no_such_set", "--scheduler", "slurm", "--dry-run"]) == 2
    assert "neither a scene set" in capsys.readouterr().err


def test_missing_sbatch_is_a_clear_error(tmp_path):
    with pytest.raises(SubmitError, match="'sbatch-nowhere' not found on PATH.*--dry-run"):
        submit("smoke", str(tmp_path), sbatch="sbatch-nowhere")
    assert (tmp_path / "slurm" / "smoke.sbatch").is_file()


# -- a real one-node Slurm ------------------------------------------------------------------------------------

def _slurm_missing() -> str | None:
    if os.geteuid() != 0:
        return "starting slurmctld/slurmd/munged for the test needs root"
    for exe in ("sbatch", "slurmctld", "slurmd", "munged", "squeue"):
        if shutil.which(exe) is None:
            return f"{exe} not installed (make setup installs slurm-wlm, munge, libpmix-dev as root)"
    return None


@pytest.fixture(scope="module")
def slurm():
    """A private one-node Slurm cluster: its own munge socket, config, state and ports; stopped at the end."""
    if _slurm_missing():
        pytest.fail(f"CI: {_slurm_missing()}")
    # munged wants every directory on its socket's path world-executable: pytest's tmp dirs are 0700
    d = Path(tempfile.mkdtemp(prefix="dem-slurm-", dir="/tmp"))
    d.chmod(0o755)
    for sub in ("state", "spool", "log"):
        (d / sub).mkdir()
    host = socket.gethostname().split(".")[0]
    base = 20000 + os.getpid() % 20000
    (d / "munge.key").write_bytes(os.urandom(1024))
    (d / "munge.key").chmod(0o600)
    conf = d / "slurm.conf"
    conf.write_text(f"""ClusterName=demtest
SlurmctldHost={host}
SlurmUser=root
SlurmctldPort={base}
SlurmdPort={base + 1}
AuthType=auth/munge
AuthInfo=socket={d}/munge.socket
CredType=cred/munge
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/log/slurmctld.log
SlurmdLogFile={d}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
NodeName={host} CPUs={os.cpu_count()} State=UNKNOWN
PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP OverSubscribe=FORCE:4
""")
    env = dict(os.environ, SLURM_CONF=str(conf))
    subprocess.run(["munged", f"--socket={d}/munge.socket", f"--key-file={d}/munge.key",
                    f"--pid-file={d}/munged.pid", f"--log-file={d}/log/munged.log", f"--seed-file={d}/munge.seed"],
                   check=True)
    subprocess.run(["slurmctld", "-f", str(conf)], check=True, env=env)
    subprocess.run(["slurmd", "-f", str(conf)], check=True, env=env)
    try:
        for _ in range(100):
            out = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True, env=env).stdout
            if out.strip() == "idle":
                break
            time.sleep(0.2)
        else:
            pytest.fail(f"the test's Slurm node never came up (sinfo: {out!r}); see {d}/log")
        yield env
    finally:
        for name in ("slurmd", "slurmctld", "munged"):
            pid_file = d / f"{name}.pid"
            if pid_file.exists():
                try:
                    os.kill(int(pid_file.read_text().split()[0]), 15)
                except (ProcessLookupError, ValueError):
                    pass
        time.sleep(0.5)
        shutil.rmtree(d, ignore_errors=True)


# Skipped only off CI, where Slurm (a system package that needs root) may be missing and the reason names it;
# in CI `make setup` installs it, and a missing Slurm fails in the fixture instead.
@pytest.mark.skipif(_slurm_missing() is not None and not os.environ.get("CI"), reason=str(_slurm_missing()))
def test_smoke_with_two_replicas_through_a_real_slurm(slurm, tmp_path, monkeypatch):
    from dem_inputs.runner import is_finished
    for k, v in slurm.items():
        monkeypatch.setenv(k, v)
    # Debian's OpenMPI starts under srun through PMIx (libpmix-dev provides the library Slurm loads)
    answer = submit("smoke", str(tmp_path), replicas=2, time="00:10:00", launcher="srun --mpi=pmix -n {ranks}")
    assert answer.startswith("Submitted batch job "), answer
    job = answer.split()[-1]
    test_only = subprocess.run(["sbatch", "--test-only", str(tmp_path / "slurm" / "smoke.sbatch")],
                               capture_output=True, text=True, env=slurm)
    assert "to start at" in test_only.stderr, test_only.stderr           # what sbatch checks, without running
    for _ in range(600):
        q = subprocess.run(["squeue", "-h", "-j", job], capture_output=True, text=True, env=slurm).stdout
        if not q.strip():
            break
        time.sleep(0.5)
    else:
        pytest.fail(f"job {job} still queued/running after 5 min: {q}")
    outs = sorted((tmp_path / "slurm").glob(f"dem-smoke-{job}_*.out"))
    assert len(outs) == 2
    dirs = {o.read_text().strip().splitlines()[-1] for o in outs}
    # each task runs its own replica (--replicas 2 --replica k): two run directories, smoke_r1 and smoke_r2,
    # the same ones `make dem` on the login node finds (same scene dicts, same hashes)
    assert {Path(d).parent.name for d in dirs} == {"smoke_r1", "smoke_r2"}, [o.read_text()[-500:] for o in outs]
    for d in dirs:
        assert is_finished(Path(d)), [o.read_text()[-1500:] for o in outs]
    from dem_inputs import ensure_runs
    again = ensure_runs("smoke", str(tmp_path), ranks=1, replicas=2, progress=lambda s: None)
    assert {str(p) for p in again} == dirs
