"""Verification of NACHI programs by parsing them back and re-simulating every motion.

It fails closed: every line of every program is either understood and checked, or reported.
A line that is wrong (unknown syntax, a value out of range, a missing END, a CALLP cycle)
is a problem and the verdict is FAILED; a line of valid controller syntax that robohm does
not simulate (program flow, variables, work frames) makes the verdict NOT VERIFIED. Only a
program set with neither, and with motion to check, is PASSED.

Moves are followed in execution order (a main program's CALLP chunks expanded). Joint
targets go through FK, Cartesian targets through IK in the posture the program implies: a
run of linear moves keeps the posture (IK branch) the robot had when the run began, as the
controller does. Checked: reachable; inside the joint limits by a margin; no branch flip
inside a run (a joint turning more than max_step_deg between neighbouring samples); linear
moves sampled every sample_mm / sample_deg stay reachable and keep clear of the wrist,
shoulder and elbow singularities; speeds positive and within the robot's TCP and joint
speed limits; H= a tool of the cell; and, if given, the TCP targets match the planned path.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from postproc.cycle import CycleTime, move_seconds, program_cycle
from postproc.nachi_parse import (
    EVENT_CALL,
    EVENT_DELAY,
    EVENT_OUTPUT,
    EVENT_WAIT,
    FRAMES,
    INTERPS,
    MoveTable,
    Program,
    read_program_text,
    scan_moves,
)
from postproc.plan_match import group_of, matched_errors, plan_match, plan_points
from postproc.sample_check import CollisionContext, SampleCheck, sample_work
from postproc.settings import VerifySettings
from robot.collision import BEAD, NO_WORK, STOCK, SURFACE
from robot.deflection import ToolLoad
from robot.exceptions import InputError
from robot.heap import release_free_memory
from robot.interpolation import interpolate_poses, sample_counts
from robot.kinematics import (
    BRANCHES,
    branch_of,
    elbow_angle,
    fk,
    ik,
    unwrap_in_limits,
    wrist_angle,
    wrist_centre_radius,
)
from robot.model import RobotModel
from robot.poses import pose_matrix, pose_vector
from robot.reductions import row_norm
from robot.trajectory import MotionLimits
from robot.wording import counted
from slicing.toolpath import DEPOSIT, INK, MACHINE


@dataclass(frozen=True)
class Problem:
    """A verification failure at one program step."""

    program: str
    line: int
    step: int
    reason: str
    #: the joints (deg) the re-simulation found at that step, where it found them (a picture of the problem)
    q: tuple[float, ...] | None = None

    def __str__(self) -> str:
        return f"{self.program} step {self.step} (line {self.line}): {self.reason}"


PASSED, FAILED, NOT_VERIFIED = "PASSED", "FAILED", "NOT VERIFIED"
#: Configurations checked along each joint move (joint interpolation) for the singularity margins.
JOINT_MOVE_SAMPLES = 17
#: The collision check takes the joint samples as they are solved (memory O(piece)); False: all joined
#: first, as for pre-compensated targets (the same findings: tests/test_verify.py).
STREAM_SAMPLES = True
#: Cartesian moves of one run solved at once (with their interpolated samples).
RUN_PIECE = 20_000
#: Every this many pieces the solve gives the heap's free pages back (robot.heap).
TRIM_PIECES = 8
#: The loaded arm's joints to 1e-4 deg (robot.deflection.loaded_joints stops when an iteration moves no joint
#: by more; the error left is the contraction, about 1e-3 for this arm under its 227 kg tool, times that:
#: 1e-7 deg, a few nm at the TCP): two torque evaluations along the path instead of three.
SAG_TOL_DEG = 1e-4
#: Moves whose loaded TCP positions and sag are computed at once (large: each batch of FK shares out on the
#: worker threads; small beside a long program's per-move arrays).
SAG_PIECE = 250_000


@dataclass
class VerifyReport:
    """Verification result: problems (lines that fail), unverified (lines robohm cannot
    simulate), warnings and figures. ok is True only for the verdict PASSED."""

    ok: bool
    problems: list[Problem] = field(default_factory=list)
    unverified: list[Problem] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    moves: int = 0
    duration_s: float = 0.0
    #: the cycle time by what the program does (postproc.cycle); duration_s is its total
    cycle: CycleTime = field(default_factory=CycleTime)
    min_margin_deg: float = float("nan")
    max_speed_ratio: float = 0.0
    path_error_mm: float | None = None
    branches: list[str] = field(default_factory=list)
    min_singularity: dict = field(default_factory=dict)
    #: smallest robot-link clearance from the cell (mm), where (program, line) and from what; NaN: not checked
    min_clearance_mm: float = float("nan")
    clearance_where: str = ""
    collision_checks: int = 0
    #: the loaded arm on the plan (mm): the TCP's distance from it under the tools' weights as programmed
    #: (loaded), and as it would be without pre-compensation (sag), each (max, RMS); None: not simulated
    loaded_error_mm: tuple[float, float] | None = None
    sag_mm: tuple[float, float] | None = None
    compensated: bool = False
    #: the motion model's seconds of every move (M,) s in execution order (robot.trajectory.profile; None
    #: when a move is not simulated)
    move_seconds: np.ndarray | None = None
    #: the motion model's seconds of the move into each planned path point (N,), when the program's moves
    #: on the plan are the plan's points one for one; None otherwise
    point_seconds: np.ndarray | None = None

    @property
    def verdict(self) -> str:
        """PASSED, FAILED (a problem) or NOT VERIFIED (no problem, but lines robohm cannot simulate)."""
        if self.problems:
            return FAILED
        return NOT_VERIFIED if self.unverified or not self.ok else PASSED

    @property
    def exit_code(self) -> int:
        """The CLI's exit code for this verdict: 0 PASSED, 4 FAILED, 5 NOT VERIFIED."""
        return {PASSED: 0, FAILED: 4, NOT_VERIFIED: 5}[self.verdict]

    def summary(self) -> str:
        v = self.verdict
        if v == FAILED:
            head = f"FAILED ({len(self.problems)} problem{'s' * (len(self.problems) != 1)})"
        elif v == NOT_VERIFIED:
            head = f"NOT VERIFIED ({len(self.unverified)} line{'s' * (len(self.unverified) != 1)} not simulated)"
        else:
            head = "PASSED"
        figures = [counted(self.moves, "move")]
        if np.isfinite(self.min_margin_deg):
            figures += [
                self.cycle.verdict_text() + (f" {self.cycle.changes_text()}" if self.cycle.tool_changes else ""),
                f"smallest joint-limit margin {self.min_margin_deg:.2f} deg",
                f"highest joint speed {100 * self.max_speed_ratio:.0f}% of its limit",
            ]
        if self.path_error_mm is not None and self.compensated:
            rms = f", RMS {self.loaded_error_mm[1]:.4f}" if self.loaded_error_mm is not None else ""
            sag = f"{self.sag_mm[0]:.2f} mm, RMS {self.sag_mm[1]:.2f}" if self.sag_mm is not None else "?"
            figures.append(
                f"loaded TCP within {self.path_error_mm:.4f} mm{rms} of the plan (targets pre-compensated for the "
                f"tool's weight, which would sag it up to {sag})"
            )
        elif self.path_error_mm is not None:
            figures.append(f"TCP within {self.path_error_mm:.4f} mm of the plan")
            if self.sag_mm is not None and self.sag_mm[0] > 0:
                sag = f"{self.sag_mm[0]:.2f} mm, RMS {self.sag_mm[1]:.2f}"
                figures.append(f"the tool's weight sags it up to {sag} (not compensated)")
        if np.isfinite(self.min_clearance_mm):
            figures.append(f"smallest clearance {self.min_clearance_mm:.0f} mm ({self.clearance_where})")
        lines = [f"verification {head}: " + ", ".join(figures)]
        lines += [f"  problem: {p}" for p in self.problems[:20]]
        if len(self.problems) > 20:
            lines.append(f"  ... and {len(self.problems) - 20} more")
        lines += [f"  not verified: {p}" for p in self.unverified[:20]]
        if len(self.unverified) > 20:
            lines.append(f"  ... and {len(self.unverified) - 20} more not verified")
        lines += [f"  warning: {w}" for w in self.warnings]
        return "\n".join(lines)


