"""The size rules (issue 17): no function longer than 80 lines and no module longer than 450
lines in the packages, the numba kernels excepted (a compiled loop reads best in one piece)."""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("compare", "dem_inputs", "stz", "ngf")
KERNELS = {"compare/io/_rowkernel.py", "stz/rodas_jit.py"}
MAX_FUNCTION, MAX_MODULE = 80, 450


def _modules():
    for pkg in PACKAGES:
        for p in sorted((REPO / pkg).rglob("*.py")):
            rel = p.relative_to(REPO).as_posix()
            if rel not in KERNELS:
                yield rel, p.read_text()


def test_no_long_modules_or_functions():
    long = []
    for rel, src in _modules():
        if src.count("\n") > MAX_MODULE:
            long.append(f"{rel}: {src.count(chr(10))} lines")
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION:
                    long.append(f"{rel}:{node.lineno} {node.name}: {n} lines")
    assert not long, "split these (limits: functions 80 lines, modules 450):\n" + "\n".join(long)


def test_the_rule_sees_the_packages():
    mods = dict(_modules())
    assert len(mods) > 60 and "compare/pipeline.py" in mods and "stz/rodas_jit.py" not in mods
