"""What a scan cloud must be before and after a surface is fitted to it (vision.surface): one
height field z(x, y), and a fit that stays within the heights of its own points.

A closed object scanned all round (top and bottom), an undercut, or a cloud in the wrong unit
is not one surface: its points stand at two heights over the same (x, y). The cloud is cut into
square cells about three point spacings wide; in a cell of one surface, sorted heights climb in
small steps (the slope times the spacing, and the noise), while two surfaces leave one jump
between them. A cell whose largest jump exceeds max(GAP_MM, GAP_SLOPE x cell diagonal), with
points on both sides over the same ground (not a step: a wall between a top and the plate leaves
the two groups on either side of a line), stands at two heights. A fitted spline can also swing far past its points
(a cloud too sparse or too uneven for the knots): inside the cells that hold points, it may not
leave the points' height range by more than max(OVERSHOOT_MM, OVERSHOOT_FRACTION x that range).
mm throughout.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from robot.exceptions import InputError

#: A jump in height (mm) within one cell that no single surface makes: at least this much ...
GAP_MM = 1.0
#: ... and more than this slope over the cell's diagonal (about 63 degrees).
GAP_SLOPE = 2.0
#: Points each side of a jump before a cell counts as two heights (one stray point is an outlier).
GAP_SIDE_POINTS = 2
#: Cells at two heights before the cloud is refused: this many, or this fraction of the cells.
GAP_CELLS, GAP_FRACTION = 3, 0.02
#: How far (mm) a fit may leave its points' height range: this, or this fraction of the range.
OVERSHOOT_MM, OVERSHOOT_FRACTION = 1.0, 0.25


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
    cell, size = _cells(p)
    order = np.lexsort((p[:, 2], cell))
    c, z = cell[order], p[order, 2]
    starts = np.flatnonzero(np.r_[True, c[1:] != c[:-1]])
    counts = np.diff(np.r_[starts, len(c)])
    rank = np.arange(len(c)) - np.repeat(starts, counts)  # each point's place within its cell
    gap = np.r_[np.diff(z), 0.0]
    gap[np.r_[starts[1:] - 1, len(c) - 1]] = 0.0  # no jump from one cell's top to the next cell
    below, above = rank + 1, np.repeat(counts, counts) - rank - 1
    limit = max(GAP_MM, GAP_SLOPE * size * np.sqrt(2.0))
    split = np.flatnonzero((gap > limit) & (below >= GAP_SIDE_POINTS) & (above >= GAP_SIDE_POINTS))
    xy = p[order, :2]
    two = [k for k in split.tolist() if _overlap(xy[starts_of(k, c, starts)], rank[k])]
    cells = np.unique(c[two])
    if len(cells) < max(GAP_CELLS, GAP_FRACTION * len(starts)):
        return
    k = max(two, key=lambda j: gap[j])
    x, y = xy[c == c[k]].mean(axis=0)
    raise InputError(
        f"{what}: the points are not one surface z(x, y): near x={x:.1f}, y={y:.1f} mm they stand at two "
        f"heights, z {z[k]:.1f} and {z[k + 1]:.1f} mm ({len(cells)} of {len(starts)} cells of {size:.3g} mm "
        "like it): a closed or undercut object scanned all round, or a cloud in another unit; crop it to "
        "the surface to measure (or check --units)"
    )


def starts_of(k: int, c: np.ndarray, starts: np.ndarray) -> slice:
    """The sorted points of the cell holding sorted point k."""
    i = int(np.searchsorted(starts, k, side="right")) - 1
    end = int(starts[i + 1]) if i + 1 < len(starts) else len(c)
    return slice(int(starts[i]), end)


def _overlap(xy: np.ndarray, rank: int) -> bool:
    """Do the points below a jump (xy[:rank+1]) and above it (xy[rank+1:]) share the same ground? A
    step (a wall between a top and the plate) leaves them on two sides of a line: along the line
    between their centres, every lower point lies before every upper one or after it."""
    low, high = xy[: rank + 1], xy[rank + 1 :]
    d = high.mean(axis=0) - low.mean(axis=0)
    if not np.linalg.norm(d) > 0:
        return True
    a, b = low @ d, high @ d
    return not (a.max() < b.min() or b.max() < a.min())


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
