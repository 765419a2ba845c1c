"""The wired m verdict (compare.study.mverdict, compare.study.mflip) on synthetic truth: StrainDrives built the way
compare.models.strain_drive builds them, with the truth known. STZ along a wrong flow field must be charged to
flow, a pure strain memory to the m dynamics; the flip regression must recover lambda; the intervals of the
relax comparison and of the decomposition must cover their population values (Monte Carlo)."""
import math

import numpy as np
import pytest

from compare.models import kinematic as K
from compare.models.strain_drive import StrainDrive
from compare.study.fits import primary_law
from compare.report.verdict import replicas_line, why_rows
from compare.study import mflip, mverdict

R = np.linspace(0.105, 0.14, 6)
S = 2.4 * (R[0] / R) ** 2.14                    # stress per ring after the reversal (units of s_f)
M_PRE = -np.minimum(1.0, 1.0 / S)               # the steady m before the reversal (prepared negative)
LAM, EPS_C, A_STAR, MU = 0.035, 0.03, 0.031, 80.0
N_F = 40


def _flow(n_f=N_F):
    """Plastic strain since the reversal [frame, ring], localised at the inner wall (row 0: the origin; the
    first frame right after it, as in the runs, where the stress swings from -s to +s within the first frame)."""
    t = np.concatenate([[0.0], np.linspace(1e-3, 1, n_f)])[:, None]
    return 0.25 * t * np.exp(-(R - R[0]) / 0.012)[None]


def drive(truth: str, rng, noise=0.02, stz_flow=1.0, name="r", n_f=N_F) -> StrainDrive:
    """One replica: the DEM's m from `truth` ("stz": eq. 20 along the true strain; "memory": the relax null)
    plus noise; the STZ model's own m is eq. 20 along its predicted strain (stz_flow x the true one per ring)."""
    e_pl = _flow(n_f)
    s = np.vstack([-S, np.broadcast_to(S, (n_f, R.size))])      # origin: the steady stress before the reversal
    eps = e_pl + (s - s[0]) / MU                                  # total strain = plastic + elastic change
    m_true = K.kinematic_m(e_pl, s, M_PRE, LAM)[1:] if truth == "stz" else \
        K.relax(M_PRE, -M_PRE, K.relax_clock(e_pl[1:]), EPS_C)
    m_dem = m_true + noise * rng.standard_normal(m_true.shape)
    e_stz = e_pl * np.broadcast_to(np.asarray(stz_flow, float), R.shape)
    return StrainDrive(name=name, r=R, travel_d=np.linspace(0.1, 6, n_f), a_rt=A_STAR * m_dem,
                       a_ss=A_STAR * M_PRE * (1 + 0.01 * rng.standard_normal(R.size)),
                       m_stz=K.kinematic_m(e_stz, s, M_PRE, LAM)[1:], m_stz_steady=M_PRE.copy(), eps=eps, s=s,
                       eps_pl=K.plastic_strain(eps, s, MU), eps_pl_stz=e_stz, s_stz=s, mu_over_sf=MU, lam_kin=LAM,
                       k_law=2.14, law="r^-2.14 (measured)")


def test_stz_along_a_wrong_flow_is_charged_to_flow_through_the_wired_path():
    rng = np.random.default_rng(3)
    mv = mverdict.m_verdict([drive("stz", rng, stz_flow=np.linspace(0.3, 4.0, R.size)) for _ in range(3)],
                            n_boot=200)
    assert mv.out_of_sample and mv.charged == "flow", mv.sentence
    assert mv.rows["flow"].lo > 0.3
    assert mv.rows["m_dynamics"].hi > 0 > mv.rows["m_dynamics"].lo or mv.rows["m_dynamics"].hi < 0.3
    assert "the loss comes from the flow" in mverdict.why_sentence(mv)
    # the fabric lambda recovered out of sample, a* too
    assert all(abs(math.log(x / LAM)) < 0.2 for x in mv.params["lambda_fab"])
    assert all(abs(x / A_STAR - 1) < 0.05 for x in mv.params["a*"])


def test_a_pure_strain_memory_is_charged_to_the_m_dynamics_through_the_wired_path():
    rng = np.random.default_rng(4)
    mv = mverdict.m_verdict([drive("memory", rng) for _ in range(3)], n_boot=200)
    assert mv.charged == "m_dynamics", mv.sentence
    assert mv.rows["flow"].point == pytest.approx(0.0, abs=1e-9)         # STZ's strain is the measured one
    assert mv.rows["m_dynamics"].lo > 0 and mv.rows["total"].lo > 0
    assert all(abs(math.log(x / EPS_C)) < 0.2 for x in mv.params["eps_c"])
    # the rows add up: flow + amplitude + m dynamics = total, exactly
    tot = sum(mv.rows[k].point for k in ("flow", "amplitude", "m_dynamics"))
    assert tot == pytest.approx(mv.rows["total"].point, abs=1e-9)
    rows = why_rows(mv)
    assert rows[0][0].startswith("total") and len(rows) == 8 and all("[" in r[1] for r in rows)
    line = replicas_line(mv)
    assert line.startswith("Enough replicas?") and f"at {mv.needed['total']['n']} replicas" in line


def test_the_primary_fit_takes_the_measured_stress_law():
    assert primary_law({"k": 2.14}) == ("power", 2.14)
    assert primary_law(None) == ("1/r", None) and primary_law({"k": 0.2}) == ("1/r", None)
    assert primary_law({"k": float("nan")}) == ("1/r", None)


