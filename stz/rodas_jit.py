"""The STZ integrator: RODAS4 on the Couette equations (eqs. 12, 15-20), compiled with numba.

The equations, in the drive variable tau = accumulated |Theta| (rad), with d = sign(dTheta/dt) constant
within a protocol segment (so the drive sign of eq. 19 cancels against dTheta/dtau = d):

    d eps_i / dtau = gamma lam C(s_i) [sign(s_i) - m_i]                      (eq. 19)
    d m_i   / dtau = (d eps_i/dtau) / lam * (1 - s_i m_i)                      (eq. 20)
    d s_in  / dtau = K [d - 2 int (d eps/dtau) / r dr]                         (eq. 16, differentiated)
    s_i = s_in g(r_i)                                                          (eq. 15 and its generalisations)

State y = [s_in, eps_0..eps_{N-1}, m_0..m_{N-1}] on the nodes of a Simpson grid (``stz.grid``); K and g come
from ``stz.steady``.  s_in is carried as a state (rather than formed as K [Theta - 2 int eps/r], a difference
of two large numbers in steady flow) so that its error is controlled directly; eq. 16 is a linear invariant
of the system, which Rosenbrock methods preserve exactly.  The Jacobian is an arrowhead (no equation depends
on eps; each m_i-row on m_i and s_in only; the s_in-row on every m_j), so a linear solve with
I/(h gamma) - J is O(N) by block elimination of the s_in unknown.

RODAS4 (L-stable, stiffly accurate Rosenbrock method of order 4(3) with order-3 dense output): coefficients
of Hairer & Wanner, Solving ODEs II (2nd ed., 1996), sec. IV.7 (the default of their code RODAS), in the
transformed-variable form (A = a gamma^-1, C = diag(1/gamma) - Gamma^-1); error in the max norm over all
components (the single s_in component is never averaged away); predictive step control of Gustafsson.
One call of ``solve_kernel`` integrates every segment of a protocol.  The step is built from small
kernels: ``_factor`` (the O(N) solve's factors), ``_stages`` (the six stages and the error estimate),
``_m_rule`` (the |m| <= 1 rules), ``_step_factor`` / ``_gustafsson`` (the step controller) and
``_dense_output``; ``_segment`` is their loop.

P(a, x), the regularized lower incomplete gamma function of eq. 12, is scipy's own C implementation
(``scipy.special.cython_special.gammainc``, bit-identical to ``scipy.special.gammainc``), reached through
its Cython C-API address, registered with LLVM under a symbol name and declared to numba as an external
function.  The name is resolved when the kernels are linked in each process, also when they are loaded
from numba's on-disk cache (``cache=True``), so no process-specific address is baked into cached code.
Most calls go to a table of its values instead (see "P(a, x) for the fixed a" below).

Kernels report failures as status codes; ``stz.solver`` turns them into ``SolverError`` messages.
"""
from __future__ import annotations

import math

import numpy as np
import llvmlite.binding as llvm
from numba import njit, types
from numba.extending import get_cython_function_address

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

_gammainc_addr = get_cython_function_address("scipy.special.cython_special", "gammainc")
# P(a, x) for the kernels: scipy's C function bound by symbol name, resolved in each process when the kernels
# are linked (also when they come from numba's on-disk cache), so no address is baked into cached code
llvm.add_symbol("stz_scipy_gammainc", _gammainc_addr)
_gammainc = types.ExternalFunction("stz_scipy_gammainc", types.float64(types.float64, types.float64))

# status codes of integrate_protocol
OK = 0
MAX_STEPS = 1          # more than max_steps steps (at the start of a step)
NONFINITE_RHS = 2      # non-finite right-hand side at an accepted state
STEP_TOO_SMALL = 3     # step size below 1e-13 of the segment length after a rejection
MAX_STEPS_REJECT = 4   # max_steps reached while rejecting
# a replayed step (another grid's step sequence, stz.autogrid's ladder) is kept up to this error: the step
# sequence is then the same on every rung, so that rung differences carry no step-control noise
REPLAY_ACCEPT = 9.0   # (below the 10 by which _m_rule rejects)

# rate constants, packed in a float64 array (kept in this order by rate_constants())
_RC_INF, _RC_ZETA, _RC_A1, _RC_C1, _RC_LCA, _RC_CSL, _RC_KAPPA = range(7)


def rate_constants(rate) -> np.ndarray:
    """[inf, zeta, a1 = zeta+1, c1 = 1+1/zeta, lconst_A, c/(1+c), kappa] of a ``stz.rate.RateTable``.

    kappa = D/A: D = x^a1 e^-x / Gamma(a1+1) (x = zeta |s|) over A, the first term of eq. 12 in the
    table's form (D = B zeta/(zeta+1), A = B e^delta for the paper's form, A = B for the exact one)."""
    if rate.inf:
        return np.array([1.0, np.inf, 0.0, 0.0, 0.0, 0.0, 0.0])
    csl = rate.c / (1.0 + rate.c) if rate.c else 0.0
    kappa = math.exp(rate.lconst_A - rate.lconst - math.log1p(1.0 / rate.zeta))
    return np.array([0.0, rate.zeta, rate.a1, rate.c1, rate.lconst_A, csl, kappa])

