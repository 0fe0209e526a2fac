"""Closing the loop layer by layer: the top of the part as scanned after layer K, and the layers
that follow re-planned so that the part returns to its nominal shape (beyond Papers III-IV).

All in the robot's base frame, mm. A height map is a grid of cells over the part's footprint;
`inside` marks the cells over the part. The error e = z_scan - z_plan says where the top is low
(e < 0) or high. Each bead covers the cells nearest its centreline (bead_cells), so a bead's
command comes from the error under its own footprint: deposit moves are cut into pieces no
longer than a cell, and each piece of the next layers gets the height

    t = clip(h - e / M + loss, min_ratio h, max_ratio h)

the error taken out over the next M layers (converge_layers), `loss` what the last layer laid
below its command (measured by two scans). A piece's height is commanded by its speed at the
segment's constant flow (bead height ~ 1 / speed) and its material by the path's width (width
x layer height is the material per mm, so width x t / h), and the nozzle rides on the
predicted top. Where the top stands higher than the window can take out over the remaining
layers, the plan face mills it first at the lowest height the scan found.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from robot.exceptions import InputError
from slicing.toolpath import DEPOSIT, Toolpath
from vision.adapt_settings import AdaptSettings


@dataclass(frozen=True)
class HeightGrid:
    """Cells over a footprint: edges (nx+1,), (ny+1,) mm and inside (nx, ny) (cell centre over the part)."""

    x_edges: np.ndarray
    y_edges: np.ndarray
    inside: np.ndarray

    @property
    def cell_mm(self) -> float:
        return float(self.x_edges[1] - self.x_edges[0])

    def inside_centres(self) -> np.ndarray:
        """(C,2) mm: the centres of the inside cells, in row-major order."""
        cx = 0.5 * (self.x_edges[1:] + self.x_edges[:-1])
        cy = 0.5 * (self.y_edges[1:] + self.y_edges[:-1])
        X, Y = np.meshgrid(cx, cy, indexing="ij")
        return np.column_stack([X[self.inside], Y[self.inside]])


def along(a: np.ndarray, b: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (M,2) along segments a -> b (K,2) at most `step` mm apart, both ends included, and
    the segment (M,) each lies on."""
    n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / step).astype(int)) + 1
    owner = np.repeat(np.arange(len(a)), n)
    t = (np.arange(len(owner)) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n - 1, n)
    return a[owner] + t[:, None] * (b - a)[owner], owner


def footprint_grid(layer_points: np.ndarray, cell_mm: float, radius_mm: float) -> HeightGrid:
    """A grid of cell_mm cells over a layer's deposit points (N,3) in path order; a cell is inside
    when its centre lies within radius_mm (half a track) of the layer's centreline."""
    xy = np.asarray(layer_points, dtype=float)[:, :2]
    lo, hi = xy.min(axis=0) - radius_mm, xy.max(axis=0) + radius_mm
    nx, ny = (max(1, int(np.ceil((hi[k] - lo[k]) / cell_mm))) for k in range(2))
    grid = HeightGrid(lo[0] + np.arange(nx + 1) * cell_mm, lo[1] + np.arange(ny + 1) * cell_mm, np.ones((nx, ny), bool))
    line = along(xy[:-1], xy[1:], cell_mm / 2.0)[0] if len(xy) > 1 else xy
    d, _ = cKDTree(line).query(grid.inside_centres())
    return HeightGrid(grid.x_edges, grid.y_edges, (d <= radius_mm).reshape(nx, ny))


def layer_moves(path: Toolpath, layer: int) -> np.ndarray:
    """Indices of the deposit moves (the point each ends at) inside layer `layer`."""
    same = np.concatenate([[False], path.layer[1:] == path.layer[:-1]])
    return np.flatnonzero((path.layer == layer) & (path.kind == DEPOSIT) & same)


def bead_cells(grid: HeightGrid, path: Toolpath, moves: np.ndarray) -> np.ndarray:
    """For each inside cell (C,): the position in `moves` of the bead that covers it, the move
    whose centreline is nearest (every bead fills the strip around its own track)."""
    if len(moves) == 0:
        raise InputError("adapt: the layer has no deposit moves")
    pts, owner = along(path.points[moves - 1, :2], path.points[moves, :2], grid.cell_mm / 2.0)
    _, j = cKDTree(pts).query(grid.inside_centres())
    return owner[j]


