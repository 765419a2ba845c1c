"""Each model's prediction of one replica's contest observables (pure: arrays in, arrays out).

Both models get the replica's measured stiffness (`contest_data.Replica.slope`), so they differ in their plastic
laws only:
- NGF takes G = `ngf.transient.shear_modulus_from_slope(slope x tau_in)` (Pa): its wall reloads at the DEM's
  slope, K = 2 G / (1 - (r_in/r_out)^2), in its own cell.
- STZ's mu/s_f is not a free parameter: it is set so that STZ's wall reloads at the same normalised slope,
  d(s_in/s_ss)/dTheta = (mu/s_f) / (2 G_s(r_in) s_ss) (eq. 16 with the fit's stress law; G_s = int g/r dr,
  `stz.steady.wall_stiffness`), where s_ss is the model's steady wall stress (from `stz.steady.r_f_estimate`;
  it does not depend on mu/s_f). Fixing G = (mu/s_f) s_f with s_f from the wall stress would give the same number
  only if the model's steady stress were exact; tying the slope gives both models the DEM's reloading.

Observables ("parts"): "steady" (ring omega, rad/s, at Replica.r), "train" (reversal torque at the training
samples), "u" (ring displacements since the reversal at data.theta, data.r, m), "restart" (torque of the restart
after a stop before the reversal, positive for its drive), "restart_after_reversal" (the same for every restart
after a stop after the reversal, `Replica.restarts_after`, concatenated).
"""
from __future__ import annotations

import numpy as np

import ngf
import stz
from compare.models.contest_data import Replica
from compare.models.ngf_fit import predict_steady
from compare.models.stz_fit import make_params

PARTS = ("steady", "train", "u", "restart", "restart_after_reversal")
NGF_PREP = 0.2             # rad of steady flow before the pause (NGF starts from its steady state anyway)


def stz_mu_over_sf(values: dict, rep: Replica) -> float:
    """mu/s_f giving STZ's wall the replica's measured normalised reloading slope (module docstring)."""
    p = make_params({**values, "mu_over_sf": 100.0}, rep.data)
    cell = rep.data.cell
    # the steady wall stress from the cheap yield-radius estimate (relative error ~1e-5; s_in_inf's accurate root
    # costs ~0.3 s, more than the transient solve, and a fit needs it at every evaluation)
    s_ss = float(stz.steady.s_in_of_r_f(stz.steady.r_f_estimate(p, cell), p, cell))
    if not (np.isfinite(s_ss) and s_ss > 0):
        s_ss = float(stz.steady.s_in_inf(p, cell))
    return float(rep.slope * s_ss * 2.0 * stz.steady.shape(p, cell).G(cell.r_in))


def _stz_tau(rep: Replica, parts) -> tuple[np.ndarray, dict]:
    """The accumulated |Theta| the STZ solve samples, and where each part's samples sit in it."""
    t1, h = rep.data.t_rev, 1e-3 * rep.data.t_rev
    pieces = {"ref": np.array([t1 - h, t1])}
    if "train" in parts:
        pieces["train"] = t1 + rep.train_theta
    if "u" in parts:
        pieces["u"] = t1 + rep.data.theta
    if "restart" in parts and rep.restart_theta is not None:
        pieces["restart"] = rep.restart_theta_acc + rep.restart_theta
    if "restart_after_reversal" in parts and rep.restarts_after:
        pieces["restart_after_reversal"] = np.concatenate([rs.theta_acc + rs.theta for rs in rep.restarts_after])
    tau = np.concatenate(list(pieces.values()))
    order = np.argsort(tau, kind="stable")
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    where, k = {}, 0
    for key, v in pieces.items():
        where[key] = inv[k:k + v.size]
        k += v.size
    return tau[order], where


def stz_grid(values: dict, rep: Replica, parts=("steady", "train"), rtol: float = 1e-5):
    """A radial grid to hold fixed while fitting (the model then stays smooth in its parameters)."""
    v = {**values, "mu_over_sf": stz_mu_over_sf(values, rep)}
    tau, _ = _stz_tau(rep, parts)
    return stz.choose_grid(make_params(v, rep.data), rep.data.cell, m0=rep.data.m0, segments=rep.data.segments,
                           tau=tau, radii=np.concatenate([rep.r, rep.data.r]), rtol=rtol)[0]


