"""Scene files: load, validate, fill defaults, hash.

A scene (``dem_inputs/scenes/<name>.toml``) is one Couette cell, one grain size, one protocol. Loading
checks every key against ``SCHEMA``: unknown keys, missing required keys and impossible values raise
:class:`SceneError` naming the file and the key. The canonical scene is a plain dict with every default
filled in; its hash (with the rank count and the LIGGGHTS version) names the run directory.
"""
from __future__ import annotations

import copy
import hashlib
import json
import tomllib
from pathlib import Path

from .contacts_pos import check_contacts_pos
from .scene_options import OPTIONAL_CHECKS, OPTIONAL_KEYS, OPTIONAL_SCHEMA

SCENES_DIR = Path(__file__).resolve().parent / "scenes"
REQUIRED = object()
INSERT_FRACTION = 0.3  # packing fraction of the loose insertion (insert/pack succeeds well below 0.4)
WALL_MODELS = ("glued_grains", "random_glued_grains")
BOTTOMS = ("plate",)
# Replica k uses, for each seed, the ((k - 1) * SEED_STRIDE)-th prime after the scene's seed: the stride is
# larger than the template seeds one scene takes after seeds.templates (n_sizes <= 20), so replicas never share
# a seed (checked by check_replica_seeds).
SEED_STRIDE = 32


class SceneError(ValueError):
    """A scene file that cannot be used; the message names the file and the key."""


def _pos(v):
    return v > 0


def _nonneg(v):
    return v >= 0


def _frac(v):
    return 0 <= v < 1


def _is_prime(n: int) -> bool:
    """Deterministic Miller-Rabin (exact for n < 3.3e24; seeds are far below)."""
    if n < 2:
        return False
    small = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37)
    if n in small:
        return True
    if any(n % p == 0 for p in small):
        return False
    d, r = n - 1, 0
    while d % 2 == 0:
        d, r = d // 2, r + 1
    for a in small:
        x = pow(a, d, n)
        if x in (1, n - 1):
            continue
        for _ in range(r - 1):
            x = x * x % n
            if x == n - 1:
                break
        else:
            return False
    return True


def _prime(v):
    return v > 10000 and _is_prime(v)


def primes_after(p: int, count: int) -> list[int]:
    """The `count` primes above max(p, 10000), in order."""
    out, q = [], max(p, 10000) + 1
    while len(out) < count:
        if _is_prime(q):
            out.append(q)
        q += 1
    return out