# --- P(a, x) for the fixed a = zeta + 1 of a solve: piecewise Chebyshev interpolation of scipy's values ------
# One solve calls P ~1e5 times at 170 ns each (87 % of the run time at rtol 1e-6).  The s = x/zeta axis
# [0, S_MAX] is cut into pieces of width 1/ceil(2 sqrt(zeta)) (the width of C's knee), s = 1 being a cut.
# A piece is built on first use from DEG+1 values of P at its Chebyshev points (Kummer's series where it is
# short, else scipy's P: ``_build_piece``) and kept for later solves with the same zeta.  Below s = 1,
# where C = A + (s - 1 - 1/zeta) P cancels, the smooth Kummer factor
# M = P / D with D = x^a e^-x / Gamma(a+1) is interpolated (D is A times a constant, already formed for
# the first term of eq. 12); above s = 1, P itself.  Degree 10 on pieces of width 1/ceil(2 sqrt(zeta)):
# within 3e-13 of scipy's P wherever P > 1e-30 (scipy's own error there, against mpmath, is up to 1e-13),
# tested for zeta = 1..1e4.  In the kernels D is formed from the first term A of the same evaluation, so
# that the rounding of A's exponent (~zeta eps) scales A and P alike and C = A + (s - 1 - 1/zeta) P is not
# hurt by the cancellation below yield.  Pieces whose D underflows, and s > S_MAX, call scipy directly.
DEG = 10   # _cheb is written out for this degree
S_MAX = 10.0
_FL_EMPTY, _FL_M, _FL_DIRECT, _FL_P = 0, 1, 2, 3


def p_table(zeta: float):
    """(coef, flag, n_unit) of an empty P table for zeta (pieces of width 1/n_unit; filled lazily by the kernels)."""
    n_unit = max(16, int(math.ceil(2.0 * math.sqrt(zeta))))
    n_piece = int(S_MAX * n_unit)
    return np.zeros((n_piece, DEG + 1)), np.zeros(n_piece, dtype=np.int8), float(n_unit)


def cheb_matrix() -> np.ndarray:
    """(DEG+2, DEG+1): rows k <= DEG T[k, j] = (2 - [k == 0]) / (DEG+1) cos(pi k (j + 1/2) / (DEG+1)), values at
    nodes -> coefficients; row DEG+1 the nodes cos(pi (j + 1/2) / (DEG+1)) on [-1, 1] (``_build_piece``)."""
    k = np.arange(DEG + 1)[:, None]
    j = np.arange(DEG + 1)[None, :]
    T = 2.0 / (DEG + 1) * np.cos(np.pi * k * (j + 0.5) / (DEG + 1))
    T[0] *= 0.5
    nodes = [math.cos(math.pi * (i + 0.5) / (DEG + 1)) for i in range(DEG + 1)]   # (as _build_piece formed them)
    return np.vstack([T, nodes])


@njit(cache=True, error_model="numpy")
def _build_piece(ip, coef, flag, n_unit, tcheb, z, a1, lca, kappa):
    """Fill table piece ip (see above) and return its flag.  M (below yield) or P = D M (above) from the
    series of ``_kummer_m`` where it is short (zeta up to ~150 near yield), else scipy's P at each node
    (P = 1 at every node once it is 1 at the piece's lower end)."""
    nd = tcheb.shape[1]
    lo = ip / n_unit
    below = ip < n_unit
    series = _kummer_terms(z * (ip + 1) / n_unit, a1) <= KUMMER_MAX_TERMS
    p_one = False
    if not series and not below:
        p_one = _gammainc(a1, z * lo) == 1.0   # P rises with x: 1 on the whole piece
    wk = np.empty((3, nd))   # (one allocation: a tenth of a piece's cost each)
    fvals = wk[0]
    xs = wk[1]
    ds = wk[2]
    m_only = below and series   # M from the series: D only to see whether it underflows (below)
    for j in range(nd):
        sj = lo + 0.5 * (tcheb[nd, j] + 1.0) / n_unit
        xs[j] = z * sj
        if m_only and j < nd - 1:
            continue
        if below or series:
            # ln s + (1 - s), not (ln s - s) + 1: no rounding of O(1) terms that zeta would amplify
            ls = math.log(sj)
            ds[j] = math.exp(z * (ls + (1.0 - sj)) + ls - lca) * kappa
        if not series:
            fvals[j] = 1.0 if p_one else _gammainc(a1, xs[j])
        # (series: P >= D, as M >= 1; D rises with s below yield, d ln D / ds = a1 / s - zeta > 0, so with
        # m_only it is checked at the lowest node, the last)
        if below and not (ds[j] > 1e-290 and (series or fvals[j] > 1e-290)):
            flag[ip] = _FL_DIRECT
            return _FL_DIRECT
        if below and not series:
            fvals[j] /= ds[j]
    if series:
        _kummer_m(xs, a1, fvals)
        if not below:
            for j in range(nd):
                fvals[j] = min(1.0, fvals[j] * ds[j])
    for k in range(nd):
        acc = 0.0
        for j in range(nd):
            acc += tcheb[k, j] * fvals[j]
        coef[ip, k] = acc
    flag[ip] = _FL_M if below else _FL_P
    return flag[ip]


# a piece's series is summed while it has at most this many terms (11 nodes x 150 terms cost about as much
# as scipy's P at the 11 nodes)
KUMMER_MAX_TERMS = 150.0


@njit(cache=True, error_model="numpy")
def _kummer_terms(x, a1):
    """About how many terms ``_kummer_m`` sums at x to 1e-17: its terms x^k / (a1+1)_k fall below
    exp(-39.2) once k (k + 1) / (2 (a1 + k)) >= 39.2 for x <= a1 (and (x/(a1+1))^k <= e^-39.2), and past
    k = x - a1 likewise with x for a1 above it."""
    if x <= a1:
        geo = 39.2 / math.log((a1 + 1.0) / x) if x > 0.0 else 0.0
        return min(geo, 39.2 + math.sqrt(39.2 * 39.2 + 78.4 * a1))
    return (x - a1) + 39.2 + math.sqrt(39.2 * 39.2 + 78.4 * x)


