"""RODAS4: L-stable, stiffly accurate Rosenbrock method of order 4(3) with order-3 dense output.

Coefficients are those of Hairer & Wanner, Solving ODEs II (2nd ed., 1996), sec. IV.7 (method of p. 452,
the default of their code RODAS), in the transformed-variable form (A = a gamma^-1, C = diag(1/gamma) -
Gamma^-1).  The linear systems (I/(h gamma) - J) k = rhs are solved with the O(N) arrowhead elimination of
the Couette Jacobian (see ``stz.couette``); step size control is the predictive controller of Gustafsson,
error in the max norm over all components (so the single s_in component is never averaged away).
"""
from __future__ import annotations

import math

import numpy as np

from .couette import CouetteSystem
from .model import SolverError

GAMMA = 0.25
A = np.array([
    [0, 0, 0, 0, 0],
    [1.544, 0, 0, 0, 0],
    [0.9466785280815826, 0.2557011698983284, 0, 0, 0],
    [3.314825187068521, 2.896124015972201, 0.9986419139977817, 0, 0],
    [1.221224509226641, 6.019134481288629, 12.53708332932087, -0.687886036105895, 0],
])
Cc = np.array([
    [0, 0, 0, 0, 0],
    [-5.6688, 0, 0, 0, 0],
    [-2.430093356833875, -0.2063599157091915, 0, 0, 0],
    [-0.1073529058151375, -9.594562251023355, -20.47028614809616, 0, 0],
    [7.496443313967647, -10.24680431464352, -33.99990352819905, 11.7089089320616, 0],
    [8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136, -6.058818238834054],
])
# dense output: y(t0 + th h) = (1-th) y0 + th [y1 + (1-th) (D[0].k + th D[1].k)]
D = np.array([
    [10.12623508344586, -7.487995877610167, -34.80091861555747, -7.992771707568823, 1.025137723295662],
    [-0.6762803392801253, 6.087714651680015, 16.43084320892478, 24.76722511418386, -6.594389125716872],
])


def _unstable_step_limit(sys: CouetteSystem, y: np.ndarray, watch: np.ndarray) -> float:
    """0.5 / (largest positive d m'/dm among the watched nodes) at state y, from the last RHS's C values."""
    n = sys.n
    s = y[0] * sys.g[watch]
    m = y[1 + n:][watch]
    sg = np.sign(s)
    # d m'/dm = -gamma C [(1 - s m) + s (sign(s) - m)]
    jmm = -(sys.last_glC[watch] / sys.p.lam) * ((1.0 - s * m) + s * (sg - m))
    jmax = jmm.max()
    return 0.5 / jmax if jmax > 0 else np.inf


def _solve(lin, r: np.ndarray, k: np.ndarray, n: int) -> None:
    """k = (I/(h gamma) - J)^-1 r for the arrowhead Jacobian, by block elimination of the s_in unknown:
    k_s = (r_s + q.r_m)/den,  k_m = dmi r_m + u k_s,  k_e = ifac r_e + W r_m + v k_s  (V = [v, u])."""
    q, iden, V, Dd, W = lin
    rm = r[1 + n:]
    ks = (r[0] + q.dot(rm)) * iden
    k[0] = ks
    kk = k[1:]
    np.multiply(Dd, r[1:], out=kk)   # [ifac r_e, dmi r_m]
    kk[:n] += W * rm
    kk += V * ks


class SegmentResult:
    __slots__ = ("y", "out", "n_steps", "n_rejected", "h_last")

    def __init__(self, y, out, n_steps, n_rejected, h_last):
        self.y, self.out, self.n_steps, self.n_rejected, self.h_last = y, out, n_steps, n_rejected, h_last


