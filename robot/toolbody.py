"""A tool's body: the solids it is made of, in the flange frame, reaching from the flange to the TCP.

Each solid runs along its own z from its start face: a "cylinder" (radius, length), a "cone"
(radius at its start, tip_radius at its end: a frustum, a cone at 0), a "box" (size x, y and
length) or a "mesh" (a closed mesh file, in mm, in the solid's frame). A solid starts `z` mm
along the flange's z (default: where the solid before it ends) or where xyz/rzyx put it. The
working end (nozzle, pen tip, cutter flutes; `working = true`, by default the last solid) is
the only part that may touch, and only what the tool works on (robot.collision).

The loader refuses a body that stops short of the TCP, sticks out past it, leaves a gap along
the tool's z or starts away from the flange (lengths in mm, to REACH_TOLERANCE_MM).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import fcl
import numpy as np
import trimesh

from robot.cellfields import flag, mesh_file, name_of, number, numbers, pose, table_keys
from robot.exceptions import InputError
from robot.poses import invert

SHAPES = ("cylinder", "cone", "box", "mesh")
#: How far (mm) a body's tip may lie from the TCP, and its solids from each other along the tool's z.
REACH_TOLERANCE_MM = 0.1
#: Sides of the polygon a cone's convex hull is built on (circumscribed: the hull holds the cone).
CONE_SIDES = 32
_KEYS = {"name", "shape", "radius", "tip_radius", "length", "size", "file", "z", "xyz", "rzyx", "working"}


@dataclass(frozen=True, eq=False)
class BodySolid:
    """One solid of a tool body: T (4x4) places its frame in the flange frame (origin at the centre
    of its start face, z along its length); radius / tip_radius (cylinder, cone), size (box x, y),
    mesh (in its own frame) in mm; working: part of the working end."""

    name: str
    shape: str
    T: np.ndarray
    length: float
    radius: float = 0.0
    tip_radius: float = 0.0
    size: tuple[float, float] = (0.0, 0.0)
    mesh: trimesh.Trimesh | None = None
    working: bool = False

    @property
    def radii(self) -> tuple[float, float]:
        """(start, end) radius of a cylinder or cone (mm)."""
        return (self.radius, self.radius if self.shape == "cylinder" else self.tip_radius)

    def support(self, d: np.ndarray) -> float:
        """The largest d . x (mm) over the solid, d (3,) a unit direction in the flange frame."""
        d = np.asarray(d, dtype=float)
        R, c0 = self.T[:3, :3], self.T[:3, 3]
        z = R[:, 2]
        if self.shape in ("cylinder", "cone"):
            side = np.sqrt(max(0.0, 1.0 - float(z @ d) ** 2))
            r0, r1 = self.radii
            return float(max(c0 @ d + r0 * side, (c0 + self.length * z) @ d + r1 * side))
        if self.shape == "box":
            half = np.array([self.size[0], self.size[1], self.length]) / 2.0
            return float((c0 + z * self.length / 2.0) @ d + np.abs(R.T @ d) @ half)
        return float(np.max(self.mesh.vertices @ R.T @ d) + c0 @ d)

    def volume(self) -> tuple[float, np.ndarray]:
        """Volume (mm^3) and centroid (3,) mm in the flange frame."""
        R, c0 = self.T[:3, :3], self.T[:3, 3]
        if self.shape == "mesh":
            return float(self.mesh.volume), R @ np.asarray(self.mesh.center_mass) + c0
        if self.shape == "box":
            return self.size[0] * self.size[1] * self.length, c0 + R[:, 2] * self.length / 2.0
        r0, r1 = self.radii
        v = np.pi * self.length * (r0 * r0 + r0 * r1 + r1 * r1) / 3.0
        # a frustum's centroid along its axis from the start face
        zc = self.length * (r0 * r0 + 2 * r0 * r1 + 3 * r1 * r1) / (4.0 * (r0 * r0 + r0 * r1 + r1 * r1))
        return float(v), c0 + R[:, 2] * zc

    def inner_point(self) -> np.ndarray:
        """A point (3,) mm inside the solid, in its own frame (the centroid; a mesh's centre of mass)."""
        if self.shape == "mesh":
            return np.asarray(self.mesh.center_mass, dtype=float)
        return invert(self.T)[:3] @ np.append(self.volume()[1], 1.0)

    def local_mesh(self) -> trimesh.Trimesh:
        """The solid as a closed mesh in its own frame (what fcl tests, for cones and meshes)."""
        if self.shape == "mesh":
            return self.mesh.copy()
        if self.shape == "box":
            return trimesh.creation.box([self.size[0], self.size[1], self.length], _shift(self.length / 2.0))
        if self.shape == "cylinder":
            return trimesh.creation.cylinder(self.radius, self.length, sections=48, transform=_shift(self.length / 2.0))
        return trimesh.convex.convex_hull(_cone_points(self.radius, self.tip_radius, self.length))

    def mesh_in_flange(self) -> trimesh.Trimesh:
        """The solid as a mesh in the flange frame (for drawing)."""
        m = self.local_mesh()
        m.apply_transform(self.T)
        return m

    def fcl_geometry(self):
        """(fcl geometry, its 4x4 offset from the solid's frame): fcl centres its primitives."""
        L = self.length
        if self.shape == "cylinder":
            return fcl.Cylinder(self.radius, L), _shift(L / 2.0)
        if self.shape == "box":
            return fcl.Box(self.size[0], self.size[1], L), _shift(L / 2.0)
        m = self.local_mesh()
        if self.shape == "cone":
            faces = np.column_stack([np.full(len(m.faces), 3), m.faces]).ravel()
            return fcl.Convex(np.asarray(m.vertices, dtype=float), len(m.faces), faces), np.eye(4)
        bvh = fcl.BVHModel()
        bvh.beginModel(len(m.vertices), len(m.faces))
        bvh.addSubModel(np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int32))
        bvh.endModel()
        return bvh, np.eye(4)

    def boxes(self, W: np.ndarray) -> np.ndarray:
        """Axis-aligned bounding boxes (N,2,3) mm of the solid placed by W (N,4,4): its frame in the world."""
        c0, R = W[:, :3, 3], W[:, :3, :3]
        z = R[:, :, 2]
        if self.shape in ("cylinder", "cone"):
            grow = 1.0 if self.shape == "cylinder" else 1.0 / np.cos(np.pi / CONE_SIDES)  # the hull fcl tests
            side = np.sqrt(np.clip(1.0 - z * z, 0.0, 1.0))
            r0, r1 = (r * grow for r in self.radii)
            c1 = c0 + z * self.length
            lo = np.minimum(c0 - r0 * side, c1 - r1 * side)
            hi = np.maximum(c0 + r0 * side, c1 + r1 * side)
            return np.stack([lo, hi], axis=1)
        if self.shape == "box":
            half = np.abs(R) @ (np.array([self.size[0], self.size[1], self.length]) / 2.0)
            centre = c0 + z * self.length / 2.0
            return np.stack([centre - half, centre + half], axis=1)
        corners = trimesh.bounds.corners(self.mesh.bounds)  # (8,3) in the solid's frame
        pts = np.einsum("nij,kj->nki", R, corners) + c0[:, None]
        return np.stack([pts.min(axis=1), pts.max(axis=1)], axis=1)


