"""Run a test module's reader tests through both text paths: the compiled kernel and pandas."""
import os

import pytest

from compare.io import _cparse


@pytest.fixture(params=["compiled", "pandas"], autouse=True)
def parse_path(request, monkeypatch):
    if request.param == "compiled":
        if not _cparse.available():
            # CI runs on a machine with gcc: there a missing kernel is a failure, never a silent skip
            if os.environ.get("CI"):
                pytest.fail("the compiled row kernel did not build: is a C compiler (cc/gcc) installed?")
            pytest.skip("no C compiler (cc) here: the compiled kernel is unavailable (pandas path still tested)")
    else:
        monkeypatch.setattr(_cparse, "_lib", None)
        monkeypatch.setattr(_cparse, "_tried", True)
    return request.param