# section -> key -> (types, default, check, what the check means)
SCHEMA: dict[str, dict[str, tuple]] = {
    "scene": {
        "description": ((str,), "", None, ""),
        # A numerical-convergence twin of another scene (same physics, finer numerics, e.g. half the
        # timestep): the analysis compares the two instead of fitting this one on its own.
        "convergence_of": ((str,), "", None, ""),
    },
    "geometry": {
        "r_in": ((float, int), REQUIRED, _pos, "must be > 0 (m, inner smooth cylinder)"),
        "gap": ((float, int), REQUIRED, _pos, "must be > 0 (m, between the smooth cylinders)"),
        "fill_height": ((float, int), REQUIRED, _pos, "must be > 0 (m, settled bed height)"),
        # Height of the cylinders (the box top); the grains are inserted loose below it.
        "height": ((float, int), REQUIRED, _pos, "must be > 0 (m, cylinder height = box top)"),
    },
    "grains": {
        "d_mean": ((float, int), REQUIRED, _pos, "must be > 0 (m)"),
        "polydispersity": ((float, int), 0.2, _frac, "must be in [0, 1) (half-width of uniform d, / d_mean)"),
        "n_sizes": ((int,), 5, lambda v: 1 <= v <= 20, "must be 1..20 (templates mixed)"),
        "youngs_modulus": ((float, int), REQUIRED, _pos, "must be > 0 (Pa)"),
        "poisson": ((float, int), 0.3, lambda v: 0 <= v < 0.5, "must be in [0, 0.5)"),
        "restitution": ((float, int), 0.5, lambda v: 0 < v <= 1, "must be in (0, 1]"),
        "friction": ((float, int), 0.4, _nonneg, "must be >= 0"),
        "density": ((float, int), 2500.0, _pos, "must be > 0 (kg/m^3)"),
        "packing_fraction": ((float, int), 0.6, lambda v: 0.3 < v < 0.74,
                             "must be in (0.3, 0.74) (settled; sets the grain count)"),
    },
    "walls": {
        # "glued_grains": a hexagonal lattice of glued grains; "random_glued_grains": the same number of glued
        # grains at random positions (seeds.walls), see deck.random_layer.
        "model": ((str,), "glued_grains", lambda v: v in WALL_MODELS,
                  f"is not implemented (implemented: {', '.join(WALL_MODELS)})"),
        # What closes the cell below: "plate" = the zplane wall at z = 0 under gravity (its friction is
        # bottom_friction; 0 = it carries no torque). Periodic z is not implemented.
        "bottom": ((str,), "plate", lambda v: v in BOTTOMS, f"is not implemented (implemented: {', '.join(BOTTOMS)})"),
        # Random walls: no two glued centres closer than this (in d; glued grains do not interact, so they may
        # overlap a little), and no spot on the wall farther than hole_d from a glued centre, so that no mobile
        # grain reaches the smooth cylinder behind the layer (holes are filled after the random deposit).
        "random_min_distance_d": ((float, int), 0.7, lambda v: 0.3 <= v <= 1.0, "must be in [0.3, 1] (d)"),
        # The glued layers reach this far above the bed (in d) so no mobile grain touches a smooth wall.
        "layer_above_fill_d": ((float, int), 1.5, _nonneg, "must be >= 0 (d)"),
        # Centre height of the lowest glued row (in d): 0 = centred on the plate (no wedge in the corner).
        "bottom_row_z_d": ((float, int), 0.0, lambda v: 0 <= v <= 0.5, "must be in [0, 0.5] (d)"),
        # Friction of the bottom plate against the grains; "grains" = grains.friction.
        "bottom_friction": ((float, int, str), "grains", lambda v: v == "grains" or (not isinstance(v, str) and v >= 0),
                            "must be >= 0 or \"grains\""),
    },
    "numerics": {
        "timestep_rayleigh_fraction": ((float, int), 0.16, lambda v: 0 < v <= 0.5,
                                       "must be in (0, 0.5] (fraction of the Rayleigh time)"),
        "wall_speed": ((float, int), REQUIRED, _pos, "must be > 0 (m/s at r_drive)"),
        "gravity": ((float, int), 9.81, _nonneg, "must be >= 0 (m/s^2)"),
        "skin_d": ((float, int), 0.25, _pos, "must be > 0 (neighbour skin / d_mean)"),
        "thermo_every_d": ((float, int), 0.1, _pos, "must be > 0 (wall travel in d)"),
        # check/timestep/gran thresholds and how many warnings the runner tolerates.
        "timestep_warn_fraction": ((float, int), 0.2, _pos, "must be > 0"),
        "max_timestep_warnings": ((int,), 0, _nonneg, "must be >= 0"),
    },
    "outputs": {
        "particles": ((bool,), True, None, ""),
        "particles_format": ((str,), "bin", lambda v: v in ("bin", "text"), "must be 'bin' or 'text'"),
        "particles_every_d": ((float, int), 0.1, _pos, "must be > 0 (wall travel in d)"),
        "contacts": ((bool,), True, None, ""),
        "contacts_every_d": ((float, int), 0.5, _pos, "must be > 0 (wall travel in d)"),
        "torque": ((bool,), True, None, ""),
        "torque_every_d": ((float, int), 0.02, _pos, "must be > 0 (wall travel in d)"),
        "vtk": ((bool,), False, None, ""),
        "vtk_every_d": ((float, int), 1.0, _pos, "must be > 0 (wall travel in d)"),
    },
    "seeds": {
        "insert": ((int,), 15485863, _prime, "must be a prime > 10000"),
        "distribution": ((int,), 32452843, _prime, "must be a prime > 10000"),
        "templates": ((int,), 49979687, _prime, "must be a prime > 10000"),
        "walls": ((int,), 67867979, _prime, "must be a prime > 10000 (random wall positions)"),
    },
    "run": {
        "ranks": ((int,), 1, _pos, "must be >= 1"),
        # [px, py, pz] or [] for LIGGGHTS' own choice; pz must be 1 (a thin bed).
        "processors": ((list,), [], None, ""),
        # Grid when processors = []: "annulus" = dem_inputs.layout's choice (fewest grains on the busiest
        # rank; LIGGGHTS 3.8 has no balance command, so the grid is the only lever), "liggghts" = its own
        # least-surface grid (processors * * 1).
        "layout": ((str,), "annulus", lambda v: v in ("annulus", "liggghts"), "must be 'annulus' or 'liggghts'"),
        # Restart files every this much wall travel (in d), besides the ones at every phase end; 0 = none.
        # Default 0.5 d: a run killed in a long phase (the default's 12 d preparation; hours on a cluster for the
        # large cell) resumes having lost at most half a d of travel. Each is one binary file of the grains.
        "restart_every_d": ((float, int), 0.5, _nonneg, "must be >= 0 (wall travel in d; 0 = phase ends only)"),
    },
}

