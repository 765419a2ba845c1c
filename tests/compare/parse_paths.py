"""Run a test module's reader tests through both text paths: the compiled numba kernel and pandas."""
import pytest

from compare.io import _rowparse


def require_kernel(monkeypatch):
    """Load the compiled kernel for this test, whatever the user chose: numba is a core dependency, so a kernel
    that does not load is a bug and fails. STZ_DEM_PURE_PYTHON=1 (a user's switch to the pandas path) is lifted
    for the test, so both paths are always tested and nothing is skipped."""
    monkeypatch.delenv("STZ_DEM_PURE_PYTHON", raising=False)
    monkeypatch.setattr(_rowparse, "_kernel", None)
    monkeypatch.setattr(_rowparse, "_tried", False)
    monkeypatch.setattr(_rowparse, "_error", None)
    if not _rowparse.available():
        pytest.fail(f"the compiled row kernel (compare.io._rowkernel, numba) did not load: "
                    f"{_rowparse.unavailable_reason()}")


@pytest.fixture(params=["compiled", "pandas"], autouse=True)
def parse_path(request, monkeypatch):
    if request.param == "compiled":
        require_kernel(monkeypatch)
    else:
        monkeypatch.setattr(_rowparse, "_kernel", None)
        monkeypatch.setattr(_rowparse, "_tried", True)
    return request.param
