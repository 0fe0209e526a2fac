"""The cycle time of a program: one computation for the moves, counted the same way where a program
is written (its headers) and where it is read back (the verifier's verdict and the report).

The figure is the motion model's (robot.trajectory): each move with the arm's acceleration and jerk
limits and the blending of its accuracy level, dwells (DELAY: the primes after an enable output goes
on, the retracts after it goes off) at their seconds, tool changes at the cell's stated time for
one (the operator's pace is not known: a provisional figure). Beside it, the programmed-speed time
of the moves: a straight move's length over its S=, a joint move's largest joint travel over that
joint's top speed times R=, no acceleration (an estimate from below).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robot.model import RobotModel
from robot.reductions import row_norm
from robot.trajectory import MotionLimits, profile, standstill
from slicing.toolpath import hours_minutes

#: A program of more moves than this is profiled section by section (program_cycle: the same seconds).
SECTION_MOVES = 250_000


def move_seconds(
    xyz: np.ndarray, q: np.ndarray, speed: np.ndarray, pct: np.ndarray, joint_max_speed: np.ndarray
) -> np.ndarray:
    """Seconds (M,) of each move at its programmed speed, from the one before (the first: 0): TCP
    positions xyz (M,3) mm, joints q (M,6) deg, speed (M,) mm/s of straight moves or R= percent of joint
    moves (pct (M,) True)."""
    t = np.zeros(len(xyz))
    if len(xyz) < 2:
        return t
    speed, pct = np.asarray(speed[1:], dtype=float), np.asarray(pct[1:], dtype=bool)
    lin = ~pct & np.isfinite(speed) & (speed > 0)
    dist = row_norm(np.diff(xyz, axis=0))
    t[1:] = np.where(lin, dist / np.where(lin, speed, 1.0), 0.0)
    k = np.flatnonzero(pct)  # the joint moves (into targets k + 1), alone: no (M,6) temporaries
    if k.size:
        dq = np.abs(q[k + 1] - q[k])
        top = (speed[k] / 100.0)[:, None] * np.asarray(joint_max_speed, dtype=float)  # deg/s at R=
        joint = np.nanmax(dq / top, axis=1, initial=0.0)
        t[k + 1] = np.nan_to_num(joint)
    return np.nan_to_num(t, copy=False)


@dataclass(frozen=True)
class CycleTime:
    """A program's time (s) by what it does, from the motion model: work (moves with a tool's enable
    output on), travel (straight moves with it off), joint moves (approach, tool changes,
    re-orienting), dwells, and tool changes (their number, at change_s each); programmed_s: the
    moves at their programmed speeds without acceleration, for comparison."""

    work_s: float = 0.0
    travel_s: float = 0.0
    joint_s: float = 0.0
    dwell_s: float = 0.0
    tool_changes: int = 0
    change_s: float = 0.0
    programmed_s: float = 0.0

    @property
    def total_s(self) -> float:
        """Seconds of the whole program as the motion model runs it."""
        return self.work_s + self.travel_s + self.joint_s + self.dwell_s + self.tool_changes * self.change_s

    @property
    def programmed_total_s(self) -> float:
        """Seconds at the programmed speeds without acceleration, with the same dwells and changes."""
        return self.programmed_s + self.dwell_s + self.tool_changes * self.change_s

    def changes_text(self) -> str:
        """ "with N tool changes of M min each (provisional)", or "" without any."""
        n = self.tool_changes
        if not n:
            return ""
        each = hours_minutes(self.change_s)
        return f"with {n} tool change{'s' * (n != 1)} of {each} each (the cell's provisional time)"

    def parts(self) -> str:
        """What the time is made of, e.g. "work 1 h 40 min, travel 6 min 50 s, dwells 10 min 08 s (primes
        and retracts)"."""
        moves = (("work", self.work_s), ("travel", self.travel_s), ("joint moves", self.joint_s))
        out = [f"{name} {hours_minutes(s)}" for name, s in moves if s >= 0.5]  # what rounds to 0 s: left out
        if self.dwell_s >= 0.5:
            out.append(f"dwells {hours_minutes(self.dwell_s)} (primes and retracts)")
        if self.tool_changes and self.change_s * self.tool_changes >= 0.5:
            out.append(f"tool changes {hours_minutes(self.tool_changes * self.change_s)}")
        return ", ".join(out) or "no motion"

    def verdict_text(self) -> str:
        """The verdict's figure: "cycle time 2 min 25 s with acceleration (2 min 18 s at the programmed speeds)"."""
        return (
            f"cycle time {hours_minutes(self.total_s)} with acceleration "
            f"({hours_minutes(self.programmed_total_s)} at the programmed speeds)"
        )

    def header_lines(self) -> tuple[str, ...]:
        """The lines every emitted file's header carries (each under 120 characters)."""
        lines = (
            f"cycle time {hours_minutes(self.total_s)} with acceleration and blending (robot TOML [motion]),",
            f"{hours_minutes(self.programmed_total_s)} at the programmed speeds without acceleration",
            f"of which {self.parts()}",
        )
        return lines + ((self.changes_text(),) if self.tool_changes else ())


