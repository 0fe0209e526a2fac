"""Frames, surfaces, compensation, stereo, clouds and scan paths against ground truth."""

import warnings

import cv2
import numpy as np
import open3d as o3d
import pytest
import trimesh

from pipeline.visionjob import scan_from_profiles
from robot.exceptions import InputError
from robot.kinematics import fk
from robot.poses import pose_matrix
from slicing.toolpath import DEPOSIT, MACHINE, TRAVEL, Toolpath
from vision.clouds import CloudWarning, clean, icp, profiles_to_base, read_cloud
from vision.compensate import compensate
from vision.frames import FrameWarning, fit_rigid, four_point_transform
from vision.scan_checks import check_fit_within_points, check_height_field
from vision.scanpath import height_map, machining_passes
from vision.stereo import (
    calibrate_stereo,
    detect_markers,
    hand_eye,
    locate_part,
    rectify,
)
from vision.surface import (
    OutsideSurfaceError,
    ParametricSurface,
    fit_probe_surface,
    fit_scan_surface,
    read_points,
)
from vision.surface_files import load_surface
from vision.synthetic import chessboard_patch, marker_patches, render, stereo_rig

TABLE_3_1 = "samples/boeing-board/probe.csv"


def _transform(rng):
    return pose_matrix(np.concatenate([rng.uniform(-500, 500, 3), rng.uniform(-170, 170, 3) * [1, 0.5, 1]]))[0]


def _apply(T, p):
    return p @ T[:3, :3].T + T[:3, 3]


# ---- frames ---------------------------------------------------------------------------------


def test_fit_rigid_exact_and_with_noise(rng):
    T = _transform(rng)
    src = rng.uniform(-200, 200, (12, 3))
    Tf, res = fit_rigid(src, _apply(T, src))
    assert np.allclose(Tf, T, atol=1e-9) and res.max() < 1e-9
    noisy = _apply(T, src) + rng.normal(0, 0.1, src.shape)
    Tf, res = fit_rigid(src, noisy)
    assert np.abs(Tf[:3, 3] - T[:3, 3]).max() < 0.3 and 0.02 < res.mean() < 0.3


def test_ransac_rejects_outliers(rng):
    T = _transform(rng)
    src = rng.uniform(-200, 200, (15, 3))
    dst = _apply(T, src)
    dst[[3, 9]] += [40.0, -25.0, 30.0]
    with pytest.warns(FrameWarning, match="2 of 15 correspondences rejected"):
        Tf, res = fit_rigid(src, dst)
    assert np.allclose(Tf, T, atol=1e-6)
    assert res[3] > 20 and res[9] > 20 and np.delete(res, [3, 9]).max() < 1e-6


def test_fit_rigid_warns_and_refuses(rng):
    src = rng.uniform(-100, 100, (3, 3))
    with pytest.warns(FrameWarning, match="cannot be checked"):
        fit_rigid(src, src + 1.0)
    flat = np.column_stack([rng.uniform(-100, 100, (8, 2)), np.zeros(8)])
    with pytest.warns(FrameWarning, match="coplanar"):
        fit_rigid(flat, flat)
    with pytest.raises(InputError, match="collinear"):
        fit_rigid(np.outer(np.arange(5), [1.0, 2.0, 3.0]), np.outer(np.arange(5), [1.0, 2.0, 3.0]))
    with pytest.raises(InputError, match="at least 3"):
        fit_rigid(src[:2], src[:2])


def test_four_point_method_is_exact_only_without_noise(rng):
    T = _transform(rng)
    src = rng.uniform(-200, 200, (4, 3))
    assert np.allclose(four_point_transform(src, _apply(T, src)), T, atol=1e-8)
    errs_4, errs_fit = [], []
    for k in range(40):  # the paper's method vs least squares over more markers, same noise
        pts = rng.uniform(-200, 200, (8, 3))
        noisy = _apply(T, pts) + rng.normal(0, 0.5, pts.shape)
        T4 = four_point_transform(pts[:4], noisy[:4])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            Tf, _ = fit_rigid(pts, noisy, ransac=False)
        probe = rng.uniform(-200, 200, (20, 3))
        errs_4.append(np.linalg.norm(_apply(T4, probe) - _apply(T, probe), axis=1).mean())
        errs_fit.append(np.linalg.norm(_apply(Tf, probe) - _apply(T, probe), axis=1).mean())
    assert np.mean(errs_fit) < np.mean(errs_4)
    with pytest.raises(InputError, match="coplanar"):
        four_point_transform(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]]), np.eye(4)[:, :3])