_NUMBER_IN_NAME = re.compile(r"-A\.(\d{3,4})$")


def _table(p) -> MoveTable:
    """The table of a program given as a MoveTable, a parsed Program, a (name, text) pair or a file."""
    if isinstance(p, MoveTable):
        return p
    if isinstance(p, Program):
        return scan_moves(p.text, p.name)
    if isinstance(p, tuple):
        return scan_moves(p[1], p[0])
    return scan_moves(read_program_text(p), Path(p).name)


def _number(name: str) -> int | None:
    m = _NUMBER_IN_NAME.search(name)
    return int(m.group(1)) if m else None


def _sequence(tables: list[MoveTable], problems: list[Problem], external=()):
    """The programs in execution order: (table index, move indices) runs, from each program nobody
    calls, its CALLP targets expanded in place; and the signal events on the way, each (moves before
    it, table index, kind, port or program, value) with kind as MoveTable.events (a call of the
    cell's own program stays an EVENT_CALL event). A call cycle, a call deeper than 8, a missing
    target and a program no main program reaches are problems."""
    by_number: dict[int, int] = {}
    for k, t in enumerate(tables):
        num = _number(t.name)
        if num is not None:
            if num in by_number:
                problems.append(Problem(t.name, 0, 0, f"program number {num} given twice"))
            by_number[num] = k
    called = {int(c) for t in tables for c in t.call_target}
    roots = [k for k, t in enumerate(tables) if _number(t.name) not in called]
    out: list[tuple[int, np.ndarray]] = []
    events: list[tuple[int, int, int, int, int]] = []
    reached: set[int] = set()
    count = [0]

    def emit(k: int, a: int, b: int) -> None:
        out.append((k, np.arange(a, b)))
        count[0] += b - a

    def walk(k: int, stack: tuple[int, ...]) -> None:
        t = tables[k]
        reached.add(k)
        start, call = 0, -1
        for cut, kind, port, value in zip(*(a.tolist() for a in t.events())):
            emit(k, start, cut)
            start = cut
            if kind != EVENT_CALL:
                events.append((count[0], k, kind, port, value))
                continue
            call += 1
            target = port
            if target in external and target not in by_number:
                events.append((count[0], k, kind, target, value))
                continue  # the cell's own program (the tool change): it returns where it started
            if target not in by_number:
                problems.append(
                    Problem(t.name, *t.call_line_step(call), f"calls program {target}, which was not given")
                )
            elif by_number[target] in stack + (k,):
                chain = " -> ".join(tables[i].name for i in stack + (k, by_number[target]))
                problems.append(Problem(t.name, *t.call_line_step(call), f"CALLP cycle: {chain}"))
            elif len(stack) >= 8:
                problems.append(Problem(t.name, *t.call_line_step(call), "CALLP nesting deeper than 8"))
            else:
                walk(by_number[target], stack + (k,))
        emit(k, start, len(t.values))

    for k in roots:
        walk(k, ())
    for k, t in enumerate(tables):
        if k not in reached:
            problems.append(
                Problem(
                    t.name, 0, 0, "no main program reaches this program (it only calls itself or sits in a CALLP cycle)"
                )
            )
    return out, events


@dataclass
class _Moves:
    """Every move of the programs in execution order: what the programs say (values, frame,
    interpolation, speed, tool), then what re-simulation finds (TCP positions, joints, the smallest
    singularity measures on the way into each move); problem(i, reason) reports move i. The TCP
    poses are built a piece at a time when they are needed (poses), not held for every move."""

    values: np.ndarray
    is_joint: np.ndarray
    is_var: np.ndarray
    interp: np.ndarray
    speed: np.ndarray
    pct: np.ndarray
    tool: np.ndarray
    problem: Callable[[int, str], None]
    #: the TCP positions (M,3) mm of the simulated moves (NaN: not simulated)
    xyz: np.ndarray = field(init=False)
    q: np.ndarray = field(init=False)
    sing: np.ndarray = field(init=False)
    #: every simulated configuration on the way (targets and interpolated samples) and the move it leads to
    samples: list = field(init=False, default_factory=list)
    sample_move: list = field(init=False, default_factory=list)
    where: Callable[[int], str] = field(init=False, default=None)
    #: which program (table index) each move comes from, and its index there
    owner: np.ndarray = field(init=False, default=None)
    index: np.ndarray = field(init=False, default=None)
    #: the signal events in execution order: (moves before, table, kind, port, value) rows (E,5)
    events: np.ndarray = field(init=False, default=None)
    #: each move's accuracy level (0: exact stop), its zone (mm) where the program states one in mm
    #: (NaN: from the level), and its acceleration level AC=
    level: np.ndarray = field(init=False, default=None)
    zone_given: np.ndarray = field(init=False, default=None)
    accel_level: np.ndarray = field(init=False, default=None)
    #: what poses() builds from (set by _solve_moves): the Cartesian moves (M,), the robot's base
    #: (None: the world frame), and the joint moves' rows (J,) with their TCP poses (J,4,4) by FK
    cart: np.ndarray = field(init=False, default=None)
    base: np.ndarray | None = field(init=False, default=None)
    joint_rows: np.ndarray = field(init=False, default=None)
    joint_T: np.ndarray = field(init=False, default=None)
    #: the joint moves to the tool change's home pose (M,) (none without a tool change)
    at_home: np.ndarray = field(init=False, default=None)

    def __post_init__(self) -> None:
        n = len(self.values)
        self.xyz = np.full((n, 3), np.nan)
        self.q = np.full((n, 6), np.nan)
        self.sing = np.full((n, 3), np.inf)  # wrist deg, shoulder mm, elbow deg

    def home_moves(self, home) -> None:
        """Mark the joint moves to the tool change's home pose `home` (6,) deg (None: no tool change)."""
        self.at_home = np.zeros(len(self.q), dtype=bool)
        if home is not None:
            rows = np.flatnonzero(self.is_joint)
            self.at_home[rows] = np.all(np.abs(self.values[rows] - np.asarray(home, dtype=float)) < 1e-3, axis=1)

    def solved(self) -> None:
        """Let go of what only solving reads: the written values, the interpolations and the singularity
        measures (once checked), a long program's largest columns beside the joints and positions."""
        self.values = self.interp = self.sing = None

    def poses(self, a: int, b: int) -> np.ndarray:
        """The TCP poses (b-a,4,4) (mm) of moves a..b-1: a Cartesian move's target as written (in the
        world frame), a joint move's by FK, NaN for a move not simulated."""
        T = np.full((b - a, 4, 4), np.nan)
        c = np.flatnonzero(self.cart[a:b])
        if c.size == b - a:
            pose_matrix(self.values[a:b], out=T)
        elif c.size:
            T[c] = pose_matrix(self.values[a + c])
        if self.base is not None and c.size:
            T[c] = self.base @ T[c]
        lo, hi = np.searchsorted(self.joint_rows, [a, b])
        T[self.joint_rows[lo:hi] - a] = self.joint_T[lo:hi]
        return T


