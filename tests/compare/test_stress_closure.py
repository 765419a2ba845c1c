"""Stresses that close (docs/stress.md): the branch split of the ring bins, the torque carried through every
ring, the walls' Love term in sigma_zz; synthetic packings with known forces and the smoke run."""
import numpy as np
import pandas as pd
import pytest

from compare.geometry import Rings
from compare.observables.stress import (
    branch_pieces,
    flatness,
    power_exponent,
    ring_stress,
    ring_torque_from_stress,
    slice_ring_stress,
    torque_closure,
    wall_sigma_zz,
)
from compare.runs.closure import (WALL_FORCE_COLUMNS, _zz_summary, torque_closure_check, zz_closure_frame,
                                  zz_reference)

C = (0.003, -0.002)
RG = Rings.equal_width(0.0245, 0.0326, 6)        # the default cell's mobile region
H = 0.0035


def _torque_chains(n_chains=40, bar=0.001, seed=2):
    """Straight chains of central-force bars from the inner glued layer (r = 0.024) out to the outer one
    (r = 0.0331), inclined so each carries a moment M = (x x f)_z about the axis: every cylinder between the
    walls is crossed once by every chain, so it carries T = sum M (the exact torque of the packing)."""
    rng = np.random.default_rng(seed)
    x1s, ls, fs, moments = [], [], [], []
    for _ in range(n_chains):
        th, tilt = rng.uniform(0, 2 * np.pi), rng.uniform(0.1, 0.5)
        start = np.array([C[0] + 0.024 * np.cos(th), C[1] + 0.024 * np.sin(th), rng.uniform(0, H)])
        u = np.array([np.cos(th + tilt), np.sin(th + tilt), rng.uniform(-0.2, 0.2)])
        u /= np.linalg.norm(u)
        # the length that reaches r = 0.0331 from r = 0.024 along u (the xy distance grows monotonically)
        p, q = start[:2] - C, u[:2]
        a, b, c = q @ q, 2 * p @ q, p @ p - 0.0331 ** 2
        length = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
        # the first and last bars (a grain against a glued one) end 0.8 d into the cell: their midpoints,
        # the contact points of the old rule, lie in the wall layers
        cuts = np.r_[0, np.arange(0.8 * bar, length - 0.8 * bar, bar), length - 0.8 * bar, length]
        f = rng.uniform(0.5, 2.0) * u                     # repulsive: along l = x1 - x2 (x1 the outer end)
        for s0, s1 in zip(cuts[:-1], cuts[1:]):
            x1s.append(start + s1 * u)
            ls.append((s1 - s0) * u)
            fs.append(f)
        moments.append((start[0] - C[0]) * f[1] - (start[1] - C[1]) * f[0])
    return np.array(x1s), np.array(ls), np.array(fs), float(np.sum(moments))


def test_branch_pieces_cut_a_segment_at_every_edge_it_crosses():
    x2 = np.array([[C[0] + 0.0240, C[1], 0.0], [C[0] + 0.0300, C[1], 0.0]])
    l = np.array([[0.0040, 0.0, 0.0], [0.0001, 0.0, 0.0]])
    idx, lo, hi = branch_pieces(x2, l, RG.edges, C)
    # the first crosses r_lo = 0.0245 and the edges at 0.02585, 0.0272: four pieces; the second none
    assert idx.tolist() == [0, 0, 0, 0, 1]
    np.testing.assert_allclose(hi[:4] * 0.004 + 0.024, [0.0245, 0.02585, 0.0272, 0.028])
    np.testing.assert_allclose(np.diff(np.r_[0, hi[:4]]), hi[:4] - lo[:4])


def test_a_bar_across_the_rings_carries_its_moment_through_each_ring():
    x1, l, f, torque = _torque_chains()
    sig, _, _, count = ring_stress(f, l, None, RG, H, C, x1=x1)
    ratio = torque_closure(sig["rt"], torque, RG, H)
    np.testing.assert_allclose(ratio, 1.0, atol=2e-3)       # the midpoint basis: second order in d / r
    assert (count > 0).all()
    np.testing.assert_allclose(ring_torque_from_stress(sig["rt"], RG, H), torque, rtol=2e-3)