# ---- surfaces ---------------------------------------------------------------------------------


def test_table_3_1_surface():
    pts = read_points(TABLE_3_1)
    s = fit_probe_surface(pts)
    assert np.abs(s.height(pts[:, 0], pts[:, 1]) - pts[:, 2]).max() < 1e-9  # through every probe point
    assert abs(float(s.height(0.0, -1700.0)) - 756.40) < 0.005
    X, Y = np.meshgrid(np.linspace(-800, 800, 801), np.linspace(-2100, -1300, 801))
    Z = s.height(X, Y)
    assert abs(Z.min() - 737.50) < 0.005 and abs(Z.max() - 758.71) < 0.005


def test_probe_grid_errors():
    pts = read_points(TABLE_3_1)
    with pytest.raises(InputError, match=r"1 of 36 grid points missing, e.g. \(x=800, y=-1300\)"):
        fit_probe_surface(pts[1:])
    s = fit_probe_surface(pts)
    with pytest.raises(OutsideSurfaceError, match="outside the measured surface"):
        s.height(np.array([0.0, 900.0]), np.array([-1700.0, -1700.0]))
    s.height(900.0, -1700.0, margin=150.0)  # allowed explicitly


def test_normal_against_finite_differences():
    s = fit_probe_surface(read_points(TABLE_3_1))
    x, y, h = 123.0, -1620.0, 1e-4
    zx = (s.height(x + h, y) - s.height(x - h, y)) / (2 * h)
    zy = (s.height(x, y + h) - s.height(x, y - h)) / (2 * h)
    n = np.array([-zx, -zy, 1.0])
    assert np.allclose(s.normal(x, y), n / np.linalg.norm(n), atol=1e-7)


def test_scan_surface_smooths_noise_and_rejects_outliers(rng):
    x, y = rng.uniform(0, 400, 6000), rng.uniform(0, 300, 6000)

    def f(x, y):
        return 5 * np.sin(x / 80) + 3 * np.cos(y / 60) + 0.01 * x

    z = f(x, y) + rng.normal(0, 0.05, x.size)
    z[:30] += 25.0  # spikes
    with pytest.warns(UserWarning, match="outliers"):
        s = fit_scan_surface(np.column_stack([x, y, z]))
    assert s.outliers >= 30
    gx, gy = np.meshgrid(np.linspace(20, 380, 30), np.linspace(20, 280, 30))
    assert np.abs(s.height(gx, gy) - f(gx, gy)).max() < 0.1
    assert np.std(s.residuals) < 0.07


def _smooth(x, y):
    return 740 + 3 * np.sin(x / 40) * np.cos(y / 50) + 2e-4 * x * y


