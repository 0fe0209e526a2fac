"""Travel moves lifted clear of the part as built and the cell's fixtures (robot base frame, mm).

The slicer lifts each chain's start and end by its clearance along the tool axis, and the move
between two lifts is a straight line. Between islands of one layer that line stays above what
stands, but between subparts, operations or islands of uneven height it can cut through the part
as built, a fixture or a keep-out zone. Each travel move that crosses over (not a lift off or a
descent onto the work along the tool's axis, not straight up or down) is therefore checked against
what stands when it is made: the work points before it (each sits on material; a cutter's way back
out of its cut ends in the air) and the tops of the fixtures and keep-outs, within the tool's reach
of its corridor in plan. Where the straight move would pass less than `clearance` above them
(counting how far the tool reaches below its TCP, or for a tool pointing down how its body widens
above the tip), it becomes: up to a safe height, across at that height (the tool turning there),
down onto where it was going.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from robot.cell import Cell, Tool
from robot.collision import solid_box
from robot.exceptions import InputError
from robot.poses import tool_frames
from slicing.toolpath import MACHINE, TRAVEL, Toolpath

#: The plan grid (mm) the height of the part as built is kept on, at most (finer for a slim tool).
HEIGHT_CELL_MM = 25.0


def _reach(tool: Tool) -> float:
    """The tool body's largest distance (mm) from its own axis (the half-width of its corridor)."""
    axes = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    return max(s.support(d) for s in tool.body for d in axes)


def tool_profile(tool: Tool):
    """rise(rho): how far (mm) above its TCP, along its axis, the tool's body first reaches rho mm from its
    axis (inf: never); for a tool pointing straight down that is how much lower than the TCP material at
    plan distance rho may stand. Solids along the tool's axis are exact (cylinders, cones); any other
    solid counts at its full reach from where it starts."""
    tip = float(tool.tcp[2, 3])
    rows = []  # (s at the tip-side end, its radius, s at the other end, its radius)
    for s in tool.body:
        along = np.allclose(s.T[:3, :3], np.eye(3)) and np.allclose(s.T[:2, 3], 0.0) and s.shape in ("cylinder", "cone")
        if along and np.allclose(tool.tcp[:3, 2], [0.0, 0.0, 1.0]) and np.allclose(tool.tcp[:2, 3], 0.0):
            r0, r1 = s.radii
            z0 = float(s.T[2, 3])
            rows.append((tip - z0 - s.length, r1, tip - z0, r0))
        else:
            low = tip - s.support(np.array([0.0, 0.0, 1.0]))
            reach = max(s.support(d) for d in np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]]))
            rows.append((low, reach, low, reach))
    table = np.array(rows, dtype=float)

    def rise(rho: np.ndarray) -> np.ndarray:
        rho = np.asarray(rho, dtype=float)[..., None]
        sa, ra, sb, rb = table.T
        wide = np.maximum(ra, rb)
        grow = np.where(np.abs(rb - ra) > 1e-12, (rho - ra) / np.where(np.abs(rb - ra) > 1e-12, rb - ra, 1.0), 0.0)
        s = np.where(rho <= ra, sa, sa + np.clip(grow, 0.0, 1.0) * (sb - sa))
        return np.where(rho <= wide, s, np.inf).min(axis=-1)

    return rise


def _below_tcp(tool: Tool, tcp_poses: np.ndarray) -> np.ndarray:
    """How far (mm) the tool's body reaches below its TCP (N,) at TCP poses (N,4,4) (robot frame)."""
    flange = tcp_poses @ np.linalg.inv(tool.tcp)
    down = -flange[:, 2, :3]  # the world's -z in each flange frame (the third row of R)
    unique, inverse = np.unique(np.round(down, 9), axis=0, return_inverse=True)
    lowest = np.array([max(s.support(d) for s in tool.body) for d in unique])
    return lowest[inverse.ravel()] - down @ tool.tcp[:3, 3]


