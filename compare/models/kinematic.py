"""Strain-driven models of m: kinematically driven STZ and the relax null, on any strain history (no I/O).

Strain convention (the suite's, ``compare.nulls.local_strain``): a ring's local strain is the tensor shear
component eps = eps_rtheta = -(r/2) d phi/d r (half the engineering shear), phi the ring rotation since the
reversal; the STZ model's ring rotation is phi(r) = int_r^r_out 2 (eps + s/mu)/r' dr' (eq. 17 with the
elastic part), so its eps is the same eps_rtheta and its elastic strain is s/(mu/s_f), s in units of s_f.
Every strain and stress here is in the reversal's sign frame (prepared negative, reversed positive).

- ``plastic_strain``: eps_pl = eps - (s - s_ref)/(mu/s_f), the measured strain minus the elastic change since
  the strain's origin (at a reversal the stress swings from -s_pre to +s: about 2/(mu/s_f), comparable to lambda).
- ``stz_step``/``kinematic_m``: eqs. 19-20 give dm/d eps_pl = (1 - s m)/lambda (the strain form, eq. 18/20),
  integrated along a measured eps_pl history with the exact update at piecewise-constant s.
- ``relax``/``relax_clock``: the relax null m = m_post + (m_pre - m_post) exp(-clock/eps_c), its clock the
  SIGNED plastic strain (never the sum of |increments| of noisy gradients, which grows with the noise).
- ``fit_lambda``/``fit_eps_c``: one-parameter least squares with a standard error on the log scale.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.optimize import minimize_scalar

import stz

BACKWARD = ("signed", "hold")
CLOCKS = ("signed", "ratchet")
LAMBDA_BOUNDS = (1e-4, 1.0)       # lambda search range (strain): far below and above the paper's 0.04
EPS_C_BOUNDS = (1e-6, 1e3)        # eps_c search range, as compare.nulls


def _frames_rings(a, name: str) -> np.ndarray:
    x = np.asarray(a, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 1:
        raise ValueError(f"{name}: expected an array [frame, ring], got shape {np.shape(a)}")
    if not np.all(np.isfinite(x)):
        f, r = np.argwhere(~np.isfinite(x))[0]
        raise ValueError(f"{name}: non-finite value at frame {f}, ring {r}; drop empty rings or frames first")
    return x


def local_strain_signed(r, phi) -> np.ndarray:
    """Signed local strain eps_rtheta = -(r/2) d phi/d r [frame, ring] from ring rotations phi since the
    reversal (rad; reversal's sign frame), second-order differences across rings (>= 3 rings)."""
    r = np.asarray(r, float).ravel()
    ph = _frames_rings(phi, "phi")
    if r.size != ph.shape[1] or r.size < 3:
        raise ValueError(f"local_strain_signed: {r.size} radii for {ph.shape[1]} rings; need >= 3 and equal")
    if np.any(np.diff(r) <= 0):
        raise ValueError("local_strain_signed: ring radii must be strictly increasing")
    return -0.5 * r * np.gradient(ph, r, axis=1, edge_order=2)


def local_stress(s_in, r, p: stz.Params, cell: stz.CouetteCell) -> np.ndarray:
    """s(r, t) = s_in(t) g(r) [frame, ring] (units of s_f): the wall stress from the measured torque
    (normalised, reversal's frame) times the stress law's shape g = s/s_in (``stz.steady.stress_shape``:
    eq. 15's 1/r, the measured r^-k, or a table)."""
    s_in = np.asarray(s_in, float).ravel()
    return s_in[:, None] * np.asarray(stz.steady.stress_shape(np.asarray(r, float).ravel(), p, cell))[None]


def plastic_strain(eps, s, mu_over_sf: float, s_ref=None) -> np.ndarray:
    """eps_pl = eps - (s - s_ref)/(mu/s_f) [frame, ring] (eq. 16's elastic strain s/mu, s in units of s_f).

    eps: total local strain eps_rtheta since the origin; s: local stress s(r, t)/s_f at the same points (from
    the measured torque and stress law); s_ref: the stress at the strain's origin per ring (at a reversal
    the steady stress before it, negative in the reversal's frame); default s[0], i.e. frame 0 is the origin.
    """
    e = _frames_rings(eps, "eps")
    s = _frames_rings(s, "s")
    if s.shape != e.shape:
        raise ValueError(f"plastic_strain: s has shape {s.shape}, eps {e.shape}")
    if not float(mu_over_sf) > 0:
        raise ValueError(f"plastic_strain: mu/s_f must be > 0, got {mu_over_sf!r}")
    ref = s[0] if s_ref is None else np.broadcast_to(np.asarray(s_ref, float), s.shape[1:])
    return e - (s - ref) / float(mu_over_sf)


def _one_minus_exp_over(x):
    """(1 - exp(-x))/x, 1 at x = 0, without cancellation (the s -> 0 limit of the exact update)."""
    x = np.asarray(x, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = -np.expm1(-x) / x
    return np.where(np.abs(x) < 1e-12, 1.0 - 0.5 * x, out)


def stz_step(m, s, d_eps_pl, lam: float):
    """Exact solution of dm/d eps_pl = (1 - s m)/lambda (eqs. 19-20 in strain form) over one increment at
    constant s: m - 1/s decays as exp(-s d eps_pl/lambda), i.e. m_new = 1/s + (m - 1/s) exp(-s d/lambda).

    Written as m + (1 - s m)(d/lambda)(1 - e^-x)/x with x = s d/lambda, so s -> 0 gives m + d/lambda with no
    1/s, and any d/lambda is stable (no step-size limit, unlike an explicit Euler step).
    """
    m = np.asarray(m, float)
    s = np.asarray(s, float)
    d = np.asarray(d_eps_pl, float)
    u = d / float(lam)
    return m + (1.0 - s * m) * u * _one_minus_exp_over(s * u)


def kinematic_m(eps_pl, s, m0, lam: float, backward: str = "signed") -> np.ndarray:
    """Kinematically driven STZ: m [frame, ring] from eq. 18/20 along a measured plastic strain history.

    eps_pl, s: [frame, ring] (s may be [1, ring] for a constant stress per ring). Frame 0 is the origin:
    m[0] = m0 (per ring: the steady m before the reversal). Increment k -> k+1 uses
    the exact update ``stz_step`` at the mean stress of its two frames (second order in the frame spacing).
    m is kept in [-1, 1]: eq. 19 stops the flow at m = sign(s), so STZ flow never carries m past +-1.

    A plastic increment against the stress: eq. 19 makes STZ flow run along sign(s) - m, i.e. with the drive
    while |m| < 1, so STZ never produces it; in measured data it is noise (gradients, the elastic estimate).
    backward="signed" (default) applies eq. 20 to it as written: at constant s, m is then a function of the
    signed eps_pl alone (m = 1/s + (m0 - 1/s) exp(-s eps_pl/lambda)), so noise cancels instead of accumulating.
    "hold" leaves m unchanged over it (rectifies noise: forward jitter advances m, backward jitter never undoes it).
    """
    if backward not in BACKWARD:
        raise ValueError(f"kinematic_m: backward={backward!r}; choose from {BACKWARD}")
    if not (float(lam) > 0 and math.isfinite(float(lam))):
        raise ValueError(f"kinematic_m: lambda must be a finite strain > 0, got {lam!r}")
    e = _frames_rings(eps_pl, "eps_pl")
    s = np.broadcast_to(_frames_rings(s, "s"), e.shape)
    m = np.empty_like(e)
    m[0] = np.broadcast_to(np.asarray(m0, float), e.shape[1:])
    d = np.diff(e, axis=0)
    s_mid = 0.5 * (s[1:] + s[:-1])
    if backward == "hold":
        d = np.where(d * np.sign(s_mid) < 0, 0.0, d)
    # stz_step is affine in m: m_new = exp(-x) m + (d/lambda)(1 - e^-x)/x, x = s d/lambda; precomputed at once
    u = d / float(lam)
    x = s_mid * u
    x = np.maximum(x, -700.0)      # a backward step of > 700 lambda/s would overflow; m is clipped anyway
    decay, push = np.exp(-x), u * _one_minus_exp_over(x)
    for k in range(e.shape[0] - 1):
        m[k + 1] = np.clip(decay[k] * m[k] + push[k], -1.0, 1.0)
    return m


def relax_clock(eps_pl, mode: str = "signed") -> np.ndarray:
    """The relax null's clock from the signed plastic strain since the reversal [frame, ring].

    "signed": max(eps_pl, 0), a state function of the strain (noise around a plateau does not advance it);
    "ratchet": the running maximum of eps_pl (a clock that never runs back; advances by the largest excursion).
    """
    e = _frames_rings(eps_pl, "eps_pl")
    if mode == "signed":
        return np.maximum(e, 0.0)
    if mode == "ratchet":
        return np.maximum.accumulate(np.maximum(e, 0.0), axis=0)
    raise ValueError(f"relax_clock: mode={mode!r}; choose from {CLOCKS}")


def relax(m_pre, m_post, clock, eps_c: float) -> np.ndarray:
    """Relax null on any strain history: m = m_post + (m_pre - m_post) exp(-clock/eps_c) (clock >= 0), fed the
    measured strain or a model's predicted strain alike."""
    eps_c = float(eps_c)
    if not (eps_c > 0 and math.isfinite(eps_c)):
        raise ValueError(f"relax: eps_c must be a finite strain > 0, got {eps_c!r}")
    g = _frames_rings(clock, "clock")
    return np.asarray(m_post, float) + (np.asarray(m_pre, float) - np.asarray(m_post, float)) * np.exp(-g / eps_c)


# --- one-parameter fits with a standard error -------------------------------------------------------------


@dataclass(frozen=True)
class OneParamFit:
    """A positive parameter fitted by least squares: value, standard error of ln(value), and the interval
    exp(ln value -+ q se_log) (a positive quantity gets a log-scale interval). n: points; n_cluster: the
    independent units the error was computed from (points, or blocks of frames when clustered)."""

    value: float
    se_log: float
    lo: float
    hi: float
    sse: float
    n: int
    n_cluster: int
    level: float
    method: str

    def covers(self, x: float) -> bool:
        return bool(self.lo <= x <= self.hi)


def _fit_log(predict, y, bounds, level=0.95, clusters=None, weights=None) -> OneParamFit:
    """Least squares over ln(theta): a log grid, then a bounded search around the best grid point; the
    standard error from the Gauss-Newton curvature (a central difference of the prediction in ln theta),
    with the residual variance (independent points, normal quantile) or cluster-robust (sandwich over the
    labelled clusters, e.g. blocks of frames of each replica, Student-t with n_cluster - 1 dof).
    predict(theta) and y are flat arrays of the same points; clusters: one integer label per point;
    weights: one per point (e.g. how often a bootstrap draw picked its frame; 0 drops the point)."""
    w = np.ones(y.size) if weights is None else np.asarray(weights, float)

    def sse(v):
        return float((w * (predict(math.exp(v)) - y) ** 2).sum())

    # 4 grid points per e-fold (41 over 1e-4..1); a refit in a bootstrap draw passes narrow bounds: fewer
    n_grid = max(9, math.ceil(4.0 * math.log(bounds[1] / bounds[0])) + 1)
    grid = np.linspace(math.log(bounds[0]), math.log(bounds[1]), n_grid)
    vals = np.array([sse(v) for v in grid])
    i = int(np.argmin(vals))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, n_grid - 1)]
    res = minimize_scalar(sse, bounds=(a, b), method="bounded", options={"xatol": 1e-6})
    v = float(res.x) if res.fun <= vals[i] else float(grid[i])
    h = 1e-4
    jac = (predict(math.exp(v + h)) - predict(math.exp(v - h))) / (2 * h)
    resid = predict(math.exp(v)) - y
    jj = float((w * jac ** 2).sum())
    n = int(np.count_nonzero(w))
    if clusters is None:
        var = float((w * resid ** 2).sum()) / max(w.sum() - 1, 1) / jj if jj > 0 else math.inf
        n_cl, q, method = n, stats.norm.ppf(0.5 + level / 2), "Gauss-Newton, residual variance"
    else:
        _, lab = np.unique(np.asarray(clusters), return_inverse=True)
        sums = np.bincount(lab, weights=w * jac * resid)
        n_cl = int(np.count_nonzero(np.bincount(lab, weights=w)))
        var = float((sums ** 2).sum()) / jj ** 2 * n_cl / max(n_cl - 1, 1) if jj > 0 else math.inf
        q = stats.t.ppf(0.5 + level / 2, max(n_cl - 1, 1))
        method = f"Gauss-Newton, cluster-robust over {n_cl} clusters, t({n_cl - 1})"
    se = math.sqrt(var) if var < math.inf else math.inf
    return OneParamFit(math.exp(v), se, math.exp(v - q * se), math.exp(v + q * se), sse(v), n, n_cl, level,
                       method)


