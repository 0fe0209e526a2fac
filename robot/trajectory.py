"""The controller's motion along a program: how long each move takes and how fast the TCP goes, with
the arm's acceleration and jerk limits and the blending of the accuracy level A= (mm, mm/s, s).

The model (its limits are provisional values of the robot TOML's [motion], RobotModel.motion):
- A straight move's speed changes are jerk-limited S-curves. From v0 to v1 the acceleration rises
  at the jerk j to at most a and falls back to zero: dv = |v1 - v0| takes T(dv) = dv/a + a/j when
  dv >= a^2/j, else 2 sqrt(dv/j), over (v0 + v1)/2 T (the curve is point-symmetric). A move cruises
  at its S= or, when it is too short for that, at the highest speed its ramps allow.
- Blending (A=k, zone r_k mm): the TCP leaves the line d = min(r_k, L_in/2, L_out/2) before the target
  and rejoins the next line d after it, on the circular arc tangent to both: radius R = d/tan(phi/2)
  for a turn by phi, length R phi. At the arc's middle (the junction) the speed is at most sqrt(a R)
  (centripetal acceleration a). An exact stop (A=kP), a dwell, a wait, a joint move and the program's
  end stop the TCP at the target.
- A move runs from the middle of one blend to the middle of the next (half an arc, the straight part,
  half an arc): one S-curve from its entry to its exit speed through its cruise. Junction speeds are
  the fastest the limits allow: a move reaches from its entry speed only what one S-curve over its
  length reaches (forward pass), and can brake to its exit speed (backward).
- Joint moves go rest to rest: each joint follows the same kind of profile to R= x its top speed at
  its acceleration limit (jerk: the same smoothing time a/j), and the move takes its slowest joint's.
So a move from rest to rest that cruises takes L/v + v/a + a/j (dv >= a^2/j): the time-optimal
jerk-limited profile, which the tests check against ruckig.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot.model import (
    DEFAULT_ACCEL_LEVELS,
    DEFAULT_ACCURACY_MM,
    DEFAULT_JOINT_ACCEL,
    DEFAULT_MAX_SPEED,
    DEFAULT_TCP_ACCEL,
    DEFAULT_TCP_JERK,
    RobotModel,
)
from robot.reductions import row_norm

#: Blending: turns below this (rad) are straight on, with no speed limit of their own.
STRAIGHT_RAD = 1e-9
#: The cruise speed of a move too short for its S=: found by bisection to this many halvings.
BISECTIONS = 48


def ramp_seconds(dv: np.ndarray, a: np.ndarray | float, j: np.ndarray | float) -> np.ndarray:
    """Seconds of a jerk-limited speed change by dv (mm/s; its sign ignored) at acceleration a (mm/s^2)
    and jerk j (mm/s^3), from and to zero acceleration."""
    dv = np.abs(np.asarray(dv, dtype=float))
    return np.where(dv * j >= a * a, dv / a + a / j, 2.0 * np.sqrt(dv / j))


def ramp_mm(v0: np.ndarray, v1: np.ndarray, a, j) -> np.ndarray:
    """Distance (mm) of the jerk-limited change from v0 to v1 (mm/s): their mean times its time."""
    return 0.5 * (np.asarray(v0) + np.asarray(v1)) * ramp_seconds(np.asarray(v1) - np.asarray(v0), a, j)


def reach(v0: np.ndarray, dist: np.ndarray, a, j) -> np.ndarray:
    """The highest speed (mm/s) one S-curve from v0 (mm/s, zero acceleration) reaches within dist (mm)."""
    v0 = np.asarray(v0, dtype=float)
    dist = np.maximum(np.asarray(dist, dtype=float), 0.0)
    # dv <= a^2/j: (2 v0 + dv) sqrt(dv/j) = dist; with x = sqrt(dv): x^3 + p x - q = 0, p = 2 v0, q = dist sqrt(j),
    # whose one real root (p > 0) is 2 sqrt(p/3) sinh(asinh(3q/(2p) sqrt(3/p)) / 3) (no cancellation as Cardano's)
    p = 2.0 * v0
    q = dist * np.sqrt(j)
    safe = np.where(p > 0, p, 1.0)
    x = np.where(
        p > 0,
        2.0 * np.sqrt(safe / 3.0) * np.sinh(np.arcsinh(1.5 * q / safe * np.sqrt(3.0 / safe)) / 3.0),
        np.cbrt(q),
    )
    dv_small = x * x
    # dv >= a^2/j: dv^2/(2a) + dv (v0/a + a/(2j)) + v0 a/j - dist = 0, its positive root (stable form)
    b = v0 / a + a / (2.0 * j)
    c = v0 * a / j - dist
    disc = np.sqrt(np.maximum(b * b - 2.0 * c / a, 0.0))
    dv_large = np.where(c < 0, -2.0 * c / (b + disc), 0.0)
    return v0 + np.where(dv_small * j <= a * a, dv_small, dv_large)


def cruise(v0: np.ndarray, v1: np.ndarray, vmax: np.ndarray, length: np.ndarray, a, j) -> np.ndarray:
    """The cruise speed (mm/s) of moves of straight length (mm) from v0 to v1 under vmax: vmax when both
    ramps fit, else the speed at which they just do (by bisection; at least max(v0, v1))."""
    v0, v1, vmax, length = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (v0, v1, vmax, length)))
    a_, j_ = np.broadcast_to(a, v0.shape), np.broadcast_to(j, v0.shape)
    vc = vmax.copy()
    short = ramp_mm(v0, vmax, a_, j_) + ramp_mm(vmax, v1, a_, j_) > length
    if short.any():
        lo = np.maximum(v0[short], v1[short])
        hi = np.maximum(vmax[short], lo)
        aa, jj, ll, w0, w1 = a_[short], j_[short], length[short], v0[short], v1[short]
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            fits = ramp_mm(w0, mid, aa, jj) + ramp_mm(mid, w1, aa, jj) <= ll
            lo = np.where(fits, mid, lo)
            hi = np.where(fits, hi, mid)
        vc[short] = lo
    return vc


def move_seconds_straight(v0, v1, vmax, length, a, j) -> tuple[np.ndarray, np.ndarray]:
    """(seconds, cruise speed) of straight moves of `length` mm from v0 to v1 (mm/s) under vmax."""
    vc = cruise(v0, v1, vmax, length, a, j)
    d = ramp_mm(v0, vc, a, j) + ramp_mm(vc, v1, a, j)
    flat = np.maximum(np.asarray(length) - d, 0.0)
    t = (
        ramp_seconds(vc - v0, a, j)
        + ramp_seconds(vc - v1, a, j)
        + np.where(vc > 0, flat / np.where(vc > 0, vc, 1.0), 0.0)
    )
    return np.where(np.asarray(length) > 0, t, 0.0), vc


@dataclass(frozen=True)
class MotionLimits:
    """The arm's limits for the motion model: TCP acceleration (mm/s^2) and jerk (mm/s^3), the joints'
    acceleration (6,) deg/s^2 and top speed (6,) deg/s, the zone of each accuracy level A=1..8 (mm)
    and the acceleration factor of each level AC=0..3."""

    accel: float
    jerk: float
    joint_accel: np.ndarray
    joint_speed: np.ndarray
    accuracy_mm: tuple[float, ...]
    accel_levels: tuple[float, ...]

    @property
    def smoothing_s(self) -> float:
        """The time (s) the acceleration takes to build up at the jerk limit: a/j."""
        return self.accel / self.jerk

    @classmethod
    def of(cls, model: RobotModel) -> "MotionLimits":
        """The limits of a robot model (its TOML's [motion] and [joints] max_speed)."""
        return cls(
            float(model.tcp_accel),
            float(model.tcp_jerk),
            np.asarray(model.joint_accel, dtype=float),
            np.asarray(model.joint_max_speed, dtype=float),
            tuple(model.accuracy_mm),
            tuple(model.accel_levels),
        )

    @classmethod
    def default(cls) -> "MotionLimits":
        """The placeholder limits of robot.model (a robot model without a [motion] section)."""
        return cls(
            DEFAULT_TCP_ACCEL,
            DEFAULT_TCP_JERK,
            np.array(DEFAULT_JOINT_ACCEL),
            np.array(DEFAULT_MAX_SPEED),
            DEFAULT_ACCURACY_MM,
            DEFAULT_ACCEL_LEVELS,
        )

    def level(self, zone_mm: np.ndarray) -> np.ndarray:
        """The accuracy level a requested zone (mm; negative: an exact stop) is written as: the tightest
        level whose zone holds it (1..8), 0 for an exact stop."""
        zone = np.asarray(zone_mm, dtype=float)
        lv = np.searchsorted(np.asarray(self.accuracy_mm), zone, side="left") + 1
        return np.where(zone < 0, 0, np.minimum(lv, 8))

    def zone_mm(self, level: np.ndarray) -> np.ndarray:
        """The blend zone (mm) of accuracy levels (1..8; 0 an exact stop: 0 mm)."""
        level = np.asarray(level, dtype=int)
        zones = np.concatenate([[0.0], self.accuracy_mm])
        return zones[np.clip(level, 0, 8)]

    def blend_zone(self, zone_mm: np.ndarray) -> np.ndarray:
        """The zone (mm) the controller blends within for requested zones (mm; negative: an exact stop):
        that of the accuracy level each is written as (0 for an exact stop)."""
        return self.zone_mm(self.level(zone_mm))

    def accel_scale(self, ac: np.ndarray) -> np.ndarray:
        """The acceleration factor of AC= levels 0..3."""
        return np.asarray(self.accel_levels)[np.clip(np.asarray(ac, dtype=int), 0, 3)]


@dataclass(frozen=True)
class MoveProfile:
    """The motion of a program's moves (M,), in execution order: each move's seconds (from the target
    before; the first 0), the program time (s) at which it starts (dwells included), the speed at its
    start and end junctions and its cruise speed (mm/s; 0 for joint moves), its length on the blended
    path (mm: from the middle of one blend to the middle of the next), its acceleration and jerk
    (mm/s^2, mm/s^3) and whether it is a joint move."""

    seconds: np.ndarray
    start_s: np.ndarray
    v_in: np.ndarray
    v_out: np.ndarray
    v_cruise: np.ndarray
    length_mm: np.ndarray
    accel: np.ndarray
    jerk: np.ndarray
    joint: np.ndarray

    @property
    def total_s(self) -> float:
        return float(self.seconds.sum())

    def state(self, moves: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance mm along the move from its start, speed mm/s, acceleration mm/s^2) of straight moves
        `moves` (K,) at `tau` (K,) s after each one's start (clipped to the move)."""
        moves = np.asarray(moves, dtype=np.intp)
        tau = np.clip(np.asarray(tau, dtype=float), 0.0, self.seconds[moves])
        v0, v1, vc = self.v_in[moves], self.v_out[moves], self.v_cruise[moves]
        a, j, length = self.accel[moves], self.jerk[moves], self.length_mm[moves]
        t_up = ramp_seconds(vc - v0, a, j)
        d_up = ramp_mm(v0, vc, a, j)
        flat = np.maximum(length - d_up - ramp_mm(vc, v1, a, j), 0.0)
        t_flat = np.where(vc > 0, flat / np.where(vc > 0, vc, 1.0), 0.0)
        s = np.empty_like(tau)
        v = np.empty_like(tau)
        acc = np.zeros_like(tau)
        up, down = tau <= t_up, tau > t_up + t_flat  # the phases: ramp up, cruise, ramp down
        mid = ~up & ~down
        r = _ramp_state(v0[up], vc[up], tau[up], a[up], j[up])
        s[up], v[up], acc[up] = r
        s[mid], v[mid] = d_up[mid] + vc[mid] * (tau[mid] - t_up[mid]), vc[mid]
        r = _ramp_state(vc[down], v1[down], tau[down] - t_up[down] - t_flat[down], a[down], j[down])
        s[down], v[down], acc[down] = d_up[down] + flat[down] + r[0], r[1], r[2]
        return np.minimum(s, length), v, acc


def _ramp_state(v0, v1, tau, a, j) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(distance mm, speed mm/s, acceleration mm/s^2) at tau s into the S-curve from v0 to v1."""
    dv = np.abs(v1 - v0)
    sign = np.where(v1 >= v0, 1.0, -1.0)
    ap = np.minimum(a, np.sqrt(dv * j))  # the peak acceleration: a, or less for a small change
    tj = np.where(ap > 0, ap / j, 0.0)
    ta = np.where(ap > 0, dv / np.where(ap > 0, ap, 1.0) - tj, 0.0)
    T = 2.0 * tj + ta
    tau = np.clip(tau, 0.0, T)
    r = T - tau
    g = np.where(
        tau <= tj,
        0.5 * j * tau**2,
        np.where(tau <= tj + ta, 0.5 * ap * tj + ap * (tau - tj), dv - 0.5 * j * r**2),
    )
    G = np.where(
        tau <= tj,
        j * tau**3 / 6.0,
        np.where(
            tau <= tj + ta,
            j * tj**3 / 6.0 + 0.5 * ap * tj * (tau - tj) + 0.5 * ap * (tau - tj) ** 2,
            0.5 * dv * T - (dv * r - j * r**3 / 6.0),
        ),
    )
    acc = np.where(tau <= tj, j * tau, np.where(tau <= tj + ta, ap, j * r))
    return v0 * tau + sign * G, v0 + sign * g, sign * acc


def blends(xyz: np.ndarray, zone_mm: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The blend at each target of a run of straight moves: (d mm: where the arc leaves the line before
    the target and joins the next, R mm: the arc's radius (inf straight on), phi rad: the turn), (M,)
    each; targets with stop True (and the first and last) are reached exactly (d 0)."""
    xyz = np.asarray(xyz, dtype=float)
    m = len(xyz)
    d = np.zeros(m)
    R = np.full(m, np.inf)
    phi = np.zeros(m)
    if m < 3:
        return d, R, phi
    u = np.diff(xyz, axis=0)
    L = row_norm(u)
    u /= np.where(L > 0, L, 1.0)[:, None]  # the unit directions, in place of the steps
    turn = np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0)
    del u
    np.arccos(turn, out=turn)  # at targets 1..m-2
    inner = np.minimum(np.minimum(np.asarray(zone_mm, dtype=float)[1:-1], 0.5 * L[:-1]), 0.5 * L[1:])
    inner = np.where(np.asarray(stop, dtype=bool)[1:-1] | (L[:-1] <= 0) | (L[1:] <= 0), 0.0, np.maximum(inner, 0.0))
    bend = turn > STRAIGHT_RAD
    half = np.tan(0.5 * np.where(bend, turn, 1.0))
    R[1:-1] = np.where(bend & (inner > 0), inner / half, np.where(bend, 0.0, np.inf))
    d[1:-1] = np.where(bend, inner, 0.0)
    phi[1:-1] = np.where(bend, turn, 0.0)
    return d, R, phi


