"""The report's cell section (stresses that close, P(z), stops, lid) and the strain marks, from checks dicts."""
from types import SimpleNamespace

from compare.report.sections_runs import _strain_cell, section_cell
from compare.report.text import Doc, ReportInputs


def _ra(name, **checks):
    meta = {"scene": {"name": name}, "phases": [], "timestep": 1e-5}
    return SimpleNamespace(meta=meta, checks=checks, run=SimpleNamespace(path="."))


def _inputs(*runs):
    return ReportInputs([SimpleNamespace(runs=list(runs), label="default", n=len(runs))], {}, None, None, {}, ".")


def test_cell_section_reports_closure_slices_stops_and_says_what_is_missing():
    ra = _ra("default_1mm_r1", ring_torque_over_wall=[1.015, 1.004, 0.998, 1.002, 0.997, 1.005], torque_closes=True,
             sigma_zz_contact=78.4, sigma_zz_wall=None, sigma_zz_reference=104.7, sigma_zz_closes=None,
             sigma_zz_contact_over_reference=0.749, sigma_zz_reference_from="weight",
             depth_slices=[{"slice": 0, "z_mid": 4e-4, "pressure": 190.0, "sigma_zz": 70.0, "sigma_rt_exponent": 3.1,
                            "sigma_rt_exponent_se": 0.3}], pressure_depth_flatness=0.71,
             stops=[{"phase": "stop1", "ke_dump": 4.8e-10, "ke_end": None, "rest_step": None}],
             stops_ke_threshold=None)
    doc = Doc()
    section_cell(doc, _inputs(ra))
    md = doc.markdown(".")
    assert "| default_1mm_r1 | 1.015 | 1.004 | 0.998 | 1.002 | 0.997 | 1.005 | yes |" in md
    assert "wall term missing" in md and "0.749" in md
    assert "default_1mm_r1: 0.71 (without the top and bottom slice –)" in md and "3.1 ± 0.3" in md
    assert "not measured" in md and "4.8e-10" in md
    assert "servo" not in md.split("Kinetic energy")[1]           # no lid: no lid table


def test_lid_rows_and_stops_with_a_threshold():
    lid = {"servo": {"phases": [{"phase": "prepare", "worst_window_error": 0.0085}], "failed": False, "holds": True},
           "phases": [{"phase": "prepare", "force_over_target": 0.9982, "z_mean": 3.693e-3, "z_sd": 1.4e-5}]}
    ra = _ra("lid_r1", lid=lid, stops=[{"phase": "stop1", "ke_dump": 1e-12, "ke_end": 2e-12, "rest_step": 240000,
                                        "ke_over_shear": 0.05, "ke_median_over_shear": 0.002}],
             stops_ke_threshold=1e-11)
    doc = Doc()
    section_cell(doc, _inputs(ra))
    md = doc.markdown(".")
    assert "| lid_r1 | prepare | 0.9982 | 0.0085 | 3.693 | 14 | holds |" in md
    assert "| lid_r1 | stop1 | 1e-12 | 0.05 | 0.002 | 2e-12 | 1e-11 | 240000 |" in md


def test_strain_cell_marks_rings_below_one_and_skips_profile_rows():
    strains = [[2.6, 2.0, 0.92, 0.43], [2.4, 1.8, 1.1, 0.41]]
    assert _strain_cell(strains, 0) == "2.5"
    assert _strain_cell(strains, 3).endswith("(below 1: not strained)")
    assert _strain_cell(strains, 2) == "1"                                  # mean 1.01: qualifies
    assert _strain_cell(strains, -1) == "" and _strain_cell([], 1) == ""
    assert _strain_cell([None], 1) == "–"                                   # a replica without the check


def _slices(ks):
    return [{"slice": i, "z_mid": (i + 0.5) * 1e-3, "pressure": 100.0 + i, "sigma_zz": 100.0, "sigma_rt_exponent": k,
             "sigma_rt_exponent_se": 0.3} for i, k in enumerate(ks)]


def test_depth_slices_get_a_mean_row_per_slice_with_the_interval_of_k_across_replicas():
    # slice 1 at k = 2.0, 2.2, 2.4 (mean 2.2, sd 0.2: t interval 2.2 +- 4.303 x 0.2 / sqrt 3 = [1.70, 2.70]);
    # slice 2 at 1.5, 1.6, 1.7 ([1.35, 1.85]: excludes 2)
    runs = [_ra(f"c_r{i + 1}", depth_slices=_slices([2.0 + 0.2 * i, 1.5 + 0.1 * i]), pressure_depth_flatness=0.02)
            for i in range(3)]
    doc = Doc()
    section_cell(doc, _inputs(*runs))
    md = doc.markdown(".")
    assert "| default: mean of 3 | 1 | 0.50 | 100 | 100 | 2.20 [1.70, 2.70] |" in md
    assert "| default: mean of 3 | 2 | 1.50 | 101 | 100 | 1.60 [1.35, 1.85] |" in md


def test_a_single_run_gets_no_mean_row():
    doc = Doc()
    section_cell(doc, _inputs(_ra("c_r1", depth_slices=_slices([2.0]), pressure_depth_flatness=0.02)))
    assert "mean of" not in doc.markdown(".")


def test_a_resumed_run_reports_its_liggghts_time_over_every_sitting():
    from compare.report.sections_runs import _dem_time
    meta = {"performance": {"wall_time_s": 1511.0, "loop_time_s": 3826.1}, "resumed": [{"from_step": 496000}]}
    assert _dem_time(meta) == "3826 (2 sittings)"
    assert _dem_time({"performance": {"wall_time_s": 700.0, "loop_time_s": 690.0}}) == "690"
