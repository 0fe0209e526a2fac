"""From a scan of a deposited part and its target shape to raster machining passes (Paper IV Fig 6.1-6.2).

The excess is the scan's height map minus the target's, on a regular grid; passes go down in
steps of the depth of cut to the target plus the stock to leave, each a zigzag of lines along
x with the step-over, cutting only where material stands above the pass level.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import binned_statistic_2d

from robot.exceptions import InputError
from slicing.toolpath import MACHINE, TRAVEL, Toolpath


def height_map(points: np.ndarray, x_edges: np.ndarray, y_edges: np.ndarray) -> np.ndarray:
    """Highest scanned z per grid cell (nx, ny) mm; NaN where the scan has no point."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    stat = binned_statistic_2d(p[:, 0], p[:, 1], p[:, 2], statistic="max", bins=[x_edges, y_edges])
    return stat.statistic


def machining_passes(
    scan_height: np.ndarray,
    target_height: np.ndarray,
    x_centres: np.ndarray,
    y_centres: np.ndarray,
    step_over: float,
    depth_of_cut: float,
    stock: float = 0.0,
    clearance: float = 5.0,
    feed: float = 20.0,
    rapid: float = 100.0,
) -> Toolpath:
    """Raster passes (kind MACHINE, base frame) removing scan_height - target_height - stock.

    Both maps are (nx, ny) on the grid centres; NaN scan cells count as no material.
    """
    if not (step_over > 0 and depth_of_cut > 0 and stock >= 0):
        raise InputError("machining: step_over and depth_of_cut must be positive and stock >= 0 (mm)")
    scan = np.nan_to_num(np.asarray(scan_height, float), nan=-np.inf)
    goal = np.asarray(target_height, float) + stock
    excess = scan - goal
    if not np.any(excess > 1e-9):
        raise InputError("machining: no material stands above the target plus stock")
    top = float(np.max(scan[np.isfinite(scan)]))
    floor = float(np.min(goal[excess > 0]))
    levels = np.arange(top - depth_of_cut, floor - 1e-9, -depth_of_cut)
    levels = np.append(levels, floor) if (len(levels) == 0 or levels[-1] > floor + 1e-9) else levels
    ys = np.arange(y_centres[0], y_centres[-1] + 1e-9, step_over)
    iy = np.clip(np.searchsorted(y_centres, ys), 0, len(y_centres) - 1)
    pts, kinds = [], []
    safe = top + clearance
    for level in levels:
        # cut where material stands above this level and the target is below it
        cut = (scan[:, iy] > level + 1e-9) & (goal[:, iy] <= level + 1e-9)  # (nx, lines)
        z_cut = np.maximum(level, goal[:, iy])
        for k in range(len(ys)):  # one raster line a row
            run = cut[:, k]
            if not run.any():
                continue
            edges = np.flatnonzero(np.diff(np.concatenate([[0], run.astype(int), [0]])))
            for a, b in zip(edges[0::2], edges[1::2]):
                xs = x_centres[a:b] if k % 2 == 0 else x_centres[a:b][::-1]
                zs = z_cut[a:b, k] if k % 2 == 0 else z_cut[a:b, k][::-1]
                seg = np.column_stack([xs, np.full(len(xs), ys[k]), zs])
                pts.append(np.vstack([[seg[0, 0], seg[0, 1], safe], seg, [seg[-1, 0], seg[-1, 1], safe]]))
                # over the run, the plunge into the stock, the run and the way back up: cuts (the spindle runs)
                kinds.append(np.concatenate([[TRAVEL, MACHINE], np.full(len(seg) - 1, MACHINE), [MACHINE]]))
    p = np.vstack(pts)
    kind = np.concatenate(kinds).astype(np.int8)
    speed = np.where(kind == TRAVEL, rapid, feed)
    return Toolpath(
        p,
        np.tile([0.0, 0.0, 1.0], (len(p), 1)),
        kind,
        np.zeros(len(p), int),
        speed,
        frame="base",
        meta={"levels_mm": levels.tolist(), "step_over_mm": step_over, "stock_mm": stock},
    )
