"""fix print series: titles, declared columns, truncation, bad values."""
import pytest
from synth import write_fix_print

from compare.io import DumpFormatError, read_fix_print


def test_title_names_columns(tmp_path):
    p = write_fix_print(tmp_path / "t.txt", [(0, 0.0, 0.0, 1.5), (10, 1e-4, 0.01, 2.5)])
    df = read_fix_print(p)
    assert list(df.columns) == ["step", "time", "theta", "torque"]
    assert df["step"].tolist() == [0, 10] and df["step"].dtype.kind == "i"
    assert df["torque"].tolist() == [1.5, 2.5]
    df = read_fix_print(p, columns=["s", "t", "a", "b"])
    assert list(df.columns) == ["s", "t", "a", "b"]
    with pytest.raises(DumpFormatError, match="4 fields per line but 3 columns"):
        read_fix_print(p, columns=["a", "b", "c"])


def test_appended_titles_and_blank_lines_are_skipped(tmp_path):
    p = tmp_path / "t.txt"
    p.write_text("# step torque\n1 2\n\n# step torque\n3 4\n")
    assert read_fix_print(p)["torque"].tolist() == [2.0, 4.0]


def test_bad_lines_are_named(tmp_path):
    p = tmp_path / "t.txt"
    p.write_text("# a b\n1 2\n3 x\n")
    with pytest.raises(DumpFormatError, match=r"line 3: non-numeric field 'x'"):
        read_fix_print(p)
    p.write_text("# a b\n1 2\n3 4 5\n6 7\n")
    with pytest.raises(DumpFormatError, match=r"line 3: 3 fields where earlier lines have 2"):
        read_fix_print(p)
    p.write_text("# a b\n1 2\n3 nan\n")
    with pytest.raises(DumpFormatError, match=r"line 3: NaN"):
        read_fix_print(p)
    p.write_text("")
    with pytest.raises(DumpFormatError, match="empty file"):
        read_fix_print(p)


def test_truncated_last_line(tmp_path):
    p = tmp_path / "t.txt"
    p.write_text("# a b c\n1 2 3\n4 5")
    with pytest.raises(DumpFormatError, match="line 3: truncated last line"):
        read_fix_print(p)
    assert len(read_fix_print(p, allow_truncated=True)) == 1
