"""The cell as one scene in the robot base frame (mm): table, fixtures, keep-outs, the placed part,
the robot's links and tool along the path, the toolpath by kind and the measured surface.

The same scene feeds the interactive viewer (pipeline.report.viewer), the report's picture of the
part in the cell (cell_figure) and out/cell.glb (cell_glb, for other viewers).
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field, replace

import numpy as np
import trimesh
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from trimesh.path.entities import Line

from pipeline.report.plotting import plt, save_figure
from robot.cell import Cell, Tool
from robot.collision import axis_frames
from robot.kinematics import dh_frames, fk
from robot.model import RobotModel
from slicing.toolpath import DEPOSIT, INK, KIND_NAMES, MACHINE, TRAVEL, Toolpath
from vision.open3d_lazy import o3d

#: Colour of each move kind (the viewer, the picture and the legend agree).
KIND_COLOURS = {DEPOSIT: "#1f77b4", INK: "#222222", MACHINE: "#d62728", TRAVEL: "#ff9f1c"}
#: Colours of the robot's links, its joint housings, its base and its tool's body.
ROBOT_COLOUR, HOUSING_COLOUR, BASE_COLOUR, TOOL_COLOUR = "#f2a900", "#c77f00", "#4a4a4a", "#5a6b7b"
#: Radius (mm) a link is drawn with when the robot file gives it none (a link that is not collision-checked).
THIN_LINK_MM = 40.0
#: Sides of the cylinders the links and the tool body are drawn with.
_SIDES = 16
#: A failure picture's colours: what the reason blames (the robot's link or tool), what it meets; and how
#: far (mm) its zoom reaches around the TCP.
ALARM_COLOUR, MET_COLOUR, PROBLEM_ZOOM_MM = "#d62728", "#f4a0a0", 300.0
#: At most this many path points in a drawn toolpath (whole layers are left out beyond it, evenly).
MAX_DRAWN_POINTS = 150_000
#: Path points the report's picture of the cell draws at most (it is 1200 x 560 pixels).
MAX_FIGURE_POINTS = 30_000
#: A part with more triangles than this is simplified for the view (the viewer page stays light).
MAX_PART_FACES = 60_000
#: How far the work zone (the view the viewer opens on) reaches beyond the part and its path, as a share
#: of their size.
FRAME_PAD = 0.15
#: At most this many robot poses along the path (the viewer's timeline shows the nearest before each point).
MAX_POSES = 360


@dataclass(frozen=True)
class SceneMesh:
    """A triangle mesh of the scene: name, vertices (N,3) mm, faces (M,3), colour (#rrggbb), opacity."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    colour: str
    opacity: float = 1.0


@dataclass(frozen=True)
class CellScene:
    """Everything drawn: the fixed meshes, the robot as rigid bodies (arm) on its DH frames at K poses
    along the path, the path points drawn (robot frame) with their kinds and layers, the surface grid."""

    title: str
    meshes: list[SceneMesh]
    robot_faces: np.ndarray
    robot_poses: np.ndarray  # (1, N, 3) mm: the links and the tool body at the first pose
    robot_colours: np.ndarray  # (F,) #rrggbb of each robot face: the links', then the tool's
    pose_index: np.ndarray  # (K,) the path point of each pose
    tcp: np.ndarray  # (K, 3) mm: the TCP at each pose
    arm: ArmBodies
    frames: np.ndarray  # (K, 7, 4, 4): the DH frames at each pose (the arm's bodies ride on them)
    path: Toolpath | None
    drawn: np.ndarray  # indices of the path points drawn (whole layers)
    surface: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # X, Y, Z grids mm
    notes: list[str] = field(default_factory=list)


def _cylinders(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed cylinders from p to q (M,3) of radii r (M,): vertices (M*(2S+2),3), faces."""
    t = 2 * np.pi * np.arange(_SIDES) / _SIDES
    ring = np.column_stack([np.cos(t), np.sin(t)])
    T = axis_frames(p, q)
    length = np.linalg.norm(q - p, axis=1)
    # template: bottom ring, top ring, bottom centre, top centre (unit radius, z -1/2 .. 1/2)
    local = np.zeros((2 * _SIDES + 2, 3))
    local[:_SIDES, :2] = local[_SIDES : 2 * _SIDES, :2] = ring
    local[:_SIDES, 2], local[_SIDES : 2 * _SIDES, 2] = -0.5, 0.5
    local[2 * _SIDES, 2], local[2 * _SIDES + 1, 2] = -0.5, 0.5
    scaled = local[None] * np.stack([r, r, np.maximum(length, 1e-6)], axis=1)[:, None, :]
    verts = np.einsum("mij,mkj->mki", T[:, :3, :3], scaled) + T[:, None, :3, 3]
    k = np.arange(_SIDES)
    k1 = (k + 1) % _SIDES
    b, c = 2 * _SIDES, 2 * _SIDES + 1
    faces = np.concatenate(
        [
            np.column_stack([k, k1, k + _SIDES]),
            np.column_stack([k1, k1 + _SIDES, k + _SIDES]),
            np.column_stack([np.full(_SIDES, b), k1, k]),
            np.column_stack([np.full(_SIDES, c), k + _SIDES, k1 + _SIDES]),
        ]
    )
    offsets = (np.arange(len(p)) * len(local))[:, None, None]
    return verts.reshape(-1, 3), (faces[None] + offsets).reshape(-1, 3)


@dataclass(frozen=True)
class ArmBodies:
    """The robot drawn as rigid bodies: each vertex (V,3) in the DH frame it rides on (frame (V,): 0 the
    base .. 6 the flange, which carries the tool), one set of faces (F,3), a colour a face, the first
    face and the first vertex of the tool's body (the links', housings' and base's come first)."""

    frame: np.ndarray
    local: np.ndarray
    faces: np.ndarray
    colours: np.ndarray
    tool_from: int
    tool_vertex_from: int

    def posed(self, frames: np.ndarray) -> np.ndarray:
        """The vertices (K,V,3) mm at DH frames (K,7,4,4) (robot.kinematics.dh_frames)."""
        T = frames[:, self.frame]  # (K,V,4,4)
        return np.einsum("kvij,vj->kvi", T[..., :3, :3], self.local) + T[..., :3, 3]


def arm_bodies(robot: RobotModel, tool: Tool | None) -> ArmBodies:
    """The links as solids along the DH chain, each in its own frame: link i runs d_i along joint i's
    axis, then a_i along x_i (the column and the arm of a real robot, not a chord between the origins),
    of its collision radius; a housing around each joint's axis; a base plinth; the tool's body on the
    flange. Shaped from robot.link_radius (THIN_LINK_MM where it gives none)."""
    radius = np.full(6, THIN_LINK_MM) if robot.link_radius is None else np.asarray(robot.link_radius, dtype=float)
    radius = np.where(radius > 0, radius, THIN_LINK_MM)
    dh = robot.dh_rad
    parts: list[tuple] = []  # (frame, p (1,3), q (1,3) in that frame, radius (1,), colour)

    def solid(frame: int, p, q, r: float, colour: str) -> None:
        if np.linalg.norm(np.subtract(q, p)) > 1e-6:
            parts.append((frame, np.atleast_2d(p), np.atleast_2d(q), np.array([r]), colour))

    for i in range(6):
        d, a, alpha = float(dh[i, 0]), float(dh[i, 1]), float(dh[i, 2])
        prev = np.array([-a, -d * np.sin(alpha), -d * np.cos(alpha)])  # origin i-1 in frame i
        bend = np.array([-a, 0.0, 0.0])  # d_i along joint i's axis, then a_i along x_i to origin i
        solid(i + 1, prev, bend, radius[i], ROBOT_COLOUR)
        solid(i + 1, bend, np.zeros(3), radius[i], ROBOT_COLOUR)
        if i < 5:  # joint i+1's housing, around its axis (z of frame i), wider than the links it joins
            h = 1.25 * max(radius[i], radius[i + 1])
            solid(i + 1, [0.0, 0.0, -1.1 * h], [0.0, 0.0, 1.1 * h], h, HOUSING_COLOUR)
    r0 = 1.35 * radius[0]
    solid(0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.18 * max(float(dh[0, 0]), 4 * r0)], r0, BASE_COLOUR)  # the plinth
    frames, verts, faces, colours = [], [], [], []
    offset = 0
    for frame, p, q, r, colour in parts:
        v, f = _cylinders(p, q, r)
        frames.append(np.full(len(v), frame))
        verts.append(v)
        faces.append(f + offset)
        colours.append(np.full(len(f), colour))
        offset += len(v)
    tool_from, tool_vertex_from = sum(len(f) for f in faces), offset
    if tool is not None:
        body = trimesh.util.concatenate([s.mesh_in_flange() for s in tool.body])
        frames.append(np.full(len(body.vertices), 6))
        verts.append(np.asarray(body.vertices, dtype=float))
        faces.append(np.asarray(body.faces) + offset)
        colours.append(np.full(len(body.faces), TOOL_COLOUR))
    return ArmBodies(
        np.concatenate(frames),
        np.concatenate(verts),
        np.concatenate(faces).astype(np.int64),
        np.concatenate(colours),
        tool_from,
        tool_vertex_from,
    )


def _drawn_points(path: Toolpath) -> tuple[np.ndarray, list[str]]:
    """The indices of the path points to draw: every point, or every n-th layer's beyond MAX_DRAWN_POINTS."""
    drawn, step = every_nth_layer(path, np.arange(len(path)), MAX_DRAWN_POINTS)
    if step == 1:
        return drawn, []
    note = f"the path is drawn every {step}th layer ({len(drawn):,} of {len(path):,} points) to keep the view light"
    return drawn, [note]


def every_nth_layer(path: Toolpath, among: np.ndarray, limit: int) -> tuple[np.ndarray, int]:
    """Of the path points `among` (indices), those of every n-th of their layers, n the least that keeps
    them within about `limit` points; (indices, n)."""
    if len(among) <= limit:
        return among, 1
    layers = np.unique(path.layer[among])
    step = int(np.ceil(len(among) / limit))
    return among[np.isin(path.layer[among], layers[::step])], step


def cell_scene(
    title: str,
    cell: Cell,
    robot: RobotModel,
    q: np.ndarray,
    tool: Tool | None,
    part: trimesh.Trimesh | None,
    path: Toolpath | None,
    surface=None,
) -> CellScene:
    """The scene of a job in the robot frame: the cell's solids, the placed part (robot frame), the
    robot and tool at up to MAX_POSES of the joint configurations q (N,6) deg, the path (robot frame),
    the measured surface (a GraphSurface, drawn over its domain)."""
    meshes = [SceneMesh(cell.table.name, *_mesh_arrays(cell.table.geometry()), "#b0a48c", 1.0)]
    meshes += [SceneMesh(s.name, *_mesh_arrays(s.geometry()), "#8c8c8c", 0.9) for s in cell.fixtures]
    meshes += [SceneMesh(f"keep-out {s.name}", *_mesh_arrays(s.geometry()), "#e04040", 0.25) for s in cell.keepouts]
    notes = []
    if part is not None and len(part.faces):
        v, f = _mesh_arrays(part)
        if len(f) > MAX_PART_FACES:  # a dense part: simplified for the view (quadric decimation, open3d)
            v, f = _decimated(v, f, MAX_PART_FACES)
            notes.append(f"the part is drawn with {len(f):,} of its {len(part.faces):,} triangles (simplified)")
        meshes.append(SceneMesh("part", v, f, "#7fb2e5", 0.45))
    q = np.asarray(q, dtype=float).reshape(-1, 6)
    pose_index = np.unique(np.linspace(0, len(q) - 1, min(len(q), MAX_POSES)).round().astype(int))
    arm = arm_bodies(robot, tool)
    frames = dh_frames(robot, q[pose_index])
    poses, faces, colours = arm.posed(frames[:1]), arm.faces, arm.colours
    held = robot if tool is None else robot.with_tool(tool.tcp)
    tcp = fk(held, q[pose_index])[:, :3, 3]
    drawn, more = (np.zeros(0, int), []) if path is None else _drawn_points(path)
    notes += more
    grid = None
    if surface is not None:
        x0, x1, y0, y1 = surface.domain
        X, Y = np.meshgrid(np.linspace(x0, x1, 41), np.linspace(y0, y1, 41))
        grid = (X, Y, np.asarray(surface.height(X.ravel(), Y.ravel())).reshape(X.shape))
    return CellScene(title, meshes, faces, poses, colours, pose_index, tcp, arm, frames, path, drawn, grid, notes)


def _decimated(v: np.ndarray, f: np.ndarray, target: int) -> tuple[np.ndarray, np.ndarray]:
    """The mesh simplified to about `target` triangles by open3d's quadric decimation (deterministic)."""
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f.astype(np.int32)))
    out = mesh.simplify_quadric_decimation(target_number_of_triangles=int(target))
    return np.asarray(out.vertices, dtype=float), np.asarray(out.triangles, dtype=np.int64)