PHASE_KINDS = ("fill", "settle", "shear", "stop")
PHASE_SCHEMA: dict[str, tuple] = {
    "name": ((str,), REQUIRED, lambda v: v.isidentifier(), "must be an identifier (letters, digits, _)"),
    "kind": ((str,), REQUIRED, lambda v: v in PHASE_KINDS, f"must be one of {PHASE_KINDS}"),
    # Duration as wall travel in grain diameters; for fill/settle/stop the time the wall would need.
    "travel_d": ((float, int), REQUIRED, _pos, "must be > 0 (wall travel in d)"),
    "drive": ((int,), 0, lambda v: v in (-1, 0, 1), "must be -1, 0 or +1"),
    # Optional per-phase output intervals (wall travel in d); 0 = the scene's default.
    "particles_every_d": ((float, int), 0.0, _nonneg, "must be >= 0"),
    "contacts_every_d": ((float, int), 0.0, _nonneg, "must be >= 0"),
}


def _check(value, spec, where: str, src: str):
    types, _default, check, meaning = spec
    if isinstance(value, bool) and bool not in types:
        raise SceneError(f"{src}: {where} = {value!r}: expected {types[0].__name__}")
    if not isinstance(value, types):
        raise SceneError(f"{src}: {where} = {value!r}: expected {types[0].__name__}")
    if check is not None and not check(value):
        raise SceneError(f"{src}: {where} = {value!r} {meaning}")
    return float(value) if float in types and isinstance(value, int) and not isinstance(value, bool) else value


def _fill_section(raw: dict, schema: dict, where: str, src: str) -> dict:
    if not isinstance(raw, dict):
        raise SceneError(f"{src}: [{where}] must be a table")
    opt = OPTIONAL_KEYS.get(where, {})      # keys that join the canonical scene only when the file gives them
    unknown = sorted(set(raw) - set(schema) - set(opt))
    if unknown:
        raise SceneError(f"{src}: unknown key {where}.{unknown[0]} (known: {', '.join(sorted({**schema, **opt}))})")
    out = {k: _check(raw[k], spec, f"{where}.{k}", src) for k, spec in opt.items() if k in raw}
    for key, spec in schema.items():
        if key in raw:
            out[key] = _check(raw[key], spec, f"{where}.{key}", src)
        elif spec[1] is REQUIRED:
            raise SceneError(f"{src}: missing key {where}.{key}")
        else:
            out[key] = copy.deepcopy(spec[1])
    return out