def integrate_segment(sys: CouetteSystem, *args, **kwargs) -> SegmentResult:
    """Integrate one drive segment (see ``_integrate_segment``); overflow in a trial step only rejects it."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        return _integrate_segment(sys, *args, **kwargs)


def _integrate_segment(sys: CouetteSystem, y0: np.ndarray, d: float, length: float, t_out: np.ndarray,
                      rtol: float, atol: np.ndarray, h0: float | None = None, max_steps: int = 200000,
                      m_slack: float = 1e-3, where: str = "") -> SegmentResult:
    """Integrate one drive segment of sign ``d`` over tau in [0, length]; dense output at ``t_out``.

    ``t_out`` is sorted, within [0, length].  Returns the end state and the states at ``t_out``.
    ``m_slack``: |m| may exceed 1 by rounding-level amounts, which are clipped; beyond 1 + m_slack the
    step is rejected.
    """
    n = sys.n
    nn = 2 * n + 1
    y = np.array(y0, dtype=float)
    out = np.empty((t_out.size, nn))
    j_out = int(np.searchsorted(t_out, 0.0, side="right"))
    out[:j_out] = y
    if length <= 0.0:
        out[j_out:] = y
        return SegmentResult(y, out, 0, 0, h0)

    K = np.empty((6, nn))
    f0 = np.empty(nn)
    f = np.empty(nn)
    rhs = np.empty(nn)
    yst = np.empty(nn)
    V = np.empty(2 * n)
    Dd = np.empty(2 * n)
    t = 0.0
    hmin = 1e-13 * length
    if h0 is None or not h0 > 0:
        # the start is elastic loading at d s_in/dtau = K: a first step of a few percent of the yield strain
        h0 = min(length, 0.05 / max(sys.K, 1.0))
    h = min(h0, length)
    n_steps = n_rej = 0
    hacc = erracc = None
    reject = False
    A_rows = [A[i, :i] for i in range(5)]
    m_lim = 1.0 + m_slack
    km_sl = slice(1 + n, None)
    while True:
        if n_steps >= max_steps:
            raise SolverError(f"{where}: more than {max_steps} steps at tau={t:.6g} of {length:.6g}; "
                              f"the case is too stiff for rtol={rtol:g} (try a looser rtol)")
        _, (Jes, Jem, Jms, Jmm, Jss, Jsm), dm = sys.rhs_and_jac(y, d, f0)
        if not math.isfinite(f0.sum()):
            raise SolverError(f"{where}: non-finite right-hand side at tau={t:.6g}")
        # Resolve locally unstable m modes (m exponentially close to the wrong fixed point at s > 1):
        # an L-stable method would otherwise damp their physical growth away, below the error control.
        unst = (Jmm > 0.0) & (dm != 0.0)
        if unst.any():
            h = min(h, 0.5 / Jmm[unst].max())
        # nodes within 1e-3 of |m| = 1 (but not on it) may sit near the unstable fixed point: watch them
        dm_watch = (np.abs(dm) < 1e-3) & (dm != 0.0)
        unst_watch = bool(dm_watch.any())
        h_force = None
        last = False
        if t + h >= length * (1.0 - 1e-13):
            h = length - t
            last = True
        while True:
            fac = 1.0 / (h * GAMMA)
            ifac = h * GAMMA
            den_m = fac - Jmm
            err = np.inf
            m_over = False
            if np.abs(den_m).min() > 1e-12 * fac:
                dmi = 1.0 / den_m
                q = Jsm * dmi
                den = fac - Jss - q.dot(Jms)
                if abs(den) > 1e-12 * fac:
                    # factors of the O(N) solve (see _solve)
                    u = Jms * dmi
                    W = Jem * (ifac * dmi)
                    V[:n] = (Jem * u + Jes) * ifac
                    V[n:] = u
                    iden = 1.0 / den
                    Dd[:n] = ifac
                    Dd[n:] = dmi
                    lin = (q, iden, V, Dd, W)
                    Cch = Cc / h
                    _solve(lin, f0, K[0], n)
                    for i in range(1, 6):
                        if i < 5:
                            np.dot(A_rows[i], K[:i], out=yst)
                            yst += y
                        else:
                            yst += K[4]
                        sys.rhs(yst, d, f)
                        np.dot(Cch[i, :i], K[:i], out=rhs)
                        rhs += f
                        _solve(lin, rhs, K[i], n)
                    ynew = yst + K[5]
                    sk = np.maximum(np.abs(y), np.abs(ynew))
                    sk *= rtol
                    sk += atol
                    err = float((np.abs(K[5]) / sk).max())
                    if not math.isfinite(err):
                        err = np.inf
                    else:
                        mabs = np.abs(ynew[km_sl])
                        m_over = mabs.max() > 1.0
                        if m_over:
                            if mabs.max() > m_lim:
                                err = max(err, 10.0)
                            else:
                                # |m| <= 1 is invariant.  An overshoot is clipped (rounding level) unless it
                                # jumped a node from inside onto the unstable side (|s| > 1, m of the sign of
                                # s): clipping would pin it at the fixed point |m| = 1 for ever.
                                s_new = ynew[0] * sys.g
                                bad = (mabs > 1.0) & (np.abs(y[km_sl]) < 1.0) & (np.abs(s_new) > 1.0) \
                                    & (ynew[km_sl] * s_new > 0)
                                if bad.any():
                                    err = max(err, 10.0)
                        if err <= 1.0 and unst_watch:
                            # the growth rate of near-fixed-point m modes at the step's end must have been
                            # resolved too (it can jump when s crosses 1 within the step)
                            h_lim = _unstable_step_limit(sys, yst, dm_watch)
                            if h > h_lim:
                                err = 10.0
                                h_force = h_lim
            n_steps += 1
            if not math.isfinite(err):
                fac_h = 4.0
            else:
                fac_h = max(1 / 6, min(5.0, err ** 0.25 / 0.9))
            hnew = h / fac_h
            if err <= 1.0:
                break
            if h_force is not None:
                hnew = min(hnew, h_force)
                h_force = None
            n_rej += 1
            reject = True
            last = False
            h = hnew
            if h < hmin:
                raise SolverError(f"{where}: step size {h:.3g} too small at tau={t:.6g} (error {err:.3g}); "
                                  f"the case cannot be solved at rtol={rtol:g}")
            if n_steps >= max_steps:
                raise SolverError(f"{where}: more than {max_steps} steps at tau={t:.6g}")
        # accepted: predictive (Gustafsson) step size controller
        if hacc is not None:
            facgus = (hacc / h) * (err * err / erracc) ** 0.25 / 0.9
            fac_h = max(fac_h, max(1 / 6, min(5.0, facgus)))
            hnew = h / fac_h
        hacc = h
        erracc = max(1e-2, err)
        # clip rounding-level excursions of m beyond +-1 (|m| <= 1 is invariant for the exact flow)
        if m_over:
            mnew = ynew[km_sl]
            np.minimum(mnew, 1.0, out=mnew)
            np.maximum(mnew, -1.0, out=mnew)
        t_new = length if last else t + h
        j_end = t_out.size if last else int(np.searchsorted(t_out, t_new, side="right"))
        if j_end > j_out:
            th = ((t_out[j_out:j_end] - t) / h)[:, None]
            c23 = D @ K[:5]
            out[j_out:j_end] = (1 - th) * y + th * (ynew + (1 - th) * (c23[0] + th * c23[1]))
            j_out = j_end
        y = ynew
        t = t_new
        if last:
            break
        if reject:
            hnew = min(hnew, h)
        reject = False
        h = hnew
    mo = out[:, km_sl]
    np.minimum(mo, 1.0, out=mo)
    np.maximum(mo, -1.0, out=mo)
    return SegmentResult(y, out, n_steps, n_rej, h)