def verify(programs, model: RobotModel, planned=None, settings: VerifySettings | None = None) -> VerifyReport:
    """Re-simulate NACHI programs (paths, parsed Programs, (name, text) pairs or MoveTables) on `model`;
    see the module doc."""
    s = settings or VerifySettings()
    # (an iterable: programs given as texts are read one at a time) the tables read here from texts or
    # files let go of their columns once gathered; the caller's own tables are kept as they are
    tables, owned = [], []
    for p in programs:
        tables.append(_table(p))
        owned.append(not isinstance(p, MoveTable))
    if not tables:
        raise InputError("verify: no programs given")
    report = VerifyReport(ok=False)
    for t in tables:
        report.problems += [Problem(t.name, line, step, reason) for line, step, reason in t.problems]
        report.unverified += [Problem(t.name, line, step, reason) for line, step, reason in t.unverified]
    m = _gather(tables, report, s.external_programs, owned)
    if m is None:
        report.unverified.append(Problem(tables[0].name, 0, 0, "no motion: there is nothing to verify"))
        return report
    n = len(m.q)
    release_free_memory(n)  # (each step of a long program's: what the one before freed, given back)
    m.home_moves(s.tool_change_home)
    _check_commands(m, s)
    _check_program_rules(m, tables, s)
    # the samples are checked for collisions as they are solved, and let go (postproc.sample_check); for
    # pre-compensated targets the plan is matched by the loaded arm, known only once every move is solved
    streamed = STREAM_SAMPLES and s.collisions is not None and not s.compensated_deflection
    check = _solve_moves(
        model, m, s, report, (lambda pieces: _sample_check(m, s, planned, pieces)) if streamed else None
    )
    _check_singularities(m.sing, s, m.problem, report.warnings, report)
    m.solved()
    release_free_memory(n)
    loaded = _loaded_arm(model, m, s, report) if planned is not None and s.tool_load else None
    # pre-compensated targets lie off the plan by the sag: the loaded TCP is what follows it
    follows = loaded if s.compensated_deflection else None
    if s.collisions is not None:
        _check_collisions(m, s, planned, report, tables[0].name, follows, check)
    _check_limits(model, m, s, report)
    release_free_memory(n)
    _check_speeds(model, m, s, report)
    if planned is not None:
        _check_plan(m, planned, s, report, follows)
        on = np.flatnonzero(_on_plan(m))
        if report.move_seconds is not None and len(on) == len(getattr(planned, "points", planned)):
            report.point_seconds = report.move_seconds[on]
    report.ok = not report.problems and not report.unverified
    # m's problem() and where() close over m itself: without them the moves' arrays (and the tables
    # they read) go as verify returns, not at the garbage collector's next full pass
    m.problem = m.where = None
    return report


#: The columns a table gives every move (MoveTable's names), each with its fill where a table does not state it.
_COLUMNS = {
    "values": None,
    "frame": None,
    "variable": None,
    "interp": None,
    "speed": None,
    "pct": None,
    "tool": None,
    "accuracy": 0,
    "zone_mm": np.nan,
    "accel_level": 0,
}


def _gather(tables: list[MoveTable], report: VerifyReport, external=(), owned=None) -> _Moves | None:
    """The moves of all tables in execution order (CALLPs expanded), or None when there are none;
    owned[k]: table k's columns may be let go once copied (MoveTable.release)."""
    runs, events = _sequence(tables, report.problems, external)
    runs = [(k, idx) for k, idx in runs if len(idx)]
    if not runs:
        return None
    owner = np.concatenate([np.full(len(idx), k) for k, idx in runs])
    index = np.concatenate([idx for _, idx in runs])
    report.moves = n = int(len(owner))
    # each column filled run by run, a table let go after its last run: never every table's and every move's at once
    cols = {}
    for attr, fill in _COLUMNS.items():
        given = [getattr(tables[k], attr) for k in dict.fromkeys(k for k, _ in runs)]
        kinds = [c for c in given if c is not None] + ([np.asarray(fill)] if any(c is None for c in given) else [])
        shape = next((c.shape[1:] for c in given if c is not None), ())
        cols[attr] = np.empty((n, *shape), dtype=np.result_type(*kinds))
    last = {k: j for j, (k, _) in enumerate(runs)}
    at = 0
    for j, (k, idx) in enumerate(runs):
        t = tables[k]
        for attr, fill in _COLUMNS.items():
            c = getattr(t, attr)
            cols[attr][at : at + len(idx)] = c[idx] if c is not None else fill
        at += len(idx)
        if owned is not None and owned[k] and last[k] == j:
            t.release()

    def problem(i: int, reason: str) -> None:
        t = tables[int(owner[i])]
        line, step = t.line_step(int(index[i]))
        q = m.q[i] if np.isfinite(m.q[i]).all() else None  # m: the moves gathered below, solved by then
        report.problems.append(Problem(t.name, line, step, reason, None if q is None else tuple(map(float, q))))

    def where(i: int) -> str:
        t = tables[int(owner[i])]
        return f"{t.name} line {t.line_step(int(index[i]))[0]}"

    m = _Moves(
        cols["values"],
        cols.pop("frame") == FRAMES.index("M1J"),
        cols["variable"],
        np.asarray(INTERPS, dtype=object)[cols.pop("interp")],
        cols["speed"],
        cols["pct"],
        cols["tool"],
        problem,
    )
    m.where = where
    m.owner, m.index = owner, index
    m.events = np.array(events, dtype=np.int64).reshape(-1, 5)
    # how each move blends: the accuracy level (NACHI) or the zone in mm (the motion list), and AC=
    m.level, m.zone_given, m.accel_level = cols["accuracy"], cols["zone_mm"], cols["accel_level"]
    if m.is_var.any():
        report.warnings.append(f"{counted(int(m.is_var.sum()), 'move')} not simulated (see the lines not verified)")
    return m


def _check_commands(m: _Moves, s: VerifySettings) -> None:
    """H= a tool of the cell; S= within the robot's TCP speed limit."""
    bad_tool = np.flatnonzero(~m.is_var & ~np.isin(m.tool, np.asarray(s.tools, dtype=np.int64)))
    for i in bad_tool[:5]:
        m.problem(int(i), f"tool H={int(m.tool[i])} is not a tool of the cell (tools: {', '.join(map(str, s.tools))})")
    too_fast = np.flatnonzero(~m.is_var & ~m.pct & (m.speed > s.max_tcp_speed_mm_s))
    for i in too_fast[:5]:
        m.problem(int(i), f"S={m.speed[i]:g} mm/s is above the robot's TCP speed limit {s.max_tcp_speed_mm_s:g} mm/s")