def test_one_replica_says_it_is_in_sample():
    mv = mverdict.m_verdict([drive("stz", np.random.default_rng(5))], n_boot=50)
    assert not mv.out_of_sample and "IN SAMPLE" in mv.method and mv.needed == {}


def test_flip_regression_recovers_lambda_through_the_wired_path():
    # 400 frames: the flip strain is resolved to ~1 % (the runs' 33 frames resolve it to ~20 %: Fig. 8)
    rng = np.random.default_rng(6)
    mv = mverdict.m_verdict([drive("stz", rng, noise=0.005, n_f=400) for _ in range(3)], n_boot=20)
    lf = mv.flip.lambda_flip
    assert lf.covers(LAM) and abs(math.log(lf.value / LAM)) < 0.15, lf
    m = mv.flip.misfit["stz"]                    # STZ along the measured strain predicts the measured flips
    assert m.lo < 0 < m.hi and abs(m.mean_log) < 0.1
    assert mv.flip.trend_measured.slope > 0      # stress falls outward: the flip strain grows outward
    assert "lambda from the flips" in mflip.flip_sentence(mv.flip)


def test_replicas_needed_follows_the_t_interval():
    nd = mverdict.replicas_needed([0.0, 0.2, 0.4])                # sd 0.2: t_{n-1} 0.2/sqrt(n) <= 0.1 at n = 18
    assert nd["n"] == 18 and nd["wall_s"] == 6 * mverdict.REPLICA_WALL_S
    assert mverdict.replicas_needed([1.0])["n"] is None
    # costed at the replicas' own measured time when given (3 at once: 18 replicas are 6 sittings)
    assert mverdict.replicas_needed([0.0, 0.2, 0.4], replica_wall_s=3800.0)["wall_s"] == 6 * 3800.0


def _population(truth="memory", stz_flow=None):
    """Population values of the rows: MSE = noise^2 + mean squared model error against the noise-free truth."""
    d = drive(truth, np.random.default_rng(0), noise=0.0, stz_flow=1.0 if stz_flow is None else stz_flow)
    truth_m = d.a_rt / A_STAR
    kin = K.kinematic_m(d.eps_pl, d.s, M_PRE, LAM)[1:]
    kin_own = kin
    relax = K.relax(M_PRE, -M_PRE, K.relax_clock(d.eps_pl[1:]), EPS_C) if truth == "memory" else None
    return truth_m, d.m_stz, kin, kin_own, relax


@pytest.mark.slow     # Monte-Carlo coverage
def test_relax_and_decomposition_intervals_cover_their_population_values():
    """30 ensembles of 3 replicas (iid noise 0.03, DEM = relax truth, STZ along a wrong flow): the 95 %
    intervals of the total (STZ vs relax) and of the flow and m-dynamics rows cover the population ln MSE
    ratios (noise^2 + squared model error) in >= 24 of 30."""
    sd, flow = 0.03, np.linspace(0.5, 2.0, R.size)
    truth_m, stz, kin, _, relax = _population("memory", flow)

    def pop(pred):
        return sd ** 2 + float(np.mean((pred - truth_m) ** 2))

    true = {"total": math.log(pop(stz) / pop(relax)), "flow": math.log(pop(stz) / pop(kin)),
            "m_dynamics": math.log(pop(kin) / pop(relax))}
    covered = dict.fromkeys(true, 0)
    for k in range(30):
        rng = np.random.default_rng(100 + k)
        mv = mverdict.m_verdict([drive("memory", rng, noise=sd, stz_flow=flow) for _ in range(3)], n_boot=150,
                                seed=k)
        for row, v in true.items():
            covered[row] += mv.rows[row].covers(v)
    assert min(covered.values()) >= 24, covered


def test_the_smoke_run_is_wired_through_strain_drive_and_the_verdict(smoke_analysis):
    """Real LIGGGHTS output: the run's strain drive has the origin row, the stress swings through the reversal,
    and the one-replica verdict runs (in sample, and says so)."""
    d = smoke_analysis.m_track["drive"]
    assert d is not None
    n_f, n_r = d.a_rt.shape
    assert d.eps.shape == d.s.shape == d.eps_pl.shape == d.eps_pl_stz.shape == (n_f + 1, n_r)
    assert np.all(d.eps[0] == 0) and np.all(d.eps_pl[0] == 0) and np.all(d.eps_pl_stz[0] == 0)
    assert d.s[0, 0] < 0 < d.s[-1, 0]                    # prepared negative, reversed positive
    assert np.all(np.isfinite(d.eps_pl)) and np.all(d.m_stz_steady < 0) and np.all(d.a_ss < 0)
    assert smoke_analysis.m_track["clock"] == "signed plastic strain"
    mv = mverdict.m_verdict([d], n_boot=20)
    assert not mv.out_of_sample and np.isfinite(mv.rows["total"].point)


def test_fig8_draws_the_flips_and_the_decomposition(smoke_analysis):
    import dataclasses

    from compare.report import figures
    from compare.study.replicas import Group
    mv = mverdict.m_verdict([drive("stz", np.random.default_rng(k)) for k in range(3)], n_boot=20)
    fig = figures.fig_flip([dataclasses.replace(Group([smoke_analysis]), mverdict=mv)])
    a, b = fig.axes
    assert "lambda from the flips" in a.get_title(loc="left") and len(b.get_yticklabels()) == len(mv.rows)
    assert sum(np.isfinite(ln.get_ydata()).sum() for ln in a.get_lines()) > 20
    figures.plt.close(fig)
    assert figures.fig_flip([Group([smoke_analysis])]) is None       # no m verdict: no figure