def program_cycle(
    model: RobotModel,
    xyz: np.ndarray,
    q: np.ndarray,
    speed: np.ndarray,
    pct: np.ndarray,
    on: np.ndarray,
    zone_mm: np.ndarray,
    stop: np.ndarray,
    accel_level: np.ndarray,
    dwell_before: np.ndarray,
    dwell_s: float,
    tool_changes: int,
    change_s: float,
    programmed: np.ndarray | None = None,
) -> tuple[CycleTime, np.ndarray]:
    """The cycle time and the seconds (M,) of a program's moves (M,) in execution order by the motion
    model: TCP positions xyz (M,3) mm, joints q (M,6) deg, speed (M,) S= mm/s or R= % (pct (M,) True), a
    tool's enable output on (M,), the blend zone of each target (M,) mm (0 exact), stop (M,) where a
    dwell, wait or call stops the TCP at the target, AC= (M,), the dwell before each move (M,) s, all
    dwells (s), the tool changes and the seconds of one; programmed: the moves' move_seconds when the
    caller has them. The one computation behind the headers and the verdict. xyz and q need only be
    sliceable by a section's rows (CycleClock's are its pieces, not joined)."""
    lim = MotionLimits.of(model)
    scale = lim.accel_scale(accel_level)
    t = np.zeros(len(xyz))
    at_speed = np.zeros(len(xyz)) if programmed is None else programmed
    # a long program in sections that end where the TCP stands still (the motion model's passes stop
    # there): each section's temporaries, not the whole program's
    for a, b in stop_sections(stop, pct, SECTION_MOVES):
        c = slice(a, b + 1)
        xyz_c, q_c = xyz[c], q[c]
        part = profile(xyz_c, q_c, speed[c], pct[c], zone_mm[c], stop[c], lim, scale[c], dwell_before[c])
        t[a + 1 : b + 1] = part.seconds[1:]  # (a section's first target is the last one's end)
        if programmed is None:
            at_speed[a + 1 : b + 1] = move_seconds(xyz_c, q_c, speed[c], pct[c], model.joint_max_speed)[1:]
        del part, xyz_c, q_c
    programmed = float(np.sum(at_speed))
    cycle = CycleTime(
        float(t[~pct & on].sum()),
        float(t[~pct & ~on].sum()),
        float(t[pct].sum()),
        float(dwell_s),
        int(tool_changes),
        float(change_s),
        programmed,
    )
    return cycle, t


def stop_sections(stop: np.ndarray, joint: np.ndarray, size: int) -> list[tuple[int, int]]:
    """Sections (a, b) of M moves, a..b inclusive, that together cover them all: each starts where the
    one before ends and ends where the TCP stands still at the target (robot.trajectory.standstill of
    stop (M,) and the joint moves joint (M,)) or at the last move, at least `size` moves long where the stops allow
    (one section for M <= size + 1)."""
    m = len(stop)
    at = np.flatnonzero(standstill(stop, np.asarray(joint, dtype=bool))[1 : max(m - 1, 0)]) + 1
    out, a = [], 0
    while a < m - 1:
        k = int(np.searchsorted(at, a + size))
        b = int(at[k]) if k < len(at) else m - 1
        out.append((a, b))
        a = b
    return out or [(0, max(m - 1, 0))]


