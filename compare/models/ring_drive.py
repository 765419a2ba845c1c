"""The STZ model driven by ring 1's measured rotation: the wall slip taken out of the model (pure, no I/O).

The model's boundary turns with the wall, but the first ring of grains turns at about half the wall's rate in
steady flow and at 0.75 -> 0.55 of it after the reversal: the slip layer between the wall and ring 1 is then
charged to plastic strain. Here the model's domain starts at ring 1's radius r_1 instead:

- its boundary follows ring 1's MEASURED rotation history phi_1 (``BoundaryMap``). The model is rate-independent
  (eqs. 16-20 are written per radian of boundary rotation), so the history enters only as the boundary's path:
  its signed rotation at each moment. The path is parametrised by time (the DEM step), not by the wall's
  rotation: in a stop the wall is still but ring 1 is not (it creeps on or springs back), and a map from wall
  rotation to ring-1 rotation would hold the boundary there. In a stop the boundary moves as ring 1 did, a short
  drive segment of either sign in the model's protocol;
- the stress at r_1 follows from the measured torque by torque balance, s(r_1) = T / (2 pi r_1^2 H); in units
  of its steady value that is T / T_ss, so the normalised torque the fit compares with is unchanged;
- the data are rings 2..N (ring 1 is the boundary), each frame and torque sample at the boundary's accumulated
  rotation at its time.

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
    """Ring 1's rotation as the model's boundary, piecewise linear in time between knots: clock c (DEM step,
    strictly increasing), the wall's accumulated rotation x |Theta| (non-decreasing; constant in a stop) and ring
    1's signed rotation b (rad, paper frame: prepared negative, reversed positive). c_rev: the reversal's clock.
    ``at(c)`` is the boundary's accumulated rotation |b| along its path (the model's tau), ``segments()`` the
    model's protocol."""

    c: np.ndarray
    x: np.ndarray
    b: np.ndarray
    c_rev: float

    def __post_init__(self):
        c, x, b = (np.asarray(v, float) for v in (self.c, self.x, self.b))
        if c.ndim != 1 or not c.shape == x.shape == b.shape or c.size < 2:
            raise ValueError(f"BoundaryMap: knots must be three 1-d arrays of one length >= 2, got "
                             f"{c.shape}, {x.shape}, {b.shape}")
        if not np.all(np.isfinite(c) & np.isfinite(x) & np.isfinite(b)):
            raise ValueError("BoundaryMap: the knots must be finite")
        if np.any(np.diff(c) <= 0) or np.any(np.diff(x) < 0):
            raise ValueError("BoundaryMap: the clock must increase and the wall's accumulated rotation not decrease")
        if not c[0] <= self.c_rev <= c[-1]:
            raise ValueError(f"BoundaryMap: the reversal's clock {self.c_rev} is outside the knots [{c[0]}, {c[-1]}]")
        for k, v in (("c", c), ("x", x), ("b", b), ("tau", np.concatenate([[0.0], np.cumsum(np.abs(np.diff(b)))]))):
            object.__setattr__(self, k, v)

    def at(self, clock) -> np.ndarray:
        """The boundary's accumulated rotation (rad) at clock(s): the model's tau."""
        return np.interp(np.asarray(clock, float), self.c, self.tau)

    def __call__(self, theta_acc) -> np.ndarray:
        """The boundary's accumulated rotation at the wall's accumulated rotation(s). A wall rotation cannot say
        where in a stop a sample is: there it gives the stop's end (the restart); use ``at`` with the time."""
        q = np.asarray(theta_acc, float)
        i = np.clip(np.searchsorted(self.x, q, side="right") - 1, 0, self.x.size - 2)   # last knot with x <= q
        dx = self.x[i + 1] - self.x[i]
        w = np.clip((q - self.x[i]) / np.where(dx > 0, dx, 1.0), 0.0, 1.0)
        out = self.tau[i] + w * (self.tau[i + 1] - self.tau[i])
        return np.where(q >= self.x[-1], self.tau[-1], np.where(q < self.x[0], self.tau[0], out))

    @property
    def c_end(self) -> float:
        return float(self.c[-1])

    @property
    def x_end(self) -> float:
        return float(self.x[-1])

    def rate(self, c0: float, c1: float) -> float:
        """Ring 1's net rotation per wall rotation between clocks c0 < c1 (the wall turning in between)."""
        b0, b1 = np.interp([c0, c1], self.c, self.b)
        x0, x1 = np.interp([c0, c1], self.c, self.x)
        if x1 <= x0:
            raise FitError(f"BoundaryMap.rate: the wall does not turn between clocks {c0:g} and {c1:g}")
        return float(abs(b1 - b0) / (x1 - x0))

    def segments(self) -> list:
        """The model's protocol: the boundary's path as signed rotations, one per run of one sign (the model is
        rate-independent: a hold is no segment)."""
        db = np.diff(self.b)
        db = db[np.abs(db) > 1e-12 * max(float(self.tau[-1]), 1e-300)]
        out: list = []
        for d in db:
            if out and np.sign(out[-1]) == np.sign(d):
                out[-1] += float(d)
            else:
                out.append(float(d))
        return out


