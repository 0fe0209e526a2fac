"""Track spacing under joint errors (Paper I §7, Fig 7.7): the spacing of neighbouring tracks of a layer
when the robot, commanded with its nominal model, carries joint offsets; to first order, and by Monte
Carlo over random offsets. Lengths in mm, angles in degrees.
"""

from __future__ import annotations

import numpy as np

from robot.kinematics import jacobian, tcp_positions
from robot.model import RobotModel
from robot.pathsolve import solve_path
from robot.poses import tool_frames


def track_widths(
    model: RobotModel, T_base_part: np.ndarray, joint_error_deg, path, tracks, x_ref=(1.0, 0.0, 0.0)
) -> np.ndarray:
    """Actual spacing (mm) between neighbouring tracks of a layer when the robot, commanded with
    the nominal model, has joint offsets joint_error_deg: (6,) constant or (P,6) per point
    (Paper I §7, Fig 7.7). path: part-frame points and axis (P,3) (a slicing Toolpath);
    tracks: ((K,2) point indices of each track's ends, (K,) its layer), in path order, as
    slicing.raster.raster_tracks gives them. The spacing is the distance between neighbouring
    tracks' midpoints, across the track direction."""
    ends, pairs, world, q = _solved_tracks(model, T_base_part, path, tracks, x_ref)
    actual = tcp_positions(model, q + np.asarray(joint_error_deg, dtype=float))
    return np.linalg.norm(_across(actual, ends, pairs), axis=1)


def _solved_tracks(model: RobotModel, T_base_part, path, tracks, x_ref):
    """(track ends (K,2), neighbouring track pairs (G,2), the placed tool frames (P,4,4), joints (P,6))."""
    ends, track_layer = (np.asarray(t) for t in tracks)
    pairs = _neighbour_tracks(
        np.asarray(path.points, dtype=float), np.asarray(path.axis, dtype=float), ends, track_layer
    )
    world = np.asarray(T_base_part) @ tool_frames(path.points, path.axis, x_ref)
    return ends, pairs, world, solve_path(model, world).q


def _across(positions: np.ndarray, ends: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(G,3) mm: from each pair's first track midline to the second's, across the first's direction."""
    a, b = ends[:, 0], ends[:, 1]
    mid = 0.5 * (positions[a] + positions[b])
    u = positions[b] - positions[a]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    first, second = pairs.T
    gap = mid[second] - mid[first]
    return gap - np.sum(gap * u[first], axis=1, keepdims=True) * u[first]


def spacing_change_first_order(
    model: RobotModel, T_base_part: np.ndarray, joint_error_deg, path, tracks, x_ref=(1.0, 0.0, 0.0), step_mm=1.0
) -> np.ndarray:
    """The first-order change (mm) of the spacing between neighbouring tracks under a constant
    joint offset dq (6,) deg, in track_widths' gap order: ds = s * n . (de/dn).

    e(x) = J_v(q(x)) dq is the TCP error field of the offset (the linearisation of Paper I eq
    37's error model), n the unit normal from one track to the next and s their nominal
    spacing; de/dn = (dJ_v/dq . dq/dn) dq with dq/dn = J^-1 [n, 0] (a move along n at fixed
    orientation), by a central difference of step_mm along n. A constant offset moves a small
    patch almost rigidly, so ds is of order s * |e| / reach."""
    ends, pairs, world, q = _solved_tracks(model, T_base_part, path, tracks, x_ref)
    across = _across(world[:, :3, 3], ends, pairs)
    a, b = ends[:, 0], ends[:, 1]
    first, second = pairs.T
    s = np.linalg.norm(across, axis=1)
    n = across / s[:, None]
    # the gap's configuration: the mean of its four track ends (joint paths are smooth over a few mm)
    qg = 0.25 * (q[a[first]] + q[b[first]] + q[a[second]] + q[b[second]])
    twist = np.zeros((len(qg), 6))
    twist[:, :3] = n
    dqdn = np.degrees(np.linalg.solve(jacobian(model, qg, frame="world"), twist[..., None])[..., 0])  # deg/mm
    dq = np.radians(np.asarray(joint_error_deg, dtype=float))
    e_plus = jacobian(model, qg + step_mm * dqdn, frame="world")[:, :3] @ dq
    e_minus = jacobian(model, qg - step_mm * dqdn, frame="world")[:, :3] @ dq
    de_dn = (e_plus - e_minus) / (2.0 * step_mm)
    return s * np.sum(n * de_dn, axis=1)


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
