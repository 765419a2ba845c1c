"""Resuming a killed run from its last complete LIGGGHTS restart file.

The deck (``deck.restart_commands``, ``deck.run_commands``) writes ``restart/couette.<step>.restart`` at
every phase end and, with ``run.restart_every_d``, on multiples of that interval inside a phase; after each
file it touches ``<file>.done``. A restart is complete when its marker exists; one without (the kill came
while it was written) is passed over for the one before it.

Resuming a run directory at restart step R (:func:`prepare`):

- dumps are cut to what the uninterrupted run holds at R: particle and contact frames after R go, and the
  frame at R too when the resumed run writes it again (its first ``run`` writes a frame at R when R is a
  multiple of the phase's interval, exactly as the uninterrupted run's next phase would); torque rows after R
  go; VTK files after R go;
- the resumed run writes its dumps to ``<file>.part.<ext>`` (LIGGGHTS reopens binary dumps with "wb" whatever
  ``dump_modify append`` says), merged onto the cut files by :func:`merge_parts` (before a second resume and
  when the run finishes), so the finished files hold every frame once, in order;
- ``in.resume`` (:func:`resume_deck`) is the run's own deck from that point: ``read_restart`` instead of
  building the cell, no insertion, the same materials, walls, computes and fixes (the wall and pair contact
  histories come back from the file under the same fix IDs), the torque printed with ``append``, the log
  appended (``log log.liggghts append``), and the protocol from R on (the phase R falls in continues with
  its remaining ``run S upto`` pieces); with the servo lid on at R (a scene with ``run.restarts_with_lid``)
  gravity off and the lid declared again under its fix IDs (``lid.resume_lines``), lid.txt cut to R and
  appended.

What LIGGGHTS guarantees: a restart file holds positions, velocities, angular velocities and the per-atom
contact histories (pair and walls) in full double precision, so the state at R is exact. What differs
between a resumed and an uninterrupted run is what the first ``run`` after ``read_restart`` does at R (forces
recomputed, neighbour lists rebuilt, atoms re-sorted): the deck gives the uninterrupted run the same
``run`` boundary at every restart step. Measured on the smoke scene (1 rank): resumed from a phase-end
restart, bit-identical to the end; from a periodic one inside a shear phase, the frame at R the same values
and afterwards round-off (torque 1e-14 relative, growing about tenfold per 850 steps as in any dense
granular flow). Without that boundary the two differed by 4e-5 within 57 steps. The drive fix is declared anew
at R under a new ID, so nothing of the fix of another phase is restored into it; the rigid rotation goes on
from the positions at R at the same omega.
"""
from __future__ import annotations

import re
from pathlib import Path

from . import frames, lid, stops
from .deck import RESTART_DIR, restart_file
from .deck_sections import lid_phase_index
from .lid import read_lid

_RESTART = re.compile(r"^couette\.(\d+)\.restart$")
_RESTART_IN = re.compile(r"couette\.(\d+)\.restart")
PART = ".part"
# Commands that build the cell or set grain state: dropped from the deck before the protocol when resuming.
CELL_BUILDING = {"create_box", "create_atoms", "read_data", "delete_atoms", "lattice", "set", "displace_atoms",
                 "velocity", "label", "next", "jump"}


class ResumeError(RuntimeError):
    """A run directory that cannot be resumed as it is; the message says which file and why."""


# -- which restart -------------------------------------------------------------------------------------------

def restart_steps(run_dir: Path) -> list[int]:
    """Steps of the restart files present, ascending (complete or not)."""
    d = Path(run_dir) / RESTART_DIR
    if not d.is_dir():
        return []
    return sorted(int(m.group(1)) for f in d.iterdir() if (m := _RESTART.match(f.name)))


def is_complete(run_dir: Path, step: int) -> bool:
    """A restart is complete when its ``.done`` marker exists: the deck touches it only after
    ``write_restart`` has returned on every rank (a kill while the file was written leaves no marker)."""
    f = Path(run_dir) / restart_file(step)
    return f.is_file() and f.stat().st_size > 0 and Path(str(f) + ".done").exists()


def last_complete(run_dir: Path) -> int | None:
    """The newest complete restart step, or None."""
    for step in reversed(restart_steps(run_dir)):
        if is_complete(run_dir, step):
            return step
    return None


