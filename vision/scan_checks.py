"""What a scan cloud must be before and after a surface is fitted to it (vision.surface): one
height field z(x, y), and a fit that stays within the heights of its own points.

A closed object scanned all round (top and bottom), an undercut, or a cloud in the wrong unit
is not one surface: its points stand at two heights over the same (x, y). Around each point (a
seeded sample of at most MAX_CENTRES) its NEIGHBOURS nearest points in (x, y) are sorted by height:
on one surface the heights climb in steps of about one size (the slope times the spacing, and the
noise), while two surfaces leave one jump between them. A place whose largest jump exceeds
max(GAP_MM, GAP_RATIO x its other steps' mean), with points on both sides over the same ground (not a step: a wall
between a top and the plate leaves the two groups on either side of a line), stands at two heights.
A fitted spline can also swing far past its points
(a cloud too sparse or too uneven for the knots): inside the cells that hold points, it may not
leave the points' height range by more than max(OVERSHOOT_MM, OVERSHOOT_FRACTION x that range).
And the points must lie close to their fit: a robust spread (1.4826 x the median absolute residual)
above max(SPREAD_MM, SPREAD_FRACTION x their height range) is not a surface with some noise but
points that no one surface describes (a pillar's walls between its top and the plate, or noise
larger than the relief). mm throughout.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from robot.exceptions import InputError

#: A jump in height (mm) within one neighbourhood that no single surface makes: at least this much ...
GAP_MM = 1.0
#: ... and this many times the neighbourhood's other steps (the largest of 15 even steps is about 3 of them).
GAP_RATIO = 8.0
#: Points each side of a jump before a place counts as two heights (a few stray points are outliers).
GAP_SIDE_POINTS = 4
#: Places at two heights before the cloud is refused: this many, or this fraction of the places checked.
GAP_CELLS, GAP_FRACTION = 3, 0.02
#: The neighbourhood of a place: its nearest points in (x, y).
NEIGHBOURS = 16
#: Places checked at most (a seeded sample of the points beyond that).
MAX_CENTRES = 4000
#: How far (mm) a fit may leave its points' height range: this, or this fraction of the range.
OVERSHOOT_MM, OVERSHOOT_FRACTION = 1.0, 0.25
#: The widest robust spread (mm) of the points about their fit: this, or this fraction of their height range.
SPREAD_MM, SPREAD_FRACTION = 1.0, 0.10


def _cells(p: np.ndarray) -> tuple[np.ndarray, float]:
    """Each point's cell (N,) int and the cell size (mm): about three point spacings in x, y."""
    d, _ = cKDTree(p[:, :2]).query(p[:, :2], k=2)
    spacing = float(np.median(d[:, 1]))
    size = max(3.0 * spacing, 1e-6)
    ij = np.floor((p[:, :2] - p[:, :2].min(axis=0)) / size).astype(np.int64)
    return ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1], size


