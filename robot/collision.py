"""Collision checks of the robot and its tool against the cell and the part as built (python-fcl).

The robot's links are capsules between consecutive DH frame origins (RobotModel.link_radius,
mm); the active tool is its body's solids, from the flange to the TCP (robot.toolbody).
Obstacles are the cell's table, fixtures and keep-out zones, and optionally the part. A link
must keep `clearance` mm from every obstacle (its capsule is tested grown by that much: the
Minkowski sum of a capsule and a ball is a capsule) and must not touch the part as built; the
tool touches nothing, with one exception: during work, the working end may touch what it works
on (ContactRules): the build plate under a first layer and a surface it draws on (pressed at most
touch_mm), the part as built under the bead being laid (at most one bead deep), the stock the
cutter removes. The part counts only as far as it is built (a contact above that is material
not yet deposited). Batches of joint configurations go through FK at once, a numpy box test
picks the pairs that may meet, and fcl's narrow phase decides (with the depth of a contact).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import fcl
import manifold3d
import numpy as np
import trimesh

from robot.cell import Cell, Solid
from robot.kinematics import fk_and_origins, joint_origins
from robot.model import RobotModel
from robot.poses import invert
from robot.reductions import row_norm

#: How many configurations of a check the smallest-clearance figure is measured on (evenly spread).
CLEARANCE_SAMPLES = 400
#: Configurations checked at once (bounds the memory of the link frames and bounding boxes).
CHECK_CHUNK = 20_000
#: A mesh obstacle of more faces is measured for the smallest clearance to its bounding box (a
#: distance never larger than the true one), not triangle by triangle: fcl's distance to a large BVH is slow.
BOX_FACES = 5_000
#: What the working end is doing at a configuration (the verifier maps the work kinds onto these).
NO_WORK, BEAD, SURFACE, STOCK = 0, 1, 2, 3
#: What each kind of cell tool does with its working end while its enable output is on.
TOOL_WORK = {"extruder": BEAD, "laser": BEAD, "ink": SURFACE, "spindle": STOCK, "probe": SURFACE, "scanner": NO_WORK}
#: Largest number of contacts fcl reports for one pair (the depth is the deepest of them).
_CONTACTS = 64
#: A tool's depth in an obstacle is how far it must back off along its axis to clear it, to this (mm).
RETRACT_TOLERANCE_MM = 0.001
#: Boxes are widened by this much (mm): fcl's and numpy's arithmetic differ in the last bits.
_PAD = 1e-3
#: Along a straight move, its samples' flange rotations may differ by this much (matrix entries) and the
#: middle one's flange lie this far (mm) off the line between its ends, to count as one orientation on one
#: line (rounding of FK and IK; far inside _PAD at any reach of the arm).
_SAME_TURN = 1e-9
_ON_LINE_MM = 1e-6
#: Neighbouring configurations screened together against the cell (see CellCollisions._suspects): one
#: in this many goes through FK, its boxes grown by how far any point of the arm could move to reach
#: the others; only a group whose grown boxes meet an obstacle is checked configuration by configuration.
SCREEN_GROUP = 16


@dataclass(frozen=True)
class ContactRules:
    """How far (mm) the working end may reach into what it works on: touch_mm into the build plate
    under a first layer or a surface it draws on; bead_mm into the part as built while depositing
    (the bead being laid; the part as built is cut flat at the highest point of its earlier
    layers); stock_mm below the surface a cutter finishes, besides the material above the TCP."""

    touch_mm: float = 0.05
    bead_mm: float = 0.0
    stock_mm: float = 0.0


@dataclass(frozen=True)
class Collision:
    """The first collision found: index of the configuration, what of the robot ("link 4",
    "extruder nozzle") and what it hits; clearance True: inside the links' clearance only, at
    distance_mm; False: touching, depth_mm deep."""

    index: int
    robot_part: str
    obstacle: str
    clearance: bool
    depth_mm: float = 0.0
    distance_mm: float = 0.0

    def describe(self, clearance_mm: float) -> str:
        """'link 4 comes within 12.3 mm of table (clearance 20 mm)' or 'extruder nozzle reaches 1.0 mm into table'."""
        if self.clearance:
            return (
                f"{self.robot_part} comes within {self.distance_mm:.1f} mm of {self.obstacle} "
                f"(the links keep {clearance_mm:g} mm)"
            )
        return f"{self.robot_part} collides with {self.obstacle} ({self.depth_mm:.2f} mm deep)"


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


def solid_box(solid: Solid) -> np.ndarray:
    """The axis-aligned box (2,3) of a cell solid, exact for boxes and cylinders (robot base frame)."""
    R, c = solid.T[:3, :3], solid.T[:3, 3]
    if solid.shape == "box":
        half = np.abs(R) @ (np.asarray(solid.size, dtype=float) / 2.0)
    elif solid.shape == "cylinder":
        r, h = solid.size
        z = R[:, 2]
        half = r * np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0)) + np.abs(z) * h / 2.0
    else:
        return solid.geometry().bounds.astype(float)
    return np.stack([c - half, c + half])


def _bvh(mesh: trimesh.Trimesh):
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces, dtype=np.int32))
    model.endModel()
    return model


def _box_around(mesh: trimesh.Trimesh) -> tuple[object, np.ndarray]:
    """fcl's box of a mesh's bounding box in its own frame (it holds the mesh) and the box's pose (4x4)
    in that frame."""
    lo, hi = np.asarray(mesh.bounds, dtype=float)
    pose = np.eye(4)
    pose[:3, 3] = (lo + hi) / 2.0
    return fcl.Box(*np.maximum(hi - lo, 1e-9)), pose


class _Obstacles:
    """The cell's obstacles as (name, fcl object); a mesh's BVH is built when first asked for (the
    broad phase rarely lets a query reach a fixture, and a large mesh's tree takes seconds to build)."""

    def __init__(self, solids):
        self._solids = list(solids)
        self._objects: list = [None] * len(self._solids)

    def __len__(self) -> int:
        return len(self._solids)

    def __getitem__(self, m: int):
        if self._objects[m] is None:
            s = self._solids[m]
            self._objects[m] = fcl.CollisionObject(_fcl_geometry(s), _transform(s.T))
        return self._solids[m].name, self._objects[m]

    def __iter__(self):
        return (self[m] for m in range(len(self)))


def _distance_target(solid: Solid, m: int, obstacles: _Obstacles):
    """(name, fcl object) the smallest clearance to obstacle m is measured to: a mesh of more than
    BOX_FACES faces by its bounding box (a distance never larger than the true one)."""
    if solid.shape == "mesh" and len(solid.mesh.faces) > BOX_FACES:
        box, pose = _box_around(solid.mesh)
        return f"{solid.name}'s bounding box", fcl.CollisionObject(box, _transform(solid.T @ pose))
    return obstacles[m]


def _transform(T: np.ndarray) -> fcl.Transform:
    return fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def _depth(a, b) -> float | None:
    """None when fcl objects a and b do not touch, else the depth (mm) of their deepest contact."""
    res = fcl.CollisionResult()
    if not fcl.collide(a, b, fcl.CollisionRequest(num_max_contacts=_CONTACTS, enable_contact=True), res):
        return None
    return max((float(c.penetration_depth) for c in res.contacts), default=0.0)


def _touches(a, b) -> bool:
    return bool(fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()))


