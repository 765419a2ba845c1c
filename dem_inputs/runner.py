"""Run directories and the LIGGGHTS runner (docs/contracts.md: run directory, meta.json, DONE).

``ensure_run(scene)`` returns ``<runs>/<scene>/<scene>-<hash12>/`` with a finished run in it: a finished
run (DONE present and matching meta.json) is reused; a killed one resumes from its last complete restart
file (``dem_inputs.resume``); one that cannot (it failed by itself, no complete restart) is moved aside to
``<run>.unfinished-<n>`` and redone; nothing finished is ever written over. While LIGGGHTS runs, its
output is parsed live (``dem_inputs.log``) for progress (phase, steps, ETA) and failures (non-zero exit,
ERROR lines, lost atoms, too many timestep warnings); a failure raises :class:`RunError` with the log
tail and the run directory.
"""
from __future__ import annotations

import concurrent.futures
import fcntl
import json
import math
import os
import shlex
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

from .lid import LID_FILE, read_lid, servo_check
from .log import LogState, read_log
from .stops import STOPS_FILE, read_stops
from .meta import (
    RunError,
    atomic_write_text,
    is_finished,
    meta_hash,
)

from .clean import dumps_removed
from .run_meta import new_meta as _meta
from .run_meta import scene_text as _scene_text
from .processes import env as _env
from .processes import install_sigterm as _install_sigterm
from .processes import live as _live
from .processes import processes_in as _processes_in
from .processes import stop as _stop
from .processes import stop_live as _stop_live
from .deck import plan as make_plan
from .deck import render
from .resume import ResumeError, lid_engaged, lid_z_at, merge_parts, resume_deck, stop_reference
from .resume import last_complete as last_complete_restart
from .resume import prepare as prepare_resume
from .resume import prune as prune_restarts
from .scene import expand_replicas, load_scene, resolve, scene_hash, set_replicas

# --bind-to none: OpenMPI binds the ranks of every mpirun from core 0 on, so replicas launched side by side by
# separate mpiruns would all share core 0 (measured: three single-rank replicas on one of two cores, half the
# machine idle); unbound, the kernel spreads them. A cluster template (srun) does its own placement.
DEFAULT_LAUNCHER = "mpirun --bind-to none -np {ranks}"
DEFAULT_BINARY = "liggghts"
DECK_NAME = "in.couette"
RESUME_DECK_NAME = "in.resume"   # written when a killed run is resumed (dem_inputs.resume)
# Bump when what the runner writes into a run directory changes: it joins the hash, so old runs are not reused.
RUN_FORMAT = 3
_version_cache: dict[str, str] = {}


def find_binary(binary: str = DEFAULT_BINARY) -> str:
    path = shutil.which(binary)
    if path is None:
        raise RunError(f"LIGGGHTS binary {binary!r} not found on PATH. Install it with `make setup` (as root: "
                       "apt-get install -y --no-install-recommends liggghts) or pass the binary's name/path "
                       "(DEM_LIGGGHTS=/path/to/liggghts).")
    return path


def liggghts_version(binary: str = DEFAULT_BINARY) -> str:
    """Version string from the banner of ``liggghts`` (run once on an empty input)."""
    path = find_binary(binary)
    if path in _version_cache:
        return _version_cache[path]
    try:
        out = subprocess.run([path, "-echo", "none", "-log", "none"], input="", capture_output=True, text=True,
                             timeout=60, env=_env(), cwd="/tmp", check=False).stdout
    except (OSError, subprocess.TimeoutExpired) as e:
        raise RunError(f"cannot run {path} to read its version: {e}") from None
    st = LogState(source=path)
    st.feed(out)
    if st.version is None:
        raise RunError(f"{path} printed no LIGGGHTS version banner; is it LIGGGHTS?", tail=out[-2000:])
    _version_cache[path] = st.version
    return st.version


