"""``python -m stz solve CASE.toml``: outputs and validation errors that name the key."""
import csv
import math
import subprocess
import sys

import numpy as np
import pytest

import stz
from stz.cli import main
from stz.model import _positive

CASE = """
[model]
zeta = 100.0
gamma = 18000.0
lam = 0.04
mu_over_sf = 100.0
stress_law = "1/r"
[cell]
r_in = 0.102
r_out = 0.146
[initial]
m0 = -1.0
[protocol]
segments = [0.5, "stop", -0.5]
[output]
tau = [0.0, 0.01, 0.5, 1.0]
radii = [0.102, 0.124, 0.146]
"""


def _read(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_solve_writes_torque_and_profiles(tmp_path):
    case = tmp_path / "case.toml"
    case.write_text(CASE)
    rc = main(["solve", str(case), "--out", str(tmp_path / "t.csv"), "--profiles", str(tmp_path / "p.csv")])
    assert rc == 0
    head, t = _read(tmp_path / "t.csv")
    assert head == ["tau", "theta", "s_in"]
    head, pr = _read(tmp_path / "p.csv")
    assert head == ["tau", "theta", "r", "s", "eps", "m", "phi", "u"]
    assert pr.shape == (4 * 3, 8)
    ref = stz.solve(stz.Params(), stz.CouetteCell(), -1.0, [0.5, "stop", -0.5], tau=[0.0, 0.01, 0.5, 1.0],
                    radii=[0.102, 0.124, 0.146])
    np.testing.assert_array_equal(t[:, 2], ref.s_in)
    np.testing.assert_array_equal(t[:, 1], [0.0, 0.01, 0.5, 0.0])
    np.testing.assert_array_equal(pr[:, 7].reshape(4, 3), ref.u)
    np.testing.assert_array_equal(pr[:, 5].reshape(4, 3), ref.m)


def test_module_entry_point(tmp_path):
    case = tmp_path / "case.toml"
    case.write_text(CASE)
    r = subprocess.run([sys.executable, "-m", "stz", "solve", str(case)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0] == "tau,theta,s_in" and len(lines) == 5


@pytest.mark.parametrize("edit,message", [
    (("zeta = 100.0", "zeta = 0.0"), "[model] zeta: must be > 0"),
    (("zeta = 100.0", "zeta = -3"), "[model] zeta: must be > 0"),
    (("gamma = 18000.0", "gama = 18000.0"), "[model] unknown key 'gama'"),
    (("lam = 0.04\n", ""), "[model] missing key 'lam'"),
    (("r_out = 0.146", "r_out = 0.1"), "[cell] r_out must be > r_in"),
    (("radii = [0.102, 0.124, 0.146]", "radii = [0.102, 0.2]"), "[output] radii: 0.2 is outside the cell"),
    (("tau = [0.0, 0.01, 0.5, 1.0]", "tau = [0.0, 2.0]"), "[output] tau must lie in [0, 1]"),
    (("tau = [0.0, 0.01, 0.5, 1.0]", "tau = [0.5, 0.1]"), "[output] tau must be sorted"),
    (('"stop"', '"halt"'), "[protocol] segments[1]"),
    (("m0 = -1.0", "m0 = -2.0"), "[initial] m0 must lie in [-1, 1]"),
    (('stress_law = "1/r"', 'stress_law = "r"'), "[model] stress_law must be one of"),
    (("[output]", "[outputs]"), "unknown table [outputs]"),
    (("mu_over_sf = 100.0", 'mu_over_sf = "100"'), "[model] mu_over_sf: expected a number"),
])
def test_case_errors_name_the_key(tmp_path, capsys, edit, message):
    case = tmp_path / "case.toml"
    case.write_text(CASE.replace(*edit))
    assert main(["solve", str(case)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(case) in err


def test_missing_file(tmp_path, capsys):
    assert main(["solve", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_solver_options_and_profile_m0(tmp_path):
    case = tmp_path / "case.toml"
    text = CASE.replace("m0 = -1.0", "m0 = {r = [0.102, 0.146], m = [-1.0, -0.5]}")
    text += "[solver]\nrtol = 1e-3\nn_intervals = 20\n"
    case.write_text(text)
    assert main(["solve", str(case), "--out", str(tmp_path / "t.csv")]) == 0
    _, t = _read(tmp_path / "t.csv")
    assert np.all(np.isfinite(t))


def test_grid_options_and_the_error_report(tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text(CASE)
    assert main(["solve", str(case), "--out", str(tmp_path / "auto.csv")]) == 0
    err = capsys.readouterr().err
    assert "estimated error: space" in err and "warning" not in err
    case.write_text(CASE + '[solver]\ngrid = "adaptive"\nn_intervals = 64\n')
    assert main(["solve", str(case), "--out", str(tmp_path / "fixed.csv")]) == 0
    a, b = _read(tmp_path / "auto.csv")[1], _read(tmp_path / "fixed.csv")[1]
    np.testing.assert_allclose(b, a, rtol=1e-4)
    for extra, message in [('grid = "fine"', "[solver] grid must be one of"),
                           ('grid = "auto"\nn_intervals = 64', "[solver] grid = \"auto\" chooses n_intervals"),
                           ("max_intervals = 2", "[solver] max_intervals must be an integer >= 8"),
                           ('engine = "numba"', "[solver] unknown key 'engine'")]:
        case.write_text(CASE + "[solver]\n" + extra + "\n")
        assert main(["solve", str(case)]) == 2
        assert message in capsys.readouterr().err


def test_warning_names_the_case_when_rtol_is_not_met(tmp_path, capsys):
    case = tmp_path / "sharp.toml"
    case.write_text(CASE.replace("zeta = 100.0", "zeta = 1e4").replace("gamma = 18000.0", "gamma = 1e6")
                    + "[solver]\nmax_intervals = 32\n")
    assert main(["solve", str(case), "--out", str(tmp_path / "t.csv")]) == 0
    err = capsys.readouterr().err
    assert f"warning: {case}: rtol=1e-06 not met: estimated spatial error" in err
    assert "raise [solver] max_intervals" in err


STRESS_LAW_CASES = [
    ('stress_law = "power"\nk = 3.0', None),
    ('stress_law = "table"\ntable_r = [0.1, 0.102, 0.12, 0.15]\ntable_g = [1.05, 1.0, 0.7, 0.45]', None),
    ('stress_law = "power"', "[model] k: stress_law='power' needs the exponent k"),
    ('stress_law = "power"\nk = 0.0', "[model] k: must be > 0"),
    ('stress_law = "power"\nk = 0.2', "[model] k must be a finite number >= 0.5"),
    ('stress_law = "power"\nk = "3"', "[model] k: expected a number"),
    ('stress_law = "table"\ntable_r = [0.1, 0.15]\ntable_g = [1.0, 0.7, 0.5]', "[model] table_r and table_g must"),
    ('stress_law = "table"\ntable_r = [0.1, 0.15]\ntable_g = [1.0, 1.5]', "[model] table_g must be strictly"),
    ('stress_law = "table"\ntable_r = [0.1, 0.15]\ntable_g = [1.0, -0.5]', "[model] table_g must be positive"),
    ('stress_law = "table"\ntable_r = [0.11, 0.15]\ntable_g = [1.0, 0.5]', "[model] table_r covers [0.11, 0.15]"),
    ('stress_law = "table"\ntable_r = [0.1, 0.15]\ntable_g = [3.0, 0.5]', "[model] table_g must be normalised"),
    ('stress_law = "table"\ntable_r = []\ntable_g = [1.0]', "[model] table_r: expected a non-empty list"),
]


@pytest.mark.parametrize("law,message", STRESS_LAW_CASES)
def test_stress_law_keys(tmp_path, capsys, law, message):
    case = tmp_path / "case.toml"
    case.write_text(CASE.replace('stress_law = "1/r"', law) + "[solver]\nrtol = 1e-4\nn_intervals = 24\n")
    if message is None:
        assert main(["solve", str(case), "--out", str(tmp_path / "t.csv")]) == 0
        _, t = _read(tmp_path / "t.csv")
        assert np.all(np.isfinite(t)) and t[2, 2] > 1.0   # yielded by Theta = 0.5
    else:
        assert main(["solve", str(case)]) == 2
        err = capsys.readouterr().err
        assert message in err and str(case) in err



def test_help_lists_every_key_with_its_unit_and_default():
    r = subprocess.run([sys.executable, "-m", "stz", "solve", "--help"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    for line in ("zeta (1):", "gamma (1/rad):", "r_in (m):", "segments (rad):", "tau (rad):",
                 "rtol (1): accuracy met in time and space, in [1e-13, 0.1]; default 1e-06",
                 "max_intervals (1): the automatic grid's limit; default 4096", "docs/stz_case.md"):
        assert line in r.stdout, line
    from stz.cli import SCHEMA
    for table, keys in SCHEMA.items():
        for k in keys:
            assert f"    {k}" in r.stdout, (table, k)


def test_the_schemas_defaults_are_the_solvers():
    import inspect

    from stz.cli import SCHEMA
    sig = inspect.signature(stz.solve).parameters
    assert SCHEMA["solver"]["rtol"].default == sig["rtol"].default
    assert SCHEMA["solver"]["max_intervals"].default == sig["max_intervals"].default
    assert SCHEMA["model"]["stress_law"].default == stz.Params.stress_law
    assert SCHEMA["model"]["rate_form"].default == stz.Params.rate_form


def test_the_documented_example_runs(tmp_path):
    """docs/stz_case.md's complete example, as it stands, solves and reports where it says."""
    from pathlib import Path
    text = (Path(__file__).resolve().parents[2] / "docs" / "stz_case.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    case = tmp_path / "case.toml"
    case.write_text(block)
    assert main(["solve", str(case), "--out", str(tmp_path / "t.csv"), "--profiles", str(tmp_path / "p.csv")]) == 0
    head, t = _read(tmp_path / "t.csv")
    assert t[:, 0].tolist() == [0.0, 0.5, 0.51, 0.6, 1.5]
    assert np.all(np.isfinite(t)) and t[1, 2] < 0 < t[-1, 2]       # prepared negative, reversed positive
    _, pr = _read(tmp_path / "p.csv")
    assert pr.shape == (5 * 3, 8)


# --- stz.model's number check: finite and > 0 (the same rule as ngf.model's, tests/ngf/test_ngf_model.py);
# zeta alone may also be +inf, the sharp limit of eq. 12


@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, -math.inf, math.nan, "x", None])
def test_model_positive_rejects_zero_negative_inf_nan_and_non_numbers(value):
    with pytest.raises(ValueError, match="lam must be"):
        _positive("lam", value)


@pytest.mark.parametrize("value", [1e-300, 0.04, 3, np.float32(2.5)])
def test_model_positive_accepts_finite_positive_numbers(value):
    assert _positive("lam", value) == float(value)


def test_params_and_cell_use_the_rule_and_zeta_may_be_infinite():
    with pytest.raises(ValueError, match="gamma must be > 0 and finite"):
        stz.Params(gamma=math.inf)
    with pytest.raises(ValueError, match="r_out must be > 0 and finite"):
        stz.CouetteCell(0.1, math.inf)
    with pytest.raises(ValueError, match="zeta must be > 0"):
        stz.Params(zeta=math.nan)
    with pytest.raises(ValueError, match="zeta must be > 0"):
        stz.Params(zeta=-math.inf)
    assert stz.Params(zeta=math.inf).zeta == math.inf
    assert issubclass(stz.SolverError, RuntimeError)
