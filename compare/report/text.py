"""The report's building blocks: number formatting, interval text, the block document (Markdown and HTML)."""
from __future__ import annotations

import base64
import html
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from compare.report.figure_data import with_replicas
from compare.stats.stationarity import PROFILE
from compare.study import replicas
from compare.study.sensitivity import quoted_interval, side


def num(x, fmt=".3g"):
    if x is None:
        return "–"
    try:
        if not np.isfinite(x):
            return "–"
    except TypeError:
        return str(x)
    return format(x, fmt)


def plus_minus(v, e, fmt=".3g"):
    return f"{num(v, fmt)} ± {num(e, '.2g')}" if e is not None else num(v, fmt)


def estimate_text(fit, key, fmt=".3g"):
    """A fit parameter as 'value ± se', 'value (on its bound)' (the data push it past its bound: a bound, not an
    estimate) or 'value (fixed)'."""
    if key in getattr(fit, "at_bound", ()):
        return f"{num(fit.values[key], fmt)} (on its bound)"
    se = fit.stderr.get(key)
    return plus_minus(fit.values[key], se, fmt) + ("" if se is not None else " (fixed)")


class Doc:
    def __init__(self):
        self.blocks = []

    def h(self, level, text):
        self.blocks.append(("h", level, text))

    def p(self, text):
        self.blocks.append(("p", text))

    def table(self, header, rows):
        self.blocks.append(("table", header, [[str(c) for c in r] for r in rows]))

    def img(self, path: Path, caption: str):
        self.blocks.append(("img", path, caption))

    def pre(self, text):
        self.blocks.append(("pre", text))

    def warn(self, text):
        """A finding that limits what the report may claim: bold in Markdown, red in HTML."""
        self.blocks.append(("warn", text))

    def markdown(self, base: Path) -> str:
        out = []
        for b in self.blocks:
            if b[0] == "h":
                out.append("#" * b[1] + " " + b[2])
            elif b[0] == "p":
                out.append(b[1])
            elif b[0] == "table":
                out.append("| " + " | ".join(b[1]) + " |")
                out.append("|" + "---|" * len(b[1]))
                out.extend("| " + " | ".join(r) + " |" for r in b[2])
            elif b[0] == "img":
                out.append(f"![{b[2]}]({Path(os.path.relpath(b[1], base)).as_posix()})\n\n*{b[2]}*")
            elif b[0] == "pre":
                out.append(b[1])
            elif b[0] == "warn":
                out.append(f"**WARNING: {b[1]}**")
            out.append("")
        return "\n".join(out)

    def html(self, title: str) -> str:
        out = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
               "<style>body{font-family:sans-serif;max-width:60em;margin:auto;padding:1em}"
               "table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #bbb;padding:2px 6px;"
               "font-size:90%}img{max-width:100%}figcaption{font-size:90%;color:#444}</style></head><body>"]
        for b in self.blocks:
            if b[0] == "h":
                out.append(f"<h{b[1]}>{html.escape(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                out.append(f"<p>{html.escape(b[1])}</p>")
            elif b[0] == "table":
                out.append("<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in b[1]) + "</tr>")
                out.extend("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in b[2])
                out.append("</table>")
            elif b[0] == "img":
                data = base64.b64encode(b[1].read_bytes()).decode()
                out.append(f"<figure><img src='data:image/png;base64,{data}'><figcaption>{html.escape(b[2])}"
                           "</figcaption></figure>")
            elif b[0] == "pre":
                out.append(f"<pre>{html.escape(b[1])}</pre>")
            elif b[0] == "warn":
                out.append(f"<p style='color:#b00;font-weight:bold'>WARNING: {html.escape(b[1])}</p>")
        out.append("</body></html>")
        return "\n".join(out)


@dataclass
class ReportInputs:
    groups: list                  # compare.study.replicas.Group, one per scene (convergence twins excluded)
    figs: dict
    solver_tab: object
    dem_tab: object
    stages: dict
    bench_dir: Path
    conv_tab: object = None
    set_status: list = field(default_factory=list)   # what of the set is not in the report (sections_models)


def png_of(paths):
    return next((p for p in paths if p.suffix == ".png"), None) if paths else None


def interval_text(g, key, fmt=".3g"):
    """'mean [lo, hi]' of a quantity across the replicas of group g ('mean (1 replica)' for one)."""
    iv = g.summary.get(key)
    if iv is None:
        return "–"
    if not np.isfinite(iv.lo):
        return f"{num(iv.mean, fmt)} (1 replica)"
    return f"{num(iv.mean, fmt)} [{num(iv.lo, fmt)}, {num(iv.hi, fmt)}]"


def method_text(g) -> str:
    iv = next(iter(g.summary.values()), None)
    if iv is None:
        return "no numbers"
    if iv.n == 1:
        return "one replica: no run-to-run scatter, so no interval; numbers are one realisation"
    return (f"{iv.n} replicas, 95 % intervals by {iv.method.replace(' on log (geometric mean)', '')} across replicas "
            "(on log values for the scale parameters lambda, gamma, zeta, mu/s_f and a*: a geometric mean with a "
            "multiplicative interval)")


def skill_interval_text(res, n_rep: int) -> str:
    """The skill against one null with the interval the verdict reads (`sensitivity.quoted_interval`: across
    replicas with 3 or more, else the pooled block bootstrap)."""
    pi = quoted_interval(res, n_rep)
    return f"{num(pi.mean, '.2f')} [{num(pi.lo, '.2f')}, {num(pi.hi, '.2f')}]"


def beats(res, n_rep: int) -> str:
    return {1: "better", -1: "worse", 0: "not distinguishable"}[side(quoted_interval(res, n_rep))]


def failing_text(f) -> str:
    return ", ".join(f"{ring_text(r)} {q}" for r, q in f)


def ring_text(r) -> str:
    """Rings are numbered from 1 at the inner wall in the report; PROFILE rows test the whole profile."""
    return "profile" if int(r) == PROFILE else f"ring {int(r) + 1}"


def profile_drift(st) -> str:
    names = {"omega_beyond_ring1": "the flow beyond ring 1", "a_rt_ring_mean": "the ring-mean fabric a_rt"}
    return "; ".join(f"{names.get(q, q)} {100 * lo:+.0f} % to {100 * hi:+.0f} %"
                     for q, (lo, hi) in st.get("profile_drift", {}).items())


def stationarity_warning(g) -> str | None:
    """Red: the preparation's drift test failed (the state is not called steady)."""
    st = replicas.stationarity(g)
    if st.get("stationary") is not False:
        return None
    where = "over the replicas" if st["test"] == "replicas" else "in the single run"
    return (f"{g.label}: the preparation did not reach a measured steady state {where} "
            f"({failing_text(st['failing'])}; test: {st['rule']}). The 'steady state' below is the second half of "
            "the same-drive shear before the reversal, not a state shown to be stationary; numbers that rest on "
            "it (the steady profile, a*, m before the reversal) carry that caveat.")


def stationarity_sentence(g) -> str:
    """What the stationarity tests show, for the Verdict: the drift test and how small a drift it excludes."""
    st = replicas.stationarity(g)
    if st.get("stationary") is None:
        return f"The preparation was not tested for a steady state ({st.get('why')})."
    if st["stationary"] is False:
        return "The preparation did not reach a measured steady state (the warning above)."
    how = "over the replicas" if st["test"] == "replicas" else "in the single run, within-run test only"
    s = (f"The preparation is steady as far as the test sees ({how}: no ring and neither profile measure drifts "
         "between its last two quarters)")
    if st.get("within_margin") is None:
        return s + "."
    drift = profile_drift(st)
    if st["within_margin"]:
        return s + f", and steady within {100 * st['margin']:.0f} % per quarter ({drift}; 90 % intervals)."
    return (s + f"; steady within {100 * st['margin']:.0f} % per quarter is not shown ({drift}; 90 % intervals "
            "from quarter 3 to 4): a drift of that size is not excluded, and the intervals narrow as "
            "1/sqrt(replicas).")


def mean_interval_text(m, lo, hi, fmt=".3g") -> str:
    return f"{num(m, fmt)} [{num(lo, fmt)}, {num(hi, fmt)}]" if np.isfinite(lo) else num(m, fmt)


def numbers_text(values, fmt=".3g") -> str:
    """A list of numbers in the report's format ('6.41, 5.52, 5.49'), e.g. the bootstrap block lengths."""
    return ", ".join(num(v, fmt) for v in values)


def replica_text(g, i: int = 0) -> str:
    """Replica i of group g as the report counts them, from 1, with its run name: 'replica 1 (default_1mm_r1)'."""
    return f"replica {i + 1} ({g.runs[i].name})"


def numerical_settings_text(conv_tab) -> str:
    """Where the DEM's timestep and stiffness are checked: the convergence section when its set ran, else how
    to run it."""
    if conv_tab is not None and len(conv_tab):
        return "DEM numerical settings (timestep, stiffness): see 'Numerical convergence on ensemble means'."
    return ("DEM numerical settings (timestep, stiffness): not checked in this report; the section 'Numerical "
            "convergence on ensemble means' comes with the stiffness ladder (`make dem SCENE=stiffness`: the lid "
            "cell at kappa 390, 1e3 (the default's), 3e3, 1e4, and dt / 2 at 1e3; hours here), the default's own "
            "twin at kappa 1e4 (`make dem SCENE=kappa`; hours here) or the 4 g cell's twins "
            "(`make dem SCENE=gravity_convergence`: dt / 2 and E x 10); docs/liggghts.md has what they measured.")


ERROR_COST_HEADER = ["scene", "replica", "observable", "frames per window", "independent windows", "cost (CPU s)",
                     "relative error of one window"]


def error_cost_rows(dem_tab, groups) -> list[list]:
    """Rows under ERROR_COST_HEADER: the DEM error-vs-cost table with each replica named
    (``figure_data.with_replicas``: the run's name, else 'replica k' from 1)."""
    return [[r.run, r.replica, r.observable, r.frames, r.windows, num(r.cost_s), num(r.sem_rel)]
            for r in with_replicas(dem_tab, groups).itertuples()]
