"""The m verdict that says why: STZ's loss to the relax null split into flow, amplitude and m dynamics, all
out of sample, across the replicas of one scene (no I/O).

Input: one ``compare.models.strain_drive.StrainDrive`` per replica (measured strain, stress and fabric after
the reversal, the fitted model's own). Every parameter a score uses is fitted on OTHER replicas
(leave-one-replica-out, ``compare.models.outofsample``):

    a*           from the other replicas' steady fabric against their STZ steady m;
    eps_c        the relax null's strain scale, fitted to the other replicas' m_DEM;
    lambda_fab   kinematic STZ's lambda fitted to the other replicas' m_DEM (the relax null's freedom);

and eps_c and lambda_fab are refitted in every bootstrap draw (on the draw's frames of the other replicas),
on a fixed log grid of GRID_PER_EFOLD points per e-fold (precomputed: m is integrated along the whole
history once per grid point, a draw only re-weights the frames). lambda of the kinematic fit (displacements
and torque, not the fabric) and STZ's own m need no refit. With one replica nothing is out of sample: the
fits are then in sample and the result says so.

The relax null's clock is the signed plastic strain since the reversal (``kinematic.relax_clock``), the
decomposition ``compare.models.decompose`` (scored on ln MSE ratios, never on 1 - ratio, which is unbounded
below), the flip test ``compare.study.mflip``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from compare.models import decompose as D
from compare.models import kinematic, outofsample
from compare.stats import blockboot
from compare.study import mflip

GRID_PER_EFOLD = 16
LAM_GRID = np.exp(np.arange(math.log(1e-3), math.log(1.0) + 1e-9, 1.0 / GRID_PER_EFOLD))
EPS_C_GRID = np.exp(np.arange(math.log(1e-5), math.log(1e2) + 1e-9, 1.0 / GRID_PER_EFOLD))
GRID_PARAMS = ("eps_c", "lambda_fab", "eps_c_total_clock")   # out-of-sample parameters picked from these grids
TARGET_HALF_WIDTH = 0.1          # the Verdict interval half-width asked for, in ln MSE ratio
REPLICA_WALL_S = 700.0           # fallback only (the 4 g cell's replica, 3 at once on 2 cores): m_verdict takes
                                 # the group's measured LIGGGHTS time per replica
CONCURRENT = 3
ROW_NAMES = {"total": "total: ln MSE_STZ / MSE_relax", "flow": "flow: STZ vs kinematic STZ (own m0)",
             "amplitude": "amplitude: STZ's steady m -> measured m_pre", "m_dynamics": "m dynamics: kinematic STZ "
             "(lambda of the kinematic fit) vs relax", "m_dynamics_fabric": "m dynamics, lambda fitted to the "
             "fabric (out of sample) vs relax", "relax_on_stz_strain": "relax fed STZ's strain vs relax fed the "
             "measured strain", "transient_normalised": "normalised transients m/|m_pre|: STZ vs relax",
             "relax_total_clock": "relax on the signed total strain (elastic included) vs on the plastic strain"}


def kin_along(d, m0, lam: float) -> np.ndarray:
    """Kinematic STZ along replica d's measured plastic strain and stress from m0 at the reversal (origin row
    included in the integration, dropped from the output)."""
    return kinematic.kinematic_m(d.eps_pl, d.s, m0, lam)[1:]


@dataclass
class _Rep:
    """A replica with a* fixed: m_dem, m_pre and the grid predictions/losses of the fitted models."""

    m_dem: np.ndarray
    m_pre: np.ndarray
    kin_grid: np.ndarray      # [lambda, frame, ring]
    kin_loss: np.ndarray      # [lambda, frame]: squared error summed over rings
    relax_grid: np.ndarray    # [eps_c, frame, ring]
    relax_loss: np.ndarray
    total_grid: np.ndarray    # the relax null on the signed TOTAL strain (elastic included), [eps_c, frame, ring]
    total_loss: np.ndarray


def _prepare(d, a_star: float) -> _Rep:
    m_dem, m_pre = d.a_rt / a_star, d.a_ss / a_star
    kin = np.stack([kin_along(d, m_pre, lam) for lam in LAM_GRID])
    clock = kinematic.relax_clock(d.eps_pl[1:])
    rel = m_pre[None, None] * (2.0 * np.exp(-clock[None] / EPS_C_GRID[:, None, None]) - 1.0)  # m_post = -m_pre
    tot = m_pre[None, None] * (2.0 * np.exp(-kinematic.relax_clock(d.eps[1:])[None] / EPS_C_GRID[:, None, None])
                               - 1.0)
    return _Rep(m_dem, m_pre, kin, ((kin - m_dem) ** 2).sum(axis=2), rel, ((rel - m_dem) ** 2).sum(axis=2), tot,
                ((tot - m_dem) ** 2).sum(axis=2))


def _grid_argmin(losses: list, weights: list) -> int:
    tot = sum(loss @ w for loss, w in zip(losses, weights))
    return int(np.argmin(tot))


def _train(i: int, n_rep: int, weights) -> tuple[list, list]:
    """Replica i's training set: the others (all replicas when there is one), with their draw weights (ones
    when the draw picked none of them: then the others' full data)."""
    tr = [j for j in range(n_rep) if j != i] or [i]
    w = [weights[j] for j in tr]
    if sum(float(x.sum()) for x in w) == 0:
        w = [np.ones_like(x) for x in w]
    return tr, w


