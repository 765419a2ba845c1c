"""What LIGGGHTS writes, named once: the columns of the decks' dumps and of compute pair/gran/local.

The deck writer uses these to declare its outputs; the readers in compare.io use them to name columns.
compute pair/gran/local writes its keywords' columns in a fixed order set by the source
(src/compute_pair_gran_local.cpp, ``add_pair``), whatever order they were typed in; without keywords the
defaults are pos vel id force torque history contactArea.
"""
from __future__ import annotations

PARTICLE_COLUMNS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius"]

# Wall forces in the particle dump (scene ``[outputs] wall_forces = true``): the z force of the bottom plate and
# of the lid ON each grain (N; > 0 up: the plate pushes grains up, the lid down, so sum f_lid_z = -lid.txt's fz),
# stored by ``store_force yes`` on their ``fix wall/gran`` in LIGGGHTS' per-atom vector ``force_<fix id>``
# (reset every step, so a grain off the wall has 0). The names the parsed particle table carries (the stress
# closure reads exactly these) and the fix ids / dump column names they come from:
WALL_FORCE_COLUMNS = {"plate": "f_plate_z", "lid": "f_lid_z"}
WALL_FORCE_FIXES = {"plate": "wall_bot", "lid": "lid_wall"}
LIGGGHTS_WALL_FORCE_NAMES = {f"f_force_{fix}[3]": WALL_FORCE_COLUMNS[w] for w, fix in WALL_FORCE_FIXES.items()}


def wall_force_dump_column(wall: str) -> str:
    """The dump custom column of a wall's stored z force (``f_force_<fix id>[3]``: fix property/atom, 3rd
    component)."""
    return f"f_force_{WALL_FORCE_FIXES[wall]}[3]"


def particle_table_columns(header: list[str]) -> list[str]:
    """A particle dump's column names as LIGGGHTS writes them (text header) -> the names the tables carry."""
    return [LIGGGHTS_WALL_FORCE_NAMES.get(c, c) for c in header]
TORQUE_COLUMNS = ["step", "time", "theta", "torque"]

# keyword -> column names, in the order the source writes them
_KEYWORD_COLUMNS = {
    "pos": ["x1", "y1", "z1", "x2", "y2", "z2"],
    "vel": ["vx1", "vy1", "vz1", "vx2", "vy2", "vz2"],
    "id": ["id1", "id2", "periodic"],
    "force": ["fx", "fy", "fz"],
    "force_normal": ["fnx", "fny", "fnz"],
    "force_tangential": ["ftx", "fty", "ftz"],
    "torque": ["tqx", "tqy", "tqz"],
    "torque_normal": ["tqnx", "tqny", "tqnz"],
    "torque_tangential": ["tqtx", "tqty", "tqtz"],
    "history": None,   # variable length: hist1..histN
    "contactArea": ["contactArea"],
    "delta": ["delta"],
    "contactPoint": ["cpx", "cpy", "cpz"],
    "ms_id": ["ms_id1", "ms_id2"],
    "heatFlux": ["heatFlux"],
}
KEYWORD_ORDER = tuple(_KEYWORD_COLUMNS)
DEFAULT_KEYWORDS = ("pos", "vel", "id", "force", "torque", "history", "contactArea")


def pair_gran_local_columns(keywords=None, n_history: int | None = None, n_columns: int | None = None):
    """Column names of compute pair/gran/local for the given keywords (any order; None = defaults).

    The history length depends on the contact model; give n_history, or n_columns (the file's count)
    to infer it. Raises ValueError on an unknown keyword or a count that cannot match.
    """
    kws = list(DEFAULT_KEYWORDS if not keywords else keywords)
    kws = [k for k in kws if k != "verbose"]
    unknown = [k for k in kws if k not in _KEYWORD_COLUMNS]
    if unknown:
        raise ValueError(f"unknown compute pair/gran/local keyword(s) {unknown}; known: {list(KEYWORD_ORDER)}")
    fixed = sum(len(_KEYWORD_COLUMNS[k]) for k in set(kws) if k != "history")
    if "history" in kws:
        if n_history is None:
            if n_columns is None:
                raise ValueError("keyword 'history' has a model-dependent length: give n_history or n_columns")
            n_history = n_columns - fixed
            if n_history < 0:
                raise ValueError(f"{n_columns} columns are fewer than the {fixed} the keywords {kws} need")
    cols = []
    for k in KEYWORD_ORDER:
        if k in kws:
            cols += [f"hist{i + 1}" for i in range(n_history)] if k == "history" else _KEYWORD_COLUMNS[k]
    return cols


# The decks' contact dump: fabric needs the branch vector (pos), stress pos and force, id tells wall grains
# apart, delta gives the overlap check.
CONTACT_KEYWORDS = ["pos", "id", "force", "delta"]
CONTACT_COLUMNS = pair_gran_local_columns(CONTACT_KEYWORDS)
# Scene ``[outputs] contacts_pos = false``: the same without pos. The analysis takes both atoms' positions from
# the particle dump at the same step by id (compare.io.contacts_join): 6 of the 13 columns, the widest ones, gone.
CONTACT_KEYWORDS_NO_POS = [k for k in CONTACT_KEYWORDS if k != "pos"]
POS_COLUMNS = list(_KEYWORD_COLUMNS["pos"])


def contact_keywords(with_pos: bool = True) -> list[str]:
    """The compute pair/gran/local keywords of the decks' contact dump (scene outputs.contacts_pos)."""
    return list(CONTACT_KEYWORDS if with_pos else CONTACT_KEYWORDS_NO_POS)
