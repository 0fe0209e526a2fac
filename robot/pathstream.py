"""solve_path's sampled search over a long path in pieces: memory O(piece), not O(samples).

The densely sampled path (every straight move sampled as the robot follows it) is never held whole.
It is made piece by piece (robot.interpolation on a slice of the targets), and each candidate IK
branch is followed through the pieces with what the whole-path search needs carried across their
joins: the last wrapped angles (for the 360-degree steps), the running sum of the steps, each joint's
range, and the first point of each kind of failure. The branch's whole-turn shift, margin and fit
are then those of robot.kinematics.unwrap_in_limits over the whole sampled path, bit for bit, and the
joints are kept only at the path's own points. Angles in degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot.exceptions import UnreachableError
from robot.interpolation import interpolate_poses, sample_counts
from robot.jointpath import JointPath
from robot.kinematics import BRANCHES, ik, inside_limits, singularity_flags
from robot.model import RobotModel
from robot.poses import pose_vector
from robot.reductions import column_max, column_min, max_over_last, min_over_last

#: Sampled poses made and solved at once (a piece ends at the target where the count passes this).
PIECE_SAMPLES = 250_000
#: Candidate branches followed through the pieces together (each piece interpolated once for them,
#: one IK call): a pair (a wrist and its flip share the arm's solution) holds two branches' joints at once.
BRANCHES_AT_ONCE = 2


@dataclass(frozen=True)
class Pieces:
    """How a path of targets T (N,4,4) splits into pieces of its sampled path: the target ranges
    [start, stop) of each piece, the sampled poses before each piece, and their total."""

    T: np.ndarray
    linear: np.ndarray  # (N,) the move into each target is straight (sampled)
    joint_moves: np.ndarray  # (N,) the target is reached by a joint move (its step is not limited)
    bounds: list[tuple[int, int]]
    offsets: np.ndarray
    ends: np.ndarray  # (N,) one past each target's last sample: the samples up to and including it
    total: int
    sample_mm: float
    sample_deg: float

    def owner(self, sample: int) -> int:
        """The target a sample index leads up to."""
        return int(np.searchsorted(self.ends, sample, side="right"))

    def __iter__(self):
        """(first sample index, owner (K,) target of each sample, poses (K,4,4), free steps (K,)) per piece."""
        for (a, b), off in zip(self.bounds, self.offsets.tolist()):
            lo = max(a - 1, 0)
            owner, poses = interpolate_poses(self.T[lo:b], self.sample_mm, self.sample_deg, self.linear[lo:b])
            owner = owner + lo
            if a > 0:  # the previous piece's last target starts this slice: it is not sampled twice
                owner, poses = owner[1:], poses[1:]
            first = np.concatenate([[True], owner[1:] != owner[:-1]])
            yield off, owner, poses, self.joint_moves[owner] & first


def split(T: np.ndarray, sample_mm: float, sample_deg: float, joint_moves: np.ndarray | None) -> Pieces:
    """The pieces of T's sampled path (robot.interpolation's sample counts, per move)."""
    n = len(T)
    joint = np.zeros(n, dtype=bool) if joint_moves is None else np.asarray(joint_moves, dtype=bool)
    linear = ~joint
    count = sample_counts(T, sample_mm, sample_deg, linear)
    per = np.concatenate([[1], count + 1])  # samples of each target's group, itself included
    ends = np.cumsum(per)
    cuts = np.unique(np.searchsorted(ends, np.arange(PIECE_SAMPLES, int(ends[-1]), PIECE_SAMPLES), side="left") + 1)
    cuts = cuts[(cuts > 0) & (cuts < n)]
    starts = np.concatenate([[0], cuts])
    stops = np.concatenate([cuts, [n]])
    offsets = np.concatenate([[0], ends[cuts - 1]])
    bounds = list(zip(starts.tolist(), stops.tolist()))
    return Pieces(T, linear, joint, bounds, offsets, ends, int(ends[-1]), sample_mm, sample_deg)


def probed_branches(model: RobotModel, pieces: Pieces) -> list[int]:
    """pathsolve._probe_branches on the sampled path: the branches that exist, inside the limits, at
    2048 evenly spaced samples (each made alone: only the moves that hold one are sampled)."""
    probe = np.unique(np.linspace(0, pieces.total - 1, 2048).astype(int))
    owner = np.searchsorted(pieces.ends, probe, side="right")
    before = pieces.ends[owner] - 1 - probe  # 0: the target itself; k: the k-th sample before it
    at = owner[before > 0]
    # the moves into those targets alone, as pairs joined by joint moves (which are not sampled)
    pairs = pieces.T[np.column_stack([at - 1, at]).ravel()]
    linear = np.tile([False, True], len(at)) & pieces.linear[np.column_stack([at - 1, at]).ravel()]
    pair_owner, sampled = interpolate_poses(pairs, pieces.sample_mm, pieces.sample_deg, linear)
    ends = np.searchsorted(pair_owner, 2 * np.arange(len(at)) + 1, side="right")  # one past each pair's target
    Tp = pieces.T[owner].copy()
    Tp[before > 0] = sampled[ends - 1 - before[before > 0]]
    Qp, exp = ik(model, Tp, limits=False)
    ok = exp & inside_limits(model, Qp)
    return [k for k in range(8) if ok[:, k].all()]


class _Branch:
    """One branch followed through the pieces: what unwrap_in_limits and pathsolve._branch_failure
    would find over the whole sampled path, and the joints (before the whole-turn shift) at the targets."""

    def __init__(self, b: int, n_targets: int, keep_joints: bool):
        self.b = b
        self.missing: tuple[int, np.ndarray] | None = None  # first sample where the branch does not exist
        self.outside: tuple[int, int, float, np.ndarray] | None = None  # first sample outside the limits
        # the first jump: sample, its joints and the previous sample's (before the shift), pose
        self.jump: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.first = self.last = self.carry = self.q_last = None
        self.qmin = np.full(6, np.inf)
        self.qmax = np.full(6, -np.inf)
        self.q = np.empty((n_targets, 6)) if keep_joints else None

    def feed(self, model, off, owner, poses, free, Q, ex, max_step_deg) -> np.ndarray | None:
        """One piece: its samples' wrapped angles Q (K,6) of this branch and where they exist ex (K,);
        their unwrapped joints (K,6) before the whole-turn shift (None once the branch has failed)."""
        if self.missing is not None:
            return None
        if not ex.all():
            k = int(np.flatnonzero(~ex)[0])
            self.missing = (off + k, poses[k])
            return None
        if self.outside is None:
            inside = inside_limits(model, Q)
            if not inside.all():
                k = int(np.flatnonzero(~inside)[0])
                lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
                j = int(np.flatnonzero((Q[k] < lo - 1e-9) | (Q[k] > hi + 1e-9))[0])
                self.outside = (off + k, j, float(Q[k, j]), poses[k])
        if self.outside is not None:
            return None  # only a later missing point can still change the reason
        # unwrap_in_limits' steps and their running sum, continued from the previous piece
        prev = Q[:1] if self.last is None else self.last[None]
        d = np.diff(np.concatenate([prev, Q]), axis=0)
        d -= 360.0 * np.round(d / 360.0)
        if self.last is None:
            d = d[1:]
            self.first = Q[0].copy()
        jump = None
        if self.jump is None and max_step_deg is not None and len(d):
            big = (max_over_last(np.abs(d)) > max_step_deg) & ~(free if off > 0 else free[1:])
            if big.any():
                jump = int(big.argmax()) + (1 if off == 0 else 0)  # the sample the step leads to, in the piece
        if self.carry is not None:
            d = np.cumsum(np.concatenate([self.carry[None], d]), axis=0)[1:]
        else:
            d = np.cumsum(d, axis=0)
        q = np.concatenate([self.first[None], self.first + d]) if off == 0 else self.first + d
        if jump is not None:
            before = q[jump - 1] if jump > 0 else self.q_last
            self.jump = (off + jump, q[jump].copy(), before.copy(), poses[jump])
        if len(d):
            self.carry = d[-1].copy()
        self.last, self.q_last = Q[-1].copy(), q[-1].copy()
        self.qmin = np.minimum(self.qmin, column_min(q))
        self.qmax = np.maximum(self.qmax, column_max(q))
        if self.q is not None:
            at_target = np.concatenate([owner[1:] != owner[:-1], [True]])
            self.q[owner[at_target]] = q[at_target]
        return q

    def unwrapped(self, lo, hi, ref) -> tuple[np.ndarray, float, bool]:
        """unwrap_in_limits' shift (6,), margin and fits over the whole sampled path."""
        kmin = np.ceil((lo - self.qmin) / 360.0 - 1e-12)
        kmax = np.floor((hi - self.qmax) / 360.0 + 1e-12)
        if ref is not None:
            toward = np.asarray(ref, dtype=float) - self.first
        else:
            toward = (lo + hi - self.qmin - self.qmax) / 2.0
        k = np.clip(np.round(toward / 360.0), kmin, kmax)
        shift = 360.0 * k
        margin = float(np.minimum(self.qmin + shift - lo, hi - self.qmax - shift).min())
        return shift, margin, bool((kmin <= kmax).all())


