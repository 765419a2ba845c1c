"""Reader of LIGGGHTS ``dump custom`` binary files (file name ending in ``.bin``).

Layout of LAMMPS 23 Nov 2013 as in LIGGGHTS-PUBLIC src/dump_custom.cpp ``header_binary`` and
``write_binary``, native byte order (little-endian on every machine we run), no padding::

    int64 timestep, int64 natoms, int32 triclinic, int32 boundary[3][2],
    float64 xlo xhi ylo yhi zlo zhi, [float64 xy xz yz if triclinic],
    int32 size_one (columns per atom), int32 nchunks (one per writing rank),
    nchunks x (int32 n_values, float64 values[n_values])          (n_values = rows * size_one)

Column names are not in the file: they come from meta.json or the caller (``columns=``).
Later LAMMPS versions (2019+) start with a negative number and a magic string; those are refused
with a clear message rather than misread.
"""
from __future__ import annotations

import os
import struct
import warnings
from dataclasses import dataclass

import numpy as np

from dem_inputs import frames

from compare.io._textdump import Frame
from compare.io.errors import DumpFormatError

__all__ = ["BinaryFrameInfo", "DumpCustomBinary", "write_dump_binary"]

_HEAD, _TAIL = frames.BIN_HEAD, frames.BIN_TAIL     # the layout, walked once in dem_inputs.frames
_BOUNDARY = {0: "p", 1: "f", 2: "s", 3: "m"}


@dataclass(frozen=True)
class BinaryFrameInfo:
    index: int
    step: int
    n: int
    box: np.ndarray
    boundary: tuple[str, ...]
    size_one: int
    chunks: tuple[tuple[int, int], ...]     # (byte offset of the doubles, number of doubles) per rank
    offset: int