def top_height_map(cloud: np.ndarray, grid: HeightGrid) -> tuple[np.ndarray, float]:
    """Median z (nx, ny) of the cloud's points (N,3) in each cell (a scan's noise averages out
    where the maximum would ride on it); inside cells without a point are filled from the
    nearest that has one, outside cells are NaN. Also the fraction of inside cells the scan covers."""
    p = np.asarray(cloud, dtype=float)
    nx, ny = grid.inside.shape
    ix = np.searchsorted(grid.x_edges, p[:, 0]) - 1
    iy = np.searchsorted(grid.y_edges, p[:, 1]) - 1
    ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    cell = ix[ok] * ny + iy[ok]
    z = p[ok, 2]
    order = np.lexsort((z, cell))  # by cell, then height: the median is the middle of each run
    cell, z = cell[order], z[order]
    out = np.full(nx * ny, np.nan)
    if len(cell):
        first = np.flatnonzero(np.concatenate([[True], cell[1:] != cell[:-1]]))
        count = np.diff(np.append(first, len(cell)))
        out[cell[first]] = 0.5 * (z[first + (count - 1) // 2] + z[first + count // 2])
    out = out.reshape(nx, ny)
    seen = np.isfinite(out) & grid.inside
    coverage = float(seen.sum() / max(grid.inside.sum(), 1))
    missing = grid.inside & ~seen
    if seen.any() and missing.any():
        si, sj = np.nonzero(seen)
        mi, mj = np.nonzero(missing)
        _, k = cKDTree(np.column_stack([si, sj])).query(np.column_stack([mi, mj]))
        out[mi, mj] = out[si[k], sj[k]]
    return np.where(grid.inside, out, np.nan), coverage


def cut_moves(path: Toolpath, layers: np.ndarray, step: float) -> Toolpath:
    """The path of `layers` with every deposit move cut into pieces no longer than `step` mm."""
    keep = np.flatnonzero(np.isin(path.layer, layers))
    if not len(keep):
        raise InputError("adapt: the path has none of the layers to re-plan")
    prev = np.maximum(keep - 1, 0)
    seg = path.points[keep] - path.points[prev]
    cut = (path.kind[keep] == DEPOSIT) & (keep > 0) & (path.layer[prev] == path.layer[keep])
    n = np.where(cut, np.maximum(1, np.ceil(np.linalg.norm(seg, axis=1) / step)), 1).astype(int)
    src = np.repeat(keep, n)
    nth = np.arange(len(src)) - np.repeat(np.cumsum(n) - n, n) + 1  # 1..n along its move
    pts = path.points[np.repeat(prev, n)] + (nth / np.repeat(n, n))[:, None] * np.repeat(seg, n, axis=0)
    out = Toolpath(
        pts,
        path.axis[src],
        path.kind[src],
        path.layer[src],
        path.speed[src],
        path.frame,
        dict(path.meta),
        path.width[src],
    )
    return out


@dataclass(frozen=True)
class AdaptPlan:
    """The re-planned layers: the path (pieces with their speed, width and height), the commanded
    height per nominal (N,) of each of its points (1 off the deposit moves), the commanded height
    (nx, ny) mm the first re-planned layer lays on each cell, the predicted top error (nx, ny)
    after each re-planned layer (L, nx, ny), the face-milling height (None: no milling), and the
    error the plan starts from (nx, ny) after any milling."""

    path: Toolpath
    ratio: np.ndarray
    first_height: np.ndarray
    predicted_error: np.ndarray
    face_z: float | None
    start_error: np.ndarray


def plan_layers(
    path: Toolpath,
    grid: HeightGrid,
    error: np.ndarray,
    z_scan: np.ndarray,
    loss: np.ndarray,
    layers: np.ndarray,
    layer_height: float,
    settings: AdaptSettings,
) -> AdaptPlan:
    """Re-plan `layers` of the robot-frame path from the top error (nx, ny) mm after the last built
    layer, the scanned top z_scan (nx, ny) and the per-layer loss (nx, ny) mm (0 without)."""
    h = float(layer_height)
    inside = grid.inside
    e = np.nan_to_num(error[inside])
    lost = np.clip(np.nan_to_num(loss[inside]), -0.5 * h, 0.5 * h)  # a scan gone wrong must not swing the plan
    face_z = None
    # the most the window can take out of a high top over the remaining layers
    if np.any(e > len(layers) * (h * (1.0 - settings.min_ratio) + lost) + 1e-9):
        face_z = float(np.nanmin(z_scan[inside]))
        e = e - (np.nan_to_num(z_scan[inside], nan=face_z) - face_z)  # milled flat at face_z
    start = np.full(inside.shape, np.nan)
    start[inside] = e
    cut = cut_moves(path, layers, grid.cell_mm)
    ratio = np.ones(len(cut.points))
    rise = np.zeros(len(cut.points))
    placed = np.zeros(len(cut.points), dtype=bool)
    predicted = np.full((len(layers), *inside.shape), np.nan)
    first_height = np.full(inside.shape, np.nan)
    m = min(settings.converge_layers, len(layers))
    for j, layer in enumerate(layers):  # one vectorised pass per remaining layer
        moves = layer_moves(cut, int(layer))
        own = bead_cells(grid, cut, moves)
        cells = np.bincount(own, minlength=len(moves))
        e_bead = np.bincount(own, e, len(moves)) / np.maximum(cells, 1)
        lost_bead = np.bincount(own, lost, len(moves)) / np.maximum(cells, 1)
        want = (h - e_bead / (m - j) if j < m else h) + lost_bead
        t = np.where(cells > 0, np.clip(want, settings.min_ratio * h, settings.max_ratio * h), h)
        e = e + t[own] - lost - h
        ratio[moves] = t / h
        # the nozzle rides on the predicted top after this layer, its bead's cells' mean error
        rise[moves] = np.bincount(own, e, len(moves)) / np.maximum(cells, 1)
        placed[moves] = True
        predicted[j][inside] = e
        if j == 0:
            first_height[inside] = t[own]
    work = cut.kind == DEPOSIT
    # a move's material is its width x the layer height; where the path gives no width, the nominal spacing's
    width = np.where(np.isnan(cut.width), float(cut.meta.get("spacing_mm", np.nan)), cut.width)
    # a point between beads (a lift, a chain's first point) rises with the next bead
    idx = np.where(placed, np.arange(len(placed)), len(placed))
    nxt = np.minimum.accumulate(idx[::-1])[::-1]
    rise = np.where(placed, rise, np.where(nxt < len(placed), rise[np.minimum(nxt, len(placed) - 1)], 0.0))
    pts = cut.points.copy()
    pts[:, 2] += rise
    adapted = Toolpath(
        pts,
        cut.axis,
        cut.kind,
        cut.layer,
        np.where(work, cut.speed / ratio, cut.speed),
        cut.frame,
        dict(cut.meta, adapted=True),
        np.where(work, width * ratio, cut.width),
    )
    return AdaptPlan(adapted, ratio, first_height, predicted, face_z, start)