@pytest.mark.parametrize("noise", [0.0, 0.02, 0.05])
def test_scan_surface_accepts_exact_and_lightly_noisy_samples(noise, rng):
    """An analytic smooth surface sampled on a grid, exactly and with scanner noise: no point is an
    outlier, and the fit follows the surface to within the noise (plus what the knots cannot follow)."""
    x, y = np.meshgrid(np.linspace(-100, 100, 60), np.linspace(-80, 80, 60))
    z = _smooth(x, y) + (rng.normal(0, noise, x.shape) if noise else 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not even a warning about outliers
        s = fit_scan_surface(np.column_stack([x.ravel(), y.ravel(), z.ravel()]))
    assert s.outliers == 0
    gx, gy = np.meshgrid(np.linspace(-90, 90, 25), np.linspace(-70, 70, 25))
    assert np.abs(s.height(gx, gy) - _smooth(gx, gy)).max() < 0.05 + 3 * noise


def test_scan_surface_of_robohms_own_probe_surface_is_accepted():
    """The issue's false refusal: a probe grid's exact bicubic surface sampled 60 x 60, fitted as a scan."""
    probe = fit_probe_surface(read_points(TABLE_3_1))
    x0, x1, y0, y1 = probe.domain
    x, y = np.meshgrid(np.linspace(x0, x1, 60), np.linspace(y0, y1, 60))
    pts = np.column_stack([x.ravel(), y.ravel(), probe.height(x.ravel(), y.ravel())])
    s = fit_scan_surface(pts)
    assert s.outliers == 0 and np.abs(s.height(x.ravel(), y.ravel()) - pts[:, 2]).max() < 0.1


def test_scan_surface_still_refuses_real_outliers(rng):
    x, y = np.meshgrid(np.linspace(-100, 100, 50), np.linspace(-80, 80, 40))
    p = np.column_stack([x.ravel(), y.ravel(), _smooth(x, y).ravel() + rng.normal(0, 0.02, x.size)])
    spikes = rng.choice(len(p), 200, replace=False)  # 10 % of the points 2..8 mm off
    p[spikes, 2] += rng.choice([-1.0, 1.0], 200) * rng.uniform(2, 8, 200)
    with pytest.raises(InputError, match="lie off the fitted surface"):
        fit_scan_surface(p)


def test_a_closed_object_is_not_one_height_field(rng):
    """397 points all round a 153 x 147 x 113 mm box (the issue's closed object): exit 2 naming where, not a
    surface that swings over kilometres; a step (a block standing on the plate, seen from above) is one."""
    box = trimesh.creation.box((153.0, 147.0, 113.0))
    pts, _ = trimesh.sample.sample_surface(box, 397, seed=3)
    with pytest.raises(InputError, match="not one surface z\\(x, y\\): near x="):
        fit_scan_surface(pts)
    x, y = np.meshgrid(np.linspace(-100, 100, 80), np.linspace(-80, 80, 64))
    z = np.where((np.abs(x) < 40) & (np.abs(y) < 30), 50.0, 0.0)
    check_height_field(np.column_stack([x.ravel(), y.ravel(), z.ravel()]))


def test_a_fit_that_leaves_its_points_heights_is_refused():
    """A fitted spline that swings past its points (here a stand-in that overshoots by 10 mm) is refused."""

    class Swinging:
        def ev(self, x, y):
            return np.full(np.shape(x), 760.0)

    x, y = np.meshgrid(np.linspace(0, 50, 20), np.linspace(0, 50, 20))
    pts = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 740.0) + 0.01 * x.ravel()])
    with pytest.raises(InputError, match="beyond its points' heights 740.0..740.5 mm"):
        check_fit_within_points(Swinging(), pts)
    check_fit_within_points(type("Flat", (), {"ev": lambda self, x, y: np.full(np.shape(x), 740.4)})(), pts)


def test_parametric_surface_newton_inverts_a_warped_grid():
    u, v = np.meshgrid(np.linspace(0, 1, 7), np.linspace(0, 1, 6), indexing="ij")
    grid = np.stack([300 * u + 20 * v**2, 200 * v + 15 * np.sin(3 * u), 10 * np.cos(2 * u + v)], axis=-1)
    s = ParametricSurface.through(grid)
    uu, vv = np.random.default_rng(3).uniform(0.05, 0.95, (2, 500))
    x, y, z = s.sx.ev(uu, vv), s.sy.ev(uu, vv), s.sz.ev(uu, vv)
    ur, vr, ok = s.uv_of(x, y)
    assert ok.all() and np.allclose(ur, uu, atol=1e-8) and np.allclose(vr, vv, atol=1e-8)
    assert np.allclose(s.height(x, y), z, atol=1e-7)
    with pytest.raises(OutsideSurfaceError):
        s.height(np.array([1000.0]), np.array([0.0]))
    with pytest.raises(OutsideSurfaceError):  # the normal is not extrapolated either
        s.normal(np.array([1000.0]), np.array([0.0]))
    # the normal is the unit cross product of the (finite-difference) tangents, z up
    h = 1e-6
    du = np.stack([s.sx.ev(uu + h, vv), s.sy.ev(uu + h, vv), s.sz.ev(uu + h, vv)], -1) - np.stack(
        [s.sx.ev(uu - h, vv), s.sy.ev(uu - h, vv), s.sz.ev(uu - h, vv)], -1
    )
    dv = np.stack([s.sx.ev(uu, vv + h), s.sy.ev(uu, vv + h), s.sz.ev(uu, vv + h)], -1) - np.stack(
        [s.sx.ev(uu, vv - h), s.sy.ev(uu, vv - h), s.sz.ev(uu, vv - h)], -1
    )
    n = np.cross(du, dv)
    n *= np.sign(n[:, 2:3])
    assert np.allclose(s.normal(x, y), n / np.linalg.norm(n, axis=1, keepdims=True), atol=1e-6)


