"""Collision checks of the robot and its tool against the cell and the part as built (python-fcl).

The robot's links are capsules between consecutive DH frame origins (RobotModel.link_radius,
mm); the active tool's body is a cylinder or box along the tool's z from the flange (robot.cell).
Obstacles are the cell's table, fixtures and keep-out zones, and optionally the part. A link
must keep `clearance` mm from every obstacle (its capsule is tested grown by that much: the
Minkowski sum of a capsule and a ball is a capsule); the tool body only must not touch them.
The part counts only below the height built so far (a contact above it is material not yet
deposited). Batches of joint configurations go through FK at once; the narrow phase is fcl's.
"""

from __future__ import annotations

from dataclasses import dataclass

import fcl
import numpy as np
import trimesh

from robot.cell import Cell, Solid
from robot.kinematics import fk, joint_origins
from robot.model import RobotModel

#: How many configurations of a check the smallest-clearance figure is measured on (evenly spread).
CLEARANCE_SAMPLES = 400
#: Configurations checked at once (bounds the memory of the link frames and bounding boxes).
CHECK_CHUNK = 50_000


@dataclass(frozen=True)
class Collision:
    """The first collision found: index of the configuration, what of the robot and what it hits."""

    index: int
    robot_part: str
    obstacle: str
    clearance: bool  # True: inside the required clearance only; False: touching


@dataclass(frozen=True)
class CollisionReport:
    """The first collision (None: none), the smallest link clearance (mm, on a spread of the
    configurations) with its configuration index and obstacle, and how many configurations were checked."""

    first: Collision | None
    min_clearance_mm: float
    min_clearance_at: int
    min_clearance_to: str
    checked: int


def _fcl_geometry(solid: Solid):
    if solid.shape == "box":
        return fcl.Box(*solid.size)
    if solid.shape == "cylinder":
        return fcl.Cylinder(solid.size[0], solid.size[1])
    return _bvh(solid.mesh)


def _bvh(mesh: trimesh.Trimesh):
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int32))
    model.endModel()
    return model