def test_contact_point_bins_lose_the_glued_grains_halves():
    x1, l, f, torque = _torque_chains()
    cp = x1 - 0.5 * l
    sig_old, _, _, _ = ring_stress(f, l, cp, RG, H, C)
    old = torque_closure(sig_old["rt"], torque, RG, H)
    # the first and last bars' contact points lie in the wall layers: rings 1 and 6 lose them
    assert old[0] < 0.9 and old[-1] < 0.9


def test_torque_closure_check_averages_the_steady_frames_at_torque_steps():
    x1, l, f, torque = _torque_chains()
    sig, *_ = ring_stress(f, l, None, RG, H, C, x1=x1)

    class Proto:            # the steady window: the second half of the one phase before the reversal
        phase_before = {"kind": "shear", "drive": 1, "step_start": 0, "step_end": 100}
        phases = [phase_before, {"kind": "shear", "drive": -1, "step_start": 100, "step_end": 200}]
        i_rev = 1

    rows = [{"step": s, "ring": i, "sigma_rt": k * sig["rt"][i]} for s, k in ((60, 0.5), (80, 1.5), (20, 9.0))
            for i in range(RG.n)]
    tq = pd.DataFrame({"step": [20, 60, 80], "torque": [9 * torque, 0.5 * torque, 1.5 * torque]})
    out = torque_closure_check(pd.DataFrame(rows), tq, Proto, RG, H)
    assert out["torque_closure_frames"] == 2 and out["torque_closes"]
    np.testing.assert_allclose(out["ring_torque_over_wall"], 1.0, atol=2e-3)


def _column(n=8, r=0.0005, lid=False, m=1e-6, g=9.81):
    """A vertical column of n grains at radius 0.028 on a plate at z = 0: contact forces known exactly."""
    z = r + 2 * r * np.arange(n)
    x = np.column_stack([np.full(n, C[0] + 0.028), np.full(n, C[1]), z])
    if lid:      # no gravity; the lid at the top grain's top pushes with F, every contact carries F
        F = 0.3
        load = np.full(n - 1, F)
        plate, lidf = np.r_[F, np.zeros(n - 1)], np.r_[np.zeros(n - 1), -F]
    else:
        load = m * g * (n - 1 - np.arange(n - 1))        # contact k carries the weight of the grains above it
        plate, lidf = np.r_[n * m * g, np.zeros(n - 1)], np.zeros(n)
    x1, x2 = x[1:], x[:-1]                              # force on the upper grain (1) from the lower (2): up
    f = np.column_stack([np.zeros(n - 1), np.zeros(n - 1), load])
    return x, x1, x1 - x2, f, plate, lidf, m


@pytest.mark.parametrize("lid", [False, True])
def test_sigma_zz_with_the_wall_terms_equals_the_virial_reference(lid):
    x, x1, l, f, plate, lidf, m = _column(lid=lid)
    sig, *_ = ring_stress(f, l, None, RG, H, C, x1=x1)
    parts = {"x": x, "mass": np.full(len(x), m), WALL_FORCE_COLUMNS["plate"]: plate}
    z_lid = None
    if lid:
        parts[WALL_FORCE_COLUMNS["lid"]] = lidf
        z_lid = x[-1, 2] + 0.0005
    out = zz_closure_frame(sig["zz"], parts, RG, H, C, 0.0, z_lid, None if lid else 9.81)
    np.testing.assert_allclose(out["total"], out["reference"], rtol=1e-12)
    assert out["wall"] > 0 and out["contact"] < out["reference"]            # the wall term was the shortfall
    vtot = float((RG.area() * H).sum())
    if lid:      # without gravity the plate-lid gap is the lever arm: P = F / A when V's height is the gap
        np.testing.assert_allclose(out["reference"], 0.3 * z_lid / vtot)
    else:        # under gravity the weight acts at the centre of mass: half the plate force per area x height
        np.testing.assert_allclose(out["reference"], zz_reference(plate.sum(), 0.0, x[:, 2].mean(), vtot))
    ring = RG.assign(np.array([0.028]))[0]
    np.testing.assert_allclose(wall_sigma_zz(plate, x, 0.0, RG, H, C)[ring], plate[0] * 0.0005 / (RG.area() * H)[ring])


