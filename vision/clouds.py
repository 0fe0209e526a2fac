"""Point clouds with Open3D: reading scans, laser profiles to the base frame, cleaning, ICP.

Clouds are (N,3) float arrays in mm at the interfaces; Open3D objects only inside.
"""

from __future__ import annotations

import mmap
import warnings
from pathlib import Path

import numpy as np

from robot.exceptions import InputError
from vision.cloud_files import check_pcd, check_ply
from vision.open3d_lazy import o3d
from vision.surface import read_points

MAX_CLOUD_BYTES = 1024 * 1024 * 1024


class CloudWarning(UserWarning):
    """A point-cloud result the user should double-check (an ill-conditioned ICP fit)."""


def _pcd(points: np.ndarray) -> o3d.geometry.PointCloud:
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(np.asarray(points, dtype=float).reshape(-1, 3))
    return pc


def read_cloud(path: str | Path) -> np.ndarray:
    """Points (N,3) mm from .xyz/.csv/.txt (x y z columns) or .ply/.pcd (Open3D)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if path.stat().st_size > MAX_CLOUD_BYTES:
        raise InputError(f"{path}: larger than {MAX_CLOUD_BYTES // 2**20} MB")
    ext = path.suffix.lower()
    if ext in (".ply", ".pcd"):
        # the file must hold every point its header declares: a cut-off copy is refused, not padded
        if path.stat().st_size == 0:
            raise InputError(f"{path}: the file is empty")
        with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as raw:
            declared = (check_ply if ext == ".ply" else check_pcd)(path, raw)
        pc = o3d.io.read_point_cloud(str(path))
        pts = np.asarray(pc.points)
        if len(pts) != declared:
            raise InputError(f"{path}: Open3D read {len(pts):,} points where the header declares {declared:,}")
        bad = ~np.isfinite(pts).all(axis=1)
        if bad.any():
            raise InputError(
                f"{path}: point {int(np.flatnonzero(bad)[0])} is not finite (NaN or inf), {int(bad.sum())} such points"
            )
        return pts.copy()
    if ext in (".xyz", ".csv", ".txt"):
        return read_points(path)
    raise InputError(f"{path}: unsupported point-cloud format '{path.suffix}' (expected .xyz, .csv, .txt, .ply, .pcd)")


def profiles_to_base(profiles: np.ndarray, T_base_tcp: np.ndarray, T_tcp_sensor: np.ndarray) -> np.ndarray:
    """Laser-displacement profiles to base-frame points (K*M, 3) mm.

    profiles (K,M,2) or (K,M,3): per robot pose k, M points (x along the laser line, z the
    measured distance [, y]) in the sensor frame; T_base_tcp (K,4,4) the TCP poses they were
    taken at (FK of the recorded joints); T_tcp_sensor the sensor's mount on the tool.
    NaN readings (no return) are dropped.
    """
    p = np.asarray(profiles, dtype=float)
    if p.ndim != 3 or p.shape[2] not in (2, 3):
        raise InputError(f"laser profiles: expected shape (poses, points, 2 or 3), got {p.shape}")
    if p.shape[2] == 2:
        p = np.stack([p[..., 0], np.zeros_like(p[..., 0]), p[..., 1]], axis=-1)
    T = np.asarray(T_base_tcp, dtype=float).reshape(-1, 4, 4) @ np.asarray(T_tcp_sensor, dtype=float)
    if len(T) != len(p):
        raise InputError(f"laser profiles: {len(p)} profiles but {len(T)} robot poses")
    world = np.einsum("kij,kmj->kmi", T[:, :3, :3], p) + T[:, None, :3, 3]
    world = world.reshape(-1, 3)
    return world[np.all(np.isfinite(world), axis=1)]


def clean(
    points: np.ndarray,
    voxel_mm: float | None = None,
    neighbours: int = 20,
    std_ratio: float = 2.0,
    crop: tuple | None = None,
) -> np.ndarray:
    """Crop to an (xmin, xmax, ymin, ymax, zmin, zmax) box, voxel-downsample, drop statistical outliers."""
    pc = _pcd(points)
    if crop is not None:
        lo, hi = np.array(crop[0::2], float), np.array(crop[1::2], float)
        pc = pc.crop(o3d.geometry.AxisAlignedBoundingBox(lo, hi))
    if voxel_mm:
        pc = pc.voxel_down_sample(voxel_mm)
    if len(pc.points) > neighbours:
        pc, _ = pc.remove_statistical_outlier(nb_neighbors=neighbours, std_ratio=std_ratio)
    return np.asarray(pc.points).copy()


def icp(
    source: np.ndarray,
    target: np.ndarray,
    voxel_mm: float = 5.0,
    max_distance_mm: float = 20.0,
    init: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Point-to-plane ICP of source onto target after voxel downsampling: (T 4x4, rms mm).

    Warns when the fit is ill-conditioned (e.g. a featureless sheet lets ICP slide): the
    point-to-plane normal matrix then has near-zero eigenvalues.
    """
    src = _pcd(source).voxel_down_sample(voxel_mm)
    tgt = _pcd(target).voxel_down_sample(voxel_mm)
    if len(src.points) < 10 or len(tgt.points) < 10:
        raise InputError("icp: fewer than 10 points left after downsampling; lower voxel_mm")
    tgt.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=4 * voxel_mm, max_nn=30))
    res = o3d.pipelines.registration.registration_icp(
        src,
        tgt,
        max_distance_mm,
        np.eye(4) if init is None else np.asarray(init, float),
        o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=60),
    )
    # conditioning: eigenvalues of sum [p x n; n][p x n; n]^T over the matched target points
    corr = np.asarray(res.correspondence_set)
    if len(corr):
        p = np.asarray(tgt.points)[corr[:, 1]]
        n = np.asarray(tgt.normals)[corr[:, 1]]
        c = p - p.mean(axis=0)
        scale = np.sqrt((c * c).sum(axis=1).mean()) or 1.0
        A = np.hstack([np.cross(c / scale, n), n])
        ev = np.linalg.eigvalsh(A.T @ A / len(A))
        if ev[0] < 1e-3 * ev[-1]:
            warnings.warn(
                f"icp: ill-conditioned fit (eigenvalue ratio {ev[0] / ev[-1]:.1e}): the surface lacks "
                "features in some direction, so the registration may slide along it",
                CloudWarning,
                stacklevel=2,
            )
    return np.asarray(res.transformation).copy(), float(res.inlier_rmse)