@njit(cache=True, error_model="numpy")
def _kummer_m(xs, a1, out):
    """out[j] = M(x_j) = P(a1, x) / D(x) = sum_k x^k / ((a1+1) ... (a1+k)) (Kummer's 1F1(1; a1+1; x)), a
    series of positive terms, so its rounding stays at a few eps.  All nodes of a piece in one
    loop over k (independent chains, no division per node): for zeta = 100 near yield a third of the cost
    of scipy's P at the 11 nodes (a fit rebuilds the table for each new zeta)."""
    nd = xs.size
    term = np.ones(nd)
    acc = np.ones(nd)    # (local arrays: the compiler keeps them apart from xs and out)
    x = xs.copy()
    jm = np.argmax(xs)
    xmax = xs[jm]
    k = 1.0
    while True:
        for _ in range(4):
            inv = 1.0 / (a1 + k)
            for j in range(nd):
                term[j] = term[j] * x[j] * inv
                acc[j] = acc[j] + term[j]
            k += 1.0
        # past its largest term the rest of the slowest series (largest x) is below term r / (1 - r),
        # r = xmax / (a1 + k)
        if a1 + k > xmax and term[jm] * xmax < 1e-17 * acc[jm] * (a1 + k - xmax) or k > 1e6:
            break
    out[:] = acc


@njit(cache=True, error_model="numpy", inline="always")
def _cheb(coef, ip, t):
    """sum_k coef[ip, k] T_k(t) for DEG = 10: Clenshaw, split into two independent chains in u = T_2(t) =
    2t^2 - 1 (half the latency): sum c_2k T_2k(t) = sum c_2k T_k(u); sum c_2k+1 T_2k+1(t) = t sum c_2k+1 V_k(u),
    with V_0 = 1, V_1 = 2u - 1 and the same recurrence V_k+1 = 2u V_k - V_k-1.

    Straight-line code on purpose: inlined, a helper with branches or a loop keeps numba's reference counts
    of its array argument (an atomic increment and decrement per node and call, which took 3/4 of the old
    helper's time); the caller does the table look-up (see _rhs)."""
    u = 2.0 * t * t - 1.0
    tu = 2.0 * u
    e2 = coef[ip, 10]
    e1 = coef[ip, 8] + tu * e2
    e2, e1 = e1, coef[ip, 6] + tu * e1 - e2
    e2, e1 = e1, coef[ip, 4] + tu * e1 - e2
    e2, e1 = e1, coef[ip, 2] + tu * e1 - e2
    o2 = coef[ip, 9]
    o1 = coef[ip, 7] + tu * o2
    o2, o1 = o1, coef[ip, 5] + tu * o1 - o2
    o2, o1 = o1, coef[ip, 3] + tu * o1 - o2
    return (coef[ip, 0] + u * e1 - e2) + t * (coef[ip, 1] + (tu - 1.0) * o1 - o2)


@njit(cache=True, error_model="numpy", inline="always")
def _piece(a, n_unit, n_piece):
    """Index of the table piece of a = |s| (-1 beyond the table, or NaN in a rejected trial stage)."""
    xa = a * n_unit
    return int(xa) if xa < n_piece else -1


@njit(cache=True, error_model="numpy")
def _P(a, D, coef, flag, n_unit, tcheb, z, a1, lca, kappa):
    """P(zeta+1, zeta a) for a = |s| > 0 through the table; D = A(a) kappa (see above) when a < 1.  The node
    loops of _rhs and _rhs_jac repeat these lines in their own body (see _cheb); this one is for p_values."""
    ip = _piece(a, n_unit, flag.size)
    fl = flag[ip] if ip >= 0 else _FL_DIRECT
    if fl == _FL_EMPTY:
        fl = _build_piece(ip, coef, flag, n_unit, tcheb, z, a1, lca, kappa)
    if fl == _FL_DIRECT:
        return _gammainc(a1, z * a)
    return _cheb(coef, ip, 2.0 * (a * n_unit - ip) - 1.0) * (D if fl == _FL_M else 1.0)


@njit(cache=True, error_model="numpy")
def _rhs(y, d, n, g, lng, wr2K, gnl, K, gl, inv_lam, rc, out, glC, coef, flag, n_unit, tcheb):
    """f(y) into out, gamma lam C(s_i) into glC (eqs. 12, 15, 16, 19, 20)."""
    s_in = y[0]
    if s_in == 0.0:
        # no stress: C(0) = 0, no plastic flow
        for i in range(n):
            out[1 + i] = 0.0
            out[1 + n + i] = 0.0
            glC[i] = 0.0
        out[0] = K * d
        return
    sg = 1.0 if s_in > 0 else -1.0
    S = abs(s_in)
    acc = 0.0
    if rc[_RC_INF] != 0.0:
        for i in range(n):
            v = gl * max(S * g[i] - 1.0, 0.0)
            glC[i] = v
    else:
        z = rc[_RC_ZETA]
        a1 = rc[_RC_A1]
        lS = (z + 1.0) * math.log(S)
        glc1 = gl * rc[_RC_C1]
        n_piece = flag.size   # 0: no table, scipy's P at every node
        lca = rc[_RC_LCA]
        kappa = rc[_RC_KAPPA]
        kap_gl = kappa / gl
        for i in range(n):
            x = g[i] * (z * S)
            e = math.exp((lng[i] - x) + lS)
            # far below yield exp underflows to 0 and the (negative) P term is clipped: skip P
            if e == 0.0 and S * g[i] < rc[_RC_C1]:
                glC[i] = 0.0
                continue
            # the table look-up of _P, in this loop's own body (see _cheb)
            a = S * g[i]
            ip = _piece(a, n_unit, n_piece)
            fl = flag[ip] if ip >= 0 else _FL_DIRECT
            if fl == _FL_EMPTY:
                fl = _build_piece(ip, coef, flag, n_unit, tcheb, z, a1, lca, kappa)
            if fl == _FL_DIRECT:
                P = _gammainc(a1, x)
            else:
                P = _cheb(coef, ip, 2.0 * (a * n_unit - ip) - 1.0)
                if fl == _FL_M:
                    P *= e * kap_gl
            v = e + P * (g[i] * (gl * S) - glc1)
            glC[i] = v if v > 0.0 else 0.0
    for i in range(n):
        m = y[1 + n + i]
        fe = (sg - m) * glC[i]
        out[1 + i] = fe
        out[1 + n + i] = (gnl[i] * s_in * m + inv_lam) * fe
        acc += wr2K[i] * fe
    out[0] = K * d - acc