def _point_weights(shapes, frame_weights):
    """Per-point weights from per-replica frame weights (None: all 1)."""
    if frame_weights is None:
        return None
    out = []
    for (nf, nr), fw in zip(shapes, frame_weights):
        fw = np.asarray(fw, float).ravel()
        if fw.shape != (nf,) or np.any(fw < 0):
            raise ValueError(f"frame_weights: expected {nf} non-negative weights per replica, got {fw.shape}")
        out.append(np.repeat(fw, nr))
    return np.concatenate(out)


def _block_labels(shapes, block):
    """Cluster labels for stacked [frame, ring] arrays: blocks of `block` frames within each replica."""
    if block is None:
        return None
    nb = max(1, int(block))
    out, offset = [], 0
    for nf, nr in shapes:
        lab = np.arange(nf) // nb
        out.append(np.repeat(lab + offset, nr))
        offset += int(lab.max()) + 1
    return np.concatenate(out)


def fit_lambda(m_dem, eps_pl, s, m0, bounds=LAMBDA_BOUNDS, level=0.95, block=None,
               backward: str = "signed") -> OneParamFit:
    """lambda of the kinematically driven STZ fitted to a fabric series m_dem [frame, ring] (one parameter:
    the relax null's freedom). block: frames per cluster for a cluster-robust error (None: independent)."""
    return fit_lambda_replicas([(m_dem, eps_pl, s, m0)], bounds, level, block, backward)


