"""FK, IK, Jacobian and path solving against independent references."""

import numpy as np
import pytest
from conftest import ALPHA
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from robot.exceptions import UnreachableError, UnsupportedRobotError
from robot.jointpath import (
    NEAR_ELBOW_SINGULARITY,
    NEAR_SHOULDER_SINGULARITY,
    NEAR_WRIST_SINGULARITY,
)
from robot.kinematics import (
    BRANCHES,
    dh_frames,
    fk,
    fk_and_origins,
    ik,
    jacobian,
    joint_origins,
    manipulability,
    min_singular_value,
    singularity_flags,
    tcp_positions,
    unwrap_in_limits,
    wrench_torques,
)
from robot.model import robot_from_dh
from robot.pathsolve import solve_path
from robot.poses import pose_matrix


def dh_product(model, q_deg):
    """Plain product of standard DH matrices, one configuration at a time (the reference)."""
    out = []
    for q in np.atleast_2d(q_deg):
        T = model.base.copy()
        theta = np.radians(q) * model.joint_sign + np.radians(model.dh[:, 3])
        for (d, a, alpha, _), th in zip(model.dh, theta):
            al = np.radians(alpha)
            A = np.array(
                [
                    [np.cos(th), -np.sin(th) * np.cos(al), np.sin(th) * np.sin(al), a * np.cos(th)],
                    [np.sin(th), np.cos(th) * np.cos(al), -np.cos(th) * np.sin(al), a * np.sin(th)],
                    [0, np.sin(al), np.cos(al), d],
                    [0, 0, 0, 1],
                ]
            )
            T = T @ A
        out.append(T @ model.tool)
    return np.array(out)


def random_joints(model, rng, n):
    lo, hi = model.joint_limits.T
    return rng.uniform(lo, hi, size=(n, 6))


def assert_round_trip(model, q):
    """Every valid IK branch of fk(q) reproduces the pose; q itself is among them (modulo 360)."""
    T = fk(model, q)
    Q, valid = ik(model, T)
    for b in range(8):
        rows = np.flatnonzero(valid[:, b])
        assert np.allclose(fk(model, Q[rows, b]), T[rows], atol=1e-7)
    diff = np.abs(np.remainder(Q - q[:, None, :] + 180.0, 360.0) - 180.0).max(axis=2)
    assert np.all(np.where(valid, diff, np.inf).min(axis=1) < 1e-6)


def rot_err(Ra, Rb):
    """Rotation angle (rad) between batches of rotation matrices."""
    c = (np.einsum("nij,nij->n", Ra, Rb) - 1.0) / 2.0
    s = np.linalg.norm(np.einsum("nji,njk->nik", Ra, Rb) - np.einsum("nji,njk->nki", Ra, Rb), axis=(1, 2)) / (
        2 * np.sqrt(2)
    )
    return np.arctan2(s, np.clip(c, -1, 1))


def test_fk_matches_dh_product(any_robot, rng):
    model = any_robot.with_base(pose_matrix([100, -50, 20, 30, 5, -10])[0]).with_tool(
        pose_matrix([10, 20, 150, 0, 45, 0])[0]
    )
    q = random_joints(model, rng, 300)
    assert np.allclose(fk(model, q), dh_product(model, q), atol=1e-9)


def test_fk_matches_paper_eq24(nachi, rng):
    """Paper I eq 24 (minus signs restored; p_y carries a1*S1) gives the flange position."""
    flange = nachi.with_tool(np.eye(4))
    q = random_joints(flange, rng, 1000)
    th = np.radians(q)
    C = np.cos(th)
    S = np.sin(th)
    d1, d4 = 1070.0, 1300.0
    a1, a2, a3 = 340.0, 910.0, 200.0
    reach = C[:, 1] * (d4 * S[:, 2] + a3 * C[:, 2]) - S[:, 1] * (a3 * S[:, 2] - d4 * C[:, 2]) + a2 * C[:, 1]
    px = C[:, 0] * reach + a1 * C[:, 0]
    py = S[:, 0] * reach + a1 * S[:, 0]
    pz = S[:, 1] * (d4 * S[:, 2] + a3 * C[:, 2]) + C[:, 1] * (a3 * S[:, 2] - d4 * C[:, 2]) + a2 * S[:, 1] + d1
    assert np.allclose(fk(flange, q)[:, :3, 3], np.column_stack([px, py, pz]), atol=1e-9)


