"""Shared machinery of the two text dump formats (``dump custom`` and ``dump local``).

Both write, per frame (LIGGGHTS-PUBLIC src/dump_custom.cpp header_item, src/dump_local.cpp)::

    ITEM: TIMESTEP
    <step>
    [ITEM: LABEL / <label>]                       (dump custom with a label only)
    ITEM: NUMBER OF ATOMS | NUMBER OF ENTRIES
    <n>
    ITEM: BOX BOUNDS [xy xz yz] <boundary string>
    <lo> <hi> [tilt]   x3
    ITEM: ATOMS <names> | ITEM: ENTRIES <names>
    n rows, each value followed by one space (so every row ends in a trailing space)

The index is built by one scan of the file through a bounded buffer (finding ``ITEM: TIMESTEP``), which
costs about a raw read; a frame is then parsed from its own byte range only, so memory is one frame.
Text to numbers goes through the numba row kernel (``compare.io._rowparse``, bit-identical to ``float()``),
or without it through pandas' C parser (measured several times faster than ``np.fromstring`` or
``np.loadtxt`` on these files); any failure falls back to a line-by-line pass that names the bad line.
"""
from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from dem_inputs import frames

from compare.io._textrows import parse_rows
from compare.io.errors import DumpFormatError

_TIMESTEP = frames.TIMESTEP        # the frame marker, named once in dem_inputs.frames


@dataclass(frozen=True)
class FrameInfo:
    """Where one frame sits in its file (byte offsets, 1-based line numbers) and what its header says."""
    index: int
    step: int
    n: int
    box: np.ndarray            # (3, 2) lo/hi, or (3, 3) lo/hi/tilt for triclinic
    boundary: tuple[str, ...]
    columns: tuple[str, ...]   # names as written in the ITEM: ATOMS / ENTRIES line
    offset: int                # byte offset of "ITEM: TIMESTEP"
    data_offset: int           # first byte of the first row
    data_end: int              # one past the last byte of the last row
    line: int                  # line number of "ITEM: TIMESTEP"
    data_line: int             # line number of the first row


@dataclass
class Frame:
    """One frame: ``data`` is (n, ncols) float64, columns addressable by name (``frame["x"]``)."""
    step: int
    columns: tuple[str, ...]
    data: np.ndarray
    box: np.ndarray
    boundary: tuple[str, ...]
    path: str
    index: int
    _pos: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self._pos = {c: i for i, c in enumerate(self.columns)}

    def __len__(self) -> int:
        return self.data.shape[0]

    def __contains__(self, name: str) -> bool:
        return name in self._pos

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self._pos[name]]
        except KeyError:
            raise KeyError(f"{self.path}: frame {self.index} (timestep {self.step}) has no column {name!r}; "
                           f"columns are {list(self.columns)}") from None

    def vectors(self, *names: str) -> np.ndarray:
        """Columns stacked as an (n, len(names)) array, e.g. ``frame.vectors("x1", "y1", "z1")``."""
        missing = [c for c in names if c not in self._pos]
        if missing:
            raise KeyError(f"{self.path}: frame {self.index} (timestep {self.step}) has no column(s) {missing}; "
                           f"columns are {list(self.columns)}")
        return self.data[:, [self._pos[c] for c in names]]

    def get(self, name: str, default=None):
        return self[name] if name in self._pos else default

    def sorted_by(self, name: str = "id") -> Frame:
        """The same frame with rows ordered by a column (dumps come in any atom order)."""
        order = np.argsort(self[name], kind="stable")
        return Frame(self.step, self.columns, self.data[order], self.box, self.boundary, self.path, self.index)

class _Scanner:
    """Byte slices and forward search over a file through one bounded buffer.

    (An mmap would do the same, but every page it touches counts in the process' resident memory,
    up to the file size; this keeps the index scan at a few MB whatever the file.)
    """
    CHUNK = 4 << 20

    def __init__(self, fh, size):
        self.fh, self.size = fh, size
        self.buf = bytearray(self.CHUNK)

    def __getitem__(self, sl: slice) -> bytes:
        start, stop = sl.start, min(sl.stop, self.size)
        if stop <= start:
            return b""
        self.fh.seek(start)
        return self.fh.read(stop - start)

    def find(self, needle: bytes, start: int) -> int:
        """Offset of the first needle at or after start, -1 if none."""
        pos, keep = start, len(needle) - 1
        view = memoryview(self.buf)
        while pos < self.size:
            self.fh.seek(pos)
            got = self.fh.readinto(view)
            if not got:
                break
            i = self.buf.find(needle, 0, got)
            if i >= 0:
                return pos + i
            if pos + got >= self.size:
                break
            pos += got - keep
        return -1

    def blank_from(self, pos: int) -> bool:
        while pos < self.size:
            chunk = self[pos:pos + self.CHUNK]
            if chunk.strip():
                return False
            pos += len(chunk)
        return True


