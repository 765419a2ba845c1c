"""A finished run directory as the analysis sees it (meta.json as typed by dem_inputs.meta).

    >>> run = open_run("runs/default_1mm_r1/default_1mm_r1-0123456789ab")
    >>> run.cell.r_in, run.timestep, [p.name for p in run.phases]
    >>> run.theta_wall(120000)           # signed cumulative inner-wall rotation (rad) at a step
    >>> run.particles()                  # FrameSeries over dumps.particles
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from compare.geometry import Cell
from compare.io.fix_print import read_fix_print
from compare.io.contacts_join import ContactsWithPositions, needs_positions
from compare.io.series import FrameSeries, open_dump
from dem_inputs.meta import DumpSpec, Phase, RunError, read_meta

__all__ = ["DumpSpec", "Phase", "Run", "RunError", "open_run"]


@dataclass
class Run:
    path: Path
    meta: dict
    cell: Cell
    timestep: float
    phases: list[Phase]
    dumps: dict[str, DumpSpec] = field(default_factory=dict)
    allow_truncated: bool = False

    @property
    def analysis_dir(self) -> Path:
        return self.path / "analysis"

    @property
    def omega(self) -> float:
        """Magnitude of the inner wall's angular velocity in shear (rad/s)."""
        return float(self.meta.get("drive", {}).get("omega", np.nan))

    @property
    def r_drive(self) -> float:
        """Radius where the wall speed is imposed: the centres of the inner glued layer (m)."""
        return float(self.meta["drive"]["r_drive"])

    def time(self, step):
        return np.asarray(step, dtype=float) * self.timestep

    def theta_wall(self, step):
        """Signed cumulative inner-wall rotation (rad) at step(s): linear within each phase (constant drive),
        held between phases, clamped outside them."""
        steps = np.asarray(step, dtype=float)
        if not self.phases:
            raise RunError(f"{self.path}/meta.json: no phases, the wall rotation is unknown")
        knots_s, knots_t = [], []
        for p in sorted(self.phases, key=lambda p: p.step_start):
            knots_s += [p.step_start, p.step_end]
            knots_t += [p.theta_start, p.theta_end]
        out = np.interp(steps, knots_s, knots_t)
        return float(out) if out.ndim == 0 else out

    def dump(self, name: str) -> DumpSpec:
        if name not in self.dumps:
            raise RunError(f"{self.path}/meta.json: the scene asked for no {name!r} dump "
                           f"(dumps: {sorted(self.dumps)}); enable it in the scene and rerun")
        return self.dumps[name]

    def _series(self, name):
        d = self.dump(name)
        return FrameSeries(open_dump(f, d.format, columns=d.columns, keywords=d.keywords,
                                     allow_truncated=self.allow_truncated) for f in d.files)

    def particles(self) -> FrameSeries:
        return self._series("particles")

    @property
    def contacts_joined(self) -> bool:
        """The contact dump has no pos (scene outputs.contacts_pos = false): its frames take the atom positions
        from the particle dump at the same step (compare.io.contacts_join)."""
        return needs_positions(self.dump("contacts").columns) and "particles" in self.dumps

    def contacts(self) -> FrameSeries | ContactsWithPositions:
        series = self._series("contacts")
        return ContactsWithPositions(series, self.particles()) if self.contacts_joined else series

    def contact_inputs(self) -> list[Path]:
        """The files the contact tables depend on (for their cache keys): the contact dump, and the particle dump
        when the positions come from it."""
        return self.input_files("contacts") + (self.input_files("particles") if self.contacts_joined else [])

    def torque_series(self):
        d = self.dump("torque")
        import pandas as pd
        return pd.concat([read_fix_print(f, d.columns, allow_truncated=self.allow_truncated) for f in d.files],
                         ignore_index=True)

    def input_files(self, name: str) -> list[Path]:
        return list(self.dump(name).files)


def open_run(path, allow_unfinished: bool = False, allow_truncated: bool = False) -> Run:
    """Read ``<run>/meta.json`` (dem_inputs.meta); refuse a run without its DONE marker unless allow_unfinished."""
    path = Path(path)
    meta, phases, dumps = read_meta(path, allow_unfinished)
    try:
        cell = Cell.from_meta(meta["geometry"])
        timestep = float(meta["timestep"])
    except (KeyError, TypeError, ValueError) as e:
        raise RunError(f"{path / 'meta.json'}: bad or missing geometry/timestep ({e})") from None
    return Run(path, meta, cell, timestep, phases, dumps, allow_truncated)
