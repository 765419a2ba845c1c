"""Steady NGF in the Couette cell: the fluidity g(r) as a two-point boundary-value problem, then omega(r).

The fluidity equation (KK12, HK13) in the cell's axisymmetric geometry, with L g = g'' + g'/r:

    xi(mu)^2 L g = g - g_loc(mu, p)          ("linear": the steady form of KK12 and HK13)

is solved as  (A d)^2 L g = F(g)  with F = |mu - mu_s| (g - g_loc), which is the same equation multiplied by
(A d)^2 / xi^2 = |mu - mu_s| and stays regular where xi diverges (mu = mu_s).  The steady state of the
dynamical form (KH15, see `ngf.transient`) is also offered ("kh15"):

    (A d)^2 L g = F(g) = (mu_s - mu) g + b mu sqrt(rho d^2/p) g^2,

whose linearisation about g = g_loc is the "linear" form (they agree where g is near g_loc or small).

Shear rate and angular velocity: gamma_dot = mu g (engineering rate, = -r d omega/dr for positive drive), so

    omega(r) = omega_out + sign(tau) int_r^r_out mu g / r' dr'     (omega_out = 0: no slip at the outer wall).

Boundary conditions (each wall): "neumann", g' = 0, zero fluidity flux (HK13's choice for its geometries);
"local", g = g_loc(mu_wall, p_wall); or a number, a fixed g (1/s) at that wall (used for the closed-form tests).

Solvers: "fd" (second-order conservative finite differences, a tridiagonal solve for the linear form, Newton
on the same tridiagonal Jacobian for kh15) and "bvp" (scipy's collocation `solve_bvp`, the independent check).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import cumulative_trapezoid, solve_bvp, trapezoid
from scipy.linalg import solve_banded
from scipy.optimize import brentq

from .model import Cell, Params, SolverError, g_loc, on_grid, torque_balance

FORMS = ("linear", "kh15")
SOLVERS = ("fd", "bvp")


def source(g, mu, p, prm: Params, form: str):
    """F(g) and dF/dg of (A d)^2 L g = F(g) (see the module docstring), elementwise."""
    if form == "linear":
        k = np.abs(mu - prm.mu_s)
        return k * (g - g_loc(mu, p, prm)), k
    if form == "kh15":
        c = prm.b * mu * np.sqrt(prm.rho * prm.d**2 / p)
        return (prm.mu_s - mu) * g + c * g * g, (prm.mu_s - mu) + 2.0 * c * g
    raise ValueError(f"form must be one of {FORMS}, got {form!r}")


def laplacian_bands(r: np.ndarray):
    """The cylindrical Laplacian (1/r)(r g')' on a uniform grid as (lower, diag, upper) coefficients.

    Conservative differences, r_{i+-1/2} at the half nodes; the end rows hold the Neumann (ghost-node) form
    2 (g_1 - g_0)/h^2, which is second order like the interior rows."""
    h = r[1] - r[0]
    rp = r + 0.5 * h
    rm = r - 0.5 * h
    lo = rm / (r * h * h)
    up = rp / (r * h * h)
    dg = -(lo + up)
    lo[0] = 0.0
    up[0] = 2.0 / (h * h)
    dg[0] = -2.0 / (h * h)
    up[-1] = 0.0
    lo[-1] = 2.0 / (h * h)
    dg[-1] = -2.0 / (h * h)
    return lo, dg, up


def _check_bc(bc):
    if isinstance(bc, str):
        if bc not in ("neumann", "local"):
            raise ValueError(f"boundary condition must be 'neumann', 'local' or a number, got {bc!r}")
        return bc
    try:
        v = float(bc)
    except (TypeError, ValueError):
        raise ValueError(f"boundary condition must be 'neumann', 'local' or a number, got {bc!r}") from None
    if not (np.isfinite(v) and v >= 0):
        raise ValueError(f"a fixed wall fluidity must be finite and >= 0, got {bc!r}")
    return v


def _wall_value(bc, mu_w, p_w, prm):
    return float(g_loc(mu_w, p_w, prm)) if bc == "local" else float(bc)


def solve_fd(prm: Params, r, mu, p, bc=("neumann", "neumann"), form: str = "linear", g0=None,
             tol: float = 1e-10, max_iter: int = 60) -> np.ndarray:
    """g on the uniform grid r for mu(r), p(r): finite differences (tridiagonal; Newton for "kh15")."""
    r = np.asarray(r, float)
    mu = np.asarray(mu, float)
    p = np.asarray(p, float)
    n = r.size
    if n < 5:
        raise ValueError(f"the grid needs at least 5 nodes, got {n}")
    bc = tuple(_check_bc(b) for b in bc)
    a2 = (prm.A * prm.d) ** 2
    lo, dg, up = laplacian_bands(r)
    fixed = {}
    for i, b in ((0, bc[0]), (n - 1, bc[1])):
        if b != "neumann":
            fixed[i] = _wall_value(b, mu[i], p[i], prm)

    def newton_step(g):
        F, dF = source(g, mu, p, prm, form)
        res = a2 * dg * g - F
        res[1:] += a2 * lo[1:] * g[:-1]
        res[:-1] += a2 * up[:-1] * g[1:]
        ab = np.zeros((3, n))
        ab[0, 1:] = a2 * up[:-1]
        ab[1] = a2 * dg - dF
        ab[2, :-1] = a2 * lo[1:]
        for i, v in fixed.items():
            res[i] = g[i] - v
            ab[1, i] = 1.0
            if i == 0:
                ab[0, 1] = 0.0
            else:
                ab[2, n - 2] = 0.0
        return solve_banded((1, 1), ab, -res)

    if form == "linear":
        g = newton_step(np.zeros(n))   # linear: one step from zero is the solution
    else:
        g = solve_fd(prm, r, mu, p, bc, "linear") if g0 is None else np.array(g0, float)
        scale = max(float(np.max(np.abs(g))), 1e-300)
        for _ in range(max_iter):
            dgn = newton_step(g)
            g = g + dgn
            if np.max(np.abs(dgn)) <= tol * scale:
                break
        else:
            raise SolverError(f"Newton on the kh15 fluidity equation did not converge in {max_iter} steps")
    if not np.all(np.isfinite(g)):
        raise SolverError("the fluidity solve gave NaN or inf")
    return g


def solve_reference(prm: Params, fields, cell: Cell, bc=("neumann", "neumann"), form: str = "linear",
                    tol: float = 1e-6, n0: int = 200):
    """Independent solution with scipy's `solve_bvp` (collocation with residual control).

    g falls by many decades into the jammed region, so the unknown is u = ln g (g > 0 there by the maximum
    principle) with w = r u':  u' = w / r,  w' = r F(g) / ((A d)^2 g) - w^2 / r  (from (r g')' = r F/(A d)^2).
    Neumann is w = 0; a fixed or local wall value is u = ln g_wall (> 0).  `fields(r)` returns (mu, p).
    Returns the scipy solution object; g = exp(sol.sol(r)[0])."""
    bc = tuple(_check_bc(b) for b in bc)
    a2 = (prm.A * prm.d) ** 2

    def rhs(r, y):
        mu, p = fields(r)
        g = np.exp(y[0])
        F, _ = source(g, mu, p, prm, form)
        return np.vstack([y[1] / r, r * F / (a2 * g) - y[1] ** 2 / r])

    mu_w, p_w = fields(np.array([cell.r_in, cell.r_out]))

    def bcs(ya, yb):
        out = []
        for b, y, k in ((bc[0], ya, 0), (bc[1], yb, 1)):
            if b == "neumann":
                out.append(y[1])
            else:
                gw = _wall_value(b, mu_w[k], p_w[k], prm)
                if not gw > 0:
                    raise SolverError("the reference solver needs a positive wall fluidity (ln g)")
                out.append(y[0] - np.log(gw))
        return np.array(out)

    r0 = np.linspace(cell.r_in, cell.r_out, n0)
    mu0, p0 = fields(r0)
    gl0 = float(np.max(g_loc(mu0, p0, prm)))
    guess = np.vstack([np.full(n0, np.log(max(gl0, 1e-3))), np.zeros(n0)])
    with np.errstate(all="ignore"):
        sol = solve_bvp(rhs, bcs, r0, guess, tol=tol, max_nodes=200000)
    # g underflows (g = 0), or a spurious root above the maximum principle's bound g <= max g_loc (scipy 1.17's
    # solve_bvp converges to ln g ~ 1e10 for kh15 below its critical width): no positive fluidity solution.
    g_max = max(gl0, 1e-300)
    if not sol.success or not np.all(np.isfinite(sol.y)) or np.max(sol.y[0]) < -300.0 or \
            np.max(sol.y[0]) > np.log(g_max) + np.log(2.0):
        raise SolverError(f"solve_bvp found no positive fluidity solution ({sol.message}); with kh15 below its "
                          "critical flowing width g = 0 is the only solution: use solver='fd'")
    return sol


@dataclass
class SteadyProfile:
    """A steady NGF solution on the grid r (m).  tau and omega are signed (sign of the drive); mu, g, g_loc and
    gamma_dot = mu g are magnitudes (1/s for g and gamma_dot); omega in rad/s."""

    r: np.ndarray
    tau: np.ndarray
    p: np.ndarray
    mu: np.ndarray
    g: np.ndarray
    g_loc: np.ndarray
    gamma_dot: np.ndarray
    omega: np.ndarray
    form: str
    bc: tuple
    solver: str
    params: Params = field(repr=False, default=None)

    @property
    def omega_wall(self) -> float:
        """Angular velocity of the material at the inner edge (rad/s, signed)."""
        return float(self.omega[0])

    def omega_at(self, r) -> np.ndarray:
        return np.interp(np.asarray(r, float), self.r, self.omega)

    def omega_rings(self, r_lo, r_hi) -> np.ndarray:
        """Area-weighted mean omega over each ring [r_lo, r_hi] (what a ring average of grains measures)."""
        return ring_average(self.r, self.omega, r_lo, r_hi)


def ring_average(r, f, r_lo, r_hi) -> np.ndarray:
    """int f r dr / int r dr over each [r_lo, r_hi], f tabulated on r (linear between nodes)."""
    r_lo = np.atleast_1d(np.asarray(r_lo, float))
    r_hi = np.atleast_1d(np.asarray(r_hi, float))
    out = np.empty(r_lo.size)
    for k, (a, b) in enumerate(zip(r_lo, r_hi)):
        if not b > a:
            raise ValueError(f"ring {k}: r_hi ({b}) must be > r_lo ({a})")
        inner = r[(r > a) & (r < b)]
        rr = np.concatenate([[a], inner, [b]])
        ff = np.interp(rr, r, f)
        out[k] = trapezoid(ff * rr, rr) / trapezoid(rr, rr)
    return out


def fields_of(cell: Cell, p, tau_in=None, tau=None):
    """(mu, p, tau) at any radii: tau from the torque balance with tau_in, or tabulated (r, tau); p a number
    or tabulated (r, p).  Checks signs and positivity with errors that say which input is wrong."""
    if (tau_in is None) == (tau is None):
        raise ValueError("give exactly one of tau_in (torque balance) or tau (a table (r, tau))")
    if tau_in is not None and not (np.isfinite(float(tau_in)) and float(tau_in) != 0.0):
        raise ValueError(f"tau_in must be finite and nonzero (its sign is the drive), got {tau_in!r}")

    def fields(r):
        r = np.asarray(r, float)
        pp = on_grid(r, p, "pressure p")
        if np.any(pp <= 0):
            raise ValueError("pressure p must be > 0 everywhere in the cell")
        tt = torque_balance(cell, tau_in, r) if tau_in is not None else on_grid(r, tau, "shear stress tau")
        return np.abs(tt) / pp, pp, tt

    return fields


def solve_steady(prm: Params, cell: Cell, p, tau_in=None, tau=None, n: int = 401, bc=("neumann", "neumann"),
           form: str = "linear", omega_out: float = 0.0, solver: str = "fd", tol: float = 1e-6) -> SteadyProfile:
    """Steady NGF profile for a given stress: tau_in (Pa, signed) with the torque balance, or a table tau.

    p: pressure (Pa), a number or a table (r, p).  n: grid nodes (uniform in r).  See the module docstring
    for `bc`, `form`, `solver`.  The drive's sign is that of tau at the inner wall; a stress that changes
    sign inside the cell is refused (steady shear has one sign)."""
    if form not in FORMS:
        raise ValueError(f"form must be one of {FORMS}, got {form!r}")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    fields = fields_of(cell, p, tau_in, tau)
    r = np.linspace(cell.r_in, cell.r_out, int(n))
    mu, pp, tt = fields(r)
    sg = np.sign(tt[0])
    if sg == 0 or np.any(np.sign(tt) != sg):
        raise ValueError("the shear stress must be nonzero with one sign across the cell in steady shear")
    if solver == "fd":
        g = solve_fd(prm, r, mu, pp, bc, form)
    else:
        sol = solve_reference(prm, lambda x: fields(x)[:2], cell, bc, form, tol=tol)
        g = np.exp(sol.sol(r)[0])
    g = np.maximum(g, 0.0)  # round-off below zero in the jammed tail; g >= 0 by the maximum principle
    gd = mu * g
    omega = omega_out + sg * cumulative_trapezoid((gd / r)[::-1], -r[::-1], initial=0.0)[::-1]
    return SteadyProfile(r=r, tau=tt, p=pp, mu=mu, g=g, g_loc=g_loc(mu, pp, prm), gamma_dot=gd, omega=omega,
                         form=form, bc=tuple(bc), solver=solver, params=prm)


def tau_for_wall_rate(prm: Params, cell: Cell, p, omega_wall: float, n: int = 401, bc=("neumann", "neumann"),
                      form: str = "linear", rtol: float = 1e-10) -> float:
    """The inner-wall stress tau_in (Pa, signed like omega_wall) whose steady profile (torque balance) turns the
    material at the inner edge at omega_wall (rad/s): the velocity-controlled steady state of the cell."""
    w = abs(float(omega_wall))
    if not (np.isfinite(w) and w > 0):
        raise ValueError(f"omega_wall must be finite and nonzero, got {omega_wall!r}")
    p_in = float(on_grid(np.array([cell.r_in]), p, "pressure p")[0])

    def excess(x):  # x = mu at the inner wall
        return abs(solve_steady(prm, cell, p, tau_in=x * p_in, n=n, bc=bc, form=form).omega_wall) - w

    lo = prm.mu_s * 0.5
    if excess(lo) >= 0:
        lo = 1e-6
        if excess(lo) >= 0:
            raise SolverError("even a vanishing stress turns the wall faster than omega_wall (check bc)")
    hi = prm.mu_s * 1.01
    for _ in range(200):
        if excess(hi) > 0:
            break
        lo, hi = hi, prm.mu_s + 2.0 * (hi - prm.mu_s)
    else:
        raise SolverError(f"no inner-wall stress reaches omega_wall = {omega_wall} rad/s")
    x = brentq(excess, lo, hi, xtol=1e-15, rtol=rtol, maxiter=500)
    return float(np.copysign(x * p_in, omega_wall))
