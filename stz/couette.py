"""The STZ equations for the Taylor-Couette cell (eqs. 15-20) as an ODE system in the drive variable.

Independent variable: tau, the accumulated |Theta| (rad).  Within a protocol segment the drive sign
d = sign(dTheta/dt) is constant and dTheta/dtau = d.  With tau instead of Theta the drive sign of eq. 19
cancels against dTheta/dtau = d:

    d eps_i / dtau = gamma lam C(s_i) [sign(s_i) - m_i]                      (eq. 19)
    d m_i   / dtau = (d eps_i/dtau) / lam * (1 - s_i m_i)                      (eq. 20)
    d s_in  / dtau = K [d - 2 int (d eps/dtau) / r dr]                         (eq. 16, differentiated)
    s_i = s_in r_in / r_i   (eq. 15)   or   s_in (r_in / r_i)^2                 (torque balance)

The state is y = [s_in, eps_0..eps_{N-1}, m_0..m_{N-1}].  s_in is carried as a state (rather than formed
as K [Theta - 2 int eps/r], a difference of two large numbers in steady flow) so that its error is
controlled directly; eq. 16 is a linear invariant of the system, which Rosenbrock and Runge-Kutta
methods preserve exactly.

The Jacobian has an arrowhead structure: no equation depends on eps; each m_i-row depends only on m_i
and s_in; the s_in-row depends on every m_j.  A linear solve with I/(h gamma) - J is therefore O(N)
(block elimination of the s_in unknown, the rank-one coupling), see ``Stepper``.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import gammainc

from .grid import RadialGrid
from .model import Cell, Params, stress_shape, wall_stiffness
from .rate import RateTable


class CouetteSystem:
    """Constants and right-hand side of the Couette ODE for one (params, cell, grid)."""

    def __init__(self, p: Params, cell: Cell, grid: RadialGrid, rate: RateTable | None = None):
        self.p = p
        self.cell = cell
        self.grid = grid
        self.n = grid.n
        self.g = stress_shape(p, cell, grid.r)           # s_i / s_in
        self.K = wall_stiffness(p, cell)
        self.wr2K = 2.0 * self.K * grid.w / grid.r       # d s_in/dtau = K d - wr2K . eps'
        self.gl = p.gamma * p.lam
        self.gamma = p.gamma
        self.inv_lam = 1.0 / p.lam
        self.g_neg_over_lam = -self.g / p.lam
        self.rate = rate if rate is not None else RateTable(p.zeta, p.rate_form)
        self.last_glC = np.zeros(self.n)  # gamma lam C of the latest rhs() call (for the step checks)
        rt = self.rate
        if not rt.inf:
            # ln(gamma lam A(S g)) = lng + (zeta+1) ln S - zeta S g  for S = |s_in|  (A: first term of eq. 12)
            z = rt.zeta
            self._lng = (z + 1.0) * np.log(self.g) + (z - rt.lconst_A + math.log(self.gl))

    # -- fast pieces used by the integrator ------------------------------------------------------
    def rhs(self, y: np.ndarray, d: float, out: np.ndarray) -> np.ndarray:
        """f(y) into ``out`` (the integrator's hot path: few numpy calls, no temporaries kept)."""
        n = self.n
        s_in = float(y[0])
        fe = out[1:1 + n]
        fm = out[1 + n:]
        if s_in == 0.0:
            # no stress: C(0) = 0, no plastic flow
            fe.fill(0.0)
            fm.fill(0.0)
            out[0] = self.K * d
            return out
        sg = 1.0 if s_in > 0 else -1.0
        m = y[1 + n:]
        glC = self._glC(abs(s_in))
        self.last_glC = glC
        # fe = gamma lam C (sg - m);  fm = fe (1 - s m) / lam
        np.subtract(sg, m, out=fe)
        fe *= glC
        np.multiply(self.g_neg_over_lam * s_in, m, out=fm)
        fm += self.inv_lam
        fm *= fe
        out[0] = self.K * d - self.wr2K.dot(fe)
        return out

    def _glC(self, S: float) -> np.ndarray:
        """gamma lam C(S g_i) at all nodes: eq. 12 with the node constants folded in (10 numpy calls).

        Same formula as RateTable.value; the log of the first term is assembled from per-node constants,
        which costs ~1e-12 relative accuracy at zeta = 1e4 (far below the solver's tolerances)."""
        rt = self.rate
        if rt.inf:
            return self.gl * np.maximum(S * self.g - 1.0, 0.0)
        z = rt.zeta
        x = self.g * (z * S)                      # zeta |s_i|, the argument of P
        lA = np.subtract(self._lng, x)
        lA += (z + 1.0) * math.log(S)
        glC = np.exp(lA, out=lA)
        P = gammainc(rt.a1, x)
        t = self.g * (self.gl * S)
        t -= self.gl * rt.c1
        P *= t
        glC += P
        return np.maximum(glC, 0.0, out=glC)

    def rhs_and_jac(self, y: np.ndarray, d: float, out: np.ndarray):
        """f(y) into ``out`` and the nonzero Jacobian blocks (Jes, Jem, Jms, Jmm, Jss, Jsm); also sign(s) - m."""
        n = self.n
        s_in = float(y[0])
        m = y[1 + n:]
        sg = 1.0 if s_in > 0 else (-1.0 if s_in < 0 else 0.0)
        g = self.g
        s = s_in * g
        dm = sg - m
        if s_in == 0.0:
            Cv = Cp = np.zeros(n)
        else:
            Cv, Cp = self.rate.value_and_slope(abs(s_in) * g)
        one_sm = 1.0 - s * m
        gC = self.gamma * Cv
        fe = out[1:1 + n]
        np.multiply(Cv, dm, out=fe)
        fe *= self.gl
        out[1 + n:] = gC * dm * one_sm
        out[0] = self.K * d - self.wr2K.dot(fe)
        CpD = Cp * (sg * dm) * g            # dC/ds_in (sign(s) - m)
        Jes = self.gl * CpD
        Jem = -self.gl * Cv
        Jms = self.gamma * CpD * one_sm - gC * dm * g * m
        Jmm = -gC * (one_sm + s * dm)
        Jss = -self.wr2K.dot(Jes)
        Jsm = -self.wr2K * Jem
        return out, (Jes, Jem, Jms, Jmm, Jss, Jsm), dm

    # -- plain interfaces (for scipy's solve_ivp baselines and for tests) -------------------------
    def f(self, t, y, d: float = 1.0) -> np.ndarray:
        return self.rhs(np.asarray(y, dtype=float), d, np.empty(2 * self.n + 1))

    def jac_dense(self, t, y, d: float = 1.0) -> np.ndarray:
        n = self.n
        _, (Jes, Jem, Jms, Jmm, Jss, Jsm), _ = self.rhs_and_jac(np.asarray(y, dtype=float), d,
                                                                np.empty(2 * n + 1))
        J = np.zeros((2 * n + 1, 2 * n + 1))
        idx = np.arange(n)
        J[0, 0] = Jss
        J[0, 1 + n:] = Jsm
        J[1 + idx, 0] = Jes
        J[1 + idx, 1 + n + idx] = Jem
        J[1 + n + idx, 0] = Jms
        J[1 + n + idx, 1 + n + idx] = Jmm
        return J
