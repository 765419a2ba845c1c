"""The packages import one way: compare -> {dem_inputs, stz}; dem_inputs and stz import nothing of the suite.

Walks every module's source with ``ast`` (so a lazy import inside a function counts too).
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SUITE = ("dem_inputs", "stz", "compare", "ngf")
# package -> suite packages it must not import
FORBIDDEN = {"dem_inputs": {"compare", "stz", "ngf"}, "stz": {"compare", "dem_inputs", "ngf"},
             "ngf": {"compare", "dem_inputs", "stz"}}


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out & set(SUITE)


def modules(pkg: str):
    return sorted((REPO / pkg).rglob("*.py")) if (REPO / pkg).is_dir() else []


@pytest.mark.parametrize("pkg", sorted(FORBIDDEN))
def test_package_imports_point_one_way(pkg):
    bad = {str(p.relative_to(REPO)): sorted(imports_of(p) & FORBIDDEN[pkg]) for p in modules(pkg)}
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, f"{pkg} must not import {sorted(FORBIDDEN[pkg])}: {bad}"


def test_the_walker_sees_lazy_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from compare.io import open_dump\n    import stz.rate\n")
    assert imports_of(f) == {"compare", "stz"}


def test_compare_uses_both_lower_packages():
    used = set().union(*(imports_of(p) for p in modules("compare")))
    assert {"dem_inputs", "stz"} <= used


# Inside compare/: each layer imports only from itself and the layers below (the map in compare/__init__.py).
LAYERS = {"io": 0, "geometry": 0, "observables": 1, "stats": 2, "runs": 3, "models": 4, "study": 5, "report": 6,
          "pipeline": 7, "commands": 8, "__main__": 9, "__init__": 9}


def compare_layer_of(dotted: str) -> str:
    """'compare.models.stz_fit' -> 'models'; 'compare' alone -> '__init__'."""
    parts = dotted.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def compare_imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), str(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "compare"}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] == "compare":
            mods = [node.module] if node.module != "compare" else [f"compare.{a.name}" for a in node.names]
            out |= set(mods)
    return out


def test_compare_modules_import_absolutely():
    rel = [str(p.relative_to(REPO)) for p in modules("compare")
           if any(isinstance(n, ast.ImportFrom) and n.level > 0 for n in ast.walk(ast.parse(p.read_text())))]
    assert not rel, f"relative imports hide the layer a module reaches into: {rel}"


def test_compare_layers_import_downwards():
    bad = []
    for p in modules("compare"):
        own = compare_layer_of("compare." + ".".join(p.relative_to(REPO / "compare").with_suffix("").parts))
        for dotted in compare_imports_of(p):
            other = compare_layer_of(dotted)
            if LAYERS[other] > LAYERS[own]:
                bad.append(f"{p.relative_to(REPO)} ({own}) imports {dotted} ({other})")
    assert not bad, "compare/ imports must point down the layers:\n" + "\n".join(bad)


def test_every_compare_module_has_a_layer():
    tops = {p.relative_to(REPO / "compare").parts[0].removesuffix(".py") for p in modules("compare")}
    assert tops <= set(LAYERS), f"add {sorted(tops - set(LAYERS))} to LAYERS and to the map in compare/__init__.py"


def test_the_layer_walker_sees_upward_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("from compare import pipeline\nfrom compare.study.analysis import RunAnalysis\n")
    assert {compare_layer_of(d) for d in compare_imports_of(f)} == {"pipeline", "study"}
