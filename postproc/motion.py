"""A Toolpath as robot motion, for any controller: plan the joints once, then drive a Post.

plan_motion solves one IK branch for the whole path on the lines the robot will really
follow (long moves sampled as the verifier samples them); emit_toolpath turns the path's
segments into moves, tool signals and dwells through the Post interface (postproc.post).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from postproc.cycle import CycleClock, CycleTime
from postproc.post import Post
from postproc.settings import CellSignals, MotionSettings, VerifySettings
from robot.deflection import ToolLoad
from robot.exceptions import InputError
from robot.jointpath import JointPath
from robot.kinematics import BRANCHES, fk
from robot.model import RobotModel
from robot.pathsolve import solve_path
from robot.poses import tool_frames
from robot.toolchange import ToolChange
from slicing.toolpath import DEPOSIT, INK, KIND_NAMES, MACHINE, TRAVEL, Toolpath


@dataclass(frozen=True, eq=False)
class ToolUse:
    """The tool a kind of work uses: name, controller tool number h (H=), flange -> TCP (4x4), enable
    output, mass (kg) and centre of mass (mm, flange frame)."""

    name: str
    h: int
    tcp: np.ndarray
    output: int | None
    mass_kg: float = 0.0
    com_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)


def default_tools(model: RobotModel, h: int = 1, signals: CellSignals | None = None) -> dict[int, ToolUse]:
    """Without a cell: every kind on the robot's own TCP and tool h, switched by the signals' outputs."""
    s = signals or CellSignals()
    return {
        DEPOSIT: ToolUse("extruder", h, model.tool, s.extruder_enable),
        INK: ToolUse("ink", h, model.tool, s.ink_enable),
        MACHINE: ToolUse("spindle", h, model.tool, s.spindle_enable),
    }


@dataclass(frozen=True)
class PlannedMotion:
    """The robot's motion along a path: TCP poses (N,4,4), which points are reached by a joint
    move (N,) bool (travel moves that turn the tool axis, and the first point after a tool
    change), the joints (N,6 in a JointPath: one IK branch per tool), the tool of each point
    (N,) as an index into tools, and the tool change to use between them."""

    poses: np.ndarray
    joint_move: np.ndarray
    joints: JointPath
    tool: np.ndarray
    tools: tuple[ToolUse, ...]
    change: ToolChange | None = None
    outputs: dict = field(default_factory=dict)  # the enable output of each kind of work


def point_tools(path: Toolpath, tools: dict[int, ToolUse]) -> tuple[np.ndarray, tuple[ToolUse, ...]]:
    """The tool of every point (N,) (an index into the returned distinct tools): a work point's
    kind decides; a travel point takes the tool of the next work segment (the last one's at the end)."""
    kinds = np.unique(path.kind[path.kind != TRAVEL])
    for k in kinds:
        if int(k) not in tools:
            raise InputError(f"the path has {KIND_NAMES[int(k)]} segments but no tool is set for them")
    distinct: list[ToolUse] = []  # one per tool number: two kinds of work on one tool need no change
    for k in sorted(tools):
        if k in kinds and all(t.h != tools[k].h for t in distinct):
            distinct.append(tools[k])
    if not distinct:
        distinct = [next(iter(tools.values()))]
    code = np.full(len(path), -1)
    for k in kinds:
        code[path.kind == k] = next(i for i, t in enumerate(distinct) if t.h == tools[int(k)].h)
    # travel points: the next work point's tool (backward fill), then the previous one's at the end
    idx = np.where(code >= 0, np.arange(len(code)), len(code))
    nxt = np.minimum.accumulate(idx[::-1])[::-1]
    code = np.where(nxt < len(code), code[np.minimum(nxt, len(code) - 1)], -1)
    last = np.where(code >= 0, np.arange(len(code)), -1)
    prev = np.maximum.accumulate(last)
    code = np.where(code >= 0, code, np.where(prev >= 0, code[np.maximum(prev, 0)], 0))
    return code, tuple(distinct)


def plan_motion(
    model: RobotModel,
    path: Toolpath,
    motion: MotionSettings | None = None,
    verify: VerifySettings | None = None,
    tools: dict[int, ToolUse] | None = None,
    change: ToolChange | None = None,
) -> PlannedMotion:
    """Poses and joints of a robot-frame path (frame "base"), held to the verifier's limits.

    The first point is reached by a joint move; travel moves turning the tool axis by more than
    motion.reorient_deg are joint moves (a straight move could sweep the wrist through a
    singularity); every other point is reached by a straight move in one IK branch per tool,
    solved on that tool's TCP. Where the tool changes, the robot goes to change.home_deg and the
    next point is reached by a joint move; a path with several tools needs a change.
    """
    motion = motion or MotionSettings()
    vs = verify or VerifySettings()
    if getattr(path, "frame", None) != "base":
        raise InputError(
            "the toolpath must be in the robot's world frame (frame 'base'); "
            "place the part first (a Placement's T_base_part)"
        )
    tools = tools or default_tools(model)
    code, distinct = point_tools(path, tools)
    z = np.asarray(path.axis, dtype=float)
    ref = np.asarray(motion.x_ref, dtype=float)
    across = np.linalg.norm(np.cross(z / np.linalg.norm(z, axis=1, keepdims=True), ref / np.linalg.norm(ref)), axis=1)
    if len(path) and np.all(across < 1e-6):  # at no point does x_ref say how the tool turns about its axis
        raise InputError(
            f"[placement] x_ref = {list(motion.x_ref)} lies along the tool axis at every point: it cannot set the "
            "tool's turn about its axis; give a direction across it (e.g. [1, 0, 0] for a vertical tool)"
        )
    poses = tool_frames(path.points, path.axis, motion.x_ref)
    turn = np.zeros(len(path), dtype=bool)
    if len(path) > 1:
        cosang = np.clip(np.einsum("ij,ij->i", path.axis[1:], path.axis[:-1]), -1.0, 1.0)
        turn[1:] = (np.degrees(np.arccos(cosang)) > motion.reorient_deg) & (path.kind[1:] == TRAVEL)
    starts = np.flatnonzero(np.concatenate([[True], code[1:] != code[:-1]]))
    if len(starts) > 1 and change is None:
        names = ", ".join(t.name for t in distinct)
        raise InputError(f"the path uses the tools {names}: the cell needs a [tool_change] to switch between them")
    turn[starts[1:]] = True  # after a tool change the robot comes from the home pose: a joint move
    whole = len(starts) == 1  # one tool: its solve is the plan's joints (no copy of them)
    if not whole:
        q, flags, margin = np.empty((len(path), 6)), np.zeros(len(path), dtype=np.uint8), np.empty(len(path))
    labels = []
    for a, b in zip(starts, np.append(starts[1:], len(path))):
        use = distinct[code[a]]
        q_start = motion.q_start if a == 0 else change.home_deg
        jp = solve_path(
            model.with_tool(use.tcp),
            poses[a:b],
            q_start=None if q_start is None else np.asarray(q_start, dtype=float),
            max_step_deg=vs.max_step_deg,
            sample_mm=vs.sample_mm,
            sample_deg=vs.sample_deg,
            joint_moves=turn[a:b],
            min_margin_deg=vs.margin_deg,
        )
        if whole:
            q, flags, margin = jp.q, jp.flags.astype(np.uint8, copy=False), jp.margin
        else:
            q[a:b], flags[a:b], margin[a:b] = jp.q, jp.flags, jp.margin
        labels.append(jp.label)
    joints = JointPath(q=q, branch=BRANCHES.index(labels[0]), label=labels[0], flags=flags, margin=margin)
    outputs = {k: t.output for k, t in tools.items()}
    return PlannedMotion(poses, turn, joints, code, distinct, change, outputs)


def precompensate_motion(model: RobotModel, plan: PlannedMotion) -> PlannedMotion:
    """The plan with every target moved so that the arm, bent by its tool's weight on the joint
    springs (robot.deflection), lands on the planned pose: joints q_plan - K^-1 J^T W and their
    poses, per tool (its mass at its centre of mass)."""
    q = plan.joints.q.copy()
    poses = plan.poses.copy()
    for k, use in enumerate(plan.tools):  # one batch per tool
        rows = plan.tool == k
        if not rows.any() or use.mass_kg <= 0:
            continue
        load = ToolLoad.of(model, use.tcp, use.mass_kg, use.com_mm)
        q[rows] = load.precompensate(plan.joints.q[rows])
        poses[rows] = fk(load.tool_model, q[rows])
    return replace(plan, poses=poses, joints=replace(plan.joints, q=q))


def emit_toolpath(
    post: Post,
    path: Toolpath,
    plan: PlannedMotion,
    name: str,
    motion: MotionSettings | None = None,
    signals: CellSignals | None = None,
) -> CycleTime:
    """Write a planned path through `post`, from prog_start to prog_finish; its cycle time, counted
    as the verifier counts the program read back (postproc.cycle).

    Each work segment is bracketed by its tool's enable output with prime/retract dwells and ends
    in an exact stop; every move carries its tool's number. Between tools the robot goes to the
    change's home pose and waits for the operator (or calls the tool-change program). After each
    work segment, with every output off, the post is told a restart point (where a chunk may begin).
    """
    motion = motion or MotionSettings()
    signals = signals or CellSignals()
    jp = plan.joints
    change_s = plan.change.seconds if plan.change is not None else 0.0
    clock = CycleClock(post.model, post.joint_speed_pct, change_s, post.accel_level)
    first = plan.tools[plan.tool[0]]
    post.prog_start(name)
    post.comment(f"{len(path)} points, IK branch {jp.label}, {post.tool_name(first.h)}")
    post.set_tool(first.h)
    post.set_zone(motion.travel_zone_mm)
    post.moves_j(jp.q[:1], zone=np.array([-1.0]))
    clock.moves(plan.poses[0, :3, 3], jp.q[:1], None, False, post.blend_zone(np.array([-1.0])))
    current = int(plan.tool[0])
    for kind, a, b in path.segments():
        a = max(a, 1)  # point 0 was the joint move
        if a >= b:
            continue
        if int(plan.tool[a]) != current:
            _tool_change(post, plan, current, int(plan.tool[a]), clock)
            current = int(plan.tool[a])
        use = plan.tools[current]
        if kind == TRAVEL:
            zone = np.full(b - a, motion.travel_zone_mm)
            zone[-1] = -1.0  # arrive exactly where the next segment starts
            _moves(post, plan, a, b, zone, jp.label, path.speed, clock, False)
            continue
        if kind == DEPOSIT and signals.extruder_ready is not None:
            post.wait_di(signals.extruder_ready, 1)
            clock.stop()
        post.comment(f"work segment, points {a}..{b - 1}")
        port = plan.outputs.get(kind, use.output)
        if port is not None:
            post.set_do(port, 1)
        if motion.prime_s > 0:
            post.pause(motion.prime_s)
            clock.dwell(motion.prime_s)
        zone = np.full(b - a, motion.work_zone_mm)
        zone[-1] = -1.0
        _moves(post, plan, a, b, zone, jp.label, path.speed, clock, port is not None)
        if port is not None:
            post.set_do(port, 0)
        if motion.retract_s > 0:
            post.pause(motion.retract_s)
            clock.dwell(motion.retract_s)
        post.restart_point(jp.q[b - 1], int(path.layer[b - 1]))
    post.prog_finish()
    return clock.result()


def _moves(post: Post, plan: PlannedMotion, a: int, b: int, zone, label: str, speed, clock, work: bool) -> None:
    """Points a..b-1 as runs of straight moves and of joint moves (re-orienting travel, after a tool
    change), counted on the clock (work: with the tool's enable output on)."""
    t = plan.joint_move[a:b]
    cuts = np.flatnonzero(np.diff(t.astype(int))) + 1
    for u, w in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [b - a]])):
        q, xyz = plan.joints.q[a + u : a + w], plan.poses[a + u : a + w, :3, 3]
        if t[u]:
            post.moves_j(q, zone=zone[u:w])
            clock.moves(xyz, q, None, work, post.blend_zone(zone[u:w]))
        else:
            post.moves_l(plan.poses[a + u : a + w], speed[a + u : a + w], zone[u:w], branch=label)
            clock.moves(xyz, q, post.written_speed(speed[a + u : a + w]), work, post.blend_zone(zone[u:w]))


def _tool_change(post: Post, plan: PlannedMotion, old: int, new: int, clock: CycleClock) -> None:
    """Home pose, then the operator's confirm (or the cell's tool-change program), then the new tool."""
    change = plan.change
    a, b = plan.tools[old], plan.tools[new]
    post.comment(f"tool change: {a.name} ({post.tool_name(a.h)}) -> {b.name} ({post.tool_name(b.h)})")
    home = np.asarray(change.home_deg, dtype=float).reshape(1, 6)
    post.moves_j(home, zone=np.array([-1.0]))
    clock.moves(fk(post.model.with_tool(a.tcp), home)[0, :3, 3], home, None, False, np.zeros(1))
    clock.tool_change()
    if change.mode == "pause":
        post.comment(f"operator: fit the {b.name}, then confirm on input {change.confirm_input}")
        post.wait_di(change.confirm_input, 1)
    else:
        post.call_program(change.program)
    post.set_tool(b.h)
