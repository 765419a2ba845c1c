"""Reader of LIGGGHTS ``dump custom`` text files (``dump ID group custom N file id type x y z ...``).

Layout: src/dump_custom.cpp ``header_item``; rows are written with ``%d `` / ``%g `` (one trailing space).
Atoms come in any order (one block per rank, unsorted unless ``dump_modify sort``): use
``frame.sorted_by("id")`` or align by id.

    >>> dump = DumpCustomText("dump/particles.txt")
    >>> len(dump), dump.steps[:3], dump.columns
    >>> frame = dump[-1]                     # random access through the frame index
    >>> for frame in dump: frame["x"]        # streaming, one frame in memory
"""
from __future__ import annotations

from compare.io._textdump import Frame, FrameInfo, TextDump

__all__ = ["DumpCustomText", "Frame", "FrameInfo"]


class DumpCustomText(TextDump):
    """Index over a dump custom text file.

    columns: the names the caller expects (e.g. from meta.json); a header that disagrees is an error.
    allow_truncated: drop an incomplete last frame with a warning instead of raising.
    """
    count_item = b"ITEM: NUMBER OF ATOMS"
    rows_item = b"ITEM: ATOMS"
    kind = "dump custom"
    allow_empty = False

    def __init__(self, path, columns=None, allow_truncated: bool = False):
        self.declared = tuple(columns) if columns else None
        super().__init__(path, allow_truncated=allow_truncated)

    def _check_header(self, info: FrameInfo):
        if self.declared is not None and info.columns != self.declared:
            raise self._err(f"header columns {list(info.columns)} disagree with the declared columns "
                            f"{list(self.declared)}", frame=info.index, step=info.step, line=info.data_line - 1,
                            hint="fix the columns in meta.json / --columns, or check that this is the right file")
        super()._check_header(info)
