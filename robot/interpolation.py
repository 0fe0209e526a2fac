"""Poses sampled along straight moves: positions lerped, orientations slerped about each move's turn axis.

The verifier and the path solver sample each linear move this way, as the controller moves the TCP.
Lengths in mm, angles in degrees.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from robot.exceptions import InputError
from robot.parallel import chunked
from robot.reductions import row_norm

#: Most interpolation samples one call may create (each is a 4x4 pose: 128 bytes).
MAX_SAMPLES = 20_000_000
#: cos of the widest turn relative_rotvec takes from the matrix's skew part (wider: scipy's Rotation).
_WIDE_COS = float(np.cos(np.radians(150.0)))
#: Samples interpolated at once by one thread (bounds the temporaries of the slerp; a chunk per core).
_SAMPLE_CHUNK = 16_384


def interpolate_poses(
    T: np.ndarray,
    sample_mm: float,
    sample_deg: float,
    linear: np.ndarray | None = None,
    count: np.ndarray | None = None,
):
    """Poses along a sequence of targets T (N,4,4): for each linear move (linear[k]: the move
    into T[k]; default all) interior samples at most sample_mm / sample_deg apart (position
    lerp, orientation slerp); count (N-1,): sample_counts of these arguments, when the caller has them.

    Returns owner (K,) (the target index each pose leads up to; the target itself comes last
    in its group) and poses (K,4,4).
    """
    m = len(T)
    if m < 2:
        return np.zeros(m, dtype=np.int64), T
    if count is None:
        count = sample_counts(T, sample_mm, sample_deg, linear)
    elif len(count) != m - 1:
        raise ValueError(f"interpolate_poses: {len(count)} sample counts for {m - 1} moves")
    if not count.any():
        return np.arange(m), T
    per = np.concatenate([[1], count + 1])  # target 0, then for each move: samples + target
    owner = np.repeat(np.arange(m), per)
    total = int(per.sum())
    tgt = np.cumsum(per) - 1
    need = np.flatnonzero(count)  # the relative rotation only of the moves that get samples
    rel = np.zeros((m - 1, 3))
    turning = need[(T[need, :3, :3] != T[need + 1, :3, :3]).any(axis=(1, 2))]
    if len(turning):
        rel[turning] = relative_rotvec(T[turning, :3, :3], T[turning + 1, :3, :3])
    theta = row_norm(rel)
    axis = rel / np.where(theta > 0.0, theta, 1.0)[:, None]
    # every row in order (each move's samples, then its target), written in contiguous blocks; the
    # targets are then set to T itself (the formula would give them to within rounding)
    step = np.arange(total) - np.repeat(tgt - per + 1, per) + 1  # 1.. within each target's group
    dp = T[1:, :3, 3] - T[:-1, :3, 3]
    poses = np.empty((total, 4, 4))

    def rows(a: int, b: int) -> None:  # rows a..b-1, their own temporaries (chunks: on both cores)
        c = slice(a, b)
        mc = np.maximum(owner[c] - 1, 0)  # the move each row lies on (target 0's group: none; overwritten)
        t = step[c] / per[owner[c]].astype(float)
        block = poses[c]
        np.take(T, mc, axis=0, out=block)  # the move's start pose, then turned and moved along it
        _slerp_rows(block, axis[mc], theta[mc] * t)
        block[:, :3, 3] += t[:, None] * dp[mc]
        block[:, 3] = (0.0, 0.0, 0.0, 1.0)

    chunked(total, rows, _SAMPLE_CHUNK)
    poses[tgt] = T
    return owner, poses


def relative_rotvec(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    """The rotation vectors (N,3) (axis times angle, rad, angle in [0, pi]) of Ra^T Rb for rotation
    matrices Ra, Rb (N,3,3): the turn from each Ra to its Rb in Ra's own frame.

    From the matrix itself: its skew part is sin(angle) times the axis, its trace 1 + 2 cos(angle);
    turns past 150 deg (where the skew part vanishes) go through scipy's Rotation."""
    R = np.einsum("nji,njk->nik", Ra, Rb)
    w = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    cos = 0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0)
    sin = row_norm(w)
    angle = np.arctan2(sin, cos)
    out = w * np.where(sin > 0.0, angle / np.where(sin > 0.0, sin, 1.0), 1.0)[:, None]
    wide = np.flatnonzero(cos < _WIDE_COS)
    if len(wide):
        out[wide] = Rotation.from_matrix(R[wide]).as_rotvec()
    return out


def sample_counts(T: np.ndarray, sample_mm: float, sample_deg: float, linear: np.ndarray | None = None) -> np.ndarray:
    """How many interior samples interpolate_poses puts on each move into T[1:] (N-1,): InputError
    when they would be more than MAX_SAMPLES, or the poses are not finite."""
    if linear is None:
        linear = np.ones(len(T), dtype=bool)
    if not np.all(np.isfinite(T)):
        raise InputError("interpolate_poses: the poses hold non-finite values (NaN or inf)")
    d = row_norm(np.diff(T[:, :3, 3], axis=0))
    # rotation angle between neighbours from the trace of Ra^T Rb (no Rotation objects per move)
    tr = np.einsum("nij,nij->n", T[:-1, :3, :3], T[1:, :3, :3])
    ang = np.degrees(np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0)))
    count = np.where(linear[1:], np.ceil(np.maximum(d / sample_mm, ang / sample_deg)).astype(np.int64) - 1, 0)
    count = np.maximum(count, 0)
    total_samples = int(count.sum())
    if total_samples > MAX_SAMPLES:
        k = int(np.argmax(count))
        raise InputError(
            f"the straight moves would need {total_samples:,} interpolation samples (limit {MAX_SAMPLES:,}): "
            f"move {k + 1} alone is {d[k]:.4g} mm long; check the path's sizes and clearances"
        )
    return count


def _slerp_rows(P: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> None:
    """Turn each rotation Ra = P[k, :3, :3] about its own unit axis (N,3) by angle (N,) rad, in place:
    Ra exp(angle [axis]x), the slerp from Ra (Rodrigues' formula; rows whose angle is 0 stay)."""
    turn = np.flatnonzero(angle != 0.0)
    if not len(turn):
        return
    s, c1 = np.sin(angle[turn])[:, None, None], (1.0 - np.cos(angle[turn]))[:, None, None]
    x, y, z = axis[turn].T
    K = np.zeros((len(turn), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 0], K[:, 1, 2], K[:, 2, 0], K[:, 2, 1] = -z, y, z, -x, -y, x
    P[turn, :3, :3] = P[turn, :3, :3] @ (np.eye(3) + s * K + c1 * (K @ K))
