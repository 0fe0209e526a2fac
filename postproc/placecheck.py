"""A placement candidate's motion against the cell, on a subsample: what the placement search asks of a
candidate before it keeps it (robot.placement's accept).

The candidate's path (robot frame) is planned as the post will plan it (postproc.motion: each
operation on its tool, tool changes, one IK branch per tool), then the robot and its tool are checked
with the verifier's collision model (robot.collision, the part as built included) at up to
`per_layer` points of every layer and along every joint move. Verification of the written programs
stays the final word; this only keeps the search from choosing what it would refuse.
"""

from __future__ import annotations

import numpy as np

from postproc.motion import ToolUse, plan_motion
from postproc.settings import MotionSettings, VerifySettings
from postproc.verify import JOINT_MOVE_SAMPLES, WORK_CONTACT, built_heights
from robot.collision import NO_WORK, CellCollisions
from robot.exceptions import PlanningError
from robot.model import RobotModel
from robot.toolchange import ToolChange
from slicing.toolpath import Toolpath

#: Path points checked per layer (evenly spread, the layer's first and last among them).
PER_LAYER = 32


def layer_subsample(layer: np.ndarray, per_layer: int = PER_LAYER) -> np.ndarray:
    """Indices of up to per_layer points of each layer (N,), evenly spread over the layer's points
    in path order (its first and last kept), sorted."""
    order = np.argsort(layer, kind="stable")
    _, first, count = np.unique(layer[order], return_index=True, return_counts=True)
    rank = np.arange(len(layer)) - np.repeat(first, count)
    size = np.repeat(count, count)
    # evenly spread ranks: keep rank r where floor(r * (k - 1) / (n - 1)) steps up (or every one when n <= k)
    k = np.minimum(size, per_layer)
    slot = np.floor(rank * (k - 1) / np.maximum(size - 1, 1)).astype(int)
    prev = np.floor((rank - 1) * (k - 1) / np.maximum(size - 1, 1)).astype(int)
    keep = (rank == 0) | (slot != prev) | (rank == size - 1)
    return np.sort(order[keep])


def motion_fault(
    robot: RobotModel,
    path: Toolpath,
    tools: dict[int, ToolUse],
    change: ToolChange | None,
    motion: MotionSettings,
    verify: VerifySettings,
    collisions: CellCollisions,
    per_layer: int = PER_LAYER,
) -> str | None:
    """None when the robot-frame path's planned motion is clear of the cell (see the module doc), else
    what goes wrong, in one phrase ("link 4 collides with table (3.20 mm deep) at path point 812").
    PlanningError when the tool meets the part as built at a point of the path: no placement helps."""
    try:
        plan = plan_motion(robot, path, motion, verify, tools, change)
    except PlanningError as exc:
        return f"cannot be planned ({exc})"
    q = plan.joints.q
    h = np.array([t.h for t in plan.tools])[plan.tool]
    op, built = built_heights(path)
    code = np.select([path.kind == k for k in WORK_CONTACT], list(WORK_CONTACT.values()), NO_WORK).astype(np.int8)
    sub = layer_subsample(np.asarray(path.layer), per_layer)
    # joint moves: the joints interpolated into point i, by way of the home pose where the tool changes
    turns = np.flatnonzero(plan.joint_move[1:]) + 1
    change = plan.tool[turns] != plan.tool[turns - 1]
    start, end, tool = q[turns - 1].copy(), q[turns].copy(), h[turns].copy()
    if change.any() and plan.change is not None:
        home = np.asarray(plan.change.home_deg, dtype=float)
        c = turns[change]
        start[change] = home  # home -> the new tool's first point; and the old tool's way home:
        start = np.concatenate([start, q[c - 1]])
        end = np.concatenate([end, np.broadcast_to(home, (len(c), 6))])
        tool = np.concatenate([tool, h[c - 1]])
        turns = np.concatenate([turns, c - 1])
    t = np.linspace(0.0, 1.0, JOINT_MOVE_SAMPLES)[None, :, None]
    swing = (start[:, None] + t * (end - start)[:, None]).reshape(-1, 6)
    at = np.concatenate([sub, np.repeat(turns, JOINT_MOVE_SAMPLES)])
    work = np.concatenate([code[sub], np.full(len(swing), NO_WORK, np.int8)])
    hh = np.concatenate([h[sub], np.repeat(tool, JOINT_MOVE_SAMPLES)])
    r = collisions.check(np.concatenate([q[sub], swing]), hh, op[at], built[at], work, smallest=False)
    if r.first is None:
        return None
    c, point = r.first, int(at[r.first.index])
    if c.obstacle == "the part as built so far" and not c.robot_part.startswith("link") and r.first.index < len(sub):
        # the tool against the part along the path: the part and its path move together, no placement helps
        raise PlanningError(
            f"the path drives the {c.robot_part} {c.depth_mm:.2f} mm into the part as built at path point {point} "
            f"(layer {int(path.layer[point])}) wherever the part is placed: the build plan or the [process] "
            "settings (layer height, track width, clearance_mm) must change"
        )
    return f"{c.describe(collisions.clearance)} at path point {point}"