@njit(cache=True, error_model="numpy")
def _rhs_jac(y, d, n, g, wr2K, K, gl, gamma_, rc, out, Jes, Jem, Jms, Jmm, Jsm, dm, coef, flag, n_unit,
             tcheb):
    """f(y) into out and the arrowhead Jacobian blocks; returns Jss."""
    s_in = y[0]
    sg = 1.0 if s_in > 0 else (-1.0 if s_in < 0 else 0.0)
    S = abs(s_in)
    inf = rc[_RC_INF] != 0.0
    z = rc[_RC_ZETA]
    a1 = rc[_RC_A1]
    c1 = rc[_RC_C1]
    lca = rc[_RC_LCA]
    csl = rc[_RC_CSL]
    kappa = rc[_RC_KAPPA]
    n_piece = flag.size
    acc_f = 0.0
    acc_j = 0.0
    for i in range(n):
        m = y[1 + n + i]
        gi = g[i]
        s = s_in * gi
        dmi = sg - m
        dm[i] = dmi
        if s_in == 0.0:
            Cv = 0.0
            Cp = 0.0
        elif inf:
            a = S * gi
            Cv = max(a - 1.0, 0.0)
            Cp = 1.0 if a > 1.0 else 0.0
        else:
            a = S * gi
            la = math.log(a)
            Av = math.exp(z * (la - a + 1.0) + la - lca)
            if Av == 0.0 and a < c1:
                P = 0.0   # far below yield: P < 1e3 A underflows too (and C is clipped to 0)
            else:
                # the table look-up of _P, in this loop's own body (see _cheb)
                ip = _piece(a, n_unit, n_piece)
                fl = flag[ip] if ip >= 0 else _FL_DIRECT
                if fl == _FL_EMPTY:
                    fl = _build_piece(ip, coef, flag, n_unit, tcheb, z, a1, lca, kappa)
                if fl == _FL_DIRECT:
                    P = _gammainc(a1, z * a)
                else:
                    P = _cheb(coef, ip, 2.0 * (a * n_unit - ip) - 1.0)
                    if fl == _FL_M:
                        P *= Av * kappa
            Cv = Av + (a - c1) * P
            if Cv < 0.0:
                Cv = 0.0
            if csl != 0.0:
                Cp = P + Av * csl * ((z + 1.0) / a - z)
            else:
                Cp = P
        one_sm = 1.0 - s * m
        gC = gamma_ * Cv
        fe = Cv * dmi * gl
        out[1 + i] = fe
        out[1 + n + i] = gC * dmi * one_sm
        acc_f += wr2K[i] * fe
        CpD = Cp * (sg * dmi) * gi
        jes = gl * CpD
        Jes[i] = jes
        jem = -gl * Cv
        Jem[i] = jem
        Jms[i] = gamma_ * CpD * one_sm - gC * dmi * gi * m
        Jmm[i] = -gC * (one_sm + s * dmi)
        Jsm[i] = -wr2K[i] * jem
        acc_j += wr2K[i] * jes
    out[0] = K * d - acc_f
    return -acc_j


@njit(cache=True, error_model="numpy")
def _lin_solve(r, k, n, q, iden, V, Dd, W):
    """k = (I/(h gamma) - J)^-1 r by block elimination of s_in (the rank-one coupling)."""
    acc = 0.0
    for i in range(n):
        acc += q[i] * r[1 + n + i]
    ks = (r[0] + acc) * iden
    k[0] = ks
    for i in range(n):
        k[1 + i] = Dd[i] * r[1 + i] + W[i] * r[1 + n + i] + V[i] * ks
        k[1 + n + i] = Dd[n + i] * r[1 + n + i] + V[n + i] * ks


@njit(cache=True, error_model="numpy")
def _unstable_mode_limit(n, dm, Jmm):
    """(step limit, watch) before a step: 0.5 / the fastest growing m mode (m exponentially close to the
    wrong fixed point at |s| > 1, which an L-stable method would damp away below the error control; inf if
    none), and whether some node is within 1e-3 of |m| = 1 (then ``_m_rule`` re-checks at the step's end)."""
    jmax = 0.0
    has_unst = False
    watch = False
    for i in range(n):
        if dm[i] != 0.0:
            if Jmm[i] > 0.0:
                if not has_unst or Jmm[i] > jmax:
                    jmax = Jmm[i]
                has_unst = True
            if abs(dm[i]) < 1e-3:
                watch = True
    return (0.5 / jmax if has_unst else np.inf), watch