@dataclass
class CycleClock:
    """The cycle time counted while a program is emitted (postproc.motion.emit_toolpath), by the
    computation the verifier applies to the program read back: feed it the moves and dwells in
    program order, with the zones the controller will blend within (Post.blend_zone)."""

    model: RobotModel
    joint_speed_pct: float
    change_s: float = 0.0
    accel_level: int = 0  # the program's AC=
    _xyz: list = field(default_factory=list, repr=False)
    _q: list = field(default_factory=list, repr=False)
    _speed: list = field(default_factory=list, repr=False)
    _pct: list = field(default_factory=list, repr=False)
    _on: list = field(default_factory=list, repr=False)
    _zone: list = field(default_factory=list, repr=False)
    _stops: list = field(default_factory=list, repr=False)  # moves before each stopping dwell or wait
    _dwells: list = field(default_factory=list, repr=False)  # (moves before, seconds)
    _count: int = 0
    tool_changes: int = 0

    def moves(self, xyz: np.ndarray, q: np.ndarray, speed: np.ndarray | None, work: bool, zone: np.ndarray) -> None:
        """Straight moves to TCP positions xyz (N,3) mm (joints q (N,6) deg) at speed (N,) mm/s, or
        joint moves (speed None) at the program's R=, each blending within zone (N,) mm (0 exact)."""
        xyz, q = np.atleast_2d(xyz), np.atleast_2d(q)
        n = len(xyz)
        joint = speed is None
        self._xyz.append(xyz)
        self._q.append(q)
        self._speed.append(np.full(n, self.joint_speed_pct) if joint else np.asarray(speed, dtype=float))
        self._pct.append(np.full(n, joint))
        self._on.append(np.full(n, work))
        self._zone.append(np.broadcast_to(np.asarray(zone, dtype=float), (n,)))
        self._count += n

    def dwell(self, seconds: float) -> None:
        """A DELAY of seconds after the moves so far (the TCP stands still)."""
        self._dwells.append((self._count, float(seconds)))
        self.stop()

    def stop(self) -> None:
        """A wait or call after the moves so far: the TCP stops at the last target."""
        self._stops.append(self._count)

    def tool_change(self) -> None:
        self.tool_changes += 1
        self.stop()

    def result(self) -> CycleTime:
        if not self._count:
            return CycleTime()
        m = self._count
        stop = np.zeros(m, dtype=bool)
        at = np.asarray(self._stops, dtype=int)
        stop[at[(at > 0) & (at <= m)] - 1] = True
        dwell_before = np.zeros(m)
        total = 0.0
        for before, s in self._dwells:
            total += s
            if before < m:
                dwell_before[before] += s
        cycle, _ = program_cycle(
            self.model,
            _Stacked(self._xyz),
            _Stacked(self._q),
            np.concatenate(self._speed),
            np.concatenate(self._pct),
            np.concatenate(self._on),
            np.concatenate(self._zone),
            stop,
            np.full(m, self.accel_level),
            dwell_before,
            total,
            self.tool_changes,
            self.change_s,
        )
        return cycle


class _Stacked:
    """The rows of arrays fed piece by piece, as one array to slice: a slice joins only the pieces it
    covers (a section of a long program, not every move's joints and positions at once)."""

    def __init__(self, pieces: list[np.ndarray]) -> None:
        self.pieces = pieces
        self.ends = np.cumsum([len(p) for p in pieces])

    def __len__(self) -> int:
        return int(self.ends[-1]) if len(self.ends) else 0

    def __getitem__(self, rows: slice) -> np.ndarray:
        a, b, _ = rows.indices(len(self))
        first, last = np.searchsorted(self.ends, [a, b], side="right")
        starts = np.concatenate([[0], self.ends])
        parts = [
            self.pieces[k][max(a - starts[k], 0) : b - starts[k]] for k in range(first, min(last + 1, len(self.pieces)))
        ]
        return np.concatenate(parts) if len(parts) != 1 else parts[0]
