"""Trajectory accuracy evaluation and maps (Paper I §6-7), batched over placements.

E = sum_i w_i * dtheta_i (Paper I eq 37 of §6): dtheta_i is joint i's total travel along
the path (deg) and w_i its weight. Lower is better. Two metrics (METRICS):

- "physical" (the default): w_i is the sensitivity of Table 5.1 per degree (mm of TCP error
  per degree of joint error, robot.error_model.joint_sensitivity), and every move counts;
- "paper": w_i is Table 5.1's sensitivity rank (6, 5, 4, 2, 3, 1 for the SC300F-02; the paper
  calls w_i the "effect weight"), and only the work moves inside a layer count (Paper I §7
  sums "every line segment of the zigzag": the tracks and the links between them, not the
  moves between layers or travel). This is the form that reproduces Table 7.1's magnitudes
  (docs/fidelity.md).

Every evaluation solves each candidate placement in one IK branch for the whole path (as
robot.kinematics.solve_path does, vectorised over candidates): a candidate is feasible when
some branch reaches every point inside the joint limits without a joint jumping more than
max_step_deg between neighbouring points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot.choices import METRICS
from robot.error_model import joint_sensitivity
from robot.exceptions import InputError, PlanningError
from robot.kinematics import ik, inside_limits, unwrap_in_limits
from robot.model import RobotModel
from robot.poses import pose_matrix, tool_frames

#: The accuracy metrics (see the module doc).
#: Default limit on the pose evaluations of one placement search (job.toml [limits]).
MAX_EVALUATIONS = 200_000_000

#: Paper I §7 joint-error groups for the track-width check (deg).
PAPER_ERROR_GROUPS = (
    (0.011, -0.26, 0.05, -0.01, -0.04, -0.01),
    (0.023, 0.05, -0.29, 0.38, -0.03, 0.01),
    (-0.013, 0.17, -0.09, 0.15, 0.04, 0.01),
)


def sensitivity_weights(model: RobotModel) -> np.ndarray:
    """Default accuracy weights (6,) in mm per degree: Table 5.1's averages over the unified error."""
    return model.derived("evaluate.weights", lambda m: (lambda s: s.average / s.error_deg)(joint_sensitivity(m)))


def accuracy_weights(model: RobotModel, metric: str = "physical") -> np.ndarray:
    """The weights w (6,) of a metric: mm per degree ("physical") or the sensitivity ranks ("paper")."""
    _check_metric(metric)
    if metric == "paper":
        return joint_sensitivity(model).rank.astype(float)
    return sensitivity_weights(model)


def counted_moves(work: np.ndarray, layer: np.ndarray, metric: str = "physical") -> np.ndarray:
    """Which moves (P-1,) of a path with work flags (P,) (False on travel) and layer ids (P,)
    the metric counts: every move ("physical"), the work moves inside a layer ("paper")."""
    _check_metric(metric)
    work = np.asarray(work, dtype=bool)
    if metric == "physical":
        return np.ones(max(len(work) - 1, 0), dtype=bool)
    layer = np.asarray(layer)
    return work[1:] & (layer[1:] == layer[:-1])


def _check_metric(metric: str) -> None:
    if metric not in METRICS:
        raise InputError(f"accuracy metric {metric!r}: expected one of {', '.join(METRICS)}")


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


def accuracy_value(q: np.ndarray, weights: np.ndarray, moves: np.ndarray | None = None) -> np.ndarray:
    """E = sum_i w_i * (total |dtheta_i| along the path) for joint paths q (..., P, 6) deg; with
    moves (P-1,) only the moves it flags count (or, as fractions, that share of each move)."""
    dq = np.abs(np.diff(q, axis=-2))
    if moves is not None:
        dq = dq * np.asarray(moves, dtype=float)[:, None]
    return (dq.sum(axis=-2) * weights).sum(axis=-1)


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
    moves: np.ndarray | None = None,
):
    """Accuracy E (C,) and the batch solution of a part-frame path (points, axis (P,3)) placed by T (C,4,4).

    E is NaN where the placement is infeasible; moves (P-1,): the moves counted (accuracy_value).
    """
    w = sensitivity_weights(model) if weights is None else np.asarray(weights, dtype=float)
    local = tool_frames(points, axis, x_ref)  # (P,4,4) in the part frame
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    # the tool's x reference turns with the part, so the spin about the tool axis follows it
    world = np.einsum("cij,pjk->cpik", T, local)
    sol = solve_batch(model, world, max_step_deg)
    E = np.where(sol.feasible, accuracy_value(np.nan_to_num(sol.q), w, moves), np.nan)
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


def paper_cube_centres() -> np.ndarray:
    """The 45 cube centres (45,3) mm in Paper I Table 7.1's (and Paper II Table 7.1's) numbering:
    y fastest, then x, then z, each from its high end (position 1 = (400, -1300, 1300)).

    The papers quote a cube by its corner at (x+100, y+100, z+100): the best cube of Paper I,
    "[100, -1600, 1000]", is No. 39, centre (0, -1700, 900); Paper II's "[500, 1200, 1000]"
    (minus sign lost) is No. 31, centre (400, -1300, 900)."""
    c = cube_centres()
    xs, ys, zs = (np.unique(c[:, k])[::-1] for k in range(3))
    zz, xx, yy = np.meshgrid(zs, xs, ys, indexing="ij")
    return np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])


@dataclass(frozen=True)
class StudyPath:
    """A part-frame path for the studies: points and tool axes (P,3) mm, work (P,) False where the
    move into the point is travel, layer (P,) layer ids, tracks (K,2) point indices of each
    track's ends (as slicing.raster.raster_tracks gives them)."""

    points: np.ndarray
    axis: np.ndarray
    work: np.ndarray
    layer: np.ndarray
    tracks: np.ndarray


