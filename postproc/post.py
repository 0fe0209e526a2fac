"""The post-processor interface every controller writer implements (RoboDK's shape, in batches).

Poses are 4x4 world -> TCP transforms in mm; joints are controller degrees (N,6). The
controller-neutral emitter (postproc.motion.emit_toolpath) drives a writer only through these
calls, so a new controller is one new subclass: postproc.nachi.NachiPost writes NACHI AX/FD
programs, postproc.motion_csv.MotionCsvPost a plain motion list.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np

from robot.exceptions import InputError
from robot.poses import pose_vector

_UNPRINTABLE = re.compile(r"[^\x20-\x7e]")


def comment_text(text: str, limit: int = 120) -> str:
    """Text made safe for a one-line comment of a controller file: printable ASCII only (newlines,
    control and non-ASCII characters become '?'), at most `limit` characters."""
    return _UNPRINTABLE.sub("?", str(text))[:limit]


class Post(ABC):
    """A program being written: motion in batches, speed/zone/tool state, signals and comments."""

    def __init__(self, tool: int = 1) -> None:
        self.speed = 50.0  # mm/s of the following single linear/circular moves
        self.zone = 1.0  # mm; negative: exact stop
        self.tool = int(tool)
        self.tools = {self.tool}  # every tool number the program selects
        self.joint_speed_pct = 10.0  # R= of joint moves, percent of each joint's top speed
        #: where a program may be cut into chunks: (instruction count so far, joints there (6,), layer, tool)
        self.restart_points: list[tuple[int, np.ndarray, int, int]] = []

    # -- program ----------------------------------------------------------------------------
    @abstractmethod
    def prog_start(self, name: str) -> None:
        """Begin a program called `name` (header comments)."""

    @abstractmethod
    def prog_finish(self) -> None:
        """End the program."""

    @abstractmethod
    def texts(self) -> dict[str, str]:
        """The program's files: name -> text, exactly as they are to be written (ASCII)."""

    def save(self, folder: str | Path) -> list[Path]:
        """Write texts() into folder (bytes as given); their paths."""
        return write_texts(self.texts(), folder)

    # -- motion -----------------------------------------------------------------------------
    @abstractmethod
    def moves_j(self, joints: np.ndarray, zone: np.ndarray | None = None) -> None:
        """Joint-interpolated moves to joints (N,6) deg; zone (N,) mm (None: the current zone)."""

    @abstractmethod
    def moves_l(self, poses: np.ndarray, speed: np.ndarray, zone: np.ndarray, branch: str | None = None) -> None:
        """Linear TCP moves to poses (N,4,4) at speed (N,) mm/s with zone (N,) mm; `branch` is the IK
        branch label (robot.kinematics.BRANCHES) the robot keeps along them."""

    @abstractmethod
    def move_c(self, pose1: np.ndarray, joints1: np.ndarray, pose2: np.ndarray, joints2: np.ndarray) -> None:
        """Circular move through pose1 to pose2 at the current speed and zone."""

    #: the program's acceleration level (NACHI AC=; 0 normal)
    accel_level = 0

    def blend_zone(self, zone: np.ndarray) -> np.ndarray:
        """The zone (mm) the controller blends each target within, for requested zones (N,) mm
        (negative: an exact stop, 0 mm): as the program will say it."""
        return np.maximum(np.asarray(zone, dtype=float), 0.0)

    def written_speed(self, speed: np.ndarray) -> np.ndarray:
        """The S= speeds (mm/s) the program will say for speeds (N,) mm/s (printed to 0.1)."""
        return np.round(np.asarray(speed, dtype=float), 1)

    def move_j(self, joints: np.ndarray) -> None:
        """One joint move to joints (6,) deg at the current zone."""
        self.moves_j(np.asarray(joints, dtype=float).reshape(1, 6))

    def move_l(self, pose: np.ndarray, branch: str | None = None) -> None:
        """One linear move to pose (4,4) at the current speed and zone."""
        self.moves_l(
            np.asarray(pose, dtype=float).reshape(1, 4, 4), np.array([self.speed]), np.array([self.zone]), branch
        )

    # -- state ------------------------------------------------------------------------------
    def set_speed(self, mm_s: float) -> None:
        """TCP speed of the following single linear/circular moves, mm/s."""
        if not (np.isfinite(mm_s) and mm_s > 0):
            raise InputError(f"speed must be a positive number of mm/s, got {mm_s!r}")
        self.speed = float(mm_s)

    def set_zone(self, mm: float) -> None:
        """Blending zone of the following moves, mm; negative means an exact stop."""
        self.zone = float(mm)

    def set_tool(self, n: int) -> None:
        """Select tool number n (the tool data lives in the controller)."""
        self.tool = int(n)
        self.tools.add(self.tool)

    def tool_name(self, n: int) -> str:
        """How the controller's programs name tool n (for comments)."""
        return f"tool {n}"

    # -- signals and notes ------------------------------------------------------------------
    @abstractmethod
    def set_do(self, n: int, value: int) -> None:
        """Set digital output n to value (0 or 1)."""

    @abstractmethod
    def wait_di(self, n: int, value: int) -> None:
        """Wait until digital input n reads value (0 or 1)."""

    @abstractmethod
    def pause(self, s: float) -> None:
        """Dwell for s seconds."""

    @abstractmethod
    def comment(self, text: str) -> None:
        """A comment line."""

    @abstractmethod
    def call_program(self, number: int) -> None:
        """Call controller program `number` (it returns here)."""

    @abstractmethod
    def instruction_count(self) -> int:
        """How many instructions (lines of the program body) are written so far."""

    def restart_point(self, joints: np.ndarray, layer: int) -> None:
        """Mark the current place as one a program may be cut at: every output is off and the robot
        is at `joints` (6,) deg, after a work segment of `layer`."""
        point = (self.instruction_count(), np.asarray(joints, dtype=float).copy(), int(layer), self.tool)
        self.restart_points.append(point)


def target_values(base_inv: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Controller targets (N,6) of world -> TCP poses (N,4,4): (x, y, z, Rz, Ry, Rx) in the robot's
    base frame (mm, deg; R = Rz Ry Rx), rounded to the 0.001 the programs print (no -0.0)."""
    base_poses = base_inv @ np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    return np.round(pose_vector(base_poses), 3) + 0.0


def write_texts(texts: dict[str, str], folder: str | Path) -> list[Path]:
    """Write program texts (ASCII, line endings as given) into folder; their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for n, t in texts.items():
        p = folder / n
        p.write_bytes(t.encode("ascii"))
        paths.append(p)
    return paths