def prune(run_dir: Path, keep: int = 2) -> list[int]:
    """Delete all but the newest ``keep`` complete restarts (and incomplete ones older than those);
    a newer incomplete one (being written now) is left alone. Returns the steps deleted."""
    steps = restart_steps(run_dir)
    complete = [s for s in steps if is_complete(run_dir, s)]
    if len(complete) <= keep:
        return []
    oldest_kept = complete[-keep]
    gone = [s for s in steps if s < oldest_kept]
    for s in gone:
        for f in (Path(run_dir) / restart_file(s), Path(run_dir) / (restart_file(s) + ".done")):
            f.unlink(missing_ok=True)
    return gone


# -- where in the protocol ----------------------------------------------------------------------------------

def phase_of(p: dict, step: int) -> int:
    """0-based index of the phase the run continues in from ``step``: the phase with start <= step < end
    (a step at a phase end continues with the next phase)."""
    for i, ph in enumerate(p["phases"]):
        if ph["step_start"] <= step < ph["step_end"]:
            return i
    raise ResumeError(f"step {step} is not inside the protocol (0..{p['total_steps']}): nothing to resume")


def first_dumped(p: dict) -> int | None:
    """0-based index of the first phase with dumps (the deck declares them where the first shear begins)."""
    return next((i for i, ph in enumerate(p["phases"]) if ph["kind"] not in ("fill", "settle")), None)


def rewritten_at(p: dict, step: int, kind: str) -> bool:
    """Whether the resumed run writes a ``kind`` frame at ``step`` itself (its first run's setup does when
    the dump is declared and ``step`` is a multiple of the resumed phase's interval)."""
    i, f = phase_of(p, step), first_dumped(p)
    if f is None or i < f:
        return False
    every = p["phases"][i]["every"].get(kind, p["dumps"][kind]["every"])   # VTK keeps one interval throughout
    return step % every == 0


# -- cutting and merging the outputs -------------------------------------------------------------------------

def text_frames(path: Path) -> list[tuple[int, int]]:
    """(byte offset, step) of every frame of a LIGGGHTS text dump (``dem_inputs.frames.text_frames``)."""
    try:
        return frames.text_frames(path)
    except frames.FrameLayoutError as e:
        raise ResumeError(str(e)) from None


def binary_frames(path: Path) -> list[tuple[int, int]]:
    """(byte offset, step) of every complete frame of a LIGGGHTS binary custom dump (orthogonal box), a frame
    cut by the kill left out (``dem_inputs.frames.binary_frames``)."""
    try:
        return frames.binary_frames(path)
    except frames.FrameLayoutError as e:
        raise ResumeError(str(e)) from None


def _cut(path: Path, frames_: list[tuple[int, int]], keep_upto: int, keep_equal: bool) -> int:
    """Truncate ``path`` at the first frame after keep_upto (or at keep_upto when not keep_equal)."""
    return frames.cut(path, frames_, keep_upto, keep_equal)


def cut_torque(path: Path, step: int) -> int:
    """Keep the header and the complete rows up to ``step`` of the torque file; returns rows kept."""
    lines = Path(path).read_bytes().split(b"\n")
    if lines and lines[-1] != b"":
        lines = lines[:-1]          # a row cut by the kill
    kept = []
    for ln in lines:
        if not ln or ln.startswith(b"#"):
            kept.append(ln)
            continue
        try:
            s = int(ln.split()[0])
        except (ValueError, IndexError):
            raise ResumeError(f"{path}: row {ln[:60]!r} does not start with a step") from None
        if s <= step:
            kept.append(ln)
    text = b"\n".join(x for x in kept if x) + b"\n"
    Path(path).write_bytes(text)
    return sum(1 for x in kept if x and not x.startswith(b"#"))


def merge_parts(run_dir: Path, p: dict) -> list[str]:
    """Append every ``<dump>.part.<ext>`` (written by a resumed run) onto its dump and remove it."""
    merged = []
    for kind in ("particles", "contacts"):
        if kind not in p["dumps"]:
            continue
        main = Path(run_dir) / p["dumps"][kind]["files"][0]
        part = Path(part_name(str(main)))
        if not part.exists():
            continue
        frames = binary_frames(part) if p["dumps"][kind]["format"] == "custom_bin" else text_frames(part)
        if frames:
            end = _complete_end(part, p["dumps"][kind]["format"], frames)
            with open(main, "ab") as out, open(part, "rb") as src:
                out.write(src.read(end))
        part.unlink()
        merged.append(str(main.relative_to(run_dir)))
    return merged


def part_name(path: str) -> str:
    """``dump/particles.bin`` -> ``dump/particles.part.bin``: LIGGGHTS writes binary when the name ends in .bin."""
    head, dot, ext = path.rpartition(".")
    return f"{head}{PART}.{ext}" if dot and "/" not in ext else path + PART