def _fmt(pose: np.ndarray) -> tuple[float, ...]:
    return tuple(round(float(v), 3) for v in pose_vector(pose)[0])


def solve_streamed(
    model: RobotModel,
    pieces: Pieces,
    q_start,
    max_step_deg,
    singular: tuple[float, float, float],
    min_margin_deg: float,
) -> JointPath:
    """pathsolve.solve_path on the sampled path of `pieces`, reported at the path's own targets, with
    the same branch, joints and failures as the whole-path search (UnreachableError names the sample
    index and pose, as that search does; pathsolve names the target it leads to)."""
    n = len(pieces.T)
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    q_start = None if q_start is None else np.asarray(q_start, dtype=float).reshape(6)
    cand = probed_branches(model, pieces) if pieces.total > 4096 else []
    best = None
    if 0 < len(cand) < 8:
        best, _ = _search(model, pieces, cand, q_start, max_step_deg, min_margin_deg, n)
    if best is None:  # every branch, which also finds the precise reason of a failure
        for off, _owner, poses, _ in pieces:
            _, exists = ik(model, poses, limits=False)
            none = ~exists.any(axis=1)
            if none.any():
                k = int(np.flatnonzero(none)[0])
                pose = _fmt(poses[k : k + 1])
                raise UnreachableError(
                    f"point {off + k} {pose} is out of the robot's reach in every IK branch", off + k, pose
                )
        best, failed = _search(model, pieces, list(range(8)), q_start, max_step_deg, min_margin_deg, n)
        if best is None:
            failures = [(*_failure(model, pieces, br, q_start, min_margin_deg, max_step_deg), br.b) for br in failed]
            i, why, pose, b_ = max(failures, key=lambda f: (f[0], -f[3]))
            raise UnreachableError(
                f"no single IK branch serves the whole path: the furthest-reaching branch ({BRANCHES[b_]}) "
                f"fails at point {i} {_fmt(pose[None])}: {why}",
                i,
                _fmt(pose[None]),
            )
    br, shift = best
    q = br.q  # the branch's joints, shifted by whole turns in place (the branch goes with this call)
    q += shift
    wrist_deg, shoulder_mm, elbow_deg = singular
    blocks = [q[a : a + PIECE_SAMPLES] for a in range(0, n, PIECE_SAMPLES)]  # (no whole-path temporaries)
    flags = np.concatenate([singularity_flags(model, p, wrist_deg, shoulder_mm, elbow_deg) for p in blocks])
    margin = np.concatenate([min_over_last(np.minimum(p - lo, hi - p)) for p in blocks])
    return JointPath(q=q, branch=br.b, label=BRANCHES[br.b], flags=flags, margin=margin)


