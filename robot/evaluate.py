"""Trajectory accuracy evaluation and maps (Paper I §6-7), batched over placements.

E = sum_i w_i * dtheta_i (Paper I eq 37 of §6): dtheta_i is joint i's total travel along
the path (deg) and w_i its weight, by default the sensitivity of Table 5.1 per degree
(mm of TCP error per degree of joint error, robot.error_model.joint_sensitivity). Lower is better.

Every evaluation solves each candidate placement in one IK branch for the whole path (as
robot.kinematics.solve_path does, vectorised over candidates): a candidate is feasible when
some branch reaches every point inside the joint limits without a joint jumping more than
max_step_deg between neighbouring points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot.error_model import joint_sensitivity
from robot.kinematics import fk, ik, inside_limits, solve_path, unwrap_in_limits
from robot.model import RobotModel
from robot.poses import pose_matrix, tool_frames

#: Paper I §7 joint-error groups for the track-width check (deg).
PAPER_ERROR_GROUPS = (
    (0.011, -0.26, 0.05, -0.01, -0.04, -0.01),
    (0.023, 0.05, -0.29, 0.38, -0.03, 0.01),
    (-0.013, 0.17, -0.09, 0.15, 0.04, 0.01),
)


def sensitivity_weights(model: RobotModel) -> np.ndarray:
    """Default accuracy weights (6,) in mm per degree: Table 5.1's averages over the unified error."""
    return model.derived("evaluate.weights", lambda m: (lambda s: s.average / s.error_deg)(joint_sensitivity(m)))


@dataclass(frozen=True)
class BatchSolution:
    """One branch per candidate: q (C,P,6) deg (NaN rows where infeasible), feasible (C,),
    branch (C,), margin (C,) the smallest joint-limit margin over the path (deg)."""

    q: np.ndarray
    feasible: np.ndarray
    branch: np.ndarray
    margin: np.ndarray


