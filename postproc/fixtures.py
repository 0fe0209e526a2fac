"""Fixtures and keep-outs against the job before any program is written: a planning failure (exit 3).

A fixture or keep-out zone that cuts the placed part, or that the tool's body runs into along the
work (each work move swept straight at the TCP's orientation), cannot be planned around by moving
the robot: the part or the fixture must move. The failure names the fixture and the layers it meets.
Robot frame, mm.
"""

from __future__ import annotations

import manifold3d
import numpy as np
import trimesh

from robot.cell import Cell
from robot.collision import CellCollisions
from robot.exceptions import PlanningError
from robot.poses import tool_frames
from slicing.toolpath import KIND_NAMES, TRAVEL, Toolpath

#: Work moves whose tool poses are swept at once (bounded memory on long paths).
SWEEP_MOVES = 100_000

#: A fixture's overlap with the part counts from this volume (mm^3): meshes that only touch do not.
MIN_OVERLAP_MM3 = 1.0


def _solid(mesh: trimesh.Trimesh):
    return manifold3d.Manifold(
        manifold3d.Mesh(np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32))
    )


def _layers(path: Toolpath, points: np.ndarray) -> str:
    """'layers 0..3' (or 'layer 2') of the given path point indices."""
    if not len(points):
        return "no layer"
    lo, hi = int(path.layer[points].min()), int(path.layer[points].max())
    return f"layer {lo}" if lo == hi else f"layers {lo}..{hi}"


def check_fixtures(
    path: Toolpath,
    pieces: list[tuple[trimesh.Trimesh, np.ndarray]],
    cell: Cell,
    collisions: CellCollisions,
    tools: dict[int, int],
    x_ref=(1.0, 0.0, 0.0),
) -> None:
    """PlanningError when a fixture or keep-out overlaps the placed part's pieces (robot frame, with
    their build directions) or lies in the way of the tool's body along the path's work moves.
    tools: the tool number (H) of each kind of work."""
    work = path.kind != TRAVEL
    problems = []
    for solid in (*cell.fixtures, *cell.keepouts):
        what = ("keep-out zone " if solid in cell.keepouts else "fixture ") + repr(solid.name)
        other = _solid(solid.geometry())
        for mesh, d in pieces:
            overlap = _solid(mesh) ^ other
            if overlap.is_empty() or overlap.volume() < MIN_OVERLAP_MM3:
                continue
            box = np.asarray(overlap.bounding_box()).reshape(2, 3)
            corners = trimesh.bounds.corners(box)
            span = corners @ np.asarray(d, dtype=float)
            height = np.einsum("ij,ij->i", path.points, path.axis)
            inside = np.flatnonzero(work & (height >= span.min() - 1e-6) & (height <= span.max() + 1e-6))
            problems.append(
                f"{what} overlaps the part ({overlap.volume():.0f} mm^3 between z {box[0, 2]:.1f} and "
                f"{box[1, 2]:.1f} mm, at {_layers(path, inside)}): move the fixture or the part"
            )
    if cell.fixtures or cell.keepouts:  # what the tool's body is swept against (never the table)
        problems += _in_the_way(path, collisions, tools, x_ref, work)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        error = PlanningError(problems[0] + more)
        error.problems = problems  # every one, for out.failed/problems.txt
        raise error


def _in_the_way(path: Toolpath, collisions: CellCollisions, tools: dict[int, int], x_ref, work) -> list[str]:
    """What the tool's body runs into along each kind of work move, swept SWEEP_MOVES moves at a time
    (their poses, not the whole path's)."""
    problems = []
    move = np.flatnonzero(work[1:]) + 1  # work moves i-1 -> i
    for kind in np.unique(path.kind[move]).tolist():
        if kind not in tools:
            continue
        mine = move[path.kind[move] == kind]
        hits: dict[str, np.ndarray] = {}
        for a in range(0, len(mine), SWEEP_MOVES):
            part = mine[a : a + SWEEP_MOVES]
            end = tool_frames(path.points[part], path.axis[part], x_ref)
            start = tool_frames(path.points[part - 1], path.axis[part], x_ref)  # the move at its own orientation
            for name, mask in collisions.tool_sweep(start, end, tools[kind]).items():  # in the order they are met
                hits.setdefault(name, np.zeros(len(mine), dtype=bool))[a : a + len(part)] = mask
        for name, mask in hits.items():
            points = mine[mask]
            problems.append(
                f"the tool's body runs into {name!r} along the {KIND_NAMES[kind]} moves of {_layers(path, points)} "
                f"(path points {int(points.min())}..{int(points.max())}): move the fixture or the part"
            )
    return problems
