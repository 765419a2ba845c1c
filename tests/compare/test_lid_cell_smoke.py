"""The default cell's kind of run, on real LIGGGHTS: the analysis of the smoke_lid run (servo lid, gravity off,
wall forces in the particle dump) closes sigma_zz against the lid's force per area, the applied pressure.
The default cell's own closure (kappa 1e3: within 1.7 % in 3 replicas) is in docs/stress.md; this checks the
chain (deck -> wall-force columns -> closure check) on the small cell the tests can afford (about 25 s)."""
from __future__ import annotations

import pytest

from dem_inputs import load_scene

from tests.conftest import TEST_RUNS, liggghts_available


@pytest.fixture(scope="module")
def lid_analysis():
    if not liggghts_available():
        pytest.fail("LIGGGHTS is not installed: run `make setup` (this test runs the smoke_lid scene)")
    from compare.pipeline import Timer, analyse_run
    from compare.runs.run import open_run
    from dem_inputs import ensure_run
    run = ensure_run("smoke_lid", TEST_RUNS, ranks=1, progress=lambda s: None)
    return analyse_run(open_run(run), 6, Timer(), {})


def test_smoke_lid_sigma_zz_closes_against_the_lid_force_per_area(lid_analysis):
    chk = lid_analysis.checks
    pressure = load_scene("smoke_lid")["confinement"]["pressure"]
    assert chk["sigma_zz_reference_from"].startswith("lid force")
    assert chk["lid_force_per_area"] == pytest.approx(pressure, rel=0.02)        # the servo's mean (measured 0.4 %)
    assert chk["sigma_zz_closes"] is True
    assert chk["sigma_zz_total_over_reference"] == pytest.approx(1.0, abs=0.02)  # measured 0.992
    # contact stress alone is short by what the plate and the lid carry through their own contacts
    assert chk["sigma_zz_contact"] < chk["sigma_zz_total"] and chk["sigma_zz_wall"] > 0
    assert 0 <= chk["sigma_zz_walls_share"] < 0.1 and chk["timestep_warnings"] == 0