def lift_travels(path: Toolpath, cell: Cell, tools: dict[int, Tool], clearance: float, x_ref=(1.0, 0.0, 0.0)):
    """The robot-frame path with every travel between two work segments lifted, where it must be, to
    `clearance` mm above the part as built and the cell's fixtures and keep-outs (see the module doc).
    tools: the cell tool of each kind of work (the travel before a segment carries that segment's
    tool). A path that starts on a part already built (path.meta "built_height_mm", robohm adapt) has
    that much standing everywhere from the start. Returns (path, number of travels lifted)."""
    if path.frame != "base":
        raise InputError("lift_travels: the path must be in the robot's frame (frame 'base')")
    if not (np.isfinite(clearance) and clearance >= 0):
        raise InputError(f"[process] travel_clearance_mm = {clearance!r}: expected a number of mm >= 0")
    n = len(path)
    kind = path.kind
    work = kind != TRAVEL
    if n < 3 or not work.any():
        return path, 0
    p, z = path.points, path.points[:, 2]
    # what stands: every work point sits on material, but a cutter's way back out of its cut ends in the air
    nxt = np.append(kind[1:], TRAVEL)
    material = work & ~((kind == MACHINE) & (nxt != MACHINE))
    # the moves into travel points between two work segments that cross over: not a lift off or a
    # descent onto the work along the tool's axis, not straight up or down
    at = np.flatnonzero(work)
    i = np.flatnonzero(~work[1:]) + 1
    i = i[(i > at[0]) & (i < at[-1])]
    d = p[i] - p[i - 1]
    size = np.maximum(np.linalg.norm(d, axis=1), 1.0)
    along = (np.linalg.norm(np.cross(d, path.axis[i]), axis=1) <= 1e-6 * size) | (
        np.linalg.norm(np.cross(d, path.axis[i - 1]), axis=1) <= 1e-6 * size
    )
    i = i[~along & (np.linalg.norm(d[:, :2], axis=1) > 1e-6)]
    if not len(i):
        return path, 0
    next_kind = kind[at[np.searchsorted(at, i)]]  # the travel carries the tool of the work it leads to
    poses = tool_frames(p, path.axis, x_ref)
    below, reach = np.zeros(len(i)), np.zeros(len(i))
    rises = {}
    for k in np.unique(next_kind).tolist():
        if k in tools:
            rows = next_kind == k
            t = tools[k]
            below[rows] = np.maximum(_below_tcp(t, poses[i[rows] - 1]), _below_tcp(t, poses[i[rows]]))
            reach[rows] = _reach(t)
            rises[k] = tool_profile(t)
    # pointing straight down at both ends: the tool's profile says how low material may stand beside it
    vertical = (path.axis[i - 1, 2] > 1.0 - 1e-9) & (path.axis[i, 2] > 1.0 - 1e-9) & np.isin(next_kind, list(rises))
    fixtures = [solid_box(s) for s in (*cell.fixtures, *cell.keepouts)]
    low = np.minimum(z[i - 1], z[i])
    # quick test: all that is built stands below the highest material point so far
    standing = float(path.meta.get("built_height_mm", -np.inf))
    top = np.maximum(np.maximum.accumulate(np.where(material, z, -np.inf)), standing)
    check = np.flatnonzero(low < top[i - 1] + clearance + below)
    if fixtures:
        check = np.union1d(check, np.flatnonzero(_near_fixtures(p, i - 1, i, reach, below, clearance, fixtures)))
    if not len(check):
        return path, 0
    m = i[check]
    need = _corridor_needs(
        p,
        material,
        m,
        m - 1,
        m,
        reach[check],
        below[check],
        vertical[check],
        [rises.get(k) for k in next_kind[check].tolist()],
        clearance,
        fixtures,
    )
    need = np.maximum(need, standing + clearance + below[check])
    fail = np.isfinite(need) & (low[check] < need - 1e-9)
    if not fail.any():
        return path, 0
    m, need = m[fail], need[fail]
    up = np.maximum(need, np.maximum(z[m - 1], z[m]))
    return _insert(path, m - 1, m, up), int(len(m))


def _near_fixtures(points, a, b, reach, below, clearance: float, fixtures) -> np.ndarray:
    """(R,) travels whose corridor (the box of its two lifts, widened by the tool's reach) reaches over
    a fixture's or keep-out's footprint without clearing its top."""
    lo = np.minimum(points[a], points[b]) - reach[:, None]
    hi = np.maximum(points[a], points[b]) + reach[:, None]
    near = np.zeros(len(a), dtype=bool)
    for box in fixtures:
        over = np.all((lo[:, :2] <= box[1, :2]) & (hi[:, :2] >= box[0, :2]), axis=1)
        near |= over & (np.minimum(points[a, 2], points[b, 2]) < box[1, 2] + clearance + below)
    return near


