"""Reader of ``fix print ... file F`` (and other whitespace-separated time series such as thermo blocks).

A fix print file holds an optional ``title`` line (``# time step ...`` by default ``# Fix print output
for fix ID``), then one line per print with the numbers the print string expanded to. Restarted runs that
``append`` may repeat the title; comment lines (``#``) anywhere are skipped.
Column names come from ``columns=`` (meta.json), else from a ``#`` title whose word count matches.
"""
from __future__ import annotations

import math
import os

import numpy as np
import pandas as pd

from compare.io.errors import DumpFormatError, is_number

__all__ = ["read_fix_print"]


def read_fix_print(path, columns=None, allow_truncated: bool = False) -> pd.DataFrame:
    """All rows of a fix print file as a DataFrame (float64 columns; 'step' as int64 when present).

    Every data line must have the same number of numeric fields; a last line cut mid-way is an error
    (or dropped with allow_truncated). Errors name the file and line.
    """
    path = os.fspath(path)
    with open(path, "rb") as fh:
        text = fh.read()
    if not text.strip():
        raise DumpFormatError(path, "empty file, no fix print rows", hint="did the run reach the first print?")
    title, rows, lines_no = None, [], []
    lines = text.split(b"\n")
    ends_nl = text.endswith(b"\n")
    ncol = None
    for j, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith(b"#"):
            if title is None:
                title = s.lstrip(b"#").decode("latin-1").split()
            continue
        toks = s.split()
        last_line = j == len(lines) or (j == len(lines) - 1 and not lines[-1].strip() and not ends_nl)
        try:
            vals = [float(t) for t in toks]
        except ValueError:
            bad = next(t for t in toks if not is_number(t)).decode("latin-1")
            if last_line and not ends_nl and allow_truncated and rows:
                break
            raise DumpFormatError(path, f"non-numeric field {bad!r} in {s[:80].decode('latin-1')!r}", line=j,
                                  hint="only numbers may appear on data lines; comment lines start with #"
                                  ) from None
        if ncol is None:
            ncol = len(vals)
        if len(vals) != ncol:
            if last_line and not ends_nl:
                if allow_truncated:
                    break
                raise DumpFormatError(path, f"truncated last line: {len(vals)} fields, earlier lines have "
                                      f"{ncol}", line=j, hint="the run was cut off; pass allow_truncated=True")
            raise DumpFormatError(path, f"{len(vals)} fields where earlier lines have {ncol}", line=j,
                                  hint="the print string changed mid-file; split the file there")
        if not all(math.isfinite(v) for v in vals):
            raise DumpFormatError(path, f"NaN or infinite value in {s[:80].decode('latin-1')!r}", line=j,
                                  hint="the simulation blew up; use the rows before this line")
        rows.append(vals)
        lines_no.append(j)
    if not rows:
        raise DumpFormatError(path, "no data rows, only comments", hint="did the run reach the first print?")
    if columns:
        names = list(columns)
    elif title is not None and len(title) == ncol:
        names = title
    else:
        names = [f"c{i + 1}" for i in range(ncol)]
    if len(names) != ncol:
        raise DumpFormatError(path, f"{ncol} fields per line but {len(names)} columns declared ({names})",
                              line=lines_no[0], hint="fix the columns in meta.json / --columns")
    df = pd.DataFrame(np.array(rows, dtype=np.float64), columns=names)
    if "step" in df:
        df["step"] = df["step"].round().astype(np.int64)
    return df

