"""Error model, sensitivity, accuracy evaluation, stiffness and placement (Papers I and II)."""

import numpy as np
import pytest
from dask.distributed import LocalCluster
from test_kinematics import dh_product

from pipeline.batch import DaskExecutor
from robot.error_model import joint_sensitivity, perturbed, position_error
from robot.evaluate import (
    PAPER_ERROR_GROUPS,
    accuracy_value,
    candidate_transforms,
    cube_centres,
    direction_fan,
    evaluate_placements,
    fan_map,
    sensitivity_weights,
    zigzag_accuracy_study,
)
from robot.exceptions import PlanningError
from robot.kinematics import fk, jacobian
from robot.pathsolve import solve_path
from robot.placement import best_placement
from robot.poses import pose_matrix, tool_frames
from robot.stiffness import cartesian_stiffness, compliance, deflection, stiffness_index
from robot.trackwidth import track_width_monte_carlo, track_widths
from slicing.parametric import block_toolpath, paper_zigzag
from slicing.raster import raster_tracks


def test_position_error_against_an_independent_dh_product(nachi, rng):
    q = rng.uniform(nachi.joint_limits[:, 0], nachi.joint_limits[:, 1], (50, 6))
    dp = rng.normal(0, 1, (6, 4)) * [0.05, 0.2, 0.2, 0.05]
    err = position_error(nachi, q, dp, tool_dl=0.3)
    # the reference: edit the DH table by hand and multiply the matrices
    ref_model = perturbed(nachi, dp, 0.3)
    ref = np.linalg.norm(dh_product(ref_model, q)[:, :3, 3] - dh_product(nachi, q)[:, :3, 3], axis=1)
    assert np.allclose(err, ref, atol=1e-9)
    assert np.all(position_error(nachi, q, np.zeros((6, 4))) == 0)


def test_sensitivity_matches_paper_table_5_1(nachi):
    s = joint_sensitivity(nachi)
    # the independent check of Paper I Table 5.1 (0.301, 0.257, 0.252, 0.030, 0.041, 0.000 in the paper)
    assert np.allclose(s.average, [0.303, 0.258, 0.253, 0.031, 0.041, 0.000], atol=6e-4)
    assert list(s.rank) == [6, 5, 4, 2, 3, 1]
    # J1's error is constant while J1 sweeps (Paper I: "these values don't change")
    angles, err = s.curves[0]
    assert np.ptp(err[:, 0]) < 1e-9 and len(angles) == 361


def test_accuracy_value_is_invariant_under_reversing_the_path(nachi):
    z = paper_zigzag()
    T = candidate_transforms(np.array([[0.0, -1500.0, 1000.0]]), [30.0])
    E, sol = evaluate_placements(nachi, z.points, z.axis, T)
    E_rev, _ = evaluate_placements(nachi, z.points[::-1], z.axis[::-1], T)
    assert np.isfinite(E[0]) and abs(E[0] - E_rev[0]) < 1e-6 * E[0]
    # and it is the weighted joint travel of the solved path
    q = solve_path(nachi, T[0] @ tool_frames(z.points, z.axis)).q
    assert abs(accuracy_value(q, sensitivity_weights(nachi)) - E[0]) < 1e-6 * E[0]


def test_raster_tracks_of_the_paper_zigzag():
    """Paper I §7's block: 10 layers of 7 tracks 8 mm long (half a 2 mm bead inside the 10 mm
    outline) on the lines k * 8/6 mm about the centre, 0/90 deg."""
    z = paper_zigzag()
    ends, layer = raster_tracks(z)
    assert np.array_equal(np.bincount(layer), [7] * 10)
    a, b = z.points[ends[:, 0]], z.points[ends[:, 1]]
    assert np.allclose(np.linalg.norm(b - a, axis=1), 8.0)
    across = np.where((layer % 2 == 0)[:, None], a[:, 1:2], a[:, 0:1]).ravel()  # y on 0 deg layers, x on 90 deg
    lines = np.sort(across.reshape(10, 7), axis=1)
    assert np.allclose(lines, np.arange(-3, 4) * 4.0 / 3.0)


def test_track_widths_of_a_45_degree_raster(nachi):
    """The job path with angles [0, 45] (once a traceback): with no joint error every gap is the plane spacing."""
    path = block_toolpath(angles_deg=(0.0, 45.0))
    w = track_widths(nachi, pose_matrix([100, -1600, 1000, 0, 0, 0])[0], np.zeros(6), path, raster_tracks(path))
    # each layer's own evened-out spacing: 8 mm over 6 gaps at 0 deg, the 8 mm square's diagonal over 8 at 45
    gaps = np.concatenate([[8.0 / 6.0] * 6 if i % 2 == 0 else [8.0 * np.sqrt(2) / 8] * 8 for i in range(10)])
    assert np.allclose(w, gaps, atol=1e-6)


def test_zigzag_study_shape_and_determinism(nachi):
    a = zigzag_accuracy_study(nachi)
    b = zigzag_accuracy_study(nachi)
    assert a.shape == (45, 12) and np.array_equal(a, b) and np.isfinite(a).all()
    # a rotation by 180 deg runs the same tracks backwards: the same value (Table 7.1's pattern)
    assert np.allclose(a[:, :6], a[:, 6:], rtol=2e-3)
    assert len(cube_centres()) == 45


