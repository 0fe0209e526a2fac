"""Rigid poses: NACHI (x, y, z, Rz, Ry, Rx) vectors and batched 4x4 transforms.

The NACHI convention is R = Rz(Rz) * Ry(Ry) * Rx(Rx) (intrinsic Z-Y'-X''), lengths in mm,
angles in degrees. All functions take a single item or a batch (leading axis).
"""

from __future__ import annotations

import numpy as np

from robot.exceptions import InputError
from robot.parallel import chunked


def rotation_zyx(angles_deg: np.ndarray) -> np.ndarray:
    """Rotation matrices (N,3,3) from (N,3) [Rz, Ry, Rx] in degrees, R = Rz*Ry*Rx."""
    a = np.radians(np.asarray(angles_deg, dtype=float).reshape(-1, 3))
    return _fill_rzyx(np.empty((a.shape[0], 3, 3)), a)


def _fill_rzyx(R: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Write Rz*Ry*Rx of angles a (N,3) rad into R[:, :3, :3] (any trailing size >= 3)."""
    c = np.cos(a.T)
    s = np.sin(a.T)
    cz, cy, cx = c
    sz, sy, sx = s
    szy, czy = sz * sy, cz * sy
    R[:, 0, 0] = cz * cy
    R[:, 0, 1] = czy * sx - sz * cx
    R[:, 0, 2] = czy * cx + sz * sx
    R[:, 1, 0] = sz * cy
    R[:, 1, 1] = szy * sx + cz * cx
    R[:, 1, 2] = szy * cx - cz * sx
    R[:, 2, 0] = -sy
    R[:, 2, 1] = cy * sx
    R[:, 2, 2] = cy * cx
    return R


def pose_matrix(xyzrzyx: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """4x4 transforms (N,4,4) from (N,6) NACHI vectors (mm, degrees); written into out (N,4,4)
    when given (and returned)."""
    v = np.asarray(xyzrzyx, dtype=float).reshape(-1, 6)
    T = np.empty((v.shape[0], 4, 4)) if out is None else out
    if T.shape != (v.shape[0], 4, 4):
        raise InputError(f"pose_matrix: out has shape {T.shape}, expected ({v.shape[0]}, 4, 4)")

    def work(lo: int, hi: int) -> None:
        _fill_rzyx(T[lo:hi], np.radians(v[lo:hi, 3:]))
        T[lo:hi, :3, 3] = v[lo:hi, :3]
        T[lo:hi, 3, :3] = 0.0
        T[lo:hi, 3, 3] = 1.0

    chunked(len(v), work)
    return T


def pose_vector(T: np.ndarray) -> np.ndarray:
    """NACHI vectors (N,6) [x, y, z, Rz, Ry, Rx] (mm, degrees) from (N,4,4) or (4,4).

    At gimbal lock (Ry = +-90 deg) Rz is set to 0 and the whole rotation goes into Rx.
    """
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    out = np.empty((T.shape[0], 6))

    def work(lo: int, hi: int) -> None:
        R = T[lo:hi, :3, :3]
        cy = np.hypot(R[:, 0, 0], R[:, 1, 0])
        ry = np.arctan2(-R[:, 2, 0], cy)
        lock = cy < 1e-12
        rz = np.where(lock, 0.0, np.arctan2(R[:, 1, 0], R[:, 0, 0]))
        rx = np.where(lock, np.arctan2(-R[:, 1, 2], R[:, 1, 1]), np.arctan2(R[:, 2, 1], R[:, 2, 2]))
        o = out[lo:hi]
        o[:, :3] = T[lo:hi, :3, 3]
        o[:, 3] = np.degrees(rz)
        o[:, 4] = np.degrees(ry)
        o[:, 5] = np.degrees(rx)

    chunked(len(T), work)
    return out


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms, (N,4,4) or (4,4), same shape as given."""
    T = np.asarray(T, dtype=float)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def check_rigid(T: np.ndarray, what: str = "pose", tol: float = 1e-6) -> np.ndarray:
    """Return T as float (N,4,4); raise InputError unless every item is a rigid transform."""
    T = np.asarray(T, dtype=float)
    if T.shape[-2:] != (4, 4):
        raise InputError(f"{what}: expected 4x4 transforms, got shape {T.shape}")
    T = T.reshape(-1, 4, 4)
    if not np.all(np.isfinite(T)):
        bad = int(np.flatnonzero(~np.isfinite(T).all(axis=(1, 2)))[0])
        raise InputError(f"{what} {bad}: not finite")
    R = T[:, :3, :3]
    err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > tol) | (det < 0) | (np.abs(T[:, 3] - [0, 0, 0, 1]).max(axis=1) > tol))
    if bad.size:
        raise InputError(
            f"{what} {int(bad[0])}: not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)"
        )
    return T


def tool_frames(points: np.ndarray, axis: np.ndarray, x_ref=(1.0, 0.0, 0.0)) -> np.ndarray:
    """TCP poses (N,4,4) at points (N,3) mm whose tool z points along -axis (N,3).

    ``axis`` points from the work towards the tool (a Toolpath's axis), so the tool's z, which
    points out of the flange into the work, is its opposite. The tool x is x_ref projected
    off the tool z (or the base y where x_ref is parallel to it), so the spin about the tool
    axis stays fixed along a path.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    axis = np.broadcast_to(np.asarray(axis, dtype=float).reshape(-1, 3), p.shape)
    T = np.zeros((len(p), 4, 4))

    def work(lo: int, hi: int) -> None:
        z = -axis[lo:hi]
        z = z / np.linalg.norm(z, axis=1, keepdims=True)
        ref = np.broadcast_to(np.asarray(x_ref, dtype=float), z.shape)
        x = ref - np.sum(ref * z, axis=1, keepdims=True) * z
        bad = np.linalg.norm(x, axis=1) < 1e-9
        if bad.any():
            x[bad] = np.array([0.0, 1.0, 0.0]) - z[bad, 1:2] * z[bad]
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        t = T[lo:hi]
        t[:, :3, 0] = x
        t[:, 0, 1] = z[:, 1] * x[:, 2] - z[:, 2] * x[:, 1]  # y = z x x
        t[:, 1, 1] = z[:, 2] * x[:, 0] - z[:, 0] * x[:, 2]
        t[:, 2, 1] = z[:, 0] * x[:, 1] - z[:, 1] * x[:, 0]
        t[:, :3, 2] = z
        t[:, :3, 3] = p[lo:hi]
        t[:, 3, 3] = 1.0

    chunked(len(p), work)
    return T
