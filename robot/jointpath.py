"""The JointPath type: one IK branch for a whole path, with per-point flags."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Per-point flag bits (JointPath.flags).
NEAR_WRIST_SINGULARITY = 1  # DH theta5 near 0 or 180 deg
NEAR_SHOULDER_SINGULARITY = 2  # wrist centre near the J1 axis
NEAR_ELBOW_SINGULARITY = 4  # arm stretched out or folded back
FLAG_NAMES = {
    NEAR_WRIST_SINGULARITY: "wrist",
    NEAR_SHOULDER_SINGULARITY: "shoulder",
    NEAR_ELBOW_SINGULARITY: "elbow",
}


@dataclass(frozen=True)
class JointPath:
    """Joint angles q (N,6) in controller degrees along a path, all in one IK branch.

    ``branch`` indexes robot.kinematics.BRANCHES, ``label`` is its name, ``flags`` (N,)
    holds the bits above, ``margin`` (N,) is the smallest joint-limit margin in degrees.
    """

    q: np.ndarray
    branch: int
    label: str
    flags: np.ndarray
    margin: np.ndarray

    def __len__(self) -> int:
        return int(self.q.shape[0])

    def flagged(self, bit: int) -> np.ndarray:
        """Indices of points that carry the given flag bit."""
        return np.flatnonzero(self.flags & bit)

    def describe_flags(self) -> dict[str, int]:
        """Count of flagged points per flag name."""
        return {name: int(np.count_nonzero(self.flags & bit)) for bit, name in FLAG_NAMES.items()}