def _loo_indices(reps: list, weights: list) -> tuple[list, list]:
    """Per replica: the grid index of eps_c and of lambda_fab fitted on its training set."""
    n = len(reps)
    i_ec, i_lam = [], []
    for i in range(n):
        tr, w = _train(i, n, weights)
        i_ec.append(_grid_argmin([reps[j].relax_loss for j in tr], w))
        i_lam.append(_grid_argmin([reps[j].kin_loss for j in tr], w))
    return i_ec, i_lam


def a_stars(drives) -> tuple[np.ndarray, bool]:
    """a* per replica: from the other replicas' steady state (out of sample) or its own (one replica)."""
    a_ss, m_ref = [d.a_ss for d in drives], [d.m_stz_steady for d in drives]
    if len(drives) >= 2:
        return outofsample.loo_a_star(a_ss, m_ref), True
    return np.array([outofsample.a_star_pooled(a_ss, m_ref)]), False


@dataclass
class MVerdict:
    """The decomposition table (rows: ln MSE ratios with intervals), the flip test, the out-of-sample
    parameters, per-replica rows and the replica count each row's interval would need."""

    rows: dict                         # name -> decompose.Interval
    decomposition: object              # decompose.Decomposition (lambda of the kinematic fit)
    decomposition_fabric: object       # the same with lambda fitted to the fabric
    charged: str
    sentence: str
    params: dict                       # per replica: a*, eps_c, lambda_fab (fitted on the others)
    per_replica: dict                  # row -> per-replica value
    needed: dict                       # row -> {"sd", "n", "wall_s"}
    flip: object                       # mflip.FlipResult or None
    out_of_sample: bool
    law: str
    n_rep: int
    n_frames: list
    n_rings: int
    n_boot: int
    block: list
    mse: dict = field(default_factory=dict)
    method: str = ""
    replica_wall_s: float = REPLICA_WALL_S   # the wall time per replica the 'needed' column is costed at


def _per_replica_rows(preds: dict, reps: list) -> dict:
    out = {k: [] for k in ("total", "flow", "amplitude", "m_dynamics", "m_dynamics_fabric", "relax_on_stz_strain",
                           "relax_total_clock")}
    pairs = {"total": ("stz", "relax"), "flow": ("stz", "kin_own"), "amplitude": ("kin_own", "kin"),
             "m_dynamics": ("kin", "relax"), "m_dynamics_fabric": ("kin_f", "relax"),
             "relax_on_stz_strain": ("relax_stz", "relax"), "relax_total_clock": ("relax_total", "relax")}
    for i, rp in enumerate(reps):
        sse = {k: float(((np.asarray(v[i]) - rp.m_dem) ** 2).sum()) for k, v in preds.items()}
        for row, (a, b) in pairs.items():
            out[row].append(math.log(sse[a] / sse[b]) if sse[a] > 0 and sse[b] > 0 else math.nan)
    return out


