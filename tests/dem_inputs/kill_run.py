"""A node failure in the middle of a run, for the resume tests: start a runner script in its own process group,
wait until the LIGGGHTS log is past a step, then SIGKILL the runner and everything working in the run directory
at once (mpirun puts LIGGGHTS in a group of its own)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from dem_inputs.log import read_log


def _cwd(d: Path) -> str | None:
    try:
        return os.path.realpath(d / "cwd")
    except OSError:
        return None


def _working_in(run_dir: Path) -> list[int]:
    here = str(run_dir.resolve())
    return [int(d.name) for d in Path("/proc").glob("[0-9]*") if _cwd(d) == here]


def kill_between(code: str, root: Path, scene: str, lo: int, hi: int) -> int:
    """Run ``python -c code root``, kill it once ``root/scene/*/screen.txt`` is at a step >= lo; return that step
    (asserted < hi: a machine too fast for the poll would kill past the window)."""
    proc = subprocess.Popen([sys.executable, "-c", code, str(root)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    last = None
    try:
        while proc.poll() is None:
            time.sleep(0.02)
            screens = list(root.glob(f"{scene}/*/screen.txt"))
            if screens and (last := read_log(screens[0]).last_step) is not None and last >= lo:
                break
        assert proc.poll() is None, f"the run ended before step {lo}: {proc.stderr.read()[-2000:]}"
        run_dir = screens[0].parent
        victims = _working_in(run_dir)
        os.killpg(proc.pid, signal.SIGKILL)
        for pid in victims:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    finally:
        proc.wait()
    for _ in range(100):
        if not _working_in(run_dir):
            break
        time.sleep(0.1)
    assert last < hi, f"killed at step {last}, past step {hi}: the machine was too fast for the poll"
    return last
