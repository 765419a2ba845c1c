"""The shipped scenes' decks and canonical scenes are frozen: refactors of the deck writer and opt-in scene
keys (lid, stops at rest, ...) must leave them byte for byte as they were (their runs' hashes, hence their run
directories and reports, stay the same). Update a hash here only for an intended change of that scene's deck.

Two intended changes since the split: restart files every 0.5 d by default (was 0 = phase ends only) and a
replica table without the set's count. With run.restart_every_d = 0 every scene still gives the deck and
canonical scene of before the split (FROZEN); FROZEN_NOW holds the shipped defaults."""
from __future__ import annotations

import hashlib

import pytest

from dem_inputs import load_scene, render
from dem_inputs.scene import canonical_json, replica_scene

# scene -> (sha256 of render(scene)[:16], sha256 of the canonical scene JSON[:16]), measured before the split
# of deck.render into section writers (commit 46e951c).
FROZEN = {
    "bottom_1mm": ("6f0f9a43b4ade74b", "eb1c10da09971b1b"),
    "bottom_2mm": ("1ca1ba0365cbd57c", "6e718a52caa32d81"),
    # the old default cell and its twins, renamed gravity_*: their decks equal the old default_1mm* decks
    # but for the scene name and description (checked line by line when renamed)
    "gravity_1mm": ("8f91986c28ff6831", "9813154b91eb2fb0"),
    "gravity_1mm_dt2": ("f89ea98bab1e04db", "df5aa87543b7b51e"),
    "gravity_1mm_stiff": ("b85e1b9f6607fc01", "888cc3074a415336"),
    "large_1mm": ("d4b78f4a2e1b7263", "f93f295cc0f6dce9"),
    "large_2mm": ("c808728410d99983", "af8e6d40161abd1c"),
    "smoke": ("c093a22925b20f65", "2833e8326a7dec54"),
}
FROZEN_NOW = {
    "bottom_1mm": ("0baf4903c8fce31f", "c5120d489b46d503"),
    "bottom_2mm": ("7d7dc7596e1d5edd", "83a1480b95996908"),
    # the servo-lid default: the ladder's lid_k1e3 with rest-tested stops, no pos, timestep limits
    "default_1mm": ("350aa5354beaa665", "d59d084dfc895a00"),
    # the kappa-390 rung of the stiffness ladder; changed on purpose: side walls through the glued centres (a
    # grain had got past the lid), the escape check, restarts with the lid on and the wall forces
    "default_1mm_lid": ("bc4205916c9e2689", "155ad6a872079b27"),
    "gravity_1mm": ("737c38dc5617f5b2", "2621a73b10ae68ee"),
    "gravity_1mm_dt2": ("d256b1f85604dd58", "a4ea61a0de22b344"),
    "gravity_1mm_stiff": ("fe7c028f9f2cbb04", "91d2f0f97cacc7d1"),
    "large_1mm": ("a39707b4219b1106", "13a9cbfed32c42e6"),
    "large_2mm": ("56bc272341ba64ef", "0a282e3f7fa8585d"),
    "smoke": ("5e910fd6178767c0", "2e415ba1f5f53c0e"),
}
FROZEN_REPLICA_2_OF_3 = {"smoke": "0bd5ecf6b45073ec", "gravity_1mm": "8394fdbac37d81d4",
                         "default_1mm": "764a5b51d9ca839a", "default_1mm_lid": "9cddf8cb39476f16"}


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _old_default(name: str) -> dict:
    """The scene with the restart interval of before (0): the deck writer's output must not have moved."""
    import tomllib

    from dem_inputs.scene import scene_path, validate
    raw = tomllib.loads(scene_path(name).read_text())
    raw.setdefault("run", {})["restart_every_d"] = 0.0
    return validate(raw, name, str(scene_path(name)))


@pytest.mark.parametrize("name", sorted(FROZEN))
def test_deck_writer_output_unchanged_since_the_split(name):
    sc = _old_default(name)
    deck_hash, scene_hash = FROZEN[name]
    assert _sha(canonical_json(sc)) == scene_hash, f"{name}: the canonical scene changed (new keys must be opt-in)"
    assert _sha(render(sc)) == deck_hash, f"{name}: the deck text changed"


@pytest.mark.parametrize("name", sorted(FROZEN_NOW))
def test_shipped_deck_and_canonical_scene_unchanged(name):
    sc = load_scene(name)
    deck_hash, scene_hash = FROZEN_NOW[name]
    assert _sha(canonical_json(sc)) == scene_hash, f"{name}: the canonical scene changed (new keys must be opt-in)"
    assert _sha(render(sc)) == deck_hash, f"{name}: the deck text changed"


@pytest.mark.parametrize("name", sorted(FROZEN_REPLICA_2_OF_3))
def test_replica_deck_unchanged(name):
    assert _sha(render(replica_scene(load_scene(name), 2, 3))) == FROZEN_REPLICA_2_OF_3[name]


@pytest.mark.parametrize("module", ["deck", "deck_sections", "lid", "stops", "scene_options", "scene"])
def test_deck_writer_functions_are_short(module):
    """Functions <= 80 lines and modules <= 450 lines (the project's rule; the writer was one 203-line function)."""
    import ast
    import importlib
    import inspect
    src = inspect.getsource(importlib.import_module(f"dem_inputs.{module}"))
    assert src.count("\n") <= 450
    long = [(n.name, n.end_lineno - n.lineno + 1) for n in ast.walk(ast.parse(src))
            if isinstance(n, ast.FunctionDef) and n.end_lineno - n.lineno + 1 > 80]
    assert not long, long