def _mesh_arrays(m: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


def path_polylines(path: Toolpath, drawn: np.ndarray, kind: int, mask: np.ndarray | None = None) -> np.ndarray:
    """The moves of one kind among the drawn points as one polyline array (P,3) mm with NaN rows
    between runs (a move i-1 -> i has the kind of point i); mask narrows the points further."""
    return polyline_points(path, drawn, kind, mask)[0]


def polyline_points(
    path: Toolpath, drawn: np.ndarray, kind: int, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """path_polylines, and the path point (P,) each of its rows reaches: a run's first row the point
    its first move leaves, a NaN row the point after the run's last (non-decreasing along the rows)."""
    ok = np.zeros(len(path), dtype=bool)
    ok[drawn] = True
    m = ok & (path.kind == kind)
    m[0] = False
    m[1:] &= ok[:-1]
    if mask is not None:
        m &= mask
    idx = np.flatnonzero(m)
    if idx.size == 0:
        return np.zeros((0, 3)), np.zeros(0, dtype=int)
    start = np.concatenate([[True], np.diff(idx) > 1])
    # each run: its first move's start point, then the run's end points, then a NaN row
    runs = np.cumsum(start) - 1
    n_runs = int(runs[-1]) + 1
    out = np.full((len(idx) + 2 * n_runs, 3), np.nan)
    point = np.empty(len(out), dtype=int)
    pos = np.arange(len(idx)) + 2 * runs + 1
    out[pos], point[pos] = path.points[idx], idx
    firsts = np.flatnonzero(start)
    out[firsts + 2 * runs[firsts]] = path.points[idx[firsts] - 1]
    point[firsts + 2 * runs[firsts]] = idx[firsts] - 1
    gaps = np.flatnonzero(np.isnan(out[:, 0]))
    point[gaps] = point[gaps - 1] + 1  # the gap after a run: reached with the point after its last
    return out, point


def cell_figure(scene: CellScene, out, problem: str | None = None) -> None:
    """The report's picture of the part in the cell (matplotlib, from the scene): the whole cell, and
    the part with its path, the robot and tool at the first path point and the work moves. With a
    problem (a failure's reason), the robot at its pose in red, what the reason names in red, and
    the second panel around the TCP there."""
    fig = plt.figure(figsize=(12, 5.6), dpi=100)
    robot0 = scene.robot_poses[0]
    # a picture of this size shows no more: a dense path is drawn every n-th layer (said in the title)
    drawn, step = scene.drawn, 1
    if scene.path is not None:
        drawn, step = every_nth_layer(scene.path, np.asarray(scene.drawn, dtype=int), MAX_FIGURE_POINTS)
    thinned = f"; the path every {step}th layer of the view's" if step > 1 else ""
    scene = scene if problem is None else blamed(scene, problem)
    colours, meshes = scene.robot_colours, scene.meshes
    whole = bounding_cube(np.concatenate([m.vertices for m in meshes] + [robot0]))
    zoom = work_zone(scene) if problem is None else bounding_cube(scene.tcp[:1], PROBLEM_ZOOM_MM)
    second = "the part and its path (the tool see-through)" if problem is None else "around the TCP there"
    for k, (title, cube) in enumerate((("the cell", whole), (second, zoom))):
        # the zoomed panel draws in a fixed order (plate, part, path, robot, TCP): the path stays on the plate
        ax = fig.add_subplot(1, 2, k + 1, projection="3d", computed_zorder=k == 0)
        # matplotlib does not clip 3D polygons to the axes: the zoomed panel draws only the faces
        # inside its cube, and the build plate as its top face cut to the cube
        box = cube if k == 1 else None
        if box is not None and meshes:
            _add(ax, _plate(meshes[0], box), 0)
        for m in meshes[1:] if box is not None else meshes:
            _add(ax, _polys(m.vertices, m.faces, m.colour, min(1.0, m.opacity + 0.2), box), 1)
        # in the zoomed panel the robot and tool are see-through: the path under the tool stays visible
        _add(ax, _polys(robot0, scene.robot_faces, colours, 1.0 if box is None else 0.35, box), 3)
        if scene.path is not None:
            for kind in (DEPOSIT, INK, MACHINE):
                line = path_polylines(scene.path, drawn, kind)
                if len(line):  # one line broken at the NaN rows (a collection of its segments draws 3x slower)
                    (drawn_line,) = ax.plot(*line.T, color=KIND_COLOURS[kind], linewidth=0.6)
                    drawn_line.set_zorder(2)
        ax.scatter(*scene.tcp[0], color="#d62728", s=20, depthshade=False, zorder=4)
        for setter, lo, hi in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), *cube):
            setter(lo, hi)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=24, azim=120)  # from behind the robot, looking along -y: the part's x and y read as drawn
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.set_title(title, fontsize=9)
    if problem is None:
        fig.suptitle(
            f"{scene.title}: robot frame, robot and tool at the first path point (red: the TCP){thinned}", fontsize=10
        )
    else:
        caption = f"{scene.title}: {problem} (red: what collides or fails there; pink: what it meets)"
        fig.suptitle(textwrap.fill(caption, 130), fontsize=9)
    fig.tight_layout()
    save_figure(fig, out)


