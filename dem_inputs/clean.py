"""Free the disk a finished run takes: its dumps and restart files go, what the report needs stays.

A default replica's run directory is about 380 MB, most of it dumps. After ``clean_dumps`` the run keeps
meta.json, the logs, the torque series, scene and deck, and everything under ``analysis/`` (tables, checks,
fits); a ``DUMPS_REMOVED`` marker lists what went. Such a run cannot be re-analysed from its dumps: the runner
treats it as finished-but-emptied and runs it again when a stage asks for it (docs/contracts.md).
"""
from __future__ import annotations

import json
from pathlib import Path

from .meta import is_finished

MARKER = "DUMPS_REMOVED"
REMOVED_DIRS = ("dump", "restart")


def dumps_removed(run_dir: Path) -> bool:
    return (Path(run_dir) / MARKER).exists()


def clean_dumps(run_dir: Path) -> int:
    """Delete the dumps and restart files of one finished run; the bytes freed. An unfinished run is left
    alone (its dumps are what a resume continues from): ValueError naming it."""
    run_dir = Path(run_dir)
    if not is_finished(run_dir):
        raise ValueError(f"{run_dir}: not a finished run (no valid DONE); its dumps are kept")
    files = [p for d in REMOVED_DIRS for p in sorted((run_dir / d).rglob("*")) if p.is_file()]
    freed = sum(p.stat().st_size for p in files)
    record = {"files": [str(p.relative_to(run_dir)) for p in files], "bytes": freed}
    if dumps_removed(run_dir):
        old = json.loads((run_dir / MARKER).read_text())
        record = {"files": old["files"] + record["files"], "bytes": old["bytes"] + freed}
    # the marker first: a clean cut short leaves a run that is known to be incomplete
    (run_dir / MARKER).write_text(json.dumps(record, indent=1) + "\n")
    for p in files:
        p.unlink()
    return freed


def set_run_dirs(scene_names: list[str], runs_root: Path) -> list[Path]:
    """Every finished run directory of these scenes under runs_root (any input hash)."""
    out = []
    for name in scene_names:
        out += [p for p in sorted((Path(runs_root) / name).glob(f"{name}-*")) if p.is_dir() and is_finished(p)]
    return out
