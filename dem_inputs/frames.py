"""The frame layout of LIGGGHTS dumps, walked in one place (issue 17).

Binary ``dump custom`` (file name ending in .bin; LAMMPS 23 Nov 2013 as in LIGGGHTS-PUBLIC
src/dump_custom.cpp ``header_binary`` / ``write_binary``, native little-endian, no padding), per frame::

    int64 timestep, int64 natoms, int32 triclinic, int32 boundary[3][2], float64 box[6],
    [float64 xy xz yz if triclinic], int32 size_one, int32 nchunks,
    nchunks x (int32 n_values, float64 values[n_values])

Text ``dump custom`` / ``dump local``: each frame starts with a line ``ITEM: TIMESTEP`` followed by the step.

Here: the binary header and chunk walk (``binary_header``, ``binary_chunks``), the per-frame offsets of a
file (``binary_frames``, ``text_frames``), the end of its complete frames (``complete_end``) and the cut at a
step (``cut``). Users: ``compare.io.dump_binary`` (the analysis' reader, which adds its own checks and
messages), ``compare.io._textdump`` (the ``TIMESTEP`` marker; it parses the text headers, which it needs for
the columns and box), and ``dem_inputs.resume`` (cutting a killed run's dumps back to a restart step).
dem_inputs sits below compare: compare may import this module, never the reverse.
"""
from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

__all__ = ["BIN_HEAD", "BIN_TAIL", "BIN_TRI", "TIMESTEP", "BinaryHeader", "FrameLayoutError", "Truncated",
           "binary_chunks", "binary_frames", "binary_header", "complete_end", "cut", "text_frames"]

BIN_HEAD = struct.Struct("<qqi6i6d")      # step, natoms, triclinic, boundary[6], box[6]
BIN_TRI = struct.Struct("<3d")            # xy xz yz, triclinic boxes only
BIN_TAIL = struct.Struct("<ii")           # size_one (values per atom), nchunks (one per writing rank)
_NVAL = struct.Struct("<i")
TIMESTEP = b"ITEM: TIMESTEP"


class FrameLayoutError(ValueError):
    """The bytes are not a LIGGGHTS dump frame (wrong file, or damaged)."""


class Truncated(Exception):
    """The file ends inside a frame (a run killed while it wrote): the frame is not complete."""

    def __init__(self, what: str, step: int | None):
        super().__init__(what)
        self.step = step


@dataclass(frozen=True)
class BinaryHeader:
    offset: int                  # byte offset of the frame
    step: int
    natoms: int
    triclinic: int
    boundary: tuple[int, ...]    # six codes, 0 p 1 f 2 s 3 m
    box: tuple[float, ...]       # xlo xhi ylo yhi zlo zhi [xy xz yz]
    size_one: int
    nchunks: int
    end: int                     # first byte after the header (the first chunk's count)


def binary_header(fh, pos: int, size: int, check=None) -> BinaryHeader:
    """The header of the binary frame at byte ``pos`` of the open file ``fh`` of ``size`` bytes.

    check(step, natoms, triclinic, boundary, box): called on the fixed part before the rest is read, so a
    caller's own message for a damaged header comes before a truncation. Raises Truncated if the file ends
    inside the header."""
    fh.seek(pos)
    raw = fh.read(BIN_HEAD.size)
    if len(raw) < BIN_HEAD.size:
        raise Truncated("header cut", None)
    step, natoms, triclinic, *rest = BIN_HEAD.unpack(raw)
    boundary, box = tuple(rest[:6]), tuple(rest[6:])
    if check is not None:
        check(step, natoms, triclinic, boundary, box)
    if triclinic == 1:
        raw = fh.read(BIN_TRI.size)
        if len(raw) < BIN_TRI.size:
            raise Truncated("header cut", step)
        box = box + BIN_TRI.unpack(raw)
    raw = fh.read(BIN_TAIL.size)
    if len(raw) < BIN_TAIL.size:
        raise Truncated("header cut", step)
    size_one, nchunks = BIN_TAIL.unpack(raw)
    return BinaryHeader(pos, step, natoms, triclinic, boundary, box, size_one, nchunks, fh.tell())


