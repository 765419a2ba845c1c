"""Reader for LIGGGHTS' log / screen output (``log.liggghts``, ``screen.txt``).

One parser serves both uses: the runner feeds it lines as LIGGGHTS writes them (live progress and failure
detection), the analysis reads a finished log with :func:`read_log`. It understands

- the version banner ``LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, ...)``;
- the deck's phase markers ``PHASE_BEGIN <name> kind=.. drive=.. steps=.. step_start=.. step_end=..`` /
  ``PHASE_END <name>`` and ``PROTOCOL_DONE`` (written by ``dem_inputs.deck``);
- thermo blocks (a header line starting with ``Step``, numeric rows) and ``Loop time of T on P procs for
  N steps with A atoms``;
- ``WARNING`` lines (timestep warnings of check/timestep/gran counted apart), ``ERROR`` lines and
  ``Lost atoms`` errors.

Pure parsing: :class:`LogState` holds no file handles; :func:`read_log` is the only function with I/O.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

THERMO_NAME_WIDTH = 8      # LIGGGHTS prints thermo names cut to this many characters
_VERSION = re.compile(r"^LIGGGHTS \(Version (?P<v>[^,)]+)")
_PHASE_BEGIN = re.compile(r"^PHASE_BEGIN (?P<name>\S+)(?P<rest>.*)$")
_PHASE_END = re.compile(r"^PHASE_END (?P<name>\S+)")
_KV = re.compile(r"(\w+)=(\S+)")
_LOOP = re.compile(r"^Loop time of (?P<t>\S+) on (?P<p>\d+) procs for (?P<n>\d+) steps with (?P<a>\d+) atoms")
_TIMING = re.compile(r"^(?P<what>Pair|Neigh|Comm|Outpt|Other|Modify)\s+time \(%\) = (?P<t>\S+)")
_LOST = re.compile(r"Lost atoms: original (?P<orig>\d+) current (?P<cur>\d+)")
_TIMESTEP_WARNING = re.compile(r"time-step is .* of (rayleigh|hertz) time|time step too large|time step way too large")
_GRID = re.compile(r"^(?P<px>\d+) by (?P<py>\d+) by (?P<pz>\d+) MPI processor grid")
_ERROR = re.compile(r"^(ERROR|ERROR on proc \d+)\b|^\[.*\] \*\*\* An error|MPI_ABORT was invoked")


class LogError(ValueError):
    """A log line that does not parse as what it claims to be; names the source and line."""


@dataclass
class Phase:
    name: str
    kind: str = ""
    drive: int = 0
    steps: int = 0
    step_start: int = 0
    step_end: int = 0
    index: int = 0
    of: int = 0
    loop_time_s: float | None = None     # LIGGGHTS' own "Loop time" of this phase's run
    atoms: int | None = None
    ended: bool = False
    timing: dict[str, float] = field(default_factory=dict)   # LIGGGHTS' breakdown: Pair, Neigh, Comm, Outpt, Other (s)
    thermo: list[list[float]] = field(default_factory=list)
    thermo_columns: list[str] = field(default_factory=list)


@dataclass
class LogState:
    """Everything parsed so far; :meth:`feed` adds lines (a live log) and keeps the state consistent."""

    source: str = "<log>"
    version: str | None = None
    phases: list[Phase] = field(default_factory=list)
    warnings: list[tuple[int, str]] = field(default_factory=list)
    timestep_warnings: list[tuple[int, str]] = field(default_factory=list)
    errors: list[tuple[int, str]] = field(default_factory=list)
    lost_atoms: tuple[int, int] | None = None
    processor_grid: tuple[int, int, int] | None = None
    protocol_done: bool = False
    last_step: int | None = None
    lineno: int = 0
    _columns: list[str] | None = None

    # -- feeding ---------------------------------------------------------------------------------------
    def feed(self, text: str) -> None:
        for line in text.splitlines():
            self.feed_line(line)

    def feed_line(self, line: str) -> None:
        self.lineno += 1
        s = line.strip()
        if not s:
            return
        if self.version is None and (m := _VERSION.match(s)):
            self.version = m.group("v").strip()
            return
        if self.processor_grid is None and (m := _GRID.match(s)):
            self.processor_grid = (int(m.group("px")), int(m.group("py")), int(m.group("pz")))
            return
        if m := _PHASE_BEGIN.match(s):
            kv = dict(_KV.findall(m.group("rest")))
            try:
                ph = Phase(name=m.group("name"), kind=kv.get("kind", ""), drive=int(kv.get("drive", 0)),
                           steps=int(kv.get("steps", 0)), step_start=int(kv.get("step_start", 0)),
                           step_end=int(kv.get("step_end", 0)), index=int(kv.get("index", 0)),
                           of=int(kv.get("of", 0)))
            except ValueError:
                raise LogError(f"{self.source}:{self.lineno}: bad PHASE_BEGIN marker: {s!r}") from None
            self.phases.append(ph)
            self._columns = None
            return
        if m := _PHASE_END.match(s):
            ph = self.current
            if ph is None or ph.name != m.group("name"):
                raise LogError(f"{self.source}:{self.lineno}: PHASE_END {m.group('name')} without its PHASE_BEGIN")
            ph.ended = True
            return
        if s == "PROTOCOL_DONE":
            self.protocol_done = True
            return
        if m := _LOOP.match(s):
            self._columns = None
            if self.current is not None:
                # A phase may run in pieces (periodic restarts between them): its loop time is their sum.
                self.current.loop_time_s = (self.current.loop_time_s or 0.0) + float(m.group("t"))
                self.current.atoms = int(m.group("a"))
            return
        if (m := _TIMING.match(s)) and self.current is not None:
            what = m.group("what")
            self.current.timing[what] = self.current.timing.get(what, 0.0) + float(m.group("t"))
            return
        if s.startswith("Step ") or s == "Step":
            self._columns = s.split()
            if self.current is not None:
                self.current.thermo_columns = self._columns
            return
        if self._columns is not None:
            parts = s.split()
            if len(parts) == len(self._columns) and _is_number(parts[0]) and parts[0].lstrip("-").isdigit():
                try:
                    row = [float(x) for x in parts]
                except ValueError:
                    row = None
                if row is not None:
                    self.last_step = int(row[0])
                    if self.current is not None:
                        self.current.thermo.append(row)
                    return
        if "Lost atoms" in s and (m := _LOST.search(s)):
            self.lost_atoms = (int(m.group("orig")), int(m.group("cur")))
        if s.startswith("WARNING"):
            self.warnings.append((self.lineno, s))
            if _TIMESTEP_WARNING.search(s):
                self.timestep_warnings.append((self.lineno, s))
        elif _ERROR.search(s):
            self.errors.append((self.lineno, s))

    # -- views -----------------------------------------------------------------------------------------
    @property
    def current(self) -> Phase | None:
        return self.phases[-1] if self.phases else None

    def progress(self) -> dict:
        """Phase, steps done of the phase and of the protocol (from the markers and thermo rows)."""
        ph = self.current
        if ph is None:
            return {"phase": None, "index": 0, "of": 0, "step": self.last_step, "phase_done": 0, "phase_steps": 0,
                    "total_done": 0}
        step = self.last_step if self.last_step is not None else ph.step_start
        done = min(max(step - ph.step_start, 0), ph.steps) if not ph.ended else ph.steps
        return {"phase": ph.name, "index": ph.index, "of": ph.of, "step": step, "phase_done": done,
                "phase_steps": ph.steps, "total_done": ph.step_start + done}

    def thermo_column(self, name: str) -> list[tuple[int, float]]:
        """(step, value) of a thermo column over all phases; name as in the deck (LIGGGHTS prints a name
        without its ``c_``/``v_``/``f_`` and cut to 8 characters, e.g. ``c_overlap_max`` as ``overlap_``): the
        exact name first, then the cut one (never a shorter other column: ``KinEng`` is not ``v_ke_grain``)."""
        out = []
        bare = re.sub(r"^[cvf]_", "", name)
        for ph in self.phases:
            cols = ph.thermo_columns
            idx = next((i for i, c in enumerate(cols) if c in (name, bare)), None)
            if idx is None:
                idx = next((i for i, c in enumerate(cols) if len(c) == THERMO_NAME_WIDTH and bare.startswith(c)),
                           None)
            if idx is None:
                continue
            out.extend((int(r[0]), r[idx]) for r in ph.thermo)
        return out


def _is_number(x: str) -> bool:
    try:
        float(x)
    except ValueError:
        return False
    return True


def parse_log(text: str, source: str = "<log>") -> LogState:
    """Parse a complete log text."""
    st = LogState(source=source)
    st.feed(text)
    return st


def read_log(path: str | Path) -> LogState:
    """Read and parse ``log.liggghts`` or ``screen.txt``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such log file (is this a run directory?)")
    return parse_log(path.read_text(errors="replace"), str(path))
