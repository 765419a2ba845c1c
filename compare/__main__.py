"""Command line: ``python -m compare <command> [options]``.

Each command lives in its own module under ``compare.commands`` with ``HELP``, ``add_arguments(parser)``
and ``run(args) -> int``; only the chosen one is imported to run (all are imported for ``--help``).
The suite's own errors (a bad scene, a failed or unfinished run, a malformed dump, a fit or solver that
failed) end any command with one or two lines that name the file or key, and exit status 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = {
    "rings": "compare.commands.rings",
    "displacement": "compare.commands.displacement",
    "fabric": "compare.commands.fabric",
    "torque": "compare.commands.torque",
    "stress": "compare.commands.stress",
    "fit-stz": "compare.commands.fit_stz",
    "fit-ngf": "compare.commands.fit_ngf",
    "pipeline": "compare.commands.pipeline",
}


def user_errors() -> tuple[type[BaseException], ...]:
    """The exceptions that mean "the input is wrong or a stage failed", not "the code is wrong"."""
    import dem_inputs
    import ngf
    import stz
    from compare.io.errors import DumpFormatError
    from compare.models.ngf_fit import NGFFitError
    from compare.models.stz_fit import FitError
    from compare.runs.run import RunError as AnalysisRunError
    return (dem_inputs.SceneError, dem_inputs.RunError, AnalysisRunError, DumpFormatError, FitError, NGFFitError,
            stz.SolverError, ngf.SolverError, FileNotFoundError)


def _overview() -> str:
    lines = ["usage: python -m compare COMMAND [options]   (python -m compare COMMAND --help for its options)", "",
             "commands:"]
    for name, mod in COMMANDS.items():
        first = importlib.import_module(mod).HELP.split(". ")[0].split(" (columns")[0].rstrip(".")
        lines.append(f"  {name:<13} {first}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_overview())
        return 0
    if argv[0] not in COMMANDS:
        print(_overview(), file=sys.stderr)
        print(f"error: unknown command {argv[0]!r}", file=sys.stderr)
        return 2
    name = argv[0]
    module = importlib.import_module(COMMANDS[name])
    parser = argparse.ArgumentParser(prog=f"python -m compare {name}", description=module.HELP)
    module.add_arguments(parser)
    args = parser.parse_args(argv[1:])
    try:
        return int(module.run(args) or 0)
    except user_errors() as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
