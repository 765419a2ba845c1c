"""The smoke scene with its contact dump written with and without pos (scene ``[outputs] contacts_pos``), on real
LIGGGHTS: the dump does not change the dynamics, so both runs are one trajectory, and the fabric and stress tables
of the run without pos (positions joined from the particle dump by id, compare.io.contacts_join) must match the
run with pos to the text dump's rounding (``%g``: 6 significant digits). It also measures the disk saved.

Both variants dump contacts every 0.2 d (smoke's 0.25 d is off the particle dump's 0.1 d grid, which the scene
check refuses without pos); each run is about 20 s of LIGGGHTS the first time, then cached under runs/test/.
"""
from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

TEST_RUNS = Path(__file__).resolve().parents[2] / "runs" / "test"   # as tests/conftest.py: reused across sessions

# The tables agree to the text positions' rounding: %g keeps 6 significant digits, up to 5e-8 m on coordinates of
# ~2e-2 m, ~2.5e-5 of a 2e-3 m branch vector. Measured on this pair (largest |difference| / the column's largest
# |value|): fabric 1.0e-4 (a_angle; F_* up to 6.4e-5), stress 3.5e-4 (sigma_tz, the smallest component; sigma_rt
# 1.6e-5, pressure 5.4e-5). The run without pos is the more precise one (binary doubles).
TABLE_TOLERANCE = 1e-3


def g6(v):
    """Values as the text dump writes them (%g) and reads them back."""
    return np.vectorize(lambda x: float("%g" % x))(v)


def smoke_variant(with_pos: bool) -> dict:
    """smoke.toml with contacts every 0.2 d, and without pos when with_pos is false (tiny, seconds)."""
    from dem_inputs.scene import scene_path, validate
    path = scene_path("smoke")
    raw = tomllib.loads(path.read_text())
    raw["outputs"]["contacts_every_d"] = 0.2
    if not with_pos:
        raw["outputs"]["contacts_pos"] = False
    return validate(raw, "smoke_pos" if with_pos else "smoke_nopos", str(path))


@pytest.fixture(scope="module")
def pair():
    if shutil.which("liggghts") is None or shutil.which("mpirun") is None:
        pytest.fail("LIGGGHTS is not installed: run `make setup` (this test runs the smoke scene twice)")
    from compare.runs.run import open_run
    from dem_inputs import ensure_run
    return tuple(open_run(ensure_run(smoke_variant(w), TEST_RUNS, ranks=1, progress=lambda s: None))
                 for w in (True, False))


def test_the_two_runs_are_one_trajectory_and_only_the_contact_dump_differs(pair):
    a, b = pair
    assert a.dumps["contacts"].keywords == ("pos", "id", "force", "delta")
    assert b.dumps["contacts"].keywords == ("id", "force", "delta")
    assert b.contacts_joined and not a.contacts_joined
    pa, pb = (r.dump("particles").files[0].read_bytes() for r in pair)
    assert pa == pb, "the particle dumps differ: the contact dump's keywords changed the dynamics"
    assert np.array_equal(a.contacts().steps, b.contacts().steps)


def test_joined_frames_are_the_dumped_frames_up_to_the_texts_rounding_of_pos(pair):
    """The join is exact: rounded as the text dump rounds them, the particle dump's positions are the text pos."""
    a, b = pair
    for fa, fb in zip(a.contacts(), b.contacts()):
        assert fa.step == fb.step and fa.columns == fb.columns
        np.testing.assert_array_equal(fa.data[:, 6:], fb.data[:, 6:])
        np.testing.assert_array_equal(fa.data[:, :6], g6(fb.data[:, :6]))


def test_fabric_and_stress_tables_without_pos_match_the_run_with_pos(pair):
    from compare.runs import tables
    a, b = pair
    for name, make in (("fabric", tables.fabric), ("fabric_no_wall", lambda r: tables.fabric(r, exclude_wall=True)),
                       ("stress", tables.stress)):
        ta, tb = make(a), make(b)
        assert list(ta.columns) == list(tb.columns) and len(ta) == len(tb) > 0, name
        for c in ta.columns:
            x, y = ta[c].to_numpy(float), tb[c].to_numpy(float)
            assert np.array_equal(np.isnan(x), np.isnan(y)), (name, c)
            ok = ~np.isnan(x)
            scale = np.max(np.abs(x[ok]), initial=0) or 1.0     # components near 0: relative to the column's scale
            worst = np.max(np.abs(x[ok] - y[ok]), initial=0) / scale
            assert worst <= TABLE_TOLERANCE, (name, c, worst)


def test_the_contact_dump_without_pos_is_smaller(pair):
    a, b = pair
    size_a, size_b = (r.dump("contacts").files[0].stat().st_size for r in pair)
    # 7 of 13 columns, the 6 widest (positions of ~10 characters) gone: about 45 % of the bytes
    assert size_b < 0.6 * size_a, (size_a, size_b)