def blamed(scene: CellScene, problem: str) -> CellScene:
    """The scene coloured for a failure: what the reason blames in red (a link of the arm, else the tool),
    the cell's solids it names in pink."""
    colours = np.array(scene.robot_colours)
    t = scene.arm.tool_from
    colours[slice(0, t) if "link" in problem or t == len(colours) else slice(t, None)] = ALARM_COLOUR
    meshes = [replace(m, colour=MET_COLOUR) if m.name in problem else m for m in scene.meshes]
    return replace(scene, robot_colours=colours, meshes=meshes)


def overhang_figure(mesh: trimesh.Trimesh, steep: np.ndarray, out, title: str) -> None:
    """The part (its frame, mm) from two sides, its overhanging faces (steep (F,) True) in red."""
    v, f = np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces)
    cube = bounding_cube(v, 0.05 * float(np.ptp(v, axis=0).max()))
    # look at the overhang: the camera along its faces' mean (area-weighted) normal, and from above on that side
    n = (mesh.face_normals[steep] * mesh.area_faces[steep, None]).sum(axis=0) if steep.any() else np.array([0, 0, -1])
    n = n / max(np.linalg.norm(n), 1e-12)
    azim = float(np.degrees(np.arctan2(n[1], n[0]))) if np.hypot(n[0], n[1]) > 1e-6 else 120.0
    elev = float(np.degrees(np.arcsin(np.clip(n[2], -1.0, 1.0))))
    views = ((24.0, azim, "the part, from above on the overhang's side"), (elev, azim, "facing the overhang"))
    fig = plt.figure(figsize=(12, 5.6), dpi=100)
    for k, (elev, azim, name) in enumerate(views):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d", computed_zorder=False)
        # the rest of the part see-through, the overhang opaque on top: no wall hides it
        _add(ax, _polys(v, f[~steep], "#9fb8d6", 0.25), 0)
        _add(ax, _polys(v, f[steep], ALARM_COLOUR, 1.0), 1)
        for setter, lo, hi in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), *cube):
            setter(lo, hi)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.set_title(name, fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, out)