def _corridor_needs(points, work, start, a, b, reach, below, vertical, rises, clearance: float, fixtures) -> np.ndarray:
    """For moves from point a to point b (R,): the lowest height (mm) the TCP may pass at over what stands
    near the straight move, -inf where nothing does: the material points (work) before `start` (each on
    the material it laid) and the fixtures' and keep-outs' tops, within the tool's reach in plan, plus
    the clearance; a tool pointing down (vertical) may pass lower beside them by its profile (rise).

    The part as built is a plan grid of heights, filled with the work points in path order up to each
    travel; a cell counts from the nearest its square comes to the line."""
    cell = float(np.clip(reach.min(initial=HEIGHT_CELL_MM) / 4.0, 1.0, HEIGHT_CELL_MM))
    pts = points[:, :2]
    pad = reach.max(initial=0.0) + cell
    origin = pts.min(axis=0) - pad
    size = np.ceil((pts.max(axis=0) + pad - origin) / cell).astype(int) + 1
    grid = np.full(size, -np.inf)
    ij = np.floor((pts - origin) / cell).astype(int)
    done = 0
    out = np.full(len(a), -np.inf)
    for r in np.argsort(start, kind="stable").tolist():
        upto = int(start[r])
        if upto > done:
            w = np.flatnonzero(work[done:upto]) + done
            np.maximum.at(grid, (ij[w, 0], ij[w, 1]), points[w, 2])
            done = upto
        p, q = pts[a[r]], pts[b[r]]

        def need(height: np.ndarray, rho: np.ndarray) -> np.ndarray:
            if vertical[r]:
                return height + clearance - rises[r](rho)
            return np.where(rho <= reach[r], height + clearance + below[r], -np.inf)

        k = int(np.ceil(reach[r] / cell)) + 1
        lo = np.maximum(np.floor((np.minimum(p, q) - origin) / cell).astype(int) - k, 0)
        hi = np.minimum(np.floor((np.maximum(p, q) - origin) / cell).astype(int) + k, size - 1)
        sub = grid[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1]
        filled = np.isfinite(sub)
        if filled.any():
            ii, jj = np.nonzero(filled)
            centres = origin + (np.column_stack([ii + lo[0], jj + lo[1]]) + 0.5) * cell
            rho = np.maximum(_distance_to_segment(centres, p, q) - cell / np.sqrt(2.0), 0.0)
            out[r] = max(out[r], float(need(sub[ii, jj], rho).max()))
        for box in fixtures:
            centre, half = 0.5 * (box[0, :2] + box[1, :2]), 0.5 * (box[1, :2] - box[0, :2])
            line = p + np.linspace(0.0, 1.0, 64)[:, None] * (q - p)
            rho = np.linalg.norm(np.maximum(np.abs(line - centre) - half, 0.0), axis=1).min()
            out[r] = max(out[r], float(need(np.array([box[1, 2]]), np.array([rho]))[0]))
    return out


def _distance_to_segment(c: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distances (M,) of points c (M,2) from the segment p-q."""
    d = q - p
    t = np.clip(((c - p) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
    return np.linalg.norm(c - (p + t[:, None] * d), axis=1)


def _insert(path: Toolpath, a: np.ndarray, b: np.ndarray, up: np.ndarray) -> Toolpath:
    """The path with the travel points between each a and b replaced by two: above point a and above point
    b, at height up (mm; one that would repeat a or b is left out). The first keeps a's tool axis, the
    second takes b's: the tool turns up there."""
    drop = np.concatenate([np.arange(x + 1, y) for x, y in zip(a.tolist(), b.tolist())] + [np.zeros(0, int)])
    if len(drop):
        keep = np.ones(len(path), dtype=bool)
        keep[drop] = False
        shift = np.cumsum(~keep)
        a, b = a - shift[a], b - shift[b]
        path = replace(
            path,
            points=path.points[keep],
            axis=path.axis[keep],
            kind=path.kind[keep],
            layer=path.layer[keep],
            speed=path.speed[keep],
            width=path.width[keep],
        )
    p = path.points
    rows, where, axis_from = [], [], []
    for k in range(len(b)):
        if up[k] > p[a[k], 2] + 1e-6:
            rows.append([p[a[k], 0], p[a[k], 1], up[k]])
            where.append(b[k])
            axis_from.append(a[k])
        if up[k] > p[b[k], 2] + 1e-6:
            rows.append([p[b[k], 0], p[b[k], 1], up[k]])
            where.append(b[k])
            axis_from.append(b[k])
    where, axis_from = np.asarray(where, dtype=int), np.asarray(axis_from, dtype=int)
    meta = dict(path.meta)
    meta["lifted_travels"] = int(meta.get("lifted_travels", 0)) + len(b)
    return replace(
        path,
        points=np.insert(p, where, np.asarray(rows, dtype=float).reshape(-1, 3), axis=0),
        axis=np.insert(path.axis, where, path.axis[axis_from], axis=0),
        kind=np.insert(path.kind, where, TRAVEL),
        layer=np.insert(path.layer, where, path.layer[where]),
        speed=np.insert(path.speed, where, path.speed[where]),
        width=np.insert(path.width, where, 0.0),
        meta=meta,
    )