#: A ray from a point to here (mm, a skewed direction: no edge or vertex of a mesh lies on it by design)
#: crosses a closed mesh's surface an odd number of times when the point is inside.
_FAR = np.array([0.6180339887, 0.3819660113, 0.6875725839]) * 1e7


def _manifold(mesh: trimesh.Trimesh):
    """The closed mesh as a manifold3d solid (for inside tests), or None when it is not a manifold."""
    m = manifold3d.Manifold(
        manifold3d.Mesh(
            np.ascontiguousarray(mesh.vertices, dtype=np.float32), np.ascontiguousarray(mesh.faces, dtype=np.uint32)
        )
    )
    return None if m.status() != manifold3d.Error.NoError or m.is_empty() else m


def _inside(solid, point: np.ndarray) -> bool:
    """Is the point (3,) mm inside the manifold3d solid (None: no solid)? (ray parity)"""
    if solid is None:
        return False
    p = np.asarray(point, dtype=float)
    return len(solid.ray_cast(p.tolist(), (p + _FAR).tolist())) % 2 == 1


def _retract(touching: Callable[[np.ndarray], bool], T: np.ndarray, back: np.ndarray) -> float | None:
    """How far (mm, to RETRACT_TOLERANCE_MM) a body placed at T (4x4) must move along the unit direction
    `back` to stop touching (touching(T') says whether it touches when placed at T'); None when it
    does not touch where it is."""
    if not touching(T):
        return None
    moved = T.copy()

    def clear(d: float) -> bool:
        moved[:3, 3] = T[:3, 3] + d * back
        return not touching(moved)

    if clear(RETRACT_TOLERANCE_MM):  # a touch within the tolerance: the surfaces meet, nothing is inside
        touching(T)
        return None

    lo, hi = 0.0, 1.0
    while not clear(hi):
        lo, hi = hi, 2.0 * hi
        if hi > 1e5:
            return np.inf
    while hi - lo > RETRACT_TOLERANCE_MM:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if clear(mid) else (mid, hi)
    touching(T)  # leave the body where it was
    return hi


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


def _off_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """How far (mm) points p (N,3) lie from the segments a-b (N,3)."""
    d = b - a
    length2 = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    return row_norm(p - (a + t[:, None] * d))


