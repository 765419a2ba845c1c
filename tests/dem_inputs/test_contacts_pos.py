"""Scene key ``[outputs] contacts_pos`` (dem_inputs.contacts_pos): opt-in (absent = true, decks and hashes as
before: tests/dem_inputs/test_deck_golden.py), false writes the contact dump without pos, and the scene check
refuses a contact interval that is not on the particle dump's grid, naming the scene and both keys."""
from __future__ import annotations

import re
import tomllib

import pytest

from dem_inputs import load_scene, render
from dem_inputs.contacts_pos import dump_intervals
from dem_inputs.deck import plan
from dem_inputs.formats import CONTACT_KEYWORDS, CONTACT_KEYWORDS_NO_POS, pair_gran_local_columns
from dem_inputs.scene import SceneError, canonical_json, scene_path, validate


def smoke_raw(**outputs) -> dict:
    raw = tomllib.loads(scene_path("smoke").read_text())
    raw["outputs"].update(outputs)
    return raw


def test_absent_key_leaves_the_canonical_scene_and_deck_alone_and_true_is_the_same_deck():
    base = load_scene("smoke")
    assert "contacts_pos" not in base["outputs"]
    explicit = validate(smoke_raw(contacts_pos=True), "smoke", "smoke.toml")
    assert render(explicit) == render(base)         # true is the default: the same deck (the hash still differs)
    assert "pair/gran/local pos id force delta" in render(base)
    assert '"contacts_pos":true' in canonical_json(explicit)   # given: in the hash, like every opt-in key


def test_without_pos_the_deck_dumps_id_force_delta_and_meta_names_those_columns():
    sc = validate(smoke_raw(contacts_pos=False, contacts_every_d=0.2), "smoke_nopos", "smoke_nopos.toml")
    deck, dumps = render(sc), plan(sc)["dumps"]
    assert f"compute         contacts all pair/gran/local {' '.join(CONTACT_KEYWORDS_NO_POS)} " in deck
    ncol = len(pair_gran_local_columns(CONTACT_KEYWORDS_NO_POS))
    line = next(ln for ln in deck.splitlines() if ln.startswith("dump            contacts"))
    assert line.endswith(" ".join(f"c_contacts[{i}]" for i in range(1, ncol + 1)))
    # the overlap check's column follows delta to its new place
    assert f"reduce max c_contacts[{pair_gran_local_columns(CONTACT_KEYWORDS_NO_POS).index('delta') + 1}]" in deck
    assert dumps["contacts"]["keywords"] == CONTACT_KEYWORDS_NO_POS
    assert dumps["contacts"]["columns"] == ["id1", "id2", "periodic", "fx", "fy", "fz", "delta"]
    assert plan(load_scene("smoke"))["dumps"]["contacts"]["keywords"] == CONTACT_KEYWORDS


def test_a_contact_interval_off_the_particle_grid_is_refused_naming_scene_and_keys():
    # smoke: contacts every 0.25 d, particles every 0.1 d (684 and 285 steps)
    with pytest.raises(SceneError) as e:
        validate(smoke_raw(contacts_pos=False), "smoke_nopos", "scenes/smoke_nopos.toml")
    msg = str(e.value)
    assert msg.startswith("scenes/smoke_nopos.toml: outputs.contacts_pos = false")
    assert "phase 'stop1'" in msg and "outputs.contacts_every_d = 0.25" in msg
    assert "outputs.particles_every_d = 0.1" in msg and re.search(r"e\.g\. 0\.2\b", msg)


def test_a_phase_interval_off_the_grid_names_the_phase_key():
    raw = smoke_raw(contacts_pos=False, contacts_every_d=0.2)
    raw["phases"][2]["contacts_every_d"] = 0.15
    with pytest.raises(SceneError, match=r"phase 'prepare'.*phases\[2\]\.contacts_every_d = 0\.15.*"
                                         r"outputs\.particles_every_d = 0\.1"):
        validate(raw, "smoke_nopos", "smoke_nopos.toml")


def test_without_pos_the_particle_dump_is_required_and_the_key_is_a_bool():
    with pytest.raises(SceneError, match="contacts_pos = false needs outputs.particles = true"):
        validate(smoke_raw(contacts_pos=False, contacts_every_d=0.2, particles=False), "s", "s.toml")
    with pytest.raises(SceneError, match=r"outputs\.contacts_pos = 'no': expected bool"):
        validate(smoke_raw(contacts_pos="no"), "s", "s.toml")


@pytest.mark.parametrize("name", ["smoke", "default_1mm", "large_1mm"])
def test_the_checks_intervals_are_the_decks(name):
    """dump_intervals repeats the planner's interval arithmetic without building the walls: they must agree."""
    sc = load_scene(name)
    got = [{k: iv[k] for k in ("particles", "contacts")} for iv in dump_intervals(sc)]
    assert got == [ph["every"] for ph in plan(sc)["phases"]]
