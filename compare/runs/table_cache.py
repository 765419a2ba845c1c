"""The table cache of a run directory: CSV (full precision) plus a columnar .npz per table, keyed by a hash
of the inputs; written atomically, read back from the .npz only."""
from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from dem_inputs.meta import atomic_write

CACHE_VERSION = 1


def write_table(df: pd.DataFrame, csv_path, npz_path=None):
    """CSV (full precision) and, if asked, the columnar .npz; each written to a temporary name, then renamed."""
    atomic_write(csv_path, lambda tmp: df.to_csv(tmp, index=False, float_format="%.17g"))
    if npz_path is not None:
        atomic_write(npz_path, lambda tmp: np.savez(tmp, __columns__=np.array(list(df.columns)),
                                                    **{f"c{i}": df[c].to_numpy() for i, c in enumerate(df.columns)}))


def read_cached(npz_path) -> pd.DataFrame:
    with np.load(npz_path, allow_pickle=False) as z:
        cols = [str(c) for c in z["__columns__"]]
        return pd.DataFrame({c: z[f"c{i}"] for i, c in enumerate(cols)}, columns=cols)


def _file_key(p: Path):
    st = os.stat(p)
    return [p.name, st.st_size, st.st_mtime_ns]


def cached_table(run, name: str, options: dict, inputs, build) -> pd.DataFrame:
    """The table `name` of a run: read from <run>/analysis/tables if its key (inputs' size and mtime, options,
    geometry, types, timestep, CACHE_VERSION) matches, else `build()` and written there (a warning if it
    cannot be written)."""
    key = {"table": name, "version": CACHE_VERSION, "options": options,
           "geometry": run.meta.get("geometry"), "types": run.meta.get("types"), "timestep": run.timestep,
           "inputs": [_file_key(Path(p)) for p in inputs]}
    h = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]
    tdir = run.analysis_dir / "tables"
    npz, csv = tdir / f"{name}-{h}.npz", tdir / f"{name}-{h}.csv"
    if npz.is_file() and csv.is_file():
        return read_cached(npz)
    df = build()
    try:
        write_table(df, csv, npz)
        (tdir / f"{name}-{h}.json").write_text(json.dumps(key, indent=1, sort_keys=True, default=str))
    except OSError as e:      # e.g. someone else's read-only run: the table is still right, just not cached
        warnings.warn(f"{tdir}: cannot write the table cache ({e}); the next call parses again", stacklevel=3)
    return df


