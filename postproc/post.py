"""The post-processor interface every controller writer implements (RoboDK's shape).

Poses are 4x4 world -> TCP transforms in mm; joints are controller degrees (6,). A new
controller is one new subclass.
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np

_UNPRINTABLE = re.compile(r"[^\x20-\x7e]")


def comment_text(text: str, limit: int = 120) -> str:
    """Text made safe for a one-line comment of a controller file: printable ASCII only (newlines,
    control and non-ASCII characters become '?'), at most `limit` characters."""
    return _UNPRINTABLE.sub("?", str(text))[:limit]


class Post(ABC):
    """A program being written: motion, speed/zone/tool state, signals and comments."""

    @abstractmethod
    def prog_start(self, name: str) -> None:
        """Begin a program called `name` (header comments)."""

    @abstractmethod
    def prog_finish(self) -> None:
        """End the program."""

    @abstractmethod
    def move_j(self, pose: np.ndarray, joints: np.ndarray) -> None:
        """Joint-interpolated move to `joints` (deg); `pose` is its TCP pose."""

    @abstractmethod
    def move_l(self, pose: np.ndarray, joints: np.ndarray) -> None:
        """Linear TCP move to `pose`; `joints` (deg) is the configuration it arrives in."""

    @abstractmethod
    def move_c(self, pose1: np.ndarray, joints1: np.ndarray, pose2: np.ndarray, joints2: np.ndarray) -> None:
        """Circular move through pose1 to pose2."""

    @abstractmethod
    def set_speed(self, mm_s: float) -> None:
        """TCP speed for the following linear/circular moves, mm/s."""

    @abstractmethod
    def set_zone(self, mm: float) -> None:
        """Blending zone for the following moves, mm; negative means an exact stop."""

    @abstractmethod
    def set_tool(self, n: int) -> None:
        """Select tool number n (tool data lives in the controller)."""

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
    def save(self, folder: str | Path) -> list[Path]:
        """Write the program file(s) into folder; returns their paths."""