def fit_lambda_replicas(replicas, bounds=LAMBDA_BOUNDS, level=0.95, block=None, backward: str = "signed",
                        frame_weights=None) -> OneParamFit:
    """One lambda for several replicas, each (m_dem, eps_pl, s, m0) with its own frames: the summed misfit.
    frame_weights: per replica, a weight per frame (a bootstrap draw's counts: refit on a draw while m is still
    integrated along the whole history)."""
    reps = [(*_paired("fit_lambda", i, y, e, "eps_pl"), s, m0) for i, (y, e, s, m0) in enumerate(replicas)]

    def predict(lam):
        return np.concatenate([kinematic_m(e, s, m0, lam, backward).ravel() for _, e, s, m0 in reps])

    return _fit_replicas("fit_lambda", reps, predict, bounds, level, block, frame_weights)


def fit_eps_c(m_dem, m_pre, m_post, clock, bounds=EPS_C_BOUNDS, level=0.95, block=None) -> OneParamFit:
    """eps_c of the relax null fitted to m_dem [frame, ring] (one strain scale for all rings), with its
    log-scale interval; block as ``fit_lambda``."""
    return fit_eps_c_replicas([(m_dem, m_pre, m_post, clock)], bounds, level, block)


def fit_eps_c_replicas(replicas, bounds=EPS_C_BOUNDS, level=0.95, block=None, frame_weights=None) -> OneParamFit:
    """One eps_c for several replicas, each (m_dem, m_pre, m_post, clock): the summed misfit; frame_weights as
    ``fit_lambda_replicas``."""
    reps = []
    for i, (y, pre, post, g) in enumerate(replicas):
        y, g = _paired("fit_eps_c", i, y, g, "clock")
        if g.min() < 0:
            raise ValueError(f"fit_eps_c: replica {i}: the clock is negative somewhere; pass relax_clock(eps_pl)")
        reps.append((y, np.asarray(pre, float), np.asarray(post, float), g))

    def predict(ec):
        return np.concatenate([np.broadcast_to(relax(pre, post, g, ec), y.shape).ravel() for y, pre, post, g in reps])

    return _fit_replicas("fit_eps_c", reps, predict, bounds, level, block, frame_weights)


def _paired(fn: str, i: int, y, x, what: str):
    """Replica i's m_dem and its driver (strain or clock) as [frame, ring] arrays of one shape."""
    y = _frames_rings(y, f"replica {i}: m_dem")
    x = _frames_rings(x, f"replica {i}: {what}")
    if x.shape != y.shape:
        raise ValueError(f"{fn}: replica {i}: {what} has shape {x.shape}, m_dem {y.shape}")
    return y, x


def _fit_replicas(fn: str, reps: list, predict, bounds, level, block, frame_weights) -> OneParamFit:
    """The summed misfit of `predict(theta)` against every replica's m_dem (reps[k][0]), fitted in ln theta."""
    if not reps:
        raise ValueError(f"{fn}: no replica")
    y_all = np.concatenate([r[0].ravel() for r in reps])
    shapes = [r[0].shape for r in reps]
    return _fit_log(predict, y_all, bounds, level, _block_labels(shapes, block), _point_weights(shapes, frame_weights))