def _check_program_rules(m: _Moves, tables: list[MoveTable], s: VerifySettings) -> None:
    """robohm's own rules, on any program: each program (a chunk too) opens with a joint move; C1 is
    followed by C2 (and C2 follows a C1); the tool number changes only through the cell's tool change
    (a joint move to its home pose, then the confirm input or a CALLP of its program), with every
    enable output off."""
    first = np.flatnonzero(m.index == 0)
    for i in first[m.interp[first] != "P"].tolist():
        m.problem(
            i,
            f"{tables[int(m.owner[i])].name} opens with a {m.interp[i]} move: the robot would leave wherever it "
            "stands on that line; a program, and each chunk, must open with a joint move (P)",
        )
    nxt = np.append(m.interp[1:], "")
    same = np.append((m.owner[1:] == m.owner[:-1]) & (m.index[1:] == m.index[:-1] + 1), False)
    called = np.zeros(len(m.interp), dtype=bool)  # a CALLP between move i and i+1
    calls = m.events[m.events[:, 2] == EVENT_CALL, 0]
    called[calls[(calls > 0) & (calls < len(called))] - 1] = True
    for i in np.flatnonzero((m.interp == "C1") & ~((nxt == "C2") & same & ~called))[:5].tolist():
        m.problem(i, "a C1 (circle via point) must be followed by its C2 (the circle's end) on the next move")
    prev = np.concatenate([[""], m.interp[:-1]])
    for i in np.flatnonzero((m.interp == "C2") & ~((prev == "C1") & np.append(False, same[:-1])))[:5].tolist():
        m.problem(i, "a C2 (circle end point) must follow its C1 (the circle's via point)")
    switch = np.flatnonzero(np.concatenate([[False], m.tool[1:] != m.tool[:-1]]) & ~m.is_var)
    switch = switch[~m.is_var[switch - 1]]
    for i in switch[:5].tolist():
        what = f"the tool changes from H={int(m.tool[i - 1])} to H={int(m.tool[i])}"
        if s.tool_change_home is None:
            m.problem(i, f"{what}, but no tool change is defined (verify with the cell: --cell)")
            continue
        home = np.asarray(s.tool_change_home, dtype=float)
        if not m.at_home[i - 1]:
            m.problem(i, f"{what} away from the tool change's home pose ({', '.join(f'{v:g}' for v in home)} deg)")
            continue
        here = m.events[m.events[:, 0] == i]
        if s.tool_change_mode == "callp":
            ok = np.any((here[:, 2] == EVENT_CALL) & np.isin(here[:, 3], s.external_programs))
            need = f"CALLP {', '.join(map(str, s.external_programs))} (the cell's tool-change program)"
        else:
            ok = np.any((here[:, 2] == EVENT_WAIT) & (here[:, 3] == s.tool_change_input) & (here[:, 4] == 1))
            need = f"the operator's confirm, WAITI I{s.tool_change_input}"
        if not ok:
            m.problem(i, f"{what} at the home pose without {need} between the two moves")
        on = [f"O{o}" for o in _outputs_on(m, i)]
        if on:
            m.problem(i, f"{what} with {', '.join(on)} on (every enable output must be off for a tool change)")


def _output_states(m: _Moves, ports) -> dict[int, np.ndarray]:
    """Each output port's state (M,) bool at each move: the value of its last SETM before the move."""
    out = {}
    ev = m.events[m.events[:, 2] == EVENT_OUTPUT]
    moves = np.arange(len(m.q))
    for port in sorted(set(ports)):
        e = ev[ev[:, 3] == port]
        last = np.searchsorted(e[:, 0], moves, side="right") - 1
        out[port] = np.where(last >= 0, e[np.maximum(last, 0), 4] if len(e) else 0, 0).astype(bool)
    return out


def _outputs_on(m: _Moves, i: int) -> list[int]:
    """The output ports that are on at move i (set on by an earlier SETM and not off since)."""
    ev = m.events[(m.events[:, 2] == EVENT_OUTPUT) & (m.events[:, 0] <= i)]
    state: dict[int, int] = {}
    for port, value in ev[:, 3:5].tolist():
        state[port] = value
    return sorted(p for p, v in state.items() if v)


def _solve_moves(model: RobotModel, m: _Moves, s: VerifySettings, report: VerifyReport, checking=None):
    """TCP poses and joints of every simulated move, each on its tool's TCP: joint targets through
    FK, each run of Cartesian moves (one tool) through IK in the posture it started in (with
    interpolated samples), and the singularity measures along joint moves' interpolation.

    The samples go to m.samples, or with checking(pieces) (a SampleCheck made once the targets are
    known) to its feed, piece by piece; returns that SampleCheck (None without)."""
    models = {h: model.with_tool(s.tool_tcp[h]) if h in s.tool_tcp else model for h in np.unique(m.tool).tolist()}
    cart = ~m.is_joint & ~m.is_var
    cidx = np.flatnonzero(cart)
    m.cart = cart
    m.base = None if np.array_equal(model.base, np.eye(4)) else model.base
    joint = m.is_joint & ~m.is_var
    m.joint_rows = np.flatnonzero(joint)
    m.joint_T = np.empty((len(m.joint_rows), 4, 4))
    for h, mh in models.items():
        k = np.flatnonzero(m.tool[m.joint_rows] == h)
        if k.size:
            idx = m.joint_rows[k]
            m.q[idx] = m.values[idx]
            m.joint_T[k] = fk(mh, m.values[idx])
    if m.base is None:  # a target's position is its values' (pose_matrix copies them)
        m.xyz[cidx] = m.values[cidx, :3]
        m.xyz[m.joint_rows] = m.joint_T[:, :3, 3]
    else:  # through the base: the positions of the poses poses() builds, a piece at a time
        for a in range(0, len(m.q), RUN_PIECE):
            m.xyz[a : a + RUN_PIECE] = m.poses(a, min(a + RUN_PIECE, len(m.q)))[:, :3, 3]
    # runs: consecutive Cartesian moves of one tool share the posture they started in
    switch = np.concatenate([[False], m.tool[1:] != m.tool[:-1]])
    for i in np.flatnonzero(switch & cart & np.concatenate([[False], cart[:-1]]))[:5]:
        m.problem(
            int(i),
            f"the tool changes from H={int(m.tool[i - 1])} to H={int(m.tool[i])} between linear moves "
            "(a tool change needs the robot at rest: a joint move and a stop between them)",
        )
    starts = np.flatnonzero(cart & (~np.concatenate([[False], cart[:-1]]) | switch))
    ends = np.append(starts[1:], len(cart))
    ends = np.array([a + int(np.argmin(np.append(cart[a:e], False))) for a, e in zip(starts, ends)], dtype=int)
    # a long run is solved in pieces (bounded memory): each piece starts from the configuration the
    # one before ended in, so it keeps the run's posture and its joints' continuity
    pieces = [
        (r, a, min(a + RUN_PIECE, b)) for r, (a0, b) in enumerate(zip(starts, ends)) for a in range(a0, b, RUN_PIECE)
    ]
    check, counts = checking(pieces) if checking is not None else (None, None)
    try:
        _solve_pieces(model, models, m, s, pieces, counts, check, report)
    finally:
        if check is not None:
            check.close()
    return check