@njit(cache=True, error_model="numpy")
def _factor(h, n, Jes, Jem, Jms, Jmm, Jss, Jsm, q, V, Dd, W, dmiv):
    """Factors of the O(N) solve with I/(h gamma) - J (block elimination of s_in); returns 1/den, or 0 when
    the matrix is numerically singular (the step is then rejected and halved)."""
    fac = 1.0 / (h * GAMMA)
    ifac = h * GAMMA
    dmin = np.inf
    for i in range(n):
        v = abs(fac - Jmm[i])
        if v < dmin:
            dmin = v
    if not dmin > 1e-12 * fac:
        return 0.0
    qJ = 0.0
    for i in range(n):
        dmi = 1.0 / (fac - Jmm[i])
        dmiv[i] = dmi
        q[i] = Jsm[i] * dmi
        qJ += q[i] * Jms[i]
    den = fac - Jss - qJ
    if not abs(den) > 1e-12 * fac:
        return 0.0
    for i in range(n):
        u = Jms[i] * dmiv[i]
        W[i] = Jem[i] * (ifac * dmiv[i])
        V[i] = (Jem[i] * u + Jes[i]) * ifac
        V[n + i] = u
        Dd[i] = ifac
        Dd[n + i] = dmiv[i]
    return 1.0 / den


@njit(cache=True, error_model="numpy")
def _stages(y, f0, h, d, n, itol, atol, q, iden, V, Dd, W, Kst, yst, f, rhs, ynew, A, Cc,
            g, lng, wr2K, gnl, K, gl, inv_lam, rc, glC, coef, flag, n_unit, tcheb):
    """One RODAS4 trial step of size h from y: the six stages into Kst, the new state into ynew (yst holds
    the last stage's state); returns the embedded error estimate in the max norm (inf if not finite)."""
    nn = 2 * n + 1
    _lin_solve(f0, Kst[0], n, q, iden, V, Dd, W)
    # stage sums with the stage index outside (contiguous, vectorisable loops over the state) and C/h
    # formed once per stage, not per component
    for st in range(1, 6):
        if st < 5:
            a0 = A[st, 0]
            for c in range(nn):
                yst[c] = a0 * Kst[0, c]
            for j in range(1, st):
                aj = A[st, j]
                for c in range(nn):
                    yst[c] += aj * Kst[j, c]
            for c in range(nn):
                yst[c] += y[c]
        else:
            for c in range(nn):
                yst[c] += Kst[4, c]
        _rhs(yst, d, n, g, lng, wr2K, gnl, K, gl, inv_lam, rc, f, glC, coef, flag, n_unit, tcheb)
        c0 = Cc[st, 0] / h
        for c in range(nn):
            rhs[c] = c0 * Kst[0, c]
        for j in range(1, st):
            cj = Cc[st, j] / h
            for c in range(nn):
                rhs[c] += cj * Kst[j, c]
        for c in range(nn):
            rhs[c] += f[c]
        _lin_solve(rhs, Kst[st], n, q, iden, V, Dd, W)
    err = 0.0
    for c in range(nn):
        yn = yst[c] + Kst[5, c]
        ynew[c] = yn
        sk = max(abs(y[c]), abs(yn)) * itol + atol[c]
        e = abs(Kst[5, c]) / sk
        if not (e <= err):   # also catches NaN
            err = e
    return err if math.isfinite(err) else np.inf


@njit(cache=True, error_model="numpy")
def _m_rule(err, h, y, ynew, yst, dm, glC, g, n, lam, m_lim, watch):
    """The |m| <= 1 rule on a trial step: returns (error, m_over, h_force).

    |m| <= 1 is invariant for the exact flow.  An overshoot beyond m_lim, or one that jumped a node from
    inside onto the unstable side (|s| > 1, m of the sign of s; clipping would pin it at the fixed point
    |m| = 1 for ever), rejects the step; a rounding-level one is clipped after acceptance (m_over).  Near
    |m| = 1 (watch) the growth rate of the near-fixed-point modes at the step's end must have been resolved
    too (it can jump when s crosses 1 within the step): otherwise reject and force h below 0.5 / rate.
    """
    mmax = 0.0
    for i in range(n):
        v = abs(ynew[1 + n + i])
        if v > mmax:
            mmax = v
    m_over = mmax > 1.0
    if m_over:
        if mmax > m_lim:
            err = max(err, 10.0)
        else:
            for i in range(n):
                mn = ynew[1 + n + i]
                sn = ynew[0] * g[i]
                if abs(mn) > 1.0 and abs(y[1 + n + i]) < 1.0 and abs(sn) > 1.0 and mn * sn > 0:
                    err = max(err, 10.0)
                    break
    h_force = -1.0
    if err <= 1.0 and watch:
        jm = -np.inf
        for i in range(n):
            if abs(dm[i]) < 1e-3 and dm[i] != 0.0:
                s = yst[0] * g[i]
                m = yst[1 + n + i]
                sgs = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
                v = -(glC[i] / lam) * ((1.0 - s * m) + s * (sgs - m))
                if v > jm:
                    jm = v
        h_lim = 0.5 / jm if jm > 0 else np.inf
        if h > h_lim:
            err = 10.0
            h_force = h_lim
    return err, m_over, h_force


@njit(cache=True, error_model="numpy")
def _step_factor(err):
    """h_new = h / factor from the error of a trial step (order 4: err^(1/4), safety 0.9, within [1/6, 5])."""
    if not math.isfinite(err):
        return 4.0
    return max(1 / 6, min(5.0, err ** 0.25 / 0.9))


@njit(cache=True, error_model="numpy")
def _gustafsson(fac_h, h, err, hacc, erracc):
    """The predictive controller of Gustafsson after an accepted step (previous accepted step hacc, erracc)."""
    if hacc > 0.0:
        facgus = (hacc / h) * (err * err / erracc) ** 0.25 / 0.9
        fac_h = max(fac_h, max(1 / 6, min(5.0, facgus)))
    return fac_h