def test_a_lid_cell_closes_against_the_lid_force_and_reports_the_glued_walls_share():
    """The glued walls take 3 % of the lid's load (the plate carries 97 %): the reference is the lid's force per
    area (the applied pressure), the plate's is reported beside it, and the walls' share is 0.03."""
    x, x1, l, f, plate, lidf, m = _column(lid=True)
    sig, *_ = ring_stress(f, l, None, RG, H, C, x1=x1)
    parts = {"x": x, "mass": np.full(len(x), m), WALL_FORCE_COLUMNS["plate"]: 0.97 * plate,
             WALL_FORCE_COLUMNS["lid"]: lidf}
    z_lid = x[-1, 2] + 0.0005
    vtot = float((RG.area() * H).sum())
    frame = zz_closure_frame(sig["zz"], parts, RG, H, C, 0.0, z_lid, None)
    np.testing.assert_allclose(frame["reference"], 0.3 * z_lid / vtot)
    np.testing.assert_allclose(frame["reference_plate"], 0.97 * 0.3 * z_lid / vtot)
    out = _zz_summary([frame, frame], True, H)
    np.testing.assert_allclose(out["sigma_zz_walls_share"], 0.03)
    assert out["sigma_zz_reference_from"].startswith("lid force")
    np.testing.assert_allclose(out["sigma_zz_total_over_plate_reference"] * 0.97, out["sigma_zz_total_over_reference"])


def test_without_the_wall_force_columns_the_wall_term_is_missing_not_zero():
    x, x1, l, f, *_ = _column()
    sig, *_ = ring_stress(f, l, None, RG, H, C, x1=x1)
    out = zz_closure_frame(sig["zz"], {"x": x, "mass": np.full(len(x), 1e-6)}, RG, H, C, 0.0, None, 9.81)
    assert out["wall"] is None and out["total"] is None and out["reference"] is None and out["contact"] > 0


def test_the_smoke_run_carries_the_wall_torque_through_the_inner_ring(smoke_analysis):
    """The smoke scene's plate has friction (0.4) and its steady window is 9 frames: the plate takes torque,
    so the outer rings carry less than the wall; ring 1 (next to the wall) carries it within 10 %. The 2 %
    closure in every ring is measured on the default cell (frictionless plate), docs/stress.md."""
    chk = smoke_analysis.checks
    ratio = np.array(chk["ring_torque_over_wall"], float)
    assert abs(ratio[0] - 1) < 0.1
    assert np.all((ratio > 0.2) & (ratio < 1.1))
    assert chk["sigma_zz_wall_term"].startswith("missing")
    assert 0.5 < chk["sigma_zz_contact_over_reference"] < 1.0


def test_depth_slices_split_the_branches_and_add_up_to_the_ring_stress():
    x1, l, f, torque = _torque_chains()
    z_edges = np.linspace(-0.003, H + 0.003, 5)          # the chains stay inside (|dz| <= 0.2 x 10 mm)
    sig, p, vol, cnt = slice_ring_stress(f, l, x1, RG, z_edges, C)
    assert sig["rt"].shape == (4, RG.n) and vol.shape == (4, RG.n)
    ring, *_ = ring_stress(f, l, None, RG, H, C, x1=x1)
    for c in ("rr", "rt", "zz"):
        # equal up to the midpoint basis of the finer pieces (second order in their length / r)
        np.testing.assert_allclose(np.nansum(sig[c] * vol, 0), ring[c] * RG.area() * H, rtol=1e-5)


