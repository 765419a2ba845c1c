"""Benchmark of the DEM runs: grain-steps/s of the default scenes at 1 and 2 ranks, and the cost of outputs.

Shortened protocol (said in the table): fill 0.4 d, settle 0.2 d, shear -0.3 d, shear +0.3 d of wall
travel, with the scene's own output intervals (the reversal's dense contact dumps included). Only the two
shear phases are timed (LIGGGHTS' "Loop time"; fill is dominated by insertion). Output overhead is the
same scene at 1 rank with no dumps and no torque print, as a ratio timed in the same session.

    python benchmarks/bench_dem.py --out DIR [--scenes default_small default_large]

writes DIR/dem.json and DIR/dem.md.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dem_inputs import ensure_run
from dem_inputs.scene import SCENES_DIR, validate

SHORT = [("fill", "fill", 0, 0.4), ("settle", "settle", 0, 0.2), ("prepare", "shear", -1, 0.3),
         ("reverse", "shear", 1, 0.3)]


def short_scene(name: str, outputs: bool, ranks: int) -> dict:
    raw = tomllib.loads((SCENES_DIR / f"{name}.toml").read_text())
    dense = {p["name"]: p for p in raw["phases"]}
    raw["phases"] = []
    for n, kind, drive, travel in SHORT:
        ph = {"name": n, "kind": kind, "drive": drive, "travel_d": travel}
        for k in ("contacts_every_d", "particles_every_d"):
            if k in dense.get(n, {}):
                ph[k] = dense[n][k]
        raw["phases"].append(ph)
    if not outputs:
        raw.setdefault("outputs", {}).update(particles=False, contacts=False, torque=False, vtk=False)
    raw.setdefault("run", {})["ranks"] = ranks
    raw["run"]["processors"] = []
    return validate(raw, f"bench_{name}", f"{name}.toml (shortened by bench_dem)")


def timed(scene: dict, root: Path, ranks: int) -> dict:
    t0 = time.monotonic()
    run = ensure_run(scene, root, ranks=ranks, progress=lambda s: None)
    wall = time.monotonic() - t0
    m = json.loads((run / "meta.json").read_text())
    shear = [p for p in m["phases"] if p["kind"] == "shear"]
    loop = sum(p["wall_time_s"] for p in shear)
    steps = sum(p["step_end"] - p["step_start"] for p in shear)
    n = m["grains"]["n_mobile"]
    return {"ranks": ranks, "n_mobile": n, "shear_steps": steps, "shear_loop_s": loop,
            "grain_steps_per_s": n * steps / loop, "total_wall_s": wall,
            "dump_bytes": sum(f.stat().st_size for f in run.rglob("*") if f.is_file() and
                              (f.parent.name == "dump" or f.name == "torque.txt"))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--scenes", nargs="*", default=["default_small", "default_large"])
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {"protocol": "shortened: " + ", ".join(f"{n} {t} d" for n, _, _, t in SHORT),
               "timed": "shear phases only (LIGGGHTS Loop time)", "cpu_count": os.cpu_count(),
               "load_average_start": os.getloadavg(), "scenes": {}}
    with tempfile.TemporaryDirectory(prefix="bench_dem_") as tmp:
        root = Path(tmp)
        for name in args.scenes:
            r = {}
            r["outputs_1rank"] = timed(short_scene(name, True, 1), root, 1)
            r["no_outputs_1rank"] = timed(short_scene(name, False, 1), root, 1)
            r["outputs_2ranks"] = timed(short_scene(name, True, 2), root, 2)
            r["output_overhead"] = r["outputs_1rank"]["shear_loop_s"] / r["no_outputs_1rank"]["shear_loop_s"] - 1
            r["speedup_2_over_1"] = r["outputs_1rank"]["shear_loop_s"] / r["outputs_2ranks"]["shear_loop_s"]
            results["scenes"][name] = r
            print(f"{name}: {r['outputs_1rank']['grain_steps_per_s']:.3g} grain-steps/s at 1 rank, "
                  f"output overhead {100 * r['output_overhead']:.1f} %, 2 ranks x{r['speedup_2_over_1']:.2f}",
                  flush=True)
    results["load_average_end"] = os.getloadavg()
    (out / "dem.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = [("| scene | grains | grain-steps/s, 1 rank | 2 ranks | 2/1 speed-up | no outputs, 1 rank | "
              "output overhead | dump bytes |"),
             "|---|---|---|---|---|---|---|---|"]
    for name, r in results["scenes"].items():
        a, b, c = r["outputs_1rank"], r["outputs_2ranks"], r["no_outputs_1rank"]
        lines.append(f"| {name} | {a['n_mobile']} | {a['grain_steps_per_s']:.3g} | {b['grain_steps_per_s']:.3g} | "
                     f"{r['speedup_2_over_1']:.2f} | {c['grain_steps_per_s']:.3g} | "
                     f"{100 * r['output_overhead']:+.1f} % | {a['dump_bytes'] / 1e6:.1f} MB |")
    lines.append("")
    lines.append(f"{results['protocol']}; timed: {results['timed']}. Goal: output overhead <= 10 %. "
                 f"Load average at start {results['load_average_start'][0]:.2f} on {os.cpu_count()} cores "
                 "(the 2-rank numbers suffer most from other jobs).")
    (out / "dem.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
