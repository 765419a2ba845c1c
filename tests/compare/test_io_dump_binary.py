"""Binary dump custom (.bin, LAMMPS 2013 layout): values, chunks per rank, bad input."""
import struct

import numpy as np
import pytest
from synth import write_binary, write_dump_custom

from compare.io import DumpCustomBinary, DumpCustomText, DumpFormatError, open_dump

COLS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius"]


def _frames(n_frames=3, n=40, seed=1):
    rng = np.random.default_rng(seed)
    return [(50 * k, np.column_stack([rng.permutation(n) + 1, rng.integers(1, 3, n), rng.normal(size=(n, 7))]))
            for k in range(n_frames)]


def test_binary_equals_text_of_the_same_frames(tmp_path):
    frames = _frames()
    b = write_binary(tmp_path / "d.bin", frames, nchunks=3)       # three writing ranks
    t = write_dump_custom(tmp_path / "d.txt", [(s, COLS, d) for s, d in frames], fmt="%.17g")
    rb, rt = DumpCustomBinary(b, COLS), DumpCustomText(t)
    assert rb.steps.tolist() == rt.steps.tolist() == [0, 50, 100]
    for fb, ft in zip(rb, rt):
        np.testing.assert_array_equal(fb.data, ft.data)
    assert rb.frames[0].boundary == ("ff", "ff", "ff")
    np.testing.assert_array_equal(rb[1]["x"], frames[1][1][:, 2])
    assert isinstance(open_dump(b, columns=COLS), DumpCustomBinary)


def test_header_layout_is_the_2013_one(tmp_path):
    b = write_binary(tmp_path / "d.bin", _frames(1, n=2))
    raw = b.read_bytes()
    step, natoms, tri = struct.unpack("<qqi", raw[:20])
    assert (step, natoms, tri) == (0, 2, 0)
    size_one, nchunks, nval = struct.unpack("<iii", raw[92:104])
    assert (size_one, nchunks, nval) == (9, 1, 18)
    assert len(raw) == 104 + 8 * 18


def test_columns_are_required_and_counted(tmp_path):
    b = write_binary(tmp_path / "d.bin", _frames(1))
    with pytest.raises(ValueError, match="does not name its columns"):
        DumpCustomBinary(b, None)
    with pytest.raises(DumpFormatError, match="9 values per atom but 8 columns"):
        DumpCustomBinary(b, COLS[:8])


def test_truncated_and_empty(tmp_path):
    b = write_binary(tmp_path / "d.bin", _frames(3))
    raw = b.read_bytes()
    b.write_bytes(raw[:-100])
    with pytest.raises(DumpFormatError, match=r"frame 2 \(timestep 100\).*truncated last frame"):
        DumpCustomBinary(b, COLS)
    with pytest.warns(UserWarning, match="frame dropped"):
        assert DumpCustomBinary(b, COLS, allow_truncated=True).steps.tolist() == [0, 50]
    b.write_bytes(raw[:-100][:len(raw) // 3 * 2 + 30])
    with pytest.raises(DumpFormatError, match="truncated"):
        DumpCustomBinary(b, COLS)
    b.write_bytes(b"")
    with pytest.raises(DumpFormatError, match="empty file"):
        DumpCustomBinary(b, COLS)


def test_nan_and_garbage(tmp_path):
    fr = _frames(2)
    fr[1][1][5, 3] = np.nan
    b = write_binary(tmp_path / "d.bin", fr)
    with pytest.raises(DumpFormatError, match=r"timestep 50.*NaN.*'y'"):
        DumpCustomBinary(b, COLS)[1]
    g = tmp_path / "g.bin"
    g.write_bytes(b"ITEM: TIMESTEP\n0\n" * 10)
    with pytest.raises(DumpFormatError, match="implausible binary header"):
        DumpCustomBinary(g, COLS)