def solve_batch(
    model: RobotModel, poses: np.ndarray, max_step_deg: float | None = 45.0, max_poses: int = 262144
) -> BatchSolution:
    """Joint paths for C candidate placements of one path at once: poses (C,P,4,4).

    Per candidate the branch with the most joint-limit margin among those that serve the
    whole path (see the module doc). Works in chunks of about max_poses poses.
    """
    poses = np.asarray(poses, dtype=float)
    C, P = poses.shape[:2]
    step = max(1, max_poses // max(P, 1))
    parts = [_solve_chunk(model, poses[a : a + step], max_step_deg) for a in range(0, C, step)]
    return BatchSolution(*(np.concatenate([p[k] for p in parts]) for k in range(4)))


def _solve_chunk(model: RobotModel, poses: np.ndarray, max_step_deg):
    C, P = poses.shape[:2]
    lo, hi = model.joint_limits[:, 0], model.joint_limits[:, 1]
    Q, exists = ik(model, poses.reshape(-1, 4, 4), limits=False)
    Q = Q.reshape(C, P, 8, 6)
    # a branch that does not exist, or has no 360-degree equivalent inside the limits, at some point is out (exact)
    usable = (exists.reshape(C, P, 8) & inside_limits(model, Q)).all(axis=1)
    best_q = np.full((C, P, 6), np.nan)
    best_margin = np.full(C, -np.inf)
    best_b = np.full(C, -1)
    for b in range(8):
        ok = usable[:, b]
        if not ok.any():
            continue
        u = unwrap_in_limits(np.where(ok[:, None, None], Q[:, :, b], 0.0), lo, hi, max_step_deg if P > 1 else None)
        ok &= u.fits & (u.first_jump < 0)
        better = ok & (u.margin > best_margin + 1e-12)
        best_margin = np.where(better, u.margin, best_margin)
        best_b = np.where(better, b, best_b)
        best_q = np.where(better[:, None, None], u.q, best_q)
    feasible = best_b >= 0
    return best_q, feasible, best_b, np.where(feasible, best_margin, np.nan)


def accuracy_value(q: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """E = sum_i w_i * (total |dtheta_i| along the path) for joint paths q (..., P, 6) deg."""
    return (np.abs(np.diff(q, axis=-2)).sum(axis=-2) * weights).sum(axis=-1)


def candidate_transforms(positions: np.ndarray, angles_deg) -> np.ndarray:
    """Transforms (len(positions) * len(angles), 4, 4): translate to each position (mm), turn
    about z by each angle (deg); position-major order."""
    pos = np.asarray(positions, dtype=float).reshape(-1, 3)
    ang = np.asarray(angles_deg, dtype=float).reshape(-1)
    v = np.zeros((len(pos), len(ang), 6))
    v[:, :, :3] = pos[:, None, :]
    v[:, :, 3] = ang[None, :]
    return pose_matrix(v.reshape(-1, 6))


def evaluate_placements(
    model: RobotModel,
    points: np.ndarray,
    axis: np.ndarray,
    T: np.ndarray,
    weights: np.ndarray | None = None,
    x_ref=(1.0, 0.0, 0.0),
    max_step_deg: float | None = 45.0,
):
    """Accuracy E (C,) and the batch solution of a part-frame path (points, axis (P,3)) placed by T (C,4,4).

    E is NaN where the placement is infeasible.
    """
    w = sensitivity_weights(model) if weights is None else np.asarray(weights, dtype=float)
    local = tool_frames(points, axis, x_ref)  # (P,4,4) in the part frame
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    # the tool's x reference turns with the part, so the spin about the tool axis follows it
    world = np.einsum("cij,pjk->cpik", T, local)
    sol = solve_batch(model, world, max_step_deg)
    E = np.where(sol.feasible, accuracy_value(np.nan_to_num(sol.q), w), np.nan)
    return E, sol


def straight_line(length_mm: float = 50.0, spacing_mm: float = 1.0, angle_deg: float = 0.0):
    """The 50 mm test line of Paper I §6 in the part frame: points (P,3) from the origin,
    angle_deg measured from +y counterclockwise (0 = along +y), tool axis up (P,3)."""
    n = int(round(length_mm / spacing_mm)) + 1
    t = np.linspace(0.0, length_mm, n)
    a = np.radians(angle_deg)
    pts = np.column_stack([-np.sin(a) * t, np.cos(a) * t, np.zeros(n)])
    return pts, np.tile([0.0, 0.0, 1.0], (n, 1))


def cube_centres(x=(-500.0, 500.0), y=(-1800.0, -1200.0), z=(800.0, 1400.0), counts=(5, 3, 3)) -> np.ndarray:
    """Centres (n,3) of the Paper I §7 / Paper II §7 test cubes: x fastest, then y, then z."""

    def centres(r, n):
        edges = np.linspace(r[0], r[1], n + 1)
        return 0.5 * (edges[1:] + edges[:-1])

    zz, yy, xx = np.meshgrid(centres(z, counts[2]), centres(y, counts[1]), centres(x, counts[0]), indexing="ij")
    return np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])


ZIGZAG_ANGLES = tuple(float(a) for a in range(0, 360, 30))


def zigzag_accuracy_study(
    model: RobotModel,
    points: np.ndarray,
    axis: np.ndarray,
    angles=ZIGZAG_ANGLES,
    centres: np.ndarray | None = None,
    executor=None,
) -> np.ndarray:
    """Paper I Table 7.1: E of a part-frame path (points, axis (P,3); the paper's 10x10x1 mm
    zigzag) at the 45 cube centres x 12 angles, (45, 12).

    With an executor (see evaluate_placements_chunked) the candidates are evaluated in chunks on it."""
    c = cube_centres() if centres is None else centres
    T = candidate_transforms(c, angles)
    if executor is not None:
        E, _, _ = evaluate_placements_chunked(model, points, axis, T, executor=executor)
    else:
        E, _ = evaluate_placements(model, points, axis, T)
    return E.reshape(len(c), len(angles))


