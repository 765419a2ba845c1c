"""dump local of compute pair/gran/local: keyword order, column count, %g ids, empty frames."""
import numpy as np
import pytest
from parse_paths import parse_path  # noqa: F401  (both text paths)
from synth import write_dump_local

from compare.io import DumpFormatError, DumpLocal, pair_gran_local_columns


def test_columns_follow_the_source_order_not_the_typed_order():
    a = pair_gran_local_columns(["contactPoint", "force", "delta", "id", "pos"])
    b = pair_gran_local_columns(["pos", "id", "force", "contactPoint", "delta"])
    assert a == b == ["x1", "y1", "z1", "x2", "y2", "z2", "id1", "id2", "periodic", "fx", "fy", "fz",
                      "delta", "cpx", "cpy", "cpz"]   # measured in LIGGGHTS 3.8: delta 13, contact point 14-16
    d = pair_gran_local_columns(None, n_columns=25)   # defaults: pos vel id force torque history contactArea
    assert d[:15] == ["x1", "y1", "z1", "x2", "y2", "z2", "vx1", "vy1", "vz1", "vx2", "vy2", "vz2",
                      "id1", "id2", "periodic"]
    assert d[15:21] == ["fx", "fy", "fz", "tqx", "tqy", "tqz"]
    assert d[21:] == ["hist1", "hist2", "hist3", "contactArea"]
    with pytest.raises(ValueError, match="unknown"):
        pair_gran_local_columns(["pos", "forces"])


def _contacts(n, seed=0, ids=None):
    rng = np.random.default_rng(seed)
    x1 = rng.normal(size=(n, 3))
    x2 = x1 + rng.normal(size=(n, 3)) * 0.1
    ids = ids if ids is not None else np.column_stack([np.arange(n) + 1, np.arange(n) + 2])
    f = rng.normal(size=(n, 3))
    return np.column_stack([x1, x2, ids, np.zeros(n), f, rng.uniform(0, 1e-4, n), 0.5 * (x1 + x2)])


KW = ["pos", "id", "force", "delta", "contactPoint"]


def test_reads_named_columns_and_g_ids(tmp_path):
    frames = [(0, _contacts(30)), (10, _contacts(0)), (20, _contacts(12, 1))]
    p = write_dump_local(tmp_path / "c.txt", frames)
    text = p.read_text().split("\n")
    assert text[8].startswith("ITEM: ENTRIES c_cpg[1] c_cpg[2]") and text[9].endswith(" ")
    d = DumpLocal(p, keywords=KW)
    assert d.steps.tolist() == [0, 10, 20]
    assert len(d[1]) == 0 and d[1].data.shape == (0, 16)      # a frame without contacts is valid
    np.testing.assert_allclose(d[2]["fx"], frames[2][1][:, 9], rtol=1e-5)
    assert d[0]["id2"].tolist() == list(range(2, 32))


def test_column_count_is_checked_against_the_keywords(tmp_path):
    p = write_dump_local(tmp_path / "c.txt", [(0, _contacts(5))])
    with pytest.raises(DumpFormatError, match="16 columns but the keywords") as e:
        DumpLocal(p, keywords=["pos", "id", "force"])
    assert e.value.line == 9 and e.value.step == 0
    with pytest.raises(DumpFormatError, match="disagree with the keywords"):
        DumpLocal(p, keywords=KW, columns=["x1"] * 16)


def test_large_ids_warn_about_g_rounding(tmp_path):
    ids = np.column_stack([np.full(3, 1234567.0), np.full(3, 7.0)])
    p = write_dump_local(tmp_path / "c.txt", [(0, _contacts(3, ids=ids))])
    assert "1.23457e+06" in p.read_text()
    d = DumpLocal(p, keywords=KW)
    with pytest.warns(UserWarning, match="ids of 1e6 and above"):
        d[0]


def test_truncated_contacts(tmp_path):
    p = write_dump_local(tmp_path / "c.txt", [(0, _contacts(5)), (10, _contacts(5))])
    p.write_text(p.read_text()[:-40])
    with pytest.raises(DumpFormatError, match=r"timestep 10.*truncated"):
        DumpLocal(p, keywords=KW)