class DumpCustomBinary:
    """Index over a binary dump custom file; same access as the text reader (len, [k], iteration)."""
    kind = "dump custom binary"

    def __init__(self, path, columns, allow_truncated: bool = False):
        self.path = os.fspath(path)
        if not columns:
            raise ValueError(f"{self.path}: a binary dump does not name its columns; give columns= "
                             "(meta.json dumps.particles.columns or --columns id,type,x,...)")
        self._columns = tuple(columns)
        self.allow_truncated = allow_truncated
        self.frames: list[BinaryFrameInfo] = []
        self._build_index()

    def _err(self, what, **kw):
        return DumpFormatError(self.path, what, **kw)

    def _build_index(self):
        size = os.path.getsize(self.path)
        if size == 0:
            raise self._err("empty file, no binary dump frame in it",
                            hint="check the dump command wrote to this file (run finished?)")
        with open(self.path, "rb") as fh:
            pos, k = 0, 0
            while pos < size:
                try:
                    info = self._read_header(fh, pos, k, size)
                except _Truncated as t:
                    what = f"truncated last frame ({t}) at byte {pos}"
                    if self.allow_truncated and self.frames:
                        warnings.warn(str(self._err(what + "; frame dropped", frame=k, step=t.step)),
                                      stacklevel=3)
                        break
                    raise self._err(what, frame=k, step=t.step,
                                    hint="the run is unfinished or was killed; pass allow_truncated=True "
                                         "(--allow-truncated) to drop that frame") from None
                self.frames.append(info)
                last = info.chunks[-1] if info.chunks else None
                pos = last[0] + 8 * last[1] if last else fh.tell()
                k += 1

    def _read_header(self, fh, pos, k, size) -> BinaryFrameInfo:
        """One frame's header and chunks, walked by dem_inputs.frames; checked and named here."""

        def check(step, natoms, triclinic, bnd, box):
            if step < 0 or triclinic not in (0, 1) or any(b not in _BOUNDARY for b in bnd):
                hint = ("this looks like a newer LAMMPS binary dump (magic string header), not LIGGGHTS/LAMMPS "
                        "2013; convert it with that LAMMPS' tools/binary2txt" if step < 0 else
                        "not a LIGGGHTS binary dump custom file (wrong file, or the previous frame is damaged)")
                raise self._err(f"implausible binary header (timestep {step}, triclinic {triclinic}, "
                                f"boundary {bnd}) at byte {pos}", frame=k, hint=hint)

        try:
            head = frames.binary_header(fh, pos, size, check)
        except frames.Truncated as t:
            raise _Truncated(str(t), t.step) from None
        step, natoms, bnd = head.step, head.natoms, head.boundary
        box = np.array(head.box[:6], dtype=float).reshape(3, 2)
        if head.triclinic:
            box = np.column_stack([box, head.box[6:]])
        if not np.isfinite(box).all() or (box[:, 0] > box[:, 1]).any():
            raise self._err(f"inconsistent box bounds {box.tolist()}", frame=k, step=step,
                            hint="the header is damaged")
        size_one, nchunks = head.size_one, head.nchunks
        if size_one != len(self._columns):
            raise self._err(f"the file has {size_one} values per atom but {len(self._columns)} columns are "
                            f"declared ({list(self._columns)})", frame=k, step=step,
                            hint="fix the columns in meta.json / --columns to match the dump command")
        if nchunks < 1 or natoms < 0:
            raise self._err(f"implausible header: {natoms} atoms in {nchunks} chunks", frame=k, step=step,
                            hint="the file is damaged")
        try:
            chunks = tuple(frames.binary_chunks(fh, head, size))
        except frames.Truncated as t:
            raise _Truncated(str(t), t.step) from None
        except frames.FrameLayoutError as e:
            raise self._err(str(e), frame=k, step=step, hint="the file is damaged") from None
        total = sum(nval for _, nval in chunks) // size_one
        if total != natoms:
            raise self._err(f"header declares {natoms} atoms, the chunks hold {total}", frame=k, step=step,
                            hint="the file is damaged")
        if natoms == 0:
            raise self._err("frame with no rows (0 atoms)", frame=k, step=step,
                            hint="drop this frame or dump a group that has atoms")
        boundary = tuple(_BOUNDARY[bnd[2 * i]] + _BOUNDARY[bnd[2 * i + 1]] for i in range(3))
        return BinaryFrameInfo(k, step, natoms, box, boundary, size_one, chunks, pos)

    @property
    def steps(self) -> np.ndarray:
        return np.array([f.step for f in self.frames], dtype=np.int64)

    @property
    def columns(self) -> tuple[str, ...]:
        return self._columns

    def __len__(self):
        return len(self.frames)

    def __getitem__(self, k) -> Frame:
        with open(self.path, "rb") as fh:
            return self._read(fh, self.frames[k])

    def __iter__(self):
        with open(self.path, "rb") as fh:
            for info in self.frames:
                yield self._read(fh, info)

    def _read(self, fh, info: BinaryFrameInfo) -> Frame:
        data = np.empty(info.n * info.size_one, dtype="<f8")
        view, at = memoryview(data).cast("B"), 0
        for off, nval in info.chunks:
            fh.seek(off)
            got = fh.readinto(view[at:at + 8 * nval])
            if got != 8 * nval:
                raise self._err("file shrank while reading", frame=info.index, step=info.step)
            at += 8 * nval
        data = data.reshape(info.n, info.size_one)
        # one cheap reduction first (NaN and inf propagate through a sum); the exact scan only if it trips
        if not np.isfinite(np.add.reduce(data, axis=None)) and not np.isfinite(data).all():
            row, col = np.argwhere(~np.isfinite(data))[0]
            raise self._err(f"NaN or infinite value in column {self._columns[col]!r} of atom row {row}",
                            frame=info.index, step=info.step,
                            hint="the simulation blew up before this frame; use frames before it")
        return Frame(info.step, self._columns, data, info.box, info.boundary, self.path, info.index)


class _Truncated(Exception):
    def __init__(self, what, step):
        super().__init__(what)
        self.step = step


def write_dump_binary(fh, step: int, data: np.ndarray, box, boundary=(1, 1, 1, 1, 1, 1), nchunks: int = 1):
    """Write one frame in the 2013 layout (tests and benchmarks; mirrors header_binary/write_binary)."""
    data = np.ascontiguousarray(data, dtype="<f8")
    n, size_one = data.shape
    box = np.asarray(box, dtype=float).reshape(3, 2)
    fh.write(_HEAD.pack(step, n, 0, *boundary, *box.ravel()))
    fh.write(_TAIL.pack(size_one, nchunks))
    for part in np.array_split(data, nchunks):
        fh.write(struct.pack("<i", part.size))
        fh.write(part.tobytes())
