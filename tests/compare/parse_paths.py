"""Run a test module's reader tests through both text paths: the compiled kernel and pandas."""
import pytest

from compare.io import _cparse


@pytest.fixture(params=["compiled", "pandas"], autouse=True)
def parse_path(request, monkeypatch):
    if request.param == "compiled":
        if not _cparse.available():
            pytest.skip("no C compiler here: the compiled kernel is unavailable (pandas path still tested)")
    else:
        monkeypatch.setattr(_cparse, "_lib", None)
        monkeypatch.setattr(_cparse, "_tried", True)
    return request.param