# ---- compensation -----------------------------------------------------------------------------


def _flat_path(n=200, z=740.0):
    p = np.column_stack([np.linspace(-300, 300, n), np.linspace(-1800, -1500, n), np.full(n, z)])
    p[::10, 2] += 5.0  # some lifted travel points
    kind = np.full(n, DEPOSIT, dtype=np.int8)
    kind[::10] = TRAVEL
    return Toolpath(p, np.tile([0, 0, 1.0], (n, 1)), kind, np.zeros(n, int), np.full(n, 10.0), frame="base")


def test_compensation_keeps_heights_above_the_surface():
    s = fit_probe_surface(read_points(TABLE_3_1))
    path = _flat_path()
    out = compensate(path, s)
    expect = s.height(path.points[:, 0], path.points[:, 1]) + (path.points[:, 2] - 740.0)
    assert np.allclose(out.points[:, 2], expect, atol=1e-9)
    assert np.array_equal(out.points[:, :2], path.points[:, :2])
    c = out.meta["compensation"]
    cv = out.points[:, 2] - path.points[:, 2]
    assert abs(c["max_mm"] - cv.max()) < 1e-12 and abs(c["mean_mm"] - cv.mean()) < 1e-12
    tilted = compensate(path, s, tilt=True)
    assert np.allclose(tilted.axis, s.normal(path.points[:, 0], path.points[:, 1]))


def test_compensation_refuses_to_extrapolate():
    s = fit_probe_surface(read_points(TABLE_3_1))
    path = _flat_path()
    far = Toolpath(path.points + [600, 0, 0], path.axis, path.kind, path.layer, path.speed, frame="base")
    with pytest.raises(OutsideSurfaceError, match="measure a larger area or allow a margin"):
        compensate(far, s)


# ---- stereo -----------------------------------------------------------------------------------

LAYOUT = {
    1: [-150.0, -100.0, 0.0],
    2: [150.0, -100.0, 0.0],
    3: [150.0, 100.0, 60.0],
    4: [-150.0, 100.0, 30.0],
    5: [0.0, 0.0, 90.0],
}


def test_locate_part_from_synthetic_stereo_images():

    calib, T1, T2 = stereo_rig()
    layout = {k: np.asarray(v) for k, v in LAYOUT.items()}
    T_true = pose_matrix([20, -1480, 800, 25, 2, -1])[0]
    patches = marker_patches(layout, T_true)
    left = render(calib.K1, T1, calib.image_size, patches, seed=1)
    right = render(calib.K2, T2, calib.image_size, patches, seed=2)
    assert sorted(detect_markers(left)) == sorted(layout)
    T, res = locate_part((left, right), calib, layout)
    assert np.abs(T[:3, 3] - T_true[:3, 3]).max() < 0.5  # mm
    angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3].T @ T_true[:3, :3]) - 1) / 2, -1, 1)))
    assert angle < 0.1 and res.max() < 0.5


def test_stereo_calibration_recovers_the_rig():

    calib, T1, T2 = stereo_rig()
    rng = np.random.default_rng(5)
    left, right = [], []
    for k in range(6):
        Tb = pose_matrix(
            [
                -120 + rng.uniform(-40, 40),
                -1560 + rng.uniform(-40, 40),
                820 + rng.uniform(-60, 60),
                rng.uniform(-40, 40),
                rng.uniform(-28, 28),
                rng.uniform(-28, 28),
            ]
        )[0]
        p = [chessboard_patch((9, 6), 30.0, Tb)]
        left.append(render(calib.K1, T1, calib.image_size, p, seed=10 + k))
        right.append(render(calib.K2, T2, calib.image_size, p, seed=30 + k))
    est = calibrate_stereo(left, right, (9, 6), 30.0)
    assert est.rms < 0.5
    assert np.abs(est.K1[[0, 1], [0, 1]] - calib.K1[[0, 1], [0, 1]]).max() < 0.01 * calib.K1[0, 0]
    assert np.linalg.norm(est.t - calib.t) < 2.0 and np.abs(est.R - calib.R).max() < 3e-3


