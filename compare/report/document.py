"""The report: Markdown, and HTML with the figures inline, built from blocks so both say the same
(compare.report.text); the sections live in sections_runs and sections_models; summary.json beside."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from compare.study import sizes
from compare.report.text import (
    Doc,
    method_text,
    ReportInputs,
)
from compare.report.sections_models import (
    section_convergence,
    section_error_cost,
    section_m_fabric,
    section_models,
    section_slip,
    section_stages,
    section_stress_law,
    set_status,
)
from compare.report.sections_runs import section_cell, section_dem_runs, section_fit, section_observations
from compare.report.sections_size import section_size
from compare.report.verdict import section_verdict


def write(out_dir: Path, name: str, groups, figs: dict, solver_tab, dem_tab, stages: dict, bench_dir: Path,
          conv_tab=None) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = Doc()
    doc.h(1, f"STZ theory against DEM: shear reversal in a Taylor-Couette cell ({name})")
    inputs = ReportInputs(groups, figs, solver_tab, dem_tab, stages, Path(bench_dir), conv_tab,
                          set_status(name, groups, conv_tab))
    section_verdict(doc, inputs)          # first on the page: the table at a glance, then its paragraph
    doc.h(2, "What was run")
    doc.p("DEM: LIGGGHTS runs of the scenes below through the protocol: shear negative to steady state, stop, "
          "restart negative, stop, positive (the reversal), stop, positive again. STZ: the model of Falk, Toiya & "
          "Losert (eqs. 12-20) solved for the cell and fitted to the ring displacements after the reversal and to "
          "the normalised torque. Every number is the mean over independent replicas (seeds only differ) with its "
          "95 % interval across them, unless it says otherwise.")
    section_dem_runs(doc, inputs)
    section_cell(doc, inputs, out_dir)        # the cell's own checks: stresses that close, P(z), stops, lid
    for section in (section_fit, section_size, section_observations, section_m_fabric, section_slip,
                    section_stress_law, section_models, section_convergence, section_error_cost, section_stages):
        section(doc, inputs)

    md = out_dir / "report.md"
    md.write_text(doc.markdown(out_dir))
    (out_dir / "report.html").write_text(doc.html(f"STZ vs DEM ({name})"))
    (out_dir / "summary.json").write_text(json.dumps(summary(groups, conv_tab), indent=1, default=_json))
    return md


def _json(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.integer | np.floating | np.bool_):
        return o.item()
    return str(o)


def summary(groups, conv_tab=None) -> dict:
    """Machine-readable: every number with its interval and the replica count, per scene."""
    out = {}
    for g in groups:
        out[g.name] = {
            "label": g.label, "n_replicas": g.n, "interval": method_text(g),
            "numbers": {k: iv.to_dict() for k, iv in g.summary.items()},
            "per_replica": g.numbers,
            "joint_fit": g.joint.as_dict() if g.joint else None,
            "replica_fits": [ra.fit.as_dict() for ra in g.runs],
            "skill": g.skill.to_dict() if g.skill else None,
            "skill_lam_fabric": g.skill_lam_fabric.to_dict() if g.skill_lam_fabric else None,
            "sensitivity": None if g.sensitivity is None else g.sensitivity.to_dict(orient="records"),
            "stress_law": [ra.stress_law for ra in g.runs],
            "stress_law_fits": g.stress_fits,
            "stz_vs_ngf": None if g.models is None else g.models.to_dict(orient="records"),
            "ngf_fits": None if g.models is None else g.models.attrs.get("ngf_fits"),
            "stz_vs_ngf_held_out": None if g.models is None else _plain(g.models.attrs.get("held_out")),
            "m_verdict": _m_verdict(g.mverdict),
            "slip": None if g.slip is None else _plain(g.slip),
        }
    if conv_tab is not None and len(conv_tab):
        # the twin's Verdict sentence once per twin, not on each of its rows
        out["convergence"] = conv_tab.drop(columns=["twin_verdict"], errors="ignore").to_dict(orient="records")
        if "twin_verdict" in conv_tab:
            out["convergence_verdicts"] = dict(zip(conv_tab["twin"], conv_tab["twin_verdict"]))
    if sizes.is_size_study(groups):
        # NaN (no interval, no expectation) as null: summary.json stays strict JSON
        contrasts = [{k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in c.items()}
                     for c in sizes.size_contrasts(groups)]
        out["sizes"] = {"cells": _plain(sizes.size_rows(groups)), "contrasts": contrasts}
    return out


def _plain(o):
    """Dataclasses (intervals, flip results) as dicts, recursively: json's default= sees only the leaves."""
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return {f.name: _plain(getattr(o, f.name)) for f in dataclasses.fields(o)}
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_plain(v) for v in o]
    return o


def _m_verdict(mv) -> dict | None:
    """The Verdict's decomposition (ln MSE ratios with intervals), per-replica rows, the replica count each row
    needs, the out-of-sample parameters and the flip test (the bulky decomposition internals are left out)."""
    if mv is None:
        return None
    flip = mv.flip
    return {"rows": _plain(mv.rows), "per_replica": _plain(mv.per_replica), "replicas_needed": _plain(mv.needed),
            "out_of_sample": mv.out_of_sample, "parameters": _plain(mv.params), "charged_to": mv.charged,
            "n_replicas": mv.n_rep, "n_rings": mv.n_rings, "n_boot": mv.n_boot, "method": mv.method,
            "flip": None if flip is None else {
                "misfit": _plain(flip.misfit), "lambda_flip": _plain(flip.lambda_flip),
                "trend_measured": _plain(flip.trend_measured), "trend_stz": _plain(flip.trend_stz),
                "resolution": flip.resolution, "measured": _plain(flip.measured)}}

