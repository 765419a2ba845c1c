"""Errors raised by the readers: every message names the file, the frame (timestep) and the line."""
from __future__ import annotations


class DumpFormatError(ValueError):
    """A LIGGGHTS output file that cannot be read as declared.

    ``str(err)`` reads ``<file>: frame <k> (timestep <step>), line <n>: <what> -- <what to do>``;
    the parts are also attributes so callers can act on them.
    """

    def __init__(self, path, what: str, *, frame: int | None = None, step: int | None = None,
                 line: int | None = None, hint: str | None = None):
        self.path = str(path)
        self.what = what
        self.frame = frame
        self.step = step
        self.line = line
        self.hint = hint
        where = [self.path]
        if frame is not None or step is not None:
            f = f"frame {frame}" if frame is not None else "frame"
            where.append(f"{f} (timestep {step})" if step is not None else f)
        if line is not None:
            where.append(f"line {line}")
        msg = ", ".join(where) + ": " + what
        if hint:
            msg += " -- " + hint
        super().__init__(msg)


def is_number(token: bytes) -> bool:
    """Whether a dump field parses as a number (used to name the first bad field in an error)."""
    try:
        float(token)
        return True
    except ValueError:
        return False
