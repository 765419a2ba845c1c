"""Text rows of one dump frame to numbers: the numba row kernel (compare.io._rowparse), else pandas' C parser
over a bounded window of the file, and a line-by-line pass that names the bad line when either fails."""
from __future__ import annotations

import csv
import io
import math
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from compare.io import _rowparse
from compare.io.errors import DumpFormatError, is_number

if TYPE_CHECKING:
    from compare.io._textdump import FrameInfo


class _Window:
    """File-like view of [start, end) of an open file: the C parser pulls it in its own small chunks, so
    the frame's text is never held whole (peak memory about two frame arrays instead of three)."""

    def __init__(self, fh, start, end):
        fh.seek(start)
        self.fh, self.left = fh, end - start

    def read(self, n=-1):
        n = self.left if n is None or n < 0 or n > self.left else n
        self.left -= n
        return self.fh.read(n)


def parse_rows(path, fh, info: FrameInfo, ncol: int) -> np.ndarray:
    """(n, ncol) float64 from the rows of one frame in an open file; DumpFormatError names the bad line.

    The compiled numba kernel when it is available (compare.io._rowparse), else pandas' C parser; either
    way a frame that is not n well-formed rows goes to the exact pass that names the bad line."""
    if info.n and _rowparse.available():
        data = _rowparse.parse_file_range(fh, info.data_offset, info.data_end, info.n, ncol)
        if data is not None:
            return data
        fh.seek(info.data_offset)
        return _diagnose(path, fh.read(info.data_end - info.data_offset), info, ncol)
    if info.n:
        data = _fast(_Window(fh, info.data_offset, info.data_end), info.n, ncol)
        if data is not None:
            return data
    fh.seek(info.data_offset)
    block = fh.read(info.data_end - info.data_offset)
    return _diagnose(path, block, info, ncol) if info.n else parse_block(path, block, info, ncol)


def _fast(source, n, ncol):
    # Fast path, LIGGGHTS' own layout (single spaces, a trailing space on every row): parse ncol + 1 fields
    # per row, so the trailing one must be empty (NaN). The C parser raises on a row with too many fields;
    # a short row leaves a NaN in a data column; a non-numeric field raises; blank lines shorten the table.
    # Any of these (and rows without the trailing space, or NaN/inf in the file) drops to the exact pass.
    try:
        # only '' is NA and quoting is off: measured 10-20 % less CPU than the defaults on these files
        df = pd.read_csv(source, sep=" ", header=None, names=list(range(ncol + 1)),
                         dtype=np.float64, engine="c", keep_default_na=False, na_values=[""],
                         quoting=csv.QUOTE_NONE, doublequote=False)
        if len(df) != n or not np.isnan(df[ncol].to_numpy()).all():
            return None
        # columns copied one by one into a column-major block, so each column is contiguous for the
        # observables (as fast as DataFrame.to_numpy(), measured)
        out = np.empty((ncol, n))
        for i in range(ncol):
            out[i] = df[i].to_numpy()
        data = out.T
        if np.isfinite(out).all():
            return data
    except (ValueError, pd.errors.ParserError):
        pass
    return None


def parse_block(path, block: bytes, info: FrameInfo, ncol: int) -> np.ndarray:
    """(n, ncol) float64 from the rows of one frame; raises DumpFormatError naming the first bad line."""
    n = info.n
    if n == 0:
        if block.strip():
            return _diagnose(path, block, info, ncol)
        return np.empty((0, ncol))
    data = _rowparse.parse_rows(block, n, ncol) if _rowparse.available() else _fast(io.BytesIO(block), n, ncol)
    if data is not None:
        return data
    return _diagnose(path, block, info, ncol)


def _diagnose(path, block: bytes, info: FrameInfo, ncol: int) -> np.ndarray:
    """Slow exact pass: returns the data if every row is sound (foreign layouts), else names the line."""
    lines = block.split(b"\n")
    if lines and lines[-1].strip() == b"":
        lines.pop()
    rows = []
    for j, raw in enumerate(lines):
        toks = raw.split()
        line = info.data_line + j
        if len(toks) != ncol:
            if j >= info.n:
                what = f"more rows than the {info.n} the header declares"
            else:
                what = f"row has {len(toks)} fields, the header declares {ncol} ({' '.join(info.columns)})"
            raise DumpFormatError(path, what + f": {raw[:80].decode('latin-1')!r}", frame=info.index,
                                  step=info.step, line=line,
                                  hint="the file is damaged or the header does not describe the rows")
        try:
            vals = [float(t) for t in toks]
        except ValueError:
            bad = next(t for t in toks if not is_number(t))
            raise DumpFormatError(path, f"non-numeric field {bad.decode('latin-1')!r}", frame=info.index,
                                  step=info.step, line=line, hint="the file is damaged") from None
        if not all(math.isfinite(v) for v in vals):
            col = info.columns[next(i for i, v in enumerate(vals) if not math.isfinite(v))]
            raise DumpFormatError(path, f"NaN or infinite value in column {col!r}", frame=info.index,
                                  step=info.step, line=line,
                                  hint="the simulation blew up before this frame; use frames before it")
        rows.append(vals)
    if len(rows) > info.n:
        raise DumpFormatError(path, f"more rows ({len(rows)}) than the {info.n} the header declares",
                              frame=info.index, step=info.step, line=info.data_line + info.n,
                              hint="the header's row count is wrong or frames were concatenated badly")
    if len(rows) < info.n:
        raise DumpFormatError(path, f"header declares {info.n} rows, the frame holds {len(rows)}",
                              frame=info.index, step=info.step, line=info.data_line + len(rows),
                              hint="the frame is truncated or its header is wrong")
    return np.array(rows, dtype=np.float64).reshape(len(rows), ncol)

