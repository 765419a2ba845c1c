"""The LIGGGHTS processes a runner starts: their environment, and stopping them and everything they started
(launcher, mpirun, every local rank) on a failure, SIGTERM or Ctrl-C, so that no LIGGGHTS keeps writing into a
run directory nobody watches (Linux /proc; elsewhere only the launcher's group is seen)."""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

live: set[subprocess.Popen] = set()       # LIGGGHTS launches in flight (stopped on SIGTERM / Ctrl-C)


def _descendants(pid: int) -> list[int]:
    """Every process below pid (Linux /proc; empty elsewhere): mpirun starts its ranks in their own process
    group, so a signal to the launcher's group does not reach them."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(c) for c in (task / "children").read_text().split()]
            except (OSError, ValueError):
                continue
            out += kids
            todo += kids
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return not Path(f"/proc/{pid}/stat").is_file() or ") Z " not in Path(f"/proc/{pid}/stat").read_text()


def stop(proc: subprocess.Popen, grace: float = 10.0) -> None:
    """Stop a launch and everything it started (launcher, mpirun, every local LIGGGHTS rank): SIGTERM to the
    launcher's group, then wait up to `grace` s for it and its ranks, then SIGKILL what is left. Returns when
    they are gone, so that no LIGGGHTS keeps writing into a run directory nobody watches."""
    kids = _descendants(proc.pid)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for target in ([proc.pid] if proc.poll() is None else []) + [k for k in kids if _alive(k)]:
            try:
                (os.killpg if target == proc.pid else os.kill)(target, sig)
            except (ProcessLookupError, PermissionError):
                pass
        deadline = time.monotonic() + (grace if sig == signal.SIGTERM else 5.0)
        while time.monotonic() < deadline and (proc.poll() is None or any(_alive(k) for k in kids)):
            time.sleep(0.05)
        if proc.poll() is not None and not any(_alive(k) for k in kids):
            break
    proc.wait()


def stop_live() -> None:
    for proc in list(live):
        stop(proc)


def _on_sigterm(signum, frame):
    # A killed runner must not leave LIGGGHTS running (mpirun does not always pass SIGTERM on in time).
    stop_live()
    raise KeyboardInterrupt


def install_sigterm() -> None:
    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
        signal.signal(signal.SIGTERM, _on_sigterm)


def env() -> dict:
    env = dict(os.environ)
    # OpenMPI refuses to run as root without these; harmless otherwise.
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def processes_in(run_dir: Path) -> list[int]:
    """Ids of processes whose working directory is run_dir (Linux /proc; elsewhere none are seen)."""
    out, target = [], os.path.realpath(run_dir)
    for d in Path("/proc").glob("[0-9]*"):
        try:
            if os.path.realpath(d / "cwd") == target and int(d.name) != os.getpid():
                out.append(int(d.name))
        except OSError:
            continue
    return out
