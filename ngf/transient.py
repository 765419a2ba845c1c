"""Transient NGF in the Couette cell: the dynamical fluidity equation plus the cell's elastic reloading.

Fluidity (KH15's dynamical form, "kh15"; or the relaxation form whose steady state is exactly the steady
KK12/HK13 equation, "linear"), at every radius with Neumann walls (g' = 0):

    t_0 dg/dt = (A d)^2 L g - F(g; mu, p),      t_0 = t0_factor d sqrt(rho/p),   L g = g'' + g'/r,
    F = (mu_s - mu) g + b mu sqrt(rho d^2/p) g^2      ("kh15", KH15)
    F = |mu - mu_s| (g - g_loc(mu, p))               ("linear"; its steady state is xi^2 L g = g - g_loc)

Stress: quasi-static torque balance, tau(r, t) = tau_in(t) (r_in/r)^2, with the pressure p(r) held fixed.
Plastic flow follows the stress (coaxial flow rule of HK13): d eps_p/dt = sign(tau) mu g = tau g / p, the
engineering plastic shear rate.  The inner wall reloads elastically, the Couette analogue of eq. 16 of Falk,
Toiya & Losert's STZ analysis with an elastic shear modulus G (tau = G gamma_e) and the 1/r^2 stress:

    tau_in = K [Theta - int_r_in^r_out eps_p / r dr],   K = 2 G / (1 - (r_in/r_out)^2),
    d tau_in/dt = K [Omega_wall(t) - int tau g / (p r) dr].

The fluidity is a scalar: nothing in it remembers the direction of the last shear.  After a reversal the
stress first unloads through zero (mu falls below mu_s, g decays on t_0/|mu - mu_s|), then loads the other way;
the reloading depends on |tau| and on what is left of g, never on the sign of the shear that made it.

Ring angular velocity (no slip at the outer wall): omega(r) = int_r^r_out (d eps_p/dt + d tau/dt / G) / r' dr'.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.sparse import csc_matrix, diags

from .model import Cell, Params, SolverError, g_loc, inertial_time, on_grid
from .steady import FORMS, laplacian_bands, ring_average, solve_fd, source, tau_for_wall_rate


def wall_stiffness(G: float, cell: Cell) -> float:
    """K = d tau_in / d Theta of the elastic cell with the 1/r^2 stress: 2 G / (1 - (r_in/r_out)^2) (Pa/rad)."""
    return 2.0 * float(G) / (1.0 - (cell.r_in / cell.r_out) ** 2)


def shear_modulus_from_slope(slope: float, cell: Cell) -> float:
    """G (Pa) from a measured elastic reloading slope d tau_in / d Theta (Pa/rad): the inverse of wall_stiffness."""
    return 0.5 * float(slope) * (1.0 - (cell.r_in / cell.r_out) ** 2)


def _dF_dmu(g, mu, p, prm: Params, form: str):
    if form == "kh15":
        return -g + prm.b * np.sqrt(prm.rho * prm.d**2 / p) * g * g
    gl = g_loc(mu, p, prm)
    with np.errstate(divide="ignore", invalid="ignore"):
        dgl = np.where(mu > prm.mu_s, np.sqrt(p / (prm.rho * prm.d**2)) * prm.mu_s / (prm.b * mu * mu), 0.0)
    return np.sign(mu - prm.mu_s) * (g - gl) - np.abs(mu - prm.mu_s) * dgl


class CouetteNGF:
    """Right-hand side and Jacobian of the method-of-lines system y = [g (n), eps_p (n), tau_in] in time t."""

    def __init__(self, prm: Params, cell: Cell, p, G: float, n: int = 201, form: str = "linear",
                 t0_factor: float = 1.0):
        if form not in FORMS:
            raise ValueError(f"form must be one of {FORMS}, got {form!r}")
        if not (np.isfinite(G) and G > 0):
            raise ValueError(f"the shear modulus G must be finite and > 0 (Pa), got {G!r}")
        if not (np.isfinite(t0_factor) and t0_factor > 0):
            raise ValueError(f"t0_factor must be finite and > 0, got {t0_factor!r}")
        self.prm, self.cell, self.form, self.G = prm, cell, form, float(G)
        self.n = n = int(n)
        self.r = r = np.linspace(cell.r_in, cell.r_out, n)
        self.p_spec = p
        self.p = on_grid(r, p, "pressure p")
        if np.any(self.p <= 0):
            raise ValueError("pressure p must be > 0 everywhere in the cell")
        self.shape = (cell.r_in / r) ** 2                     # tau(r) / tau_in
        self.t0 = t0_factor * inertial_time(self.p, prm)
        self.a2 = (prm.A * prm.d) ** 2
        lo, dg, up = laplacian_bands(r)
        self.L = diags([lo[1:], dg, up[:-1]], [-1, 0, 1], shape=(n, n), format="csr")
        # the Jacobian's fixed sparsity (``jac``): the plastic-rate block's tridiagonal (a2 L - diag dF) / t0,
        # its tau_in column, the strain rows (diagonal and tau_in column) and the stress row
        Lc = self.L.tocoo()
        idx = np.arange(n)
        last = np.full(n, 2 * n)
        self._jac_rows = np.concatenate([Lc.row, idx, idx, n + idx, n + idx, last, [2 * n]])
        self._jac_cols = np.concatenate([Lc.col, idx, last, idx, last, idx, [2 * n]])
        self._jac_L = self.a2 * Lc.data / self.t0[Lc.row]
        w = np.full(n, r[1] - r[0])
        w[0] = w[-1] = 0.5 * (r[1] - r[0])
        self.w_over_r = w / r                                   # trapezoid weights of int ... / r dr
        # K on the grid: G over the same trapezoid sum as the plastic integral, so that omega at the inner edge
        # is the wall's exactly (the continuum value is wall_stiffness(G, cell), within O(h^2) of it)
        self.K = self.G / float(self.w_over_r @ self.shape)
        self.omega_w = 0.0

    def mu(self, tau_in):
        return abs(tau_in) * self.shape / self.p

    def rhs(self, t, y):
        n = self.n
        g, tau_in = y[:n], y[-1]
        mu = self.mu(tau_in)
        F, _ = source(g, mu, self.p, self.prm, self.form)
        out = np.empty_like(y)
        out[:n] = (self.a2 * (self.L @ g) - F) / self.t0
        ep = tau_in * self.shape * g / self.p
        out[n:2 * n] = ep
        out[-1] = self.K * (self.omega_w - self.w_over_r @ ep)
        return out

    def jac(self, t, y):
        """d rhs / d y, assembled in one pass on the sparsity fixed in __init__ (rows: plastic rate g, strain,
        tau_in; columns the same)."""
        n = self.n
        g, tau_in = y[:n], y[-1]
        mu = self.mu(tau_in)
        _, dF = source(g, mu, self.p, self.prm, self.form)
        dmu = np.sign(tau_in) * self.shape / self.p
        s_over_p = self.shape / self.p
        vals = np.concatenate([self._jac_L, -dF / self.t0,
                               -_dF_dmu(g, mu, self.p, self.prm, self.form) * dmu / self.t0,
                               tau_in * s_over_p, s_over_p * g, -self.K * self.w_over_r * tau_in * s_over_p,
                               [-self.K * float(self.w_over_r @ (s_over_p * g))]])
        return csc_matrix((vals, (self._jac_rows, self._jac_cols)), shape=(2 * n + 1, 2 * n + 1))

    def steady_state(self, omega_wall: float) -> np.ndarray:
        """The state of steady flow at wall angular velocity omega_wall (rad/s, signed), eps_p = 0."""
        tau_in = tau_for_wall_rate(self.prm, self.cell, self.p_spec, omega_wall, n=self.n, form=self.form)
        g = solve_fd(self.prm, self.r, self.mu(tau_in), self.p, ("neumann", "neumann"), self.form)
        return np.concatenate([np.maximum(g, 0.0), np.zeros(self.n), [tau_in]])

    def omega_profile(self, y) -> np.ndarray:
        """omega(r) (rad/s) on the grid for state y at the current wall rate: plastic plus elastic rates."""
        f = self.rhs(0.0, y)
        rate = f[self.n:2 * self.n] + f[-1] * self.shape / self.G
        return _from_outer(rate * self.w_over_r, self.r)

    def phi_profile(self, y, y_ref) -> np.ndarray:
        """Ring rotation since state y_ref (rad) on the grid: plastic plus elastic strain change."""
        n = self.n
        d_strain = (y[n:2 * n] - y_ref[n:2 * n]) + (y[-1] - y_ref[-1]) * self.shape / self.G
        return _from_outer(d_strain * self.w_over_r, self.r)


def _from_outer(integrand_w, r):
    """int_r^r_out of a quantity given as trapezoid-weighted nodal values q_i w_i / r_i (consistent with K)."""
    h = r[1] - r[0]
    q = integrand_w.copy()
    q[0] *= 2.0
    q[-1] *= 2.0
    q /= h  # back to nodal values q_i / r_i
    seg = 0.5 * (q[1:] + q[:-1]) * h
    out = np.zeros(r.size)
    out[:-1] = np.cumsum(seg[::-1])[::-1]
    return out


@dataclass
class TransientResult:
    """Samples at wall travel `travel` (accumulated |Theta| since the start, rad): tau_in (Pa, signed),
    omega (n_samples, n_radii) and phi (ring rotation since the sample at travel `phi_from`), radii (m)."""

    travel: np.ndarray
    time: np.ndarray
    tau_in: np.ndarray
    omega: np.ndarray
    phi: np.ndarray
    radii: np.ndarray
    tau_steady: float
    g: np.ndarray = field(repr=False)
    r_grid: np.ndarray = field(repr=False)


def _checked_protocol(segments, travel) -> np.ndarray:
    """travel as an array, with the checks: the first segment a nonzero rotation (it sets the steady state),
    pauses ('stop', seconds >= 0), travel non-decreasing."""
    if not segments:
        raise ValueError("segments must not be empty")
    if isinstance(segments[0], tuple) or float(segments[0]) == 0.0:
        raise ValueError("the first segment sets the steady state (the first moving segment): it must be a "
                         f"nonzero rotation, got {segments[0]!r}")
    for s in segments:
        if isinstance(s, tuple) and (len(s) != 2 or s[0] != "stop" or not float(s[1]) >= 0):
            raise ValueError(f"a pause is ('stop', seconds >= 0), got {s!r}")
    travel = np.asarray(travel, float)
    if np.any(np.diff(travel) < 0):
        raise ValueError("travel must be non-decreasing")
    return travel


def _sampled_fields(sysm: CouetteNGF, Y, walls, y_ref, radii, rings):
    """(omega, phi, radii) per sample: ring averages over rings = (r_lo, r_hi), else values at the radii
    (default: the grid); phi from the reference state y_ref; walls: the wall's omega at each sample."""
    om, ph = [], []
    for yy, ww in zip(Y, walls):
        sysm.omega_w = ww
        om.append(sysm.omega_profile(yy))
        ph.append(sysm.phi_profile(yy, y_ref))
    om, ph = np.array(om), np.array(ph)
    if rings is not None:
        r_lo, r_hi = (np.asarray(a, float) for a in rings)
        return (np.array([ring_average(sysm.r, o, r_lo, r_hi) for o in om]),
                np.array([ring_average(sysm.r, o, r_lo, r_hi) for o in ph]), 0.5 * (r_lo + r_hi))
    radii = sysm.r if radii is None else np.asarray(radii, float)
    return (np.array([np.interp(radii, sysm.r, o) for o in om]), np.array([np.interp(radii, sysm.r, o) for o in ph]),
            radii)