def _protocol(segments, f_before):
    """(|rotation| per phase, sign per phase, the reversal's index) of the wall protocol, checked."""
    lengths = [0.0 if isinstance(s, str) else abs(float(s)) for s in segments]
    signs = [0.0 if isinstance(s, str) else float(np.sign(float(s))) for s in segments]
    shear = [i for i, s in enumerate(signs) if s != 0]
    i_rev = next((i for i in shear if signs[i] != signs[shear[0]]), None)
    if i_rev is None:
        raise FitError("boundary_map: the protocol has no reversal")
    n_before = sum(1 for i in shear if i < i_rev)
    if len(f_before) != n_before:
        raise FitError(f"boundary_map: {n_before} shear phases before the reversal, {len(f_before)} rates given")
    if not all(0 < f <= 1.5 for f in f_before):
        raise FitError(f"boundary_map: ring 1 turns at {list(f_before)} of the wall before the reversal")
    return lengths, signs, i_rev


def _rate_at(k: int, step: int, xs, bs, shear) -> float:
    """Ring 1's rotation per wall rotation over the shear frame interval next to frame k (step -1: the one
    before it, +1: after), >= 0; NaN when there is none."""
    j = k + step
    if not (0 <= j < xs.size and shear[k] and shear[j]) or xs[max(j, k)] <= xs[min(j, k)]:
        return np.nan
    return max(float((bs[max(j, k)] - bs[min(j, k)]) / (xs[max(j, k)] - xs[min(j, k)])), 0.0)


def _monotone_in_shear(b: np.ndarray, shear: np.ndarray, floor: float) -> np.ndarray:
    """Ring 1's rotation made non-decreasing within each run of frames the wall drives (a running maximum: a ring
    backing up by noise while the wall drives it is no rotation the model can follow); frames in a stop as they
    are. The first run starts no lower than `floor` (ring 1 at the reversal)."""
    out, level, prev = b.copy(), floor, False
    for k in range(b.size):
        if shear[k]:
            level = max(level, b[k]) if prev else (max(floor, b[k]) if k == 0 else b[k])
            out[k], prev = level, True
        else:
            prev = False
    return out


