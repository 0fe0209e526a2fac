"""Joint paths along pose paths: one IK branch for the whole path, long moves sampled as the robot
follows them, each point the 360-degree equivalent nearest the one before, inside the limits.

Built on robot.kinematics (IK, branches, unwrap_in_limits) and robot.interpolation (the samples).
"""

from __future__ import annotations

import numpy as np

from robot.exceptions import InputError, UnreachableError
from robot.interpolation import interpolate_poses
from robot.jointpath import JointPath
from robot.kinematics import BRANCHES, Unwrapped, ik, inside_limits, singularity_flags, unwrap_in_limits
from robot.model import RobotModel
from robot.pathstream import PIECE_SAMPLES, solve_streamed, split
from robot.poses import pose_vector


def _fmt_pose(T: np.ndarray) -> tuple[float, ...]:
    return tuple(round(float(v), 3) for v in pose_vector(T)[0])


#: Poses solved by one ik call of solve_path's branch search, or checked by one singularity_flags
#: call (bounds their temporaries' memory).
IK_CHUNK = 250_000


def solve_path(
    model: RobotModel,
    T: np.ndarray,
    q_start: np.ndarray | None = None,
    *,
    max_step_deg: float | None = 45.0,
    wrist_deg: float = 5.0,
    shoulder_mm: float = 50.0,
    elbow_deg: float = 5.0,
    sample_mm: float | None = None,
    sample_deg: float = 5.0,
    joint_moves: np.ndarray | None = None,
    min_margin_deg: float = 0.0,
) -> JointPath:
    """Joint angles for a whole path of world -> TCP poses T (N,4,4) in one IK branch.

    Within the branch each point takes the 360-degree equivalent nearest the previous
    point (the paper's minimum-joint-change rule, Paper I §4.2); the whole path is then
    shifted by whole turns to fit the joint limits. The branch is the one whose first point
    is nearest q_start (degrees) if given, else the one with the most joint-limit margin.
    A step where any joint moves more than max_step_deg counts as a branch break. With
    sample_mm, straight moves between the points are solved too, at most sample_mm /
    sample_deg apart (as the robot will interpolate them), and the joints at the path's own
    points are returned. joint_moves (N,) marks points reached by a joint-interpolated move:
    those moves are neither sampled nor held to max_step_deg. Raises UnreachableError naming
    the first failing point index and its pose.
    """
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    n = T.shape[0]
    if n == 0:
        raise InputError("solve_path: the path has no points")
    singular = (wrist_deg, shoulder_mm, elbow_deg)
    if sample_mm is not None and n > 1:
        pieces = split(T, sample_mm, sample_deg, joint_moves)
        if pieces.total > PIECE_SAMPLES:  # a long sampled path: followed in pieces (robot.pathstream)
            try:
                return solve_streamed(model, pieces, q_start, max_step_deg, singular, min_margin_deg)
            except UnreachableError as exc:  # name the path's own point the failing line leads to
                i = pieces.owner(exc.index) if exc.index is not None else None
                raise UnreachableError(f"{exc} (on the straight move into path point {i})", i, exc.pose) from None
        linear = None if joint_moves is None else ~np.asarray(joint_moves, dtype=bool)
        owner, dense = interpolate_poses(T, sample_mm, sample_deg, linear)
        if len(dense) > n:
            return _solve_sampled(model, T, owner, dense, q_start, max_step_deg, singular, joint_moves, min_margin_deg)
    if q_start is not None:
        q_start = np.asarray(q_start, dtype=float).reshape(6)
    args = (q_start, max_step_deg, joint_moves, min_margin_deg)
    best = None
    if n > 4096:
        cand = _probe_branches(model, T)
        if 0 < len(cand) < 8:  # one candidate branch solved at a time: a dense path's memory stays bounded

            def one(col: int):
                Qb, exb = np.empty((n, 6)), np.empty(n, dtype=bool)
                for a in range(0, n, IK_CHUNK):  # and in chunks of poses: ik's temporaries stay small
                    Qa, exa = ik(model, T[a : a + IK_CHUNK], limits=False, branches=[cand[col]])
                    Qb[a : a + IK_CHUNK], exb[a : a + IK_CHUNK] = Qa[:, 0], exa[:, 0]
                return Qb, exb

            best, _ = _branch_search(model, one, cand, *args)
    if best is None:  # the full computation, which also finds the precise reason of a failure
        Q, exists = ik(model, T, limits=False)
        any_branch = exists.any(axis=1)
        if not any_branch.all():
            i = int(np.flatnonzero(~any_branch)[0])
            raise UnreachableError(
                f"point {i} {_fmt_pose(T[i : i + 1])} is out of the robot's reach in every IK branch",
                i,
                _fmt_pose(T[i : i + 1]),
            )
        best, failures = _branch_search(model, lambda col: (Q[:, col], exists[:, col]), list(range(8)), *args)
        if best is None:
            i, b_, why = max(failures, key=lambda f: (f[0], -f[1]))
            raise UnreachableError(
                f"no single IK branch serves the whole path: the furthest-reaching branch ({BRANCHES[b_]}) "
                f"fails at point {i} {_fmt_pose(T[i : i + 1])}: {why}",
                i,
                _fmt_pose(T[i : i + 1]),
            )
    b, u = best
    flags = np.concatenate([singularity_flags(model, u.q[a : a + IK_CHUNK], *singular) for a in range(0, n, IK_CHUNK)])
    margin = np.minimum(u.q - model.joint_limits[:, 0], model.joint_limits[:, 1] - u.q).min(axis=1)
    return JointPath(q=u.q, branch=b, label=BRANCHES[b], flags=flags, margin=margin)