def validate(raw: dict, name: str, src: str = "<scene>") -> dict:
    """Raw TOML dict -> canonical scene dict (defaults filled in). Raises SceneError naming the key."""
    unknown = sorted(set(raw) - set(SCHEMA) - set(OPTIONAL_SCHEMA) - {"phases"})
    if unknown:
        raise SceneError(f"{src}: unknown section or key {unknown[0]!r} "
                         f"(known: {', '.join(sorted(SCHEMA) + sorted(OPTIONAL_SCHEMA))}, phases)")
    scene: dict = {"name": name}
    for section, schema in SCHEMA.items():
        scene[section] = _fill_section(raw.get(section, {}), schema, section, src)
    for section, schema in OPTIONAL_SCHEMA.items():
        if section in raw:
            scene[section] = _fill_section(raw[section], schema, section, src)
    if "phases" not in raw:
        raise SceneError(f"{src}: missing key phases (an array of [[phases]] tables)")
    if not isinstance(raw["phases"], list) or not raw["phases"]:
        raise SceneError(f"{src}: phases must be a non-empty array of [[phases]] tables")
    phases = [_fill_section(p, PHASE_SCHEMA, f"phases[{i}]", src) for i, p in enumerate(raw["phases"])]
    scene["phases"] = phases

    g, gr, w = scene["geometry"], scene["grains"], scene["walls"]
    d_max = gr["d_mean"] * (1 + gr["polydispersity"])
    # Two glued layers (one d each) plus at least two mobile grains across.
    if g["gap"] < 4 * gr["d_mean"]:
        raise SceneError(f"{src}: geometry.gap = {g['gap']} must be at least 4 d_mean = {4 * gr['d_mean']:g} "
                         "(two glued layers and two mobile grains)")
    if g["fill_height"] < 2 * d_max:
        raise SceneError(f"{src}: geometry.fill_height = {g['fill_height']} must be at least 2 d_max")
    if g["r_in"] < 3 * gr["d_mean"]:
        raise SceneError(f"{src}: geometry.r_in = {g['r_in']} must be at least 3 d_mean")
    if gr["n_sizes"] > 1 and gr["polydispersity"] == 0:
        raise SceneError(f"{src}: grains.n_sizes = {gr['n_sizes']} needs grains.polydispersity > 0")
    if g["fill_height"] >= g["height"]:
        raise SceneError(f"{src}: geometry.fill_height = {g['fill_height']} is above the box "
                         f"(geometry.height = {g['height']})")
    # Loose insertion: the grains of the settled bed must fit below the top at a low packing fraction.
    need = g["fill_height"] * gr["packing_fraction"] / INSERT_FRACTION + 2 * d_max
    if g["height"] < need:
        raise SceneError(f"{src}: geometry.height = {g['height']} leaves no room to insert the grains "
                         f"loosely (packing fraction {INSERT_FRACTION}); need at least {need:.4g} m")
    if w["bottom_friction"] == "grains":
        w["bottom_friction"] = gr["friction"]
    procs = scene["run"]["processors"]
    if procs:
        if len(procs) != 3 or not all(isinstance(p, int) and p >= 1 for p in procs) or procs[2] != 1:
            raise SceneError(f"{src}: run.processors = {procs!r} must be [px, py, 1] or []")
        if procs[0] * procs[1] != scene["run"]["ranks"]:
            raise SceneError(f"{src}: run.processors = {procs!r} does not multiply to run.ranks = "
                             f"{scene['run']['ranks']}")
    seeds = list(scene["seeds"].values())
    if len(set(seeds)) != len(seeds):
        raise SceneError(f"{src}: seeds.* must be distinct primes (LIGGGHTS correlates equal seeds)")

    names = [p["name"] for p in phases]
    for i, p in enumerate(phases):
        if names.count(p["name"]) > 1:
            raise SceneError(f"{src}: phases[{i}].name = {p['name']!r} is used twice")
        if p["kind"] == "shear" and p["drive"] == 0:
            raise SceneError(f"{src}: phases[{i}].drive must be -1 or +1 for a shear phase")
        if p["kind"] != "shear" and p["drive"] != 0:
            raise SceneError(f"{src}: phases[{i}].drive must be 0 for a {p['kind']} phase")
    for section, check in OPTIONAL_CHECKS.items():
        if section in scene and (why := check(scene)):
            raise SceneError(f"{src}: {why}")
    if phases[0]["kind"] != "fill":
        raise SceneError(f"{src}: phases[0].kind must be 'fill' (the protocol starts with an empty cell)")
    for i, p in enumerate(phases[1:], 1):
        if p["kind"] == "fill":
            raise SceneError(f"{src}: phases[{i}].kind = 'fill' only allowed as the first phase")
    if (why := check_contacts_pos(scene)):
        raise SceneError(f"{src}: {why}")
    return scene


def scene_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    return SCENES_DIR / f"{name_or_path}.toml"


def load_scene(name_or_path: str | Path) -> dict:
    """Load and validate a scene by name (``dem_inputs/scenes/<name>.toml``) or by path."""
    path = scene_path(name_or_path)
    if not path.exists():
        known = ", ".join(list_scenes())
        raise SceneError(f"{path}: no such scene file (known scenes: {known})")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{path}: not valid TOML: {e}") from None
    return validate(raw, path.stem, str(path))


def canonical_json(scene: dict) -> str:
    return json.dumps(scene, sort_keys=True, separators=(",", ":"))


def scene_hash(scene: dict, ranks: int, liggghts_version: str) -> str:
    """SHA-256 of the canonical scene plus rank count and LIGGGHTS version (docs/contracts.md)."""
    key = canonical_json({"scene": scene, "ranks": ranks, "liggghts": liggghts_version})
    return hashlib.sha256(key.encode()).hexdigest()


def list_scenes() -> list[str]:
    return sorted(p.stem for p in SCENES_DIR.glob("*.toml") if p.stem != "sets")


def _set_entry(path: Path, key: str, v) -> dict:
    """One sets.toml entry -> {"scenes": [...], "replicas": int | None} (None: no replicas, plain runs)."""
    if isinstance(v, list):
        v = {"scenes": v}
    if not isinstance(v, dict):
        raise SceneError(f"{path}: {key} must be a list of scene names or a table {{scenes = [...], replicas = N}}")
    unknown = sorted(set(v) - {"scenes", "replicas"})
    if unknown:
        raise SceneError(f"{path}: unknown key {key}.{unknown[0]} (known: replicas, scenes)")
    scenes = v.get("scenes")
    if not isinstance(scenes, list) or not scenes or not all(isinstance(s, str) for s in scenes):
        raise SceneError(f"{path}: {key}.scenes must be a non-empty list of scene names")
    n = v.get("replicas")
    if n is not None:
        check_replica_count(n, f"{path}: {key}.replicas")
    return {"scenes": list(scenes), "replicas": n}