def run_dir_for(scene: dict, runs_root: Path, ranks: int, version: str, deck: str = "") -> tuple[Path, str]:
    # The deck text joins the hash (beyond docs/contracts.md): a change of the deck writer changes the
    # numbers, so it must not reuse runs made with the old deck.
    h = scene_hash(scene, ranks, f"{version}\nrun format {RUN_FORMAT}\n{deck}")
    return Path(runs_root) / scene["name"] / f"{scene['name']}-{h[:12]}", h


def _move_aside(run_dir: Path) -> Path:
    k = 1
    while (aside := run_dir.with_name(f"{run_dir.name}.unfinished-{k}")).exists():
        k += 1
    run_dir.rename(aside)
    return aside


def _tail(path: Path, n: int = 25) -> str:
    if not path.exists():
        return ""
    lines = path.read_text(errors="replace").splitlines()
    return "\n".join(lines[-n:])


def _write_json(path: Path, obj: dict) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def _format_progress(scene: str, prog: dict, total: int, t0: float, start_step: int = 0) -> str:
    """One progress line. The ETA extrapolates the steps this process has run (from ``start_step``, the
    restart a resumed run began at) over the time it took, not the steps since step 0."""
    done = prog["total_done"]
    el = time.monotonic() - t0
    ran = done - start_step
    eta = (total - done) * el / ran if ran > 0 else float("nan")
    eta_s = "   ?s" if math.isnan(eta) else f"{eta:5.0f}s"
    since = f", resumed at step {start_step}" if start_step else ""
    return (f"[{scene}] phase {prog['index']}/{prog['of']} {prog['phase'] or '-':<10} "
            f"step {done}/{total} ({100 * done / max(total, 1):5.1f} %{since}) ETA {eta_s}")


def planned_run(sc: dict, runs_root: str | Path, ranks: int | None, version: str):
    """(scene, ranks, plan, deck, run directory, hash) of a validated scene run at ``ranks`` (default: the
    scene's run.ranks) under ``runs_root``: the rank count joins the scene, and hence the hash, when it is not
    the scene's own. The one rule ensure_run and the finished-runs report use."""
    ranks = int(ranks or sc["run"]["ranks"])
    if ranks != sc["run"]["ranks"]:
        sc = json.loads(json.dumps(sc))
        sc["run"]["ranks"] = ranks
        if sc["run"]["processors"] and sc["run"]["processors"][0] * sc["run"]["processors"][1] != ranks:
            sc["run"]["processors"] = []
    p = make_plan(sc)
    deck = render(sc, p)
    run_dir, h = run_dir_for(sc, Path(runs_root), ranks, version, deck)
    return sc, ranks, p, deck, run_dir, h