def test_tcp_positions_are_the_plain_dh_products_tcp(nachi, rng):
    """The TCP positions alone: the plain DH product's, for more configurations than one chunk (and
    bit for bit fk's, which the sag check compares them with)."""
    model = nachi.with_base(pose_matrix([100, -50, 20, 30, 5, -10])[0]).with_tool(
        pose_matrix([10, 0, 150, 0, 45, 0])[0]
    )
    q = random_joints(model, rng, 50_000)
    p = tcp_positions(model, q)
    assert p.shape == (50_000, 3)
    assert np.allclose(p[::997], dh_product(model, q[::997])[:, :3, 3], atol=1e-9)
    assert np.array_equal(p, fk(model, q)[:, :3, 3])


def test_fk_and_origins_in_one_walk(nachi, rng):
    """The pose and the DH origins of one chain walk: the plain DH product's TCP, and the origins of
    its partial products (o_6 the flange), for more configurations than one chunk."""
    model = nachi.with_base(pose_matrix([100, -50, 20, 30, 5, -10])[0]).with_tool(
        pose_matrix([10, 0, 150, 0, 45, 0])[0]
    )
    q = random_joints(model, rng, 50_000)
    poses, origins = fk_and_origins(model, q)
    assert np.allclose(poses[::997], dh_product(model, q[::997]), atol=1e-9)
    flange = dh_product(model.with_tool(np.eye(4)), q[::997])
    assert np.allclose(origins[::997, 6], flange[:, :3, 3], atol=1e-9)
    assert np.allclose(origins[:, 0], model.base[:3, 3])
    assert np.array_equal(origins, joint_origins(model, q)) and np.array_equal(poses, fk(model, q))


def test_fk_single_configuration_shape(nachi):
    assert fk(nachi, np.zeros(6)).shape == (1, 4, 4)


def test_ik_round_trip_all_branches(any_robot, rng):
    model = any_robot
    q = random_joints(model, rng, 10_000)
    T = fk(model, q)
    Q, valid = ik(model, T)
    assert Q.shape == (10_000, 8, 6) and valid.shape == (10_000, 8)
    for b in range(8):
        rows = np.flatnonzero(valid[:, b])
        Tb = fk(model, Q[rows, b])
        assert np.abs(Tb[:, :3, 3] - T[rows, :3, 3]).max() < 1e-7, BRANCHES[b]
        assert rot_err(Tb[:, :3, :3], T[rows, :3, :3]).max() < 1e-9, BRANCHES[b]
        lo, hi = model.joint_limits.T
        assert np.all((Q[rows, b] >= lo - 1e-9) & (Q[rows, b] <= hi + 1e-9))
    # the generating configuration is one of the valid branches (angles equal modulo 360)
    diff = np.abs(np.remainder(Q - q[:, None, :] + 180.0, 360.0) - 180.0).max(axis=2)
    diff = np.where(valid, diff, np.inf)
    assert np.all(diff.min(axis=1) < 1e-6)


def test_ik_with_base_and_rotated_tool(nachi, rng):
    model = nachi.with_base(pose_matrix([500, 200, -30, 90, 0, 0])[0]).with_tool(
        pose_matrix([30, 0, 250, 0, -30, 0])[0]
    )
    assert_round_trip(model, random_joints(model, rng, 2000))


def test_branches_are_distinct_and_labelled(nachi):
    T = fk(nachi, [-90, 70, -20, 0, -50, 90])
    Q, exists = ik(nachi, T, limits=False)
    assert exists.all()
    d = np.abs(np.remainder(Q[0][:, None] - Q[0][None] + 180, 360) - 180).max(axis=2)
    assert np.all(d[~np.eye(8, dtype=bool)] > 1.0)
    # the paper's base configuration is the front shoulder, elbow up, theta5 < 0 (flip)
    match = np.flatnonzero(np.abs(np.remainder(Q[0] - [-90, 70, -20, 0, -50, 90] + 180, 360) - 180).max(axis=1) < 1e-6)
    assert [BRANCHES[b] for b in match] == ["front/up/flip"]