@njit(cache=True, error_model="numpy")
def _dense_output(t, h, t_new, last, y, ynew, Kst, D, c23, t_out, jo, out, j_out, nn):
    """RODAS4's order-3 dense output at the t_out in (t, t_new] (all remaining ones on the last step):
    y(t + th h) = (1 - th) y0 + th [y1 + (1 - th) (D[0].k + th D[1].k)].  Returns the next output index."""
    n_t = t_out.size
    if jo < n_t and (last or t_out[jo] <= t_new):
        for r in range(2):
            for c in range(nn):
                acc = 0.0
                for j in range(5):
                    acc += D[r, j] * Kst[j, c]
                c23[r, c] = acc
        while jo < n_t and (last or t_out[jo] <= t_new):
            th = (t_out[jo] - t) / h
            for c in range(nn):
                out[j_out + jo, c] = (1 - th) * y[c] + th * (ynew[c] + (1 - th) * (c23[0, c] + th * c23[1, c]))
            jo += 1
    return jo


@njit(cache=True, error_model="numpy")
def _fail(info, status, n_steps, n_rej, t, err, h):
    info[0] = status
    info[1] = n_steps
    info[2] = n_rej
    info[3] = t
    info[4] = err
    info[5] = h


@njit(cache=True, error_model="numpy")
def _segment(y, d, length, t_out, out, j_out, itol, atol, max_steps, m_slack,
             n, g, lng, wr2K, gnl, K, gl, gamma_, inv_lam, lam, rc, A, Cc, D, work, info,
             coef, flag, n_unit, tcheb, t_rep, rec):
    """Integrate one drive segment of sign d over tau in [0, length] from state y (updated in place).

    Dense output at t_out (sorted, in [0, length]) into out[j_out + j].
    info <- [status, n_steps, n_rejected, tau at failure, error at failure, step at failure].
    t_rep (sorted step ends in (0, length], size 0: none): replay that step sequence -- each step lands on
    the next t_rep, accepted up to REPLAY_ACCEPT x the tolerance; a step the rules reject is split by the
    step control until it lands.  rec: the accepted step ends are written to it (as many as fit).
    Returns the number of step ends recorded.
    """
    nn = 2 * n + 1
    n_t = t_out.size
    jo = 0
    while jo < n_t and t_out[jo] <= 0.0:
        for c in range(nn):
            out[j_out + jo, c] = y[c]
        jo += 1
    info[0] = OK
    info[1] = 0.0
    info[2] = 0.0
    if length <= 0.0:
        while jo < n_t:
            for c in range(nn):
                out[j_out + jo, c] = y[c]
            jo += 1
        return 0
    Kst = work[0:6]
    f0 = work[6]
    f = work[7]
    rhs = work[8]
    yst = work[9]
    ynew = work[10]
    V = work[11, :2 * n]
    Dd = work[12, :2 * n]
    Jes = work[13, :n]
    Jem = work[14, :n]
    Jms = work[15, :n]
    Jmm = work[16, :n]
    Jsm = work[17, :n]
    dm = work[18, :n]
    q = work[19, :n]
    W = work[20, :n]
    dmiv = work[21, :n]
    glC = work[22, :n]
    c23 = work[23:25]

    t = 0.0
    hmin = 1e-13 * length
    h = min(length, 0.05 / max(K, 1.0))
    n_steps = 0
    n_rej = 0
    hacc = -1.0
    erracc = 1.0
    reject = False
    m_lim = 1.0 + m_slack
    replay = t_rep.size > 0
    accept = REPLAY_ACCEPT if replay else 1.0
    kr = 0            # next replayed step end
    split = False     # the replayed step is being split
    n_rec = 0
    while True:
        if n_steps >= max_steps:
            _fail(info, MAX_STEPS, n_steps, n_rej, t, 0.0, h)
            return n_rec
        Jss = _rhs_jac(y, d, n, g, wr2K, K, gl, gamma_, rc, f0, Jes, Jem, Jms, Jmm, Jsm, dm,
                       coef, flag, n_unit, tcheb)
        fs = 0.0
        for c in range(nn):
            fs += f0[c]
        if not math.isfinite(fs):
            _fail(info, NONFINITE_RHS, n_steps, n_rej, t, 0.0, h)
            return n_rec
        stop = length
        if replay:
            stop = t_rep[kr] if kr < t_rep.size else length
            h = min(h, stop - t) if split else stop - t
        h_unst, watch = _unstable_mode_limit(n, dm, Jmm)
        h = min(h, h_unst)
        last = False
        land = False
        if t + h >= length * (1.0 - 1e-13):
            h = length - t
            last = True
            land = True
        elif replay and t + h >= stop - 1e-13 * length:
            h = stop - t
            land = True
        while True:
            err = np.inf
            m_over = False
            h_force = -1.0
            iden = _factor(h, n, Jes, Jem, Jms, Jmm, Jss, Jsm, q, V, Dd, W, dmiv)
            if iden != 0.0:
                err = _stages(y, f0, h, d, n, itol, atol, q, iden, V, Dd, W, Kst, yst, f, rhs, ynew, A, Cc,
                              g, lng, wr2K, gnl, K, gl, inv_lam, rc, glC, coef, flag, n_unit, tcheb)
                if math.isfinite(err):
                    err, m_over, h_force = _m_rule(err, h, y, ynew, yst, dm, glC, g, n, lam, m_lim, watch)
            n_steps += 1
            fac_h = _step_factor(err)
            hnew = h / fac_h
            if err <= accept:
                break
            if h_force >= 0.0:
                hnew = min(hnew, h_force)
            n_rej += 1
            reject = True
            last = False
            land = False
            h = hnew
            if h < hmin:
                _fail(info, STEP_TOO_SMALL, n_steps, n_rej, t, err, h)
                return n_rec
            if n_steps >= max_steps:
                _fail(info, MAX_STEPS_REJECT, n_steps, n_rej, t, err, h)
                return n_rec
        hnew = h / _gustafsson(fac_h, h, err, hacc, erracc)
        hacc = h
        erracc = max(1e-2, err)
        if m_over:
            # clip rounding-level excursions of m beyond +-1 (|m| <= 1 is invariant for the exact flow)
            for i in range(n):
                v = ynew[1 + n + i]
                ynew[1 + n + i] = min(max(v, -1.0), 1.0)
        t_new = length if last else (stop if land else t + h)
        jo = _dense_output(t, h, t_new, last, y, ynew, Kst, D, c23, t_out, jo, out, j_out, nn)
        for c in range(nn):
            y[c] = ynew[c]
        t = t_new
        if n_rec < rec.size:
            rec[n_rec] = t_new
            n_rec += 1
        if replay:
            split = not land
            if land:
                kr += 1
        if last:
            break
        if reject:
            hnew = min(hnew, h)
        reject = False
        h = hnew
    info[1] = n_steps
    info[2] = n_rej
    return n_rec


