"""`python -m compare COMMAND ...` run in this process: the same `compare.__main__.main` the module runs, with its
stdout, stderr and exit code captured, without paying a fresh interpreter's imports and kernel loads per call
(tests/test_cli_messages.py runs the module itself in a subprocess)."""
from __future__ import annotations

import contextlib
import io
from types import SimpleNamespace

from compare.__main__ import main


def run_compare(*args: str) -> SimpleNamespace:
    """returncode, stdout, stderr of `python -m compare *args`, as subprocess.run would give them."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:          # argparse's usage errors exit 2; sys.exit("message") prints it, exits 1
            if isinstance(exc.code, str):
                print(exc.code, file=err)
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    return SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())
