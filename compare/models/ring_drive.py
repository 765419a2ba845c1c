"""The STZ model driven by ring 1's measured rotation: the wall slip taken out of the model (pure, no I/O).

The model's boundary turns with the wall, but the first ring of grains turns at about half the wall's rate in
steady flow and at 0.75 -> 0.55 of it after the reversal: the slip layer between the wall and ring 1 is then
charged to plastic strain. Here the model's domain starts at ring 1's radius r_1 instead:

- its boundary turns with ring 1's MEASURED rotation history phi_1 (the model is rate-independent, eqs. 16-20
  are written per radian of boundary rotation, so the history enters only as the boundary rotation at each
  moment: a monotone map B from the wall's accumulated rotation to the boundary's, ``BoundaryMap``);
- the stress at r_1 follows from the measured torque by torque balance, s(r_1) = T / (2 pi r_1^2 H); in units
  of its steady value that is T / T_ss, so the normalised torque the fit compares with is unchanged;
- the data are rings 2..N (ring 1 is the boundary), sampled at the boundary rotation of each frame.

gamma is then STZ activation per radian of ring-1 rotation (eq. 19); per radian of wall rotation it is
gamma * f, f ring 1's rotation per wall rotation. lambda, zeta and mu/s_f keep their meaning.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

import stz
from compare.models.stz_fit import FitData, FitError


@dataclass(frozen=True)
class BoundaryMap:
    """Ring 1's accumulated rotation (rad) as a function of the wall's accumulated rotation |Theta|: piecewise
    linear through the knots (x wall, b ring 1), both non-decreasing; constant beyond the last knot."""

    x: np.ndarray
    b: np.ndarray

    def __post_init__(self):
        x, b = np.asarray(self.x, float), np.asarray(self.b, float)
        if x.ndim != 1 or x.shape != b.shape or x.size < 2:
            raise ValueError(f"BoundaryMap: knots must be two 1-d arrays of one length >= 2, got {x.shape}, {b.shape}")
        if np.any(np.diff(x) < 0) or np.any(np.diff(b) < 0) or not np.all(np.isfinite(x) & np.isfinite(b)):
            raise ValueError("BoundaryMap: the knots must be finite and non-decreasing (accumulated rotations)")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "b", b)

    def __call__(self, theta_acc) -> np.ndarray:
        return np.interp(np.asarray(theta_acc, float), self.x, self.b)

    @property
    def x_end(self) -> float:
        return float(self.x[-1])

    def rate(self, x0: float, x1: float) -> float:
        """Ring 1's rotation per wall rotation between wall rotations x0 < x1."""
        return float((self(x1) - self(x0)) / (x1 - x0))


def boundary_map(segments, f_before, theta_after, phi1_after) -> BoundaryMap:
    """The map B from the protocol and ring 1's measured rotation.

    segments: the wall's signed rotation per phase or "stop" (FitData.segments), the reversal the first phase of
    the other sign; f_before: ring 1's mean rotation per wall rotation in each shear phase before the reversal
    (a list over those phases; the rotation then is linear within the phase, which is all a rate-independent
    model needs of a steady phase); theta_after, phi1_after: the wall's and ring 1's rotation since the
    reversal at the displacement frames (paper frame, positive). phi_1 is made non-decreasing (a running
    maximum: a ring backing up by noise or in a stop is no rotation the model can follow)."""
    lengths = [0.0 if isinstance(s, str) else abs(float(s)) for s in segments]
    signs = [0.0 if isinstance(s, str) else np.sign(float(s)) for s in segments]
    shear = [i for i, s in enumerate(signs) if s != 0]
    i_rev = next((i for i in shear if signs[i] != signs[shear[0]]), None)
    if i_rev is None:
        raise FitError("boundary_map: the protocol has no reversal")
    n_before = sum(1 for i in shear if i < i_rev)
    if len(f_before) != n_before:
        raise FitError(f"boundary_map: {n_before} shear phases before the reversal, {len(f_before)} rates given")
    if not all(0 < f <= 1.5 for f in f_before):
        raise FitError(f"boundary_map: ring 1 turns at {list(f_before)} of the wall before the reversal")
    x, b, fs = [0.0], [0.0], iter(f_before)
    for i in range(i_rev):
        x.append(x[-1] + lengths[i])
        b.append(b[-1] + (lengths[i] * next(fs) if signs[i] else 0.0))
    th = np.asarray(theta_after, float)
    ph = np.maximum.accumulate(np.maximum(np.asarray(phi1_after, float), 0.0))
    if th.size < 2 or np.any(np.diff(th) < 0):
        raise FitError("boundary_map: the frames after the reversal must be >= 2 with non-decreasing wall rotation")
    xs, bs = np.concatenate([x, x[-1] + th]), np.concatenate([b, b[-1] + ph])
    # duplicated wall rotations (stops, frames in a stop): keep the last, the ring's position when the wall restarts
    keep = np.append(np.diff(xs) > 0, True)
    return BoundaryMap(xs[keep], bs[keep])