def _shift(z: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = z
    return T


def _cone_points(r0: float, r1: float, length: float) -> np.ndarray:
    """The corners of a frustum's circumscribed polygonal hull (the hull contains the frustum)."""
    a = (np.arange(CONE_SIDES) + 0.5) * (2.0 * np.pi / CONE_SIDES)
    ring = np.column_stack([np.cos(a), np.sin(a)]) / np.cos(np.pi / CONE_SIDES)
    bottom = np.column_stack([r0 * ring, np.zeros(CONE_SIDES)])
    top = np.column_stack([r1 * ring, np.full(CONE_SIDES, length)]) if r1 > 0 else np.array([[0.0, 0.0, length]])
    return np.vstack([bottom, top])


def body_from_toml(value, tool: str, tcp: np.ndarray, where: str, folder: Path) -> tuple[BodySolid, ...]:
    """A tool's body from its TOML value (one table, or a list of them: [[tool.body]]), checked to reach
    from the flange to the TCP (tcp: 4x4 flange -> TCP)."""
    entries = [value] if isinstance(value, dict) else value
    if not isinstance(entries, list) or not entries:
        raise InputError(
            f"{where}: the tool needs a body: [[tool.body]] solids from the flange to the TCP "
            '(e.g. { shape = "cylinder", radius = 40, length = 200 })'
        )
    solids: list[BodySolid] = []
    for k, e in enumerate(entries):
        at = f"{where}.body" + (f" {k + 1}" if len(entries) > 1 else "")
        solids.append(_solid(e, at, folder, solids, "body" if len(entries) == 1 else f"body {k + 1}"))
    if not any(s.working for s in solids):
        last = solids[-1]
        solids[-1] = BodySolid(
            last.name, last.shape, last.T, last.length, last.radius, last.tip_radius, last.size, last.mesh, True
        )
    names = [s.name for s in solids]
    if len(set(names)) != len(names):
        raise InputError(f"{where}: two solids of the body of tool {tool!r} have one name; name each")
    check_reach(solids, tcp, tool, where)
    return tuple(solids)


def _solid(t, where: str, folder: Path, before: list[BodySolid], default_name: str) -> BodySolid:
    t = table_keys(t, _KEYS, where)
    name = name_of(t, where) if "name" in t else default_name
    shape = t.get("shape", "cylinder")
    if shape == "frustum":
        shape = "cone"
    if shape not in SHAPES:
        raise InputError(f"{where}: shape = {shape!r}: expected one of {', '.join(SHAPES)}")
    if "z" in t and ("xyz" in t or "rzyx" in t):
        raise InputError(f"{where}: give z (along the tool's z) or xyz/rzyx, not both")
    if "xyz" in t or "rzyx" in t:
        T = pose(t, where)
    else:
        start = max((s.support(np.array([0.0, 0.0, 1.0])) for s in before), default=0.0)
        T = _shift(number(t, "z", where, default=start, lo=-5000, hi=5000))
    working = flag(t, "working", where)
    if shape == "mesh":
        mesh = mesh_file(t, where, folder)
        length = float(mesh.bounds[1, 2] - mesh.bounds[0, 2])
        return BodySolid(name, shape, T, length, mesh=mesh, working=working)
    length = number(t, "length", where, lo=0.1, hi=5000)
    if shape == "box":
        return BodySolid(name, shape, T, length, size=numbers(t, "size", 2, where, lo=0.1, hi=5000), working=working)
    radius = number(t, "radius", where, lo=0.05, hi=2000)
    if shape == "cylinder":
        return BodySolid(name, shape, T, length, radius, working=working)
    tip = number(t, "tip_radius", where, default=0.0, lo=0.0, hi=2000)
    return BodySolid(name, shape, T, length, radius, tip, working=working)


def check_reach(solids, tcp: np.ndarray, tool: str, where: str) -> None:
    """InputError unless the solids reach from the flange (z = 0) to the TCP without a gap along the
    flange's z, their tip (the farthest point along the TCP's z) at the TCP, which lies on the working end."""
    tol = REACH_TOLERANCE_MM
    p, a = tcp[:3, 3], tcp[:3, 2]
    far = max(s.support(a) for s in solids)
    tip = float(p @ a)
    if far < tip - tol:
        raise InputError(
            f"{where}: the body of tool {tool!r} stops {tip - far:.1f} mm short of the TCP (it reaches {far:.1f} mm "
            f"along the tool's z, the TCP is at {tip:.1f} mm): model the working end (nozzle, pen tip, cutter) "
            "as a solid of [[tool.body]] down to the TCP"
        )
    if far > tip + tol:
        raise InputError(
            f"{where}: the body of tool {tool!r} sticks out {far - tip:.1f} mm past the TCP (it reaches {far:.1f} mm "
            f"along the tool's z, the TCP is at {tip:.1f} mm): the TCP is the tip of the working end"
        )
    up = np.array([0.0, 0.0, 1.0])
    spans = sorted((-s.support(-up), s.support(up), s.name) for s in solids)
    if abs(spans[0][0]) > tol:
        side = "starts" if spans[0][0] > 0 else "reaches"
        where_to = "from the flange" if spans[0][0] > 0 else "behind the flange (into the wrist)"
        raise InputError(
            f"{where}: the body of tool {tool!r} {side} {abs(spans[0][0]):.1f} mm {where_to}: "
            "it must reach from the flange (z = 0) to the TCP"
        )
    reach, last = spans[0][1], spans[0][2]
    for lo, hi, name in spans[1:]:
        if lo > reach + tol:
            raise InputError(
                f"{where}: the body of tool {tool!r} leaves a gap at z {reach:.1f}..{lo:.1f} mm between "
                f"{last!r} and {name!r}: the solids must join from the flange to the TCP"
            )
        if hi > reach:
            reach, last = hi, name
    gap = min(_distance_to(s, p) for s in solids if s.working)
    if gap > tol:
        raise InputError(
            f"{where}: the TCP of tool {tool!r} lies {gap:.1f} mm from its working end "
            f"({', '.join(s.name for s in solids if s.working)}): the TCP is the working end's tip"
        )


def _distance_to(solid: BodySolid, point: np.ndarray) -> float:
    """Distance (mm) of a point in the flange frame from the solid (0 inside)."""
    geom, offset = solid.fcl_geometry()
    T = solid.T @ offset
    obj = fcl.CollisionObject(geom, fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3])))
    probe = fcl.CollisionObject(fcl.Sphere(1e-6), fcl.Transform(np.eye(3), np.asarray(point, dtype=float)))
    return max(0.0, float(fcl.distance(obj, probe, fcl.DistanceRequest(), fcl.DistanceResult())))


def body_volume(solids) -> tuple[float, np.ndarray]:
    """The body's volume (mm^3, solids summed) and centroid (3,) mm in the flange frame."""
    parts = [s.volume() for s in solids]
    v = sum(p[0] for p in parts)
    return v, sum(p[0] * p[1] for p in parts) / max(v, 1e-12)


def body_length(solids) -> float:
    """How far (mm) the body reaches along the flange's z."""
    return max(s.support(np.array([0.0, 0.0, 1.0])) for s in solids)