def _solve_sampled(
    model: RobotModel, T, owner, dense, q_start, max_step_deg, singular, joint_moves, min_margin_deg
) -> JointPath:
    """solve_path on the densely sampled path `dense` (owner: the path point each sample leads to),
    reported at the path's own points."""
    dense_joint = None
    if joint_moves is not None:  # a target reached by a joint move keeps that in the dense path
        first = np.concatenate([[True], owner[1:] != owner[:-1]])
        dense_joint = np.asarray(joint_moves, dtype=bool)[owner] & first
    wrist_deg, shoulder_mm, elbow_deg = singular
    try:
        jp = solve_path(
            model,
            dense,
            q_start,
            max_step_deg=max_step_deg,
            wrist_deg=wrist_deg,
            shoulder_mm=shoulder_mm,
            elbow_deg=elbow_deg,
            joint_moves=dense_joint,
            min_margin_deg=min_margin_deg,
        )
    except UnreachableError as exc:  # name the path's own point the failing line leads to
        i = int(owner[exc.index]) if exc.index is not None else None
        raise UnreachableError(f"{exc} (on the straight move into path point {i})", i, exc.pose) from None
    keep = np.concatenate([owner[1:] != owner[:-1], [True]])
    return JointPath(q=jp.q[keep], branch=jp.branch, label=jp.label, flags=jp.flags[keep], margin=jp.margin[keep])


def _probe_branches(model: RobotModel, T: np.ndarray) -> list[int]:
    """The branches that exist, with a 360-degree equivalent inside the limits, at 2048 evenly
    spaced points of a long path (the others cannot serve it)."""
    probe = np.unique(np.linspace(0, len(T) - 1, 2048).astype(int))
    Qp, exp = ik(model, T[probe], limits=False)
    ok = exp & inside_limits(model, Qp)
    return [k for k in range(8) if ok[:, k].all()]


def _branch_search(
    model: RobotModel,
    branch_q,
    ids: list[int],
    q_start,
    max_step_deg,
    joint_moves,
    min_margin_deg,
):
    """solve_path's choice among the branches `ids`; branch_q(col) gives the joints (N,6) and where
    they exist (N,) of branch ids[col] (computed when asked: one branch in memory at a time).

    Returns (best as (branch, Unwrapped) or None, failures as (first failing index, branch, reason))."""
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    best, best_score, failures = None, np.inf, []
    for col, b in enumerate(ids):
        Qb, ex = branch_q(col)
        if not ex.all():
            failures.append((int(np.flatnonzero(~ex)[0]), b, "the branch does not exist there"))
            continue
        inside = inside_limits(model, Qb)
        if not inside.all():
            i = int(np.flatnonzero(~inside)[0])
            j = int(np.flatnonzero((Qb[i] < lo - 1e-9) | (Qb[i] > hi + 1e-9))[0])
            failures.append((i, b, f"J{j + 1} = {Qb[i, j]:.2f} deg is outside its limits {lo[j]:g}..{hi[j]:g}"))
            continue
        u = unwrap_in_limits(Qb, lo, hi, max_step_deg, free_steps=joint_moves, ref=q_start)
        why = _branch_failure(Qb, u, lo, hi, min_margin_deg)
        if why is not None:
            failures.append((why[0], b, why[1]))
            continue
        score = float(np.abs(u.q[0] - q_start).sum()) if q_start is not None else -float(u.margin)
        if score < best_score - 1e-12:
            best, best_score = (b, u), score
    return best, failures


def _branch_failure(Qb: np.ndarray, u: Unwrapped, lo, hi, min_margin_deg: float) -> tuple[int, str] | None:
    """Why an unwrapped branch cannot serve the path, as (first failing point, reason), or None."""
    if u.first_jump >= 0:
        i = int(u.first_jump)
        step = u.q[i] - u.q[i - 1]
        j = int(np.abs(step).argmax())
        return i, f"J{j + 1} jumps {abs(step[j]):.1f} deg from the previous point"
    if not u.fits:
        # name the first point where the path, started at its first point's wrapped value, leaves the limits
        kmin = np.ceil((lo - u.q.min(axis=0)) / 360.0 - 1e-12)
        j = int(np.flatnonzero(kmin > np.floor((hi - u.q.max(axis=0)) / 360.0 + 1e-12))[0])
        qj = u.q[:, j] + 360.0 * np.round((Qb[0, j] - u.q[0, j]) / 360.0)
        rows = np.flatnonzero((qj < lo[j] - 1e-9) | (qj > hi[j] + 1e-9))
        return (int(rows[0]) if rows.size else 0), f"J{j + 1} would leave its limits {lo[j]:g}..{hi[j]:g} deg"
    if u.margin < min_margin_deg:
        margins = np.minimum(u.q - lo, hi - u.q)
        i, j = np.unravel_index(int(np.argmin(margins)), margins.shape)
        return int(i), (
            f"J{j + 1} comes within {max(float(u.margin), 0):.2f} deg of its limits "
            f"{lo[j]:g}..{hi[j]:g} (at least {min_margin_deg:g} wanted)"
        )
    return None
