"""NACHI (x, y, z, Rz, Ry, Rx) conversions against scipy's Rotation (an independent reference)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation, Slerp

from robot import interpolation as poses_module
from robot import parallel
from robot.exceptions import InputError
from robot.interpolation import interpolate_poses, relative_rotvec
from robot.poses import check_rigid, invert, pose_matrix, pose_vector, tool_frames


def test_rotation_matches_scipy_intrinsic_zyx(rng):
    v = np.column_stack(
        [
            rng.uniform(-1000, 1000, (500, 3)),
            rng.uniform(-180, 180, (500, 1)),
            rng.uniform(-89, 89, (500, 1)),
            rng.uniform(-180, 180, (500, 1)),
        ]
    )
    T = pose_matrix(v)
    ref = Rotation.from_euler("ZYX", v[:, 3:], degrees=True).as_matrix()
    assert np.allclose(T[:, :3, :3], ref, atol=1e-12)
    assert np.allclose(T[:, :3, 3], v[:, :3])


def test_batches_on_the_pool_equal_one_pass_and_scipy(rng, monkeypatch):
    # chunks of 7 rows on the worker threads: every pose the same bits as one pass over the batch
    n = 1000
    v = np.column_stack([rng.uniform(-1000, 1000, (n, 3)), rng.uniform(-180, 180, (n, 3))])
    axis = rng.normal(size=(n, 3))
    axis[3] = (0.0, 0.0, -5.0)  # tool z straight up
    axis[4] = (-2.0, 0.0, 0.0)  # tool z along x_ref (1, 0, 0): x falls back to the base y
    whole_T, whole_F = pose_matrix(v), tool_frames(v[:, :3], axis)
    whole_v = pose_vector(whole_T)
    monkeypatch.setattr(parallel.chunked, "__defaults__", (7,))  # chunks of 7 rows
    assert np.array_equal(pose_vector(whole_T), whole_v)
    assert np.allclose(pose_matrix(whole_v), whole_T, atol=1e-9)  # the same poses (Ry folded into +-90)
    out = np.full((n, 4, 4), np.nan)
    assert pose_matrix(v, out=out) is out
    assert np.array_equal(out, whole_T)
    frames = tool_frames(v[:, :3], axis)
    assert np.array_equal(frames, whole_F)
    # the frames against their definition: tool z = -axis, x orthogonal to it, right-handed
    z = -axis / np.linalg.norm(axis, axis=1, keepdims=True)
    assert np.allclose(frames[:, :3, 2], z, atol=1e-12)
    assert np.allclose(np.einsum("nij,nik->njk", frames[:, :3, :3], frames[:, :3, :3]), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(frames[:, :3, :3]), 1.0)
    assert np.allclose(frames[4, :3, 0], (0.0, 1.0, 0.0))
    ref = Rotation.from_euler("ZYX", v[:, 3:], degrees=True).as_matrix()
    assert np.allclose(out[:, :3, :3], ref, atol=1e-12)
    with pytest.raises(InputError, match="out has shape"):
        pose_matrix(v, out=np.empty((n - 1, 4, 4)))


def test_vector_round_trip(rng):
    v = np.column_stack(
        [
            rng.uniform(-1000, 1000, (500, 3)),
            rng.uniform(-179, 179, (500, 1)),
            rng.uniform(-89, 89, (500, 1)),
            rng.uniform(-179, 179, (500, 1)),
        ]
    )
    assert np.allclose(pose_vector(pose_matrix(v)), v, atol=1e-9)


def test_tool_down_reads_180_in_last_value():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    assert abs(abs(pose_vector(T)[0, 5]) - 180.0) < 1e-9


def test_gimbal_lock_reproduces_rotation():
    T = pose_matrix([0, 0, 0, 30, 90, 10])
    again = pose_matrix(pose_vector(T))
    assert np.allclose(T, again, atol=1e-9)


def test_invert(rng):
    T = pose_matrix(np.column_stack([rng.uniform(-500, 500, (20, 3)), rng.uniform(-90, 90, (20, 3))]))
    assert np.allclose(invert(T) @ T, np.eye(4), atol=1e-12)


def test_check_rigid_rejects_scaled_rotation():
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(InputError, match="not a rigid transform"):
        check_rigid(T)


def test_interpolated_samples_lie_on_the_moves_and_chunks_change_nothing(rng, monkeypatch):
    """Samples of straight moves: on the segment between their targets, at most sample_mm and sample_deg
    apart, orthonormal, the targets themselves kept; computed in small chunks, the same poses."""
    T = pose_matrix(np.column_stack([rng.uniform(-300, 300, (12, 3)), rng.uniform(-90, 90, (12, 3))]))
    owner, poses = interpolate_poses(T, 7.0, 3.0)
    monkeypatch.setattr(poses_module, "_SAMPLE_CHUNK", 5)
    owner_c, poses_c = interpolate_poses(T, 7.0, 3.0)
    assert np.array_equal(owner, owner_c) and np.array_equal(poses, poses_c)
    last = np.concatenate([owner[1:] != owner[:-1], [True]])
    assert np.allclose(poses[last], T)  # every target, in order, ends its group
    R = poses[:, :3, :3]
    assert np.allclose(np.einsum("nji,njk->nik", R, R), np.eye(3), atol=1e-9)
    step = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    assert step.max() <= 7.0 + 1e-9
    turn = np.degrees(np.arccos(np.clip((np.einsum("nij,nij->n", R[:-1], R[1:]) - 1) / 2, -1, 1)))
    assert turn.max() <= 3.0 + 1e-6
    a, b = T[owner[1:] - 1, :3, 3], T[owner[1:], :3, 3]  # each sample on its move's segment
    p = poses[1:, :3, 3]
    t = np.einsum("ij,ij->i", p - a, b - a) / np.einsum("ij,ij->i", b - a, b - a)
    assert np.allclose(p, a + t[:, None] * (b - a), atol=1e-9) and t.min() > 0 and t.max() <= 1 + 1e-12


def test_interpolated_orientations_equal_scipys_slerp(rng):
    """The samples' orientations equal scipy's Slerp between each move's two targets at the samples'
    own fractions of the move (a second implementation), and a move that does not turn keeps its
    rotation exactly."""
    T = pose_matrix(np.column_stack([rng.uniform(-300, 300, (9, 3)), rng.uniform(-170, 170, (9, 3))]))
    T[5, :3, :3] = T[4, :3, :3]  # a move that only translates
    owner, poses = interpolate_poses(T, 9.0, 4.0)
    for k in range(1, len(T)):
        mine = np.flatnonzero(owner == k)
        a, b = T[k - 1, :3, 3], T[k, :3, 3]
        frac = (poses[mine, :3, 3] - a) @ (b - a) / ((b - a) @ (b - a))
        ref = Slerp([0.0, 1.0], Rotation.from_matrix(T[k - 1 : k + 1, :3, :3]))(frac).as_matrix()
        assert np.allclose(poses[mine, :3, :3], ref, atol=1e-12)
    flat = np.flatnonzero(owner == 5)[:-1]
    assert len(flat) and np.array_equal(poses[flat, :3, :3], np.broadcast_to(T[4, :3, :3], (len(flat), 3, 3)))


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**32 - 1), st.sampled_from([0.0, 1e-12, 1e-7, 0.3, 2.0, 2.6179, 2.6181, 3.0, np.pi - 1e-9, np.pi])
)
def test_relative_rotvec_is_scipys(seed, angle):
    """The turn from Ra to Rb by the matrix's own skew part and trace (scipy's Rotation past 150 deg):
    scipy's rotation vector of Ra^T Rb, at every angle from none to a half turn."""
    rng = np.random.default_rng(seed)
    Ra = Rotation.random(50, random_state=rng).as_matrix()
    axis = rng.normal(size=(50, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    Rb = Ra @ Rotation.from_rotvec(axis * angle).as_matrix()
    ours = relative_rotvec(Ra, Rb)
    rel = np.einsum("nji,njk->nik", Ra, Rb)
    np.testing.assert_allclose(Rotation.from_rotvec(ours).as_matrix(), rel, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(ours, axis=1), angle, atol=1e-9)
    if angle < 3.0:  # (at a half turn the vector's sign is either)
        np.testing.assert_allclose(ours, Rotation.from_matrix(rel).as_rotvec(), atol=1e-12)
