"""The one frame walk (dem_inputs.frames): binary header and chunks, per-frame offsets, the text TIMESTEP scan,
the end of the complete frames; the analysis' binary reader and the resume cut see the same frames."""
import io
import struct

import numpy as np
import pytest

from compare.io.dump_binary import DumpCustomBinary, write_dump_binary
from dem_inputs import frames

BOX = ((-1, 1), (-2, 2), (0, 3))


def _file(tmp_path, steps=(100, 200, 300), nchunks=2, tail=0):
    buf = io.BytesIO()
    for s in steps:
        write_dump_binary(buf, s, np.full((5, 3), float(s)), BOX, nchunks=nchunks)
    data = buf.getvalue()
    f = tmp_path / "p.bin"
    f.write_bytes(data + data[:tail])
    return f, data


def test_binary_frames_give_offsets_and_steps_and_drop_a_cut_frame(tmp_path):
    f, data = _file(tmp_path, tail=37)
    got = frames.binary_frames(f)
    frame_len = len(data) // 3
    assert got == [(0, 100), (frame_len, 200), (2 * frame_len, 300)]
    assert frames.complete_end(f, True, got) == len(data)
    assert frames.complete_end(f, False, got) == len(data) + 37        # text: the whole file
    # the analysis' reader walks the same frames (it refuses the cut one unless told to drop it)
    with pytest.warns(UserWarning, match="truncated last frame"):
        rd = DumpCustomBinary(f, ["a", "b", "c"], allow_truncated=True)
    assert [(fi.offset, fi.step) for fi in rd.frames] == got
    assert frames.cut(f, got, 200, keep_equal=True) == 2 and f.stat().st_size == 2 * frame_len


def test_binary_header_and_chunks(tmp_path):
    f, _ = _file(tmp_path, steps=(7,), nchunks=3)
    size = f.stat().st_size
    with open(f, "rb") as fh:
        h = frames.binary_header(fh, 0, size)
        assert (h.step, h.natoms, h.triclinic, h.size_one, h.nchunks) == (7, 5, 0, 3, 3)
        assert h.box == (-1.0, 1.0, -2.0, 2.0, 0.0, 3.0) and h.end == frames.BIN_HEAD.size + frames.BIN_TAIL.size
        chunks = list(frames.binary_chunks(fh, h, size))
    assert sum(n for _, n in chunks) == 15 and chunks[0][0] == h.end + 4
    with open(f, "rb") as fh, pytest.raises(frames.Truncated):
        list(frames.binary_chunks(fh, h, size - 8))                   # the last chunk runs past the end


def test_a_text_file_or_a_triclinic_box_is_not_a_binary_frame(tmp_path):
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"ITEM: TIMESTEP\n100\n" * 10)
    with pytest.raises(frames.FrameLayoutError, match="bad.bin: byte 0: not a LIGGGHTS binary dump frame"):
        frames.binary_frames(bad)
    tri = tmp_path / "tri.bin"
    tri.write_bytes(struct.pack("<qqi6i6d3dii", 5, 1, 1, *[1] * 6, *[0, 1] * 3, 0, 0, 0, 3, 1)
                    + struct.pack("<i", 3) + np.zeros(3).tobytes())
    with open(tri, "rb") as fh:
        assert frames.binary_header(fh, 0, tri.stat().st_size).box[6:] == (0.0, 0.0, 0.0)
    with pytest.raises(frames.FrameLayoutError, match="triclinic 1"):
        frames.binary_frames(tri)


def test_text_frames_scan_timestep_items(tmp_path):
    f = tmp_path / "contacts.txt"
    block = "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ENTRIES\n1\nITEM: ENTRIES c_1\n{}.5\n"
    f.write_text("".join(block.format(s, s) for s in (10, 20, 30)) + "ITEM: TIMESTEP\n4")
    got = frames.text_frames(f)
    assert [s for _, s in got] == [10, 20, 30, 4]
    assert got[1][0] == len(block.format(10, 10))
    assert frames.cut(f, got[:3], 20, keep_equal=False) == 1 and f.read_text() == block.format(10, 10)
    g = tmp_path / "broken.txt"
    g.write_text("ITEM: TIMESTEP\nITEM: NUMBER OF ENTRIES\n")
    with pytest.raises(frames.FrameLayoutError, match="not followed by a step"):
        frames.text_frames(g)
