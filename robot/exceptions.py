"""robohm's exception hierarchy: one root, one subclass per kind of failure.

Every package raises these (they are plain types, importable from anywhere), and the CLI
maps each to one clear message and an exit code.
"""

from __future__ import annotations


class RobohmError(Exception):
    """Root of every error robohm raises on purpose."""

    exit_code = 1


class InputError(RobohmError):
    """Bad input: a file, line, key or value that is not what was expected.

    The message names where the problem is (file, line or key) and what was expected.
    """

    exit_code = 2


class UnsupportedRobotError(InputError):
    """A robot model whose geometry the closed-form solver does not cover."""


class PlanningError(RobohmError):
    """The job is well formed but cannot be planned (no feasible plan, no placement)."""

    exit_code = 3


class UnreachableError(PlanningError):
    """A pose cannot be reached, or no single IK branch serves a whole path.

    ``index`` is the first point index that fails and ``pose`` its NACHI
    (x, y, z, Rz, Ry, Rx) form in mm and degrees.
    """

    def __init__(self, message: str, index: int | None = None, pose: tuple[float, ...] | None = None):
        super().__init__(message)
        self.index = index
        self.pose = pose


class VerificationError(RobohmError):
    """An emitted program failed its parse-back and re-simulation."""

    exit_code = 4
