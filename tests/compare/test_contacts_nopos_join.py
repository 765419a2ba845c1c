"""The join of contacts dumped without pos to the particle dump (compare.io.contacts_join): known positions give
the known fabric and stress, the joined frames are the frames a dump with pos gives, and a missing particle frame
or atom is a clear error naming the file and the step."""
from __future__ import annotations

import numpy as np
import pytest

from compare.geometry import Cell
from compare.io.contacts_join import ContactsWithPositions, join_positions, needs_positions
from compare.io.series import open_contacts, open_particles
from compare.runs import tables
from compare.runs.run import open_run
from dem_inputs.formats import CONTACT_KEYWORDS, CONTACT_KEYWORDS_NO_POS, pair_gran_local_columns
from tests.compare.synth import make_run, write_binary, write_dump_local

pytestmark = pytest.mark.filterwarnings("ignore:.*cells have no contacts")    # the empty rings of a 2-contact frame

Z = 0.003
# atom id -> position (m): 1-2 touch across theta at (0.016, 0), 3-4 along r at the same point, 5 apart; with 4
# rings (edges 0.011, 0.013, 0.015, 0.017, 0.019) both branch segments lie inside ring 2
ATOMS = {1: (0.016, -0.001, Z), 2: (0.016, 0.001, Z), 3: (0.015, 0.0, Z), 4: (0.017, 0.0, Z), 5: (-0.015, 0.0, Z)}
PARTICLE_COLUMNS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius"]
GEOMETRY = {"center": [0.0, 0.0], "r_in": 0.01, "r_out": 0.02, "r_mobile_lo": 0.011, "r_mobile_hi": 0.019,
            "z_bottom": 0.0, "fill_height": 0.006, "z_top": 0.01}


def particle_rows(order=(5, 3, 1, 4, 2)):
    # any atom order: the join goes by id
    return np.array([[i, 1, *ATOMS[i], 0, 0, 0, 0.001] for i in order], float)


def contact_rows(with_pos: bool, pairs=((1, 2), (4, 3)), force=1e-3):
    """id1 id2 periodic fx fy fz delta (+ pos first): the force on 1 from 2, repulsive (along x1 - x2)."""
    rows = []
    for a, b in pairs:
        x1, x2 = np.array(ATOMS[a]), np.array(ATOMS[b])
        f = force * (x1 - x2) / np.linalg.norm(x1 - x2)
        rows.append(([*x1, *x2] if with_pos else []) + [a, b, 0, *f, 1e-6])
    return np.array(rows, float)


def write_pair(root, steps=(10, 20), particle_steps=None, fmt="%.17g"):
    """A synthetic run with the contacts without pos and one with pos (same contacts, full precision)."""
    particle_steps = steps if particle_steps is None else particle_steps
    runs = {}
    for with_pos in (True, False):
        d = root / ("pos" if with_pos else "nopos")
        (d / "dump").mkdir(parents=True)
        write_binary(d / "dump" / "particles.bin", [(s, particle_rows()) for s in particle_steps],
                     box=((-0.02, 0.02), (-0.02, 0.02), (0, 0.01)))
        write_dump_local(d / "dump" / "contacts.txt", [(s, contact_rows(with_pos)) for s in steps], fmt=fmt,
                         box=((-0.02, 0.02), (-0.02, 0.02), (0, 0.01)))
        kws = list(CONTACT_KEYWORDS if with_pos else CONTACT_KEYWORDS_NO_POS)
        make_run(d, particles=["dump/particles.bin"], contacts=["dump/contacts.txt"], geometry=GEOMETRY,
                 particle_columns=PARTICLE_COLUMNS, particle_format="custom_bin", keywords=kws,
                 contact_columns=pair_gran_local_columns(kws))
        runs[with_pos] = open_run(d)
    return runs


def test_joined_frames_carry_the_particle_positions_by_id(tmp_path):
    runs = write_pair(tmp_path)
    assert needs_positions(runs[False].dump("contacts").columns) and runs[False].contacts_joined
    assert not runs[True].contacts_joined
    fr = runs[False].contacts()[0]
    assert list(fr.columns) == pair_gran_local_columns(CONTACT_KEYWORDS)     # as if dumped with pos
    np.testing.assert_array_equal(fr.vectors("x1", "y1", "z1"), [ATOMS[1], ATOMS[4]])
    np.testing.assert_array_equal(fr.vectors("x2", "y2", "z2"), [ATOMS[2], ATOMS[3]])
    np.testing.assert_array_equal(fr.data, runs[True].contacts()[0].data)


