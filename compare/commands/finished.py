"""The finished runs of a scene set under a runs root, without running DEM (`pipeline --finished-only`).

A long study (the stiffness ladder: hours per rung) is reported part-way: each planned replica's run
directory is the one `dem_inputs.ensure_run` would use (same scene, ranks, LIGGGHTS version and deck, so the
same hash); it is taken when finished. A finished directory of the same replica under another hash (an older
deck) is not the scene as it is now and is only named.
"""
from __future__ import annotations

from pathlib import Path


def expected_run_dir(sc: dict, runs_root: Path, ranks: int | None, version: str) -> Path:
    """The run directory `dem_inputs.ensure_run(sc, runs_root, ranks)` uses (its ranks rule, its hash)."""
    from dem_inputs.runner import planned_run

    return planned_run(sc, runs_root, ranks, version)[4]


def _base_of(sc: dict) -> str:
    """The scene a planned run is a replica of (its own name when it is no replica)."""
    return (sc.get("replica") or {}).get("base") or sc["name"]


def _twin_of(sc: dict) -> str | None:
    """The scene a planned run is a convergence twin of (replica k of a twin points to replica k of it)."""
    return (sc.get("replica") or {}).get("convergence_of_base") or sc["scene"].get("convergence_of") or None


def finished_runs(name: str, runs_root, ranks: int | None = None, version: str | None = None
                  ) -> tuple[list[Path], list[str]]:
    """(finished run directories of set `name` in the set's order, lines saying what was left out and why).

    A twin (scene.convergence_of) whose base has no finished replica is left out too: it has nothing to be
    compared with. version: the LIGGGHTS version string (default: the installed binary's)."""
    from dem_inputs import is_finished
    from dem_inputs.runner import liggghts_version, plan_runs

    version = version or liggghts_version()
    _, scenes = plan_runs(name)
    found: dict[str, list[Path]] = {}
    stale: list[str] = []
    for sc in scenes:
        found.setdefault(_base_of(sc), [])
        want = expected_run_dir(sc, runs_root, ranks, version)
        if is_finished(want):
            found[_base_of(sc)].append(want)
        elif want.parent.is_dir():
            stale += [p.name for p in sorted(want.parent.glob(f"{sc['name']}-*"))
                      if p.is_dir() and p != want and is_finished(p)]
    notes = []
    conv = {_base_of(sc): _twin_of(sc) for sc in scenes}
    for scene, base in conv.items():
        if base and found[scene] and not found.get(base):
            notes.append(f"{scene}: {len(found[scene])} finished replica(s) left out: its base {base} has none yet")
            found[scene] = []
    planned = {s: sum(_base_of(sc) == s for sc in scenes) for s in found}
    for scene, dirs in found.items():
        if not dirs:
            notes.append(f"{scene}: not run yet (no finished replica of {planned[scene]} under {runs_root})")
        elif len(dirs) < planned[scene]:
            notes.append(f"{scene}: {len(dirs)} of {planned[scene]} replicas finished; used with that count")
    if stale:
        notes.append("finished under an older deck (another hash), not used: " + ", ".join(stale))
    return [p for dirs in found.values() for p in dirs], notes