def standstill(stop: np.ndarray, joint: np.ndarray) -> np.ndarray:
    """Where the TCP stands still (M,): at the targets stop (M,) marks, at both ends of each joint move
    (joint (M,)), at the program's first and last targets (a new array)."""
    still = np.asarray(stop, dtype=bool).copy()
    if not len(still):
        return still
    still |= joint  # a joint move stops the TCP at both its ends
    still[:-1] |= joint[1:]
    still[0] = still[-1] = True
    return still


def profile(
    xyz: np.ndarray,
    q: np.ndarray,
    speed: np.ndarray,
    joint: np.ndarray,
    zone_mm: np.ndarray,
    stop: np.ndarray,
    limits: MotionLimits,
    accel_scale: np.ndarray | None = None,
    dwell_before: np.ndarray | None = None,
) -> MoveProfile:
    """The motion of M moves in execution order: TCP targets xyz (M,3) mm, joints q (M,6) deg, speed
    (M,) mm/s (S=) or percent (R=, joint (M,) True), each target's blend zone (M,) mm (0: exact), stop
    (M,) True where the TCP must stand still at the target (a dwell, wait or signal that stops it, the
    program's end), accel_scale (M,) the AC= factor of each move, dwell_before (M,) s spent standing
    before each move (DELAY), for the program time of each move's start. See the module doc."""
    xyz = np.asarray(xyz, dtype=float)
    m = len(xyz)
    if m == 0:
        z = np.zeros(0)
        return MoveProfile(z, z, z, z, z, z, z, z, np.zeros(0, dtype=bool))
    joint = np.asarray(joint, dtype=bool)
    speed = np.asarray(speed, dtype=float)
    scale = np.ones(m) if accel_scale is None else np.asarray(accel_scale, dtype=float)
    acc = limits.accel * scale
    jerk = limits.jerk * scale  # the smoothing time a/j stays the level's
    stop = standstill(stop, joint)
    L = np.zeros(m)
    L[1:] = row_norm(np.diff(xyz, axis=0))
    vmax = np.where(joint | ~np.isfinite(speed), 0.0, np.maximum(speed, 0.0))
    d, R, phi = blends(xyz, np.asarray(zone_mm, dtype=float), stop)
    # the junction at target i joins move i (ending there) and move i+1: both must be straight
    d = np.where(stop, 0.0, d)
    limit = np.zeros(m)
    limit[:-1] = np.minimum(vmax[:-1], vmax[1:])
    a_j = np.minimum(acc, np.append(acc[1:], acc[-1]))
    with np.errstate(invalid="ignore"):
        centripetal = np.sqrt(a_j * np.where(np.isfinite(R), R, np.inf))
    limit = np.where(stop, 0.0, np.minimum(limit, centripetal))
    arc = np.where(np.isfinite(R) & (phi > 0), np.where(np.isfinite(R), R, 0.0) * phi, 0.0)  # the arc at target i
    length = np.zeros(m)  # move i: half the arc at target i-1, the straight part, half the arc at target i
    length[1:] = np.maximum(L[1:] - d[:-1] - d[1:], 0.0) + 0.5 * (arc[:-1] + arc[1:])
    del L, d, R, phi, a_j, centripetal, arc  # (a long program's per-move arrays: not held while solving)
    u = _junction_speeds(limit, length, acc, jerk)
    del limit
    v_in = np.zeros(m)
    v_in[1:] = u[:-1]
    t_lin, vc = move_seconds_straight(v_in, u, vmax, length, acc, jerk)
    seconds = np.where(joint, 0.0, t_lin)
    seconds[0] = 0.0
    if joint[1:].any():
        seconds[1:] = np.where(joint[1:], _joint_seconds(q, speed, joint, limits, scale), seconds[1:])
    dwell = np.zeros(m) if dwell_before is None else np.asarray(dwell_before, dtype=float)
    start = np.concatenate([[0.0], np.cumsum(seconds)[:-1]]) + np.cumsum(dwell)
    for v in (v_in, u, vc, length):  # a joint move has no TCP speed profile (in place: these are this call's)
        v[joint] = 0.0
    return MoveProfile(
        seconds=seconds,
        start_s=start,
        v_in=v_in,
        v_out=u,
        v_cruise=vc,
        length_mm=length,
        accel=acc,
        jerk=jerk,
        joint=joint,
    )


