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


class SegmentResult:
    __slots__ = ("y", "out", "n_steps", "n_rejected", "h_last")

    def __init__(self, y, out, n_steps, n_rejected, h_last):
        self.y, self.out, self.n_steps, self.n_rejected, self.h_last = y, out, n_steps, n_rejected, h_last


def integrate_segment(sys: CouetteSystem, y0: np.ndarray, d: float, length: float, t_out: np.ndarray,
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
    f = np.empty(nn)
    f0 = np.empty(nn)
    rhs = np.empty(nn)
    yst = np.empty(nn)
    t = 0.0
    uround = 2.2e-16
    hmin = 1e-13 * length
    if h0 is None or not h0 > 0:
        h0 = min(length, 1e-3 / max(sys.K, 1.0))
    h = min(h0, length)
    n_steps = n_rej = 0
    first = True
    hacc = erracc = None
    reject = False
    while True:
        if n_steps >= max_steps:
            raise SolverError(f"{where}: more than {max_steps} steps at tau={t:.6g} of {length:.6g}; "
                              f"the case is too stiff for rtol={rtol:g} (try a looser rtol)")
        _, (Jes, Jem, Jms, Jmm, Jss, Jsm), dm = sys.rhs_and_jac(y, d, f0)
        if not np.all(np.isfinite(f0)):
            raise SolverError(f"{where}: non-finite right-hand side at tau={t:.6g}")
        # Resolve locally unstable m modes (m exponentially close to the wrong fixed point at s > 1):
        # an L-stable method would otherwise damp their physical growth away, below the error control.
        unst = (Jmm > 0.0) & (dm != 0.0)
        if unst.any():
            h = min(h, 0.5 / Jmm[unst].max())
        last = False
        if t + h >= length * (1.0 - 1e-13):
            h = length - t
            last = True
        while True:
            fac = 1.0 / (h * GAMMA)
            den_m = fac - Jmm
            ok = np.all(np.abs(den_m) > 1e-12 * fac)
            if ok:
                dmi = 1.0 / den_m
                q = Jsm * dmi
                den = fac - Jss - q.dot(Jms)
                ok = abs(den) > 1e-12 * fac
            if ok:
                inv_fac = 1.0 / fac

                def solve(r, k):
                    ks = (r[0] + q.dot(r[1 + n:])) / den
                    km = k[1 + n:]
                    np.multiply(r[1 + n:] + Jms * ks, dmi, out=km)
                    k[0] = ks
                    np.multiply(r[1:1 + n] + Jem * km + Jes * ks, inv_fac, out=k[1:1 + n])

                ih = 1.0 / h
                solve(f0, K[0])
                for i in range(1, 6):
                    if i < 5:
                        np.dot(A[i, :i], K[:i], out=yst)
                        yst += y
                    else:
                        yst += K[4]
                    sys.rhs(yst, d, f)
                    np.dot(Cc[i, :i], K[:i], out=rhs)
                    rhs *= ih
                    rhs += f
                    solve(rhs, K[i])
                ynew = yst + K[5]
                finite = np.all(np.isfinite(ynew))
                if finite:
                    sk = atol + rtol * np.maximum(np.abs(y), np.abs(ynew))
                    err = float(np.max(np.abs(K[5]) / sk))
                    mnew = ynew[1 + n:]
                    over = np.max(np.abs(mnew)) - 1.0
                    if over > m_slack:
                        err = max(err, 10.0)
                else:
                    err = np.inf
            else:
                err = np.inf
                finite = False
            n_steps += 1
            if not finite:
                fac_h = 0.25
            else:
                fac_h = max(1 / 6, min(5.0, err ** 0.25 / 0.9))
            hnew = h / fac_h
            if err <= 1.0:
                break
            # rejected
            n_rej += 1
            reject = True
            last = False
            h = hnew
            if h < hmin:
                raise SolverError(f"{where}: step size {h:.3g} too small at tau={t:.6g} (error {err:.3g}); "
                                  f"the case cannot be solved at rtol={rtol:g}")
            if n_steps >= max_steps:
                raise SolverError(f"{where}: more than {max_steps} steps at tau={t:.6g}")
        # accepted
        if not first and hacc is not None:
            facgus = (hacc / h) * (err * err / erracc) ** 0.25 / 0.9
            facgus = max(1 / 6, min(5.0, facgus))
            fac_h = max(fac_h, facgus)
            hnew = h / fac_h
        hacc = h
        erracc = max(1e-2, err)
        first = False
        # clip rounding-level excursions of m beyond +-1 (|m| <= 1 is invariant for the exact flow)
        mnew = ynew[1 + n:]
        np.clip(mnew, -1.0, 1.0, out=mnew)
        t_new = length if last else t + h
        # dense output for the requested points in (t, t_new]
        j_end = int(np.searchsorted(t_out, t_new, side="right")) if not last else t_out.size
        if j_end > j_out:
            th = (t_out[j_out:j_end] - t) / h
            th = np.clip(th, 0.0, 1.0)[:, None]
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
    # m at the outputs: same clipping as the state
    np.clip(out[:, 1 + n:], -1.0, 1.0, out=out[:, 1 + n:])
    return SegmentResult(y, out, n_steps, n_rej, h)
