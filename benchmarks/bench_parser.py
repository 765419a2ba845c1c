"""Parser throughput and peak memory on large synthetic LIGGGHTS files, as ratios in the same run.

    python benchmarks/bench_parser.py --out DIR [--scale 1.0] [--repeat 3] [--ovito-python PY]

Files (written under /tmp in LIGGGHTS' exact layout, deleted afterwards): dump custom text (~300 MB) and
the same frames as binary .bin, dump local of compute pair/gran/local (~600 MB). Each reader runs in its own
subprocess, so peak memory (VmHWM minus the RSS after imports) is its own. Baselines in the same run: a raw
read of the same file (8 MB blocks) and OVITO's ``import_file`` (frames iterated, one property array taken;
benchmark-only dependency, found in this interpreter or in --ovito-python). Also: building the index alone,
random access to the last frame, a cached table re-read against parsing the text to build it, and the
numba row kernel's one-off costs (first compile into an empty cache, load from the cache).
Writes DIR/parser.json and DIR/parser.md.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
COLS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius"]
LOCAL_KW = ["pos", "id", "force", "delta", "contactPoint"]
OVITO_COLS = ["Particle Identifier", "Particle Type", "Position.X", "Position.Y", "Position.Z", "Velocity.X",
              "Velocity.Y", "Velocity.Z", "Radius"]
LOCAL_COLS = ["x1", "y1", "z1", "x2", "y2", "z2", "id1", "id2", "periodic", "fx", "fy", "fz", "delta",
              "cpx", "cpy", "cpz"]


# ------------------------------------------------------------------------------------------------ files

def _header(step, n, kind, cols):
    item = "ATOMS" if kind == "custom" else "ENTRIES"
    count = "NUMBER OF ATOMS" if kind == "custom" else "NUMBER OF ENTRIES"
    return (f"ITEM: TIMESTEP\n{step}\nITEM: {count}\n{n}\nITEM: BOX BOUNDS ff ff ff\n-0.03 0.03\n-0.03 0.03\n"
            f"0 0.02\nITEM: {item} {' '.join(cols)} \n")


def make_files(tmp: Path, scale: float):
    rng = np.random.default_rng(7)
    out = {}
    # dump custom: 200k grains, %d/%g with a trailing space (17.5 MB per frame)
    n = 200_000
    d = np.column_stack([rng.permutation(n) + 1, rng.integers(1, 4, n), rng.uniform(-0.03, 0.03, (n, 2)),
                         rng.uniform(0, 0.02, n), rng.normal(0, 0.01, (n, 3)), rng.uniform(8e-4, 1.2e-3, n)])
    row = "%d %d " + "%g " * 7 + "\n"
    body = "".join(row % tuple(r) for r in d.tolist()).encode()
    n_frames = max(2, int(round(300e6 * scale / len(body))))
    p = tmp / "custom.txt"
    with open(p, "wb") as fh:
        for k in range(n_frames):
            fh.write(_header(1000 * k, n, "custom", COLS).encode())
            fh.write(body)
    out["custom_text"] = (p, n_frames, n)
    sys.path.insert(0, str(ROOT))
    from compare.io.dump_binary import write_dump_binary
    pb = tmp / "custom.bin"
    box = [[-0.03, 0.03], [-0.03, 0.03], [0, 0.02]]
    with open(pb, "wb") as fh:
        for k in range(n_frames):
            write_dump_binary(fh, 1000 * k, d, box, nchunks=2)
    out["custom_bin"] = (pb, n_frames, n)
    # dump local: 250k contacts x 16 columns (%g everywhere, ids too)
    m = 250_000
    x1 = rng.uniform(-0.03, 0.03, (m, 3))
    x2 = x1 + rng.normal(0, 1e-3, (m, 3))
    ids = np.column_stack([rng.integers(1, n, m), rng.integers(1, n, m), np.zeros(m)])
    c = np.column_stack([x1, x2, ids, rng.normal(0, 1e-3, (m, 3)), rng.uniform(0, 2e-5, m), 0.5 * (x1 + x2)])
    body = "".join(("%g " * 16 + "\n") % tuple(r) for r in c.tolist()).encode()
    n_frames = max(2, int(round(600e6 * scale / len(body))))
    pl = tmp / "local.txt"
    with open(pl, "wb") as fh:
        for k in range(n_frames):
            fh.write(_header(1000 * k, m, "local", [f"c_cpg[{i}]" for i in range(1, 17)]).encode())
            fh.write(body)
    out["local"] = (pl, n_frames, m)
    return out


# ------------------------------------------------------------------------------------------------ workers

def _rss(field):
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def worker(method: str, fmt: str, path: str) -> dict:
    """One measurement in this process: seconds, frames, peak memory above the post-import RSS."""
    sys.path.insert(0, str(ROOT))
    extra = {}
    if method.startswith("ovito"):
        from ovito.io import import_file
    else:
        import compare.io  # noqa: F401
    if fmt != "custom_bin" and method in ("ours", "index", "last"):
        from compare.io import _rowparse
        t = time.perf_counter()
        _rowparse.available()     # numba's import and the cached kernel: paid once per process, timed apart
        extra["kernel_load_s"] = time.perf_counter() - t
    base = _rss("VmRSS")
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.perf_counter()
    frames, checksum = 0, 0.0
    if method == "raw":
        buf = bytearray(8 << 20)
        with open(path, "rb", buffering=0) as fh:
            while True:
                k = fh.readinto(buf)
                if not k:
                    break
                checksum += buf[k - 1]
    elif method in ("ours", "index", "last"):
        from compare.io import DumpCustomBinary, DumpCustomText, DumpLocal
        if fmt == "custom_text":
            r = DumpCustomText(path, COLS)
        elif fmt == "custom_bin":
            r = DumpCustomBinary(path, COLS)
        else:
            r = DumpLocal(path, keywords=LOCAL_KW)
        t_index = time.perf_counter() - t0
        extra["index_s"] = t_index
        if method == "ours":
            for fr in r:
                checksum += float(fr.data[:, 2].sum())
                frames += 1
        elif method == "last":
            t1 = time.perf_counter()
            fr = r[-1]
            extra["last_frame_s"] = time.perf_counter() - t1
            checksum, frames = float(fr.data[:, 2].sum()), 1
        else:
            frames = len(r)
    elif method == "ovito":
        from ovito.io import import_file
        if fmt == "custom_text":
            pipe = import_file(path)
        elif fmt == "custom_bin":
            pipe = import_file(path, columns=OVITO_COLS)
        else:
            pipe = import_file(path, input_format="lammps/dump/local", columns=LOCAL_COLS)
        for k in range(pipe.source.num_frames):
            data = pipe.compute(k)
            if fmt == "local":
                arr = np.asarray(data.particles.bonds["z1"])
            else:
                arr = np.asarray(data.particles.positions)[:, 0]
            checksum += float(arr.sum())
            frames += 1
    else:
        raise SystemExit(f"unknown method {method}")
    secs = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)    # all threads of the process
    return {"seconds": secs, "cpu_s": cpu, "frames": frames, "checksum": checksum,
            "peak_mb": _rss("VmHWM") - base, **extra}


def run_once(python, method, fmt, path):
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    if method == "pandas":          # the readers' fallback path, without the compiled kernel
        env["STZ_DEM_PURE_PYTHON"] = "1"
        method = "ours"
    res = subprocess.run([python, __file__, "--worker", method, fmt, str(path)], capture_output=True, text=True,
                         env=env, check=False)
    if res.returncode:
        return {"error": (res.stderr or res.stdout).strip().splitlines()[-1][:200]}
    return json.loads(res.stdout.strip().splitlines()[-1])


def run_round_robin(jobs, repeat):
    """jobs: {name: (python, method, fmt, path)}; runs them in turn, repeat rounds, so load changes on a
    shared machine hit every reader alike; keeps the best wall time and the best CPU time of each."""
    best = {}
    for _ in range(repeat):
        for name, job in jobs.items():
            r = run_once(*job)
            b = best.get(name)
            if "error" in r or b is None:
                best[name] = b if (b and "error" not in b) else r
                continue
            if "error" in b:
                continue
            cpu = min(b["cpu_s"], r["cpu_s"])
            if r["seconds"] < b["seconds"]:
                b = r
            b["cpu_s"] = cpu
            best[name] = b
    return best


def find_ovito(explicit):
    cands = [explicit] if explicit else []
    cands += [sys.executable, "/tmp/ovenv/bin/python"]
    for py in cands:
        if py and Path(py).exists():
            ok = subprocess.run([py, "-c", "import ovito"], capture_output=True).returncode == 0
            if ok:
                return py
    return None


# ------------------------------------------------------------------------------------------------ compile

_LOAD = ("import time; import compare.io; from compare.io import _rowparse; t = time.perf_counter(); "
         "import numba; t1 = time.perf_counter(); assert _rowparse.available(), _rowparse.unavailable_reason(); "
         "t2 = time.perf_counter(); print(t1 - t, t2 - t1)")   # compare.io (pandas) imported before the clock


def kernel_compile(tmp: Path, repeat: int) -> dict:
    """The row kernel's one-off costs, each in a fresh process: numba's import, the first compile into an
    empty numba cache (cold), and the load from that cache (warm: every later process)."""
    cold, warm, imp = [], [], []
    for k in range(repeat):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / f"numba_cache_{k}"), PYTHONPATH=str(ROOT))
        for times in (cold, warm):        # first call compiles into the empty cache, the second loads it
            res = subprocess.run([sys.executable, "-c", _LOAD], capture_output=True, text=True, env=env,
                                 check=True)
            t_import, t_kernel = map(float, res.stdout.split())
            times.append(t_kernel)
            imp.append(t_import)
    return {"numba_import_s": min(imp), "cold_compile_s": min(cold), "warm_load_s": min(warm)}


# ------------------------------------------------------------------------------------------------ cache

def cache_ratio(path: Path, tmp: Path, repeat: int) -> dict:
    """A rings table built by parsing the text dump vs re-reading its columnar cache."""
    sys.path.insert(0, str(ROOT))
    from compare.geometry import Cell
    from compare.io import open_particles
    from compare.runs import tables
    cell = Cell((0.0, 0.0), 0.005, 0.03)
    rg = cell.rings(6)
    t0 = time.perf_counter()
    df = tables.rings_table(open_particles(str(path), COLS), cell, rg, 1e-5)
    t_parse = time.perf_counter() - t0
    npz = tmp / "rings.npz"
    tables.write_table(df, tmp / "rings.csv", npz)
    t_read = min(_timed(lambda: tables.read_cached(npz)) for _ in range(max(repeat, 5)))
    t_csv = min(_timed(lambda: __import__("pandas").read_csv(tmp / "rings.csv")) for _ in range(repeat))
    return {"parse_s": t_parse, "npz_read_s": t_read, "csv_read_s": t_csv, "rows": len(df),
            "ratio_parse_over_npz": t_parse / t_read}


def _timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


# ------------------------------------------------------------------------------------------------ main

def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="runs/bench")
    ap.add_argument("--scale", type=float, default=1.0, help="file sizes relative to 300/600 MB")
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement, best kept")
    ap.add_argument("--ovito-python", help="interpreter that has ovito (default: this one, else /tmp/ovenv)")
    ap.add_argument("--tmp", default="/tmp")
    ap.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(*args.worker)))
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ovito_py = find_ovito(args.ovito_python)
    tmp = Path(tempfile.mkdtemp(prefix="bench_parser_", dir=args.tmp))
    results = {"scale": args.scale, "repeat": args.repeat, "ovito_python": ovito_py, "formats": {}}
    try:
        t = time.perf_counter()
        files = make_files(tmp, args.scale)
        results["generate_s"] = time.perf_counter() - t
        for fmt, (path, n_frames, rows) in files.items():
            size_mb = path.stat().st_size / 1e6
            frame_mb = rows * (9 if fmt != "local" else 16) * 8 / 1e6
            entry = {"file_mb": size_mb, "frames": n_frames, "rows_per_frame": rows, "frame_array_mb": frame_mb}
            methods = ("raw", "ours", "index", "last")
            if fmt != "custom_bin":   # the binary reader has no pandas path
                methods = ("raw", "ours", "pandas", "index", "last")
            jobs = {m: (sys.executable, m, fmt, path) for m in methods}
            if ovito_py:
                jobs["ovito"] = (ovito_py, "ovito", fmt, path)
            entry.update(run_round_robin(jobs, args.repeat))
            for method in ("raw", "ours", "pandas", "ovito"):
                r = entry.get(method)
                if r and "seconds" in r:
                    r["mb_per_s"] = size_mb / r["seconds"]
                    r["frames_per_s"] = n_frames / r["seconds"]
                    r["mb_per_cpu_s"] = size_mb / r["cpu_s"]
            o, raw, ov = entry["ours"], entry["raw"], entry.get("ovito")
            entry["ours_over_raw"] = o["mb_per_s"] / raw["mb_per_s"]
            if ov and "mb_per_s" in ov:
                entry["ours_over_ovito"] = o["mb_per_s"] / ov["mb_per_s"]
                entry["ours_over_ovito_cpu"] = o["mb_per_cpu_s"] / ov["mb_per_cpu_s"]
                # the same with the kernel's per-process load (numba import + cache) counted in
                if "kernel_load_s" in o:
                    entry["ours_over_ovito_with_load"] = ov["seconds"] / (o["seconds"] + o["kernel_load_s"])
            results["formats"][fmt] = entry
            print(f"{fmt}: {size_mb:.0f} MB, ours {o['mb_per_s']:.0f} MB/s, raw {raw['mb_per_s']:.0f} MB/s"
                  + (f", ovito {ov['mb_per_s']:.0f} MB/s" if ov and "mb_per_s" in ov else ""), flush=True)
        results["cache"] = cache_ratio(files["custom_text"][0], tmp, args.repeat)
        results["kernel"] = kernel_compile(tmp, args.repeat)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    (out / "parser.json").write_text(json.dumps(results, indent=1))
    (out / "parser.md").write_text(markdown(results))
    print((out / "parser.md").read_text())
    return 0


def markdown(res) -> str:
    lines = ["| format | file MB | frames | reader | MB/s | frames/s | MB per CPU s | peak MB (frame array MB) "
             "| vs raw read | vs OVITO (wall) | vs OVITO (CPU) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for fmt, e in res["formats"].items():
        raw, ov = e["raw"], e.get("ovito") or {}
        for name, key in (("raw read", "raw"), ("compare.io", "ours"), ("compare.io, pandas path", "pandas"),
                          ("OVITO import_file", "ovito")):
            r = e.get(key)
            if not r:
                continue
            if "error" in r:
                lines.append(f"| {fmt} | {e['file_mb']:.0f} | {e['frames']} | {name} | failed: {r['error']} "
                             "| | | | | | |")
                continue
            vs_raw = r["mb_per_s"] / raw["mb_per_s"]
            vs_ov = (r["mb_per_s"] / ov["mb_per_s"]) if "mb_per_s" in ov else float("nan")
            vs_ov_cpu = (r["mb_per_cpu_s"] / ov["mb_per_cpu_s"]) if "mb_per_cpu_s" in ov else float("nan")
            lines.append(f"| {fmt} | {e['file_mb']:.0f} | {e['frames']} | {name} | {r['mb_per_s']:.0f} | "
                         f"{r['frames_per_s']:.1f} | {r['mb_per_cpu_s']:.0f} | {r['peak_mb']:.0f} "
                         f"({e['frame_array_mb']:.0f}) | {vs_raw:.2f} | {vs_ov:.2f} | {vs_ov_cpu:.2f} |")
    lines.append("")
    lines.append("| format | index build s | last frame by index s |")
    lines.append("|---|---|---|")
    for fmt, e in res["formats"].items():
        lines.append(f"| {fmt} | {e['index']['index_s']:.3f} | {e['last'].get('last_frame_s', float('nan')):.3f} |")
    with_load = [f"{fmt} {e['ours_over_ovito_with_load']:.2f}" for fmt, e in res["formats"].items()
                 if "ours_over_ovito_with_load" in e]
    if with_load:
        lines += ["", "compare.io vs OVITO (wall) with the row kernel's per-process load counted in: "
                  + ", ".join(with_load) + "."]
    c = res.get("cache")
    if c:
        lines += ["", f"Cached rings table ({c['rows']} rows): parse+build {c['parse_s']:.2f} s, .npz re-read "
                  f"{c['npz_read_s'] * 1e3:.2f} ms (x{c['ratio_parse_over_npz']:.0f} faster), CSV re-read "
                  f"{c['csv_read_s'] * 1e3:.1f} ms."]
    kc = res.get("kernel")
    if kc:
        lines += ["", f"Row kernel one-off costs per process (not in the rates above): numba import "
                  f"{kc['numba_import_s']:.2f} s, then first compile into an empty cache {kc['cold_compile_s']:.2f} s "
                  f"(once per install), load from numba's cache {kc['warm_load_s']:.2f} s (every later process)."]
    if not res.get("ovito_python"):
        lines += ["", "OVITO was not importable: no OVITO column (pip install ovito, or --ovito-python)."]
    lines += ["", f"Best of {res['repeat']} rounds, readers taking turns, one process per run, OMP/BLAS 1 thread; "
              "files from the page cache (just written), so the raw read is memory speed. 'compare.io' uses the "
              "numba row kernel (compare/io/_rowparse.py), 'pandas path' is its fallback without numba. "
              "MB per CPU s uses the "
              "process' user+system time (all its threads): steadier than wall time on a shared machine. "
              "Peak MB: VmHWM above the RSS after imports."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
