"""The held-out STZ-vs-NGF contest on synthetic truth: data made by NGF must be predicted better by NGF, data
made by STZ better by STZ, on every held-out observable (leave one of 2 replicas out, small noise)."""
import dataclasses

import numpy as np
import pytest

import ngf
import stz
from compare.models import contest_heldout as ch
from compare.models.contest_data import ContestDataError, Replica, Restart, reloading_slope, restarts_after_reversal
from compare.models.contest_predict import predict_ngf, predict_stz, stz_mu_over_sf
from compare.models.stz_fit import FitData, make_params

R_IN, R_OUT, D, RHO, W = 0.020, 0.030, 1e-3, 2500.0, 0.1
EDGES = np.linspace(0.0205, 0.0295, 6)
NGF_TRUE = {"mu_s": 0.40, "b": 0.9377, "A": 0.6}
STZ_TRUE = {"lam": 0.05, "gamma": 600.0, "zeta": 30.0}
SEGMENTS = [-0.3, "stop", -0.04, "stop", 0.1, "stop", 0.03]   # prepare, stop, restart, stop, reverse, stop, restart


def _replica(p0: float, tau_in: float, slope: float) -> Replica:
    """A replica skeleton (data filled in by the generating model): 5 rings, uniform pressure p0 (Pa)."""
    r = 0.5 * (EDGES[1:] + EDGES[:-1])
    theta = np.linspace(0.005, 0.1, 12)
    rev_theta = np.linspace(1e-4, 0.04, 25)
    data = FitData(cell=stz.CouetteCell(R_IN, R_OUT), segments=SEGMENTS, t_rev=0.34, theta=theta, r=r,
                   u=np.zeros((theta.size, r.size)), stress_law="1/r2")
    return Replica(name=f"p{p0:g}", r_in=R_IN, r_out=R_OUT, r=r, r_lo=EDGES[:-1], r_hi=EDGES[1:],
                   omega=np.zeros(r.size), omega_sem=np.ones(r.size), tau_in=tau_in,
                   p=(np.array([R_IN, R_OUT]), np.array([p0, p0])), d=D, rho=RHO, omega_wall=W, rev_theta=rev_theta,
                   rev_torque=np.zeros(rev_theta.size), train=np.ones(rev_theta.size, bool),
                   restart_theta=np.linspace(1e-4, 0.04, 15), restart_torque=np.zeros(15), restart_theta_acc=0.3,
                   restart_sign=-1, stop_before_rev=0.05, stop_before_restart=0.05, slope=slope, slope_se=0.0,
                   G=ngf.transient.shear_modulus_from_slope(slope * tau_in, ngf.Cell(R_IN, R_OUT)), data=data,
                   stz_start={"lam": 0.08, "gamma": 400.0, "zeta": 60.0, "mu_over_sf": 100.0},
                   restarts_after=(Restart(theta=np.linspace(1e-4, 0.03, 12), torque=np.zeros(12), theta_acc=0.44,
                                           sign=1, history=(("stop", 0.05), 0.1, ("stop", 0.05))),))


def _observed(rep: Replica, pred: dict, seed: int) -> Replica:
    """rep with the model's observables plus small noise (2 % ring omega, 0.01 of steady torque, 0.01 d)."""
    rng = np.random.default_rng(seed)
    om = pred["steady"] * (1 + 0.02 * rng.standard_normal(rep.r.size))
    u = pred["u"] + 0.01 * D * rng.standard_normal(pred["u"].shape)
    return dataclasses.replace(rep, omega=om, omega_sem=0.02 * np.abs(om) + 1e-9,
                               rev_torque=pred["train"] + 0.01 * rng.standard_normal(rep.rev_theta.size),
                               restart_torque=pred["restart"] + 0.01 * rng.standard_normal(rep.restart_theta.size),
                               data=dataclasses.replace(rep.data, u=u),
                               restarts_after=tuple(
                                   dataclasses.replace(rs, torque=pred["restart_after_reversal"]
                                                       + 0.01 * rng.standard_normal(rs.theta.size))
                                   for rs in rep.restarts_after))


def _ngf_replicas():
    reps = []
    for i, p0 in enumerate((40.0, 46.0)):
        prm = ngf.Params(d=D, rho=RHO, **NGF_TRUE)
        tau_in = ngf.tau_for_wall_rate(prm, ngf.Cell(R_IN, R_OUT), p0, W)
        G = 2500.0
        slope = ngf.transient.wall_stiffness(G, ngf.Cell(R_IN, R_OUT)) / tau_in
        rep = _replica(p0, tau_in, slope)
        reps.append(_observed(rep, predict_ngf(NGF_TRUE, rep), seed=i))
    return reps