def _parse_box(path, lines, line0, step, k, triclinic):
    box = []
    for j, raw in enumerate(lines):
        toks = raw.split()
        want = 3 if triclinic else 2
        try:
            vals = [float(t) for t in toks]
        except ValueError:
            vals = None
        if vals is None or len(vals) != want or not all(math.isfinite(v) for v in vals):
            raise DumpFormatError(path, f"box bounds line should hold {want} numbers, got {raw.strip()!r}",
                                  frame=k, step=step, line=line0 + j,
                                  hint="the header is damaged; cut this frame off or regenerate the dump")
        if vals[0] > vals[1]:
            raise DumpFormatError(path, f"box bounds lo > hi in {raw.strip()!r}", frame=k, step=step,
                                  line=line0 + j, hint="the header is damaged")
        box.append(vals)
    return np.array(box, dtype=float)


class TextDump:
    """Index of a text dump file; subclasses fix the item names and column checks.

    ``allow_truncated=True`` drops an incomplete last frame with a warning instead of raising.
    """
    count_item = b"ITEM: NUMBER OF ATOMS"
    rows_item = b"ITEM: ATOMS"
    kind = "dump custom"
    allow_empty = False

    def __init__(self, path, allow_truncated: bool = False):
        self.path = os.fspath(path)
        self.allow_truncated = allow_truncated
        self.frames: list[FrameInfo] = []
        self._build_index()

    # -- index ---------------------------------------------------------------------------------------
    def _err(self, what, *, frame=None, step=None, line=None, hint=None):
        return DumpFormatError(self.path, what, frame=frame, step=step, line=line, hint=hint)

    def _build_index(self):
        size = os.path.getsize(self.path)
        if size == 0:
            raise self._err(f"empty file, no {self.kind} frame in it",
                            hint="check the dump command wrote to this file (run finished?)")
        with open(self.path, "rb", buffering=0) as fh:
            mm = _Scanner(fh, size)
            pos, line, k = 0, 1, 0
            while pos < size:
                # tolerate trailing blank lines at the end of the file
                if not mm[pos:min(size, pos + 64)].strip() and mm.blank_from(pos):
                    break
                if mm[pos:pos + len(_TIMESTEP)] != _TIMESTEP:
                    snippet = mm[pos:pos + 60].split(b"\n")[0].decode("latin-1")
                    raise self._err(f"expected 'ITEM: TIMESTEP', found {snippet!r}", frame=k, line=line,
                                    hint=f"not a {self.kind} file, or the previous frame has more rows "
                                         "than its header declares")
                info, pos, line = self._read_header(mm, pos, line, k, size)
                self.frames.append(info)
                k += 1
        if not self.frames:
            raise self._err(f"no {self.kind} frame found", hint="the file holds only blank lines")
        self._check_last()

    def _read_header(self, mm, pos, line, k, size):
        start, start_line = pos, line
        hdr = []
        # the header is at most ~10 short lines; read them from one small slice (grown if a line is long)
        p = pos
        head, head_at = mm[pos:pos + 8192], pos
        while True:
            e = head.find(b"\n", p - head_at)
            while e < 0 and head_at + len(head) < size:
                head = head + mm[head_at + len(head):head_at + len(head) + 65536]
                e = head.find(b"\n", p - head_at)
            e = e + head_at if e >= 0 else -1
            if e < 0:
                raise self._err("header ends before its rows item", frame=k, line=line + len(hdr),
                                hint="the file is truncated inside a frame header")
            text = head[p - head_at:e - head_at].decode("latin-1").rstrip("\r")
            hdr.append(text)
            p = e + 1
            if text.startswith(self.rows_item.decode()):
                break
            if len(hdr) > 12:
                raise self._err(f"no '{self.rows_item.decode()}' line in the frame header", frame=k,
                                line=start_line, hint=f"not a {self.kind} file?")
        step = None
        try:
            step = int(hdr[1].strip())
        except (IndexError, ValueError):
            raise self._err(f"timestep is not an integer: {hdr[1:2]!r}", frame=k, line=start_line + 1,
                            hint="the header is damaged") from None
        i = 2
        if hdr[i].startswith("ITEM: LABEL"):
            i += 2
        cnt = self.count_item.decode()
        if not hdr[i].startswith(cnt):
            raise self._err(f"expected '{cnt}', found {hdr[i]!r}", frame=k, step=step, line=start_line + i,
                            hint=f"not a {self.kind} file? (dump local says ENTRIES, dump custom ATOMS)")
        try:
            n = int(hdr[i + 1].strip())
            if n < 0:
                raise ValueError
        except ValueError:
            raise self._err(f"row count is not a non-negative integer: {hdr[i + 1]!r}", frame=k, step=step,
                            line=start_line + i + 1, hint="the header is damaged") from None
        i += 2
        if not hdr[i].startswith("ITEM: BOX BOUNDS"):
            raise self._err(f"expected 'ITEM: BOX BOUNDS', found {hdr[i]!r}", frame=k, step=step,
                            line=start_line + i, hint="the header is damaged")
        btoks = hdr[i].split()[3:]
        triclinic = btoks[:3] == ["xy", "xz", "yz"]
        boundary = tuple(btoks[3:] if triclinic else btoks)
        box = _parse_box(self.path, hdr[i + 1:i + 4], start_line + i + 1, step, k, triclinic)
        i += 4
        if i != len(hdr) - 1:
            raise self._err(f"unexpected header lines {hdr[i:-1]!r}", frame=k, step=step, line=start_line + i,
                            hint="the box bounds should be exactly three lines")
        columns = tuple(hdr[-1].split()[len(self.rows_item.split()):])
        data_offset = p
        data_line = start_line + len(hdr)
        # n rows take at least 2 ncol bytes each (a character and a separator per value), so the next
        # frame cannot start before that: skip it unscanned
        nxt = mm.find(b"\n" + _TIMESTEP, data_offset - 1 + max(0, 2 * len(columns) * n - 1))
        data_end = size if nxt < 0 else nxt + 1
        info = FrameInfo(k, step, n, box, boundary, columns, start, data_offset, data_end, start_line,
                         data_line)
        self._check_header(info)
        if n == 0 and not self.allow_empty:
            raise self._err("frame with no rows (NUMBER OF ATOMS is 0)", frame=k, step=step,
                            line=start_line + 3, hint="drop this frame or dump a group that has atoms")
        return info, data_end, data_line + n

    def _check_header(self, info: FrameInfo):
        first = self.frames[0] if self.frames else info
        if info.columns != first.columns:
            raise self._err(f"columns {list(info.columns)} differ from the first frame's {list(first.columns)}",
                            frame=info.index, step=info.step, line=info.data_line - 1,
                            hint="split the file where the dump command changed")
        if info.boundary != first.boundary or info.box.shape != first.box.shape:
            raise self._err(f"box style {info.boundary} differs from the first frame's {first.boundary}",
                            frame=info.index, step=info.step, line=info.line + 4,
                            hint="inconsistent box lines; split the file where the box style changed")

    def _check_last(self):
        last = self.frames[-1]
        with open(self.path, "rb") as fh:
            fh.seek(last.data_offset)
            block = fh.read(last.data_end - last.data_offset)
        # rows = lines up to the last non-blank byte (found from the tail, without copying the block)
        end = len(block)
        while end > 0:
            tail = block[max(0, end - 4096):end].rstrip(b" \t\r\n")
            if tail:
                end = end - 4096 + len(tail) if end > 4096 else len(tail)
                break
            end -= 4096
        end = max(end, 0)
        rows = block.count(b"\n", 0, end) + 1 if end else 0
        ends_nl = block.find(b"\n", end) >= 0
        complete = rows == last.n and (last.n == 0 or ends_nl)
        if complete:
            return
        cut = "" if ends_nl or not end else " (last row cut mid-line)"
        what = f"truncated last frame: header declares {last.n} rows, the file holds {rows}{cut}"
        if self.allow_truncated and len(self.frames) > 1:
            warnings.warn(str(self._err(what + "; frame dropped", frame=last.index, step=last.step,
                                        line=last.data_line + rows)), stacklevel=3)
            self.frames.pop()
            return
        raise self._err(what, frame=last.index, step=last.step, line=last.data_line + rows,
                        hint="the run is unfinished or was killed; pass allow_truncated=True "
                             "(--allow-truncated) to drop that frame")

    # -- access --------------------------------------------------------------------------------------
    @property
    def steps(self) -> np.ndarray:
        return np.array([f.step for f in self.frames], dtype=np.int64)

    @property
    def columns(self) -> tuple[str, ...]:
        return self.frames[0].columns

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, k: int) -> Frame:
        info = self.frames[k]
        with open(self.path, "rb") as fh:
            return self._read(fh, info)

    def __iter__(self):
        with open(self.path, "rb") as fh:
            for info in self.frames:
                yield self._read(fh, info)

    def names(self, info: FrameInfo) -> tuple[str, ...]:
        """Column names given to the arrays (subclasses map dump local's c_X[i] to meanings)."""
        return info.columns

    def _read(self, fh, info: FrameInfo) -> Frame:
        data = parse_rows(self.path, fh, info, len(info.columns))
        return Frame(info.step, self.names(info), data, info.box, info.boundary, self.path, info.index)