def _stop_ends(cs, ce, x_s, fc, xs, bm, shear, b_rev) -> list:
    """Knots (clock, wall rotation, ring 1) where the wall stops and restarts: the last frame before (the next
    after) carried on to the stop at ring 1's rate over the frame interval before it (after it; the other
    side's rate when that one is missing, a hold when both are)."""
    p = int(np.searchsorted(fc, cs, side="left")) - 1        # last frame before the stop
    q = int(np.searchsorted(fc, ce, side="right"))           # first frame after it
    f_b = _rate_at(p, -1, xs, bm, shear) if p >= 0 else np.nan
    f_a = _rate_at(q, 1, xs, bm, shear) if q < fc.size else np.nan
    out = [(cs, x_s, b_rev if p < 0 else bm[p] + np.nan_to_num(f_b if np.isfinite(f_b) else f_a) * (x_s - xs[p]))]
    if q < fc.size:
        out.append((ce, x_s, bm[q] - np.nan_to_num(f_a if np.isfinite(f_a) else f_b) * (xs[q] - x_s)))
    return out


def boundary_map(segments, clocks, f_before, frame_clock, phi1_after) -> BoundaryMap:
    """The boundary's path from the protocol and ring 1's measured rotation.

    segments: the wall's signed rotation per phase or "stop" (FitData.segments, paper frame), the reversal the
    first phase of the other sign; clocks: the phases' start times and the last one's end (DEM steps, one more
    than segments; the wall turns at a constant rate within a phase). f_before: ring 1's mean rotation per wall
    rotation in each shear phase before the reversal: the tables hold no ring-1 rotation before it, only its
    angular velocity, so the rotation is linear within a phase there and a stop is a hold (the model is in its
    steady state then). frame_clock, phi1_after: the displacement frames after the reversal, their times and
    ring 1's rotation since the reversal (paper frame). After the reversal the path goes through every frame,
    non-decreasing while the wall drives (``_monotone_in_shear``) and as measured in a stop, where ring 1 creeps
    on or springs back with the wall still; a stop's ends lie between frames (``_stop_ends``)."""
    lengths, signs, i_rev = _protocol(segments, f_before)
    clocks = np.asarray(clocks, float)
    if clocks.shape != (len(segments) + 1,) or np.any(np.diff(clocks) < 0):
        raise FitError(f"boundary_map: {clocks.size} phase clocks for {len(segments)} phases, or not in order; give "
                       "each phase's start step and the last one's end")
    x_acc = np.concatenate([[0.0], np.cumsum(lengths)])
    knots, fs = {clocks[0]: (0.0, 0.0)}, iter(f_before)
    for i in range(i_rev):
        b = knots[max(knots)][1] + (signs[i] * lengths[i] * next(fs) if signs[i] else 0.0)
        knots[clocks[i + 1]] = (x_acc[i + 1], b)
    b_rev = knots[clocks[i_rev]][1]
    fc, ph = np.asarray(frame_clock, float), np.asarray(phi1_after, float)
    if fc.ndim != 1 or fc.shape != ph.shape or fc.size < 2 or np.any(np.diff(fc) <= 0) or fc[0] < clocks[i_rev]:
        raise FitError("boundary_map: the frames after the reversal must be >= 2, at increasing times from the "
                       "reversal on, one ring-1 rotation each")
    xs = np.interp(fc, clocks, x_acc)
    stops = [(clocks[i], clocks[i + 1], x_acc[i]) for i in range(i_rev, len(segments)) if signs[i] == 0]
    shear = ~np.any([(fc >= cs) & (fc <= ce) for cs, ce, _ in stops], axis=0) if stops else np.ones(fc.size, bool)
    bm = _monotone_in_shear(b_rev + ph, shear, b_rev)
    for cs, ce, x_s in stops:
        knots.update({ck: (xk, bk) for ck, xk, bk in _stop_ends(cs, ce, x_s, fc, xs, bm, shear, b_rev)})
    knots.update({ck: (xk, bk) for ck, xk, bk in zip(fc, xs, bm)})       # a frame at a stop's end is measured
    cs_ = np.array(sorted(k for k in knots if k <= fc[-1]))
    xb = np.array([knots[k] for k in cs_])
    return BoundaryMap(cs_, xb[:, 0], xb[:, 1], c_rev=float(clocks[i_rev]))


