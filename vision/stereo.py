"""Stereo vision with OpenCV: calibration, ArUco markers, triangulation, locating the part.

Camera frames follow OpenCV (x right, y down, z forward). The calibration holds both cameras'
intrinsics, the pose of camera 2 in camera 1 (x2 = R x1 + t, mm) and T_base_cam1 (camera 1 in
the robot base frame). locate_part matches markers seen in both images by id, triangulates
their centres and fits the part frame to the marker layout (vision.frames.fit_rigid).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from robot.exceptions import InputError, LocationError
from robot.native_messages import native_messages
from vision.frames import fit_rigid

DICTIONARIES = {name: getattr(cv2.aruco, name) for name in dir(cv2.aruco) if name.startswith("DICT_")}


@dataclass
class StereoCalibration:
    """Intrinsics K (3x3), distortion d (5,), stereo extrinsics R, t (mm), camera 1 in the base frame."""

    K1: np.ndarray
    d1: np.ndarray
    K2: np.ndarray
    d2: np.ndarray
    R: np.ndarray
    t: np.ndarray
    image_size: tuple[int, int]
    T_base_cam1: np.ndarray = field(default_factory=lambda: np.eye(4))
    rms: float = float("nan")

    def projections(self) -> tuple[np.ndarray, np.ndarray]:
        P1 = self.K1 @ np.hstack([np.eye(3), np.zeros((3, 1))])
        P2 = self.K2 @ np.hstack([self.R, self.t.reshape(3, 1)])
        return P1, P2

    def to_json(self, path: str | Path) -> None:
        doc = {k: np.asarray(getattr(self, k)).tolist() for k in ("K1", "d1", "K2", "d2", "R", "t", "T_base_cam1")}
        doc.update(image_size=list(self.image_size), rms=self.rms, units="mm, px")
        Path(path).write_text(json.dumps(doc, indent=1), encoding="utf-8")

    @staticmethod
    def from_json(path: str | Path) -> "StereoCalibration":
        path = Path(path)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            shapes = {
                "K1": (3, 3),
                "d1": (-1,),
                "K2": (3, 3),
                "d2": (-1,),
                "R": (3, 3),
                "t": (3,),
                "T_base_cam1": (4, 4),
            }
            vals = {k: np.asarray(doc[k], dtype=float).reshape(s) for k, s in shapes.items()}
            size = tuple(int(v) for v in doc["image_size"])
            rms = doc.get("rms")
            rms = float("nan") if rms is None else float(rms)
            if not all(np.all(np.isfinite(v)) for v in vals.values()) or len(size) != 2 or min(size) <= 0:
                raise ValueError("non-finite values or a bad image_size")
        except FileNotFoundError:
            raise InputError(f"{path}: no such file") from None
        except (KeyError, ValueError, TypeError, AttributeError) as exc:
            raise InputError(f"{path}: not a stereo calibration ({type(exc).__name__}: {exc})") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: cannot read a stereo calibration ({exc})") from None
        except RecursionError:
            raise InputError(f"{path}: nested too deeply to be a stereo calibration") from None
        return StereoCalibration(**vals, image_size=size, rms=rms)


def read_gray_image(path: str | Path) -> np.ndarray:
    """An image file as a grey (H, W) uint8 array; what the image library says of a damaged file is
    part of the one error line."""
    p = Path(path)
    try:
        data = np.frombuffer(p.read_bytes(), dtype=np.uint8)
    except OSError as exc:
        raise InputError(f"{path}: cannot read the image ({exc.strerror or exc})") from None
    with native_messages() as said:
        img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE) if data.size else None
    if img is None:
        why = f" ({'; '.join(said)[:200]})" if said else ""
        raise InputError(f"{path}: cannot read the image{why}")
    return img


def _gray(image) -> np.ndarray:
    if isinstance(image, (str, Path)):
        return read_gray_image(image)
    img = np.asarray(image)
    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def chessboard_points(pattern: tuple[int, int], square_mm: float) -> np.ndarray:
    """Inner-corner positions (cols*rows, 3) of a chessboard in its own frame (mm, z = 0)."""
    cols, rows = pattern
    g = np.zeros((rows * cols, 3), np.float32)
    g[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square_mm
    return g


def _corners(images, pattern):
    """Chessboard inner corners per image (None where not found) and the image size."""
    found = []
    for im in images:
        g = _gray(im)
        ok, c = cv2.findChessboardCornersSB(g, pattern, flags=cv2.CALIB_CB_ACCURACY)
        found.append(c.astype(np.float32) if ok else None)
    return found, _gray(images[0]).shape[::-1]


def _intrinsics(found, size, pattern, square_mm, what):
    img = [c for c in found if c is not None]
    if len(img) < 3:
        raise InputError(f"{what}: the chessboard {pattern} was found in {len(img)} of {len(found)} images; need 3")
    obj = [chessboard_points(pattern, square_mm)] * len(img)
    rms, K, d, _, _ = cv2.calibrateCamera(obj, img, size, None, None)
    return K, d.ravel(), float(rms)


def calibrate_camera(images, pattern: tuple[int, int], square_mm: float):
    """(K, dist, rms px) of one camera from chessboard views (cv2.calibrateCamera)."""
    found, size = _corners(images, pattern)
    return _intrinsics(found, size, pattern, square_mm, "camera calibration")


def calibrate_stereo(
    left, right, pattern: tuple[int, int], square_mm: float, T_base_cam1: np.ndarray | None = None
) -> StereoCalibration:
    """Both cameras and their relative pose from chessboard views seen by both (cv2.stereoCalibrate)."""
    fl, size = _corners(left, pattern)
    fr, _ = _corners(right, pattern)
    pairs = [(a, b) for a, b in zip(fl, fr) if a is not None and b is not None]
    if len(pairs) < 3:
        raise InputError(f"stereo calibration: the chessboard was found in both images of {len(pairs)} pairs; need 3")
    K1, d1, _ = _intrinsics(fl, size, pattern, square_mm, "stereo calibration (camera 1)")
    K2, d2, _ = _intrinsics(fr, size, pattern, square_mm, "stereo calibration (camera 2)")
    obj = [chessboard_points(pattern, square_mm)] * len(pairs)
    rms, K1, d1, K2, d2, R, t, _, _ = cv2.stereoCalibrate(
        obj,
        [a for a, _ in pairs],
        [b for _, b in pairs],
        K1,
        d1,
        K2,
        d2,
        size,
        flags=cv2.CALIB_FIX_INTRINSIC,
        criteria=(cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-6),
    )
    return StereoCalibration(
        K1,
        d1.ravel(),
        K2,
        d2.ravel(),
        R,
        t.ravel(),
        tuple(size),
        np.eye(4) if T_base_cam1 is None else np.asarray(T_base_cam1, dtype=float),
        float(rms),
    )


def rectify(calib: StereoCalibration, alpha: float = 0.0) -> dict:
    """Rectification (cv2.stereoRectify): matching points share an image row afterwards.

    Returns R1, R2, P1, P2, Q and the remap tables map1 = (x, y), map2 = (x, y) for
    cv2.remap(image, *map, cv2.INTER_LINEAR).
    """
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(
        calib.K1, calib.d1, calib.K2, calib.d2, calib.image_size, calib.R, calib.t.reshape(3, 1), alpha=alpha
    )
    map1 = cv2.initUndistortRectifyMap(calib.K1, calib.d1, R1, P1, calib.image_size, cv2.CV_32FC1)
    map2 = cv2.initUndistortRectifyMap(calib.K2, calib.d2, R2, P2, calib.image_size, cv2.CV_32FC1)
    return {"R1": R1, "R2": R2, "P1": P1, "P2": P2, "Q": Q, "map1": map1, "map2": map2}


def detect_markers(image, dictionary: str = "DICT_4X4_50") -> dict[int, np.ndarray]:
    """ArUco markers in an image: id -> corners (4,2) px (cv2.aruco.ArucoDetector)."""
    if dictionary not in DICTIONARIES:
        raise InputError(f"unknown ArUco dictionary {dictionary!r} (e.g. DICT_4X4_50, DICT_6X6_250)")
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(DICTIONARIES[dictionary]), params)
    corners, ids, _ = det.detectMarkers(_gray(image))
    if ids is None:
        return {}
    out: dict[int, np.ndarray] = {}
    for c, i in zip(corners, ids.ravel()):
        if int(i) in out:
            raise InputError(f"marker {int(i)} appears twice in one image")
        out[int(i)] = np.asarray(c, dtype=float).reshape(4, 2)
    return out


def triangulate(calib: StereoCalibration, left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    """3D points (N,3) mm in camera 1's frame from matching pixels (N,2) of both images."""
    left = cv2.undistortPoints(np.asarray(left_px, dtype=float).reshape(-1, 1, 2), calib.K1, calib.d1).reshape(-1, 2)
    right = cv2.undistortPoints(np.asarray(right_px, dtype=float).reshape(-1, 1, 2), calib.K2, calib.d2).reshape(-1, 2)
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = np.hstack([calib.R, calib.t.reshape(3, 1)])
    X = cv2.triangulatePoints(P1, P2, left.T, right.T)
    return (X[:3] / X[3]).T