def binary_chunks(fh, head: BinaryHeader, size: int):
    """Yield (byte offset of the doubles, number of doubles) of each chunk of the frame ``head``.

    Raises FrameLayoutError on a count that is negative or not a multiple of size_one, Truncated when a
    chunk runs past the end of the file."""
    p = head.end
    for _ in range(head.nchunks):
        fh.seek(p)
        raw = fh.read(_NVAL.size)
        if len(raw) < _NVAL.size:
            raise Truncated("chunk header cut", head.step)
        (nval,) = _NVAL.unpack(raw)
        if nval < 0 or (head.size_one > 0 and nval % head.size_one):
            raise FrameLayoutError(f"chunk of {nval} values is not a multiple of {head.size_one} columns")
        if p + 4 + 8 * nval > size:
            raise Truncated(f"chunk of {nval} values runs past the end of the file", head.step)
        yield p + 4, nval
        p += 4 + 8 * nval


def _frame_end(fh, head: BinaryHeader, size: int) -> int:
    end = head.end
    for off, nval in binary_chunks(fh, head, size):
        end = off + 8 * nval
    return end


def _plausible(step, natoms, triclinic, boundary, box):
    if triclinic != 0:
        raise FrameLayoutError(f"not a LIGGGHTS binary dump frame (triclinic {triclinic})")


def binary_frames(path) -> list[tuple[int, int]]:
    """(byte offset, step) of every complete frame of a binary dump with an orthogonal box; a frame cut at
    the end of the file (a kill) is left out. Raises FrameLayoutError ("byte N: not a LIGGGHTS binary dump
    frame ...") on anything else."""
    out, size = [], os.path.getsize(path)
    with open(path, "rb") as fh:
        off = 0
        while off + BIN_HEAD.size + BIN_TAIL.size <= size:
            try:
                head = binary_header(fh, off, size, _plausible)
                if head.nchunks < 1:
                    raise FrameLayoutError(f"not a LIGGGHTS binary dump frame ({head.nchunks} chunks)")
                end = _frame_end(fh, head, size)
            except Truncated:
                return out
            except FrameLayoutError as e:
                raise FrameLayoutError(f"{path}: byte {off}: {e}") from None
            out.append((off, head.step))
            off = end
    return out


def text_frames(path) -> list[tuple[int, int]]:
    """(byte offset, step) of every frame of a text dump (``ITEM: TIMESTEP`` blocks). A step line cut by a
    kill is read as far as it goes; a marker not followed by an integer raises FrameLayoutError."""
    out, off, want = [], 0, None
    with open(path, "rb") as fh:
        for line in fh:
            if want is not None:
                try:
                    out.append((want, int(line)))
                except ValueError:
                    raise FrameLayoutError(f"{path}: byte {want}: ITEM: TIMESTEP not followed by a step") from None
                want = None
            elif line.startswith(TIMESTEP):
                want = off
            off += len(line)
    return out


def complete_end(path, binary: bool, frames: list[tuple[int, int]]) -> int:
    """Byte length of the complete frames of a dump: the end of the last frame of ``frames`` (binary: a frame
    cut by a kill is not in ``binary_frames``); a text dump's whole file (its frames are cut again at a step
    before use, ``cut``)."""
    size = os.path.getsize(path)
    if not binary or not frames:
        return size if not binary else 0
    with open(path, "rb") as fh:
        return _frame_end(fh, binary_header(fh, frames[-1][0], size), size)


def cut(path, frames: list[tuple[int, int]], keep_upto: int, keep_equal: bool) -> int:
    """Truncate ``path`` at its first frame after step keep_upto (or at keep_upto when not keep_equal);
    returns the frames kept."""
    at = next((off for off, s in frames if s > keep_upto or (s == keep_upto and not keep_equal)), None)
    if at is None:
        return len(frames)
    with open(Path(path), "r+b") as fh:
        fh.truncate(at)
    return sum(1 for off, _ in frames if off < at)