def problem_figure(scene: CellScene, reason: str, out) -> None:
    """A failure's picture: the scene's robot (at the failing step) and what the reason names, in red."""
    cell_figure(scene, out, problem=reason)


def bounding_cube(points: np.ndarray, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) mm of the cube centred on the points' bounding box, its side the box's longest plus 2 pad."""
    lo, hi = points.min(axis=0) - pad, points.max(axis=0) + pad
    mid, half = (lo + hi) / 2.0, float(np.max(hi - lo)) / 2.0
    return mid - half, mid + half


def work_zone(scene: CellScene) -> tuple[np.ndarray, np.ndarray]:
    """The cube (lo, hi) mm around the part and its drawn path, FRAME_PAD of their size beyond them (at
    least 5 mm): the report's zoomed panel, and the view the viewer opens on."""
    pts = [m.vertices for m in scene.meshes if m.name == "part"]
    if scene.path is not None and len(scene.drawn):
        pts.append(scene.path.points[scene.drawn])
    near = np.concatenate(pts) if pts else scene.tcp[:1]
    size = float(np.max(near.max(axis=0) - near.min(axis=0)))
    return bounding_cube(near, max(FRAME_PAD * size, 5.0))


def _add(ax, collection, zorder: int) -> None:
    """Add a collection to a 3D axes at a drawing order (used where the axes do not sort by depth)."""
    collection.set_zorder(zorder)
    ax.add_collection3d(collection)