def _complete_end(path: Path, fmt: str, frames_: list[tuple[int, int]]) -> int:
    """Byte length of the complete frames of a dump (a binary frame cut by a kill is dropped; text frames
    are cut again at the resume step before use, so the whole file counts)."""
    return frames.complete_end(path, fmt == "custom_bin", frames_)


def prepare(run_dir: Path, p: dict, step: int) -> dict:
    """Cut the run directory's outputs back to restart step ``step`` (see the module docstring).
    Returns what was kept: frames per dump and torque rows."""
    run_dir = Path(run_dir)
    merge_parts(run_dir, p)
    kept: dict[str, int] = {}
    for kind in ("particles", "contacts"):
        if kind not in p["dumps"]:
            continue
        f = run_dir / p["dumps"][kind]["files"][0]
        if not f.exists():
            continue
        frames = binary_frames(f) if p["dumps"][kind]["format"] == "custom_bin" else text_frames(f)
        if p["dumps"][kind]["format"] == "custom_bin" and frames:
            with open(f, "r+b") as fh:          # a frame cut by the kill goes first
                fh.truncate(_complete_end(f, "custom_bin", frames))
        kept[kind] = _cut(f, frames, step, keep_equal=not rewritten_at(p, step, kind))
    for kind in ("torque", "lid"):           # fix print tables: rows up to the restart step
        if kind in p["dumps"] and (f := run_dir / p["dumps"][kind]["files"][0]).exists():
            kept[kind] = cut_torque(f, step)
    if p.get("stops") and (f := run_dir / stops.STOPS_FILE).exists():
        kept["stops"] = stops.cut_stops(f, step)
    if "vtk" in p["dumps"]:
        again = rewritten_at(p, step, "vtk")
        for f in run_dir.glob(p["dumps"]["vtk"]["files"][0]):
            m = re.search(r"_(\d+)\.vtk$", f.name)
            if m and (int(m.group(1)) > step or (int(m.group(1)) == step and again)):
                f.unlink()
    return kept


# -- the resume deck -----------------------------------------------------------------------------------------

def lid_engaged(p: dict, step: int) -> bool:
    """Whether the servo lid is on at restart ``step`` (declared in an earlier phase, or earlier in this one)."""
    k = lid_phase_index(p)
    return k is not None and step > p["phases"][k - 1]["step_start"]


def lid_z_at(path: Path, step: int) -> float:
    """The lid's height in lid.txt's last row at or before ``step`` (a phase-end restart need not fall on
    its interval; LIGGGHTS restores the exact height from the restart anyway, lid.resume_lines)."""
    z = None
    for s, _t, _fz, zr in read_lid(path):
        if s <= step:
            z = zr
    if z is None:
        raise ResumeError(f"{path}: no row up to the restart step {step}: the lid's height there is unknown")
    return z


def stop_reference(p: dict, step: int) -> str | None:
    """The stop whose ``ke_fraction`` reference a deck resumed at ``step`` needs from stops.txt: the resumed phase
    is that stop (its reference was read at the end of the shear phase before, which the resumed deck skips)."""
    ph = p["phases"][phase_of(p, step)]
    return ph["name"] if (p.get("stops") or {}).get("ke_fraction") and ph["kind"] == "stop" else None