def test_ik_out_of_reach_is_invalid_not_nan_garbage(nachi):
    Q, valid = ik(nachi, pose_matrix([9000, 0, 0, 0, 0, 0]))
    assert not valid.any() and np.isnan(Q).all()


def test_lateral_offset_robot(rng):
    """A shoulder with a lateral offset (d2 + d3 != 0) takes the arcsin J1 branches."""
    model = robot_from_dh("offset arm", [400, 120, -30, 500, 0, 90], [150, 600, 100, 0, 0, 0], ALPHA)
    assert_round_trip(model, random_joints(model, rng, 3000))


def test_unsupported_geometry_is_a_clear_error():
    model = robot_from_dh("non-spherical", [400, 0, 0, 365, 0, 80], [25, 315, 35, 50, 0, 0], ALPHA)
    with pytest.raises(UnsupportedRobotError, match="a4 = 50 mm"):
        ik(model, np.eye(4))


def _fd_jacobian(model, q, h=1e-6):
    """Central differences of fk w.r.t. controller angles in radians; angular part from dR R^T."""
    J = np.zeros((6, 6))
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = np.degrees(h)
        Tp, Tm = fk(model, q + dq)[0], fk(model, q - dq)[0]
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ fk(model, q)[0][:3, :3].T
        J[3:, i] = [W[2, 1], W[0, 2], W[1, 0]]
    return J


@pytest.mark.parametrize("frame", ["world", "base", "tool"])
def test_jacobian_matches_finite_differences(nachi, rng, frame):
    model = nachi.with_base(pose_matrix([100, 0, 50, 40, 0, 0])[0])
    model = robot_from_dh(
        "signed",
        model.dh[:, 0],
        model.dh[:, 1],
        model.dh[:, 2],
        sign=[1, -1, 1, -1, 1, 1],
        theta_offset=[0, 90, 0, 0, 0, 0],
        tool_xyz=[0, 0, 235],
    ).with_base(model.base)
    q = random_joints(model, rng, 20)
    J = jacobian(model, q, frame=frame)
    for k in range(len(q)):
        ref = _fd_jacobian(model, q[k])
        T = fk(model, q[k])[0]
        R = {"world": np.eye(3), "base": model.base[:3, :3], "tool": T[:3, :3]}[frame]
        ref = np.vstack([R.T @ ref[:3], R.T @ ref[3:]])
        assert np.allclose(J[k], ref, atol=1e-5 * np.abs(ref).max())


def test_wrench_torques_are_the_finite_difference_jacobians_transpose_times_the_wrench(nachi, rng):
    # a signed, offset, moved arm; each row's torques against J^T w with J by finite differences of fk
    model = robot_from_dh(
        "signed", nachi.dh[:, 0], nachi.dh[:, 1], nachi.dh[:, 2], sign=[1, -1, 1, -1, 1, 1], tool_xyz=[10, 0, 235]
    ).with_base(pose_matrix([100, 0, 50, 40, 0, 0])[0])
    q = random_joints(model, rng, 20)
    w = rng.normal(size=(20, 6)) * [500, 500, 2000, 1e5, 1e5, 1e5]
    tau = wrench_torques(model, q, w)
    for k in range(len(q)):
        ref = _fd_jacobian(model, q[k]).T @ w[k]
        assert np.allclose(tau[k], ref, atol=1e-5 * np.abs(ref).max())


PSI = np.degrees(np.arctan2(-1300.0, 200.0))  # forearm vector angle in frame 2 at theta3 = 0


def _shoulder_singular_j3():
    """theta3 that puts the wrist centre on the J1 axis at J2 = 90 (a1 + x1 = 0)."""

    def x1(t3):
        return 340.0 + np.hypot(200, 1300) * np.cos(np.radians(90 + t3 + PSI))

    return brentq(x1, -120, 60, xtol=1e-14)