def _plate(table: SceneMesh, box) -> Poly3DCollection:
    """The table's top face cut to the x-y extent of box (lo, hi), as one polygon."""
    top = float(table.vertices[:, 2].max())
    x0, y0 = np.maximum(table.vertices[:, :2].min(axis=0), box[0][:2])
    x1, y1 = np.minimum(table.vertices[:, :2].max(axis=0), box[1][:2])
    quad = np.array([[[x0, y0, top], [x1, y0, top], [x1, y1, top], [x0, y1, top]]]) if x1 > x0 and y1 > y0 else []
    return Poly3DCollection(quad, facecolors=table.colour, edgecolors="none", alpha=1.0)


def _polys(v: np.ndarray, f: np.ndarray, colour, alpha: float, box=None) -> Poly3DCollection:
    """Faces f of vertices v in one colour or one a face (a dense part drawn with an even share of its
    faces); with box (lo, hi), only the faces whose centre lies inside it."""
    if box is not None:
        c = v[f].mean(axis=1)
        inside = np.all((c >= box[0]) & (c <= box[1]), axis=1)
        f = f[inside]
        colour = colour if isinstance(colour, str) else np.asarray(colour)[inside]
    if len(f) > 40_000:
        keep = slice(None, None, int(np.ceil(len(f) / 40_000)))
        f = f[keep]
        colour = colour if isinstance(colour, str) else np.asarray(colour)[keep]
    colours = colour if isinstance(colour, str) else list(colour)
    return Poly3DCollection(v[f], facecolors=colours, edgecolors="none", alpha=alpha, linewidths=0)


