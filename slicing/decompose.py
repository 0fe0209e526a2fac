"""Multi-axis decomposition (Paper IV §5 (1)-(3)): base face, slice skeleton, support-free subparts.

Part frame: the base face (the largest planar face with the part on one side) lies on z = 0,
centred on the origin, z along the first build direction. The skeleton is traced on slices
along z: connected cross-section components linked between neighbouring layers; an event is
a layer where components split or merge, or where the section grows beyond the previous one
by more than the overhang limit allows (a slope flatter than `limit_deg` from vertical).
The part is cut at event heights into slabs; a slab's material above the footprint of what is
below stays a vertical subpart, the rest (overhangs) become subparts grown sideways from it,
each with the build direction, among the candidates it can rest on, of least overhang.
"""

from __future__ import annotations

from dataclasses import dataclass

import manifold3d as m3
import networkx as nx
import numpy as np
import shapely
import trimesh

from robot.exceptions import InputError
from slicing.crosssection import from_manifold, from_shapely, to_manifold, to_shapely
from slicing.layers import layer_frame

_H = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
#: Build directions tried for overhanging subparts: the horizontals, then each tilted 45 degrees up
#: (within a five-axis head's reach); +z is the vertical parts' direction.
CANDIDATES = np.vstack([_H, (_H + [0, 0, 1.0]) / np.sqrt(2.0)])


def base_face(mesh: trimesh.Trimesh, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray, float]:
    """(outward normal (3,), area-weighted centre (3,), area mm^2) of the largest planar face
    (coplanar facets merged) whose plane has the whole part on one side (Paper IV §5 (2))."""
    facets = list(mesh.facets)
    in_facet = np.zeros(len(mesh.faces), dtype=bool)
    if facets:
        in_facet[np.concatenate(facets)] = True
    singles = np.flatnonzero(~in_facet)
    # the candidate faces: trimesh's facets (coplanar neighbours), then every other triangle alone
    owner = np.empty(len(mesh.faces), dtype=np.int64)
    if facets:
        owner[np.concatenate(facets)] = np.repeat(np.arange(len(facets)), [len(f) for f in facets])
    owner[singles] = len(facets) + np.arange(len(singles))
    normal = np.vstack([np.reshape(mesh.facets_normal, (-1, 3)), mesh.face_normals[singles]])
    area = np.concatenate([np.asarray(mesh.facets_area, dtype=float), mesh.area_faces[singles]])
    moment = np.zeros((len(area), 3))
    np.add.at(moment, owner, mesh.triangles_center * mesh.area_faces[:, None])
    centre = moment / area[:, None]
    scale = max(float(np.ptp(mesh.vertices, axis=0).max()), 1.0)
    # the whole part on the inner side: its convex hull's vertices are the extremes of any plane test
    hull = mesh.convex_hull.vertices
    outside = (hull @ normal.T - np.sum(centre * normal, axis=1)).max(axis=0)
    ok = np.flatnonzero(outside <= tol * scale)
    if not ok.size:
        raise InputError("the part has no planar face it can stand on")
    # the most area; among equal areas (1%) the most stable: centre of mass nearest the face
    near = ok[area[ok] >= 0.99 * area[ok].max()]
    height = np.sum((centre[near] - mesh.center_mass) * normal[near], axis=1)
    k = near[np.lexsort((-area[near], height))[0]]
    return normal[k], centre[k], float(area[k])


def to_part_frame(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, np.ndarray]:
    """The mesh moved so that its base face lies on z = 0, centred on the origin: (mesh, T_part_mesh)."""
    n, c, _ = base_face(mesh)
    F = layer_frame(-n)  # rows u, v, build direction (= -outward normal of the base)
    T = np.eye(4)
    T[:3, :3] = F
    T[:3, 3] = -F @ c
    out = mesh.copy()
    out.apply_transform(T)
    return out, T