def ensure_run(scene: str | dict, runs_root: str | Path = "runs", ranks: int | None = None,
               launcher: str | None = None, binary: str | None = None, set_name: str | None = None,
               progress=None, max_timestep_warnings: int | None = None) -> Path:
    """A finished run directory of ``scene`` (name, path or validated dict), running LIGGGHTS if needed.

    ranks: MPI ranks (default: the scene's run.ranks); launcher: template such as "mpirun -np {ranks}" or
    "srun -n {ranks}" (default $DEM_LAUNCHER or mpirun; "" runs liggghts directly); binary: the LIGGGHTS
    executable (default $DEM_LIGGGHTS or "liggghts"); progress: callable(str) for progress lines
    (default: print to stderr).
    """
    sc = load_scene(scene) if not isinstance(scene, dict) else scene
    _install_sigterm()
    binary = binary or os.environ.get("DEM_LIGGGHTS", DEFAULT_BINARY)
    launcher = launcher if launcher is not None else os.environ.get("DEM_LAUNCHER", DEFAULT_LAUNCHER)
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))
    exe = find_binary(binary)
    version = liggghts_version(binary)
    sc, ranks, p, deck, run_dir, h = planned_run(sc, runs_root, ranks, version)
    run_dir.parent.mkdir(parents=True, exist_ok=True)
    # One process per run directory: a second one (another pytest session, a second `make dem`) waits
    # here instead of mistaking a run in progress for an interrupted one.
    with open(run_dir.parent / f".{run_dir.name}.lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            say(f"[{sc['name']}] another process is running {run_dir}; waiting for it")
            fcntl.flock(lock, fcntl.LOCK_EX)
        return _ensure_locked(sc, scene, run_dir, h, p, deck, set_name, version, exe, launcher, ranks, say,
                              max_timestep_warnings)


def _ensure_locked(sc, scene, run_dir, h, p, deck, set_name, version, exe, launcher, ranks, say,
                   max_timestep_warnings) -> Path:
    if is_finished(run_dir) and dumps_removed(run_dir):
        aside = _move_aside(run_dir)
        say(f"[{sc['name']}] the dumps of {run_dir} were removed (clean-dumps); running it again "
            f"(its tables and logs are kept in {aside})")
    elif is_finished(run_dir):
        say(f"[{sc['name']}] reusing finished run {run_dir}")
        return run_dir
    if run_dir.exists():
        resumed = _resume(sc, run_dir, h, p, deck, exe, launcher, ranks, say, max_timestep_warnings)
        if resumed is not None:
            return resumed
        aside = _move_aside(run_dir)
        say(f"[{sc['name']}] unfinished run found (no valid DONE); moved aside to {aside}, running again")
    run_dir.mkdir(parents=True)
    (run_dir / "scene.toml").write_text(_scene_text(sc, scene))
    (run_dir / "scene.json").write_text(json.dumps(sc, indent=2, sort_keys=True) + "\n")
    (run_dir / DECK_NAME).write_text(deck)
    command = _command(launcher, ranks, exe, DECK_NAME)
    meta = _meta(sc, p, h, set_name, version, exe, command, ranks)
    _write_json(run_dir / "meta.json", meta)

    st = LogState(source=str(run_dir / "screen.txt"))
    return _launch(sc, run_dir, p, meta, command, launcher, st, max_timestep_warnings, say, "w")


def _launch(sc, run_dir: Path, p: dict, meta: dict, command: list[str], launcher: str, st: LogState,
            max_timestep_warnings: int | None, say, mode: str, start_step: int = 0) -> Path:
    """Run LIGGGHTS in run_dir, following its output into screen.txt (mode "w" new, "a" resumed from the
    restart at ``start_step``) and ``st``; raise RunError on a failure, else finish the run directory."""
    limit = sc["numerics"]["max_timestep_warnings"] if max_timestep_warnings is None else max_timestep_warnings
    t0 = time.monotonic()
    phase_t: dict[str, list[float]] = {}
    failure: str | None = None
    # A resumed run's state holds the killed run's log, which may have got further than the restart: no
    # progress until this process has announced its first phase.
    phases_before = len(st.phases) if start_step else -1
    if start_step:
        st.last_step = start_step
    # Line-buffered: a killed run's screen.txt holds its last step (resume reads it).
    with open(run_dir / "screen.txt", mode, buffering=1) as screen:
        try:
            # its own process group, so that a stop reaches every rank (see _stop)
            proc = subprocess.Popen(command, cwd=run_dir, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, errors="replace", bufsize=1, env=_env(), start_new_session=True)
        except OSError as e:
            raise RunError(f"cannot start {command[0]!r}: {e}. Check the launcher template {launcher!r}.",
                           run_dir) from None
        _live.add(proc)
        last_say = 0.0
        try:
            for line in proc.stdout:
                screen.write(line)
                before = st.current.name if st.current else None
                st.feed_line(line.rstrip("\n"))
                now = time.monotonic()
                cur = st.current
                if cur is not None and cur.name != before:
                    phase_t[cur.name] = [now, now]
                    if before in phase_t:
                        phase_t[before][1] = now
                    prune_restarts(run_dir)   # the previous phase's restart is complete now
                if cur is not None and cur.ended and cur.name in phase_t:
                    phase_t[cur.name][1] = now
                if st.errors and failure is None:
                    failure = f"LIGGGHTS reported an error: {st.errors[0][1]}"
                if st.lost_atoms and failure is None:
                    failure = f"atoms were lost (original {st.lost_atoms[0]}, now {st.lost_atoms[1]})"
                if len(st.timestep_warnings) > limit and failure is None:
                    failure = (f"{len(st.timestep_warnings)} timestep warnings (more than "
                               f"numerics.max_timestep_warnings = {limit}): {st.timestep_warnings[-1][1]}")
                if failure:
                    _stop(proc)
                    break
                if now - last_say > 5 and len(st.phases) > phases_before:
                    say(_format_progress(sc["name"], st.progress(), p["total_steps"], t0, start_step))
                    last_say = now
                    prune_restarts(run_dir)
        except KeyboardInterrupt:
            _stop(proc)
            raise RunError("interrupted; the run stays unfinished (no DONE) and resumes from its last restart "
                           "file when started again", run_dir) from None
        finally:
            _live.discard(proc)
        rc = proc.wait()
    tail = _tail(run_dir / "screen.txt")
    if failure:
        raise RunError(f"[{sc['name']}] run failed: {failure}", run_dir, tail)
    if rc != 0:
        raise RunError(f"[{sc['name']}] LIGGGHTS exited with status {rc}", run_dir, tail)
    if not st.protocol_done:
        raise RunError(f"[{sc['name']}] LIGGGHTS stopped before the end of the protocol "
                       f"(last phase {st.current.name if st.current else None})", run_dir, tail)
    wall = time.monotonic() - t0
    say(f"[{sc['name']}] finished in {wall:.1f} s")
    return _finish(run_dir, meta, p, st, phase_t, wall)


def _command(launcher: str, ranks: int, exe: str, deck: str, *extra: str) -> list[str]:
    """The launch command: stdbuf (without it LIGGGHTS' error messages can be lost when its output goes to a
    pipe, docs/liggghts.md), the launcher template for `ranks`, LIGGGHTS on `deck`."""
    prefix = shlex.split(launcher.format(ranks=ranks)) if launcher.strip() else []
    stdbuf = shutil.which("stdbuf")
    return ([stdbuf, "-o0", "-e0"] if stdbuf else []) + prefix + [exe, "-in", deck, *extra]


def _resume(sc, run_dir: Path, h: str, p: dict, deck: str, exe: str, launcher: str, ranks: int, say,
            max_timestep_warnings) -> Path | None:
    """Continue a killed run in run_dir from its last complete restart file (dem_inputs.resume); None when
    it cannot be resumed (another deck, no meta.json, a run that failed by itself, no complete restart)."""
    meta_path, screen_path = run_dir / "meta.json", run_dir / "screen.txt"
    try:
        meta = json.loads(meta_path.read_text())
        same = (meta.get("scene", {}).get("hash") == h and meta.get("status") == "running"
                and (run_dir / DECK_NAME).read_text() == deck)
    except (OSError, json.JSONDecodeError):
        return None
    if not same or not screen_path.exists():
        return None
    busy = _processes_in(run_dir)
    if busy:
        raise RunError(f"[{sc['name']}] processes {busy} still run in {run_dir} (a LIGGGHTS left over from the "
                       "killed run?); stop them before resuming", run_dir)
    old = read_log(screen_path)
    if old.errors or old.lost_atoms:
        return None                 # it failed by itself: a resume would fail again; redo it from step 0
    step = last_complete_restart(run_dir)
    if step is None:
        return None
    try:
        kept = prepare_resume(run_dir, p, step)
    except ResumeError as e:
        say(f"[{sc['name']}] cannot resume {run_dir}: {e}")
        return None                 # moved aside and redone from step 0
    try:
        z = lid_z_at(run_dir / LID_FILE, step) if lid_engaged(p, step) else None
    except (ResumeError, OSError) as e:
        say(f"[{sc['name']}] cannot resume {run_dir}: {e}")
        return None
    refs = None
    if stop_reference(p, step):
        rows = read_stops(run_dir / STOPS_FILE) if (run_dir / STOPS_FILE).exists() else []
        refs = {r["phase"]: r["ke_ref"] for r in rows if "ke_ref" in r}
    try:
        text = resume_deck(deck, p, step, z, refs)
    except ResumeError as e:
        say(f"[{sc['name']}] cannot resume {run_dir}: {e}")
        return None
    (run_dir / RESUME_DECK_NAME).write_text(text)
    command = _command(launcher, ranks, exe, RESUME_DECK_NAME, "-log", "none")
    meta.setdefault("resumed", []).append({"from_step": step, "last_logged_step": old.last_step,
                                           "command": command, "kept": kept})
    _write_json(meta_path, meta)
    say(f"[{sc['name']}] resuming {run_dir} from the restart at step {step} (log reached step {old.last_step})")
    with open(screen_path, "a") as fh:
        fh.write(f"\n# dem_inputs: resumed from the restart at step {step}\n")
    st = read_log(screen_path)
    st.source = str(screen_path)
    return _launch(sc, run_dir, p, meta, command, launcher, st, max_timestep_warnings, say, "a", step)


def _finish(run_dir: Path, meta: dict, p: dict, st: LogState, phase_t: dict, wall: float) -> Path:
    merge_parts(run_dir, p)             # dumps a resumed run wrote to .part files
    prune_restarts(run_dir)
    log = read_log(run_dir / "log.liggghts") if (run_dir / "log.liggghts").exists() else st
    by_name = {ph.name: ph for ph in st.phases}
    # A killed run's LIGGGHTS may have got further than its screen.txt shows (the runner died first): the
    # phases before the restart a resume started from are done even when their output was lost.
    resumed_from = max((r["from_step"] for r in meta.get("resumed", [])), default=-1)
    n_mobile = None
    for ph_meta in meta["phases"]:
        ph = by_name.get(ph_meta["name"])
        if (ph is None or not ph.ended) and ph_meta["step_end"] <= resumed_from:
            ph_meta["wall_time_s"], ph_meta["timing_s"] = None, {}
            continue
        if ph is None or not ph.ended:
            raise RunError(f"phase {ph_meta['name']} missing from the output", run_dir, _tail(run_dir / "screen.txt"))
        t = phase_t.get(ph.name)
        ph_meta["wall_time_s"] = ph.loop_time_s if ph.loop_time_s is not None else (t[1] - t[0] if t else None)
        ph_meta["timing_s"] = dict(ph.timing)         # LIGGGHTS' Pair/Neigh/Comm/Outpt/Other breakdown
        if ph.atoms is not None:
            n_mobile = ph.atoms - meta["grains"]["n_inner_wall"] - meta["grains"]["n_outer_wall"]
    loop = sum(ph["wall_time_s"] or 0 for ph in meta["phases"])
    meta["grains"]["n_mobile"] = n_mobile
    if log.processor_grid:
        meta["launch"]["processors"] = list(log.processor_grid)
    if "vtk" in meta["dumps"]:
        pattern = meta["dumps"]["vtk"]["files"][0]
        meta["dumps"]["vtk"]["pattern"] = pattern
        meta["dumps"]["vtk"]["files"] = sorted(str(f.relative_to(run_dir)) for f in run_dir.glob(pattern))
    meta["performance"] = {"wall_time_s": wall, "loop_time_s": loop,
                           "grain_steps_per_s": (n_mobile or 0) * p["total_steps"] / loop if loop else None,
                           "grain_steps_counts": "mobile grains x steps / sum of LIGGGHTS loop times"}
    # Only what LIGGGHTS' log says; the physical checks (overlap, inertial number, steady profile) are an
    # analysis stage (compare.checks) that writes analysis/checks.json.
    meta["checks"] = {"timestep_warnings": len(log.timestep_warnings), "warnings": len(log.warnings)}
    if p.get("stops"):
        # the deck quit with an ERROR if a stop was not at rest; each row with its measure and limit
        meta["stops"] = read_stops(run_dir / STOPS_FILE, p["stops"])
    if p.get("lid"):
        # A servo that did not hold the pressure: the run is marked failed (no DONE), not analysed.
        meta["servo"] = servo_check(read_lid(run_dir / LID_FILE), p["phases"], p["lid"], p["steps_per_d"])
        if meta["servo"]["failed"]:
            meta["status"] = "failed"
            _write_json(run_dir / "meta.json", meta)
            raise RunError(f"[{meta['scene']['name']}] the servo lid did not hold P = {p['lid']['pressure']:.4g} Pa: "
                           f"a lid force averaged over {p['lid']['window_d']:g} d of travel was "
                           f"{meta['servo']['worst_window_error']:.1%} off (confinement.servo_tolerance = "
                           f"{p['lid']['tolerance']:g}); tune confinement.kp / vel_max", run_dir)
    meta["status"] = "done"
    _write_json(run_dir / "meta.json", meta)
    (run_dir / "DONE").write_text(meta_hash(meta) + "\n")
    return run_dir


def plan_runs(name_or_set: str, replicas: int | None = None) -> tuple[str | None, list[dict]]:
    """(set name, validated scenes to run): each scene of the set, expanded into its replicas when the set
    (sets.toml `replicas = N`) or the caller asks for them. Seeds are checked for collisions between replicas."""
    set_name, names = resolve(name_or_set)
    count = replicas if replicas is not None else set_replicas(name_or_set)
    scenes = []
    for n in names:
        scenes.extend(expand_replicas(load_scene(n), count))
    return set_name, scenes


def ensure_runs(name_or_set: str, runs_root: str | Path = "runs", ranks: int | None = None,
                launcher: str | None = None, jobs: int | None = None, binary: str | None = None,
                progress=None, replicas: int | None = None, replica: int | None = None) -> list[Path]:
    """Finished run directories of every scene (and replica) of a set or of one scene, in the set's order.

    replicas: runs per scene differing only in their seeds (default: the set's `replicas`, else one plain run);
    replica: run only that replica (1-based), as a batch array task does.
    Runs go concurrently, one rank each by default: on 2 cores two 1-rank runs beat one 2-rank run after the
    other (-np 2 was slower than -np 1 under load, docs/liggghts.md). jobs defaults to
    min(#runs, 2 x cores / ranks): replicas cost the same, so 3 at once on 2 cores end together after 1.5 run
    times instead of in two rounds (2 run times); the benchmark (benchmarks/bench_dem.py, at_once_k) measures
    the throughput of k at once.
    """
    set_name, scenes = plan_runs(name_or_set, replicas)
    if replica is not None:      # one replica only (a batch array task): the same scene dict, so the same hash
        scenes = [sc for sc in scenes if (sc.get("replica") or {}).get("index") == replica]
        if not scenes:
            raise RunError(f"{name_or_set}: no replica {replica} (replicas = {replicas}); give --replicas N with "
                           "1 <= --replica <= N")
    if jobs is None:
        jobs = max(1, min(len(scenes), 2 * (os.cpu_count() or 1) // max(ranks or 1, 1)))
    lock = threading.Lock()
    say = progress or (lambda s: print(s, file=sys.stderr, flush=True))

    def one(sc: dict) -> Path:
        def locked(s):
            with lock:
                say(s)
        # A plain scene goes by name, so that its run directory keeps the scene file as scene.toml.
        return ensure_run(sc if sc.get("replica") else sc["name"], runs_root, ranks=ranks, launcher=launcher,
                          binary=binary, set_name=set_name, progress=locked)

    if jobs <= 1 or len(scenes) == 1:
        return [one(sc) for sc in scenes]
    _install_sigterm()
    ex = concurrent.futures.ThreadPoolExecutor(max_workers=jobs)
    try:
        futures = [ex.submit(one, sc) for sc in scenes]
        return [f.result() for f in futures]
    except BaseException:
        _stop_live()          # Ctrl-C / SIGTERM reach the main thread only: stop the other runs
        raise
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