def predict_stz(values: dict, rep: Replica, parts=PARTS, grid=None, rtol: float = 1e-5) -> dict:
    """STZ's observables of one replica for lam, gamma, zeta in `values` (mu/s_f from the slope)."""
    v = {**values, "mu_over_sf": stz_mu_over_sf(values, rep)}
    tau, where = _stz_tau(rep, parts)
    radii = np.concatenate([rep.r, rep.data.r])
    kw = {} if grid is None else {"grid": grid}
    sol = stz.solve(make_params(v, rep.data), rep.data.cell, m0=rep.data.m0, segments=rep.data.segments, tau=tau,
                    radii=radii, rtol=rtol, **kw)
    i0, i1 = where["ref"]
    s_ref = abs(float(sol.s_in[i1]))
    nr = rep.r.size
    h = tau[i1] - tau[i0]
    out = {"mu_over_sf": v["mu_over_sf"]}
    if "steady" in parts:
        out["steady"] = -(sol.phi[i1, :nr] - sol.phi[i0, :nr]) / h * rep.omega_wall
    if "train" in parts:
        out["train"] = sol.s_in[where["train"]] / s_ref
    if "u" in parts:
        out["u"] = sol.u[where["u"], nr:] - sol.u[i1, nr:]
    if "restart" in where:
        out["restart"] = rep.restart_sign * sol.s_in[where["restart"]] / s_ref
    if "restart_after_reversal" in where:
        sign = np.concatenate([np.full(rs.theta.size, rs.sign) for rs in rep.restarts_after])
        out["restart_after_reversal"] = sign * sol.s_in[where["restart_after_reversal"]] / s_ref
    return out


def predict_ngf(values: dict, rep: Replica, parts=PARTS, n: int = 101, rtol: float = 1e-5) -> dict:
    """NGF's observables of one replica for mu_s, b, A in `values` (G from the slope). n: transient grid nodes,
    rtol: the time integration's (the torque moves by ~2e-4 of steady from rtol 1e-6 to 1e-4, and by < 3e-4
    from n = 201 to 61: far below the DEM's torque noise)."""
    cell = ngf.Cell(rep.r_in, rep.r_out)
    prm = ngf.Params(mu_s=values["mu_s"], b=values["b"], A=values["A"], d=rep.d, rho=rep.rho)
    out = {}
    if "steady" in parts:
        out["steady"] = predict_steady(values, cell, rep.d, rep.rho, rep.p, tau_in=rep.tau_in, r_lo=rep.r_lo,
                                       r_hi=rep.r_hi)[0]
    if "train" in parts or "u" in parts:
        theta = np.unique(np.concatenate([[0.0], rep.train_theta if "train" in parts else [],
                                          rep.data.theta if "u" in parts else []]))
        pause = [("stop", float(rep.stop_before_rev))] if rep.stop_before_rev else []
        # ring averages only when the displacements are asked for (they cost more than the solve)
        where = {"rings": (rep.r_lo, rep.r_hi)} if "u" in parts else {"radii": rep.r[:1]}
        res = ngf.transient.run(prm, cell, rep.p, rep.G, rep.omega_wall, [-NGF_PREP, *pause, float(theta[-1]) + 1e-9],
                                NGF_PREP + theta, phi_from=NGF_PREP, n=n, rtol=rtol, **where)
        if "train" in parts:
            out["train"] = np.interp(rep.train_theta, theta, res.tau_in / res.tau_steady)
        if "u" in parts:
            cols = [int(np.argmin(np.abs(rep.r - rr))) for rr in rep.data.r]
            u = res.phi * res.radii[None, :]
            out["u"] = u[np.searchsorted(theta, rep.data.theta)][:, cols]
    if "restart" in parts and rep.restart_theta is not None:
        length = float(rep.restart_theta[-1]) + 1e-9
        pause = [("stop", float(rep.stop_before_restart))] if rep.stop_before_restart else []
        res = ngf.transient.run(prm, cell, rep.p, rep.G, rep.omega_wall, [-NGF_PREP, *pause, -length],
                                NGF_PREP + rep.restart_theta, radii=rep.r[:1], n=n, rtol=rtol)
        out["restart"] = -res.tau_in / res.tau_steady
    if "restart_after_reversal" in parts and rep.restarts_after:
        out["restart_after_reversal"] = np.concatenate([_ngf_restart(prm, cell, rep, rs, n, rtol)
                                                        for rs in rep.restarts_after])
    return out


def _ngf_restart(prm, cell, rep: Replica, rs, n: int, rtol: float) -> np.ndarray:
    """NGF's torque of one restart after the reversal (positive for its drive): from steady flow before the
    reversal through the restart's history (the reversal, its pauses) and the restart itself."""
    length = float(rs.theta[-1]) + 1e-9
    before = sum(abs(float(x)) for x in rs.history if not isinstance(x, tuple))
    res = ngf.transient.run(prm, cell, rep.p, rep.G, rep.omega_wall, [-NGF_PREP, *rs.history, rs.sign * length],
                            NGF_PREP + before + rs.theta, radii=rep.r[:1], n=n, rtol=rtol)
    return rs.sign * res.tau_in / res.tau_steady
