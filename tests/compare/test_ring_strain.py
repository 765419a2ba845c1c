"""Strain gating (issue 18): each ring's shear strain over the preparation, from the ring rotation table."""
import numpy as np
import pandas as pd
import pytest

from compare.geometry import Rings
from compare.observables.rings import ring_shear_strain
from compare.runs.checks import STRAIN_MIN, ring_strain_check

RG = Rings.equal_width(0.0245, 0.0326, 6)


def test_a_linear_profile_strains_each_ring_by_r_b_t_and_a_rigid_rotation_not_at_all():
    t = np.linspace(0, 3.0, 31)
    b = 40.0                                          # d omega / dr = -b (1/(m s))
    om = np.tile(0.1 - b * (RG.r_mid - RG.r_lo[0]), (t.size, 1))
    np.testing.assert_allclose(ring_shear_strain(RG.r_mid, om, t), RG.r_mid * b * 3.0, rtol=1e-12)
    np.testing.assert_allclose(ring_shear_strain(RG.r_mid, np.full((t.size, 6), 0.3), t), 0.0, atol=1e-15)
    # the strain of a reversed drive counts by magnitude; a NaN frame is skipped, not propagated
    om2 = -om.copy()
    om2[5] = np.nan
    assert np.all(np.isfinite(ring_shear_strain(RG.r_mid, om2, t)))
    with pytest.raises(ValueError, match="n_frames"):
        ring_shear_strain(RG.r_mid, om[:, :5], t)


def test_ring_strain_check_counts_the_rings_above_strain_one():
    dt, steps = 1e-3, np.arange(0, 3001, 100)
    b = 35.0                                          # gamma from 0.88 (ring 1) to 1.12 (ring 6)
    om = 0.1 - b * (RG.r_mid - RG.r_lo[0])
    tab = pd.DataFrame([{"step": s, "ring": i, "omega": om[i]} for s in steps for i in range(6)])
    meta = {"timestep": dt, "drive": {"omega": 0.1}, "scene": {"name": "t"},
            "phases": [{"kind": "settle", "step_start": 0, "step_end": 1000, "drive": 0},
                       {"kind": "shear", "step_start": 1000, "step_end": 2000, "drive": 1}]}
    out = ring_strain_check(tab, RG, meta)
    gamma = RG.r_mid * b * 1.0                         # 1000 steps of 1 ms: the preparation only
    np.testing.assert_allclose(out["ring_strain_prepare"], gamma, rtol=1e-12)
    assert out["rings_strained"] == int((gamma >= STRAIN_MIN).sum()) == 3
    assert out["ring_strained"] == [bool(g >= STRAIN_MIN) for g in gamma]
    assert "ring_strain_why_none" in ring_strain_check(tab[tab["step"] < 1000], RG, meta)