@pytest.mark.parametrize("name", ["wrist", "elbow", "shoulder"])
def test_singular_poses_no_nan_and_flagged(nachi, name):
    q, bit = {
        "wrist": ([20, 60, -10, 30, 0, 40], NEAR_WRIST_SINGULARITY),
        # folded elbow: forearm vector in line with the upper arm (theta3 + psi = -180)
        "elbow": ([10, 80, -180.0 - PSI, 20, 45, 0], NEAR_ELBOW_SINGULARITY),
        "shoulder": ([0, 90, _shoulder_singular_j3(), 0, 30, 0], NEAR_SHOULDER_SINGULARITY),
    }[name]
    q = np.array(q, dtype=float)
    assert singularity_flags(nachi, q)[0] & bit
    T = fk(nachi, q)
    Q, exists = ik(nachi, T, limits=False)
    assert exists.any()
    assert not np.isnan(Q[exists]).any()
    for b in np.flatnonzero(exists[0]):
        assert np.allclose(fk(nachi, Q[0, b]), T, atol=1e-6)
    assert min_singular_value(nachi, q)[0] < 1e-6


def test_manipulability_is_product_of_singular_values(nachi, rng):
    q = random_joints(nachi, rng, 50)
    J = jacobian(nachi, q)
    J[:, :3] /= 1000.0
    sv = np.linalg.svd(J, compute_uv=False)
    assert np.allclose(manipulability(nachi, q), sv.prod(axis=1), rtol=1e-9)
    assert np.allclose(min_singular_value(nachi, q), sv[:, -1])


def _line(n=101, x0=-400, x1=400, y=-1600, z=1000):
    P = np.zeros((n, 6))
    P[:, 0] = np.linspace(x0, x1, n)
    P[:, 1] = y
    P[:, 2] = z
    P[:, 5] = 180.0
    return pose_matrix(P)


def test_solve_path_one_branch_continuous(nachi):
    T = _line()
    jp = solve_path(nachi, T)
    assert len(jp) == 101
    assert np.allclose(fk(nachi, jp.q), T, atol=1e-7)
    assert np.abs(np.diff(jp.q, axis=0)).max() < 2.0
    lo, hi = nachi.joint_limits.T
    assert np.all(jp.q >= lo) and np.all(jp.q <= hi)
    # no other valid branch has more joint-limit margin over the whole path
    Q, valid = ik(nachi, T)
    for b in range(8):
        if valid[:, b].all():
            m = np.minimum(Q[:, b] - lo, hi - Q[:, b]).min()
            assert m <= jp.margin.min() + 1e-9


def test_solve_path_follows_q_start_branch(nachi):
    T = _line()
    Q, valid = ik(nachi, T[:1])
    for b in np.flatnonzero(valid[0]):
        jp = solve_path(nachi, T, q_start=Q[0, b])
        assert jp.branch == b and jp.label == BRANCHES[b]


def test_solve_path_minimum_joint_change_unwraps(nachi):
    """Turning the tool about its axis so that J6 passes -180: it continues past it where the limits allow."""
    wide = robot_from_dh(
        "wide J6",
        nachi.dh[:, 0],
        nachi.dh[:, 1],
        nachi.dh[:, 2],
        lower=[-180, 0, -120, -180, -240, -360],
        upper=[180, 150, 60, 180, 240, 360],
        tool_xyz=[0, 0, 235],
    )
    n = 61
    P = np.zeros((n, 6))
    P[:, :3] = [300, -1600, 1000]
    P[:, 3] = np.linspace(250, 310, n)  # J6 = const - Rz in this pose family
    P[:, 5] = 180.0
    T = pose_matrix(P)
    Q, valid = ik(wide, T[:1])
    b = min(np.flatnonzero(valid[0]), key=lambda k: Q[0, k, 5])  # the branch whose J6 heads for -180
    jp = solve_path(wide, T, q_start=Q[0, b])
    assert jp.branch == b
    assert np.abs(np.diff(jp.q, axis=0)).max() < 1.5
    assert jp.q[:, 5].min() < -180.0  # continued past -180 instead of jumping to +180
    assert np.allclose(fk(wide, jp.q), T, atol=1e-7)
    # with J6 limited to +-180 that branch cannot serve the path: another one is chosen
    jp = solve_path(nachi, T, q_start=Q[0, b])
    assert jp.branch != b and np.abs(np.diff(jp.q, axis=0)).max() < 1.5


def test_solve_path_unreachable_names_point(nachi):
    T = _line()
    T[37, 0, 3] = 9000.0
    with pytest.raises(UnreachableError, match="point 37") as info:
        solve_path(nachi, T)
    assert info.value.index == 37 and info.value.pose[0] == 9000.0