def resume_deck(deck: str, p: dict, step: int, lid_z: float | None = None,
                stop_refs: dict[str, float] | None = None) -> str:
    """The run's deck (``deck.render``) turned into one that continues from restart ``step`` (pure).
    With the lid on at ``step`` (:func:`lid_engaged`) it is declared again at ``lid_z`` (:func:`lid_z_at`);
    resumed in a stop with a ``ke_fraction`` rest test (:func:`stop_reference`), its reference comes from
    ``stop_refs`` (stops.txt's ``ref`` row, :func:`dem_inputs.stops.read_stops`)."""
    if lid_engaged(p, step) and lid_z is None:
        raise ResumeError(f"the servo lid is on at the restart step {step}: give its height there (lid_z)")
    need = stop_reference(p, step)
    if need and need not in (stop_refs or {}):
        raise ResumeError(f"{stops.STOPS_FILE} has no 'ref' row for stop {need}: its rest test's reference (the "
                          "kinetic energy at the end of the shear phase before it) is unknown")
    i = phase_of(p, step)
    ph = p["phases"][i]
    fd = first_dumped(p)
    lines = deck.splitlines()
    out: list[str] = ["log             log.liggghts append   # the resumed run's log follows the killed one"]
    mark = f"# Phase {i + 1}/{len(p['phases'])} '{ph['name']}'"
    try:
        start = next(k for k, ln in enumerate(lines) if ln.startswith(mark))
        proto = next(k for k, ln in enumerate(lines) if ln == "# Protocol")
    except StopIteration:
        raise ResumeError(f"the deck has no '{mark}' block or Protocol section: not written by "
                          "dem_inputs.deck") from None
    for ln in lines[:proto]:
        w = ln.split()
        if not w or w[0].startswith("#"):
            out.append(ln)
            continue
        if w[0] == "region" and len(w) > 1 and w[1] == "box":
            out.append(f"read_restart    {restart_file(step)}")
            continue
        # The cell is in the restart file: nothing that builds it, places or moves grains, or inserts grains
        # runs again (loops over glued grains included).
        if w[0] in CELL_BUILDING or (w[0] == "variable" and len(w) > 2 and w[2] == "loop") or \
                (w[0] == "fix" and len(w) > 3 and w[3].startswith("insert/")) or w[:2] == ["echo", "none"] or \
                w[:2] == ["echo", "log"]:
            continue
        if w[0] == "fix" and w[1] == "torque_out":
            ln = re.sub(r" file (\S+) ", r" append \1 ", ln)
            ln = re.sub(r' title ".*"$', " title none", ln)
        out.append(ln)
    # Protocol: the drive at rest and the periodic restarts, then the resumed phase and the ones after it.
    phase1 = next(k for k in range(proto, len(lines)) if lines[k].startswith("# Phase 1/"))
    out.extend(_rename_drive(ln) for ln in lines[proto:phase1]
               if ln.startswith(("#-", "# Protocol", "restart ", "fix             drive ", "variable ")))
    if need:   # the reference as a number: the shear phase that measured it is not run again
        out += stops.reference_restore_lines(p, need, stop_refs[need])
    skip: set[int] = set()
    if lid_engaged(p, step):
        out += lid.resume_lines(p, lid_z)
        skip = _engage_block(lines, p, start)     # the lid phase's own declaration, when it is copied below
    mid = step > ph["step_start"]
    declared = fd is not None and (i > fd or (i == fd and mid))    # dumps exist already: write .part files
    dump_defs = []
    if declared:
        k0 = next(k for k, ln in enumerate(lines) if ln.startswith(f"# Phase {fd + 1}/"))
        k1 = next(k for k in range(k0, len(lines)) if lines[k].startswith("run "))
        dump_defs = [_to_part(ln) for ln in lines[k0:k1] if ln.startswith("dump ")]
    done_upto = step if mid else -1       # pieces of the resumed phase up to the restart are done
    for k, ln in enumerate(lines[start:], start):
        if k in skip:
            continue
        if declared and ln.startswith(("dump ", "shell           mkdir dump", "# Outputs from here on")):
            continue
        w = ln.split()
        if w and w[0] == "run" and w[-1] == "upto" and int(w[1]) <= done_upto:
            continue
        if w and w[0] in ("write_restart", "shell") and (m := _RESTART_IN.search(ln)) and \
                int(m.group(1)) <= done_upto:
            continue
        out.append(_rename_drive(ln))
        if dump_defs and ln.startswith("print") and "PHASE_BEGIN" in ln:
            out.append("# Dumps declared anew, written to .part files that dem_inputs.resume merges afterwards")
            out.extend(dump_defs)
            dump_defs = []
    return "\n".join(out) + "\n"


def _engage_block(lines: list[str], p: dict, start: int) -> set[int]:
    """Indices of the lid's declaration (lid.engage_lines) from ``start`` on: empty when it lies before."""
    block = lid.engage_lines(p)
    for k in range(start, len(lines) - len(block) + 1):
        if lines[k:k + len(block)] == block:
            return set(range(k, k + len(block)))
    if any(ln.startswith("fix             lid ") for ln in lines[start:]):
        raise ResumeError("the deck declares the lid otherwise than dem_inputs.lid writes it: cannot resume it")
    return set()


def _to_part(line: str) -> str:
    """A particle/contact dump line writing to ``<file>.part.<ext>`` (VTK writes one file per frame: unchanged)."""
    w = line.split()
    if w[1] not in ("particles", "contacts"):
        return line
    w[5] = part_name(w[5])
    return "dump            " + " ".join(w[1:])


def _rename_drive(line: str) -> str:
    # A new ID: the restart file holds the drive fix of the phase it was written in; under the old ID
    # LIGGGHTS would restore that fix's origin time into the next phase's drive.
    return re.sub(r"^(un)?fix(\s+)drive\b", lambda m: f"{m.group(1) or ''}fix{m.group(2)}drive_r", line)
