"""The bead along the path: the screw's flow against the robot's speed, and screw speeds that follow it.

Where the robot slows (every start, stop and sharp corner: robot.trajectory) a screw at one speed lays
more material per millimetre: the bead swells. The screw's own response is not instant either: its
melt flow q follows the commanded flow u as a first-order lag, tau dq/dt + q = u (tau: the provisional
[extruder] response_s). robohm plans the screw's command in steps timed to the robot's motion:

- The wanted flow is the bead's section times the TCP speed, q*(t) = A v(t). Over each step the command
  delivers what the bead needs and leads the lag (the flow's change over the step times tau, as
  pressure advance does): u_k = (dV*_k + tau dq*_k) / dt, since the lag delivers u dt - tau dq in a
  step. Braking hard, that lead reverses the screw for a moment; beyond the screw's top speed either
  way, a step's volume is carried to the next. Steps within step_tolerance of the one before merge
  into one (a straight track is one step).
- The nozzle: melt a suck-back draws back must be pushed back before more leaves, so what leaves is the
  running maximum of what the screw has delivered. Each segment's prime dwell (the robot waits after
  switching the extruder on) refills what the last suck-back drew back: its mirror command.

simulate_flow integrates the lag exactly for piecewise-constant commands; bead_along gives the
deposited section along the path, as a fraction of its nominal section.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robot.trajectory import MotionLimits, MoveProfile, profile, ramp_seconds

#: After a change of the screw's command the bead is sampled at these multiples of its response time.
SETTLE = np.array([0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0])


def segment_motion(points: np.ndarray, speed: np.ndarray, zone_mm: float, limits: MotionLimits) -> MoveProfile:
    """The motion of one work segment as the robot program runs it: from rest at points[0] through
    points[1:] (K+1,3 mm) at speed (K,) mm/s, blending within zone_mm inside, an exact stop at the end."""
    n = len(points)
    sp = np.concatenate([[0.0], np.asarray(speed, dtype=float)])
    zone = np.full(n, float(zone_mm))
    stop = np.zeros(n, dtype=bool)
    stop[[0, -1]] = True
    return profile(points, np.zeros((n, 6)), sp, np.zeros(n, dtype=bool), zone, stop, limits)


def arrival_times(
    points: np.ndarray, speed: np.ndarray, runs: list[tuple[int, int]], zone_mm: float, limits: MotionLimits
) -> list[np.ndarray]:
    """For work runs (a, b) of a path (moves into points a..b-1 from a-1), the seconds from each run's
    start of motion at which the robot reaches its points a..b-1, as segment_motion runs them: one
    vectorised profile of every run laid end to end (the step between runs a joint move of no length)."""
    if not runs:
        return []
    idx = np.concatenate([np.arange(a - 1, b) for a, b in runs])
    first = np.cumsum([0] + [b - a + 1 for a, b in runs])[:-1]
    n = len(idx)
    sp = np.round(np.asarray(speed, dtype=float)[idx], 1)
    joint = np.zeros(n, dtype=bool)
    joint[first] = True  # into each run's start: not a move of the robot's deposit
    stop = np.zeros(n, dtype=bool)
    stop[first] = True
    stop[np.append(first[1:], n) - 1] = True
    prof = profile(
        points[idx], np.zeros((n, 6)), np.where(joint, 100.0, sp), joint, np.full(n, float(zone_mm)), stop, limits
    )
    t = np.cumsum(prof.seconds)
    return [t[f + 1 : f + 1 + (b - a)] - t[f] for f, (a, b) in zip(first, runs)]


@dataclass(frozen=True)
class SegmentFlow:
    """One deposit segment's screw command, timed from the moment the robot switches the extruder on:
    step start times (K+1,) s (the last entry: the end of the last step) and commanded flows (K,) mm^3/s
    (negative: the screw reversed). motion_s: when the robot starts moving and when it stops (s)."""

    times: np.ndarray
    flows: np.ndarray
    motion_s: tuple[float, float]


def follow_steps(
    prof: MoveProfile, area: np.ndarray, tau: float, step_s: float, tolerance: float, max_flow: float = np.inf
) -> tuple[np.ndarray, np.ndarray]:
    """The command steps that keep the bead's section along a segment's motion: (times (K+1,) s from the
    start of the motion, flows (K,) mm^3/s, at most max_flow: the screw's top speed). area (M,): the
    nominal section (mm^2) of each move."""
    grid = motion_grid(prof, step_s)
    vol, q = wanted(prof, area, grid)
    dt = np.diff(grid)
    u = (np.diff(vol) + tau * np.diff(q)) / np.where(dt > 0, dt, 1.0)
    u = _carried(u * dt, dt, max_flow) / np.where(dt > 0, dt, 1.0)
    # a new step where the command leaves its band (bands tolerance x the cruise flow wide): a cruise is
    # one step; each merged step keeps its volume
    nominal = max(float(np.max(area * np.where(prof.v_cruise > 0, prof.v_cruise, 0.0))), 1e-12)
    band = np.round(u / (tolerance * nominal)) if tolerance > 0 else u
    starts = np.flatnonzero(np.concatenate([[True], band[1:] != band[:-1]]))
    volume = np.add.reduceat(u * dt, starts)
    span = np.add.reduceat(dt, starts)
    times = np.append(grid[starts], grid[-1])
    return times, volume / span


def motion_grid(prof: MoveProfile, step_s: float) -> np.ndarray:
    """Times (s from the motion's start, sorted) that follow a segment's motion: each move's start, its
    speed ramps cut into pieces of at most step_s, the start and end of its cruise, and the end."""
    ends = np.cumsum(prof.seconds)
    k = np.arange(1, len(ends))
    t0 = ends[k] - prof.seconds[k]
    v0, v1, vc, a, j = prof.v_in[k], prof.v_out[k], prof.v_cruise[k], prof.accel[k], prof.jerk[k]
    t_up = ramp_seconds(vc - v0, a, j)
    t_dn = ramp_seconds(vc - v1, a, j)
    t_flat = np.maximum(prof.seconds[k] - t_up - t_dn, 0.0)
    n_up = np.ceil(t_up / step_s).astype(int)
    n_dn = np.ceil(t_dn / step_s).astype(int)

    def pieces(start, span, n):
        idx = np.repeat(np.arange(len(n)), n)
        within = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        return start[idx] + span[idx] * within / np.maximum(n[idx], 1)

    t = np.concatenate([t0, pieces(t0, t_up, n_up), t0 + t_up, pieces(t0 + t_up + t_flat, t_dn, n_dn), [ends[-1]]])
    t = np.sort(t)
    return t[np.concatenate([[True], np.diff(t) > 1e-9])]


def _carried(volume: np.ndarray, dt: np.ndarray, max_flow: float) -> np.ndarray:
    """Step volumes (K,) mm^3 held to the screw's top speed either way (+-max_flow x dt): what a step
    cannot deliver is carried to the next steps, and what is still carried at the end to the steps
    before it (a slow screw must ease off before the stop), so the total stays. (Braking to a stop,
    the lead reverses the screw for a moment: the melt in the nozzle stops sooner.)"""
    top = max_flow * dt
    out = np.clip(volume, -top, top)
    bad = np.flatnonzero(out != volume)
    if not bad.size:
        return out
    carry, k, n = 0.0, int(bad[0]), len(volume)
    while k < n:  # only from the first clipped step on, and only while something is carried
        want = volume[k] + carry
        out[k] = min(max(want, -top[k]), top[k])
        carry = want - out[k]
        if abs(carry) < 1e-12:
            nxt = bad[bad > k]
            if not nxt.size:
                break
            k = int(nxt[0])
            continue
        k += 1
    k = n - 1
    while abs(carry) > 1e-12 and k >= 0:  # what the last steps could not take back: earlier steps give it up
        want = out[k] + carry
        out[k] = min(max(want, -top[k]), top[k])
        carry = want - out[k]
        k -= 1
    return out


def _refill(volume: float, prime_s: float, tau: float, step_s: float, max_flow: float) -> tuple[np.ndarray, np.ndarray]:
    """The prime's command (step start times (K,) s from the extruder's enable, flows (K,) mm^3/s; the
    last step lasts until the prime ends): push `volume` (mm^3) back into the nozzle, the delivery
    rising and settling smoothly (C(t) = V (3x^2 - 2x^3) over 80 % of the prime, with the lag's lead),
    so no melt is still on its way when the robot starts. Without a volume (or a prime), the screw
    stands."""
    if not (volume > 0 and prime_s > 0):
        return np.array([0.0]), np.zeros(1)
    span = 0.8 * prime_s
    grid = np.append(np.arange(0.0, span, step_s), span)
    x = grid / span
    c = volume * (3.0 * x**2 - 2.0 * x**3)
    q = volume * 6.0 * x * (1.0 - x) / span
    dt = np.diff(grid)
    u = _carried(np.diff(c) + tau * np.diff(q), dt, max_flow) / dt
    return grid, np.append(u, 0.0)  # the steps, then the screw standing until the prime ends


def wanted(prof: MoveProfile, area: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bead's wanted cumulative volume (mm^3) and flow (mm^3/s) at times t (s from the motion's start):
    the nominal section of each move times the distance run and the speed."""
    k, s, v = _along(prof, t)
    return _run(prof, area, k, s), area[k] * v


def _run(prof: MoveProfile, per_mm: np.ndarray, k: np.ndarray, s: np.ndarray) -> np.ndarray:
    """per_mm (M,) of each move (a section mm^2, or 1 for the distance) summed along the motion up to s mm
    into moves k: the moves before in full, then s of move k."""
    return np.concatenate([[0.0], np.cumsum(per_mm[1:] * prof.length_mm[1:])])[k - 1] + per_mm[k] * s


def _along(prof: MoveProfile, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(move, distance into it mm, speed mm/s) at times t (s from the motion's start; move 0 is the start
    point, so every time falls in a move 1..M-1)."""
    ends = np.cumsum(prof.seconds)
    k = np.clip(np.searchsorted(ends, t, side="right"), 1, len(ends) - 1)
    s, v, _ = prof.state(k, t - (ends[k] - prof.seconds[k]))
    return k, s, v


def simulate_flow(times: np.ndarray, flows: np.ndarray, tau: float, at: np.ndarray) -> np.ndarray:
    """Cumulative melt (mm^3) the screw has delivered at times `at` (s, sorted) for a piecewise-constant
    command: flows (K,) mm^3/s from times[k] to times[k+1] (times (K+1,), 0 before and after), through
    the first-order lag tau (s), starting at rest: within a step q(t) = u + (q_k - u) e^(-(t - t_k)/tau)."""
    times = np.asarray(times, dtype=float)
    flows = np.asarray(flows, dtype=float)
    dt = np.diff(times)
    decay = np.exp(-dt / tau)
    q0 = np.empty(len(flows) + 1)
    c0 = np.empty(len(flows) + 1)
    q0[0] = c0[0] = 0.0
    q, c = 0.0, 0.0
    for k, (u, d, e) in enumerate(zip(flows.tolist(), dt.tolist(), decay.tolist())):  # one pass over the steps
        c += u * d + (q - u) * tau * (1.0 - e)
        q = u + (q - u) * e
        q0[k + 1], c0[k + 1] = q, c
    at = np.asarray(at, dtype=float)
    k = np.clip(np.searchsorted(times, at, side="right") - 1, 0, len(times) - 1)
    inside = k < len(flows)
    u = np.where(inside, flows[np.minimum(k, len(flows) - 1)] if len(flows) else 0.0, 0.0)
    x = np.maximum(at - times[k], 0.0)
    e = np.exp(-x / tau)
    return c0[k] + u * x + (q0[k] - u) * tau * (1.0 - e)


@dataclass
class BeadRun:
    """The bead of a job's deposit segments: the screw's commands on one timeline, what leaves the
    nozzle, and the section deposited along the path against its nominal."""

    #: along the path: distance (mm, cumulative over the deposit segments), deposited section / nominal,
    #: and whether the sample lies within edge_mm of a segment's start or stop
    s_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))
    edge: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: the wanted volume (mm^3) of each sample's stretch: ratio x wanted is what it got
    wanted_mm3: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: material (mm^3): what left the nozzle, and what the screw's reverse commands drew back (suck-backs,
    #: and the lead braking into a stop)
    volume_mm3: float = 0.0
    drawn_mm3: float = 0.0

    @property
    def worst(self) -> float:
        """The largest deviation of the section from nominal (a fraction) away from starts and stops."""
        keep = ~self.edge & np.isfinite(self.ratio)
        return float(np.max(np.abs(self.ratio[keep] - 1.0))) if keep.any() else 0.0


def bead_along(
    segments: list[SegmentFlow],
    motions: list[MoveProfile],
    areas: list[np.ndarray],
    tau: float,
    sample_s: float,
    edge_mm: float,
    gap_s: float = 60.0,
    also: tuple[list[SegmentFlow], ...] = (),
) -> BeadRun:
    """The bead of deposit segments (their commands, motions and nominal sections per move) laid one
    after the other, gap_s apart (the screw at rest in between; its lag settles): the exit volume
    along each segment's motion, as a fraction of the wanted section, over stretches of at most
    sample_s where the robot's speed or the screw's flow changes (this plan's, and those of the plans in
    `also`, so that plans of the same motion are sampled alike)."""
    if not segments:
        return BeadRun()
    # one timeline: segment k's commands from offset[k], zero between segments; the nozzle keeps its state
    offsets = np.concatenate([[0.0], np.cumsum([g.times[-1] + gap_s for g in segments])])[:-1]
    t_all, f_all = _with_gaps(segments, offsets)
    samples, s_at, wanted_at, near = [], [], [], []
    run = 0.0
    for k, (g, prof, area) in enumerate(zip(segments, motions, areas)):
        t0, t1 = g.motion_s
        t = bead_times(prof, [g] + [other[k] for other in also], tau, sample_s)
        i, s, _ = _along(prof, t)
        vol, dist = _run(prof, area, i, s), _run(prof, np.ones(len(area)), i, s)
        total = float(prof.length_mm.sum())
        samples.append(offsets[k] + t0 + t)
        s_at.append(run + dist)
        wanted_at.append(vol)
        near.append((dist < edge_mm) | (dist > total - edge_mm))
        run += total
    at = np.concatenate(samples)
    delivered = simulate_flow(t_all, f_all, tau, at)
    out_cum = np.maximum.accumulate(delivered)  # what leaves the nozzle
    ratio, s_mid, edge, dws = [], [], [], []
    start = 0
    for s, w, e in zip(s_at, wanted_at, near):
        x = out_cum[start : start + len(s)]
        start += len(s)
        dw = np.diff(w)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio.append(np.where(dw > 1e-12, np.diff(x) / dw, np.nan))
        s_mid.append(0.5 * (s[1:] + s[:-1]))
        edge.append(e[1:] | e[:-1])
        dws.append(dw)
    rev = float(np.sum(np.clip(-f_all, 0, None) * np.diff(t_all)))
    # what left: the highest the delivery reached once the lag has settled after the last command
    settled = simulate_flow(t_all, f_all, tau, np.array([t_all[-1] + 20.0 * tau]))[0]
    left = max(float(out_cum[-1]), float(settled))
    return BeadRun(np.concatenate(s_mid), np.concatenate(ratio), np.concatenate(edge), np.concatenate(dws), left, rev)


def bead_times(prof: MoveProfile, flows: list[SegmentFlow], tau: float, sample_s: float) -> np.ndarray:
    """Times (s from the motion's start) at which a segment's bead is sampled: the motion's ramps in
    pieces of sample_s, the lag settling after each change of the commands `flows` (SETTLE x tau), and
    every 20 sample_s along a cruise (for the picture)."""
    t0, t1 = flows[0].motion_s
    changes = np.concatenate([g.times[(g.times > t0) & (g.times < t1)] for g in flows]) - t0
    settle = (changes[:, None] + tau * SETTLE[None, :]).ravel()
    t = np.concatenate([motion_grid(prof, sample_s), settle, np.arange(0.0, t1 - t0, 20.0 * sample_s)])
    # at most one sample per tenth of sample_s (a shorter stretch gives a section from rounding alone)
    t = np.unique(np.round(np.clip(t, 0.0, t1 - t0) / (0.1 * sample_s))) * (0.1 * sample_s)
    return np.unique(np.append(np.minimum(t, t1 - t0), [0.0, t1 - t0]))


def _with_gaps(segments: list[SegmentFlow], offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The segments' commands on one timeline (times (K+1,), flows (K,)), zero between segments."""
    t, f = [], []
    for g, o in zip(segments, offsets):
        t.append(g.times[:-1] + o)
        f.append(g.flows)
        t.append([g.times[-1] + o])  # a zero step from the segment's end to the next one's start
        f.append([0.0])
    times = np.concatenate(t + [[offsets[-1] + segments[-1].times[-1] + 1.0]])
    return times, np.concatenate(f)


@dataclass
class ScrewPlan:
    """A job's screw commands for its deposit segments, planned to follow the robot (after) and as one
    screw speed per segment (before, for comparison), with each segment's motion, nominal sections per
    move (mm^2) and the bead each gives."""

    after: list[SegmentFlow]
    before: list[SegmentFlow]
    motions: list[MoveProfile]
    areas: list[np.ndarray]
    bead_after: BeadRun
    bead_before: BeadRun
    tau_s: float
    edge_mm: float
    #: the deposit path's length as programmed and as the robot runs it (its blends cut the corners), mm
    programmed_mm: float = 0.0
    blended_mm: float = 0.0


def plan_screw(
    points: np.ndarray,
    speed: np.ndarray,
    runs: list[tuple[int, int, float, float]],
    limits: MotionLimits,
    zone_mm: float,
    prime_s: float,
    retract_s: float,
    tau_s: float,
    step_s: float,
    tolerance: float,
    edge_mm: float,
    max_flow: float = np.inf,
) -> ScrewPlan:
    """The screw's commands for deposit runs (a, b, flow, volume): moves into points a..b-1 of a path
    (points (N,3) mm, speed (N,) mm/s of the move into each point) laying volume (mm^3) as one even
    bead (its section: the volume over the run's length on the blended path), with the one-speed flow
    (mm^3/s) of the run; the robot dwells prime_s after switching the extruder on and blends within
    zone_mm; the screw reverses for retract_s after each run (suck-back, at the run's flow) and each
    later prime refills what the one before drew back."""
    after, before, motions, areas = [], [], [], []
    drawn = 0.0  # the command volume the last suck-back drew back (mm^3)
    for a, b, flow, volume in runs:
        prof = segment_motion(points[a - 1 : b], np.round(speed[a:b], 1), zone_mm, limits)
        area = np.full(b - a + 1, volume / max(float(prof.length_mm.sum()), 1e-12))
        area[0] = 0.0  # point a-1: where the run starts
        steps_t, steps_u = follow_steps(prof, area, tau_s, step_s, tolerance, max_flow)
        t_move = float(steps_t[-1])
        end = prime_s + t_move
        back = ([end, end + retract_s], [-flow]) if retract_s > 0 else ([end], [])
        head_t, head_u = _refill(drawn, prime_s, tau_s, step_s, max_flow)
        exact = np.concatenate([head_t, prime_s + steps_t[:-1], back[0]])
        flows = np.concatenate([head_u, steps_u, back[1]])
        volume_k = flows * np.diff(exact)
        times = np.round(exact, 3)  # G4 P: milliseconds; each step keeps its volume over its rounded time
        keep = np.concatenate([np.diff(times) > 0, [True]])  # drop steps that round to nothing
        dt = np.diff(times)
        flows = np.where(dt > 0, volume_k / np.where(dt > 0, dt, 1.0), 0.0)[keep[:-1]]
        times = times[keep]
        after.append(SegmentFlow(times, flows, (prime_s, end)))
        one = np.round(np.array([0.0, end] + ([end + retract_s] if retract_s > 0 else [])), 3)
        before.append(SegmentFlow(one, np.array([flow] + ([-flow] if retract_s > 0 else [])), (prime_s, end)))
        motions.append(prof)
        areas.append(area)
        # what this suck-back leaves drawn back once the lag settles: the next prime refills that
        probe = np.concatenate([times, [times[-1] + 20.0 * tau_s]])
        c = simulate_flow(times, flows, tau_s, probe)
        drawn = max(float(np.max(c) - c[-1]), 0.0) if retract_s > 0 else 0.0
    sample = 0.5 * step_s
    programmed = sum(float(np.linalg.norm(np.diff(points[a - 1 : b], axis=0), axis=1).sum()) for a, b, *_ in runs)
    return ScrewPlan(
        after,
        before,
        motions,
        areas,
        bead_along(after, motions, areas, tau_s, sample, edge_mm, also=(before,)),
        bead_along(before, motions, areas, tau_s, sample, edge_mm, also=(after,)),
        tau_s,
        edge_mm,
        programmed,
        sum(float(p.length_mm.sum()) for p in motions),
    )


#: The bead curve the report draws: at most this many points per line (each the extreme of its stretch).
CURVE_POINTS = 3000


def bead_summary(plan: ScrewPlan, density_kg_m3: float) -> dict:
    """The screw plan's figures for the headers and the report: the melt that leaves the nozzle (cm^3, g;
    the primes and suck-backs included), what the suck-backs draw back, the bead's worst deviation from
    its section beyond edge_mm of each start and stop (after; and before, at one screw speed per
    segment), and the bead along the path (decimated: each point the extreme of its stretch)."""
    a, b = plan.bead_after, plan.bead_before
    keep = np.isfinite(a.ratio) & np.isfinite(b.ratio)
    s, ra, rb, edge = a.s_mm[keep], a.ratio[keep], b.ratio[keep], a.edge[keep]
    if len(s) > CURVE_POINTS:
        bins = np.linspace(0, len(s), CURVE_POINTS + 1).astype(int)
        pick = [
            lo + int(np.argmax(np.abs(ra[lo:hi] - 1.0) + np.abs(rb[lo:hi] - 1.0)))
            for lo, hi in zip(bins[:-1], bins[1:])
        ]
        s, ra, rb, edge = s[pick], ra[pick], rb[pick], edge[pick]
    return {
        "volume_cm3": a.volume_mm3 / 1000.0,
        "mass_g": a.volume_mm3 * 1e-9 * density_kg_m3 * 1000.0,
        "drawn_cm3": a.drawn_mm3 / 1000.0,
        "bead_worst": a.worst,
        "bead_worst_before": b.worst,
        "bead_edge_mm": plan.edge_mm,
        "blend_cut": 1.0 - plan.blended_mm / plan.programmed_mm if plan.programmed_mm > 0 else 0.0,
        "screw_response_s": plan.tau_s,
        "bead_curve": {
            "s_mm": np.round(s, 3).tolist(),
            "after": np.round(ra, 5).tolist(),
            "before": np.round(rb, 5).tolist(),
            "edge": edge.astype(int).tolist(),
        },
    }