def boundary_segments(segments, bmap: BoundaryMap) -> list:
    """The model's protocol: each wall phase's signed rotation replaced by ring 1's over it."""
    out, x0 = [], 0.0
    for s in segments:
        if isinstance(s, str):
            out.append(s)
            continue
        x1 = x0 + abs(float(s))
        db = float(bmap(x1) - bmap(x0))
        out.append(float(np.sign(float(s)) * db) if db > 0 else "stop")
        x0 = x1
    return out


def ring_driven(data: FitData, bmap: BoundaryMap) -> FitData:
    """The fit's data with the model's domain [r_1, r_out] driven by ring 1's rotation: ring 1 (data.r[0]) is
    the boundary, rings 2..N the data, every rotation the model is driven or sampled at mapped through B; the
    torque (normalised, torque balance at r_1) kept where ring 1 was measured."""
    r1 = float(data.r[0])
    if data.r.size < 4:
        raise FitError(f"ring_driven: {data.r.size} rings; ring 1 is the boundary and the fit needs 3 more")
    t_rev_b = float(bmap(data.t_rev))
    theta_b = bmap(data.t_rev + data.theta) - t_rev_b
    tq_x = tq = None
    if data.torque_theta_acc is not None:
        inside = data.torque_theta_acc <= bmap.x_end
        tq_x, tq = bmap(data.torque_theta_acc[inside]), data.torque_norm[inside]
    return dataclasses.replace(data, cell=stz.CouetteCell(r_in=r1, r_out=data.cell.r_out),
                               segments=boundary_segments(data.segments, bmap), t_rev=t_rev_b, theta=theta_b,
                               r=data.r[1:], u=data.u[:, 1:], torque_theta_acc=tq_x, torque_norm=tq)


def ring1_history(ra) -> tuple[list, np.ndarray, np.ndarray]:
    """From one analysed run: ring 1's mean rotation per wall rotation in each shear phase before the reversal
    (the rings table's omega), and the wall's and ring 1's rotation since the reversal at the displacement
    frames (the displacement table), all in the paper frame."""
    proto = ra.proto
    ring1 = int(ra.disp["ring"].min())
    rg = ra.rings[ra.rings["ring"] == ring1]
    steps, omega = rg["step"].to_numpy(), rg["omega"].to_numpy()
    f_before = []
    for p in proto.phases[: proto.i_rev]:
        if p["kind"] != "shear":
            continue
        sel = (steps > p["step_start"]) & (steps <= p["step_end"])
        if not sel.any():
            raise FitError(f"{ra.name}: no ring-1 angular velocity in the phase from step {p['step_start']}")
        f_before.append(float(np.mean(proto.omega_norm(omega[sel], p))))
    d = ra.disp[ra.disp["ring"] == ring1].sort_values("step")
    th = proto.paper_frame(d["theta_wall"].to_numpy())
    phi = proto.paper_frame(d["phi"].to_numpy())
    after = th >= 0
    return f_before, th[after], phi[after]


def ring_drive_of(ra) -> tuple[FitData, BoundaryMap]:
    """One analysed run's ring-driven fit data and its boundary map (FitError when the tables cannot give it)."""
    if ra.data is None or ra.disp is None or ra.disp.empty or ra.rings is None:
        raise FitError(f"{ra.name}: no displacement or ring table for the ring-1 drive")
    f_before, th, phi = ring1_history(ra)
    r1 = float(ra.disp.loc[ra.disp["ring"] == ra.disp["ring"].min(), "r_mid"].iloc[0])
    if not np.isclose(ra.data.r[0], r1, rtol=1e-9):
        raise FitError(f"{ra.name}: ring 1 (r = {r1:.5g} m) has no displacement data; the ring-1 drive needs it")
    bmap = boundary_map(ra.data.segments, f_before, th, phi)
    return ring_driven(ra.data, bmap), bmap
