"""The run directory's metadata, ``meta.json`` (docs/contracts.md): one typed definition for both sides.

The runner writes it (:func:`phase_entry` for each phase, :data:`SCHEMA`); the analysis reads it with
:func:`read_meta`, which checks what it relies on and returns :class:`Phase` and :class:`DumpSpec` records.
:class:`RunError` is the one error for a run directory that cannot be made, finished or read.
"""
from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

SCHEMA = 1
META_NAME = "meta.json"
DONE_NAME = "DONE"
# Atom types the decks use (meta.json "types"); the analysis reads them from there, never hard-codes them.
TYPE_MOBILE, TYPE_INNER_WALL, TYPE_OUTER_WALL = 1, 2, 3


class RunError(RuntimeError):
    """A run directory that cannot be made, finished or read; the message says why, where, and what to do
    (with the tail of LIGGGHTS' output when a run failed)."""

    def __init__(self, message: str, run_dir: Path | None = None, tail: str = ""):
        self.run_dir, self.tail = run_dir, tail
        text = message
        if run_dir is not None:
            text += f"\n  run directory: {run_dir}"
        if tail:
            text += "\n  last lines of the output:\n" + "\n".join("    | " + ln for ln in tail.splitlines())
        super().__init__(text)


@dataclass(frozen=True)
class Phase:
    """One protocol phase: steps [step_start, step_end], signed cumulative wall rotation at both ends (rad)."""

    name: str
    kind: str                    # fill | settle | shear | stop
    drive: int                   # -1, 0, +1
    step_start: int
    step_end: int
    theta_start: float
    theta_end: float
    wall_travel_d: float | None = None
    wall_time_s: float | None = None

    @classmethod
    def from_dict(cls, d: dict) -> Phase:
        return cls(str(d["name"]), str(d["kind"]), int(d["drive"]), int(d["step_start"]), int(d["step_end"]),
                   float(d["theta_start"]), float(d["theta_end"]), d.get("wall_travel_d"), d.get("wall_time_s"))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DumpSpec:
    """One entry of meta.json's "dumps": files are absolute paths in the order given."""

    name: str
    format: str
    files: tuple[Path, ...]
    every: int | None
    columns: tuple[str, ...] | None
    keywords: tuple[str, ...] | None = None


def phase_entry(name: str, kind: str, drive: int, step_start: int, step_end: int, theta_start: float,
                theta_end: float, wall_travel_d: float, **extra) -> dict:
    """A phase as the runner writes it (wall_time_s is filled in when the run ends)."""
    return {**Phase(name, kind, drive, step_start, step_end, theta_start, theta_end, wall_travel_d).to_dict(),
            **extra}


def atomic_write(path, write: Callable[[Path], None]) -> Path:
    """Write through a temporary sibling, then rename: a reader (or a crash) sees the old file or the whole new
    one, never half of it. The temporary name keeps the suffix (np.savez would otherwise append one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.stem}.tmp{path.suffix}")
    write(tmp)
    os.replace(tmp, path)
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write(path, lambda t: t.write_text(text))


def liggghts_time_s(meta: dict) -> float | None:
    """A run's LIGGGHTS loop time summed over every sitting (``performance.loop_time_s``; a meta.json written
    before it was recorded has only the last sitting's ``wall_time_s``)."""
    perf = meta.get("performance", {})
    return perf.get("loop_time_s") or perf.get("wall_time_s")


def meta_hash(meta: dict) -> str:
    """What DONE holds: the SHA-256 of the final meta.json's canonical JSON."""
    return hashlib.sha256(json.dumps(meta, sort_keys=True).encode()).hexdigest()


def is_finished(run_dir: Path) -> bool:
    """DONE present and naming the hash of meta.json as it is now (contracts: DONE is written last)."""
    done, meta = Path(run_dir) / DONE_NAME, Path(run_dir) / META_NAME
    if not (done.exists() and meta.exists()):
        return False
    try:
        m = json.loads(meta.read_text())
    except json.JSONDecodeError:
        return False
    return done.read_text().strip() == meta_hash(m) and m.get("status") == "done"


def read_meta(path, allow_unfinished: bool = False) -> tuple[dict, list[Phase], dict[str, DumpSpec]]:
    """``<run>/meta.json`` as (raw dict, phases, dumps); refuses a run without DONE unless allow_unfinished."""
    path = Path(path)
    meta_path = path / META_NAME
    if not meta_path.is_file():
        raise RunError(f"{path}: no {META_NAME}, not a run directory (docs/contracts.md)")
    if not (path / DONE_NAME).is_file() and not allow_unfinished:
        raise RunError(f"{path}: unfinished run (no DONE marker); wait for it to finish, rerun it with "
                       "`make dem`, or pass allow_unfinished=True (--allow-unfinished) to read what is there")
    try:
        meta = json.loads(meta_path.read_text())
    except json.JSONDecodeError as e:
        raise RunError(f"{meta_path}: line {e.lineno}: not valid JSON ({e.msg})") from None
    if meta.get("schema") != SCHEMA:
        raise RunError(f"{meta_path}: schema {meta.get('schema')!r}, this reader knows schema {SCHEMA}")
    if meta.get("status") != "done" and not allow_unfinished:
        raise RunError(f"{meta_path}: status {meta.get('status')!r} though DONE exists; the run did not end "
                       "cleanly, rerun it")
    try:
        phases = [Phase.from_dict(p) for p in meta.get("phases", [])]
    except (KeyError, TypeError, ValueError) as e:
        raise RunError(f"{meta_path}: a phase lacks a field or has a bad value ({e})") from None
    dumps = {}
    for name, d in meta.get("dumps", {}).items():
        files = tuple((path / f) for f in d.get("files", []))
        missing = [str(f) for f in files if not f.is_file()]
        if missing and name != "vtk":
            raise RunError(f"{meta_path}: dumps.{name} lists files that do not exist: {missing[:3]}")
        dumps[name] = DumpSpec(name, d.get("format"), files, d.get("every"),
                               tuple(d["columns"]) if d.get("columns") else None,
                               tuple(d["keywords"]) if d.get("keywords") else None)
    return meta, phases, dumps