def _polyline_path(line: np.ndarray) -> trimesh.path.Path3D | None:
    """A polyline with NaN rows between its runs (P,3) as a trimesh path of one line entity a run (None
    without a segment): the segments trimesh.load_path would make of it, without merging them one by one."""
    at = np.flatnonzero(np.isfinite(line).all(axis=1))
    runs = [r for r in np.split(np.arange(len(at)), np.flatnonzero(np.diff(at) > 1) + 1) if len(r) >= 2]
    if not runs:
        return None
    return trimesh.path.Path3D(entities=[Line(points=r) for r in runs], vertices=line[at], process=False)


def cell_glb(scene: CellScene) -> bytes:
    """The scene at the first path point as binary glTF (trimesh): the meshes, the robot and the
    path's work moves as lines, for any glTF viewer. Units: mm (glTF's metres are not rescaled)."""
    s = trimesh.Scene()
    for m in [*scene.meshes, SceneMesh("robot", scene.robot_poses[0], scene.robot_faces, ROBOT_COLOUR)]:
        mesh = trimesh.Trimesh(m.vertices, m.faces, process=False)
        rgba = trimesh.visual.color.hex_to_rgba(m.colour)
        rgba[3] = int(round(255 * m.opacity))
        mesh.visual.face_colors = np.tile(rgba, (len(m.faces), 1))
        s.add_geometry(mesh, node_name=m.name, geom_name=m.name)
    if scene.path is not None:
        for kind in (DEPOSIT, INK, MACHINE, TRAVEL):
            p = _polyline_path(path_polylines(scene.path, scene.drawn, kind))
            if p is None:
                continue
            p.colors = np.tile(trimesh.visual.color.hex_to_rgba(KIND_COLOURS[kind]), (len(p.entities), 1))
            s.add_geometry(p, node_name=f"path {KIND_NAMES[kind]}", geom_name=f"path {KIND_NAMES[kind]}")
    return s.export(file_type="glb")