# scal layout of solve_kernel (kept in this order by stz.solver)
(SC_ITOL, SC_K, SC_GAMMA, SC_LAM, SC_MU, SC_MSLACK, SC_MAXSTEPS, SC_NUNIT, SC_M0) = range(9)


@njit(cache=True, error_model="numpy")
def solve_kernel(y0, seg, tau, nodes, scal, rc, coef, flag, tcheb, outsel, tail, outr, A, Cc, D, rep, n_rec):
    """One whole solve in one call (the dispatcher's per-argument cost is ~1 us: few, packed arguments).

    y0: initial state, or size 0 for no stress and strain and m = scal[SC_M0] at every node (the common
    case, filled here: numpy's per-call cost is a tenth of a fit-grade solve); seg: signed segment rotations
    (0 for a stop); tau: output points (sorted);
    nodes (3, N): stress shape g = s/s_in, Simpson weights w, radii r; scal: see SC_*; rc: rate_constants;
    coef, flag: the P table (flag of size 0: scipy's P at every node); outsel (2, n_r): node index and
    break index of each output radius; tail: the grid's Simpson tails; outr (2, n_r): elastic phi per unit
    s_in for mu/s_f = 1 (divided by scal[SC_MU] here), and the output radii; A, Cc, D: RODAS4's
    coefficients (coefficients(); arguments, not globals, so that numba's cache never holds stale constants).
    rep (2, K): a step sequence to replay (``_segment``), [segment index, step end within it] (K = 0: the
    step control's own); n_rec: how many accepted step ends to record, in the same layout.
    Returns (res, info, rec): rec (2, <= n_rec) the recorded step ends;
    res (n_tau, 3 + 5 n_r) = [segment, theta, s_in, eps, m, s, phi, u blocks];
    info = [status, n_steps, n_rejected, failing segment, tau at failure, error at failure, 1 if every state
    is finite, step size at failure].
    """
    n = nodes.shape[1]
    g = nodes[0]
    w = nodes[1]
    r = nodes[2]
    nn = 2 * n + 1
    itol = scal[SC_ITOL]
    K = scal[SC_K]
    gamma_ = scal[SC_GAMMA]
    lam = scal[SC_LAM]
    gl = gamma_ * lam
    inv_lam = 1.0 / lam
    # per-node constants: ln(gamma lam A(S g)) = lng + (zeta+1) ln S - zeta S g (A: first term of eq. 12)
    lng = np.zeros(n)
    wr2K = np.empty(n)
    gnl = np.empty(n)
    z = rc[_RC_ZETA]
    lconst = z - rc[_RC_LCA] + math.log(gl)
    for i in range(n):
        if rc[_RC_INF] == 0.0:
            lng[i] = (z + 1.0) * math.log(g[i]) + lconst
        wr2K[i] = 2.0 * K * w[i] / r[i]
        gnl[i] = -g[i] / lam
    atol = np.empty(nn)
    atol[0] = itol
    ae = itol * (lam + 1.0 / scal[SC_MU])
    for i in range(n):
        atol[1 + i] = ae
        atol[1 + n + i] = itol
    n_seg = seg.size
    lengths = np.empty(n_seg)
    drive = np.empty(n_seg)
    tau_edges = np.zeros(n_seg + 1)
    theta_edges = np.zeros(n_seg + 1)
    for i in range(n_seg):
        lengths[i] = abs(seg[i])
        drive[i] = 1.0 if seg[i] > 0 else (-1.0 if seg[i] < 0 else 0.0)
        tau_edges[i + 1] = tau_edges[i] + lengths[i]
        theta_edges[i + 1] = theta_edges[i] + seg[i]
    max_steps = int(scal[SC_MAXSTEPS])
    m_slack = scal[SC_MSLACK]
    n_unit = scal[SC_NUNIT]

    # -- the protocol: each segment separately; a tau on a boundary belongs to the earlier segment (the
    # state is continuous there).  (Plain loops rather than np.searchsorted / array expressions, and one
    # kernel rather than several: each adds seconds to the one-off compile.)
    n_tau = tau.size
    states = np.empty((n_tau, nn))
    seg_of = np.zeros(n_tau, dtype=np.int64)
    info = np.zeros(8)
    sinfo = np.zeros(6)
    work = np.zeros((25, nn))
    if y0.size == 0:
        y = np.zeros(nn)
        m0 = scal[SC_M0]
        for i in range(n):
            y[1 + n + i] = m0
    else:
        y = y0.copy()
    n_steps = 0
    n_rej = 0
    rec = np.empty((2, n_rec))
    n_done = 0
    k_rep = 0
    for i in range(n_seg):
        lo = tau_edges[i]
        hi = tau_edges[i + 1]
        j0 = 0
        if i > 0:
            while j0 < n_tau and tau[j0] <= lo:
                j0 += 1
        j1 = j0
        while j1 < n_tau and tau[j1] <= hi:
            j1 += 1
        for j in range(j0, j1):
            seg_of[j] = i
        L = lengths[i]
        if L == 0.0:
            for j in range(j0, j1):
                for c in range(nn):
                    states[j, c] = y[c]
            continue
        t_rel = np.empty(j1 - j0)
        for j in range(j0, j1):
            t_rel[j - j0] = tau[j] - lo
        while k_rep < rep.shape[1] and rep[0, k_rep] < i:
            k_rep += 1
        k_end = k_rep
        while k_end < rep.shape[1] and rep[0, k_end] == i:
            k_end += 1
        got = _segment(y, drive[i], L, t_rel, states, j0, itol, atol, max_steps, m_slack,
                       n, g, lng, wr2K, gnl, K, gl, gamma_, inv_lam, lam, rc, A, Cc, D, work, sinfo,
                       coef, flag, n_unit, tcheb, rep[1, k_rep:k_end], rec[1, n_done:])
        for k in range(n_done, n_done + got):
            rec[0, k] = i
        n_done += got
        k_rep = k_end
        n_steps += int(sinfo[1])
        n_rej += int(sinfo[2])
        if sinfo[0] != OK:
            info[0] = sinfo[0]
            info[3] = i
            info[4] = sinfo[3]
            info[5] = sinfo[4]
            info[7] = sinfo[5]
            break
        # clip the dense output's m to [-1, 1] (the order-3 interpolant may overshoot |m| = 1 by rounding)
        for j in range(j0, j1):
            for c in range(1 + n, nn):
                states[j, c] = min(max(states[j, c], -1.0), 1.0)
    info[1] = n_steps
    info[2] = n_rej

    # -- outputs
    n_r = outsel.shape[1]
    res = np.zeros((n_tau, 3 + 5 * n_r))
    if info[0] != OK:
        return res, info, rec[:, :n_done]
    finite = True
    er = np.empty(n)
    # phi at cut b = 2 sum over the Simpson pieces p >= b of int_piece eps/r (+ elastic part): the piece
    # integrals once per tau (their weights are tail[p] - tail[p+1] on the piece's nodes), then suffix sums
    n_b = tail.shape[0]
    bnode = np.empty(n_b, dtype=np.int64)   # first node of the piece that starts at cut b
    bnode[0] = 0
    for b in range(1, n_b):
        i = bnode[b - 1]
        while i < n - 1 and tail[b, i] == 0.0:
            i += 1
        bnode[b] = i
    suffix = np.zeros(n_b)
    el = np.empty(n_r)   # elastic phi per unit s_in
    for k in range(n_r):
        el[k] = outr[0, k] / scal[SC_MU]
    for j in range(n_tau):
        k0 = seg_of[j]
        res[j, 0] = k0
        res[j, 1] = theta_edges[k0] + drive[k0] * (tau[j] - tau_edges[k0])
        sj = states[j, 0]
        res[j, 2] = sj
        for c in range(nn):
            if not math.isfinite(states[j, c]):
                finite = False
        for i in range(n):
            er[i] = states[j, 1 + i] / r[i]
        suffix[n_b - 1] = 0.0
        for b in range(n_b - 2, -1, -1):
            acc = 0.0
            for i in range(bnode[b], bnode[b + 1] + 1):
                acc += (tail[b, i] - tail[b + 1, i]) * er[i]
            suffix[b] = suffix[b + 1] + acc
        for k in range(n_r):
            ii = outsel[0, k]
            ph = 2.0 * suffix[outsel[1, k]] + sj * el[k]
            res[j, 3 + k] = states[j, 1 + ii]              # eps
            res[j, 3 + n_r + k] = states[j, 1 + n + ii]    # m
            res[j, 3 + 2 * n_r + k] = sj * g[ii]           # s
            res[j, 3 + 3 * n_r + k] = ph                   # phi
            res[j, 3 + 4 * n_r + k] = ph * outr[1, k]      # u
    info[6] = 1.0 if finite else 0.0
    return res, info, rec[:, :n_done]


