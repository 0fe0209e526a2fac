"""Paper II §7's trajectory stiffness study, and what the paper's table says about the joint springs.

The study: a path placed at each cube centre x each rotation about z; at every path point (the
zigzag's turning points) the Cartesian stiffness K = J^-T K_q J^-1 (eq 37) and its index
E = sum_i k_ii + sum_{i != j} |k_ij| (eq 41), summed over the path. K is linear in the joint
stiffnesses: K = sum_j k_j b_j b_j^T with b_j the j-th column of J^-T, so the index of a
candidate is a convex, piecewise-linear function of K_q, and a table of indices can be fitted
for K_q (fit_joint_stiffness).

A reflection of the cell in the robot's x = 0 plane maps the robot onto itself (J1's axis lies
in the plane) and a zigzag at angle theta at (x, y, z) onto one at 180 - theta at (-x, y, z);
eq 41 only adds diagonal terms and magnitudes, which a reflection keeps, so for every K_q
E(x, theta) = E(-x, 180 - theta) (mirror_partner).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from robot.evaluate import StudyPath, candidate_transforms, solve_batch
from robot.kinematics import jacobian
from robot.model import RobotModel
from robot.poses import tool_frames
from robot.stiffness import EXTRUDER_LOAD, cartesian_stiffness, deflection, stiffness_index

#: Paper II §7's rotation angles (deg).
PAPER_II_ANGLES = (0.0, 60.0, 120.0, 180.0, 240.0, 300.0)


@dataclass(frozen=True)
class StiffnessStudy:
    """E (C, A): eq 41's index summed over the path (N/mm, N/rad and N*mm/rad terms, K_q in
    N*mm/rad), deflection (C, A) the largest TCP deflection (mm) under the load, basis: per
    candidate the (P, 6, 6, 6) terms b_j b_j^T (None unless asked for), NaN where infeasible."""

    E: np.ndarray
    deflection: np.ndarray
    basis: list | None


def stiffness_basis(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """(N, 6, 6, 6): for each pose q (N,6) deg and joint j, b_j b_j^T with b_j = J^-T e_j
    (J in mm/rad and rad/rad), so that K = sum_j k_j b_j b_j^T for k in N*mm/rad (eq 37)."""
    Jinv_T = np.swapaxes(np.linalg.inv(jacobian(model, q)), 1, 2)  # (N,6,6); column j is b_j
    return np.einsum("nij,nlj->njil", Jinv_T, Jinv_T)


def index_of(basis: np.ndarray, k_nmm: np.ndarray) -> np.ndarray:
    """Eq 41's index (...,) of K = sum_j k_j basis[..., j, :, :] for joint stiffnesses k (6,) N*mm/rad."""
    K = np.einsum("...jil,j->...il", basis, np.asarray(k_nmm, dtype=float))
    return np.abs(K).sum(axis=(-2, -1))  # K's diagonal is positive: sum k_ii + sum |k_ij| = sum |k_ij|


def stiffness_study(
    model: RobotModel,
    path: StudyPath,
    centres: np.ndarray,
    angles=PAPER_II_ANGLES,
    load=EXTRUDER_LOAD,
    keep_basis: bool = False,
) -> StiffnessStudy:
    """Paper II Table 7.1 / Fig 7.5: the index and the largest deflection of `path` (part frame)
    at each centre (C,3) mm turned by each angle (deg), with the model's joint stiffnesses."""
    centres = np.asarray(centres, dtype=float).reshape(-1, 3)
    T = candidate_transforms(centres, angles)
    world = np.einsum("cij,pjk->cpik", T, tool_frames(path.points, path.axis))
    sol = solve_batch(model, world, max_step_deg=None)
    C, P = sol.q.shape[:2]
    E = np.full(C, np.nan)
    D = np.full(C, np.nan)
    basis = [None] * C if keep_basis else None
    for c in np.flatnonzero(sol.feasible):  # one batch of P poses per candidate
        E[c] = stiffness_index(cartesian_stiffness(model, sol.q[c])).sum()
        D[c] = np.linalg.norm(deflection(model, sol.q[c], load)[:, :3], axis=1).max()
        if keep_basis:
            basis[c] = stiffness_basis(model, sol.q[c])
    shape = (len(centres), len(angles))
    return StiffnessStudy(E.reshape(shape), D.reshape(shape), basis)


def rotational_share(basis: np.ndarray, k_nmm: np.ndarray) -> float:
    """The share (0..1) of eq 41's index that comes from K's rotational block (N*mm/rad terms)."""
    K = np.abs(np.einsum("...jil,j->...il", basis, np.asarray(k_nmm, dtype=float)))
    return float(K[..., 3:, 3:].sum() / K.sum())


def mirror_partner(centres: np.ndarray, angles) -> np.ndarray:
    """For each candidate (position-major, C*A) the index of its mirror image (-x, y, z) at
    180 - theta (mod 360); -1 where the grid has no such candidate."""
    centres = np.asarray(centres, dtype=float)
    ang = np.mod(np.asarray(angles, dtype=float), 360.0)
    out = np.full(len(centres) * len(ang), -1)
    for i, c in enumerate(centres):  # 45 x 6 candidates
        j = np.flatnonzero(np.all(np.abs(centres - [-c[0], c[1], c[2]]) < 1e-6, axis=1))
        for a, t in enumerate(ang):
            b = np.flatnonzero(np.abs(np.mod(180.0 - t, 360.0) - ang) < 1e-6)
            if j.size and b.size:
                out[i * len(ang) + a] = j[0] * len(ang) + b[0]
    return out


@dataclass(frozen=True)
class StiffnessFit:
    """Joint stiffnesses k (6,) N*m/rad fitted to a table of indices, the fitted indices (C,),
    the relative residuals (C,) and their Pearson r with the table."""

    k: np.ndarray
    fitted: np.ndarray
    residual: np.ndarray
    pearson: float


def fit_joint_stiffness(basis: list, target: np.ndarray, k0_nm: np.ndarray) -> StiffnessFit:
    """Positive joint stiffnesses (N*m/rad) whose summed eq 41 index best matches target (C,) in
    relative least squares; basis[c] the (P,6,6,6) terms of candidate c (stiffness_study with
    keep_basis). The search runs over log k from k0_nm, so every k stays positive."""
    target = np.asarray(target, dtype=float).ravel()
    ok = np.array([b is not None for b in basis]) & np.isfinite(target)
    Bs = np.stack([basis[c] for c in np.flatnonzero(ok)])  # (C', P, 6, 6, 6): every candidate has the path's P

    def model_index(logk):
        return index_of(Bs, np.exp(logk) * 1000.0).sum(axis=-1)

    def residual(logk):
        return model_index(logk) / target[ok] - 1.0

    x0 = np.log(np.asarray(k0_nm, dtype=float))
    x0 += np.log(np.median(target[ok] / model_index(x0)))  # the index is linear in k: start at the right scale
    res = least_squares(residual, x0, method="trf", x_scale=1.0, max_nfev=200)
    fitted = np.full(len(target), np.nan)
    fitted[ok] = model_index(res.x)
    r = fitted / target - 1.0
    pearson = float(np.corrcoef(fitted[ok], target[ok])[0, 1])
    return StiffnessFit(np.exp(res.x), fitted, r, pearson)
