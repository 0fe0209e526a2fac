"""A simulated build for the closed loop's tests and demo (mm, base frame): a deposition model that
lays each layer of a robot-frame path with a known, position-dependent height error, face
milling, and a synthetic scanner of the top.

The deposition model goes through the machine's quantities, not the planner's intent: each
deposit segment runs at one flow (its material, width x layer height x length, over its
duration, as the screw's G-code delivers it), so a move at speed v lays flow / v mm^3 per mm.
The process is calibrated on the nominal plan: the material per mm the nominal path lays at a
point makes a bead of the nominal layer height, and the bead height scales with the material
per mm. Each bead fills the cells nearest its centreline (vision.adapt.bead_cells); the model
then takes bias(x, y) mm off every layer (a process that deposits low on one side).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from slicing.toolpath import DEPOSIT, MACHINE, Toolpath
from vision.adapt import HeightGrid, bead_cells, layer_moves


def material_per_mm(path: Toolpath, layer_height: float) -> np.ndarray:
    """The material (N,) mm^3 per mm of path each deposit move lays (its segment's flow over its
    speed); NaN elsewhere."""
    spacing = float(path.meta.get("spacing_mm", np.nanmedian(path.width)))
    d = np.concatenate([[0.0], np.linalg.norm(np.diff(path.points, axis=0), axis=1)])
    width = np.where(np.isnan(path.width), spacing, path.width)
    out = np.full(len(path.points), np.nan)
    for kind, a, b in path.segments():  # one flow per segment, as the extruder's G-code runs it
        a = max(a, 1)
        if kind != DEPOSIT or a >= b:
            continue
        duration = float((d[a:b] / path.speed[a:b]).sum())
        if duration > 0:
            out[a:b] = float((width[a:b] * layer_height * d[a:b]).sum()) / duration / path.speed[a:b]
    return out


def nominal_material(nominal: Toolpath, layer: int, layer_height: float) -> float:
    """The calibration: the mean material per mm (mm^3/mm) the nominal plan lays in `layer`."""
    return float(np.nanmean(material_per_mm(nominal, layer_height)[layer_moves(nominal, layer)]))


def deposit_layer(
    z: np.ndarray,
    grid: HeightGrid,
    path: Toolpath,
    layer: int,
    layer_height: float,
    bias: Callable[[np.ndarray, np.ndarray], np.ndarray],
    reference: float,
) -> np.ndarray:
    """The top heights (nx, ny) after the path's layer `layer` is laid on z (nx, ny). reference:
    the material per mm (mm^3/mm) the nominal plan lays in this layer (nominal_material)."""
    mpm = material_per_mm(path, layer_height)
    moves = layer_moves(path, layer)
    moves = moves[np.isfinite(mpm[moves])]
    out = z.copy()
    if len(moves) == 0:
        return out
    bead = layer_height * mpm[moves] / reference
    own = bead_cells(grid, path, moves)
    c = grid.inside_centres()
    out[grid.inside] = out[grid.inside] + bead[own] - bias(c[:, 0], c[:, 1])
    return out


def mill(z: np.ndarray, grid: HeightGrid, path: Toolpath, radius_mm: float) -> np.ndarray:
    """The top heights (nx, ny) after the path's machining moves: every inside cell within radius_mm
    of a cutting point is cut down to that point's height."""
    cut = path.kind == MACHINE
    if not cut.any():
        return z
    pts = path.points[cut]
    dist, k = cKDTree(pts[:, :2]).query(grid.inside_centres())
    out = z.copy()
    out[grid.inside] = np.where(dist <= radius_mm, np.minimum(z[grid.inside], pts[k, 2]), z[grid.inside])
    return out


def scan_top(z: np.ndarray, grid: HeightGrid, per_cell: int, noise_mm: float, rng: np.random.Generator) -> np.ndarray:
    """A synthetic scan (M,3) of the top: per_cell points uniformly in every inside cell at its
    height plus N(0, noise_mm) noise (seeded by rng)."""
    i, j = np.nonzero(grid.inside)
    n = len(i) * per_cell
    step = grid.cell_mm
    x = np.repeat(grid.x_edges[i], per_cell) + rng.uniform(0.0, step, n)
    y = np.repeat(grid.y_edges[j], per_cell) + rng.uniform(0.0, step, n)
    return np.column_stack([x, y, np.repeat(z[i, j], per_cell) + rng.normal(0.0, noise_mm, n)])