def _search(model, pieces: Pieces, ids: list[int], q_start, max_step_deg, min_margin_deg, n: int):
    """pathsolve._branch_search over the branches ids, followed through the pieces BRANCHES_AT_ONCE at a
    time (the best so far keeps its joints at the targets). Returns (best (_Branch, shift) or None, the branches
    that cannot serve the path: _failure says where and why)."""
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    best, best_score, failures = None, np.inf, []
    for at in range(0, len(ids), BRANCHES_AT_ONCE):
        followed = [_Branch(b, n, keep_joints=True) for b in ids[at : at + BRANCHES_AT_ONCE]]
        for off, owner, poses, free in pieces:  # each piece sampled once for the branches followed together
            going = [br for br in followed if br.missing is None]
            if not going:
                break
            # one ik call: a flipped wrist shares its arm's solution (each branch's angles are those it gets alone)
            Q, ex = ik(model, poses, limits=False, branches=[br.b for br in going])
            for col, br in enumerate(going):
                br.feed(model, off, owner, poses, free, Q[:, col], ex[:, col], max_step_deg)
        for br in followed:  # in the order of ids: the same choice (and ties) as following each in turn
            if _fails(br, model, q_start, min_margin_deg):
                br.q = None  # what _failure reads is kept, not the branch's joints
                failures.append(br)
                continue
            shift, margin, _ = br.unwrapped(lo, hi, q_start)
            score = float(np.abs(br.first + shift - q_start).sum()) if q_start is not None else -margin
            if score < best_score - 1e-12:
                best, best_score = (br, shift), score
    return best, failures