def patch_centres(z_levels, x, y, patch_mm: float) -> np.ndarray:
    """Centres (n,3) mm of square patch_mm patches tiling x (lo, hi) by y (lo, hi) at each height: x fastest."""
    xs = np.arange(x[0] + patch_mm / 2, x[1], patch_mm)
    ys = np.arange(y[0] + patch_mm / 2, y[1], patch_mm)
    zz, yy, xx = np.meshgrid(np.asarray(z_levels, float), ys, xs, indexing="ij")
    return np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])


def line_map(
    model: RobotModel,
    z_levels=(800.0, 1200.0, 1600.0, 2000.0),
    x=(-700.0, 700.0),
    y=(-2000.0, -1200.0),
    patch_mm: float = 50.0,
    length_mm: float = 50.0,
):
    """Paper I Fig 6.2: E of a 50 mm line along +y centred in each patch; returns (centres (n,3), E (n,))."""
    centres = patch_centres(z_levels, x, y, patch_mm)
    pts, axis = straight_line(length_mm)
    pts = pts - [0.0, length_mm / 2.0, 0.0]
    E, _ = evaluate_placements(model, pts, axis, candidate_transforms(centres, [0.0]))
    return centres, E


def direction_fan(model: RobotModel, start=(200.0, -1500.0, 1200.0), angles=ZIGZAG_ANGLES, length_mm: float = 50.0):
    """Paper I Fig 6.6: E of a 50 mm line from `start` towards each direction (angle from +x, ccw)."""
    E = []
    for a in angles:  # twelve small batches
        pts, axis = straight_line(length_mm, angle_deg=a - 90.0)
        e, _ = evaluate_placements(model, pts, axis, candidate_transforms(np.asarray(start)[None], [0.0]))
        E.append(e[0])
    return np.asarray(E)


def fan_map(
    model: RobotModel,
    z_levels=(800.0, 1200.0, 1600.0, 2000.0),
    x=(-600.0, 600.0),
    y=(-1800.0, -1200.0),
    patch_mm: float = 120.0,
    angles=ZIGZAG_ANGLES,
    length_mm: float = 50.0,
):
    """Paper I Fig 6.7: the direction fan at the centre of every 120 mm patch.

    Returns (centres (n,3), E (n, len(angles))); the best direction of a patch is its argmin."""
    centres = patch_centres(z_levels, x, y, patch_mm)
    E = np.empty((len(centres), len(angles)))
    for k, a in enumerate(angles):  # one batch per direction, over all patches
        pts, axis = straight_line(length_mm, angle_deg=a - 90.0)
        E[:, k], _ = evaluate_placements(model, pts, axis, candidate_transforms(centres, [0.0]))
    return centres, E


def track_widths(
    model: RobotModel, T_base_part: np.ndarray, joint_error_deg, path, tracks, x_ref=(1.0, 0.0, 0.0)
) -> np.ndarray:
    """Actual spacing (mm) between neighbouring tracks of a layer when the robot, commanded with
    the nominal model, has joint offsets joint_error_deg: (6,) constant or (P,6) per point
    (Paper I §7, Fig 7.7). path: part-frame points and axis (P,3) (a slicing Toolpath);
    tracks: ((K,2) point indices of each track's ends, (K,) its layer), in path order, as
    slicing.raster.raster_tracks gives them. The spacing is the distance between neighbouring
    tracks' midpoints, across the track direction."""
    ends, track_layer = (np.asarray(t) for t in tracks)
    pairs = _neighbour_tracks(
        np.asarray(path.points, dtype=float), np.asarray(path.axis, dtype=float), ends, track_layer
    )
    world = np.asarray(T_base_part) @ tool_frames(path.points, path.axis, x_ref)
    q = solve_path(model, world).q
    actual = fk(model, q + np.asarray(joint_error_deg, dtype=float))[:, :3, 3]
    a, b = ends[:, 0], ends[:, 1]
    mid = 0.5 * (actual[a] + actual[b])
    u = actual[b] - actual[a]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    first, second = pairs.T
    gap = mid[second] - mid[first]
    across = gap - np.sum(gap * u[first], axis=1, keepdims=True) * u[first]
    return np.linalg.norm(across, axis=1)