def locate_markers(left, right, calib: StereoCalibration, dictionary: str = "DICT_4X4_50") -> dict[int, np.ndarray]:
    """Marker centres in the robot base frame: id -> (3,) mm, for markers seen in both images."""
    return _located(_gray(left), _gray(right), calib, dictionary)[0]


def _located(left: np.ndarray, right: np.ndarray, calib: StereoCalibration, dictionary: str):
    """(id -> base-frame centre (3,) mm, id -> triangulation quality) for markers seen in both images.

    Quality per marker: the smaller depth in front of the two cameras (mm), the angle between the
    two viewing rays (deg; near 0 when the pair has no usable disparity) and the worst reprojection
    error of its corners (px; large when the images do not belong together).
    """
    a, b = detect_markers(left, dictionary), detect_markers(right, dictionary)
    common = sorted(set(a) & set(b))
    if not common:
        return {}, {}
    lp = np.concatenate([a[i] for i in common])
    rp = np.concatenate([b[i] for i in common])
    corners = triangulate(calib, lp, rp)
    # depth in front of each camera, ray angle, reprojection (camera 2 at -R^T t in camera 1's frame)
    cam2 = corners @ calib.R.T + calib.t
    depth = np.minimum(corners[:, 2], cam2[:, 2])
    c2 = -calib.R.T @ calib.t
    u, v = corners, corners - c2
    cosang = np.einsum("ij,ij->i", u, v) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-12)
    ray_deg = np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0)))
    rvec1, rvec2 = np.zeros(3), cv2.Rodrigues(np.asarray(calib.R, dtype=float))[0]
    pl = cv2.projectPoints(corners, rvec1, np.zeros(3), calib.K1, calib.d1)[0].reshape(-1, 2)
    pr = cv2.projectPoints(corners, rvec2, np.asarray(calib.t, dtype=float), calib.K2, calib.d2)[0].reshape(-1, 2)
    reproj = np.maximum(np.linalg.norm(pl - lp, axis=1), np.linalg.norm(pr - rp, axis=1))
    centres = corners.reshape(len(common), 4, 3).mean(axis=1)
    world = centres @ calib.T_base_cam1[:3, :3].T + calib.T_base_cam1[:3, 3]
    quality = {
        i: {
            "depth_mm": float(depth[4 * k : 4 * k + 4].min()),
            "ray_angle_deg": float(ray_deg[4 * k : 4 * k + 4].min()),
            "reprojection_px": float(reproj[4 * k : 4 * k + 4].max()),
        }
        for k, i in enumerate(common)
    }
    return {i: world[k] for k, i in enumerate(common)}, quality


