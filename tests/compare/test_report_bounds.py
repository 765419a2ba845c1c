"""A fit parameter left on its bound is reported as a bound, not as an estimate with an error (report text and the
convergence table's note)."""
from types import SimpleNamespace as NS

from compare.report.sections_runs import bound_lines
from compare.report.text import estimate_text
from compare.study.replicas import _bound_text


def _fit(at_bound=()):
    return NS(values={"zeta": 1.0, "lam": 0.024}, stderr={"zeta": float("nan"), "lam": 0.003}, at_bound=at_bound)


def _group(name, fits, joint=None):
    runs = [NS(fit=f, meta={"scene": {"replica": i + 1}}) for i, f in enumerate(fits)]
    return NS(label=name, runs=runs, n=len(runs), joint=joint)


def test_estimate_text_says_on_its_bound_and_never_prints_a_nan_error():
    assert estimate_text(_fit(("zeta",)), "zeta") == "1 (on its bound)"
    assert estimate_text(_fit(("zeta",)), "lam") == "0.024 ± 0.003"
    assert estimate_text(NS(values={"lam": 0.02}, stderr={}, at_bound=()), "lam") == "0.02 (fixed)"


def test_bound_lines_name_the_replica_and_the_joint_fit():
    g = _group("dt/2", [_fit(("zeta",)), _fit()], joint=_fit(("zeta",)))
    (line,) = bound_lines([g, _group("base", [_fit(), _fit()])])
    assert line.startswith("dt/2:") and "zeta in replica 1" in line and "zeta in the joint fit" in line
    assert "replica 2" not in line


def test_convergence_note_counts_replicas_on_the_bound():
    base, twin = _group("b", [_fit(), _fit(), _fit()]), _group("t", [_fit(("zeta",)), _fit()])
    assert _bound_text("zeta", base, twin) == "twin: 1 of 2 on its bound"
    assert _bound_text("lam", base, twin) == ""


def test_convergence_row_carries_the_bound_note():
    import pandas as pd
    from compare.report.sections_models import convergence_rows
    row = {"base": "b", "twin": "t", "change": "dt", "quantity": "zeta", "n_base": 3, "n_twin": 2, "base_mean": 40.0,
           "twin_mean": 61.0, "diff": 21.0, "lo": 1.0, "hi": 41.0, "changed": True}
    tab = pd.DataFrame([{**row, "at_bound": "twin: 1 of 2 on its bound"}, {**row, "at_bound": ""}])
    marked, plain = convergence_rows(tab)
    assert marked[-1] == "changed (twin: 1 of 2 on its bound)" and plain[-1] == "changed"
