"""Rigid frames from point correspondences (Paper IV eq 1-2, done robustly).

fit_rigid is the least-squares rigid transform (Kabsch/Umeyama, optional scale) with RANSAC
outlier rejection and per-point residuals. The paper's T = P_cnc * inv(P_cam) from exactly four
points is four_point_transform: it has no redundancy, so it always reports zero residual and
amplifies noise without bound as the points approach a plane. fit_rigid warns when the points
are (near) coplanar or too few to judge the fit.
"""

from __future__ import annotations

import warnings

import numpy as np
import trimesh

from robot.exceptions import InputError


class FrameWarning(UserWarning):
    """A frame fit the user should double-check (too few points, near-coplanar points)."""


def _kabsch(a: np.ndarray, b: np.ndarray, scale: bool) -> np.ndarray:
    """The least-squares rotation (no reflection) and translation (and, with scale, the ratio of
    the sets' spreads) taking points a (N,3) onto b (N,3): trimesh's Kabsch/Procrustes, 4x4."""
    return trimesh.registration.procrustes(a, b, reflection=False, translation=True, scale=scale, return_cost=False)


def _apply(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def planarity(points: np.ndarray) -> float:
    """Thickness of a point set relative to its extent: smallest / largest principal spread."""
    p = np.asarray(points, dtype=float)
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def fit_rigid(
    P_src: np.ndarray,
    P_dst: np.ndarray,
    scale: bool = False,
    ransac: bool = True,
    threshold_mm: float = 1.0,
    iterations: int = 200,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """T (4x4) with T @ P_src ~ P_dst (mm), and per-point residuals (N,) mm.

    With ransac and at least 5 points: minimal 3-point fits (seeded) pick the largest inlier
    set (residual <= threshold_mm), refit on it; outliers keep their (large) residuals.
    """
    a = np.asarray(P_src, dtype=float).reshape(-1, 3)
    b = np.asarray(P_dst, dtype=float).reshape(-1, 3)
    if a.shape != b.shape:
        raise InputError(f"fit_rigid: {len(a)} source points but {len(b)} destination points")
    if len(a) < 3:
        raise InputError(f"fit_rigid: {len(a)} correspondences; a rigid transform needs at least 3")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise InputError("fit_rigid: points must be finite")
    flat = planarity(a)
    if np.linalg.svd(a - a.mean(axis=0), compute_uv=False)[1] < 1e-9 * max(1.0, np.abs(a).max()):
        raise InputError("fit_rigid: the source points are collinear; the rotation about their line is undetermined")
    if len(a) <= 3:
        warnings.warn(
            f"fit_rigid: only {len(a)} points: the fit cannot be checked (residuals are zero by construction)",
            FrameWarning,
            stacklevel=2,
        )
    elif flat < 0.02:
        warnings.warn(
            f"fit_rigid: the points are nearly coplanar (thickness ratio {flat:.3g}); "
            "out-of-plane errors are poorly observed",
            FrameWarning,
            stacklevel=2,
        )
    inliers = np.ones(len(a), dtype=bool)
    if ransac and len(a) >= 5:
        rng = np.random.default_rng(seed)
        best = None
        for _ in range(iterations):
            idx = rng.choice(len(a), 3, replace=False)
            if planarity(a[idx]) < 1e-6 and np.linalg.matrix_rank(a[idx] - a[idx].mean(axis=0), tol=1e-9) < 2:
                continue
            T = _kabsch(a[idx], b[idx], scale)
            inl = np.linalg.norm(_apply(T, a) - b, axis=1) <= threshold_mm
            if best is None or inl.sum() > best.sum():
                best = inl
        if best is not None and best.sum() >= 3:
            inliers = best
    T = _kabsch(a[inliers], b[inliers], scale)
    residuals = np.linalg.norm(_apply(T, a) - b, axis=1)
    if (~inliers).any():
        warnings.warn(
            f"fit_rigid: {int((~inliers).sum())} of {len(a)} correspondences rejected as outliers "
            f"(residual > {threshold_mm:g} mm)",
            FrameWarning,
            stacklevel=2,
        )
    return T, residuals


def four_point_transform(P_cam: np.ndarray, P_cnc: np.ndarray) -> np.ndarray:
    """Paper IV eq 1-2: T = P_cnc * inv(P_cam) with the four points as homogeneous columns.

    Kept for comparison: exact for noise-free points, but it need not be rigid, has no
    redundancy (zero residual always), and is singular for coplanar points.
    """
    a = np.vstack([np.asarray(P_cam, dtype=float).reshape(4, 3).T, np.ones(4)])
    b = np.vstack([np.asarray(P_cnc, dtype=float).reshape(4, 3).T, np.ones(4)])
    if abs(np.linalg.det(a)) < 1e-9 * max(1.0, np.abs(a).max()) ** 3:
        raise InputError("four-point transform: the four points are coplanar (the matrix is singular)")
    return b @ np.linalg.inv(a)