def check_replica_count(n, where: str) -> int:
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SceneError(f"{where} = {n!r} must be an integer >= 1 (the number of replicas: runs of one scene "
                         "that differ only in their seeds)")
    return n


def load_set_table() -> dict[str, dict]:
    """sets.toml as {set: {"scenes": [names], "replicas": int | None}}."""
    path = SCENES_DIR / "sets.toml"
    raw = tomllib.loads(path.read_text())
    return {k: _set_entry(path, k, v) for k, v in raw.items()}


def load_sets() -> dict[str, list[str]]:
    """sets.toml as {set: [scene names]} (replica counts: load_set_table)."""
    return {k: v["scenes"] for k, v in load_set_table().items()}


def resolve(name_or_set: str) -> tuple[str | None, list[str]]:
    """A set name or a single scene -> (set name or None, scene names)."""
    sets = load_sets()
    if name_or_set in sets:
        return name_or_set, list(sets[name_or_set])
    if scene_path(name_or_set).exists():
        return None, [name_or_set]
    raise SceneError(f"{name_or_set!r} is neither a scene set ({', '.join(sets)}) "
                     f"nor a scene ({', '.join(list_scenes())})")


def set_replicas(name_or_set: str) -> int | None:
    """The replica count a set asks for (None for a single scene or a set without replicas)."""
    return load_set_table().get(name_or_set, {}).get("replicas")


# --- replicas: the same scene with seeds derived from the replica index -------------------------------------

def replica_seeds(seeds: dict, index: int) -> dict:
    """Seeds of replica `index` (1-based): replica 1 keeps the scene's seeds, replica k takes for each seed the
    ((k - 1) * SEED_STRIDE)-th prime after it (reproducible from the scene and the index alone)."""
    if index == 1:
        return dict(seeds)
    return {k: primes_after(v, (index - 1) * SEED_STRIDE)[-1] for k, v in seeds.items()}


def replica_scene(scene: dict, index: int, count: int) -> dict:
    """Replica `index` of `count` of a validated scene: name "<scene>_r<index>", derived seeds, and a
    [replica] table (index, base name) that joins the hash. The count only bounds the index: a replica's run
    depends on its scene and its index alone, so a set raised from 3 to 5 replicas reuses the 3 finished runs.
    A convergence twin's replica points to the same replica of its base scene (same seeds: the twin differs
    from it only in the numerics)."""
    check_replica_count(count, f"{scene['name']}: replicas")
    if isinstance(index, bool) or not isinstance(index, int) or not 1 <= index <= count:
        raise SceneError(f"{scene['name']}: replica index {index!r} must be an integer in 1..{count}")
    if scene.get("replica"):
        raise SceneError(f"{scene['name']}: is already replica {scene['replica']['index']}")
    out = copy.deepcopy(scene)
    base = scene["name"]
    out["name"] = f"{base}_r{index}"
    out["seeds"] = replica_seeds(scene["seeds"], index)
    out["replica"] = {"index": index, "base": base}
    conv = scene["scene"].get("convergence_of")
    if conv:
        out["scene"]["convergence_of"] = f"{conv}_r{index}"
        out["replica"]["convergence_of_base"] = conv
    return out


def all_seeds(scene: dict) -> dict[str, int]:
    """Every seed a run of the scene gives LIGGGHTS or the wall generator: {key: seed}."""
    s = scene["seeds"]
    out = {f"seeds.{k}": v for k, v in s.items()}
    for i, t in enumerate(primes_after(s["templates"], scene["grains"]["n_sizes"]), 1):
        out[f"template seed {i} (after seeds.templates)"] = t
    return out


def check_replica_seeds(scenes: list[dict]) -> None:
    """No seed used twice among the replicas of one scene (nor within one): else SceneError naming both."""
    seen: dict[int, str] = {}
    for sc in scenes:
        for key, v in all_seeds(sc).items():
            here = f"{sc['name']}: {key}"
            if v in seen:
                raise SceneError(f"seed {v} collides: {here} and {seen[v]}. Replicas must differ in every seed; "
                                 "move the scene's seeds.* further apart (distinct primes > 10000)")
            seen[v] = here


def expand_replicas(scene: dict, count: int | None) -> list[dict]:
    """[scene] when count is None, else its `count` replicas (seeds checked for collisions)."""
    if count is None:
        return [scene]
    reps = [replica_scene(scene, k, count) for k in range(1, count + 1)]
    check_replica_seeds(reps)
    return reps