def test_solve_path_flags_wrist_singularity(nachi):
    q = np.array([[-90, 80, -30, 0, d, 0] for d in np.linspace(-20, -1, 40)])
    jp = solve_path(nachi, fk(nachi, q), q_start=q[0])
    flagged = jp.flagged(NEAR_WRIST_SINGULARITY)
    assert flagged.size and flagged.min() > 30 and jp.describe_flags()["wrist"] == flagged.size


def test_long_paths_narrow_branches_on_probes_with_the_same_result(nachi):
    """Over 4096 points solve_path narrows the branches on probe points first: same answer, same errors."""
    long = _line(n=6001, x0=-500, x1=500)
    short = _line(n=61, x0=-500, x1=500)
    jl, js = solve_path(nachi, long), solve_path(nachi, short)
    assert jl.branch == js.branch
    assert np.allclose(fk(nachi, jl.q), long, atol=1e-7)
    assert np.allclose(jl.q[::100], js.q, atol=1e-9)
    bad = long.copy()
    bad[4321, 0, 3] = 9000.0  # between probe points
    with pytest.raises(UnreachableError, match="point 4321") as info:
        solve_path(nachi, bad)
    assert "every IK branch" in str(info.value)


@given(st.integers(0, 2**32 - 1), st.integers(2, 60))
@settings(max_examples=40, deadline=None, derandomize=True, database=None)
def test_unwrap_in_limits_recovers_a_continuous_path(seed, n):
    """A smooth joint path with whole turns in it, wrapped into [-180, 180): unwrapping gives the
    path back up to whole turns per joint; the chosen shift centres it in wide limits, keeps it
    inside tight ones when they allow, and the first over-long step is named."""
    rng = np.random.default_rng(seed)
    truth = np.cumsum(rng.uniform(-20, 20, (n, 6)), axis=0) + rng.uniform(-720, 720, 6)
    wrapped = np.remainder(truth + 180.0, 360.0) - 180.0
    lo, hi = np.full(6, -1000.0), np.full(6, 1000.0)
    u = unwrap_in_limits(wrapped, lo, hi, max_step_deg=25.0)
    turns = (u.q - truth) / 360.0
    assert np.allclose(turns, np.round(turns), atol=1e-9) and np.allclose(np.ptp(turns, axis=0), 0, atol=1e-9)
    assert u.first_jump == -1 and u.fits
    centre = (u.q.min(axis=0) + u.q.max(axis=0)) / 2
    assert np.all(np.abs(centre) <= 180.0 + 1e-9)  # no other whole-turn shift is nearer the middle
    assert np.isclose(u.margin, np.minimum(u.q - lo, hi - u.q).min())
    # tight limits around the true path: the clamped shift lands inside them
    lo2, hi2 = truth.min(axis=0) - 1.0, truth.max(axis=0) + 1.0
    u2 = unwrap_in_limits(wrapped, lo2, hi2)
    assert u2.fits and np.allclose(u2.q, truth, atol=1e-9) and np.isclose(u2.margin, 1.0)
    # a step of 40..80 deg at point k is the first jump; marked free, it is not
    k = int(rng.integers(1, n))
    jumped = truth.copy()
    jumped[k:, 2] += 60.0
    wj = np.remainder(jumped + 180.0, 360.0) - 180.0
    assert unwrap_in_limits(wj, lo, hi, 25.0).first_jump == k
    free = np.zeros(n, dtype=bool)
    free[k] = True
    assert unwrap_in_limits(wj, lo, hi, 25.0, free_steps=free).first_jump == -1
    # batched over candidates: each row as on its own
    both = unwrap_in_limits(np.stack([wrapped, wj]), lo, hi, 25.0)
    assert np.array_equal(both.first_jump, [-1, k]) and np.allclose(both.q[0], u.q)


def test_dh_frames_end_at_the_flange_through_the_joint_origins(any_robot, rng):
    q = rng.uniform(-90, 90, (7, 6))
    F = dh_frames(any_robot, q)
    assert np.allclose(F[:, 6], fk(any_robot.with_tool(np.eye(4)), q), atol=1e-9)
    assert np.allclose(F[:, :, :3, 3], joint_origins(any_robot, q), atol=1e-9)
    assert np.allclose(np.einsum("nkij,nkil->nkjl", F[..., :3, :3], F[..., :3, :3]), np.eye(3), atol=1e-12)
