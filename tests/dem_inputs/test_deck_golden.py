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
    "default_1mm": ("c422aaaf557b4f2e", "6f6df581d8567347"),
    "default_1mm_dt2": ("badc975f7efa50ba", "db4943e25c6cbb73"),
    "default_1mm_stiff": ("6524001517b0ac22", "1aae1860605da928"),
    "default_2mm": ("3ae6c2ee646c52af", "140a822b4ee8612f"),
    "large_1mm": ("d4b78f4a2e1b7263", "f93f295cc0f6dce9"),
    "large_2mm": ("c808728410d99983", "af8e6d40161abd1c"),
    "smoke": ("c093a22925b20f65", "2833e8326a7dec54"),
}
FROZEN_NOW = {
    "bottom_1mm": ("0baf4903c8fce31f", "c5120d489b46d503"),
    "bottom_2mm": ("7d7dc7596e1d5edd", "83a1480b95996908"),
    "default_1mm": ("48177841b384d964", "1208e24b2940e2fc"),
    "default_1mm_dt2": ("86402215daab0b73", "f4197ea4b65065df"),
    # the kappa-390 rung of the stiffness ladder; changed on purpose: side walls through the glued centres (a
    # grain had got past the lid), the escape check, restarts with the lid on and the wall forces
    "default_1mm_lid": ("bc4205916c9e2689", "155ad6a872079b27"),
    "default_1mm_stiff": ("e4dd3f2ccebc8f6f", "fdb2c7ddaafa8be9"),
    "default_2mm": ("e06851604fa40a8f", "be2c9accc1dcd069"),
    "large_1mm": ("a39707b4219b1106", "13a9cbfed32c42e6"),
    "large_2mm": ("56bc272341ba64ef", "0a282e3f7fa8585d"),
    "smoke": ("5e910fd6178767c0", "2e415ba1f5f53c0e"),
}
FROZEN_REPLICA_2_OF_3 = {"smoke": "0bd5ecf6b45073ec", "default_1mm": "993b6773fc7d34c6",
                         "default_1mm_lid": "9cddf8cb39476f16"}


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