def replicas_needed(values, target: float = TARGET_HALF_WIDTH, level: float = 0.95, n_max: int = 10000,
                    replica_wall_s: float = REPLICA_WALL_S) -> dict:
    """From the scatter sd of per-replica scores: the replica count n at which the Student-t interval of their
    mean, t_{n-1} sd / sqrt(n), is within +-target; its wall time at CONCURRENT replicas per replica_wall_s."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return {"sd": math.nan, "n": None, "wall_s": math.nan}
    sd = float(v.std(ddof=1))
    n = 2
    while n < n_max and stats.t.ppf(0.5 + level / 2, n - 1) * sd / math.sqrt(n) > target:
        n += 1
    return {"sd": sd, "n": n, "wall_s": math.ceil(n / CONCURRENT) * replica_wall_s}


def _predictions(drives, reps, lam_f, i_ec):
    """The models' m per replica (module docstring), eps_c and lambda_fab given as grid indices."""
    out = {"stz": [d.m_stz for d in drives], "kin_own": [kin_along(d, d.m_stz_steady, d.lam_kin) for d in drives],
           "kin": [kin_along(d, rp.m_pre, d.lam_kin) for d, rp in zip(drives, reps)],
           "kin_f": [rp.kin_grid[j] for rp, j in zip(reps, lam_f)],
           "relax": [rp.relax_grid[j] for rp, j in zip(reps, i_ec)]}
    out["relax_stz"] = [rp.m_pre * (2.0 * np.exp(-kinematic.relax_clock(d.eps_pl_stz[1:]) / EPS_C_GRID[j]) - 1.0)
                        for d, rp, j in zip(drives, reps, i_ec)]
    return out


def _law_text(drives) -> str:
    k = [d.k_law for d in drives]
    return f"measured r^-k, k = {', '.join(f'{x:.2f}' for x in k)}" if np.all(np.isfinite(k)) else drives[0].law


def m_verdict(drives, n_boot: int = 2000, level: float = 0.95, seed: int = 0,
              replica_wall_s: float = REPLICA_WALL_S) -> MVerdict:
    """The m verdict of one scene from its replicas' StrainDrives (module docstring)."""
    drives = list(drives)
    if not drives:
        raise ValueError("m_verdict: no replica with a strain drive (fabric, torque and displacements)")
    n_ring = {d.a_rt.shape[1] for d in drives}
    if len(n_ring) != 1:
        raise ValueError(f"m_verdict: replicas have {sorted(n_ring)} rings; analyse them with one ring count")
    a_st, oos = a_stars(drives)
    reps = [_prepare(d, a) for d, a in zip(drives, a_st)]
    n_frames = [d.n_frames for d in drives]
    full_w = [np.ones(n) for n in n_frames]
    i_ec, i_lam = _loo_indices(reps, full_w)
    preds = _predictions(drives, reps, i_lam, i_ec)
    m_dem, m_pre = [rp.m_dem for rp in reps], [rp.m_pre for rp in reps]
    m_ss = [d.m_stz_steady for d in drives]

    def refit(pick):
        ec, lf = _loo_indices(reps, D.draw_weights(pick, n_frames))
        return {"stz": preds["stz"], "kin_own": preds["kin_own"], "kin": preds["kin"],
                "relax": [rp.relax_grid[j] for rp, j in zip(reps, ec)],
                "kin_f": [rp.kin_grid[j] for rp, j in zip(reps, lf)]}

    # blocks: Politis-White on the loss differential STZ - relax (rings averaged), per replica
    block = [min(n, max(1.0, blockboot.block_length(((s - d) ** 2 - (r - d) ** 2).mean(axis=1))))
             for s, r, d, n in zip(preds["stz"], preds["relax"], m_dem, n_frames)]
    kw = dict(block=block, n_boot=n_boot, level=level, seed=seed, refit=refit)
    dec = D.decompose(m_dem, preds["stz"], preds["kin"], preds["relax"], m_pre, m_ss, kin_own=preds["kin_own"],
                      **kw)
    def refit_f(pick):
        got = refit(pick)
        return {**got, "kin": got["kin_f"]}

    dec_f = D.decompose(m_dem, preds["stz"], preds["kin_f"], preds["relax"], m_pre, m_ss,
                        kin_own=preds["kin_own"], **{**kw, "refit": refit_f})
    def sq(k):
        return [(np.asarray(p) - d) ** 2 for p, d in zip(preds[k], m_dem)]

    rows = dict(dec.rows)
    rows["m_dynamics_fabric"] = dec_f.rows["m_dynamics"]
    rows["relax_on_stz_strain"] = D.paired_interval(sq("relax_stz"), sq("relax"), block=block, n_boot=n_boot,
                                                    level=level, seed=seed)
    # the relax null with the total-strain clock (its own out-of-sample eps_c): does the fabric answer the elastic
    # strain too? < 0: that null is harder still than the plastic-clock one the table uses
    i_tot = []
    for i in range(len(reps)):
        tr, w = _train(i, len(reps), full_w)
        i_tot.append(_grid_argmin([reps[j].total_loss for j in tr], w))
    preds["relax_total"] = [rp.total_grid[j] for rp, j in zip(reps, i_tot)]
    rows["relax_total_clock"] = D.paired_interval(sq("relax_total"), sq("relax"), block=block, n_boot=n_boot,
                                                  level=level, seed=seed)
    per = _per_replica_rows(preds, reps)
    eps_c_total = [float(EPS_C_GRID[j]) for j in i_tot]
    needed = ({k: replicas_needed(v, level=level, replica_wall_s=replica_wall_s) for k, v in per.items()}
              if len(drives) >= 2 else {})
    params = {"a*": [float(a) for a in a_st], "eps_c": [float(EPS_C_GRID[j]) for j in i_ec],
              "lambda_fab": [float(LAM_GRID[j]) for j in i_lam], "lambda_kin": [d.lam_kin for d in drives],
              "eps_c_total_clock": eps_c_total}
    flip = mflip.flip_test(drives, params, level=level)
    how = "leave-one-replica-out" if oos else "IN SAMPLE (one replica: no other data to fit on)"
    method = (f"{how} a*, eps_c, lambda_fab; eps_c and lambda_fab refitted in each of {n_boot} draws "
              f"(log grid, {GRID_PER_EFOLD}/e-fold); circular block bootstrap over frames (blocks "
              f"{', '.join(str(math.ceil(b)) for b in block)} frames, "
              f"Politis-White){', replicas resampled' if len(drives) > 1 else ''}; relax clock: signed plastic "
              f"strain; stress law {_law_text(drives)}")
    mse = {**dec.mse, "kin_f": dec_f.mse["kin"]}
    return MVerdict(rows, dec, dec_f, dec.charged, dec.sentence, params, per, needed, flip, oos, drives[0].law,
                    len(drives), n_frames, n_ring.pop(), int(n_boot), [int(math.ceil(b)) for b in block], mse,
                    method, float(replica_wall_s))


