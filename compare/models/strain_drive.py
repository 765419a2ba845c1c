"""One run's strain-driven view of m after the reversal: what kinematic STZ, the relax null and the flip test
need, from the run's tables and its STZ fit (pure: reads a RunAnalysis, opens no file).

Everything is at the contact (fabric) frames after the reversal, in the reversal's sign frame (prepared
negative, reversed positive), with a leading ORIGIN row at the reversal itself (strain 0, the steady stress
before it), so that an integration of eq. 18/20 starts from the steady m and no strain is lost before the
first fabric frame:

- eps [frame, ring]: the measured local strain eps_rtheta = -(r/2) d phi/d r since the reversal, phi the
  ring rotations of the displacement table interpolated onto the fabric frames (SIGNED: noise cancels);
- s [frame, ring]: the measured stress s(r, t)/s_f = (T(t)/T_ss) s_in,ss g(r): the torque (normalised by
  its steady value), the fitted model's steady wall stress s_in,ss in units of s_f (the one link to s_f),
  and the MEASURED stress law g = (r_in/r)^k, k from the run's contact stress (the fit's law if none);
- eps_pl = eps - (s - s_ref)/(mu/s_f) (eq. 16's elastic strain removed, kinematic.plastic_strain);
- eps_pl_stz, s_stz, m_stz: the fitted model's own plastic strain since the reversal, stress and m;
- a_rt [frame, ring] and a_ss [ring]: the fabric after the reversal and its steady mean before it (no a*:
  m_DEM = a_rt / a* is formed where a* is fitted, out of sample, in compare.study.mverdict);
- m_stz_steady [ring]: the model's m in the steady window (a*'s reference and kinematic STZ's own m0).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import stz
from compare.models import kinematic
from compare.models.stz_fit import make_params
from compare.runs import protocol
from compare.runs.tables import FABRIC_NAMES


@dataclass(frozen=True)
class StrainDrive:
    """One replica's arrays (module docstring). Row 0 of eps, s, eps_pl, eps_pl_stz, s_stz is the origin (the
    reversal); a_rt, m_stz and travel_d have the fabric frames only (rows 1..)."""

    name: str
    r: np.ndarray
    travel_d: np.ndarray
    a_rt: np.ndarray
    a_ss: np.ndarray
    m_stz: np.ndarray
    m_stz_steady: np.ndarray
    eps: np.ndarray
    s: np.ndarray
    eps_pl: np.ndarray
    eps_pl_stz: np.ndarray
    s_stz: np.ndarray
    mu_over_sf: float
    lam_kin: float
    k_law: float
    law: str

    @property
    def n_frames(self) -> int:
        return self.a_rt.shape[0]


def _rotation_at(disp, proto, steps, n_ring_keep):
    """Ring rotations phi since the reversal (paper frame) interpolated onto `steps` [frame, ring]."""
    phi = proto.paper_frame(disp.pivot_table(index="step", columns="ring", values="phi"))
    phi = phi.loc[:, n_ring_keep] if n_ring_keep is not None else phi
    x = phi.index.to_numpy()
    return np.column_stack([np.interp(steps, x, phi[c].to_numpy()) for c in phi.columns])


def torque_norm_at(torque, proto, steps) -> np.ndarray:
    """T(t)/T_ss in the paper frame (prepared about -1, reversed -> +1) interpolated onto `steps`."""
    tq = torque.sort_values("step")
    t_ss = protocol.steady_torque_of(tq, proto)
    return np.interp(steps, tq["step"].to_numpy(), proto.paper_frame(tq["torque"].to_numpy()) / t_ss)


def stress_shape_measured(r, r_in: float, k: float) -> np.ndarray:
    """g(r) = (r_in/r)^k, the power law fitted to the run's steady contact stress (k ~ 2.1 here, eq. 15's 1 in
    the paper)."""
    return (r_in / np.asarray(r, float)) ** float(k)


def strain_drive(ra, variant: str = "number", boundary=None) -> StrainDrive | None:
    """The StrainDrive of one analysed run (None without fabric, torque, displacements or a fit).
    boundary: the model's boundary rotation as a function of the wall's accumulated rotation (None: the wall's
    own, no slip; a ``compare.models.ring_drive.BoundaryMap`` for the model driven by ring 1's measured
    rotation, whose FitData has its domain from ring 1 and every rotation mapped, ``ring_drive.ring_driven``)."""
    if ra.fabric is None or ra.fit is None or ra.torque is None or ra.disp is None or ra.disp.empty:
        return None
    proto, data, values = ra.proto, ra.data, ra.fit.values
    steps_all = np.array(sorted(ra.fabric["step"].unique()))
    step_rev = proto.phases[proto.i_rev]["step_start"]
    steady = protocol.steady_mask(steps_all, proto)
    after = steps_all >= step_rev
    if not steady.any() or after.sum() < 3:
        return None
    piv = ra.fabric.pivot_table(index="step", columns="ring", values=f"{FABRIC_NAMES[variant]}F_rt", dropna=False)
    a = proto.paper_frame(piv.reindex(steps_all).to_numpy())
    rings = piv.columns.to_numpy()
    r = ra.fabric.groupby("ring")["r_mid"].first().reindex(rings).to_numpy()
    keep = np.isfinite(a[steady | after]).all(axis=0)
    disp_rings = np.array(sorted(ra.disp["ring"].unique()))
    if keep.sum() < 3 or not np.array_equal(disp_rings, rings):
        return None
    a, r, rings = a[:, keep], r[keep], rings[keep]
    steps = np.concatenate([[step_rev], steps_all[after]])
    eps = kinematic.local_strain_signed(r, _rotation_at(ra.disp, proto, steps, list(rings)))
    eps = eps - eps[0]                                  # phi is measured from the reversal: eps(origin) = 0
    p = make_params(values, data)
    to_model = (lambda x: x) if boundary is None else boundary
    wall_after = protocol.theta_acc_of_steps(proto, steps)
    wall_after[0] = proto.t_rev
    tau_steady = to_model(protocol.theta_acc_of_steps(proto, steps_all[steady]))
    tau_after = to_model(wall_after)
    tau = np.unique(np.concatenate([tau_steady, tau_after]))
    radii = np.clip(r, data.cell.r_in, data.cell.r_out)      # ring 1 is the ring-driven domain's boundary
    sol = stz.solve(p, data.cell, m0=data.m0, segments=data.segments, tau=tau, radii=radii, rtol=1e-5)
    i_st, i_af = np.searchsorted(tau, tau_steady), np.searchsorted(tau, tau_after)
    s_in_ss = float(np.abs(sol.s_in[i_st]).mean())      # the model's steady wall stress, units of s_f
    sl = ra.stress_law or {}
    k = float(sl["k"]) if np.isfinite(sl.get("k", np.nan)) and sl.get("k", 0) >= 0.5 else None
    g = (stress_shape_measured(radii, data.cell.r_in, k) if k is not None
         else np.asarray(stz.steady.stress_shape(radii, p, data.cell)))
    s = torque_norm_at(ra.torque, proto, steps)[:, None] * s_in_ss * g[None]
    mu = float(values["mu_over_sf"])
    eps_pl = kinematic.plastic_strain(eps, s, mu)
    e_stz = sol.eps[i_af] - sol.eps[i_af[0]]
    # wall travel, whatever the model's boundary does (its radius: the unslipped cell's, the wall's)
    travel_d = (wall_after[1:] - proto.t_rev) * ra.cell.r_in / ra.d_mean
    return StrainDrive(name=ra.name, r=r, travel_d=travel_d,
                       a_rt=a[after], a_ss=np.nanmean(a[steady], axis=0), m_stz=sol.m[i_af[1:]],
                       m_stz_steady=sol.m[i_st].mean(axis=0), eps=eps, s=s, eps_pl=eps_pl, eps_pl_stz=e_stz,
                       s_stz=sol.s[i_af], mu_over_sf=mu, lam_kin=float(values["lam"]),
                       k_law=float(k) if k is not None else float("nan"),
                       law=f"r^-{k:.2f} (measured)" if k is not None else str(data.stress_law))
