"""Servo gains on a small cell: ``python -m dem_inputs.tune_lid [--scene smoke_lid] [--kappa K] [--shear-d D]
kp,ki,vel_factor ...``

One LIGGGHTS run per setting (vel_max = vel_factor x the wall speed) in ``runs/tune_lid/``; ``--kappa`` sets
Young's modulus for stiffness number K at the scene's pressure (same P, cell, seeds, protocol; dt follows
the Rayleigh time), ``--shear-d`` ends the protocol after the first shear phase, cut to D d. Prints per
setting the worst error of the lid force averaged over 1 d and 0.25 d of wall travel in the shear phases,
the single-sample spread, and how long after the lid is laid the force stays within 2 % (docs/liggghts.md).
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np

from .deck import plan, render
from .lid import read_lid, servo_check, youngs_for_kappa
from .scene import load_scene


def variant(sc: dict, kappa: float, shear_d: float) -> dict:
    """The scene at stiffness number ``kappa`` (E for it at the scene's lid pressure) and, with ``shear_d``,
    ending after its first shear phase cut to that travel (pure)."""
    sc = copy.deepcopy(sc)
    if kappa:
        gr, c = sc["grains"], sc["confinement"]
        if not c["pressure"]:
            raise SystemExit(f"{sc['name']}: --kappa needs a scene with confinement.pressure")
        gr["youngs_modulus"] = youngs_for_kappa(kappa, c["pressure"], gr["poisson"])
    if shear_d:
        k = next(i for i, ph in enumerate(sc["phases"]) if ph["kind"] == "shear")
        sc["phases"] = sc["phases"][:k + 1]
        sc["phases"][k]["travel_d"] = shear_d
    return sc


def summary(rows, p: dict) -> dict:
    """Numbers of one run's lid.txt (pure)."""
    a = np.array(rows)
    e = a[:, 2] / p["lid"]["target_force"] - 1
    lid_ph = next(ph for ph in p["phases"] if ph["name"] == p["lid"]["phase"])
    bad = np.where((np.abs(e) > 0.02) & (a[:, 0] <= lid_ph["step_end"]))[0]
    settle = int(a[bad[-1] + 1, 0] - lid_ph["step_start"]) if len(bad) and bad[-1] + 1 < len(a) else None
    shear = np.zeros(len(a), bool)
    for ph in p["phases"]:
        if ph["kind"] == "shear":
            shear |= (a[:, 0] > ph["step_start"]) & (a[:, 0] <= ph["step_end"])
    out = {"within_2pct_after_d": settle / p["steps_per_d"] if settle is not None else None}
    for w in (1.0, 0.25):
        lid = {**p["lid"], "window_d": w}
        out[f"worst_window_{w:g}d"] = servo_check(rows, p["phases"], lid, p["steps_per_d"])["worst_window_error"]
    out.update(sample_std=float(e[shear].std()), sample_max=float(np.abs(e[shear]).max()))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="smoke_lid")
    ap.add_argument("--kappa", type=float, default=0.0, help="stiffness number (sets E at the scene's P)")
    ap.add_argument("--shear-d", type=float, default=0.0, help="end after the first shear phase, this long")
    ap.add_argument("settings", nargs="+", help="kp,ki,vel_factor")
    args = ap.parse_args(argv)
    base = variant(load_scene(args.scene), args.kappa, args.shear_d)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    for s in args.settings:
        kp, ki, vf = map(float, s.split(","))
        sc = copy.deepcopy(base)
        sc["confinement"].update(kp=kp, ki=ki, vel_max=vf * sc["numerics"]["wall_speed"])
        p = plan(sc)
        tag = (f"_k{args.kappa:g}" if args.kappa else "") + (f"_s{args.shear_d:g}" if args.shear_d else "")
        d = Path("runs/tune_lid") / f"{args.scene}{tag}_kp{kp:g}_ki{ki:g}_v{vf:g}"
        d.mkdir(parents=True, exist_ok=True)
        (d / "in.couette").write_text(render(sc, p))
        t0 = time.monotonic()
        with open(d / "screen.txt", "w") as fh:
            subprocess.run(["liggghts", "-in", "in.couette"], cwd=d, stdout=fh, stderr=subprocess.STDOUT, env=env)
        print(json.dumps({"kappa": p["lid"]["kappa"], "E": sc["grains"]["youngs_modulus"], "kp": kp, "ki": ki,
                          "vel_max": sc["confinement"]["vel_max"], "steps": p["total_steps"], "dt": p["dt"],
                          "wall_s": round(time.monotonic() - t0, 1), **summary(read_lid(d / "lid.txt"), p)}),
              flush=True)


if __name__ == "__main__":
    main()