def test_known_positions_give_the_known_fabric_and_stress(tmp_path):
    runs = write_pair(tmp_path)
    fab = tables.fabric(runs[False], n_rings=4)
    ring = fab[(fab["step"] == 10) & (fab["n_contacts"] > 0)]
    assert ring["ring"].tolist() == [2]                 # both contact points at r = 0.016 m: ring [0.015, 0.017)
    row = ring.iloc[0]
    # one contact along theta, one along r: F = diag(1/2, 1/2, 0) in (r, theta, z)
    assert row["F_rr"] == pytest.approx(0.5) and row["F_tt"] == pytest.approx(0.5)
    assert abs(row["F_rt"]) < 1e-12 and abs(row["F_zz"]) < 1e-12
    st = tables.stress(runs[False], n_rings=4)
    s = st[(st["step"] == 10) & (st["ring"] == 2)].iloc[0]
    vol = np.pi * (0.017 ** 2 - 0.015 ** 2) * GEOMETRY["fill_height"]
    # sigma = (1/V) sum f l: each contact f = 1e-3 N along l, |l| = 2e-3 m -> 2e-6 N m in rr and in tt
    assert s["sigma_rr"] == pytest.approx(2e-6 / vol, rel=1e-9)
    assert s["sigma_tt"] == pytest.approx(2e-6 / vol, rel=1e-9)
    assert abs(s["sigma_rt"]) < 1e-9 * s["sigma_rr"]


def test_tables_without_pos_equal_the_tables_with_pos(tmp_path):
    runs = write_pair(tmp_path)
    for make in (lambda r: tables.fabric(r, n_rings=4), lambda r: tables.stress(r, n_rings=4)):
        a, b = make(runs[True]), make(runs[False])
        np.testing.assert_allclose(b.to_numpy(float), a.to_numpy(float), rtol=1e-12, atol=0, equal_nan=True)


def test_a_contact_step_without_a_particle_frame_is_an_error_naming_file_and_step(tmp_path):
    runs = write_pair(tmp_path, steps=(10, 20), particle_steps=(10,))
    series = runs[False].contacts()
    assert series[0].step == 10
    with pytest.raises(ValueError, match=r"contacts\.txt: the contact frame at timestep 20 has no pos.*"
                                         r"particles\.bin.*contacts_pos = true"):
        series[1]


def test_an_atom_missing_from_the_particle_frame_is_an_error_naming_it(tmp_path):
    runs = write_pair(tmp_path)
    cf = runs[False].contacts().contacts[0]
    pf = runs[False].particles()[0]
    keep = pf["id"] != 4
    short = type(pf)(pf.step, pf.columns, pf.data[keep], pf.box, pf.boundary, pf.path, pf.index)
    with pytest.raises(ValueError, match=r"timestep 10: 1 contact\(s\) name atom id\(s\) \[4\] in id1"):
        join_positions(cf, short)


def test_join_refuses_a_frame_of_another_step_or_one_that_has_pos(tmp_path):
    runs = write_pair(tmp_path)
    cf, pf = runs[False].contacts().contacts[0], runs[False].particles()[1]
    with pytest.raises(ValueError, match="timestep 10 joined to the particle frame of timestep 20"):
        join_positions(cf, pf)
    with pytest.raises(ValueError, match="already have pos columns"):
        join_positions(runs[True].contacts()[0], runs[True].particles()[0])


def test_the_join_works_on_series_named_on_the_command_line(tmp_path):
    runs = write_pair(tmp_path)
    d = runs[False].path / "dump"
    joined = ContactsWithPositions(open_contacts(d / "contacts.txt", keywords=CONTACT_KEYWORDS_NO_POS),
                                   open_particles(d / "particles.bin", PARTICLE_COLUMNS))
    assert joined.steps.tolist() == [10, 20] and len(joined) == 2
    cell = Cell.from_meta(GEOMETRY)
    a = tables.fabric_table(joined, cell, cell.rings(4))
    b = tables.fabric_table(runs[True].contacts(), cell, cell.rings(4))
    np.testing.assert_allclose(a.to_numpy(float), b.to_numpy(float), rtol=1e-12, equal_nan=True)