def test_a_loaded_column_gives_the_same_sigma_zz_in_every_slice():
    x, x1, l, f, *_ = _column(n=8, lid=True)
    z_edges = np.linspace(x[0, 2], x[-1, 2], 5)          # between the first and last centres: all contacts
    sig, _, vol, _ = slice_ring_stress(f, l, x1, RG, z_edges, C)
    ring = RG.assign(np.array([0.028]))[0]
    np.testing.assert_allclose(sig["zz"][:, ring], 0.3 / RG.area()[ring], rtol=1e-12)
    assert flatness(sig["zz"][:, ring]) < 1e-12 and flatness([1.0, 1.2, 0.8]) == pytest.approx(0.2)


def test_power_exponent_is_the_stress_laws_fit():
    from compare.models.stress_law import power_law_fit
    r = RG.r_mid
    sig = 3e-3 / r ** 2 * (1 + 0.05 * np.sin(np.arange(r.size)))
    k, k_se = power_exponent(r, sig)
    fit = power_law_fit(r, sig)
    assert k == pytest.approx(fit["k"], rel=1e-12) and k_se == pytest.approx(fit["k_se"], rel=1e-12)
    assert power_exponent(r, 1 / r ** 2)[0] == pytest.approx(2.0) and np.isnan(power_exponent(r[:2], r[:2])[0])


def test_the_walls_love_terms_fill_the_bottom_and_top_slices():
    """A lid-loaded column from the plate (z = 0) to the lid: the contacts alone leave the bottom and top slices
    short by the plate's and the lid's branch (a radius each); with the wall terms of the closure, rescaled to
    a slice (slices.wall_terms), every slice carries F / A and P(z) is flat."""
    from compare.runs.closure import _zz_summary
    from compare.runs.slices import depth_profile, wall_terms

    x, x1, l, f, plate, lidf, m = _column(n=8, lid=True)
    z_lid = x[-1, 2] + 0.0005
    z_edges = np.linspace(0.0, z_lid, 5)                 # slices of 2 mm: every grain radius (0.5 mm) fits
    sig, p, vol, cnt = slice_ring_stress(f, l, x1, RG, z_edges, C)
    sl, rg = np.meshgrid(np.arange(4), np.arange(RG.n), indexing="ij")
    table = pd.DataFrame({"step": 60, "slice": sl.ravel(), "z_lo": z_edges[sl.ravel()],
                          "z_hi": z_edges[sl.ravel() + 1], "ring": rg.ravel(), "r_mid": RG.r_mid[rg.ravel()],
                          "volume": vol.ravel(), "pressure": p.ravel(), "sigma_zz": sig["zz"].ravel(),
                          "sigma_rt": sig["rt"].ravel()})

    class Proto:
        phase_before = {"kind": "shear", "drive": 1, "step_start": 0, "step_end": 100}
        phases = [phase_before, {"kind": "shear", "drive": -1, "step_start": 100, "step_end": 200}]
        i_rev = 1

    parts = {"x": x, "mass": np.full(len(x), m), WALL_FORCE_COLUMNS["plate"]: plate, WALL_FORCE_COLUMNS["lid"]: lidf}
    frame = zz_closure_frame(np.zeros(RG.n), parts, RG, H, C, 0.0, z_lid, None)
    zz = _zz_summary([frame], True, H)
    ring = RG.assign(np.array([0.028]))[0]
    bare = depth_profile(table, Proto)
    assert bare["depth_slices"][0]["sigma_zz"] < 0.8 * 0.3 / RG.area()[ring] and not bare["depth_slices_walls"]
    full = depth_profile(table, Proto, wall_terms(zz, table))
    np.testing.assert_allclose([s["sigma_zz"] for s in full["depth_slices"]], 0.3 / RG.area()[ring], rtol=1e-12)
    assert full["pressure_depth_flatness"] < 1e-12 and full["depth_slices_walls"] == ["bottom", "top"]
    assert wall_terms({}, table) == {}                   # no wall force columns: nothing added
