"""Contacts dumped without ``pos`` (scene ``[outputs] contacts_pos = false``) joined to the particle dump.

Each contact frame's two atom ids are looked up in the particle frame at the same timestep, whose positions
become the columns ``x1 y1 z1 x2 y2 z2`` that compute pair/gran/local's ``pos`` would have written (first, as
the source orders them: dem_inputs.formats). The joined frame is then the frame a dump with ``pos`` gives, so the
fabric, stress and slice tables need no second path. The particle dump (binary doubles) is more precise than
``pos`` in the text dump (``%g``: 6 significant digits), so the tables agree to the text's rounding.

Both dumps hold the positions at the end of the same step (LIGGGHTS writes every dump after the step), and the
particle dump holds every atom (``dump ... all custom``), glued wall grains included.
"""
from __future__ import annotations

import numpy as np

from compare.io._textdump import Frame
from dem_inputs.formats import POS_COLUMNS

__all__ = ["ContactsWithPositions", "join_positions", "needs_positions"]


def needs_positions(columns) -> bool:
    """A contact dump without the pos columns (whose positions must come from the particle dump)."""
    return columns is not None and not set(POS_COLUMNS) <= set(columns)


def _contact_ids(fr, name: str, particles_path: str) -> np.ndarray:
    v = np.asarray(fr[name], dtype=float)
    if v.size and not np.array_equal(v, np.rint(v)):
        raise ValueError(f"{fr.path}: timestep {fr.step}: column {name} holds non-integer atom ids (e.g. "
                         f"{v[v != np.rint(v)][0]!r}); the contacts cannot be joined to {particles_path}")
    return v.astype(np.int64)


def join_positions(contacts: Frame, particles: Frame) -> Frame:
    """The contact frame with x1..z2 from the particle frame of the same timestep, by id1 and id2 (pure).

    Raises ValueError naming the files and the step when the steps differ, a column is missing or a
    contact's atom is not in the particle frame."""
    if contacts.step != particles.step:
        raise ValueError(f"{contacts.path}: timestep {contacts.step} joined to the particle frame of timestep "
                         f"{particles.step} ({particles.path}); the positions must be of the same step")
    for fr, cols, what in ((contacts, ("id1", "id2"), "keyword id"), (particles, ("id", "x", "y", "z"), "id x y z")):
        missing = [c for c in cols if c not in fr]
        if missing:
            raise ValueError(f"{fr.path}: timestep {fr.step}: the join of contacts to positions needs columns "
                             f"{missing} ({what}); the frame has {list(fr.columns)}")
    if (present := [c for c in POS_COLUMNS if c in contacts]):
        raise ValueError(f"{contacts.path}: timestep {contacts.step}: the contacts already have pos columns "
                         f"{present}; only a dump without pos (outputs.contacts_pos = false) is joined")
    pid = _contact_ids(particles, "id", particles.path)
    order = np.argsort(pid, kind="stable")
    sorted_ids = pid[order]
    if np.any(np.diff(sorted_ids) == 0):
        raise ValueError(f"{particles.path}: timestep {particles.step} repeats atom ids; cannot join the contacts")
    pos = particles.vectors("x", "y", "z")
    joined = []
    for name in ("id1", "id2"):
        ids = _contact_ids(contacts, name, particles.path)
        k = np.minimum(np.searchsorted(sorted_ids, ids), max(len(sorted_ids) - 1, 0))
        found = sorted_ids[k] == ids if len(sorted_ids) else np.zeros(len(ids), bool)
        if not found.all():
            lost = np.unique(ids[~found])
            raise ValueError(f"{contacts.path}: timestep {contacts.step}: {int((~found).sum())} contact(s) name "
                             f"atom id(s) {lost[:5].tolist()}{' ...' if len(lost) > 5 else ''} in {name} that the "
                             f"particle frame of that step ({particles.path}) does not hold; the particle dump must "
                             "hold every atom (dump all custom), or rerun with outputs.contacts_pos = true")
        joined.append(pos[order[k]])
    data = np.column_stack([joined[0], joined[1], contacts.data])
    names = tuple(POS_COLUMNS) + tuple(contacts.columns)
    return Frame(contacts.step, names, data, contacts.box, contacts.boundary, contacts.path, contacts.index)


class ContactsWithPositions:
    """A contact series without pos, read as if it had pos: each frame joined to the particle frame at the same
    step (``join_positions``). Same access as FrameSeries (len, steps, columns, [k], iteration, at_step)."""

    def __init__(self, contacts, particles):
        self.contacts, self.particles = contacts, particles
        self._psteps = None

    def _paths(self, series) -> list[str]:
        return [r.path for r in getattr(series, "readers", [])] or [getattr(series, "path", "?")]

    @property
    def steps(self) -> np.ndarray:
        return self.contacts.steps

    @property
    def columns(self):
        return tuple(POS_COLUMNS) + tuple(self.contacts.columns)

    def __len__(self):
        return len(self.contacts)

    def _join(self, fr) -> Frame:
        if self._psteps is None:
            self._psteps = set(np.asarray(self.particles.steps).tolist())
        if fr.step not in self._psteps:
            raise ValueError(f"{fr.path}: the contact frame at timestep {fr.step} has no pos and the particle dump "
                             f"{self._paths(self.particles)} has no frame at that step to take the positions from; "
                             "the particle interval must divide the contact interval in every phase (the scene "
                             "check refuses other scenes since outputs.contacts_pos exists): rerun the scene with "
                             "outputs.contacts_pos = true or contacts_every_d a multiple of particles_every_d")
        return join_positions(fr, self.particles.at_step(fr.step))

    def __getitem__(self, k):
        return self._join(self.contacts[k])

    def __iter__(self):
        for fr in self.contacts:
            yield self._join(fr)

    def at_step(self, step: int):
        return self._join(self.contacts.at_step(step))
