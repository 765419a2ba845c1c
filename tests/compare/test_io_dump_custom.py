"""dump custom text reader: layout, index, random access, and every kind of bad input."""
import numpy as np
import pytest
from parse_paths import parse_path  # noqa: F401  (both text paths)
from synth import frame_text, write_dump_custom

from compare.io import DumpCustomText, DumpFormatError, open_particles

COLS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius"]


def _frames(n_frames=4, n=50, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_frames):
        d = np.column_stack([np.arange(1, n + 1), rng.integers(1, 3, n), rng.normal(size=(n, 6)) * 0.01,
                             np.full(n, 0.001)])
        out.append((100 * k, COLS, d[rng.permutation(n)]))      # any atom order
    return out


def test_reads_every_frame_with_exact_values(tmp_path):
    frames = _frames()
    p = write_dump_custom(tmp_path / "d.txt", frames, fmt="%.17g")
    assert open(p).readline() == "ITEM: TIMESTEP\n"
    assert open(p).read().split("\n")[9].endswith(" ")          # LIGGGHTS' trailing space
    dump = DumpCustomText(p, columns=COLS)
    assert len(dump) == 4 and dump.steps.tolist() == [0, 100, 200, 300]
    assert dump.columns == tuple(COLS)
    for (step, _, data), fr in zip(frames, dump):
        assert fr.step == step
        np.testing.assert_array_equal(fr.data, data)
    np.testing.assert_array_equal(dump[2].data, frames[2][2])   # random access
    np.testing.assert_array_equal(dump[-1]["x"], frames[3][2][:, 2])
    srt = dump[1].sorted_by("id")
    assert srt["id"].tolist() == list(range(1, 51))


def test_g_format_rows_and_label(tmp_path):
    frames = _frames(2)
    p = tmp_path / "d.txt"
    p.write_text("".join(frame_text(s, c, d, label="mylabel") for s, c, d in frames))
    dump = DumpCustomText(p)
    np.testing.assert_allclose(dump[1].data, frames[1][2], rtol=1e-5)


def test_foreign_layout_without_trailing_space_and_wide_fields(tmp_path):
    frames = _frames(2, n=5)
    text = "".join(frame_text(s, c, d) for s, c, d in frames)
    a = tmp_path / "a.txt"
    a.write_text("\n".join(line.rstrip() for line in text.split("\n")))
    np.testing.assert_allclose(DumpCustomText(a)[1].data, frames[1][2], rtol=1e-5)
    b = tmp_path / "b.txt"      # aligned columns, several spaces: the slow exact path
    b.write_text(text.replace(" ", "   ").replace("ITEM:   ", "ITEM: ").replace("BOX   BOUNDS", "BOX BOUNDS")
                 .replace("NUMBER   OF   ATOMS", "NUMBER OF ATOMS"))
    np.testing.assert_allclose(DumpCustomText(b)[1].data, frames[1][2], rtol=1e-5)


def _write(tmp_path, text):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    return p


def _good(tmp_path, n_frames=3):
    return "".join(frame_text(s, c, d) for s, c, d in _frames(n_frames, n=10))


def test_truncated_last_frame_is_an_error_or_dropped_on_request(tmp_path):
    text = _good(tmp_path)
    p = _write(tmp_path, text[:-30])
    with pytest.raises(DumpFormatError, match=r"frame 2 \(timestep 200\).*truncated last frame") as e:
        DumpCustomText(p)
    assert "bad.txt" in str(e.value) and e.value.line is not None
    with pytest.warns(UserWarning, match="truncated last frame"):
        dump = DumpCustomText(p, allow_truncated=True)
    assert dump.steps.tolist() == [0, 100]


def test_empty_file_and_empty_frame(tmp_path):
    with pytest.raises(DumpFormatError, match="empty file"):
        DumpCustomText(_write(tmp_path, ""))
    text = frame_text(0, COLS, np.zeros((0, 9))) + _good(tmp_path, 1)
    with pytest.raises(DumpFormatError, match=r"frame 0 \(timestep 0\).*no rows"):
        DumpCustomText(_write(tmp_path, text))


def test_header_disagrees_with_declared_columns(tmp_path):
    p = _write(tmp_path, _good(tmp_path))
    with pytest.raises(DumpFormatError, match="disagree with the declared columns") as e:
        DumpCustomText(p, columns=["id", "type", "x", "y", "z"])
    assert e.value.line == 9