def _junction_speeds(limit: np.ndarray, length: np.ndarray, acc: np.ndarray, jerk: np.ndarray) -> np.ndarray:
    """The fastest junction speeds (M,) mm/s under their limits such that every move's length
    (length[i]: the move ending at junction i, mm) holds the S-curve from its entry to its exit speed.

    Start from the constant-acceleration bound (closed form: in v^2 the passes are min-plus
    recurrences, v_i^2 <= v_{i-1}^2 + 2 a s_i, solved with cumulative sums), which the S-curve can only
    lower; then lower the junctions that a neighbour's S-curve cannot reach, sweep by sweep, touching
    only the neighbours of what changed (a ramp over k moves takes k sweeps)."""
    # (in place where the formula allows: a long program's per-move arrays, the same operations)
    u2 = limit**2
    gain = 2.0 * acc * length
    B = np.cumsum(gain)
    u2 -= B  # forward: v_i^2 <= min_k (v_k^2 + sum of gains k+1..i) = B_i + running min of (v^2 - B)
    np.minimum.accumulate(u2, out=u2)
    u2 += B
    del B
    back = np.concatenate([gain[1:], [0.0]])[::-1]
    del gain
    Bb = np.cumsum(back)
    del back
    u2 = u2[::-1] - Bb  # backward: the same, from the end
    np.minimum.accumulate(u2, out=u2)
    u2 += Bb
    del Bb
    u = np.sqrt(np.maximum(u2[::-1], 0.0))
    del u2
    n = len(u)
    tol = 1e-9 * (1.0 + float(limit.max(initial=0.0)))
    # only a junction faster than a neighbour can be out of that neighbour's S-curve reach (equal speeds
    # always are): check those first, then the neighbours of whatever was lowered (sorted, distinct)
    fw = np.flatnonzero(u[1:] > u[:-1]) + 1  # junctions checked against the one before
    bw = np.flatnonzero(u[:-1] > u[1:])  # and against the one after
    while fw.size or bw.size:
        new = reach(u[fw - 1], length[fw], acc[fw], jerk[fw])
        low = new < u[fw] - tol
        u[fw[low]] = new[low]
        new = reach(u[bw + 1], length[bw + 1], acc[bw + 1], jerk[bw + 1])
        low_b = new < u[bw] - tol
        u[bw[low_b]] = new[low_b]
        changed = np.union1d(fw[low], bw[low_b])
        fw = changed[changed < n - 1] + 1
        bw = changed[changed > 0] - 1
    return u


def _joint_seconds(q, pct, joint, limits: MotionLimits, scale) -> np.ndarray:
    """Seconds (M-1,) of the joint moves into targets 1..M-1 (0 for the others): rest to rest, each
    joint at R= x its top speed and its acceleration limit, the slowest joint's time."""
    q = np.asarray(q, dtype=float)
    k = np.flatnonzero(joint[1:]) + 1
    out = np.zeros(len(q) - 1)
    if not k.size:
        return out
    dq = np.abs(q[k] - q[k - 1])
    vmax = (np.asarray(pct, dtype=float)[k, None] / 100.0) * limits.joint_speed[None, :]
    a = limits.joint_accel[None, :] * np.asarray(scale, dtype=float)[k, None]
    jj = a / limits.smoothing_s
    ok = np.isfinite(dq)
    t, _ = move_seconds_straight(0.0, 0.0, vmax, np.where(ok, dq, 0.0), a, jj)
    out[k - 1] = np.where(ok, t, 0.0).max(axis=1)
    return out
