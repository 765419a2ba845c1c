"""Benchmark of the DEM runs: grain-steps/s of the default cell at 1 and 2 ranks, replicas at once, neighbour
skin, and the cost of outputs; the predicted DEM wall time of `make dem` (the default set with its replicas).

Shortened protocol (said in the table): fill 0.3 d, settle 0.1 d, shear -0.3 d, shear +0.3 d of wall
travel, with the scene's own output intervals (the reversal's dense contact dumps included). Only the two
shear phases are timed (LIGGGHTS' "Loop time"; fill is dominated by insertion). Output overhead, two ways:
(a) the same scene at 1 rank with no dumps and no torque print, runs interleaved with the full-output runs,
fastest of --repeat each (a shared machine's load moves single timings by tens of per cent);
(b) LIGGGHTS' own "Outpt time" of the full-output run over the rest of its loop time (same process, so
immune to load; it holds the dump writing and the contact compute that only dumps invoke).

Replicas at once: k 1-rank runs of the same short scene (different seeds) started together; their summed
shear grain-steps over the wall-clock span of their shear phases (LIGGGHTS' finish-time stamps, 1 s).
Skin: the 1-rank no-output run at numerics.skin_d values.

    python benchmarks/bench_dem.py --out DIR [--scenes default_1mm] [--repeat 2] [--at-once 2 3]

writes DIR/dem.json and DIR/dem.md.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import datetime
import json
import os
import re
import sys
import tempfile
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dem_inputs import ensure_run
from dem_inputs.deck import plan
from dem_inputs.log import read_log
from dem_inputs.runner import plan_runs
from dem_inputs.scene import SCENES_DIR, replica_seeds, validate

SHORT = [("fill", "fill", 0, 0.3), ("settle", "settle", 0, 0.1), ("prepare", "shear", -1, 0.3),
         ("reverse", "shear", 1, 0.3)]
LID_SETTLE_D = 0.5     # a lid cell's lid phase, shortened: the lid comes down and the servo starts (not timed)


def short_scene(name: str, outputs: bool, ranks: int, rep: int = 0, replica: int = 1, skin_d: float | None = None
                ) -> dict:
    raw = tomllib.loads((SCENES_DIR / f"{name}.toml").read_text())
    dense = {p["name"]: p for p in raw["phases"]}
    short = list(SHORT)
    lid = raw.get("confinement", {}).get("mode") == "lid"
    if lid:   # a lid cell: its lid phase (a settle) after the settle, so that the timed shear runs under the lid
        short.insert(2, (raw["confinement"]["lid_phase"], "settle", 0, LID_SETTLE_D))
    raw.pop("stops", None)    # the shortened protocol has no stop to test at rest
    raw["phases"] = []
    for n, kind, drive, travel in short:
        ph = {"name": n, "kind": kind, "drive": drive, "travel_d": travel}
        for k in ("contacts_every_d", "particles_every_d"):
            if k in dense.get(n, {}):
                ph[k] = dense[n][k]
        raw["phases"].append(ph)
    if not outputs:
        raw.setdefault("outputs", {}).update(particles=False, contacts=False, torque=False, vtk=False)
        for k in ("contacts_pos", "wall_forces"):      # options of the dumps switched off here
            raw["outputs"].pop(k, None)
    raw.setdefault("run", {})["ranks"] = ranks
    raw["run"]["processors"] = []
    if skin_d is not None:
        raw.setdefault("numerics", {})["skin_d"] = skin_d
    raw.setdefault("scene", {})["description"] = f"benchmark repeat {rep}"   # a fresh run directory per repeat
    sc = validate(raw, f"bench_{name}", f"{name}.toml (shortened by bench_dem)")
    sc["seeds"] = replica_seeds(sc["seeds"], replica)
    return sc


FINISH = re.compile(r"^Loop time of .* finish time (.+)$", re.M)


def shear_window(run_dir: Path, phases: list[dict]) -> tuple[float, float]:
    """Wall-clock (start, end) of a run's shear phases, from LIGGGHTS' "finish time" stamps (1 s resolution):
    start = the end of the phase before the first shear, end = the end of the last shear phase."""
    stamps = [datetime.datetime.strptime(s.strip(), "%a %b %d %H:%M:%S %Y").timestamp()
              for s in FINISH.findall((run_dir / "log.liggghts").read_text())]
    if len(stamps) != len(phases):
        raise RuntimeError(f"{run_dir}: {len(stamps)} finish times for {len(phases)} phases")
    shear = [i for i, p in enumerate(phases) if p["kind"] == "shear"]
    return stamps[shear[0] - 1], stamps[shear[-1]]


def at_once(name: str, k: int, root: Path, rep: int) -> dict:
    """k 1-rank replicas of the short scene started together: their summed shear grain-steps over the wall-clock
    span from the first run's shear start to the last one's shear end. (Summing each run's shear loop over the
    longest one counted shear phases that did not overlap in time, and came out above two cores' worth; whole
    runs carry start-up and insertion that overlap differently.)"""
    scenes = [short_scene(name, True, 1, rep, replica=i) for i in range(1, k + 1)]
    for i, sc in enumerate(scenes, 1):
        sc["name"] = f"bench_{name}_r{i}"
    with concurrent.futures.ThreadPoolExecutor(max_workers=k) as ex:
        res = list(ex.map(lambda sc: timed(sc, root, 1), scenes))
    win = [shear_window(Path(r["run_dir"]), r["phases"]) for r in res]
    span = max(e for _, e in win) - min(s for s, _ in win)
    return {"k": k, "runs": res, "shear_span_s": span, "shear_loop_s": max(r["shear_loop_s"] for r in res),
            "grain_steps_per_s": sum(r["n_mobile"] * r["shear_steps"] for r in res) / span}


def predicted_make_dem(set_name: str, throughput: float) -> dict:
    """Grain-steps of every run of a set (replicas expanded) and the DEM wall time at `throughput`."""
    _, scenes = plan_runs(set_name)
    gs = 0.0
    for sc in scenes:
        p = plan(sc)
        gs += p["n_mobile_target"] * p["total_steps"]
    return {"set": set_name, "runs": len(scenes), "grain_steps": gs, "throughput": throughput,
            "dem_wall_s": gs / throughput}


def timed(scene: dict, root: Path, ranks: int) -> dict:
    t0 = time.monotonic()
    run = ensure_run(scene, root, ranks=ranks, progress=lambda s: None)
    wall = time.monotonic() - t0
    m = json.loads((run / "meta.json").read_text())
    shear = [p for p in m["phases"] if p["kind"] == "shear"]
    loop = sum(p["wall_time_s"] for p in shear)
    log = {p.name: p for p in read_log(run / "log.liggghts").phases}
    outpt = sum(log[p["name"]].timing.get("Outpt", 0.0) for p in shear)
    steps = sum(p["step_end"] - p["step_start"] for p in shear)
    n = m["grains"]["n_mobile"]
    return {"ranks": ranks, "n_mobile": n, "shear_steps": steps, "shear_loop_s": loop, "shear_outpt_s": outpt,
            "grain_steps_per_s": n * steps / loop, "total_wall_s": wall, "run_dir": str(run),
            "phases": [{"name": p["name"], "kind": p["kind"]} for p in m["phases"]],
            "dump_bytes": sum(f.stat().st_size for f in run.rglob("*") if f.is_file() and
                              (f.parent.name == "dump" or f.name == "torque.txt"))}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--scenes", nargs="*", default=["default_1mm"])
    ap.add_argument("--repeat", type=int, default=2, help="runs per configuration (fastest counts)")
    ap.add_argument("--at-once", type=int, nargs="*", default=[2, 3], help="replicas started together")
    ap.add_argument("--skins", type=float, nargs="*", default=[0.15, 0.4], help="numerics.skin_d to try")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {"protocol": "shortened: " + ", ".join(f"{n} {t} d" for n, _, _, t in SHORT),
               "timed": "shear phases only (LIGGGHTS Loop time)", "cpu_count": os.cpu_count(),
               "load_average_start": os.getloadavg(), "scenes": {}}
    with tempfile.TemporaryDirectory(prefix="bench_dem_") as tmp:
        root = Path(tmp)
        for name in args.scenes:
            runs = {"outputs_1rank": [], "no_outputs_1rank": [], "outputs_2ranks": []}
            partial = out / "dem.partial.json"      # what was measured so far, if the benchmark is stopped

            def keep(key, value, runs=runs, name=name, partial=partial):
                runs.setdefault(key, []).append({**value, "load_average": os.getloadavg()})
                partial.write_text(json.dumps({name: runs}, indent=1) + "\n")

            for rep in range(args.repeat):             # interleaved: slow spells of the machine hit all three
                keep("outputs_1rank", timed(short_scene(name, True, 1, rep), root, 1))
                keep("no_outputs_1rank", timed(short_scene(name, False, 1, rep), root, 1))
                keep("outputs_2ranks", timed(short_scene(name, True, 2, rep), root, 2))
            for skin in args.skins:
                keep(f"no_outputs_1rank_skin{skin:g}", timed(short_scene(name, False, 1, 0, skin_d=skin), root, 1))
            for k in args.at_once:
                keep(f"at_once_{k}", at_once(name, k, root, 0))
            r = {k: min(v, key=lambda x: x["shear_loop_s"]) for k, v in runs.items()}
            r["all_shear_loop_s"] = {k: [x["shear_loop_s"] for x in v] for k, v in runs.items()}
            r["output_overhead"] = r["outputs_1rank"]["shear_loop_s"] / r["no_outputs_1rank"]["shear_loop_s"] - 1
            a = r["outputs_1rank"]
            r["output_overhead_outpt"] = a["shear_outpt_s"] / (a["shear_loop_s"] - a["shear_outpt_s"])
            r["speedup_2_over_1"] = r["outputs_1rank"]["shear_loop_s"] / r["outputs_2ranks"]["shear_loop_s"]
            best = max([r["outputs_1rank"]["grain_steps_per_s"], r["outputs_2ranks"]["grain_steps_per_s"]]
                       + [r[f"at_once_{k}"]["grain_steps_per_s"] for k in args.at_once])
            r["best_throughput"] = best
            results["scenes"][name] = r
            print(f"{name}: {r['outputs_1rank']['grain_steps_per_s']:.3g} grain-steps/s at 1 rank, "
                  f"output overhead {100 * r['output_overhead']:.1f} % (A/B), "
                  f"{100 * r['output_overhead_outpt']:.1f} % (Outpt time), 2 ranks x{r['speedup_2_over_1']:.2f}",
                  flush=True)
    results["load_average_end"] = os.getloadavg()
    if "default_1mm" in results["scenes"]:
        best = results["scenes"]["default_1mm"]["best_throughput"]
        results["make_dem_prediction"] = predicted_make_dem("default", best)
    (out / "dem.json").write_text(json.dumps(results, indent=2) + "\n")
    (out / "dem.md").write_text(markdown(results, args.repeat))
    return 0


def markdown(results: dict, repeat: int) -> str:
    """dem.md: the throughput tables and the predicted DEM stage of make dem."""
    lines = [("| scene | grains | grain-steps/s, 1 rank | 2 ranks | 2/1 speed-up | no outputs, 1 rank | "
              "output overhead (A/B) | output overhead (Outpt time) | dump bytes |"),
             "|---|---|---|---|---|---|---|---|---|"]
    for name, r in results["scenes"].items():
        a, b, c = r["outputs_1rank"], r["outputs_2ranks"], r["no_outputs_1rank"]
        lines.append(f"| {name} | {a['n_mobile']} | {a['grain_steps_per_s']:.3g} | {b['grain_steps_per_s']:.3g} | "
                     f"{r['speedup_2_over_1']:.2f} | {c['grain_steps_per_s']:.3g} | "
                     f"{100 * r['output_overhead']:+.1f} % | {100 * r['output_overhead_outpt']:.1f} % | "
                     f"{a['dump_bytes'] / 1e6:.1f} MB |")
    lines.append("")
    lines.append("| scene | configuration | grain-steps/s |")
    lines.append("|---|---|---|")
    for name, r in results["scenes"].items():
        for k, v in r.items():
            if k.startswith(("no_outputs_1rank_skin", "at_once_")):
                ratio = (f" ({v['grain_steps_per_s'] / r['outputs_1rank']['grain_steps_per_s']:.2f} x 1 rank alone)"
                         if k.startswith("at_once_") else "")
                lines.append(f"| {name} | {k} | {v['grain_steps_per_s']:.3g}{ratio} |")
    if "make_dem_prediction" in results:
        mp = results["make_dem_prediction"]
        lines.append("")
        lines.append(f"Predicted DEM stage of `make dem` (set {mp['set']}, {mp['runs']} runs, {mp['grain_steps']:.3g} "
                     f"grain-steps at the best throughput {mp['throughput']:.3g} grain-steps/s): "
                     f"{mp['dem_wall_s'] / 60:.1f} min (fill and settle counted at the shear rate).")
    lines.append("")
    lines.append(f"{results['protocol']}; timed: {results['timed']}; fastest of {repeat} interleaved runs. "
                 "Goal: output overhead <= 10 %. At once: a lower bound, the batch's shear phases overlap only "
                 "partly in so short a protocol (the report's DEM table gives the default set's real runs). "
                 f"Load average at start {results['load_average_start'][0]:.2f} on {os.cpu_count()} cores "
                 "(the 2-rank numbers suffer most from other jobs).")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