@dataclass(frozen=True)
class Skeleton:
    """Slice skeleton: graph nodes (layer, component) with 'z', 'area', 'centroid'; events as (z, kind)."""

    graph: nx.Graph
    events: list
    step: float


def skeleton(mesh: trimesh.Trimesh, step: float, limit_deg: float = 45.0) -> Skeleton:
    """Trace components layer to layer along +z (part frame): split/merge events from the slices,
    overhang events where a connected region of overhanging facets begins (measured on the mesh)."""
    man = to_manifold(mesh)
    lo, hi = np.asarray(man.bounding_box()).reshape(2, 3)[:, 2]
    zs = np.arange(lo + step / 2, hi, step)
    vz = np.unique(np.round(mesh.vertices[:, 2], 9))
    g = nx.Graph()
    events = []
    prev, prev_ids = None, []
    for k, z in enumerate(zs):
        region = to_shapely(man.slice(float(z)))
        comps = list(region.geoms)
        ids = []
        for i, c in enumerate(comps):
            g.add_node((k, i), z=float(z), area=float(c.area), centroid=(c.centroid.x, c.centroid.y))
            ids.append((k, i))
        if prev is not None:
            links = 0
            for i, c in enumerate(comps):
                for j, p in enumerate(prev.geoms):
                    if c.intersects(p):
                        g.add_edge((k, i), prev_ids[j])
                        links += 1
            degrees_up = [sum(1 for n in g.neighbors(pid) if n[0] == k) for pid in prev_ids]
            degrees_down = [sum(1 for n in g.neighbors(cid) if n[0] == k - 1) for cid in ids]
            # the topology changes at a vertex between the two slices: where pieces part going up
            # it is the lowest vertex there, where they join the highest
            between = vz[(vz > z - step) & (vz <= z)]
            if any(d > 1 for d in degrees_up):
                events.append((float(between.min()) if between.size else float(z - step / 2), "split"))
            elif any(d > 1 for d in degrees_down):
                events.append((float(between.max()) if between.size else float(z - step / 2), "merge"))
        prev, prev_ids = region, ids
    events += [(z, "overhang") for z, _, _ in overhang_regions(mesh, (0.0, 0.0, 1.0), limit_deg)]
    events.sort()
    uniq = []
    for z, kind in events:
        if not uniq or abs(uniq[-1][0] - z) > 1e-9:
            uniq.append((z, kind))
    return Skeleton(g, uniq, step)


@dataclass
class Subpart:
    """One subpart: its mesh (part frame, mm), unit build direction (3,) and a name."""

    index: int
    mesh: trimesh.Trimesh
    direction: np.ndarray
    name: str

    @property
    def volume(self) -> float:
        return float(self.mesh.volume)

    @property
    def undercut_area(self) -> float:
        """Area (mm^2) of faces turned away from a tool coming along the build direction (not the
        face it rests on): machining them needs another approach (Paper IV §5 (5) flags them)."""
        d = self.direction / np.linalg.norm(self.direction)
        h = self.mesh.vertices[self.mesh.faces] @ d
        resting = np.abs(h - h.min()).max(axis=1) < 1e-6
        away = self.mesh.face_normals @ d < -0.1
        return float(self.mesh.area_faces[away & ~resting].sum())


def _overhang_mask(mesh: trimesh.Trimesh, d: np.ndarray, limit_deg: float) -> np.ndarray:
    n = mesh.face_normals
    h = mesh.vertices[mesh.faces] @ d
    bottom = h.min()
    down = n @ d < -np.sin(np.radians(limit_deg)) + 1e-12
    resting = (np.abs(h - bottom).max(axis=1) < 1e-6 * max(1.0, abs(bottom)) + 1e-6) & (n @ d < -1 + 1e-6)
    return down & ~resting