def _solve_pieces(
    model: RobotModel, models: dict, m: _Moves, s: VerifySettings, pieces: list, counts, check, report: VerifyReport
) -> None:
    """_solve_moves' runs piece by piece (models: each tool's), then the joint moves' samples: the samples
    go to check (each piece checked on its own thread while the next is solved), else to m.samples."""
    branches_used, failed, posture = set(), set(), {}
    for k, (run, a, b) in enumerate(pieces):
        if k % TRIM_PIECES == TRIM_PIECES - 1:
            release_free_memory(len(m.q))  # what the pieces before left free in the heap
        if run in failed:
            continue  # the run's first problem is reported; what follows it is not simulated
        mh = models[int(m.tool[a])]
        prev = m.q[a - 1] if a > 0 and np.isfinite(m.q[a - 1]).all() and m.tool[a - 1] == m.tool[a] else None
        # a later piece keeps the posture its run began in (not re-derived from the configuration)
        T = m.poses(a - 1, b) if prev is not None else m.poses(a, b)
        T_prev, T = (T[0], T[1:]) if prev is not None else (None, T)
        count = counts[k] if counts is not None else None
        qrun, fail = _solve_run(mh, T_prev, prev, T, m.interp[a:b], s, posture.get(run), count)
        if fail is not None:
            i, reason = fail
            m.problem(a + i, reason)
            failed.add(run)
            continue
        m.q[a:b] = qrun[0]
        m.sing[a:b] = qrun[2]
        if check is not None:
            check.feed_behind(k, qrun[3], a + qrun[4])
        else:
            m.samples.append(qrun[3])
            m.sample_move.append(a + qrun[4])
        branches_used.add(qrun[1])
        posture[run] = BRANCHES.index(qrun[1])
    report.branches = sorted(branches_used)
    ok_q = np.isfinite(m.q).all(axis=1)
    at_joint = np.flatnonzero(ok_q & m.is_joint)
    if at_joint.size:  # joint moves: the joints interpolated from the configuration before, target included
        before = np.maximum(at_joint - 1, 0)
        prev = np.where((at_joint > 0)[:, None] & ok_q[before][:, None], m.q[before], m.q[at_joint])
        t = np.linspace(0.0, 1.0, JOINT_MOVE_SAMPLES)[None, :, None]
        along = prev[:, None, :] + t * (m.q[at_joint] - prev)[:, None, :]
        m.sing[at_joint] = _singularity_measures(model, along.reshape(-1, 6)).reshape(len(at_joint), -1, 3).min(axis=1)
        if check is not None:
            check.feed_behind(len(pieces), along.reshape(-1, 6), np.repeat(at_joint, JOINT_MOVE_SAMPLES))
        else:
            m.samples.append(along.reshape(-1, 6))
            m.sample_move.append(np.repeat(at_joint, JOINT_MOVE_SAMPLES))
    if check is not None:
        check.wait()


def _sample_check(
    m: _Moves, s: VerifySettings, planned, pieces: list[tuple[int, int, int]]
) -> tuple[SampleCheck, list[np.ndarray]]:
    """The streamed collision check of _solve_moves' samples, with the count each piece of runs (and then
    the joint moves) will have when it is solved: (b - a) targets and the samples robot.interpolation
    puts on its straight moves, from the configuration before if that is known (a joint move, or the
    run's previous piece); JOINT_MOVE_SAMPLES along each joint move. And each piece's sample counts per
    move (what its solve interpolates: not counted twice)."""
    expected, per_piece = [], []
    for k, (run, a, b) in enumerate(pieces):
        first = k == 0 or pieces[k - 1][0] != run  # a run's first piece starts from what came before it
        known = a > 0 and m.tool[a - 1] == m.tool[a] and (not first or bool(np.isfinite(m.q[a - 1]).all()))
        seq = m.poses(a - 1, b) if known else m.poses(a, b)
        interp = m.interp[a:b] if known else m.interp[a + 1 : b]
        linear = np.concatenate([[False], interp != "P"])
        counts = sample_counts(seq, s.sample_mm, s.sample_deg, linear) if len(seq) > 1 else np.zeros(0, int)
        expected.append((b - a) + int(counts.sum()))
        per_piece.append(counts)
    joint = int((np.isfinite(m.q).all(axis=1) & m.is_joint).sum())
    expected.append(JOINT_MOVE_SAMPLES * joint)
    return SampleCheck(s.collisions, _collision_context(m, s, planned, None), expected), per_piece


def _check_limits(model: RobotModel, m: _Moves, s: VerifySettings, report: VerifyReport) -> None:
    """Every joint inside its limits by margin_deg."""
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    least, bad = np.inf, []
    for a in range(0, len(m.q), RUN_PIECE):  # a piece at a time: no (M,6) temporaries
        q = m.q[a : a + RUN_PIECE]
        ok_q = np.isfinite(q).all(axis=1)
        margin = np.minimum(q - lo, hi - q)
        if ok_q.any():
            least = min(least, float(margin[ok_q].min()))
        if len(bad) < 5:
            bad.extend((a + np.flatnonzero(ok_q & (margin < s.margin_deg).any(axis=1))[: 5 - len(bad)]).tolist())
    if np.isfinite(least):
        report.min_margin_deg = least
    for i in bad:
        j = int(np.argmin(np.minimum(m.q[i] - lo, hi - m.q[i])))
        m.problem(
            int(i),
            f"J{j + 1} = {m.q[i, j]:.3f} deg is within {s.margin_deg:g} deg of (or beyond) its limits "
            f"{lo[j]:g}..{hi[j]:g}",
        )