def coefficients():
    """RODAS4's (A, C, D) as contiguous float64 arrays for the kernels."""
    return (np.ascontiguousarray(A, dtype=np.float64), np.ascontiguousarray(Cc, dtype=np.float64),
            np.ascontiguousarray(D, dtype=np.float64))


@njit(cache=True, error_model="numpy")
def p_values(s, coef, flag, n_unit, tcheb, rc):
    """P(zeta+1, zeta |s|) through the table, as the kernels evaluate it (for tests)."""
    z = rc[_RC_ZETA]
    a1 = rc[_RC_A1]
    lca = rc[_RC_LCA]
    kappa = rc[_RC_KAPPA]
    out = np.empty(s.size)
    for i in range(s.size):
        a = abs(s[i])
        la = math.log(a)
        D = math.exp(z * (la + (1.0 - a)) + la - lca) * kappa
        out[i] = _P(a, D, coef, flag, n_unit, tcheb, z, a1, lca, kappa)
    return out


@njit(cache=True)
def input_span(tau, radii):
    """(tau non-decreasing with finite ends, tau[0], tau[-1], min and max of radii (NaN if any is NaN or
    there are none)) for ``stz.solver``'s input checks, in one call: numpy's reductions on these few values
    cost ~10 us each, a sizeable part of a fit-grade solve.  A NaN or inf inside tau makes a step fail."""
    ok = math.isfinite(tau[0]) and math.isfinite(tau[-1])
    for j in range(1, tau.size):
        if not tau[j] - tau[j - 1] >= 0.0:
            ok = False
            break
    r_lo = np.inf
    r_hi = -np.inf
    nan = radii.size == 0
    for r in radii:
        if r != r:
            nan = True
        if r < r_lo:
            r_lo = r
        if r > r_hi:
            r_hi = r
    if nan:
        r_lo = r_hi = np.nan
    return ok, tau[0], tau[-1], r_lo, r_hi