def test_columns_change_between_frames(tmp_path):
    fr = _frames(2, n=3)
    text = frame_text(*fr[0]) + frame_text(fr[1][0], COLS[:8], fr[1][2][:, :8])
    with pytest.raises(DumpFormatError, match=r"frame 1 \(timestep 100\).*differ from the first frame"):
        DumpCustomText(_write(tmp_path, text))


@pytest.mark.parametrize("bad, match", [("abc", "non-numeric field 'abc'"), ("nan", "NaN"), ("inf", "NaN or inf")])
def test_bad_field_names_the_line(tmp_path, bad, match):
    lines = _good(tmp_path).split("\n")
    # frame 1 starts at line 1 + 9 + 10; its third row is line 1 + 19 + 9 + 2
    target = 19 + 9 + 2
    toks = lines[target].split(" ")
    toks[3] = bad
    lines[target] = " ".join(toks)
    dump = DumpCustomText(_write(tmp_path, "\n".join(lines)))
    dump[0]                                     # the other frames stay readable
    with pytest.raises(DumpFormatError, match=match) as e:
        dump[1]
    assert e.value.line == target + 1 and e.value.step == 100


@pytest.mark.parametrize("edit, match", [
    (lambda t: t + "9 9 ", "row has 11 fields"),
    (lambda t: " ".join(t.split(" ")[:5]) + " ", "row has 5 fields"),
])
def test_wrong_field_count(tmp_path, edit, match):
    lines = _good(tmp_path).split("\n")
    lines[12] = edit(lines[12])
    with pytest.raises(DumpFormatError, match=match) as e:
        DumpCustomText(_write(tmp_path, "\n".join(lines)))[0]
    assert e.value.line == 13


def test_more_rows_than_declared(tmp_path):
    lines = _good(tmp_path).split("\n")
    lines.insert(12, lines[12])
    p = _write(tmp_path, "\n".join(lines))
    with pytest.raises(DumpFormatError, match=r"expected 'ITEM: TIMESTEP'|more rows"):
        DumpCustomText(p)[0]


@pytest.mark.parametrize("box, match", [("0 1 2", "should hold 2 numbers"), ("1 0", "lo > hi"),
                                        ("0 x", "should hold 2 numbers")])
def test_inconsistent_box_lines(tmp_path, box, match):
    lines = _good(tmp_path).split("\n")
    lines[25] = box                  # frame 1, its second box line (line 26)
    with pytest.raises(DumpFormatError, match=match) as e:
        DumpCustomText(_write(tmp_path, "\n".join(lines)))
    assert e.value.line == 26 and e.value.step == 100


def test_box_style_change_is_refused(tmp_path):
    fr = _frames(2, n=3)
    text = frame_text(*fr[0]) + frame_text(*fr[1], boundary="pp pp ff")
    with pytest.raises(DumpFormatError, match="box style"):
        DumpCustomText(_write(tmp_path, text))


def test_series_orders_files_by_timestep_and_globs(tmp_path):
    fr = _frames(4, n=5)
    write_dump_custom(tmp_path / "b.txt", fr[2:])
    write_dump_custom(tmp_path / "a.txt", [fr[3], fr[0], fr[1]])   # restart repeats step 300
    with pytest.warns(UserWarning, match="more than one file"):
        s = open_particles(str(tmp_path / "*.txt"))
    assert s.steps.tolist() == [0, 100, 200, 300]
    np.testing.assert_allclose(s.at_step(200).data, fr[2][2], rtol=1e-5)
    with pytest.raises(FileNotFoundError, match="no file matches"):
        open_particles(str(tmp_path / "nothing*.txt"))


@pytest.mark.parametrize("keep", [9, 1])
def test_fewer_rows_than_declared_in_a_middle_frame(tmp_path, keep):
    fr = _frames(3, n=10)
    text = frame_text(*fr[0]) + frame_text(*fr[1]).rsplit("\n", 11 - keep)[0] + "\n" + frame_text(*fr[2])
    dump = None
    with pytest.raises(DumpFormatError, match=r"timestep 100|frame 1") as e:
        dump = DumpCustomText(_write(tmp_path, text))
        dump[1]
    assert "bad.txt" in str(e.value)
