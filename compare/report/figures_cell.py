"""Figures of the cell itself (not of the paper's): the servo lid's force and height over time."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dem_inputs.lid import read_lid  # noqa: E402


def lid_figure(runs, out_dir: Path) -> Path | None:
    """lid.png: force / target (top) and height (bottom) against time for every run with a lid.txt; None if
    none has one. runs: objects with .run (path, meta) as the study's RunAnalysis."""
    series = []
    for ra in runs:
        files = ra.meta.get("dumps", {}).get("lid", {}).get("files") or []
        path = Path(ra.run.path) / files[0] if files else None
        if path is not None and path.is_file():
            series.append((ra, read_lid(path)))
    if not series:
        return None
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for ra, rows in series:
        target = ra.meta["confinement"]["target_force"]
        t = [r[1] for r in rows]
        a.plot(t, [r[2] / target for r in rows], lw=0.7, label=ra.meta["scene"]["name"])
        b.plot(t, [1e3 * r[3] for r in rows], lw=0.7)
    ra0 = series[0][0]
    for ph in ra0.meta["phases"]:
        if ph["kind"] == "shear":
            for ax in (a, b):
                ax.axvspan(ph["step_start"] * ra0.meta["timestep"], ph["step_end"] * ra0.meta["timestep"],
                           color="0.9", lw=0)
    a.axhline(1.0, color="k", lw=0.5)
    a.set_ylabel("lid force / target")
    a.legend(fontsize=7)
    b.set_ylabel("lid z (mm)")
    b.set_xlabel("time (s)")
    out = Path(out_dir) / "lid.png"
    fig.savefig(out, bbox_inches="tight", dpi=110)
    plt.close(fig)
    return out