def _check_speeds(model: RobotModel, m: _Moves, s: VerifySettings, report: VerifyReport) -> None:
    """Joint speeds for the commanded TCP speeds within speed_fraction of their limits; the cycle time
    and the motion of every move (postproc.cycle: the motion model, DELAY dwells, tool changes)."""
    if len(m.q) < 2:
        return
    n = len(m.q)
    ports = [o for o in s.tool_outputs.values() if o is not None]
    states = _output_states(m, ports)
    on = np.zeros(n, dtype=bool)
    for port in ports:
        on |= states[port]
    ev = m.events
    delays = ev[ev[:, 2] == EVENT_DELAY]
    dwell_before = np.zeros(n)
    inside = delays[:, 0] < n
    np.add.at(dwell_before, delays[inside, 0], delays[inside, 4] / 1000.0)
    stop = np.zeros(n, dtype=bool)  # a dwell, a wait or a call stops the TCP at the target before it
    at = ev[np.isin(ev[:, 2], (EVENT_DELAY, EVENT_WAIT, EVENT_CALL)), 0]
    stop[at[(at > 0) & (at <= n)] - 1] = True
    by_level = MotionLimits.of(model).zone_mm(m.level)
    zone = np.where(np.isnan(m.zone_given), by_level, np.maximum(np.nan_to_num(m.zone_given), 0.0))
    changes = int(np.count_nonzero(m.tool[1:] != m.tool[:-1]))
    xyz = m.xyz
    ok = np.isfinite(xyz).all() and np.isfinite(m.speed).all()
    t = move_seconds(xyz, m.q, m.speed, m.pct, model.joint_max_speed)
    # (a million moves' columns are not copied where they are finite)
    report.cycle, seconds = program_cycle(
        model,
        xyz if ok else np.nan_to_num(xyz),
        m.q if np.isfinite(m.q).all() else np.nan_to_num(m.q),
        m.speed if ok else np.where(np.isfinite(m.speed), m.speed, 1.0),
        m.pct,
        on,
        zone,
        stop,
        m.accel_level,
        dwell_before,
        float(delays[:, 4].sum() / 1000.0),
        changes,
        s.tool_change_s,
        programmed=t,
    )
    report.move_seconds = seconds if ok else None
    report.duration_s = report.cycle.total_s
    speed, pct = m.speed[1:], m.pct[1:]
    lin = ~pct & np.isfinite(speed) & (speed > 0)
    t_lin = np.where(lin, t[1:], 0.0)
    timed = lin & (t_lin > 1e-9)
    report.max_speed_ratio, reported = 0.0, 0
    for a in range(0, n - 1, RUN_PIECE):  # (M-1,6) ratios a piece at a time
        b = min(a + RUN_PIECE, n - 1)
        # each joint's speed over its limit on the timed linear moves (0 elsewhere)
        ratio = np.subtract(m.q[a + 1 : b + 1], m.q[a:b])  # np.diff's steps, made absolute in place
        np.abs(ratio, out=ratio)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio /= t_lin[a:b, None]
            ratio /= model.joint_max_speed
        ratio[~timed[a:b]] = 0.0
        ratio[~np.isfinite(ratio)] = 0.0
        report.max_speed_ratio = max(report.max_speed_ratio, float(ratio.max()))  # finite everywhere (set above)
        for i in np.flatnonzero((ratio > s.speed_fraction).any(axis=1))[: 5 - reported]:
            j = int(np.argmax(ratio[i]))
            m.problem(
                a + int(i) + 1,
                f"J{j + 1} would turn at {ratio[i, j] * model.joint_max_speed[j]:.0f} deg/s at "
                f"S={speed[a + i]:g} mm/s (limit {model.joint_max_speed[j]:g} deg/s)",
            )
            reported += 1


def _on_plan(m: _Moves) -> np.ndarray:
    """(M,) moves that belong to the planned path: simulated, and not a tool change's move home."""
    return np.isfinite(m.xyz[:, 0]) & ~m.at_home


def _loaded_arm(model: RobotModel, m: _Moves, s: VerifySettings, report: VerifyReport) -> np.ndarray:
    """The loaded TCP positions (M,3) mm of the moves: the joints settled under each move's tool
    weight (robot.deflection.loaded_joints); sets the report's sag (loaded minus unloaded TCP as
    programmed, or, for pre-compensated targets, as the plan itself would sag)."""
    out = np.full((len(m.q), 3), np.nan)
    sag = np.full(len(m.q), np.nan)
    ok = np.isfinite(m.q).all(axis=1)
    for h in np.unique(m.tool[ok]):  # one batch per tool number
        rows = np.flatnonzero(ok & (m.tool == h))
        mass, com = s.tool_load.get(int(h), (0.0, (0.0, 0.0, 0.0)))
        load = ToolLoad.of(model, s.tool_tcp.get(int(h), model.tool), mass, com)
        q = m.q if len(rows) == len(m.q) else m.q[rows]  # (every move: not copied)
        qa = load.settled(q, SAG_TOL_DEG)  # one fixed point over the whole batch (its tolerance is on all)
        # the sag of the pose the loaded arm reaches (pre-compensated: the plan's), were it commanded as it is
        again = load.settled(qa, SAG_TOL_DEG) if s.compensated_deflection else None
        for a in range(0, len(rows), SAG_PIECE):  # the TCP positions a piece at a time: no (M,3) temporaries
            r, b = rows[a : a + SAG_PIECE], a + SAG_PIECE
            out[r] = load.tcp(qa[a:b])
            sagged = load.tcp(again[a:b]) if again is not None else out[r]
            sag[r] = row_norm(sagged - load.tcp(qa[a:b] if again is not None else q[a:b]))
        del q, qa, again
    on = _on_plan(m) & ok
    if on.any():
        report.sag_mm = (float(np.max(sag[on])), float(np.sqrt(np.mean(sag[on] ** 2))))
    report.compensated = s.compensated_deflection
    return out


def _check_plan(m: _Moves, planned, s: VerifySettings, report: VerifyReport, loaded: np.ndarray | None = None) -> None:
    """The TCP targets on the planned path (a Toolpath or points (N,3) mm) within path_tolerance_mm;
    for pre-compensated targets the loaded TCP positions (M,3) within max_loaded_error_mm instead."""
    tcp = m.xyz if loaded is None else loaded
    tol = s.path_tolerance_mm if loaded is None else s.max_loaded_error_mm
    on = np.flatnonzero(_on_plan(m))
    unsimulated = ~np.isfinite(tcp).all(axis=1)[on]
    if unsimulated.any():  # a loaded pose that could not be simulated is no pose on the plan
        m.problem(int(on[np.argmax(unsimulated)]), "the loaded arm could not be simulated at this move")
        on = on[~unsimulated]
    pts = tcp if len(on) == len(tcp) else tcp[on]  # (every move, as a rule: no copy)
    plan = np.asarray(planned.points if hasattr(planned, "points") else planned, dtype=float)
    match = None if len(pts) == len(plan) else plan_match(pts, plan, tol)
    if len(pts) == len(plan):  # a piece at a time: no (M,3) temporaries
        err = np.empty(len(pts))
        for a in range(0, len(pts), RUN_PIECE):
            err[a : a + RUN_PIECE] = row_norm(pts[a : a + RUN_PIECE] - plan[a : a + RUN_PIECE])
    elif match is not None:  # point for point, with repeats (a chunk's opening move): each to its own point
        err = matched_errors(pts, plan, *match)
    else:
        # both ways, on both cores (each query is independent: the same distances)
        err = np.concatenate([cKDTree(plan).query(pts, workers=-1)[0], cKDTree(pts).query(plan, workers=-1)[0]])
    report.path_error_mm = float(err.max()) if err.size else 0.0
    if loaded is not None:
        report.loaded_error_mm = (report.path_error_mm, float(np.sqrt(np.mean(err**2))) if err.size else 0.0)
    if report.path_error_mm > tol:
        i = 0
        if len(on) and (len(pts) == len(plan) or match is not None):
            k = int(np.argmax(err))  # a move's own distance, or a planned point's: named at its first move
            i = k if k < len(pts) else int(np.searchsorted(match[0], group_of(match[1], k - len(pts))))
        what = "TCP target" if loaded is None else "loaded TCP (pre-compensated for the tool's weight)"
        m.problem(
            int(on[i]) if len(on) else 0,
            f"{what} is {report.path_error_mm:.4f} mm from the planned path (tolerance {tol:g} mm)",
        )