def _meets(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Do boxes a (N,K,2,3) and b (N or 1,M,2,3) overlap: (N,K,M) (axis by axis: no (N,K,M,3) temporaries)."""
    out = np.ones((a.shape[0], a.shape[1], b.shape[1]), dtype=bool)
    for k in range(3):
        out &= a[:, :, None, 0, k] <= b[:, None, :, 1, k]
        out &= a[:, :, None, 1, k] >= b[:, None, :, 0, k]
    return out


@dataclass(frozen=True, eq=False)
class _ToolSolid:
    """A tool body's solid as the checker uses it: its label, fcl object, the offset of fcl's
    geometry from the solid's frame, the solid and whether it is the working end."""

    label: str
    obj: object
    offset: np.ndarray
    solid: object
    working: bool
    probe: np.ndarray  # (3,) a point inside the solid, in fcl's geometry frame (for inside tests)


class CellCollisions:
    """Collision queries of one robot in one cell (and, if given, a placed part in the robot frame)."""

    def __init__(
        self,
        cell: Cell,
        model: RobotModel,
        parts: list[tuple[trimesh.Trimesh, np.ndarray]] | None = None,
        operations: list[tuple[str, int]] | None = None,
        clearance: float | None = None,
        rules: ContactRules | None = None,
    ):
        """parts: the placed part's pieces (robot frame) with their build directions (3,) (one piece
        along +z for a planar job; the subparts of a multi-axis plan); operations: the (kind, piece)
        order they are made in (default: each piece deposited in turn); rules: what the working end
        may touch while it works."""
        self.cell, self.model = cell, model
        self.rules = rules or ContactRules()
        self.clearance = cell.min_clearance_mm if clearance is None else float(clearance)
        self._flange = model.with_tool(np.eye(4))
        radius = np.zeros(6) if model.link_radius is None else np.asarray(model.link_radius, dtype=float)
        o = joint_origins(model, np.zeros((1, 6)))[0]
        length = np.linalg.norm(np.diff(o, axis=0), axis=1)  # constant along a DH chain
        self._links = [i for i in range(6) if radius[i] > 0]
        self._grown = {i: fcl.CollisionObject(fcl.Capsule(radius[i] + self.clearance, length[i])) for i in self._links}
        self._touch = {i: fcl.CollisionObject(fcl.Capsule(radius[i], length[i])) for i in self._links}
        self._radius = radius
        self._obstacles = _Obstacles(cell.obstacles)
        # what the smallest clearance is measured to: the obstacle itself, or a large mesh's bounding box
        self._distance_to = [_distance_target(s, m, self._obstacles) for m, s in enumerate(cell.obstacles)]
        # fcl tests a mesh as its surface: a body wholly inside a mesh solid is found by a ray test
        self._obstacle_solids = [_manifold(s.geometry()) if s.shape == "mesh" else None for s in cell.obstacles]
        self._table = 0  # cell.obstacles starts with the table: the build plate
        boxes = np.array([solid_box(s) for s in cell.obstacles]).reshape(-1, 2, 3)
        self._obstacle_boxes = np.stack([boxes[:, 0] - _PAD, boxes[:, 1] + _PAD], axis=1)
        self._meshes = [m for m, _ in parts or []]
        self._parts = [(fcl.CollisionObject(_bvh(m), fcl.Transform()), np.asarray(d, float)) for m, d in parts or []]
        self._piece_boxes = np.array([m.bounds for m in self._meshes]).reshape(-1, 2, 3)
        self._piece_solids = [_manifold(m) for m in self._meshes]
        self._clipped: dict[tuple[int, float], object] = {}
        self._ops = list(operations) if operations is not None else [("deposit", j) for j in range(len(self._parts))]
        # the pieces finished before each operation starts (deposited by an earlier operation)
        self._done = [{j for kind, j in self._ops[:k] if kind == "deposit"} for k in range(len(self._ops))]
        # the same as look-up tables over operations: its piece, and (ops, pieces) finished before it
        self._op_piece = np.array([j for _, j in self._ops], dtype=np.int64).reshape(-1)
        width = max([len(self._parts), *(j + 1 for _, j in self._ops)])
        self._done_before = np.zeros((len(self._ops), width), dtype=bool)
        for k, done in enumerate(self._done):
            self._done_before[k, sorted(done)] = True
        self._tools: dict[int, list[_ToolSolid]] = {}
        self._tcp: dict[int, np.ndarray] = {}
        for tool in cell.tools.values():
            solids = []
            for s in tool.body:
                geom, offset = s.fcl_geometry()
                probe = invert(offset)[:3] @ np.append(s.inner_point(), 1.0)
                obj = fcl.CollisionObject(geom)
                solids.append(_ToolSolid(f"{tool.name} {s.name}", obj, offset, s, s.working, probe))
            self._tools[tool.h] = solids
            self._tcp[tool.h] = tool.tcp
        self._reach_origins, self._reach_tools = self._reaches(model)
        # the DH origins that are the flange's in every configuration (no joint after them moves them:
        # the later rows translate nothing), e.g. a spherical wrist's centre
        dh = np.asarray(model.dh, dtype=float)
        self._at_flange = [k for k in range(7) if not np.any(dh[k:, :2])]

    def _reaches(self, model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        """How far (mm) from each joint's axis each DH origin (6,7) and any point of any tool's solids
        (6,) can lie, in any configuration: a joint turning by dtheta (rad) moves such a point by at
        most that reach times dtheta (a link's capsule axis lies between two origins). From the DH chain:
        consecutive frame origins are hypot(d, a) apart, and joint j turns about an axis through origin
        j; a tool's solids lie within the largest corner distance of their flange-frame boxes from the
        flange (origin 6)."""
        dh = np.asarray(model.dh, dtype=float)
        step = np.hypot(dh[:, 0], dh[:, 1])  # |o_{m+1} - o_m|
        reach = np.zeros((6, 7))  # reach[j, k]: the most |o_k - o_j| can be (0 for k <= j: o_k does not move)
        for j in range(6):
            reach[j, j + 1 :] = np.cumsum(step[j:])
        extent = 0.0
        for solids in self._tools.values():
            for ts in solids:
                box = ts.solid.boxes(ts.solid.T[None])[0]  # the solid's box in the flange frame
                corners = np.stack(np.meshgrid(*box.T, indexing="ij"), axis=-1).reshape(-1, 3)
                extent = max(extent, float(np.linalg.norm(corners, axis=1).max()))
        return reach, reach[:, 6] + extent

    @property
    def has_part(self) -> bool:
        """Were pieces of a part given (so that collisions with the part as built are expected)?"""
        return bool(self._parts)

    def tool_parts(self, h: int) -> list[str]:
        """The labels of tool h's solids ("extruder barrel", "extruder nozzle")."""
        return [t.label for t in self._tools.get(int(h), [])]

    # -- the broad phase ------------------------------------------------------------------------
    def _link_boxes(self, lo: np.ndarray, hi: np.ndarray | None = None) -> np.ndarray:
        """(N,L,2,3) boxes of the links' capsules grown by the clearance, from DH origins (N,7,3), or
        from boxes lo..hi (N,7,3) each origin lies in (a capsule's axis lies between its two origins)."""
        if not self._links:
            return np.zeros((len(lo), 0, 2, 3))
        hi = lo if hi is None else hi
        r = (self._radius[self._links] + self.clearance)[None, :, None]
        a, b = self._links, [i + 1 for i in self._links]
        return np.stack([np.minimum(lo[:, a], lo[:, b]) - r, np.maximum(hi[:, a], hi[:, b]) + r], axis=2)

    def _tool_boxes(self, flange: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, int]:
        """(N,S,2,3) boxes of the active tool's solids (S: the most solids of any tool; empty boxes
        where a tool has fewer) at flange poses (N,4,4), and S."""
        most = max((len(v) for v in self._tools.values()), default=0)
        out = np.empty((len(flange), most, 2, 3))
        out[:, :, 0], out[:, :, 1] = np.inf, -np.inf
        for k in np.unique(h).tolist():
            rows = slice(None) if np.all(h == k) else np.flatnonzero(h == k)
            stacked = flange[rows].reshape(-1, 4)  # (N*4, 4): one matrix product per solid places them all
            for s, ts in enumerate(self._tools.get(int(k), [])):
                box = ts.solid.boxes((stacked @ ts.solid.T).reshape(-1, 4, 4))
                box[:, 0] -= _PAD
                box[:, 1] += _PAD
                out[rows, s] = box
        return out, most

    def _pieces_built(self, n: int, op, built) -> np.ndarray:
        """(N,J,2,3) boxes of the part's pieces as built at each configuration (empty: not begun)."""
        pieces = np.broadcast_to(self._piece_boxes, (n, *self._piece_boxes.shape)).copy()
        op = np.asarray(op, dtype=np.int64)
        current = self._op_piece[op]
        for j, (_, d) in enumerate(self._parts):
            mine = current == j
            if np.allclose(np.abs(d), [0, 0, 1]) and d[2] > 0:  # built up along +z: its box ends where built
                pieces[:, j, 1, 2] = np.where(mine, np.minimum(pieces[:, j, 1, 2], built), pieces[:, j, 1, 2])
            started = self._done_before[op, j] | (mine & (built > -np.inf))
            pieces[~started, j] = [[np.inf] * 3, [-np.inf] * 3]
        return pieces

    # -- the checks -----------------------------------------------------------------------------
    def check(
        self,
        q: np.ndarray,
        h: np.ndarray,
        op: np.ndarray | None = None,
        built: np.ndarray | None = None,
        work: np.ndarray | None = None,
        smallest: bool = True,
        rows: np.ndarray | None = None,
        straight: np.ndarray | None = None,
    ) -> CollisionReport:
        """Check configurations q (N,6) deg with tool numbers h (N,). op (N,): the operation each
        configuration belongs to, built (N,) mm: how far along its piece's build direction that piece
        stands (-inf: nothing yet, +inf: all of it); the pieces of earlier operations are whole.
        Without op the part is not checked. work (N,): what the working end does (NO_WORK, BEAD,
        SURFACE, STOCK; default NO_WORK: nothing may touch). smallest=False leaves out the smallest
        clearance figure (inf). rows (N,): the row of h, op and built each configuration takes (the
        move a sample lies on: they are then given per move, not per configuration); straight (per row,
        with rows): the row's configurations are samples of one straight Cartesian move, in order (the
        controller's linear interpolation; what is rigid with the flange then sweeps a straight line)."""
        q = np.asarray(q, dtype=float).reshape(-1, 6)
        if rows is None:
            h = np.broadcast_to(np.asarray(h), (len(q),)).astype(int)
        else:  # per move, for every piece of a long program: not copied when it is already integers
            h = np.asarray(h, dtype=np.int64)
        work = np.zeros(len(q), np.int8) if work is None else np.broadcast_to(np.asarray(work), (len(q),))
        op = None if op is None else np.asarray(op)
        built = None if built is None else np.asarray(built, dtype=float)
        first = None
        for a in range(0, len(q), CHECK_CHUNK):  # in chunks: the frames of millions of samples do not fit at once
            part = slice(a, min(a + CHECK_CHUNK, len(q)))
            at = part if rows is None else rows[part]
            first = self._first_hit(
                q[part],
                h[at],
                None if op is None else op[at],
                None if built is None else built[at],
                work[part],
                a,
                None if straight is None else at,
                straight,
            )
            if first is not None:
                break
        if not len(q) or not smallest:
            return CollisionReport(first, np.inf, -1, "", len(q) if first is None else first.index + 1)
        spread = np.unique(np.linspace(0, len(q) - 1, min(len(q), CLEARANCE_SAMPLES)).astype(int))
        dist, at, to = self.clearance_of(q[spread])
        at = int(spread[at]) if at >= 0 else -1
        return CollisionReport(first, dist, at, to, len(q) if first is None else first.index + 1)

    def _suspects(self, q: np.ndarray, h: np.ndarray) -> np.ndarray:
        """The configurations (indices into q (N,6) deg) that may meet a cell obstacle in the broad
        phase; the others cannot. Groups of SCREEN_GROUP neighbours: the middle one's origin and tool
        boxes grown by the reach times how far each joint turns to any other of the group
        (_group_bounds, _grown_tools) hold every other one's boxes, so a group whose grown boxes meet no
        obstacle has no configuration whose own boxes meet one. A group with two tools is a suspect."""
        n = len(q)
        starts = np.arange(0, n, SCREEN_GROUP)
        size = np.diff(np.append(starts, n))
        key = starts + size // 2
        flange, lo, hi, turn = self._group_bounds(q, starts, size, key)
        links = self._link_boxes(lo, hi)
        tools = self._grown_tools(flange, h[key], turn)
        obstacles = self._obstacle_boxes[None]
        suspect = _meets(links, obstacles).any(axis=(1, 2)) | _meets(tools, obstacles).any(axis=(1, 2))
        suspect |= np.minimum.reduceat(h, starts) != np.maximum.reduceat(h, starts)
        return np.flatnonzero(np.repeat(suspect, size))

    def _move_suspects(self, q, h, op, built, moves: np.ndarray, straight: np.ndarray) -> np.ndarray:
        """The configurations (indices into q (N,6) deg) that may meet a cell obstacle or the part as
        built in the broad phase, screened a move at a time (a long one SCREEN_GROUP samples at a time):
        moves (N,) the row of each (consecutive samples of one move), straight (per row) as in check();
        h, op, built (N,) per configuration (one value per move). A group's middle sample goes through
        FK, and each DH origin's box is grown by the reach times how far each joint turns to any other
        sample of the group (as _suspects). Along a straight move of one orientation (confirmed: the
        group's first, middle and last samples have the same orientation, the middle one's flange on the
        line between the others), what is rigid with the flange (the tool's solids, the origins at the
        flange) sweeps the box of the group's two ends: a tool beside the part as it works is then
        screened without growing its boxes. A link's box holds its two origins' boxes, grown by its
        radius and the clearance."""
        n = len(q)
        begins = np.append(True, moves[1:] != moves[:-1])
        # each sample's place in its move: a long move is screened in groups of SCREEN_GROUP
        along = np.arange(n) - np.maximum.accumulate(np.where(begins, np.arange(n), 0))
        first = np.flatnonzero(begins | (along % SCREEN_GROUP == 0))
        size = np.diff(np.append(first, n))
        last, key = first + size - 1, first + size // 2
        flange, lo, hi, turn = self._group_bounds(q, first, size, key)
        g = len(first)
        line = np.flatnonzero((size > 1) & np.asarray(straight)[moves[key]])
        line, fa, oa, fb, ob = self._on_one_line(q, first[line], last[line], flange[line], line)
        rigid = self._at_flange
        lo[line[:, None], rigid] = np.minimum(oa[:, rigid], ob[:, rigid]) - _PAD
        hi[line[:, None], rigid] = np.maximum(oa[:, rigid], ob[:, rigid]) + _PAD
        tools = np.empty((g, max((len(v) for v in self._tools.values()), default=0), 2, 3))
        ta, _ = self._tool_boxes(fa, h[key[line]])
        tb, _ = self._tool_boxes(fb, h[key[line]])
        tools[line, :, 0] = np.minimum(ta[:, :, 0], tb[:, :, 0])
        tools[line, :, 1] = np.maximum(ta[:, :, 1], tb[:, :, 1])
        rest = np.setdiff1d(np.arange(g), line, assume_unique=True)
        tools[rest] = self._grown_tools(flange[rest], h[key[rest]], turn[rest])
        links = self._link_boxes(lo, hi)
        pieces = self._pieces_built(g, op[key], built[key])
        obstacles = self._obstacle_boxes[None]
        suspect = _meets(links, obstacles).any(axis=(1, 2)) | _meets(tools, obstacles).any(axis=(1, 2))
        suspect |= _meets(links, pieces).any(axis=(1, 2)) | _meets(tools, pieces).any(axis=(1, 2))
        return np.flatnonzero(np.repeat(suspect, size))

    def _group_bounds(self, q, first: np.ndarray, size: np.ndarray, key: np.ndarray):
        """Groups of samples of q (N,6) deg (starting at first, of size, with the key sample key): the key
        samples' flange poses (G,4,4), boxes lo..hi (G,7,3) mm holding each DH origin at every sample of
        its group (the key's origin grown by the reach times how far each joint turns to any other
        sample: robot-frame reaches do not depend on the configuration) and those turns (G,6) rad."""
        flange, o = fk_and_origins(self._flange, q[key])
        turn = np.radians(np.maximum.reduceat(np.abs(q - np.repeat(q[key], size, axis=0)), first, axis=0))
        grow = (turn @ self._reach_origins + _PAD)[:, :, None]
        return flange, o - grow, o + grow, turn

    def _grown_tools(self, flange: np.ndarray, h: np.ndarray, turn: np.ndarray) -> np.ndarray:
        """(G,S,2,3) boxes of the tools' solids at flange poses (G,4,4), grown by the reach times the joints'
        turns (G,6) rad: they hold the solids wherever the group's samples put them."""
        tools, _ = self._tool_boxes(flange, h)
        grow = (turn @ self._reach_tools + _PAD)[:, None, None]
        tools[:, :, 0] -= grow
        tools[:, :, 1] += grow
        return tools

    def _on_one_line(self, q, a: np.ndarray, b: np.ndarray, mid: np.ndarray, groups: np.ndarray):
        """Of groups running from sample a to sample b (indices into q (N,6) deg) with the middle sample's
        flange poses mid (G,4,4), those whose first, middle and last flange poses have one orientation and
        whose middle flange lies on the line between the others: (those groups, the flange poses and DH
        origins at their first and at their last samples)."""
        f, o = fk_and_origins(self._flange, q[np.concatenate([a, b])])
        fa, fb = f[: len(a)], f[len(a) :]
        same = np.abs(fa[:, :3, :3] - fb[:, :3, :3]).max(axis=(1, 2), initial=0.0) <= _SAME_TURN
        same &= np.abs(mid[:, :3, :3] - fb[:, :3, :3]).max(axis=(1, 2), initial=0.0) <= _SAME_TURN
        same &= _off_segment(mid[:, :3, 3], fa[:, :3, 3], fb[:, :3, 3]) <= _ON_LINE_MM
        return groups[same], fa[same], o[: len(a)][same], fb[same], o[len(a) :][same]

    def _first_hit(self, q, h, op, built, work, offset: int, moves=None, straight=None) -> Collision | None:
        """The first collision among configurations q (a chunk starting at index offset), or None. With
        no part to check against, only the configurations _suspects lets through are looked at; with a
        part and the moves of samples (moves, straight: see _move_suspects) those _move_suspects lets
        through (the same first collision: the others meet nothing in the broad phase)."""
        rows = None
        if (op is None or not self._parts) and len(q) >= 2 * SCREEN_GROUP:
            rows = self._suspects(q, h)
        elif moves is not None and op is not None and self._parts:
            rows = self._move_suspects(q, h, op, built, moves, straight)
        if rows is not None:
            if len(rows) < len(q):
                if not len(rows):
                    return None
                pick = (None if x is None else x[rows] for x in (op, built))
                c = self._hit_among(q[rows], h[rows], *pick, work[rows], 0)
                return None if c is None else replace(c, index=offset + int(rows[c.index]))
        return self._hit_among(q, h, op, built, work, offset)

    def _hit_among(self, q, h, op, built, work, offset: int) -> Collision | None:
        """The first collision among configurations q (index offset), each through the broad phase."""
        flange, o = fk_and_origins(self._flange, q)
        links = self._link_boxes(o)
        tools, _ = self._tool_boxes(flange, h)
        hits = [_meets(links, self._obstacle_boxes[None]), _meets(tools, self._obstacle_boxes[None])]
        if op is not None and self._parts:
            pieces = self._pieces_built(len(q), op, built)
            hits += [_meets(links, pieces), _meets(tools, pieces)]
        near = np.flatnonzero(np.any([x.any(axis=(1, 2)) for x in hits], axis=0))
        for n in near.tolist():
            c = self._narrow(n, o, flange, h, op, built, work, hits)
            if c is not None:
                return Collision(offset + n, *c)
        return None

    def _narrow(self, n, o, flange, h, op, built, work, hits):
        """fcl on configuration n's pairs that the boxes let through: (part, obstacle, clearance, depth,
        distance) of the first violation, or None."""
        link_obs, tool_obs = hits[0][n], hits[1][n]
        link_frames = None
        if link_obs.any() or (len(hits) > 2 and hits[2][n].any()):
            link_frames = axis_frames(o[n, :-1], o[n, 1:])
        for li, i in enumerate(self._links):
            for m in np.flatnonzero(link_obs[li]).tolist():
                name, obstacle = self._obstacles[m]
                centre = link_frames[i][:3, 3]
                self._grown[i].setTransform(_transform(link_frames[i]))
                if not (_touches(self._grown[i], obstacle) or _inside(self._obstacle_solids[m], centre)):
                    continue
                self._touch[i].setTransform(_transform(link_frames[i]))
                if _touches(self._touch[i], obstacle) or _inside(self._obstacle_solids[m], centre):
                    depth = _depth(self._touch[i], obstacle) or 0.0
                    return f"link {i + 1}", name, False, depth, 0.0
                d = fcl.distance(self._touch[i], obstacle, fcl.DistanceRequest(), fcl.DistanceResult())
                return f"link {i + 1}", name, True, 0.0, float(d)
        solids = self._tools.get(int(h[n]), [])
        poses = [flange[n] @ ts.solid.T @ ts.offset for ts in solids]
        back = -(flange[n] @ self._tcp.get(int(h[n]), np.eye(4)))[:3, 2]  # backing off along the tool's axis
        for s, ts in enumerate(solids):
            for m in np.flatnonzero(tool_obs[s]).tolist():
                name, obstacle = self._obstacles[m]
                depth = _retract(self._touching(ts, obstacle, self._obstacle_solids[m]), poses[s], back)
                if depth is None or depth <= self._allowed_on_cell(ts, m, n, work, built):
                    continue
                return ts.label, name, False, depth, 0.0
        if len(hits) <= 2:
            return None
        link_parts, tool_parts = hits[2][n], hits[3][n]
        for li, i in enumerate(self._links):
            if link_parts[li].any():
                self._touch[i].setTransform(_transform(link_frames[i]))
                depth = self._into_built(self._touch[i], np.zeros(3), int(op[n]), float(built[n]), link_frames[i])
                if depth is not None:
                    return f"link {i + 1}", "the part as built so far", False, depth, 0.0
        for s, ts in enumerate(solids):
            if tool_parts[s].any():
                depth = self._into_built(ts.obj, ts.probe, int(op[n]), float(built[n]), poses[s], back)
                if depth is not None and depth > self._allowed_on_part(ts, n, h, flange, op, built, work):
                    return ts.label, "the part as built so far", False, depth, 0.0
        return None

    @staticmethod
    def _touching(ts: _ToolSolid, other, solid, cut: tuple[np.ndarray, float] | None = None):
        """touching(T): does tool solid ts placed at T (4x4, fcl's frame) touch `other` (an fcl object)
        or lie inside `solid` (its manifold3d solid; cut (d, h): only where x . d <= h counts)?"""

        def touching(T: np.ndarray) -> bool:
            ts.obj.setTransform(_transform(T))
            if _touches(ts.obj, other):
                return True
            p = T[:3, :3] @ ts.probe + T[:3, 3]
            return (cut is None or p @ cut[0] <= cut[1]) and _inside(solid, p)

        return touching

    def _allowed_on_cell(self, ts: _ToolSolid, m: int, n: int, work, built) -> float:
        """How deep (mm) tool solid ts may reach into cell obstacle m at configuration n: only the working
        end, only into the build plate, only under a first layer or a drawn surface."""
        if not ts.working or m != self._table:
            return -np.inf
        first_layer = built is None or not built[n] > -np.inf
        if work[n] == SURFACE or (work[n] == BEAD and first_layer):
            return self.rules.touch_mm
        return -np.inf

    def _allowed_on_part(self, ts: _ToolSolid, n: int, h, flange, op, built, work) -> float:
        """How deep (mm) tool solid ts may reach into the part as built at configuration n."""
        if not ts.working or work[n] == NO_WORK:
            return -np.inf
        r = self.rules
        if work[n] == BEAD:
            return r.bead_mm + r.touch_mm
        if work[n] == STOCK:
            _, j = self._ops[int(op[n])]
            d = self._parts[j][1]
            tcp = (flange[n] @ self._tcp[int(h[n])])[:3, 3]
            above = max(0.0, float(built[n]) - float(tcp @ d)) if np.isfinite(built[n]) else 0.0
            return above + r.stock_mm + r.touch_mm
        return r.touch_mm

    def _into_built(self, obj, probe, op: int, built: float, T: np.ndarray, back=None) -> float | None:
        """How deep (mm) obj (placed at T, fcl's frame; probe: a point inside it there) reaches into a
        piece finished before operation op, or into the piece op works as far as it is built (cut at
        `built` along its build direction): with `back` (a tool solid), how far it must back off along
        it to clear the piece; without (a link), fcl's contact depth. None: no contact."""
        kind, current = self._ops[op]
        deepest = None
        obj.setTransform(_transform(T))
        p = T[:3, :3] @ probe + T[:3, 3]
        for j, (piece, d) in enumerate(self._parts):
            whole = j in self._done[op] or (j == current and built == np.inf)
            if not whole and (j != current or not built > -np.inf):
                continue
            within = _inside(self._piece_solids[j], p)
            if not within and not _touches(obj, piece):
                continue  # clear of the whole piece, and not inside it: clear of any part of it
            inside = within and (whole or p @ d <= built)
            target = piece if whole else self._built_piece(j, built)
            if target is None:
                continue
            if back is None:
                depth = _depth(obj, target) if not inside else 0.0
                depth = 0.0 if depth is None and inside else depth
            else:
                ts = _ToolSolid("", obj, np.eye(4), None, False, probe)
                cut = None if whole else (d, built)
                depth = _retract(self._touching(ts, target, self._piece_solids[j], cut), T, back)
            if depth is not None and (deepest is None or depth > deepest):
                deepest = depth
        return deepest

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

    def clearance_of(self, q: np.ndarray) -> tuple[float, int, str]:
        """The smallest distance (mm) of a link from an obstacle over configurations q (N,6) deg: (distance,
        index into q, obstacle name); (inf, -1, "") without links or obstacles."""
        return self._smallest_clearance(joint_origins(self.model, np.asarray(q, dtype=float).reshape(-1, 6)))

    def _smallest_clearance(self, origins: np.ndarray) -> tuple[float, int, str]:
        """The smallest distance (mm) of a link from an obstacle over configurations given by their DH
        frame origins (M,7,3): (distance, index into origins, obstacle name); of equal distances, the
        first configuration's, then the first link's and obstacle's.

        fcl measures only the pairs whose boxes' gap (a lower bound: each box holds its solid) is not
        above the smallest distance found so far, in order of that gap."""
        if not len(origins) or not self._links or not self._obstacles:
            return np.inf, -1, ""
        r = self._radius[self._links][None, :, None]
        a, b = origins[:, self._links], origins[:, [i + 1 for i in self._links]]
        lo, hi = np.minimum(a, b) - r, np.maximum(a, b) + r  # (M,L,3): a capsule's box
        ob = self._obstacle_boxes  # (K,2,3)
        gap = np.maximum(0.0, np.maximum(lo[:, :, None] - ob[None, None, :, 1], ob[None, None, :, 0] - hi[:, :, None]))
        bound = np.linalg.norm(gap, axis=-1).ravel()  # (M*L*K,) in (configuration, link, obstacle) order
        n_links, n_obs = len(self._links), len(self._obstacles)
        req = fcl.DistanceRequest()
        frames = axis_frames(origins[:, :-1].reshape(-1, 3), origins[:, 1:].reshape(-1, 3)).reshape(-1, 6, 4, 4)
        found: list[tuple[float, int]] = []  # (distance, flat index)
        best = np.inf
        for flat in np.argsort(bound, kind="stable").tolist():
            if bound[flat] > max(best, 0.0):
                break  # every pair left is farther than the best
            n, rest = divmod(flat, n_links * n_obs)
            li, m = divmod(rest, n_obs)
            obj = self._touch[self._links[li]]
            obj.setTransform(_transform(frames[n, self._links[li]]))
            d = float(fcl.distance(obj, self._distance_to[m][1], req, fcl.DistanceResult()))
            found.append((d, flat))
            best = min(best, d)
        d, flat = min(found)
        return d, flat // (n_links * n_obs), self._distance_to[flat % n_obs][0]

    # -- the tool alone along a path --------------------------------------------------------------
    def tool_sweep(self, start: np.ndarray, end: np.ndarray, h: int, step_mm: float = 2.0) -> dict[str, np.ndarray]:
        """Which straight TCP moves from poses start to end (N,4,4 each, robot frame; the tool keeps
        start's orientation, end's is checked at the end) carry tool h's body into which fixture or
        keep-out (not the table): {obstacle name: (N,) bool}, for the obstacles some move touches."""
        start = np.asarray(start, dtype=float).reshape(-1, 4, 4)
        end = np.asarray(end, dtype=float).reshape(-1, 4, 4)
        out: dict[str, np.ndarray] = {}
        chosen = list(range(1, len(self._obstacles)))
        if not chosen or not len(start):
            return out
        inv = invert(self._tcp[int(h)])
        solids = self._tools[int(h)]
        hh = np.full(len(start), int(h))
        b0, _ = self._tool_boxes(start @ inv, hh)
        b1, _ = self._tool_boxes(end @ inv, hh)
        swept = np.stack([np.minimum(b0[:, :, 0], b1[:, :, 0]), np.maximum(b0[:, :, 1], b1[:, :, 1])], axis=2)
        meet = _meets(swept, self._obstacle_boxes[None, chosen])  # (N, S, M')
        for n, mk in sorted({(int(n), int(mk)) for n, _, mk in zip(*np.nonzero(meet))}):
            name, obstacle = self._obstacles[chosen[mk]]
            if name in out and out[name][n]:
                continue
            d = end[n, :3, 3] - start[n, :3, 3]
            k = max(2, int(np.ceil(np.linalg.norm(d) / step_mm)) + 1)
            poses = np.repeat(start[n][None], k, axis=0)
            poses[:, :3, 3] += np.linspace(0.0, 1.0, k)[:, None] * d
            poses[-1] = end[n]
            flange = poses @ inv
            solid = self._obstacle_solids[chosen[mk]]
            hit = False
            for f in flange:
                for ts in solids:
                    if self._touching(ts, obstacle, solid)(f @ ts.solid.T @ ts.offset):
                        hit = True
                        break
                if hit:
                    break
            if hit:
                out.setdefault(name, np.zeros(len(start), dtype=bool))[n] = True
        return out