def paper_path(
    size_mm: float = 10.0,
    height_mm: float = 1.0,
    layer_height_mm: float = 0.1,
    track_width_mm: float = 2.0,
    overlap: float = 0.3,
    angles_deg=(0.0, 90.0),
) -> StudyPath:
    """The papers' zigzag as they state it: a size x size x height mm path (Paper I §7's default
    10 x 10 x 1 mm; Paper II's 100 x 100 x 30 and 800 x 800 x 500 mm), so tracks size mm long, on
    floor(size / spacing) lines spacing = track_width * (1 - overlap) apart (Paper I: 7 lines
    1.4 mm apart, 10 layers x 6 gaps = the paper's "60 track width segments"), layers of
    layer_height at the angles in turn, centred on the origin.

    Each layer is a boustrophedon entered at the corner nearest the previous layer's end;
    consecutive layers are joined by a straight move (a work move between layers)."""
    spacing = track_width_mm * (1.0 - overlap)
    tracks = int(np.floor(size_mm / spacing + 1e-9))
    layers = int(round(height_mm / layer_height_mm))
    if tracks < 1 or layers < 1:
        raise InputError(f"paper path: {size_mm:g} x {height_mm:g} mm holds no track of spacing {spacing:g} mm")
    offsets = (np.arange(tracks) - (tracks - 1) / 2.0) * spacing
    half = size_mm / 2.0
    out, prev = [], None
    for i in range(layers):  # one small array a layer: the entry corner depends on the previous layer
        a = np.radians(angles_deg[i % len(angles_deg)])
        u, v = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        best = None
        for order in (offsets, offsets[::-1]):
            for sense in (1.0, -1.0):
                s = sense * np.where(np.arange(tracks) % 2 == 0, 1.0, -1.0)
                ends = np.stack([-s * half, s * half], axis=1).reshape(-1)  # (2*tracks,) along u
                xy = ends[:, None] * u + np.repeat(order, 2)[:, None] * v
                d = 0.0 if prev is None else float(np.linalg.norm(xy[0] - prev))
                if best is None or d < best[0] - 1e-9:
                    best = (d, xy)
        xy = best[1]
        out.append(np.column_stack([xy, np.full(len(xy), (i + 1) * layer_height_mm)]))
        prev = xy[-1]
    pts = np.concatenate(out)
    n = len(pts)
    return StudyPath(
        pts,
        np.tile([0.0, 0.0, 1.0], (n, 1)),
        np.ones(n, dtype=bool),
        np.repeat(np.arange(layers), 2 * tracks),
        np.arange(n).reshape(-1, 2),
    )


def zigzag_accuracy_study(
    model: RobotModel,
    centres: np.ndarray | None = None,
    metric: str = "physical",
    path: StudyPath | None = None,
    angles=ZIGZAG_ANGLES,
    executor=None,
) -> np.ndarray:
    """Paper I Table 7.1: E (len(centres), len(angles)) of `path` (default paper_path()) at each
    cube centre (mm; default the 45 cubes in the table's numbering, paper_cube_centres()) turned
    about z by each angle (deg), in `metric` (see the module doc).

    With an executor (see evaluate_placements_chunked) the candidates are evaluated in chunks on it."""
    path = paper_path() if path is None else path
    c = paper_cube_centres() if centres is None else np.asarray(centres, dtype=float).reshape(-1, 3)
    T = candidate_transforms(c, angles)
    w = accuracy_weights(model, metric)
    moves = counted_moves(path.work, path.layer, metric)
    if executor is not None:
        E, _, _ = evaluate_placements_chunked(
            model, path.points, path.axis, T, executor=executor, weights=w, moves=moves
        )
    else:
        E, _ = evaluate_placements(model, path.points, path.axis, T, w, moves=moves)
    return E.reshape(len(c), len(angles))


def best_cell(E: np.ndarray, rtol: float = 1e-9) -> tuple[int, int]:
    """(row, column) of the lowest finite value of E (positions, angles); values within rtol of it
    tie and the first in row-major order wins (a 180 deg turn runs the same tracks backwards and
    gives the same value up to rounding)."""
    v = np.where(np.isfinite(E), E, np.inf)
    lo = v.min()
    if not np.isfinite(lo):
        raise PlanningError("accuracy study: no position and angle reaches the whole path")
    k = int(np.flatnonzero(v.ravel() <= lo * (1.0 + rtol))[0])
    return divmod(k, E.shape[1])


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


def _evaluate_chunk(args):
    model, points, axis, T, weights, x_ref, moves = args
    E, sol = evaluate_placements(model, points, axis, T, weights, x_ref, moves=moves)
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
    moves=None,
):
    """evaluate_placements over independent chunks of candidates, on `executor` (anything with a
    concurrent.futures-style map: a ProcessPoolExecutor made with the "spawn" start method, as
    this module's callers hold thread pools, or a Dask client wrapper); serial without one.
    Returns (E, margin, feasible), each (C,), in candidate order."""
    T = np.asarray(T, dtype=float).reshape(-1, 4, 4)
    w = sensitivity_weights(model) if weights is None else np.asarray(weights, dtype=float)
    parts = np.array_split(np.arange(len(T)), max(1, min(chunks, len(T))))
    jobs = [(model, points, axis, T[p], w, x_ref, moves) for p in parts]
    results = list(executor.map(_evaluate_chunk, jobs)) if executor is not None else [_evaluate_chunk(j) for j in jobs]
    return tuple(np.concatenate([r[k] for r in results]) for k in range(3))
