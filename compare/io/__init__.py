"""Readers of LIGGGHTS output, one module per format (the only code that opens dumps).

    dump_custom   dump custom, text          DumpCustomText(path, columns=None)
    dump_binary   dump custom, binary .bin   DumpCustomBinary(path, columns)
    dump_local    dump local of compute pair/gran/local   DumpLocal(path, keywords=None, columns=None)
    fix_print     fix print / thermo-like series           read_fix_print(path, columns=None)
    series        many files as one series ordered by timestep: open_particles, open_contacts
    contacts_join contacts dumped without pos + the particle dump -> the same frames with pos (by id)

Dump readers share one interface: ``len(r)``, ``r.steps``, ``r.columns``, ``r[k]`` (random access through
an index of frame offsets) and iteration (streaming, one frame in memory), each giving a ``Frame`` with
``frame["x"]``, ``frame.step``, ``frame.box``. Every bad input raises ``DumpFormatError`` naming file,
frame (timestep) and line.
"""
from compare.io.contacts_join import ContactsWithPositions, join_positions
from compare.io.dump_binary import DumpCustomBinary
from compare.io.dump_custom import DumpCustomText, Frame
from compare.io.dump_local import DumpLocal, pair_gran_local_columns
from compare.io.errors import DumpFormatError
from compare.io.fix_print import read_fix_print
from compare.io.series import FrameSeries, expand_paths, open_contacts, open_dump, open_particles

__all__ = [
           "ContactsWithPositions",
           "DumpCustomBinary",
           "DumpCustomText",
           "DumpFormatError",
           "DumpLocal",
           "Frame",
           "FrameSeries",
           "expand_paths",
           "join_positions",
           "open_contacts",
           "open_dump",
           "open_particles",
           "pair_gran_local_columns",
           "read_fix_print",
]