def ring_driven(data: FitData, bmap: BoundaryMap, frame_clock, torque_clock=None) -> FitData:
    """The fit's data with the model's domain [r_1, r_out] driven by ring 1's rotation: ring 1 (data.r[0]) is
    the boundary, rings 2..N the data, the model's protocol the boundary's path and each frame (frame_clock,
    one per data.theta) and torque sample (torque_clock, one per data.torque_theta_acc) sampled at the
    boundary's accumulated rotation at its time; the torque (normalised, torque balance at r_1) kept up to the
    path's end."""
    r1 = float(data.r[0])
    if data.r.size < 4:
        raise FitError(f"ring_driven: {data.r.size} rings; ring 1 is the boundary and the fit needs 3 more")
    frame_clock = np.asarray(frame_clock, float)
    if frame_clock.shape != data.theta.shape:
        raise FitError(f"ring_driven: {frame_clock.size} frame times for {data.theta.size} frames")
    t_rev_b = float(bmap.at(bmap.c_rev))
    tq_x = tq = None
    if data.torque_theta_acc is not None:
        torque_clock = np.asarray(torque_clock if torque_clock is not None else [], float)
        if torque_clock.shape != data.torque_theta_acc.shape:
            raise FitError(f"ring_driven: {torque_clock.size} torque times for {data.torque_theta_acc.size} samples")
        inside = torque_clock <= bmap.c_end
        tq_x, tq = bmap.at(torque_clock[inside]), data.torque_norm[inside]
    return dataclasses.replace(data, cell=stz.CouetteCell(r_in=r1, r_out=data.cell.r_out),
                               segments=bmap.segments(), t_rev=t_rev_b, theta=bmap.at(frame_clock) - t_rev_b,
                               r=data.r[1:], u=data.u[:, 1:], torque_theta_acc=tq_x, torque_norm=tq)


def ring1_history(ra) -> tuple[list, np.ndarray, np.ndarray]:
    """From one analysed run: ring 1's mean rotation per wall rotation in each shear phase before the reversal
    (the rings table's omega), and the displacement frames' steps and ring 1's rotation since the reversal
    (the displacement table, paper frame)."""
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
    return f_before, d["step"].to_numpy(), proto.paper_frame(d["phi"].to_numpy())


def sample_clocks(ra) -> tuple[np.ndarray, np.ndarray | None]:
    """The steps of the fit data's frames and torque samples (``compare.study.analysis.fit_data``: the frames
    where the wall has turned since the reversal, the torque from the phase before it on)."""
    proto = ra.proto
    th = proto.paper_frame(ra.disp.groupby("step")["theta_wall"].first())
    frames = th.index.to_numpy()[th.to_numpy() > 0]
    tq = None
    if ra.data.torque_theta_acc is not None:
        steps = np.sort(ra.torque["step"].to_numpy())
        tq = steps[steps > proto.phase_before["step_start"]]
    return frames, tq


def ring_drive_of(ra) -> tuple[FitData, BoundaryMap]:
    """One analysed run's ring-driven fit data and its boundary map (FitError when the tables cannot give it)."""
    if ra.data is None or ra.disp is None or ra.disp.empty or ra.rings is None:
        raise FitError(f"{ra.name}: no displacement or ring table for the ring-1 drive")
    f_before, steps, phi = ring1_history(ra)
    r1 = float(ra.disp.loc[ra.disp["ring"] == ra.disp["ring"].min(), "r_mid"].iloc[0])
    if not np.isclose(ra.data.r[0], r1, rtol=1e-9):
        raise FitError(f"{ra.name}: ring 1 (r = {r1:.5g} m) has no displacement data; the ring-1 drive needs it")
    phases = ra.proto.phases
    clocks = [p["step_start"] for p in phases] + [phases[-1]["step_end"]]
    bmap = boundary_map(ra.data.segments, clocks, f_before, steps, phi)
    return ring_driven(ra.data, bmap, *sample_clocks(ra)), bmap