def _neighbour_tracks(points: np.ndarray, axis: np.ndarray, ends: np.ndarray, layer: np.ndarray) -> np.ndarray:
    """(G,2) indices into ends of tracks on neighbouring raster lines of the same layer, in the
    order of the lines across the layer (tracks on one line, split by a hole, are not neighbours)."""
    if len(ends) < 2:
        return np.empty((0, 2), dtype=int)
    p, q = points[ends[:, 0]], points[ends[:, 1]]
    u = (q - p) / np.linalg.norm(q - p, axis=1, keepdims=True)
    first_of_layer = np.unique(layer, return_index=True)[1][np.searchsorted(np.unique(layer), layer)]
    u *= np.sign(np.sum(u * u[first_of_layer], axis=1, keepdims=True))  # zigzag tracks alternate: one sense per layer
    across = np.sum(0.5 * (p + q) * np.cross(axis[ends[:, 0]], u), axis=1)
    order = np.lexsort((across, layer))
    i, j = order[:-1], order[1:]
    keep = (layer[i] == layer[j]) & (np.abs(across[j] - across[i]) > 1e-6)
    return np.column_stack([i[keep], j[keep]])


def track_width_monte_carlo(
    model: RobotModel,
    T_base_part: np.ndarray,
    sigma_deg,
    path,
    tracks,
    runs: int = 100,
    seed: int = 0,
    nominal: float = 1.4,
    tolerance: float = 0.1,
) -> np.ndarray:
    """Fraction (runs,) of track spacings within nominal*(1 +- tolerance) mm when every point of
    `path` gets its own joint errors drawn from N(0, sigma_deg (6,) deg) (seeded); see track_widths."""
    rng = np.random.default_rng(seed)
    sig = np.asarray(sigma_deg, dtype=float)
    out = np.empty(runs)
    for r in range(runs):  # each run is one vectorised FK over the whole path
        w = track_widths(model, T_base_part, rng.normal(0.0, 1.0, (len(path.points), 6)) * sig, path, tracks)
        out[r] = np.mean(np.abs(w - nominal) <= tolerance * nominal)
    return out


def _evaluate_chunk(args):
    model, points, axis, T, weights, x_ref = args
    E, sol = evaluate_placements(model, points, axis, T, weights, x_ref)
    return E, sol.margin, sol.feasible


def evaluate_placements_chunked(
    model: RobotModel,
    points: np.ndarray,
    axis: np.ndarray,
    T: np.ndarray,
    executor=None,
    chunks: int = 8,
    weights=None,
    x_ref=(1.0, 0.0, 0.0),
):
    """evaluate_placements over independent chunks of candidates, on `executor` (anything with a
    concurrent.futures-style map: a ProcessPoolExecutor made with the "spawn" start method, as
    this module's callers hold thread pools, or a Dask client wrapper); serial without one.
    Returns (E, margin, feasible), each (C,), in candidate order."""
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    w = sensitivity_weights(model) if weights is None else np.asarray(weights, dtype=float)
    parts = np.array_split(np.arange(len(T)), max(1, min(chunks, len(T))))
    jobs = [(model, points, axis, T[p], w, x_ref) for p in parts]
    results = list(executor.map(_evaluate_chunk, jobs)) if executor is not None else [_evaluate_chunk(j) for j in jobs]
    return tuple(np.concatenate([r[k] for r in results]) for k in range(3))