def test_hand_eye_recovers_the_mount(rng):
    X = pose_matrix([30, -10, 80, 5, 80, 10])[0]  # camera on the flange
    target = pose_matrix([0, -1500, 0, 0, 0, 0])[0]  # the fixed target in the base frame
    Rg, tg, Rt, tt = [], [], [], []
    for k in range(8):
        G = pose_matrix(np.concatenate([rng.uniform([-200, -1700, 600], [200, -1300, 900]), rng.uniform(-30, 30, 3)]))[
            0
        ]
        C = np.linalg.inv(G @ X) @ target  # target in the camera frame
        Rg.append(G[:3, :3])
        tg.append(G[:3, 3])
        Rt.append(C[:3, :3])
        tt.append(C[:3, 3])
    assert np.allclose(hand_eye(Rg, tg, Rt, tt), X, atol=1e-4)


# ---- clouds and scan paths --------------------------------------------------------------------


def test_cloud_io_profiles_and_cleaning(tmp_path, rng):
    pts = rng.uniform(-50, 50, (500, 3))
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    for ext in ("ply", "pcd"):
        o3d.io.write_point_cloud(str(tmp_path / f"c.{ext}"), pc)
        assert np.allclose(read_cloud(tmp_path / f"c.{ext}"), pts, atol=1e-6)
    np.savetxt(tmp_path / "c.xyz", pts)
    assert np.allclose(read_cloud(tmp_path / "c.xyz"), pts)
    # a laser line 100 mm below the sensor, sensor mounted 50 mm along the tool z
    prof = np.stack([np.linspace(-20, 20, 41), np.full(41, 100.0)], axis=1)[None].repeat(2, axis=0)
    T_tcp = pose_matrix([[0, -1500, 900, 0, 0, 180], [10, -1500, 900, 0, 0, 180]])
    mount = pose_matrix([0, 0, 50, 0, 0, 0])[0]
    world = profiles_to_base(prof, T_tcp, mount)
    assert world.shape == (82, 3) and np.allclose(world[:, 2], 900 - 150)
    noisy = np.vstack([rng.uniform(0, 100, (3000, 3)) * [1, 1, 0.01], [[50, 50, 80], [20, 70, -60]]])
    kept = clean(noisy, voxel_mm=2.0)
    assert np.abs(kept[:, 2]).max() < 2.0


def test_icp_recovers_a_shift_and_warns_on_a_flat_sheet(rng):
    x, y = np.meshgrid(np.linspace(0, 200, 120), np.linspace(0, 200, 120))
    bumpy = np.column_stack([x.ravel(), y.ravel(), (10 * np.sin(x / 25) * np.cos(y / 30)).ravel()])
    T = pose_matrix([3.0, -2.0, 1.0, 2.0, 0.0, 0.0])[0]
    moved = _apply(T, bumpy)
    est, rms = icp(moved, bumpy, voxel_mm=3.0)
    assert np.linalg.norm(_apply(est, moved) - bumpy, axis=1).mean() < 0.5
    flat = bumpy * [1, 1, 0]
    with pytest.warns(CloudWarning, match="ill-conditioned"):
        icp(flat + [2.0, 0, 0], flat, voxel_mm=3.0)


def test_machining_passes_remove_the_excess_only():
    xe, ye = np.linspace(0, 100, 51), np.linspace(0, 60, 31)
    xc, yc = 0.5 * (xe[1:] + xe[:-1]), 0.5 * (ye[1:] + ye[:-1])
    X, Y = np.meshgrid(xc, yc, indexing="ij")
    target = np.full(X.shape, 10.0)
    scan_pts = np.column_stack([X.ravel(), Y.ravel(), (10.0 + 3.0 + 0.5 * np.sin(X / 10)).ravel()])
    scan = height_map(scan_pts, xe, ye)
    path = machining_passes(scan, target, xc, yc, step_over=4.0, depth_of_cut=1.0, stock=0.2)
    cut = path.kind == MACHINE
    assert cut.any() and path.points[cut, 2].min() >= 10.2 - 1e-9
    assert abs(path.points[cut, 2].min() - 10.2) < 1e-9  # the last pass reaches target + stock
    assert path.points[~cut, 2].max() > scan.max()  # travel clears the part


