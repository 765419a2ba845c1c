"""Report section of the size study: the fitted STZ parameters against gap/d beside the paper's (compare.study.sizes).
Only when the set's scenes differ in gap/d or in grain size."""
from __future__ import annotations

import math

from compare.study import sizes
from compare.report.text import Doc, num, ReportInputs

_NAMES = {"lam": "lambda", "gamma": "gamma", "zeta": "zeta", "mu_over_sf": "mu/s_f"}


def _iv(iv) -> str:
    if iv is None:
        return "–"
    if not math.isfinite(iv.lo):
        return f"{num(iv.mean)} (1 replica)"
    return f"{num(iv.mean)} [{num(iv.lo)}, {num(iv.hi)}]"


def contrast_text(c: dict) -> str:
    """'0.81 [0.20, 1.40] (paper's power law 2.43: excluded)': a ln ratio, its interval and what is expected."""
    if not math.isfinite(c["lo"]):
        return f"{num(c['ln_ratio'], '.2f')} (no scatter on either side)"
    out = f"{num(c['ln_ratio'], '.2f')} [{num(c['lo'], '.2f')}, {num(c['hi'], '.2f')}]"
    if math.isfinite(c["expected"]):
        who = "paper's power law" if c["kind"] == "size" else "scale-free"
        out += f" ({who} {num(c['expected'], '.2f')}: {'consistent' if c['consistent'] else 'excluded'})"
    return out


def section_size(doc: Doc, inputs: ReportInputs):
    groups = inputs.groups
    if not sizes.is_size_study(groups):
        return
    doc.h(2, "Size: the STZ parameters against gap/d")
    doc.p("Per scene: the mean of the per-replica fits with its 95 % interval across replicas (geometric). The "
          f"paper fitted lambda = {sizes.PAPER_LAMBDA[0.001]:g} to 1 mm and {sizes.PAPER_LAMBDA[0.002]:g} to 2 mm "
          f"grains in one cell (gap/d = 44 and 22); read as a power law of gap/d, lambda ~ (gap/d)^"
          f"{sizes.PAPER_EXPONENT:.0f}, the last column gives it at each cell's mobile gap/d.")
    rows = [[r["scene"], num(r["d_mm"]), num(r["gap_d"]), num(r["r_in_d"]), str(r["n"])]
            + [_iv(r[k]) for k in sizes.PARAMETERS] + [num(r["paper_lam"])] for r in sizes.size_rows(groups)]
    doc.table(["scene", "d (mm)", "mobile gap / d", "r_in / d", "replicas"]
              + [_NAMES[k] for k in sizes.PARAMETERS] + ["paper's lambda at this gap/d"], rows)
    cons = sizes.size_contrasts(groups)
    if cons:
        doc.p("Pairs: ln(parameter_b / parameter_a) with its Welch 95 % interval across replicas. 'size': the same "
              "grains in a wider cell, against the paper's power law for lambda; 'scaled': the same cell in units "
              "of d, where nothing may change (a check that the DEM is scale-free).")
        doc.table(["a", "b", "kind", "gap/d a -> b", "parameter", "ln ratio b / a [95 %]"],
                  [[c["a"], c["b"], c["kind"], f"{num(c['gap_a'])} -> {num(c['gap_b'])}", _NAMES[c["parameter"]],
                    contrast_text(c)] for c in cons])