def _transform(T: np.ndarray) -> fcl.Transform:
    return fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def axis_frames(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Frames (N,4,4) centred between p and q (N,3) with z along q - p (any z where p = q)."""
    d = q - p
    length = np.linalg.norm(d, axis=1, keepdims=True)
    z = np.where(length > 1e-9, d / np.maximum(length, 1e-300), [0.0, 0.0, 1.0])
    helper = np.where(np.abs(z[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    T = np.zeros((len(p), 4, 4))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2], T[:, :3, 3], T[:, 3, 3] = x, y, z, 0.5 * (p + q), 1.0
    return T


class CellCollisions:
    """Collision queries of one robot in one cell (and, if given, a placed part mesh in the robot frame)."""

    def __init__(
        self,
        cell: Cell,
        model: RobotModel,
        parts: list[tuple[trimesh.Trimesh, np.ndarray]] | None = None,
        operations: list[tuple[str, int]] | None = None,
        clearance: float | None = None,
    ):
        """parts: the placed part's pieces (robot frame) with their build directions (3,) (one piece
        along +z for a planar job; the subparts of a multi-axis plan); operations: the (kind, piece)
        order they are made in (default: each piece deposited in turn)."""
        self.cell, self.model = cell, model
        self.clearance = cell.min_clearance_mm if clearance is None else float(clearance)
        flange = model.with_tool(np.eye(4))
        self._flange = flange
        radius = np.zeros(6) if model.link_radius is None else np.asarray(model.link_radius, dtype=float)
        o = joint_origins(model, np.zeros((1, 6)))[0]
        length = np.linalg.norm(np.diff(o, axis=0), axis=1)  # constant along a DH chain
        self._links = [i for i in range(6) if radius[i] > 0]
        self._link_geoms = {
            i: (fcl.Capsule(radius[i] + self.clearance, length[i]), fcl.Capsule(radius[i], length[i]))
            for i in self._links
        }
        self._obstacles = [(s.name, fcl.CollisionObject(_fcl_geometry(s), _transform(s.T))) for s in cell.obstacles]
        self._meshes = [m for m, _ in parts or []]
        self._parts = [(fcl.CollisionObject(_bvh(m), fcl.Transform()), np.asarray(d, float)) for m, d in parts or []]
        self._clipped: dict[tuple[int, float], object] = {}
        self._ops = list(operations) if operations is not None else [("deposit", j) for j in range(len(self._parts))]
        # the pieces finished before each operation starts (deposited by an earlier operation)
        self._done = [{j for kind, j in self._ops[:k] if kind == "deposit"} for k in range(len(self._ops))]
        self._tools = {}
        for tool in cell.tools.values():
            b = tool.body
            geom = (
                fcl.Cylinder(b["radius"], b["length"]) if b["shape"] == "cylinder" else fcl.Box(*b["size"], b["length"])
            )
            self._tools[tool.h] = (tool.name, geom, b["length"])
        # broad phase in numpy: the obstacles' and pieces' bounding boxes, the link and tool extents
        self._radius = radius
        self._length = length
        # (padded: a meshed cylinder's box can be a sliver smaller than the true cylinder fcl tests)
        boxes = np.array([s.geometry().bounds for s in cell.obstacles]).reshape(-1, 2, 3)
        pad = 1.0 + 0.01 * (boxes[:, 1] - boxes[:, 0]).max(axis=1, initial=0.0)[:, None]
        self._obstacle_boxes = np.stack([boxes[:, 0] - pad, boxes[:, 1] + pad], axis=1)
        self._piece_boxes = np.array([m.bounds for m in self._meshes]).reshape(-1, 2, 3)
        self._tool_cylinder = {t.h: t.body["shape"] == "cylinder" for t in cell.tools.values()}
        self._tool_reach = {
            t.h: float(t.body["radius"] if t.body["shape"] == "cylinder" else np.hypot(*t.body["size"]) / 2)
            for t in cell.tools.values()
        }

        self._env = fcl.DynamicAABBTreeCollisionManager()
        self._env.registerObjects([obj for _, obj in self._obstacles])
        self._env.setup()
        self._grown = {i: fcl.CollisionObject(self._link_geoms[i][0]) for i in self._links}
        self._touch = {i: fcl.CollisionObject(self._link_geoms[i][1]) for i in self._links}
        self._tool_objects = {
            h: (name, fcl.CollisionObject(geom), length) for h, (name, geom, length) in self._tools.items()
        }

    @property
    def has_part(self) -> bool:
        """Were pieces of a part given (so that collisions with the part as built are expected)?"""
        return bool(self._parts)

    def _poses(self, q: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """DH frame origins (N,7,3) (link i runs from origin i to i+1) and tool body frames (N,4,4)
        of configurations q (N,6)."""
        o = joint_origins(self.model, q)
        tool = fk(self._flange, q)
        length = np.array([self._tools[int(k)][2] if int(k) in self._tools else 0.0 for k in h])
        tool[:, :3, 3] += tool[:, :3, 2] * (length[:, None] / 2.0)  # the body runs from the flange along the tool's z
        return o, tool

    @staticmethod
    def _link_frames(o: np.ndarray) -> np.ndarray:
        """Capsule frames (M,6,4,4) from DH frame origins (M,7,3)."""
        return axis_frames(o[:, :-1].reshape(-1, 3), o[:, 1:].reshape(-1, 3)).reshape(len(o), 6, 4, 4)

    def _near(self, o: np.ndarray, tools: np.ndarray, h: np.ndarray, op, built) -> np.ndarray:
        """(N,) configurations where some link (grown by the clearance) or the tool body's bounding
        box meets an obstacle's or a piece's (as built): only those go to fcl."""
        boxes = []  # (N, K, 2, 3): the robot's parts' boxes per configuration
        for i in self._links:
            r = self._radius[i] + self.clearance
            boxes.append(np.stack([np.minimum(o[:, i], o[:, i + 1]) - r, np.maximum(o[:, i], o[:, i + 1]) + r], axis=1))
        lengths = np.array([self._tools[int(k)][2] if int(k) in self._tools else 0.0 for k in h])
        c, z = tools[:, :3, 3], tools[:, :3, 2]
        # a cylinder's box: its axis' ends widened by r sqrt(1 - z_k^2) along axis k; a box body: its half diagonal
        cyl = np.array([self._tool_cylinder.get(int(k), True) for k in h])
        r = np.array([self._tool_reach.get(int(k), 0.0) for k in h])[:, None]
        reach = np.where(cyl[:, None], r * np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0)), r)
        ends = np.stack([c - z * lengths[:, None] / 2, c + z * lengths[:, None] / 2], axis=1)
        boxes.append(np.stack([ends.min(axis=1) - reach, ends.max(axis=1) + reach], axis=1))
        robot = np.stack(boxes, axis=1)  # (N, K, 2, 3)

        def meets(others: np.ndarray) -> np.ndarray:  # others (N or 1, M, 2, 3)
            lo, hi = robot[:, :, None, 0], robot[:, :, None, 1]
            o_lo, o_hi = others[:, None, :, 0], others[:, None, :, 1]
            return np.all((lo <= o_hi) & (hi >= o_lo), axis=-1).any(axis=(1, 2))

        near = meets(self._obstacle_boxes[None]) if len(self._obstacle_boxes) else np.zeros(len(o), bool)
        if op is not None and len(self._piece_boxes):
            pieces = np.broadcast_to(self._piece_boxes, (len(o), *self._piece_boxes.shape)).copy()
            current = np.array([self._ops[int(k)][1] for k in op])
            for j, (_, d) in enumerate(self._parts):
                mine = current == j
                if np.allclose(np.abs(d), [0, 0, 1]) and d[2] > 0:  # built up along +z: its box ends where built
                    top = np.where(mine, np.minimum(pieces[:, j, 1, 2], built), pieces[:, j, 1, 2])
                    pieces[:, j, 1, 2] = top
                started = np.array([j in self._done[int(k)] for k in op]) | (mine & (built > -np.inf))
                pieces[~started, j] = [[np.inf] * 3, [-np.inf] * 3]  # not begun: an empty box
            near |= meets(pieces)
        return near

    def _hits(self, obj) -> str | None:
        """The name of the first obstacle obj touches, or None (broad phase first)."""
        data = fcl.CollisionData()
        self._env.collide(obj, data, fcl.defaultCollisionCallback)
        if not data.result.is_collision:
            return None
        req = fcl.CollisionRequest()
        return next((name for name, o in self._obstacles if fcl.collide(obj, o, req, fcl.CollisionResult())), "?")

    def check(
        self, q: np.ndarray, h: np.ndarray, op: np.ndarray | None = None, built: np.ndarray | None = None
    ) -> CollisionReport:
        """Check configurations q (N,6) deg with tool numbers h (N,). op (N,): the operation each
        configuration belongs to, built (N,) mm: how far along its piece's build direction that piece
        stands (-inf: nothing yet, +inf: all of it); the pieces of earlier operations are whole.
        Without op the part is not checked."""
        q = np.asarray(q, dtype=float).reshape(-1, 6)
        h = np.broadcast_to(np.asarray(h), (len(q),)).astype(int)
        first = None
        for a in range(0, len(q), CHECK_CHUNK):  # in chunks: the frames of millions of samples do not fit at once
            part = slice(a, min(a + CHECK_CHUNK, len(q)))
            first = self._first_hit(
                q[part], h[part], None if op is None else op[part], None if built is None else built[part], a
            )
            if first is not None:
                break
        if not len(q):
            return CollisionReport(None, np.inf, -1, "", 0)
        spread = np.unique(np.linspace(0, len(q) - 1, min(len(q), CLEARANCE_SAMPLES)).astype(int))
        dist, at, to = self._smallest_clearance(joint_origins(self.model, q[spread]))
        at = int(spread[at]) if at >= 0 else -1
        return CollisionReport(first, dist, at, to, len(q) if first is None else first.index + 1)

    def _first_hit(self, q: np.ndarray, h: np.ndarray, op, built, offset: int) -> Collision | None:
        """The first collision among configurations q (a chunk starting at index offset), or None."""
        origins, tools = self._poses(q, h)
        near = np.flatnonzero(self._near(origins, tools, h, op, built))
        frames = self._link_frames(origins[near])  # only where fcl is asked
        for n, links in zip(near.tolist(), frames):
            for i in self._links:
                self._grown[i].setTransform(_transform(links[i]))
                hit = self._hits(self._grown[i])
                if hit is not None:  # inside the clearance: touching, or only too close?
                    self._touch[i].setTransform(_transform(links[i]))
                    return Collision(offset + n, f"link {i + 1}", hit, clearance=self._hits(self._touch[i]) is None)
            if int(h[n]) in self._tool_objects:
                name, obj, _ = self._tool_objects[int(h[n])]
                obj.setTransform(_transform(tools[n]))
                hit = self._hits(obj)
                if hit is not None:
                    return Collision(offset + n, f"tool {name}", hit, clearance=False)
            if op is not None and self._parts:
                objs = [(f"link {i + 1}", self._touch[i]) for i in self._links]
                for i in self._links:
                    self._touch[i].setTransform(_transform(links[i]))
                if int(h[n]) in self._tool_objects:
                    objs.append((f"tool {self._tool_objects[int(h[n])][0]}", self._tool_objects[int(h[n])][1]))
                for part_name, obj in objs:
                    if self._hits_built_part(obj, int(op[n]), float(built[n])):
                        return Collision(offset + n, part_name, "the part as built so far", clearance=False)
        return None

    def _hits_built_part(self, obj, op: int, built: float) -> bool:
        """Does obj touch a piece finished before operation op, or the piece op works, as far as it
        is built (cut at `built` along its build direction)?"""
        kind, current = self._ops[op]
        req = fcl.CollisionRequest()
        for j, (piece, _) in enumerate(self._parts):
            whole = j in self._done[op] or (j == current and built == np.inf)
            if not whole and (j != current or not built > -np.inf):
                continue
            if not fcl.collide(obj, piece, req, fcl.CollisionResult()):
                continue  # clear of the whole piece: clear of any part of it
            target = piece if whole else self._built_piece(j, built)
            if target is not None and fcl.collide(obj, target, req, fcl.CollisionResult()):
                return True
        return False

    def _built_piece(self, j: int, built: float):
        """Piece j cut at `built` mm along its build direction (the side already deposited), as an
        fcl object (None: nothing of it yet); cached per height."""
        key = (j, round(built, 6))
        if key not in self._clipped:
            d = self._parts[j][1]
            cut = trimesh.intersections.slice_mesh_plane(
                self._meshes[j], plane_normal=-d, plane_origin=d * built, cap=True
            )
            ok = cut is not None and len(cut.faces) > 0
            self._clipped[key] = fcl.CollisionObject(_bvh(cut), fcl.Transform()) if ok else None
        return self._clipped[key]

    def _smallest_clearance(self, origins: np.ndarray) -> tuple[float, int, str]:
        """The smallest distance (mm) of a link from an obstacle over configurations given by their DH
        frame origins (M,7,3): (distance, index into origins, obstacle name)."""
        best = (np.inf, -1, "")
        if not len(origins):
            return best
        req = fcl.DistanceRequest()
        for n, links in enumerate(self._link_frames(origins)):
            for i in self._links:
                obj = self._touch[i]
                obj.setTransform(_transform(links[i]))
                for name, obstacle in self._obstacles:
                    d = fcl.distance(obj, obstacle, req, fcl.DistanceResult())
                    if d < best[0]:
                        best = (float(d), int(n), name)
        return best