def _stz_replicas():
    reps = []
    for i, mu in enumerate((150.0, 180.0)):
        rep = _replica(40.0, 20.0, 1.0)
        cell = rep.data.cell
        p = make_params({**STZ_TRUE, "mu_over_sf": mu}, rep.data)
        s_ss = float(stz.steady.s_in_inf(p, cell))
        rep = dataclasses.replace(rep, slope=mu / (2.0 * float(stz.steady.shape(p, cell).G(cell.r_in)) * s_ss))
        rep = dataclasses.replace(rep, G=ngf.transient.shear_modulus_from_slope(rep.slope * rep.tau_in,
                                                                                ngf.Cell(R_IN, R_OUT)))
        reps.append(_observed(rep, predict_stz(STZ_TRUE, rep), seed=10 + i))
    return reps


def test_the_slope_ties_stz_stiffness_to_the_measured_one():
    rep = _stz_replicas()[0]
    assert stz_mu_over_sf(STZ_TRUE, rep) == pytest.approx(150.0, rel=1e-4)


@pytest.mark.parametrize("truth", ["ngf", "stz"])
def test_the_contest_prefers_the_model_that_made_the_data(truth):
    reps = _ngf_replicas() if truth == "ngf" else _stz_replicas()
    folds = ch.leave_one_out(reps, stz_nfev=30, ngf_nfev=10)
    tab = ch.held_out_table(reps, folds)
    for f in folds:
        for key, lr in f["ln_ratio"].items():
            # > 0: NGF closer; every held-out observable of every fold names the model that made the data
            assert (lr > 0) == (truth == "ngf"), (key, f["held_out"], lr, f["mse"])
    scored = tab[tab["ln_ratio"].notna()]
    assert len(scored) == 4 and (scored["n_replicas"] == 2).all()     # both restarts after a stop are scored
    assert scored["better"].str.startswith(truth).all() and scored["interval"].str.endswith("(n too small)").all()


def test_reloading_slope_is_the_line_through_the_first_samples():
    theta = np.linspace(0.0, 0.01, 11)
    tq = -0.9 + 200.0 * theta
    tq[4:] = tq[3] + 20.0 * (theta[4:] - theta[3])      # plastic flow bends the curve after the window
    slope, se = reloading_slope(theta, tq, window=0.003)
    assert slope == pytest.approx(200.0) and se == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ContestDataError, match="does not rise"):
        reloading_slope(theta, -tq, window=0.003)


def test_fewer_than_two_replicas_say_why():
    assert "needs >= 2" in ch.held_out_contest([object()])["error"]


def test_every_restart_after_a_stop_after_the_reversal_is_found_with_its_history():
    from types import SimpleNamespace

    from compare.runs.protocol import protocol_of
    spans = [("shear", -1, 0.3), ("stop", 0, 0.0), ("shear", -1, 0.04), ("stop", 0, 0.0), ("shear", 1, 0.1),
             ("stop", 0, 0.0), ("shear", 1, 0.03), ("stop", 0, 0.0), ("shear", -1, 0.02)]   # the last: a reversal
    phases, th, step = [], 0.0, 0
    for kind, drive, rot in spans:
        n = 100 if kind == "stop" else int(rot * 1e4)
        phases.append({"kind": kind, "drive": drive, "theta_start": th, "theta_end": th + drive * rot,
                       "step_start": step, "step_end": step + n})
        th, step = th + drive * rot, step + n
    proto = protocol_of({"phases": phases, "drive": {"omega": 1.0}})
    x = np.linspace(0.0, 0.49, 491)
    data = SimpleNamespace(torque_theta_acc=x, torque_norm=np.ones(x.size))
    found = restarts_after_reversal(SimpleNamespace(proto=proto, meta={"timestep": 1e-3}), data)
    assert len(found) == 1                              # the restart at 0.44 (same drive); not the last reversal
    rs = found[0]
    assert rs.theta_acc == pytest.approx(0.44) and rs.sign == 1 and rs.theta[-1] == pytest.approx(0.03, abs=1e-3)
    assert rs.history == (("stop", pytest.approx(0.1)), pytest.approx(0.1), ("stop", pytest.approx(0.1)))
    np.testing.assert_array_equal(rs.torque, np.ones(rs.theta.size))