def run(prm: Params, cell: Cell, p, G: float, omega_wall: float, segments, travel, radii=None, rings=None,
        phi_from: float | None = None, n: int = 201, form: str = "linear", t0_factor: float = 1.0,
        rtol: float = 1e-6) -> TransientResult:
    """Integrate a protocol from steady flow in the direction of the first segment.

    segments: signed wall rotations (rad, at |omega_wall| rad/s) or ("stop", seconds) pauses, e.g.
    [-0.5, 0.4] (prepared negative, reversed) or [-0.5, ("stop", 1.0), -0.4] (stopped, restarted).
    travel: accumulated |Theta| (rad) at which to sample, within the moving segments; a sample at the travel
    where a stop begins is taken after the stop (when motion follows it).  radii (points) or rings
    ((r_lo, r_hi) arrays) for omega and phi; phi_from: travel of the reference state for phi (default: the
    first sample).
    """
    travel = _checked_protocol(segments, travel)
    sysm = CouetteNGF(prm, cell, p, G, n=n, form=form, t0_factor=t0_factor)
    w = abs(float(omega_wall))
    y = sysm.steady_state(np.copysign(w, float(segments[0])))
    tau_ss = abs(float(y[-1]))
    samples_y, samples_t, samples_w = [], [], []
    t, trav, k = 0.0, 0.0, 0

    def integrate(y, t_span, t_eval):
        sol = solve_ivp(sysm.rhs, t_span, y, method="BDF", jac=sysm.jac, t_eval=t_eval, rtol=rtol,
                        atol=_atol(sysm, y, tau_ss))
        if sol.status != 0 or not np.all(np.isfinite(sol.y)):
            raise SolverError(f"transient NGF integration failed: {sol.message}")
        return sol

    for idx, s in enumerate(segments):
        if isinstance(s, tuple):
            dur = float(s[1])
            sysm.omega_w = 0.0
            if dur > 0:
                y = integrate(y, (t, t + dur), None).y[:, -1]
                t += dur
            continue
        rot = float(s)
        sysm.omega_w = np.copysign(w, rot)
        seg_end = trav + abs(rot)
        # a sample at the travel where a stop begins belongs to the motion after the stop, if there is one
        stop_next = idx + 1 < len(segments) and isinstance(segments[idx + 1], tuple) and any(
            not isinstance(x, tuple) for x in segments[idx + 1:])
        eps = 1e-15 * max(1.0, seg_end)
        j = k
        while j < travel.size and (travel[j] < seg_end - eps if stop_next else travel[j] <= seg_end + eps):
            j += 1
        t_end = t + abs(rot) / w
        t_eval = np.append(np.clip(t + (travel[k:j] - trav) / w, t, t_end), t_end)  # last: the end state
        t_uniq, where = np.unique(t_eval, return_inverse=True)   # solve_ivp wants strictly increasing times
        sol = integrate(y, (t, t_end), t_uniq)
        for i in range(j - k):
            samples_y.append(sol.y[:, where[i]])
            samples_t.append(sol.t[where[i]])
            samples_w.append(sysm.omega_w)
        y = sol.y[:, -1]
        t, trav, k = t_end, seg_end, j
    if k != travel.size:
        raise ValueError(f"travel {travel[k]} rad is beyond the protocol's total {trav} rad")
    Y = np.array(samples_y)
    i_ref = 0 if phi_from is None else int(np.searchsorted(travel, phi_from))
    om_r, ph_r, radii = _sampled_fields(sysm, Y, samples_w, Y[i_ref], radii, rings)
    return TransientResult(travel=travel, time=np.array(samples_t), tau_in=Y[:, -1], omega=om_r, phi=ph_r,
                           radii=radii, tau_steady=tau_ss, g=Y[:, :n], r_grid=sysm.r)


def _atol(sysm: CouetteNGF, y, tau_ss):
    n = sysm.n
    g_scale = max(float(np.max(y[:n])), 1e-12)
    return np.concatenate([np.full(n, 1e-8 * g_scale), np.full(n, 1e-10), [1e-8 * tau_ss]])
