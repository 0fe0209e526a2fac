"""robohm's exception hierarchy: one root, one subclass per kind of failure.

This module is the ground floor: every package (robot, slicing, vision, postproc, pipeline)
may import it, and it imports nothing of robohm. The CLI maps each type to one clear message
and its exit code:

    0 ok, 2 bad input, 3 planning failure, 4 verification failed, 5 not verified,
    130 interrupted; 1 only for an internal error (a bug).
"""

from __future__ import annotations


class RobohmError(Exception):
    """Root of every error robohm raises on purpose (bad input unless a subclass says otherwise)."""

    exit_code = 2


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


class LocationError(PlanningError):
    """Measuring where the part is failed: marker residuals too large, degenerate stereo geometry."""


class VerificationError(RobohmError):
    """An emitted program failed its parse-back and re-simulation; `problems` lists every one found."""

    exit_code = 4

    def __init__(self, message: str, problems: list | None = None):
        super().__init__(message)
        self.problems = list(problems or [])


class NotVerifiedError(RobohmError):
    """A program holds lines robohm cannot simulate (variables, branches, work frames): the
    verdict is "not verified", never PASSED."""

    exit_code = 5


#: Exit code of a command stopped by Ctrl-C (128 + SIGINT).
INTERRUPTED = 130
