"""Synthetic camera images with known geometry: ArUco markers and chessboards seen by a stereo rig.

Used by the tests and by samples to exercise the vision code against ground truth. Each
planar square (a marker with its white quiet zone, or a chessboard) is warped into a
pinhole camera by the homography of its four corners; noise is seeded.
"""

from __future__ import annotations

import cv2
import numpy as np

from vision.stereo import DICTIONARIES, StereoCalibration


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """T_world_cam (4x4) of a camera at `eye` looking at `target` (OpenCV axes: z forward, y down)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def stereo_rig(
    centre=(0.0, -1500.0, 800.0),
    height: float = 1200.0,
    baseline: float = 300.0,
    f_px: float = 1600.0,
    size=(1280, 960),
) -> tuple[StereoCalibration, np.ndarray, np.ndarray]:
    """A ground-truth rig above `centre` (base frame, mm): (calibration, T_world_cam1, T_world_cam2)."""
    c = np.asarray(centre, float)
    K = np.array([[f_px, 0, size[0] / 2], [0, f_px, size[1] / 2], [0, 0, 1]])
    T1 = look_at(c + [-baseline / 2, 0.0, height], c)
    T2 = look_at(c + [baseline / 2, 0.0, height], c)
    rel = np.linalg.inv(T2) @ T1  # camera 1 -> camera 2
    calib = StereoCalibration(K.copy(), np.zeros(5), K.copy(), np.zeros(5), rel[:3, :3], rel[:3, 3], tuple(size), T1)
    return calib, T1, T2


def render(K: np.ndarray, T_world_cam: np.ndarray, size, patches, noise: float = 2.0, seed: int = 0) -> np.ndarray:
    """A grey image (uint8) of planar textured squares: patches = [(texture, corners_world (4,3))]."""
    w, h = size
    img = np.full((h, w), 255.0)
    Tcw = np.linalg.inv(T_world_cam)
    for tex, corners in patches:
        pc = corners @ Tcw[:3, :3].T + Tcw[:3, 3]
        if np.any(pc[:, 2] <= 0):
            continue
        px = (pc @ K.T)[:, :2] / pc[:, 2:3]
        th, tw = tex.shape
        src = np.float32([[0, 0], [tw, 0], [tw, th], [0, th]])
        H = cv2.getPerspectiveTransform(src, np.float32(px))
        warped = cv2.warpPerspective(tex.astype(np.float32), H, (w, h), flags=cv2.INTER_LINEAR, borderValue=255.0)
        mask = cv2.warpPerspective(np.ones_like(tex, np.float32), H, (w, h), flags=cv2.INTER_LINEAR, borderValue=0.0)
        img = img * (1 - mask) + warped * mask
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(img, (3, 3), 0.6) + rng.normal(0.0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def marker_patches(
    layout: dict[int, np.ndarray], T_world_part: np.ndarray, size_mm: float = 40.0, dictionary: str = "DICT_4X4_50"
) -> list:
    """Markers lying flat (normal +z of the part frame) centred on their layout positions (part frame, mm)."""
    d = cv2.aruco.getPredefinedDictionary(DICTIONARIES[dictionary])
    out = []
    for mid, centre in sorted(layout.items()):
        tex = cv2.aruco.generateImageMarker(d, int(mid), 240)
        tex = cv2.copyMakeBorder(tex, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)  # quiet zone
        half = size_mm / 2 * (320 / 240)
        c = np.asarray(centre, float)
        # image x along part +x, image y along part -y (the marker reads upright seen from above)
        local = c + np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]])
        out.append((tex, local @ T_world_part[:3, :3].T + T_world_part[:3, 3]))
    return out


def chessboard_patch(pattern=(9, 6), square_mm: float = 30.0, T_world_board: np.ndarray | None = None) -> tuple:
    """A chessboard with `pattern` inner corners; its frame's origin at the first inner corner."""
    cols, rows = pattern
    px = 40
    tex = np.full(((rows + 1) * px + 2 * px, (cols + 1) * px + 2 * px), 255, np.uint8)
    for r in range(rows + 1):
        for c in range(cols + 1):
            if (r + c) % 2 == 0:
                tex[px + r * px : px + (r + 1) * px, px + c * px : px + (c + 1) * px] = 0
    s = square_mm
    # the texture spans cols + 3 squares: the first inner corner is two squares in from its edge
    x0, y0 = -2 * s, -2 * s
    x1, y1 = (cols + 1) * s, (rows + 1) * s
    local = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=float)
    T = np.eye(4) if T_world_board is None else T_world_board
    return tex, local @ T[:3, :3].T + T[:3, 3]