def overhang_regions(mesh: trimesh.Trimesh, direction=(0.0, 0.0, 1.0), limit_deg: float = 45.0):
    """Connected regions of overhanging facets: [(start height, footprint, end height)] (heights along
    the direction, mm), the footprint a shapely (Multi)Polygon of the region's facets projected
    onto the plane across the direction (layer_frame(direction) u, v coordinates)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    mask = _overhang_mask(mesh, d, limit_deg)
    if not mask.any():
        return []
    faces = np.flatnonzero(mask)
    adj = mesh.face_adjacency
    keep = mask[adj[:, 0]] & mask[adj[:, 1]]
    comps = trimesh.graph.connected_components(adj[keep], nodes=faces, min_len=1)
    F = layer_frame(d)
    tri = mesh.vertices[mesh.faces]
    out = []
    for c in comps:
        t = tri[c]
        uv = np.stack([t @ F[0], t @ F[1]], axis=-1)
        foot = shapely.union_all(shapely.polygons(uv)).buffer(0)
        h = t @ d
        out.append((float(h.min()), foot, float(h.max())))
    return sorted(out, key=lambda r: r[0])


def overhang_area(mesh: trimesh.Trimesh, direction, limit_deg: float = 45.0, tol: float = 1e-6) -> float:
    """Area (mm^2) of faces that need support when built along `direction`: faces whose normal
    points down (against the direction) by more than 90 - limit degrees, not counting the faces
    the part rests on (those at its lowest level along the direction)."""
    d = np.asarray(direction, dtype=float)
    return float(mesh.area_faces[_overhang_mask(mesh, d / np.linalg.norm(d), limit_deg)].sum())


def _pieces(man: m3.Manifold) -> list[m3.Manifold]:
    return [p for p in man.decompose() if p.volume() > 1e-6]


def _rests_on(a: m3.Manifold, b: m3.Manifold, d: np.ndarray, eps: float = 1e-3) -> bool:
    """Does a rest on b along d: a moved back by eps along d overlaps b?"""
    moved = a.translate(tuple(-eps * d))
    return (moved ^ b).volume() > 1e-9 * max(1.0, a.volume())


def decompose(
    mesh: trimesh.Trimesh, limit_deg: float = 45.0, step: float | None = None
) -> tuple[list[Subpart], Skeleton]:
    """Subparts of a part-frame mesh (base on z = 0): see the module doc.

    Cuts at every event height; above an overhang event, the material over the overhanging
    facets' footprint is a separate subpart, built sideways from what supports it.
    """
    man = to_manifold(mesh)
    lo, hi = np.asarray(man.bounding_box()).reshape(2, 3)
    height = hi[2] - lo[2]
    step = float(step or max(height / 200.0, 0.25))
    sk = skeleton(mesh, step, limit_deg)
    regions = overhang_regions(mesh, (0.0, 0.0, 1.0), limit_deg)
    # overhang cuts go a hair below the region's start, so a tessellation's rounding cannot leave a
    # sliver of the overhanging facets in the slab below (what moves up is supported anyway)
    delta = min(0.05, 0.05 * step)
    cuts = sorted(
        {
            round(z - (delta if kind == "overhang" else 0.0), 9)
            for z, kind in sk.events
            if lo[2] + 1e-6 < z < hi[2] - 1e-6
        }
    )
    regions = [(z - delta, foot, z_end) for z, foot, z_end in regions]
    slabs, rest = [], man
    for z in cuts:
        below = rest.trim_by_plane((0.0, 0.0, -1.0), -z)  # keep z <= cut
        rest = rest.trim_by_plane((0.0, 0.0, 1.0), z)
        if below.volume() > 1e-6:
            slabs.append((below, z))
    if rest.volume() > 1e-6:
        slabs.append((rest, hi[2]))
    parts: list[tuple[m3.Manifold, np.ndarray, str]] = []
    F = layer_frame((0.0, 0.0, 1.0))
    for s_idx, (slab, top) in enumerate(slabs):
        z0 = float(np.asarray(slab.bounding_box()).reshape(2, 3)[0, 2])
        # overhang regions that begin at or below this slab's bottom and reach into it: the
        # material above them is free (it has nothing under it within the overhang limit)
        feet = [
            foot
            for z, foot, z_end in regions
            if not foot.is_empty and z <= z0 + 1e-6 and (z_end > z0 + 1e-6 or abs(z - z0) <= 1e-6)
        ]
        free = m3.Manifold()
        if feet and s_idx > 0:
            # grown a little, so facets on the footprint's jagged edge fall inside it
            foot = shapely.union_all(feet).buffer(max(1e-3, 0.01 * step), join_style="mitre")
            prism = m3.Manifold.extrude(from_shapely(foot), top - z0 + 2.0).translate((0.0, 0.0, z0 - 1.0))
            prism = prism.transform(np.hstack([F.T, np.zeros((3, 1))]).tolist())  # (u, v) back to x, y
            free = slab ^ prism
        supported = slab - free if free.volume() > 1e-9 else slab
        for k, sp in enumerate(_pieces(supported)):
            parts.append((sp, np.array([0.0, 0.0, 1.0]), f"slab{s_idx}.{k}"))
        for k, fp in enumerate(_pieces(free)):
            fmesh = from_manifold(fp)
            # the fixed candidates and the piece's own principal axis (its skeleton branch), both ways
            v = fmesh.vertices - fmesh.vertices.mean(axis=0)
            axis = np.linalg.svd(v, full_matrices=False)[2][0]
            pool = np.vstack([CANDIDATES, axis, -axis])
            cands = [d for d in pool if d[2] >= -1e-9 and any(_rests_on(fp, p, d) for p, _, _ in parts)]
            # least overhang; then horizontal before tilted, then a fixed order
            best = min(
                cands or list(CANDIDATES),
                key=lambda d: (
                    round(overhang_area(fmesh, d, limit_deg), 6),
                    round(abs(d[2]), 9),
                    tuple(np.round(-d, 9)),
                ),
            )
            parts.append((fp, best, f"overhang{s_idx}.{k}"))
    subparts = [Subpart(i, from_manifold(p), d, name) for i, (p, d, name) in enumerate(parts)]
    return subparts, sk


def precedence(subparts: list[Subpart]) -> nx.DiGraph:
    """A -> B where B rests on A along B's build direction (B is built on A)."""
    g = nx.DiGraph()
    mans = [to_manifold(s.mesh) for s in subparts]
    for s in subparts:
        g.add_node(s.index, name=s.name, direction=tuple(float(v) for v in s.direction))
    for b in subparts:
        for a in subparts:
            if a.index != b.index and _rests_on(mans[b.index], mans[a.index], b.direction):
                g.add_edge(a.index, b.index)
    return g


def adjacency(subparts: list[Subpart], gap: float = 1e-3) -> nx.Graph:
    """Subparts that share a face (touch within `gap` mm)."""
    g = nx.Graph()
    mans = [to_manifold(s.mesh) for s in subparts]
    g.add_nodes_from(range(len(subparts)))
    for i in range(len(mans)):
        for j in range(i + 1, len(mans)):
            if mans[i].min_gap(mans[j], 10 * gap) <= gap:
                g.add_edge(i, j)
    return g


def check_support_free(subparts: list[Subpart], limit_deg: float = 45.0, tol_mm2: float = 1e-3) -> list[str]:
    """One message per subpart that still needs support along its direction (empty when all are support-free)."""
    out = []
    for s in subparts:
        a = overhang_area(s.mesh, s.direction, limit_deg)
        if a > tol_mm2:
            lo, hi = s.mesh.bounds
            out.append(
                f"subpart {s.index} ({s.name}) needs support along {np.round(s.direction, 3).tolist()}: "
                f"{a:.1f} mm^2 overhang in x {lo[0]:.1f}..{hi[0]:.1f}, y {lo[1]:.1f}..{hi[1]:.1f}, "
                f"z {lo[2]:.1f}..{hi[2]:.1f} mm"
            )
    return out
