"""A Toolpath as robot motion, for any controller: plan the joints once, then drive a Post.

plan_motion solves one IK branch for the whole path on the lines the robot will really
follow (long moves sampled as the verifier samples them); emit_toolpath turns the path's
segments into moves, tool signals and dwells through the Post interface (postproc.post).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from postproc.post import Post
from postproc.verify import VerifySettings
from robot.exceptions import InputError
from robot.jointpath import JointPath
from robot.kinematics import solve_path
from robot.model import RobotModel
from robot.poses import tool_frames
from slicing.toolpath import DEPOSIT, INK, MACHINE, TRAVEL, Toolpath


@dataclass(frozen=True)
class CellSignals:
    """Which controller I/O means what in this cell (per-cell settings, not hard-coded)."""

    extruder_enable: int = 11  # output: screw extruder runs while ON
    ink_enable: int = 12  # output: ink valve
    laser_enable: int = 13  # output: laser / spindle of the deposition head
    spindle_enable: int = 14  # output: machining spindle
    extruder_ready: int | None = None  # input the robot waits for before a deposit segment (None: no wait)


@dataclass(frozen=True)
class MotionSettings:
    """How a Toolpath becomes motion: zones (mm), dwell times (s) and the tool's spin reference."""

    work_zone_mm: float = 1.0  # blending inside work segments
    travel_zone_mm: float = 10.0  # blending of travel moves
    prime_s: float = 0.5  # dwell after switching the tool on, before the first work move
    retract_s: float = 0.3  # dwell after switching it off
    x_ref: tuple[float, float, float] = (1.0, 0.0, 0.0)  # tool x is this, projected off the tool axis
    reorient_deg: float = 10.0  # travel moves turning the tool axis more than this are joint moves
    q_start: tuple[float, ...] | None = None  # joints (deg) the robot starts from: picks the IK branch


@dataclass(frozen=True)
class PlannedMotion:
    """The robot's motion along a path: TCP poses (N,4,4), which points are reached by a joint
    move (N,) bool (travel moves that turn the tool axis), and the joints (one IK branch)."""

    poses: np.ndarray
    joint_move: np.ndarray
    joints: JointPath


def plan_motion(
    model: RobotModel, path: Toolpath, motion: MotionSettings | None = None, verify: VerifySettings | None = None
) -> PlannedMotion:
    """Poses and joints of a robot-frame path (frame "base"), held to the verifier's limits.

    The first point is reached by a joint move; travel moves turning the tool axis by more than
    motion.reorient_deg are joint moves (a straight move could sweep the wrist through a
    singularity); every other point is reached by a straight move in one IK branch.
    """
    motion = motion or MotionSettings()
    vs = verify or VerifySettings()
    if getattr(path, "frame", None) != "base":
        raise InputError(
            "the toolpath must be in the robot's world frame (frame 'base'); "
            "place the part first (a Placement's T_base_part)"
        )
    poses = tool_frames(path.points, path.axis, motion.x_ref)
    turn = np.zeros(len(path), dtype=bool)
    if len(path) > 1:
        cosang = np.clip(np.einsum("ij,ij->i", path.axis[1:], path.axis[:-1]), -1.0, 1.0)
        turn[1:] = (np.degrees(np.arccos(cosang)) > motion.reorient_deg) & (path.kind[1:] == TRAVEL)
    jp = solve_path(
        model,
        poses,
        q_start=None if motion.q_start is None else np.asarray(motion.q_start),
        max_step_deg=vs.max_step_deg,
        sample_mm=vs.sample_mm,
        sample_deg=vs.sample_deg,
        joint_moves=turn,
        min_margin_deg=vs.margin_deg,
    )
    return PlannedMotion(poses, turn, jp)


def emit_toolpath(
    post: Post,
    path: Toolpath,
    plan: PlannedMotion,
    name: str,
    motion: MotionSettings | None = None,
    signals: CellSignals | None = None,
    tool_output: int | None = None,
    tool_kind: int | None = None,
) -> None:
    """Write a planned path through `post`, from prog_start to prog_finish.

    Each work segment is bracketed by its tool signal (by kind: deposit -> extruder_enable,
    ink -> ink_enable, machine -> spindle_enable; or `tool_output` for the segments of
    `tool_kind`, e.g. a laser for deposition) with prime/retract dwells, and ends in an exact stop.
    """
    motion = motion or MotionSettings()
    signals = signals or CellSignals()
    jp, poses, turn = plan.joints, plan.poses, plan.joint_move
    post.prog_start(name)
    post.comment(f"{len(path)} points, IK branch {jp.label}, {post.tool_name(post.tool)}")
    post.set_zone(motion.travel_zone_mm)
    post.moves_j(jp.q[:1], zone=np.array([-1.0]))
    output = {DEPOSIT: signals.extruder_enable, INK: signals.ink_enable, MACHINE: signals.spindle_enable}
    for kind, a, b in path.segments():
        a = max(a, 1)  # point 0 was the joint move
        if a >= b:
            continue
        if kind == TRAVEL:
            zone = np.full(b - a, motion.travel_zone_mm)
            zone[-1] = -1.0  # arrive exactly where the next segment starts
            # runs of straight and of joint (re-orienting) moves, in order
            t = turn[a:b]
            cuts = np.flatnonzero(np.diff(t.astype(int))) + 1
            for u, w in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [b - a]])):
                if t[u]:
                    post.moves_j(jp.q[a + u : a + w], zone=zone[u:w])
                else:
                    post.moves_l(poses[a + u : a + w], path.speed[a + u : a + w], zone[u:w], branch=jp.label)
            continue
        mine = tool_output is not None and kind == (tool_kind if tool_kind is not None else kind)
        port = tool_output if mine else output[kind]
        if kind == DEPOSIT and signals.extruder_ready is not None:
            post.wait_di(signals.extruder_ready, 1)
        post.comment(f"work segment, points {a}..{b - 1}")
        post.set_do(port, 1)
        if motion.prime_s > 0:
            post.pause(motion.prime_s)
        zone = np.full(b - a, motion.work_zone_mm)
        zone[-1] = -1.0
        post.moves_l(poses[a:b], path.speed[a:b], zone, branch=jp.label)
        post.set_do(port, 0)
        if motion.retract_s > 0:
            post.pause(motion.retract_s)
    post.prog_finish()