def _iv(v) -> str:
    return f"{v.point:.2f} [{v.lo:.2f}, {v.hi:.2f}]"


def why_sentence(mv: MVerdict) -> str:
    """One sentence: which of flow, amplitude and m dynamics STZ's loss to the relax null comes from (the
    resolved positive parts, largest first), with their intervals."""
    tot = mv.rows["total"]
    if tot.hi < 0:
        head = f"STZ beats the relax null (ln MSE_STZ/MSE_relax {_iv(tot)})"
    elif tot.lo > 0:
        head = f"STZ loses to the relax null (ln MSE_STZ/MSE_relax {_iv(tot)}, MSE {math.exp(tot.point):.1f}x)"
    else:
        head = f"STZ and the relax null are not distinguished (ln MSE_STZ/MSE_relax {_iv(tot)})"
    parts = {k: mv.rows[k] for k in ("flow", "amplitude", "m_dynamics") if k in mv.rows}
    pos = sorted((k for k, v in parts.items() if v.lo > 0), key=lambda k: -parts[k].point)
    neg = [k for k, v in parts.items() if v.hi < 0]
    if pos:
        body = "the loss comes from " + " and ".join(f"the {k.replace('_', ' ')} ({_iv(parts[k])})" for k in pos)
    else:
        body = "no part of it is resolved (every part's interval includes 0)"
    if neg:
        body += "; " + ", ".join(f"the {k.replace('_', ' ')} part helps STZ ({_iv(parts[k])})" for k in neg)
    rest = [k for k in parts if k not in pos and k not in neg]
    if rest and pos:
        body += "; " + ", ".join(f"the {k.replace('_', ' ')} part is not resolved ({_iv(parts[k])})" for k in rest)
    if "m_dynamics_fabric" in mv.rows:
        v = mv.rows["m_dynamics_fabric"]
        word = "still loses" if v.lo > 0 else ("wins" if v.hi < 0 else "ties")
        body += f"; with lambda fitted to the fabric (out of sample) kinematic STZ {word} against relax ({_iv(v)})"
    if "relax_total_clock" in mv.rows and mv.rows["relax_total_clock"].hi < 0:
        # the plastic clock is the null; a relax on the total strain is a stronger one: say so
        body += ("; relax on the total strain (elastic included) is a stronger null still "
                 f"({_iv(mv.rows['relax_total_clock'])} against the plastic clock)")
    return f"{head}: {body}."
