"""The STZ fit's parameters, their bounds and the paper's values, and its result (`FitResult`, the cached
fit.json's contents): no model and no minimiser here (`compare.models.stz_fit`), as lmfit keeps its
MinimizerResult apart from its Minimizer."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PARAMS = ("lam", "gamma", "zeta", "mu_over_sf")
BOUNDS = {"lam": (1e-4, 0.5), "gamma": (1e2, 1e6), "zeta": (1.0, 1e4), "mu_over_sf": (10.0, 1e4)}
PAPER = {"lam": {"1 mm": 0.04, "2 mm": 0.005}, "gamma": 18000.0, "zeta": 100.0, "mu_over_sf": 100.0}


class FitError(RuntimeError):
    """The fit cannot be done (too little data) or did not converge."""


@dataclass
class FitResult:
    values: dict
    stderr: dict
    corr: np.ndarray
    free: tuple
    fixed: dict
    cost: float
    n_data: int
    sigma_u: float
    sigma_torque: float | None    # torque RMS residual (of steady), the noise scale of the torque
    ring_rms: np.ndarray          # displacement RMS residual per ring (m)
    r_f: float
    r_f_stderr: float
    starts: list
    nfev: int
    wall_time_s: float
    message: str
    n_replicas: int = 1           # > 1: a joint fit with shared parameters over replicas
    grid: dict | None = None      # the radial grid held fixed during the fit, and its estimated spatial error
    at_bound: tuple = ()          # free parameters that ended on a bound of BOUNDS: held there, stderr NaN

    @classmethod
    def from_dict(cls, d: dict) -> FitResult:
        """The inverse of `as_dict` (a cached fit.json)."""
        values = {k: d[k] for k in PARAMS}
        at_bound = tuple(d.get("at_bound", on_bound(values, d["free"])))   # older caches did not record it
        return cls(values=values, stderr={k: float("nan") if k in at_bound else d[f"{k}_stderr"] for k in d["free"]},
                   corr=np.array(d["correlation"]["matrix"]), free=tuple(d["free"]), fixed=d["fixed"],
                   cost=d["cost"], n_data=d["n_data"], sigma_u=d["sigma_u"], sigma_torque=d["sigma_torque"],
                   ring_rms=np.array(d["ring_rms_u"]), r_f=d["r_f"],
                   r_f_stderr=d["r_f_stderr"], starts=d["starts"], nfev=d["nfev"], wall_time_s=d["wall_time_s"],
                   message=d["message"], n_replicas=d.get("n_replicas", 1), grid=d.get("grid"),
                   at_bound=at_bound)

    def as_dict(self) -> dict:
        return {
            **{k: float(v) for k, v in self.values.items()},
            **{f"{k}_stderr": float(v) for k, v in self.stderr.items()},
            "r_f": self.r_f, "r_f_stderr": self.r_f_stderr,
            "free": list(self.free), "fixed": self.fixed,
            "correlation": {"names": list(self.free), "matrix": np.round(self.corr, 6).tolist()},
            "sigma_u": self.sigma_u, "sigma_torque": self.sigma_torque,
            "ring_rms_u": self.ring_rms.tolist(),
            "cost": self.cost, "n_data": self.n_data, "nfev": self.nfev,
            "wall_time_s": self.wall_time_s, "message": self.message,
            "starts": self.starts, "n_replicas": self.n_replicas, "grid": self.grid,
            "at_bound": list(self.at_bound),
        }


def on_bound(values: dict, free, rel: float = 1e-6) -> list:
    """The free parameters whose value lies on a bound of BOUNDS (within ``rel`` of the log range): the data
    push them past it, so the value is a bound, not an estimate, and it has no two-sided standard error."""
    out = []
    for p in free:
        lo, hi = np.log(BOUNDS[p])
        x = np.log(values[p])
        if min(x - lo, hi - x) < rel * (hi - lo):
            out.append(p)
    return out
