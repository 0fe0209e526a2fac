"""Cartesian stiffness, compliance and TCP deflection under load (Paper II §5-7), batched.

Joint springs K_q = diag(model.joint_stiffness) (N*m/rad). Compliance C = J K_q^-1 J^T
(eq 35-36) and stiffness K = J^-T K_q J^-1 (eq 37) use one consistent unit system with
lengths in mm: forces in N, moments in N*mm, so K's blocks are N/mm, N/rad and N*mm/rad and
K is symmetric. deflection() takes the wrench in N and N*m and returns mm and rad.
Near singular poses K is formed from the compliance by a pseudo-inverse and flagged.
"""

from __future__ import annotations

import numpy as np

from robot.kinematics import jacobian
from robot.model import RobotModel

#: The FPM extruder's weight: 500 lb = 2224 N acting straight down at the TCP (base frame).
EXTRUDER_LOAD = np.array([0.0, 0.0, -2224.0, 0.0, 0.0, 0.0])


def _kq_mm(model: RobotModel) -> np.ndarray:
    return np.asarray(model.joint_stiffness, dtype=float) * 1000.0  # N*m/rad -> N*mm/rad


def compliance(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """C = J K_q^-1 J^T (N,6,6): maps (N, N*mm) to (mm, rad), base frame (eq 35-36)."""
    J = jacobian(model, q)
    return np.einsum("nij,j,nkj->nik", J, 1.0 / _kq_mm(model), J)


def cartesian_stiffness(model: RobotModel, q: np.ndarray, rcond: float = 1e-9) -> np.ndarray:
    """K = J^-T K_q J^-1 (N,6,6) in N/mm, N/rad, N*mm/rad (eq 37); pseudo-inverse of C where J is singular."""
    J = jacobian(model, q)
    kq = _kq_mm(model)
    out = np.empty_like(J)
    s = np.linalg.svd(J, compute_uv=False)
    regular = s[:, -1] > rcond * s[:, 0]
    if regular.any():
        Jinv = np.linalg.inv(J[regular])
        out[regular] = np.einsum("nji,j,njk->nik", Jinv, kq, Jinv)
    if (~regular).any():
        C = np.einsum("nij,j,nkj->nik", J[~regular], 1.0 / kq, J[~regular])
        out[~regular] = np.linalg.pinv(C, rcond=rcond, hermitian=True)
    return out


def near_singular(model: RobotModel, q: np.ndarray, rcond: float = 1e-6) -> np.ndarray:
    """(N,) True where the Jacobian's condition makes K unreliable (smallest/largest singular value < rcond)."""
    J = jacobian(model, q)
    J[:, :3] /= 1000.0  # compare mm/rad and rad/rad columns on a 1 m scale
    s = np.linalg.svd(J, compute_uv=False)
    return s[:, -1] < rcond * s[:, 0]


def deflection(model: RobotModel, q: np.ndarray, wrench=EXTRUDER_LOAD) -> np.ndarray:
    """TCP deflection (N,6): (dx, dy, dz) mm and rotations rad, for a wrench (F N, M N*m) at the TCP."""
    w = np.broadcast_to(np.asarray(wrench, dtype=float), (np.atleast_2d(q).shape[0], 6)).copy()
    w[:, 3:] *= 1000.0  # N*m -> N*mm
    return np.einsum("nij,nj->ni", compliance(model, q), w)


def stiffness_index(K: np.ndarray) -> np.ndarray:
    """Paper II eq 41: E = sum_i k_ii + sum_{i != j} |k_ij| per matrix (..., 6, 6). Higher is stiffer."""
    diag = np.einsum("...ii->...", K)
    off = np.abs(K).sum(axis=(-2, -1)) - np.abs(np.einsum("...ii->...i", K)).sum(axis=-1)
    return diag + off
