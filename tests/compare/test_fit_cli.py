"""python -m compare fit-stz on a CSV made by the STZ solver (known truth), and its errors."""
import json

import numpy as np
import pandas as pd
import pytest
from cli_inprocess import run_compare

import stz

pytestmark = pytest.mark.slow     # fits through the command line

CELL = stz.Cell(r_in=0.102, r_out=0.146)
TRUE = stz.Params(zeta=100.0, gamma=18000.0, lam=0.04, mu_over_sf=100.0)


def _cli(*args):
    return run_compare("fit-stz", *args)


def test_fit_stz_command_recovers_parameters(tmp_path):
    r = np.linspace(0.102, 0.146, 8)[1:-1]
    theta = np.linspace(0.02, 0.4, 12)
    sol = stz.solve(TRUE, CELL, m0=0.0, segments=[-1.0, 0.4], tau=np.concatenate([[1.0], 1.0 + theta]), radii=r,
                    rtol=1e-8)
    u = sol.u[1:] - sol.u[0]
    rng = np.random.default_rng(3)
    rows = [{"theta": t, "r": rr, "u": uu + rng.normal(0, 1e-5)} for t, ur in zip(theta, u) for rr, uu in zip(r, ur)]
    pd.DataFrame(rows).to_csv(tmp_path / "disp.csv", index=False)
    out = tmp_path / "fit.json"
    p = _cli("--displacement", str(tmp_path / "disp.csv"), "--r-in", "0.102", "--r-out", "0.146",
             "--fix", "mu_over_sf=100", "--out", str(out))
    assert p.returncode == 0, p.stderr
    fit = json.loads(out.read_text())
    for k in ("lam", "gamma", "zeta", "mu_over_sf", "r_f", "lam_stderr", "gamma_stderr", "zeta_stderr", "r_f_stderr"):
        assert k in fit and np.isfinite(fit[k])
    assert abs(fit["lam"] - 0.04) < 4 * fit["lam_stderr"] + 1e-3
    assert abs(fit["r_f"] - 0.1156) < 4 * fit["r_f_stderr"] + 5e-4
    assert fit["mu_over_sf"] == 100.0 and "mu_over_sf_stderr" not in fit


def test_fit_stz_command_names_a_missing_column(tmp_path):
    pd.DataFrame({"theta": [0.1], "radius": [0.12], "u": [0.0]}).to_csv(tmp_path / "bad.csv", index=False)
    p = _cli("--displacement", str(tmp_path / "bad.csv"), "--r-in", "0.102", "--r-out", "0.146",
             "--out", str(tmp_path / "f.json"))
    assert p.returncode != 0
    assert "bad.csv" in p.stderr and "'r'" in p.stderr


def test_fit_stz_command_rejects_too_few_rings(tmp_path):
    rows = [{"theta": t, "r": r, "u": 0.0} for t in (0.1, 0.2, 0.3, 0.4) for r in (0.11, 0.12)]
    pd.DataFrame(rows).to_csv(tmp_path / "two.csv", index=False)
    p = _cli("--displacement", str(tmp_path / "two.csv"), "--r-in", "0.102", "--r-out", "0.146",
             "--out", str(tmp_path / "f.json"))
    assert p.returncode == 2 and "at least 3" in p.stderr