def _walk(model: RobotModel, pieces: Pieces, b: int, max_step_deg):
    """(first sample index, poses, unwrapped joints before the shift) of each piece along branch b,
    followed again (for a failure's place: the branch is known to exist and fit its limits)."""
    br = _Branch(b, 0, keep_joints=False)
    for off, owner, poses, free in pieces:
        Qb, exb = ik(model, poses, limits=False, branches=[b])
        yield off, poses, br.feed(model, off, owner, poses, free, Qb[:, 0], exb[:, 0], max_step_deg)


def _fails(br: _Branch, model: RobotModel, q_start, min_margin_deg: float) -> bool:
    """Can the followed branch not serve the path (the checks of _failure, without placing them)?"""
    if br.missing is not None or br.outside is not None or br.jump is not None:
        return True
    _, margin, fits = br.unwrapped(model.joint_limits[:, 0], model.joint_limits[:, 1], q_start)
    return not fits or margin < min_margin_deg


def _failure(model, pieces: Pieces, br: _Branch, q_start, min_margin_deg: float, max_step_deg):
    """(sample index, reason, pose) of why a followed branch cannot serve the path (_fails): the
    checks and wording of pathsolve._branch_search and _branch_failure, in their order."""
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    if br.missing is not None:
        return br.missing[0], "the branch does not exist there", br.missing[1]
    if br.outside is not None:
        i, j, v, pose = br.outside
        return i, f"J{j + 1} = {v:.2f} deg is outside its limits {lo[j]:g}..{hi[j]:g}", pose
    shift, margin, fits = br.unwrapped(lo, hi, q_start)
    if br.jump is not None:
        i, q1, q0, pose = br.jump
        step = (q1 + shift) - (q0 + shift)
        j = int(np.abs(step).argmax())
        return i, f"J{j + 1} jumps {abs(step[j]):.1f} deg from the previous point", pose
    if not fits:
        # the first sample where the path, started at its first point's wrapped value, leaves the limits
        kmin = np.ceil((lo - (br.qmin + shift)) / 360.0 - 1e-12)
        j = int(np.flatnonzero(kmin > np.floor((hi - (br.qmax + shift)) / 360.0 + 1e-12))[0])
        turn = 360.0 * np.round((br.first[j] - (br.first[j] + shift[j])) / 360.0)
        for off, poses, q in _walk(model, pieces, br.b, max_step_deg):
            qj = (q[:, j] + shift[j]) + turn
            rows = np.flatnonzero((qj < lo[j] - 1e-9) | (qj > hi[j] + 1e-9))
            if rows.size:
                return off + int(rows[0]), f"J{j + 1} would leave its limits {lo[j]:g}..{hi[j]:g} deg", poses[rows[0]]
        return 0, f"J{j + 1} would leave its limits {lo[j]:g}..{hi[j]:g} deg", pieces.T[0]
    if margin < min_margin_deg:
        least, where = np.inf, (0, 0, pieces.T[0])
        for off, poses, q in _walk(model, pieces, br.b, max_step_deg):
            u = q + shift
            margins = np.minimum(u - lo, hi - u)
            k = int(np.argmin(margins))
            if margins.flat[k] < least:  # the first smallest, in sample then joint order (np.argmin's)
                least = margins.flat[k]
                i, j = divmod(k, 6)
                where = (off + i, j, poses[i])
        i, j, pose = where
        return (
            i,
            (
                f"J{j + 1} comes within {max(margin, 0):.2f} deg of its limits "
                f"{lo[j]:g}..{hi[j]:g} (at least {min_margin_deg:g} wanted)"
            ),
            pose,
        )
    return None