def check_height_field(points: np.ndarray, what: str = "scan") -> None:
    """InputError when the cloud (N,3) mm stands at two heights over the same place (module note),
    naming where and the two heights."""
    p = np.asarray(points, dtype=float)
    k = min(NEIGHBOURS, len(p))
    if k < 2 * GAP_SIDE_POINTS:
        return
    centres = p
    if len(p) > MAX_CENTRES:  # a seeded subsample: the same cloud is judged the same way every time
        centres = p[np.random.default_rng(0).choice(len(p), MAX_CENTRES, replace=False)]
    _, idx = cKDTree(p[:, :2]).query(centres[:, :2], k=k)
    z = p[idx, 2]
    order = np.argsort(z, axis=1)
    z = np.take_along_axis(z, order, axis=1)
    xy = p[np.take_along_axis(idx, order, axis=1), :2]  # (M,k,2) in the order of height
    gap = np.diff(z, axis=1)
    gap[:, : GAP_SIDE_POINTS - 1] = 0.0  # a jump with fewer than GAP_SIDE_POINTS points on a side
    if GAP_SIDE_POINTS > 1:
        gap[:, -(GAP_SIDE_POINTS - 1) :] = 0.0
    at = np.argmax(gap, axis=1)  # the largest jump: points 0..at below it, at+1.. above
    jump = gap[np.arange(len(z)), at]
    # one surface climbs in steps of about its mean step; two leave one jump far above the others
    others = (z[:, -1] - z[:, 0] - jump) / max(k - 2, 1)
    limit = np.maximum(GAP_MM, GAP_RATIO * others)
    low = np.arange(k)[None, :] <= at[:, None]
    # the same ground: the lower and upper points are not on two sides of a line (a step's wall)
    d = _mean(xy, ~low) - _mean(xy, low)
    proj = np.einsum("mkj,mj->mk", xy, d)
    lo_max, lo_min = np.where(low, proj, -np.inf).max(axis=1), np.where(low, proj, np.inf).min(axis=1)
    hi_max, hi_min = np.where(~low, proj, -np.inf).max(axis=1), np.where(~low, proj, np.inf).min(axis=1)
    overlap = ~((lo_max < hi_min) | (hi_max < lo_min))
    two = np.flatnonzero((jump > limit) & overlap)
    if len(two) < max(GAP_CELLS, GAP_FRACTION * len(centres)):
        return
    w = int(two[np.argmax(jump[two])])
    x, y = centres[w, :2]
    raise InputError(
        f"{what}: the points are not one surface z(x, y): near x={x:.1f}, y={y:.1f} mm they stand at two "
        f"heights, z {z[w, at[w]]:.1f} and {z[w, at[w] + 1]:.1f} mm ({len(two)} of {len(centres)} places checked "
        "like it): a closed or undercut object scanned all round, or a cloud in another unit; crop it to the "
        "surface to measure (or check --units)"
    )


def _mean(xy: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Mean (M,2) of the points xy (M,k,2) where mask (M,k)."""
    return (xy * mask[..., None]).sum(axis=1) / np.maximum(mask.sum(axis=1), 1)[:, None]


def check_fit_within_points(spline, points: np.ndarray, what: str = "scan surface") -> None:
    """InputError when the fitted spline (.ev(x, y)) leaves the points' height range, inside the cells
    that hold points, by more than the margin of the module note."""
    p = np.asarray(points, dtype=float)
    cell, size = _cells(p)
    _, first = np.unique(cell, return_index=True)
    lo = p[:, :2].min(axis=0)
    corner = lo + np.floor((p[first, :2] - lo) / size) * size  # each occupied cell's lower corner
    offsets = np.array([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]]) * size
    q = (corner[:, None, :] + offsets[None]).reshape(-1, 2)
    hi_xy = p[:, :2].max(axis=0)
    q = q[np.all((q >= lo) & (q <= hi_xy), axis=1)]
    if not len(q):
        return
    z = spline.ev(q[:, 0], q[:, 1])
    z0, z1 = float(p[:, 2].min()), float(p[:, 2].max())
    margin = max(OVERSHOOT_MM, OVERSHOOT_FRACTION * (z1 - z0))
    off = np.maximum(z - (z1 + margin), (z0 - margin) - z)
    k = int(np.argmax(off))
    if off[k] > 0:
        raise InputError(
            f"{what}: the fitted surface reaches z {z[k]:.1f} mm at x={q[k, 0]:.1f}, y={q[k, 1]:.1f} mm, beyond "
            f"its points' heights {z0:.1f}..{z1:.1f} mm by more than {margin:.3g} mm: the points are too sparse "
            "or uneven to carry one smooth surface (scan more densely, or crop the cloud)"
        )


def check_fit_spread(residuals: np.ndarray, z: np.ndarray, what: str = "scan surface") -> None:
    """InputError when the points (heights z, mm) lie too far about their fit (residuals, mm) to be one
    surface with noise (module note)."""
    r = np.asarray(residuals, dtype=float)
    if len(r) < 2:
        return
    spread = 1.4826 * float(np.median(np.abs(r - np.median(r))))
    lo, hi = np.percentile(np.asarray(z, dtype=float), [1, 99])
    limit = max(SPREAD_MM, SPREAD_FRACTION * float(hi - lo))
    if spread > limit:
        raise InputError(
            f"{what}: the points lie {spread:.3g} mm about their fitted surface (robust spread; limit {limit:.3g} mm): "
            "they are not one surface with some noise (a closed object's walls, or noise larger than the relief); "
            "crop the cloud to the surface to measure"
        )