def test_rectified_pairs_share_rows():

    calib, T1, T2 = stereo_rig()
    layout = {k: np.asarray(v) for k, v in LAYOUT.items()}
    patches = marker_patches(layout, pose_matrix([0, -1500, 800, 10, 0, 0])[0])
    left = render(calib.K1, T1, calib.image_size, patches, seed=3)
    right = render(calib.K2, T2, calib.image_size, patches, seed=4)
    r = rectify(calib)
    a, b = detect_markers(left), detect_markers(right)
    common = sorted(set(a) & set(b))
    assert len(common) == len(layout)

    def to_rect(px, K, d, R, P):
        return cv2.undistortPoints(px.reshape(-1, 1, 2), K, d, R=R, P=P).reshape(-1, 2)

    ya = np.array([to_rect(a[i], calib.K1, calib.d1, r["R1"], r["P1"])[:, 1].mean() for i in common])
    yb = np.array([to_rect(b[i], calib.K2, calib.d2, r["R2"], r["P2"])[:, 1].mean() for i in common])
    raw = np.array([a[i][:, 1].mean() - b[i][:, 1].mean() for i in common])
    assert np.abs(ya - yb).max() < 0.6  # px (marker centres): epipolar lines are image rows
    assert np.abs(raw).max() > 3.0  # px: the converging cameras' rows differ by several pixels before
    assert r["map1"][0].shape == (calib.image_size[1], calib.image_size[0])


def test_profiles_through_fk(nachi):

    q = np.array([[-90, 80, -30, 0, -40, 0], [-85, 80, -30, 0, -40, 0]], dtype=float)
    prof = np.stack([np.zeros(5), np.linspace(90, 110, 5)], axis=1)[None].repeat(2, axis=0)
    pts = scan_from_profiles(nachi, q, prof, np.eye(4))
    T = fk(nachi, q)
    expect = T[:, None, :3, 3] + prof[..., 1:2] * T[:, None, :3, 2]  # along the tool z
    assert np.allclose(pts, expect.reshape(-1, 3))


def test_scan_units_metres_and_inches(tmp_path, rng):
    """A 300 mm domed plate written in metres (open3d's PCD writer): read as mm it spans 0.4 mm and
    is refused with the unit that fits; read as metres it is the plate, z 750..770 mm."""
    x, y = rng.uniform(-0.15, 0.15, 500), rng.uniform(-1.85, -1.55, 500)
    z = 0.75 + 0.02 * np.cos(np.pi * x / 0.3) * np.cos(np.pi * (y + 1.7) / 0.3)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.column_stack([x, y, z])))
    f = tmp_path / "plate_m.pcd"
    o3d.io.write_point_cloud(str(f), pc)
    with pytest.raises(InputError, match=r'plate_m.pcd: the points span 0.4\d* mm read as mm.*"m" \(it would span 4'):
        load_surface(f)
    s = load_surface(f, units="m")
    assert np.isclose(float(s.height(0.0, -1700.0)), 770.0, atol=0.5)
    assert np.isclose(float(s.height(140.0, -1560.0)), 750.0 + 20.0 * np.cos(np.pi * 140 / 300) ** 2, atol=0.5)
    inch = tmp_path / "plate_in.xyz"
    np.savetxt(inch, np.column_stack([x, y, z]) * 1000.0 / 25.4)
    assert np.isclose(float(load_surface(inch, units="inch").height(0.0, -1700.0)), 770.0, atol=0.5)
    with pytest.raises(InputError, match="measurement units: expected one of mm, m, inch"):
        load_surface(f, units="cm")
    too_big = tmp_path / "big.xyz"
    np.savetxt(too_big, np.column_stack([x, y, z]) * 1e6)  # metres written as micrometres, read as mm
    with pytest.raises(InputError, match="big.xyz: the points span .* m read as mm"):
        load_surface(too_big)