#: Stereo geometry below these is degenerate: baseline (mm), angle between the viewing rays (deg);
#: corners that reproject further than this (px) do not belong to one 3D point.
MIN_BASELINE_MM = 1.0
MIN_RAY_ANGLE_DEG = 0.5
MAX_REPROJECTION_PX = 3.0


def locate_part(
    images,
    calibration: StereoCalibration,
    marker_layout: dict[int, np.ndarray],
    dictionary: str = "DICT_4X4_50",
    max_residual_mm: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """T_base_part (4x4) and per-marker residuals (mm) from a stereo pair and the markers'
    part-frame positions (id -> (3,) mm).

    Fails (LocationError, exit 3) rather than guess: images of another size than the
    calibration's, a degenerate pair (baseline, ray angle, a marker behind a camera, corners that
    do not reproject), or any marker further than max_residual_mm from the fitted frame.
    """
    left, right = (_gray(im) for im in images)
    want = tuple(int(v) for v in calibration.image_size)
    for side, img in (("left", left), ("right", right)):
        if (img.shape[1], img.shape[0]) != want:
            raise LocationError(
                f"locate: the {side} image is {img.shape[1]} x {img.shape[0]} px but the calibration is "
                f"for {want[0]} x {want[1]} px: use the images the calibration was made for"
            )
    baseline = float(np.linalg.norm(calibration.t))
    if not baseline >= MIN_BASELINE_MM:
        raise LocationError(
            f"locate: the calibration's baseline is {baseline:.3g} mm; two cameras at one place "
            "cannot triangulate (recalibrate the pair)"
        )
    seen, quality = _located(left, right, calibration, dictionary)
    ids = [i for i in sorted(marker_layout) if i in seen]
    if len(ids) < 3:  # the part cannot be located from these images (exit 3), however good the files are
        raise LocationError(
            f"locate: markers {sorted(seen)} seen in both images, layout has {sorted(marker_layout)}; "
            "need at least 3 of the layout's markers in both images"
        )
    for i in ids:
        q = quality[i]
        if not q["depth_mm"] > 0:
            raise LocationError(
                f"locate: marker {i} triangulates behind a camera (depth {q['depth_mm']:.1f} mm): are "
                "the left and right images swapped?"
            )
        if not q["ray_angle_deg"] >= MIN_RAY_ANGLE_DEG:
            raise LocationError(
                f"locate: marker {i} is seen along nearly parallel rays ({q['ray_angle_deg']:.3f} deg): "
                "the pair has no usable disparity (the same image twice?)"
            )
        if not q["reprojection_px"] <= MAX_REPROJECTION_PX:
            raise LocationError(
                f"locate: marker {i}'s corners reproject {q['reprojection_px']:.1f} px from where they were "
                f"seen (limit {MAX_REPROJECTION_PX:g} px): the images do not match the calibration "
                "(swapped, resized or from another rig?)"
            )
    src = np.array([marker_layout[i] for i in ids], dtype=float)
    dst = np.array([seen[i] for i in ids])
    T, res = fit_rigid(src, dst)
    worst = int(np.argmax(res))
    if not res[worst] <= max_residual_mm:
        raise LocationError(
            f"locate: marker {ids[worst]} is {res[worst]:.2f} mm from where the fitted part frame puts it "
            f"(limit {max_residual_mm:g} mm; residuals {', '.join(f'{r:.2f}' for r in res)} mm): the layout "
            "does not match the markers (mirrored, moved, or a wrong id?)"
        )
    return T, res


def read_marker_layout(path) -> dict[int, np.ndarray]:
    """Marker id -> part-frame position (3,) mm, from CSV rows "id, x, y, z" (a header line allowed)."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file (byte {exc.start} is not UTF-8)") from None
    layout: dict[int, np.ndarray] = {}
    for no, line in enumerate(text.splitlines(), start=1):
        parts = [p.strip() for p in line.replace(";", ",").split(",") if p.strip()]
        if not parts or parts[0].startswith("#"):
            continue
        try:
            mid, xyz = int(parts[0]), [float(v) for v in parts[1:]]
        except ValueError:
            if no == 1:
                continue
            raise InputError(f"{path}, line {no}: expected 'id, x, y, z', got {line[:80]!r}") from None
        if len(xyz) != 3 or mid in layout or not np.all(np.isfinite(xyz)):
            raise InputError(f"{path}, line {no}: expected 'id, x, y, z' (finite mm) with a new id, got {line[:80]!r}")
        layout[mid] = np.asarray(xyz)
    if len(layout) < 3:
        raise InputError(f"{path}: {len(layout)} markers; locating the part needs at least 3")
    return layout


def hand_eye(R_gripper2base, t_gripper2base, R_target2cam, t_target2cam) -> np.ndarray:
    """T_gripper_cam (4x4, mm) for a camera on the flange (cv2.calibrateHandEye, Tsai)."""
    R, t = cv2.calibrateHandEye(
        list(R_gripper2base),
        list(t_gripper2base),
        list(R_target2cam),
        list(t_target2cam),
        method=cv2.CALIB_HAND_EYE_TSAI,
    )
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.ravel(t)
    return T