def test_track_widths_and_monte_carlo(nachi):
    T = pose_matrix([100, -1600, 1000, 0, 0, 0])[0]
    z = paper_zigzag()
    tracks = raster_tracks(z)
    w0 = track_widths(nachi, T, np.zeros(6), z, tracks)
    assert len(w0) == 60 and np.allclose(w0, 8.0 / 6.0, atol=1e-9)  # no joint error: exactly the plane spacing
    for g in PAPER_ERROR_GROUPS:
        w = track_widths(nachi, T, g, z, tracks)
        assert len(w) == len(w0) and np.all(np.abs(w - 8.0 / 6.0) < 0.14)
    frac = track_width_monte_carlo(nachi, T, (0.02,) * 6, z, tracks, runs=5, seed=1)
    again = track_width_monte_carlo(nachi, T, (0.02,) * 6, z, tracks, runs=5, seed=1)
    assert np.array_equal(frac, again) and np.all((0 <= frac) & (frac <= 1)) and frac.mean() < 1.0


@pytest.fixture
def regular_q(nachi, rng):
    q = rng.uniform([-150, 20, -100, -150, -100, -150], [150, 130, 40, 150, -20, 150], (40, 6))
    return q


def test_stiffness_symmetric_positive_definite(nachi, regular_q):
    K = cartesian_stiffness(nachi, regular_q)
    assert np.allclose(K, np.swapaxes(K, 1, 2), rtol=1e-7, atol=1e-9 * np.abs(K).max())
    assert np.all(np.linalg.eigvalsh(K) > 0)
    C = compliance(nachi, regular_q)
    assert np.allclose(np.einsum("nij,njk->nik", K, C), np.eye(6), atol=1e-6)
    assert np.all(stiffness_index(K) > 0)


def test_deflection_equals_the_joint_spring_model(nachi, regular_q):
    """dX = C F against the joint-spring model solved through FK: tau = J^T F, dq = tau / k, and
    dX the central difference (FK(q + e dq) - FK(q - e dq)) / 2e (the deflection's linear part)."""
    F = np.array([30.0, -50.0, -2224.0, 5.0, -8.0, 12.0])  # N and N*m
    d = deflection(nachi, regular_q, F)
    J = jacobian(nachi, regular_q)
    Fmm = F * [1, 1, 1, 1000, 1000, 1000]
    tau = np.einsum("nji,j->ni", J, Fmm)  # N*mm
    dq = np.degrees(tau / (nachi.joint_stiffness * 1000.0))
    e = 1e-3
    fd = (fk(nachi, regular_q + e * dq)[:, :3, 3] - fk(nachi, regular_q - e * dq)[:, :3, 3]) / (2 * e)
    assert np.allclose(d[:, :3], fd, rtol=1e-5, atol=1e-7)
    assert np.abs(d[:, :3]).max() > 1.0  # a 500 lb load deflects a heavy arm by millimetres


def test_singular_pose_gives_finite_stiffness(nachi):
    K = cartesian_stiffness(nachi, np.array([[20, 60, -10, 30, 0, 40]]))  # theta5 = 0
    assert np.isfinite(K).all()


def test_placement_is_feasible_and_deterministic(nachi):
    z = paper_zigzag()
    a, b = (
        best_placement(
            nachi,
            z.points,
            z.axis,
            region=((-300, 300), (-1700, -1300), (900, 1100)),
            step_mm=200,
            angles_deg=(0, 90, 180, 270),
            refine=1,
        )
        for _ in range(2)
    )
    assert np.array_equal(a.T_base_part, b.T_base_part) and a.scores == b.scores
    solve_path(nachi, a.T_base_part @ tool_frames(z.points, z.axis))  # must not raise
    lo = np.array([-300, -1700, 900]) - 1e-9
    assert np.all(a.T_base_part[:3, 3] >= lo) and np.all(a.T_base_part[:3, 3] <= np.array([300, -1300, 1100]) + 1e-9)
    # nothing in the table scores better than the choice
    assert all(r["score"] >= a.scores["score"] - 1e-12 for r in a.table)


def test_placement_outside_reach_is_a_planning_error(nachi):
    z = paper_zigzag()
    with pytest.raises(PlanningError, match="no placement in the region"):
        best_placement(nachi, z.points, z.axis, region=((0, 0), (-5000, -5000), (900, 900)), angles_deg=(0,))


def test_fan_map_matches_single_fans(nachi):
    c, E = fan_map(nachi, z_levels=(1200.0,), x=(-120.0, 120.0), y=(-1560.0, -1440.0))
    assert E.shape == (len(c), 12)
    assert np.allclose(E[0], direction_fan(nachi, start=tuple(c[0])), rtol=1e-9, equal_nan=True)


def test_accuracy_study_on_a_dask_cluster(nachi):
    serial = zigzag_accuracy_study(nachi, metric="paper")
    with LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        with DaskExecutor(cluster.scheduler_address) as ex:
            distributed = zigzag_accuracy_study(nachi, metric="paper", executor=ex)
    assert np.array_equal(serial, distributed)