def _singularity_measures(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """(N,3): wrist angle (deg), wrist-centre radius from the J1 axis (mm), elbow angle (deg)."""
    theta = model.to_dh(q)
    return np.column_stack(
        [wrist_angle(model, q, theta), wrist_centre_radius(model, q, theta), elbow_angle(model, q, theta)]
    )


_SINGULARITIES = (
    ("wrist", "deg", "J5 from 0/180 deg", "min_wrist_deg"),
    ("shoulder", "mm", "wrist centre from the J1 axis", "min_shoulder_mm"),
    ("elbow", "deg", "elbow from stretched/folded", "min_elbow_deg"),
)


def _check_singularities(
    sing: np.ndarray, s: VerifySettings, problem, warnings: list[str], report: VerifyReport
) -> None:
    """Moves that come within the singularity margins: problems (warnings if allowed)."""
    finite = np.isfinite(sing)
    for c, (name, unit, what, key) in enumerate(_SINGULARITIES):
        if finite[:, c].any():
            report.min_singularity[name] = float(sing[finite[:, c], c].min())
        limit = getattr(s, key)
        near = np.flatnonzero(finite[:, c] & (sing[:, c] < limit))
        if not near.size:
            continue
        if s.allow_singularities:
            warnings.append(
                f"{counted(near.size, 'move')} pass within {limit:g} {unit} of the {name} singularity "
                f"(smallest {what}: {sing[near, c].min():.2f} {unit}); allowed by the settings"
            )
            continue
        for i in near[:3]:
            problem(
                int(i),
                f"passes {sing[i, c]:.2f} {unit} from the {name} singularity ({what}; the margin is {limit:g} {unit})",
            )


def _solve_run(
    model: RobotModel,
    T_prev,
    q_prev,
    T: np.ndarray,
    interp: np.ndarray,
    s: VerifySettings,
    branch: int | None = None,
    count: np.ndarray | None = None,
):
    """Joint angles of a run of Cartesian moves in one posture, with interpolated samples; branch:
    the posture (an index of BRANCHES) when the run began in an earlier piece; count: the samples of
    each move (robot.interpolation.sample_counts), when they are known.

    Returns ((q (m,6), branch label), None) or (None, (index in run, reason)).
    """
    # poses in execution order: the run's start pose (if known), then samples + each target
    seq = T if T_prev is None else np.concatenate([T_prev[None], T])
    # linear[k]: the move into seq[k] is interpolated in Cartesian space
    linear = np.concatenate([[False], (interp if T_prev is not None else interp[1:]) != "P"])
    owner, poses = interpolate_poses(seq, s.sample_mm, s.sample_deg, linear, count)
    linear_pose = linear[owner]
    if T_prev is not None:
        owner = owner - 1  # -1: the start pose
    if branch is not None:
        b = branch
    elif q_prev is not None:
        b = int(branch_of(model, q_prev[None])[0])
        if b < 0:
            return None, (0, "the configuration before this move matches no IK branch")
    else:
        Q0, ex0 = ik(model, poses[:1], limits=False)
        if not ex0.any():
            return None, (0, f"the pose {tuple(np.round(pose_vector(poses[0])[0], 3))} is out of reach")
        lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
        b = int(np.argmax(np.where(ex0[0], np.minimum(Q0[0] - lo, hi - Q0[0]).min(axis=1), -np.inf)))
    # the run keeps its posture: only that branch is solved along it
    Qb, exb = ik(model, poses, limits=False, branches=[b])
    qb, ex = Qb[:, 0], exb[:, 0]
    if not ex.all():
        k = int(np.flatnonzero(~ex)[0])
        i = max(int(owner[k]), 0)
        if not ik(model, poses[k : k + 1], limits=False)[1].any():
            what = "the pose" if _is_target(owner, k) else "the straight line to the pose"
            return None, (i, f"{what} {tuple(np.round(pose_vector(poses[k])[0], 3))} is out of reach")
        return None, (
            i,
            f"branch flip: the posture {BRANCHES[b]} the run started in cannot reach "
            "this pose (another branch would be needed inside a continuous segment)",
        )
    # the controller turns each joint the short way between neighbouring points, from where it is
    u = unwrap_in_limits(
        qb,
        model.joint_limits[:, 0],
        model.joint_limits[:, 1],
        s.max_step_deg,
        free_steps=~linear_pose,
        ref=q_prev if q_prev is not None else qb[0],
        clamp=False,
    )
    if u.first_jump >= 0:
        k = int(u.first_jump)
        step = u.q[k] - u.q[k - 1]
        j = int(np.argmax(np.abs(step)))
        kind = "wrist" if j >= 3 else "arm"
        return None, (
            max(int(owner[k]), 0),
            f"branch flip ({kind}): J{j + 1} turns {abs(step[j]):.1f} deg "
            f"between neighbouring points of a linear segment",
        )
    qb = u.q
    mask = _target_mask(owner)
    targets = np.flatnonzero(mask)
    q_targets = qb[targets]
    # the smallest singularity measure over each target's incoming samples (the target included)
    meas = _singularity_measures(model, qb)
    sing = np.minimum.reduceat(meas, np.concatenate([[0], targets[:-1] + 1]), axis=0)  # a target's samples follow it
    if T_prev is not None:
        q_targets, sing = q_targets[1:], sing[1:]
    keep = owner >= 0  # every sample on the way into the run's targets, with the target it leads to
    return (q_targets, BRANCHES[b], sing, qb[keep], owner[keep]), None


def _target_mask(owner: np.ndarray) -> np.ndarray:
    return np.concatenate([owner[1:] != owner[:-1], [True]])


def _is_target(owner: np.ndarray, k: int) -> bool:
    return k == len(owner) - 1 or owner[k + 1] != owner[k]


def _collision_context(m: _Moves, s: VerifySettings, planned, loaded: np.ndarray | None) -> CollisionContext:
    """What the collision check needs per move: the tool, how much of the part stands (from the plan
    point each move reaches) and what the working end does; and why the part cannot be checked, when
    there is a part but no plan, or programs that do not follow the plan point for point. loaded: the
    loaded TCP positions (M,3) of pre-compensated targets, matched to the plan instead."""
    built = at = op = None
    unverified = []
    if s.collisions.has_part and not (planned is not None and hasattr(planned, "layer")):
        unverified.append("collisions with the part as built are not checked: no planned path")
    if planned is not None and hasattr(planned, "layer"):
        on = _on_plan(m)
        pos = m.xyz if loaded is None else loaded
        pos = pos if on.all() else pos[on]  # (every move, as a rule: no copy)
        tol = s.path_tolerance_mm if loaded is None else s.max_loaded_error_mm
        point = plan_points(pos, np.asarray(planned.points, dtype=float), tol)
        if point is not None:
            op_p, built_p = built_heights(planned)
            # a move off the plan (a tool change at home) keeps the state of the move before it
            last = np.maximum.accumulate(np.where(on, np.arange(len(on)), 0))
            index = np.cumsum(on) - 1
            at = point[np.maximum(index[last], 0)]
            op, built = op_p[at], built_p[at]  # per move: the check takes each sample's by its move
        elif s.collisions.has_part:  # a part to check against, but no way to know how much of it stands
            unverified.append(
                "collisions with the part as built are not checked: the programs do not "
                "follow the planned path point for point"
            )
    # a Cartesian move's samples lie on its straight line (robot.interpolation), a joint move's do not
    straight = ~m.is_joint & ~m.is_var
    return CollisionContext(m.tool, op, built, _work_codes(m, s, planned, at), at, unverified, straight)


def _check_collisions(
    m: _Moves,
    s: VerifySettings,
    planned,
    report: VerifyReport,
    program: str,
    loaded: np.ndarray | None = None,
    check: SampleCheck | None = None,
) -> None:
    """Robot links and the active tool against the cell, and the part as built, at every simulated
    configuration. With a part but no way to tell how much of it stands (no planned path, or
    programs that do not follow it point for point) the verdict is NOT VERIFIED, never PASSED.
    loaded: the loaded TCP positions (M,3) of pre-compensated targets, matched to the plan instead;
    check: the samples already checked as they were solved (postproc.sample_check), else m.samples."""
    if check is not None:
        if not check.fed:
            return
        ctx = check.context
        first, i, checked = check.first, check.first_move, check.checked
        dist, near, to = check.clearance()
    else:
        if not m.samples:
            return
        q = np.concatenate(m.samples)
        move = np.concatenate(m.sample_move)
        m.samples, m.sample_move = [], []  # held once, not twice (the pieces are not read again)
        ctx = _collision_context(m, s, planned, loaded)
        work = sample_work(ctx.work, move)
        r = s.collisions.check(q, ctx.tool, ctx.op, ctx.built, work, rows=move, straight=ctx.straight)
        first, i, checked = r.first, (int(move[r.first.index]) if r.first is not None else -1), r.checked
        dist, near, to = r.min_clearance_mm, int(move[r.min_clearance_at]), r.min_clearance_to
    report.unverified += [Problem(program, 0, 0, why) for why in ctx.unverified]
    report.collision_checks = checked
    if np.isfinite(dist):
        report.min_clearance_mm = dist
        report.clearance_where = f"{to}, {m.where(near)}"
    if first is not None:
        at, work = ctx.at, ctx.work
        doing = "while working" if work[i] else ("in a tool change" if m.at_home[i] else "while travelling")
        where = f"on the way to path point {int(at[i])}" if at is not None else f"on the way to move {i + 1}"
        m.problem(i, f"{first.describe(s.collisions.clearance)} {where} ({doing})")


#: The working end's contact rule (robot.collision) for each kind of work of a planned path.
WORK_CONTACT = {DEPOSIT: BEAD, INK: SURFACE, MACHINE: STOCK}


def _work_codes(m: _Moves, s: VerifySettings, planned, at: np.ndarray | None) -> np.ndarray:
    """What the working end does during each move (M,) (robot.collision's NO_WORK, BEAD, SURFACE,
    STOCK): the planned kind of the point it goes to (when the moves follow the plan), and only while
    its tool's enable output is on (when the cell names one); without a plan, the tool's own work
    while its output is on."""
    n = len(m.q)
    states = _output_states(m, [o for o in s.tool_outputs.values() if o is not None])
    on = np.zeros(n, dtype=bool)
    has_output = np.zeros(n, dtype=bool)
    for h, port in s.tool_outputs.items():
        rows = m.tool == h
        if port is not None:
            on[rows] = states[port][rows]
            has_output[rows] = True
    if at is not None:
        kinds = np.asarray(planned.kind)[at]
        code = np.select([kinds == k for k in WORK_CONTACT], list(WORK_CONTACT.values()), NO_WORK)
        return np.where(~has_output | on, code, NO_WORK).astype(np.int8)
    work = np.array([s.tool_work.get(int(h), NO_WORK) for h in m.tool.tolist()], dtype=np.int8)
    return np.where(on, work, NO_WORK).astype(np.int8)


def built_heights(path) -> tuple[np.ndarray, np.ndarray]:
    """For each point of a robot-frame path: the operation it belongs to (N,) (path.meta
    "operation_first_layer" for a multi-axis plan, else 0) and how far along the point's tool axis
    that operation's piece stands before it (N,) mm: the highest work point of its earlier layers
    for deposition (-inf in the first), +inf for machining a piece the path deposited (it is whole),
    for milling a piece the path did not deposit (a machining job: passes from the top down) the
    lowest pass before (+inf for the first), -inf for ink.

    A path that starts on a part already built up to path.meta "built_height_mm" (robohm adapt's
    re-planned layers) has its first operation stand that high from the start, and machines a
    part that stands that high (not a whole piece); deposition after such machining (a face mill)
    starts from the lowest cut."""
    kind = np.asarray(path.kind)
    layer = np.asarray(path.layer)
    firsts = np.asarray(path.meta.get("operation_first_layer", [0]), dtype=int)
    start = float(path.meta.get("built_height_mm", -np.inf))
    op = np.searchsorted(firsts, layer, side="right") - 1
    height = np.einsum("ij,ij->i", np.asarray(path.points, dtype=float), np.asarray(path.axis, dtype=float))
    out = np.full(len(kind), -np.inf)
    dep = kind == DEPOSIT
    laid_on = start
    if np.isfinite(start) and dep.any():
        milled = np.flatnonzero(kind[: np.argmax(dep)] == MACHINE)
        if len(milled):  # faced before the first bead: the layers start on the lowest cut
            laid_on = min(start, float(height[milled].min()))
    if dep.any():
        layers = np.unique(layer)
        top = np.full(len(layers), -np.inf)
        np.maximum.at(top, np.searchsorted(layers, layer[dep]), height[dep])
        # within an operation: the best of its earlier layers; a new operation starts from nothing
        # (the first from what already stands)
        op_of_layer = np.searchsorted(firsts, layers, side="right") - 1
        before = np.full(len(layers), -np.inf)
        for k in np.unique(op_of_layer):
            sel = np.flatnonzero(op_of_layer == k)
            before[sel] = np.maximum.accumulate(
                np.concatenate([[laid_on if k == op_of_layer[0] else -np.inf], top[sel]])
            )[:-1]
        out = before[np.searchsorted(layers, layer)]
    if np.isfinite(start):
        out[kind == MACHINE] = start
    else:
        machining = np.zeros(len(firsts), dtype=bool)
        np.logical_or.at(machining, op[kind == MACHINE], True)
        out[machining[op]] = np.inf
        ops = path.meta.get("operations")
        for k in np.flatnonzero(machining).tolist():
            laid = dep.any() if ops is None else any(o[0] == "deposit" and o[1] == ops[k][1] for o in ops[:k])
            if not laid:  # the stock stands whole, then milled down pass by pass
                _milled(out, op == k, kind == MACHINE, layer, height)
    return op, out


def _milled(out: np.ndarray, mine: np.ndarray, cut: np.ndarray, layer: np.ndarray, height: np.ndarray) -> None:
    """Into out, for the points of one operation (mine) that mills a standing piece layer by layer: how
    high the piece stands before each layer's pass (the lowest cut of the passes before, in path order;
    +inf before the first)."""
    idx = np.flatnonzero(mine)
    layers, first, where = np.unique(layer[idx], return_index=True, return_inverse=True)
    level = np.full(len(layers), np.inf)
    cuts = cut[idx]
    np.minimum.at(level, where.ravel()[cuts], height[idx][cuts])
    order = np.argsort(first, kind="stable")  # the layers in the order the path cuts them
    standing = np.concatenate([[np.inf], np.minimum.accumulate(level[order])[:-1]])
    before = np.empty(len(layers))
    before[order] = standing
    out[idx] = before[where.ravel()]
