"""Frames of several dump files (globs, restarts, one file per frame) as one series ordered by timestep."""
from __future__ import annotations

import glob
import os
import warnings

import numpy as np

from compare.io.dump_binary import DumpCustomBinary
from compare.io.dump_custom import DumpCustomText
from compare.io.dump_local import DumpLocal

__all__ = ["FrameSeries", "expand_paths", "open_contacts", "open_dump", "open_particles"]


def expand_paths(patterns) -> list[str]:
    """Files named or matched by globs, in the given order, each once; a pattern matching nothing is an error."""
    out = []
    for p in [patterns] if isinstance(patterns, (str, os.PathLike)) else patterns:
        p = os.fspath(p)
        hits = sorted(glob.glob(p)) if glob.has_magic(p) else [p]
        if not hits:
            raise FileNotFoundError(f"{p}: no file matches this pattern")
        for h in hits:
            if not os.path.isfile(h):
                raise FileNotFoundError(f"{h}: no such file")
            if h not in out:
                out.append(h)
    return out


def open_dump(path, fmt: str | None = None, columns=None, keywords=None, allow_truncated=False):
    """A reader for one file: fmt is 'custom_text' | 'custom_bin' | 'local' (meta.json's names) or
    None to guess ('.bin' -> binary; a first header saying ENTRIES -> local; else custom text)."""
    path = os.fspath(path)
    if fmt is None:
        if path.endswith(".bin"):
            fmt = "custom_bin"
        else:
            with open(path, "rb") as fh:
                head = fh.read(4096)
            fmt = "local" if b"ITEM: NUMBER OF ENTRIES" in head else "custom_text"
    if fmt == "custom_bin":
        return DumpCustomBinary(path, columns, allow_truncated=allow_truncated)
    if fmt == "custom_text":
        return DumpCustomText(path, columns, allow_truncated=allow_truncated)
    if fmt == "local":
        return DumpLocal(path, keywords=keywords, columns=columns, allow_truncated=allow_truncated)
    raise ValueError(f"{path}: unknown dump format {fmt!r} (custom_text, custom_bin, local)")


class FrameSeries:
    """Frames of many readers ordered by timestep; a step present in several files is kept once (first
    file wins, with a warning: restarts rewrite their first step). Streaming: one frame in memory."""

    def __init__(self, readers):
        self.readers = list(readers)
        if not self.readers:
            raise ValueError("no dump files given")
        cols = {tuple(r.columns) for r in self.readers}
        if len(cols) > 1:
            raise ValueError("the dump files have different columns: " +
                             "; ".join(f"{r.path}: {list(r.columns)}" for r in self.readers))
        entries, seen, dups = [], {}, []
        for i, r in enumerate(self.readers):
            for k, s in enumerate(r.steps.tolist()):
                if s in seen:
                    dups.append(f"{s} ({self.readers[seen[s][0]].path} and {r.path} frame {k})")
                    continue
                seen[s] = (i, k)
                entries.append((s, i, k))
        if dups:
            warnings.warn(f"{len(dups)} timestep(s) appear in more than one file, the first is used: "
                          + ", ".join(dups[:5]) + (" ..." if len(dups) > 5 else ""), stacklevel=3)
        entries.sort()
        self._entries = entries

    @property
    def steps(self) -> np.ndarray:
        return np.array([e[0] for e in self._entries], dtype=np.int64)

    @property
    def columns(self):
        return self.readers[0].columns

    def __len__(self):
        return len(self._entries)

    def __getitem__(self, k):
        _, i, kk = self._entries[k]
        return self.readers[i][kk]

    def __iter__(self):
        for _, i, kk in self._entries:
            yield self.readers[i][kk]

    def at_step(self, step: int):
        """The frame at exactly this timestep (KeyError if absent)."""
        idx = np.searchsorted(self.steps, step)
        if idx >= len(self) or self._entries[idx][0] != step:
            raise KeyError(f"no frame at timestep {step} in {[r.path for r in self.readers]}")
        return self[int(idx)]


def open_particles(paths, columns=None, fmt=None, allow_truncated=False) -> FrameSeries:
    return FrameSeries(open_dump(p, fmt, columns=columns, allow_truncated=allow_truncated)
                       for p in expand_paths(paths))


def open_contacts(paths, keywords=None, columns=None, allow_truncated=False) -> FrameSeries:
    return FrameSeries(open_dump(p, "local", columns=columns, keywords=keywords,
                                 allow_truncated=allow_truncated) for p in expand_paths(paths))
