"""Planar sections of a closed, oriented triangle mesh at many heights in one vectorised pass.

The mesh is given in the slicing frame (z along the slicing direction). A vertex is *below*
plane k when its z is strictly less than the plane's height (a vertex on the plane counts as
above: the section is the limit from just below, and every triangle is cut by a whole
segment or not at all). Between two consecutive vertex heights every plane cuts the same
triangles through the same edges, so the planes fall into *bands* of identical topology:
the rings are found once per band and only their coordinates are computed per layer.

A triangle cut by a plane has one vertex alone on its side; its segment runs between the
two edges at that vertex, directed so that the solid lies on its left (outer boundaries
run counter-clockwise, holes clockwise, seen from +z). The segment that leaves through an
edge is followed by the segment that enters through the same edge in the neighbouring
triangle: segments join into rings by the ids of the (edge, band) crossings at their ends,
never by comparing coordinates. The rings are the cycles of that successor permutation,
ordered by a ruling-set list ranking (rulers walk to the next ruler, then the rulers are
ranked by pointer jumping), so no Python loop runs per segment.
"""

from __future__ import annotations

import os
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Iterator

import numpy as np
import shapely
from shapely import GeometryType

from robot.exceptions import InputError
from slicing.ranges import concat_ranges

#: Band-crossings (segments of one band, counted once per band) handled in one topology pass.
BAND_CHUNK = 1_000_000
#: Ring vertices (over all layers) turned into polygons in one output chunk.
VERTEX_CHUNK = 1_000_000
#: Two triangles whose unit normals differ by less than this (sine of the angle, scaled by the
#: sine of their tilt from the slicing plane) are coplanar: a ring vertex on the edge between
#: them lies on the chord of its neighbours and is dropped (the two triangles of a wall quad cut
#: its diagonal there).
COPLANAR = 1e-12


@dataclass(frozen=True)
class _Edges:
    """The mesh's undirected edges: id (T,3) of the edge from corner c to corner c+1, end points (E,2),
    the two triangles on each edge (E,2)."""

    of_corner: np.ndarray
    ends: np.ndarray
    faces: np.ndarray


def mesh_edges(faces: np.ndarray, n_vertices: int) -> _Edges:
    """Edge ids of a closed 2-manifold's triangles (int32); InputError when an edge is not shared by exactly two."""
    a = faces.reshape(-1)
    b = faces[:, [1, 2, 0]].reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo.astype(np.int64)
    key *= n_vertices
    key += hi
    shift = max(len(a) - 1, 1).bit_length()
    if (n_vertices * n_vertices) << shift < 2**63:  # the half-edge index packed below the key: one value sort
        key <<= shift
        key |= np.arange(len(a))
        ks = np.sort(key)
        order = ks & ((1 << shift) - 1)
        ks >>= shift
    else:  # (the two half-edges of an edge in either order: coplanar_edges reads its faces symmetrically)
        order = np.argsort(key)
        ks = key[order]
    # closed 2-manifold: every key occurs exactly twice, so sorted keys pair up as (0,1), (2,3), ...
    if len(ks) % 2 or np.any(ks[0::2] != ks[1::2]) or np.any(ks[1:-1:2] == ks[2::2]):
        raise InputError("the mesh is not a closed 2-manifold: an edge is not shared by exactly two triangles")
    del key, ks
    eid = np.empty(len(order), dtype=np.int32)
    eid[order] = np.arange(len(order), dtype=np.int32) >> 1
    first = order[0::2]
    ends = np.column_stack([lo[first], hi[first]])
    return _Edges(eid.reshape(-1, 3), ends, (order // 3).astype(np.int32).reshape(-1, 2))


def coplanar_edges(vertices: np.ndarray, faces: np.ndarray, edges: _Edges, which: np.ndarray) -> np.ndarray:
    """(E,) True where the two triangles on an edge of `which` (edge ids) lie in one plane, facing the
    same way (COPLANAR); False for the other edges.

    With n1, n2 the triangles' (unnormalised) normals: |n1 x n2| <= COPLANAR |n1| |n2| sin(tilt),
    squared so that no root is taken; tilt is the smaller of the normals' angles from the slicing
    axis (a nearly horizontal face's cut lines turn with tiny bends, so it must be flatter to count)."""
    out = np.zeros(len(edges.ends), dtype=bool)
    if len(which) == 0:
        return out

    def normals(f: np.ndarray) -> np.ndarray:
        p = np.take(vertices, np.take(faces, f, axis=0), axis=0)  # (K,3,3) (np.take: a flat gather per row)
        return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])

    n1, n2 = normals(edges.faces[which, 0]), normals(edges.faces[which, 1])
    sine2 = np.einsum("ij,ij->i", *(2 * [np.cross(n1, n2)]))
    tilt12 = np.einsum("ij,ij->i", n2, n2) * (n1[:, 0] ** 2 + n1[:, 1] ** 2)  # |n1|^2 |n2|^2 sin^2(tilt of n1)
    tilt21 = np.einsum("ij,ij->i", n1, n1) * (n2[:, 0] ** 2 + n2[:, 1] ** 2)
    bound2 = (COPLANAR * COPLANAR) * np.minimum(tilt12, tilt21)
    out[which] = (np.einsum("ij,ij->i", n1, n2) > 0) & (sine2 <= bound2)
    return out


def _hash_bits(n: int) -> np.ndarray:
    """Six well-mixed bits per index 0..n-1 (Fibonacci hashing): a deterministic sparse sample."""
    with np.errstate(over="ignore"):
        return ((np.arange(n, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(58)).astype(np.uint8)


def cycle_order(nxt: np.ndarray, key: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The cycles of a permutation, each in traversal order: (order (n,), ptr (C+1,)).

    Cycle c is order[ptr[c]:ptr[c+1]], with order[i+1] = nxt[order[i]] inside it. Rulers (a
    hashed 1/64 sample, then 1/8, then every node left, so every cycle gets one) walk forward
    in lock step to the next ruler; the rulers' own cycles are ranked by pointer jumping. With
    `key` (n,) the cycles come in ascending key of their first node (ties in the order without).
    """
    n = len(nxt)
    if n and (nxt.min() < 0 or nxt.max() >= n or np.any(np.bincount(nxt, minlength=n) != 1)):
        raise ValueError("cycle_order: nxt is not a permutation (a walk could not end)")
    return _cycles(nxt, key)


def _cycles(nxt: np.ndarray, key: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """cycle_order of a checked permutation."""
    n = len(nxt)
    if n == 0:
        return np.empty(0, dtype=np.int64), np.zeros(1, dtype=np.int64)
    bits = _hash_bits(n)
    # mark: -1 until reached; then (ruler id << 32) + steps from that ruler (a ruler: its id, 0 steps)
    mark = np.full(n, -1, dtype=np.int64)
    rn = np.empty(n, dtype=np.int64)  # each ruler's next ruler along its cycle
    gap = np.empty(n, dtype=np.int64)  # and the nodes from it to that one
    node = np.empty(n, dtype=np.int64)  # each ruler's node
    count = 0
    for mask in (63, 7, 0):
        free = mark < 0
        new = np.flatnonzero(free & ((bits & np.uint8(mask)) == 0))
        if len(new) == 0:
            continue
        who = np.arange(count, count + len(new))
        node[who] = new
        mark[new] = who << 32
        cur, step, tag = nxt[new], 1, who << 32
        while len(cur):  # every walker advances one node; it stops on reaching a ruler
            m = mark[cur]
            stop = m >= 0
            if stop.any():  # (the long walks' last steps mostly stop none: no compaction then)
                rn[who[stop]], gap[who[stop]] = m[stop] >> 32, step
                go = ~stop
                cur, who, tag = cur[go], who[go], tag[go]
            mark[cur] = tag + step
            cur = nxt[cur]
            step += 1
        count += len(new)
    rn, gap = rn[:count], gap[:count]
    owner, offset = mark >> 32, mark & 0xFFFFFFFF
    # each ruler's cycle head (its smallest ruler id), by min-propagation with pointer doubling
    head, jump = np.arange(count), rn.copy()
    while True:
        lower = np.minimum(head, head[jump])
        if np.array_equal(lower, head):
            break
        head, jump = lower, jump[jump]
    # suffix sums of the gaps along each cycle cut just before its head (Wyllie's list ranking)
    suffix = np.append(gap, 0)
    jump = np.append(np.where(rn == head, count, rn), count)  # count: the sentinel end
    while np.any(jump[:-1] != count):
        suffix = suffix + suffix[jump]
        jump = jump[jump]
    suffix = suffix[:-1]
    heads = np.flatnonzero(head == np.arange(count))
    cycle = np.searchsorted(heads, head)  # each ruler's cycle, in head order
    if key is not None:  # the cycles by their head node's key, stably
        by_key = np.argsort(key[node[heads]], kind="stable")
        heads = heads[by_key]
        rank = np.empty_like(by_key)
        rank[by_key] = np.arange(len(by_key))
        cycle = rank[cycle]
    length = suffix[heads]
    ptr = np.concatenate([[0], np.cumsum(length)])
    position = length[cycle] - suffix  # steps from the head to each ruler
    order = np.empty(n, dtype=np.int64)
    order[(ptr[cycle] + position)[owner] + offset] = np.arange(n)
    return order, ptr


def _group_lists(lo: np.ndarray, hi: np.ndarray, groups: list[tuple[int, int]]) -> list[np.ndarray]:
    """For each band group (first band, end band): the items (int32) whose band ranges [lo, hi) meet it,
    ascending; an item spanning several groups is listed in each, an empty range in none."""
    group_of_band = np.repeat(np.arange(len(groups), dtype=np.int32), [g1 - g0 for g0, g1 in groups])
    item = np.flatnonzero(lo < hi).astype(np.int32)
    g_lo, g_hi = group_of_band[lo[item]], group_of_band[hi[item] - 1]
    count = g_hi - g_lo + 1
    group = concat_ranges(g_lo, count).astype(np.int16 if len(groups) < 2**15 else np.int32)  # radix sort
    item = np.repeat(item, count)
    order = np.argsort(group, kind="stable")
    ptr = np.searchsorted(group[order], np.arange(len(groups) + 1))
    item = item[order]
    return [item[i:j] for i, j in zip(ptr[:-1], ptr[1:])]


@dataclass(frozen=True)
class _Lines:
    """The mesh edges that planes cross, as lines in z: at plane height z, crossing k is the
    point base[k] + (z - z0[k]) * slope[k] (mm; slope is the edge's xy direction per mm of z)."""

    base: np.ndarray  # (K,2)
    z0: np.ndarray  # (K,)
    slope: np.ndarray  # (K,2)

    def take(self, k: np.ndarray) -> _Lines:
        """The lines of crossings k, in that order."""
        return _Lines(np.take(self.base, k, axis=0), np.take(self.z0, k), np.take(self.slope, k, axis=0))

    def at(self, k: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(N,2) the points of crossings k (N,) at heights z (N,), mm."""
        out = np.take(self.slope, k, axis=0)
        out *= (z - np.take(self.z0, k))[:, None]
        out += np.take(self.base, k, axis=0)
        return out


@dataclass
class _Band:
    """The rings of a group of bands: their vertices (edge crossings) in ring order, and the layout
    of each band's MultiPolygon (rings of a polygon together, outer ring first)."""

    mid_xy: np.ndarray  # (V,2) the ring vertices at their band's middle layer (mm), ring by ring, closed
    line: _Lines | None  # (V) the edge each ring vertex slides along (None: every band has one layer)
    ring_ptr: np.ndarray  # (R+1,) ring vertex offsets into mid_xy (and line); each ring repeats its first
    ring_band: np.ndarray  # (R,) band of each ring (within the group, ascending)
    poly_ptr: np.ndarray  # (P+1,) ring offsets of each polygon
    band_poly_ptr: np.ndarray  # (B+1,) polygon offsets of each band
    bad: np.ndarray  # (B,) bands whose rings do not nest (self-intersecting mesh): no layout


class Sections:
    """Sections of one mesh (slicing frame, mm) at ascending plane heights `z` (mm)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, z: np.ndarray):
        v = np.ascontiguousarray(vertices, dtype=float)
        if 3 * len(faces) >= 2**31 or len(v) >= 2**31:
            raise InputError(
                f"the mesh has {len(faces):,} triangles and {len(v):,} vertices: too many to slice "
                f"(limit {2**31 // 3 - 1:,} triangles)"
            )
        f = np.ascontiguousarray(faces, dtype=np.int32)  # the per-triangle, segment and edge indices: int32
        self.z = np.asarray(z, dtype=float)
        with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
            # the edges (a sort) on the second thread while this one finds the bands and the phases' ranges
            edges_job = pool.submit(mesh_edges, f, len(v))
            level = np.searchsorted(self.z, v[:, 2], side="right")  # planes at or below each vertex
            # bands: runs of planes with no vertex height between them, by their first plane
            starts = np.zeros(len(self.z) + 1, dtype=bool)
            starts[level] = True
            starts[0], starts[-1] = True, False
            self.band_start = np.flatnonzero(starts)
            # vertex below band j iff j >= vband: the bands that start below the vertex's level
            vband = np.concatenate([[0], np.cumsum(starts[:-1], dtype=np.int32)])[level]
            self.band_size = np.diff(np.append(self.band_start, len(self.z)))  # layers in each band
            self.band_of_layer = np.searchsorted(self.band_start, np.arange(len(self.z)), side="right") - 1
            b0, b1, b2 = (vband[f[:, c]] for c in range(3))
            lo01, hi01 = np.minimum(b0, b1), np.maximum(b0, b1)
            lo, hi = np.minimum(lo01, b2), np.maximum(hi01, b2)
            mid = b0 + b1 + b2 - lo - hi
            # the corners of the lowest and the highest vertex (the first of equals, as argmin and argmax)
            j_lo = np.where(b2 < lo01, 2, b1 < b0).astype(np.int32)
            j_hi = np.where(b2 > hi01, 2, b1 > b0).astype(np.int32)
            # phase A, bands [lo, mid): the lowest vertex alone below; from the edge into it to the edge out
            # phase B, bands [mid, hi): the highest vertex alone above; from the edge out of it to the edge in
            # interleaved per triangle (A, B), so that neighbouring triangles' segments stay near in memory
            self.seg_lo = np.column_stack([lo, mid]).reshape(-1)
            self.seg_hi = np.column_stack([mid, hi]).reshape(-1)
            corner = np.arange(0, 3 * len(f), 3, dtype=np.int32)  # flat index of each triangle's corner 0
            del b0, b1, b2, lo01, hi01, lo, hi, mid
            self.groups = self.band_groups()
            phases = _group_lists(self.seg_lo, self.seg_hi, self.groups)
            edges = edges_job.result()
            # dropping the vertex on a coplanar edge pays where the edge is cut by several layers
            flat_job = pool.submit(self._flat, v, f, edges, level)
            e = edges.of_corner.reshape(-1)
            self.seg_in = np.column_stack([e[corner + (j_lo + 2) % 3], e[corner + j_hi]]).reshape(-1)
            self.seg_out = np.column_stack([e[corner + j_lo], e[corner + (j_hi + 2) % 3]]).reshape(-1)
            del j_lo, j_hi, corner, e
            eb = vband[edges.ends]
            self.edge_lo, self.edge_hi = np.minimum(eb[:, 0], eb[:, 1]), np.maximum(eb[:, 0], eb[:, 1])
            edges_job = pool.submit(_group_lists, self.edge_lo, self.edge_hi, self.groups)
            # the edges crossed by a plane (their ends in different bands: never horizontal), as lines in z
            crossed = np.flatnonzero(self.edge_lo < self.edge_hi)
            self.crossing = np.full(len(self.edge_lo), -1, dtype=np.int32)
            self.crossing[crossed] = np.arange(len(crossed), dtype=np.int32)
            vu, vw = np.take(v, edges.ends[crossed, 0], axis=0), np.take(v, edges.ends[crossed, 1], axis=0)
            vw -= vu
            self.lines = _Lines(np.ascontiguousarray(vu[:, :2]), vu[:, 2].copy(), vw[:, :2] / vw[:, 2:])
            self.flat = flat_job.result()
            # each band group's triangle phases and mesh edges (so that its pass reads only its own)
            self.members = list(zip(phases, edges_job.result()))

    @staticmethod
    def _flat(v: np.ndarray, f: np.ndarray, edges: _Edges, level: np.ndarray) -> np.ndarray:
        """coplanar_edges of the edges that two or more planes cut (where dropping their vertices pays)."""
        ends = np.take(level, edges.ends)
        span = np.abs(ends[:, 1] - ends[:, 0])
        return coplanar_edges(v, f, edges, np.flatnonzero(span >= 2))

    def band_groups(self) -> list[tuple[int, int]]:
        """Consecutive bands in groups of about BAND_CHUNK crossings: [(first band, end band)]."""
        nb = len(self.band_start)
        # each triangle phase adds one crossing to every band of its range
        per = np.bincount(self.seg_lo, minlength=nb + 1) - np.bincount(self.seg_hi, minlength=nb + 1)
        total = np.cumsum(per)[:nb]
        group = np.cumsum(total) // BAND_CHUNK
        cuts = np.concatenate([[0], np.flatnonzero(np.diff(group)) + 1, [nb]])
        return list(zip(cuts[:-1].tolist(), cuts[1:].tolist()))

    def rings(self, g0: int, g1: int, phase: np.ndarray, edge: np.ndarray) -> _Band:
        """The rings of bands g0..g1-1, ordered and laid out as polygons; `phase` and `edge` are the
        triangle phases and mesh edges whose band ranges meet g0..g1-1 (self.members)."""
        a = np.maximum(self.seg_lo[phase], g0)
        count = np.minimum(self.seg_hi[phase], g1) - a
        band = concat_ranges(a, count)
        phase = np.repeat(phase, count)
        start, end = self.seg_in[phase], self.seg_out[phase]
        # dense ids of the (edge, band) crossings: edge e is crossed in bands [elo, ehi); an edge outside
        # the group (never, by construction) would read 0 and its crossings collide: refused below
        elo = np.maximum(self.edge_lo[edge], g0)
        ecount = np.minimum(self.edge_hi[edge], g1) - elo
        first = np.zeros(len(self.edge_lo), dtype=np.int64)  # crossing id of edge e in band b: first[e] + b
        first[edge] = np.cumsum(ecount) - ecount - elo
        c_start = first[start] + band
        c_end = first[end] + band
        n = len(start)
        # every crossing starts one segment and ends one (the ids are in [0, n) when the counts agree):
        # then the successors are a permutation (whose cycles are the rings: their walk ends), and
        # conversely; else the mesh is open or misoriented
        seg_of = np.full(n, -1, dtype=np.int64)
        closed = int(ecount.sum()) == n
        try:
            seg_of[c_start] = np.arange(n)
            nxt = seg_of[c_end]
        except IndexError:  # (an edge outside the group: never, by construction)
            closed = False
        if closed and n:
            seen = np.zeros(n, dtype=bool)
            seen[nxt] = True
            closed = nxt.min() >= 0 and bool(seen.all())  # (-1: a crossing that no segment starts)
        if not closed:
            raise InputError("the mesh is not a closed, consistently oriented surface: a section does not close")
        del a, count, phase, end, first, c_start, c_end, seg_of  # freed before the walk's own arrays
        order, ptr = _cycles(nxt, band)  # rings band by band (within a band in cycle order)
        del nxt
        ring_band = band[order[ptr[:-1]]] - g0
        length = np.diff(ptr)
        # ring vertices where two coplanar triangles meet lie on their neighbours' chord: dropped
        edge = start[order]
        keep = ~self.flat[edge]
        kept = np.add.reduceat(keep, ptr[:-1], dtype=np.int64) if n else length
        ring_ok = kept >= 3
        keep &= np.repeat(ring_ok, length)
        ring_ptr = np.concatenate([[0], np.cumsum(kept[ring_ok])])
        return self._layout(self.crossing[edge[keep]], ring_ptr, ring_band[ring_ok], g0, g1)

    def _band_mid(self, g0: int, g1: int) -> np.ndarray:
        """The middle layer of each band g0..g1-1 (the band's rings are laid out there)."""
        return self.band_start[g0:g1] + (self.band_size[g0:g1] - 1) // 2

    def _layout(self, vertex: np.ndarray, ring_ptr, ring_band, g0: int, g1: int) -> _Band:
        """Group each band's rings into polygons by orientation (outer rings counter-clockwise) and
        nesting (a hole belongs to the smallest outer ring around it), at the band's middle layer
        (the topology is the same at every layer of a band)."""
        nr = len(ring_band)
        p = self.lines.at(vertex, np.repeat(self.z[self._band_mid(g0, g1)[ring_band]], np.diff(ring_ptr)))
        # shoelace, signed: the sum of x_i y_i+1 - x_i+1 y_i along each ring (its last vertex's next: its first)
        x, y = p[:, 0], p[:, 1]
        cross = np.empty(len(p))
        cross[:-1] = x[:-1] * y[1:] - x[1:] * y[:-1]
        last, first = ring_ptr[1:] - 1, ring_ptr[:-1]
        cross[last] = x[last] * y[first] - x[first] * y[last]
        area = 0.5 * np.add.reduceat(cross, first) if nr else np.zeros(0)
        outer = area > 0
        nb = g1 - g0
        bad = np.zeros(nb, dtype=bool)
        home = np.where(outer, np.arange(nr), -1)  # the outer ring each ring belongs to
        holes = np.flatnonzero(~outer)
        n_out = np.bincount(ring_band[outer], minlength=nb)
        single = holes[n_out[ring_band[holes]] == 1]
        if single.size:
            outers = np.flatnonzero(outer)
            home[single] = outers[np.searchsorted(ring_band[outers], ring_band[single])]
        nested = holes[n_out[ring_band[holes]] > 1]
        if nested.size:
            home[nested] = self._container(p, ring_ptr, ring_band, outer, area, nested)
        bad[ring_band[home < 0]] = True  # a hole with no outer ring around it: rings cross
        # polygons: each outer ring, then its holes; bands in order
        group_key = np.where(home >= 0, home, np.arange(nr))
        ring_order = np.lexsort((np.arange(nr), ~outer, group_key, ring_band))
        outer_sorted = outer[ring_order]
        poly_of = np.cumsum(outer_sorted) - 1
        valid = (poly_of >= 0) & ~bad[ring_band[ring_order]]
        ring_order = ring_order[valid]
        poly_of = poly_of[valid]
        length = np.diff(ring_ptr)[ring_order] + 1  # closed: the first vertex again
        start = ring_ptr[:-1][ring_order]
        pick = concat_ranges(start, length)
        pick[np.cumsum(length) - 1] = start
        p = np.take(p, pick, axis=0)
        # bands of several layers: the lines in ring order, so that each layer reads them in sequence
        line = self.lines.take(vertex[pick]) if np.any(self.band_size[g0:g1] > 1) else None
        ring_band = ring_band[ring_order]
        ring_ptr = np.concatenate([[0], np.cumsum(length)])
        poly_start = np.flatnonzero(np.diff(np.concatenate([[-1], poly_of])) != 0)
        poly_ptr = np.append(poly_start, len(ring_order))
        poly_band = ring_band[poly_start]
        band_poly_ptr = np.searchsorted(poly_band, np.arange(nb + 1))
        return _Band(p, line, ring_ptr, ring_band, poly_ptr, band_poly_ptr, bad)

    def _container(self, p, ring_ptr, ring_band, outer, area, holes) -> np.ndarray:
        """For each hole ring, the smallest outer ring of its band that contains its first vertex (-1: none)."""
        bands = np.unique(ring_band[holes])
        cand = np.flatnonzero(outer & np.isin(ring_band, bands))
        # the bands side by side (shifted along x by their rank) so that one tree holds them all
        width = float(np.ptp(p[:, 0])) + 1.0
        shift = np.searchsorted(bands, ring_band) * width
        q = p + np.column_stack([shift[np.repeat(np.arange(len(ring_band)), np.diff(ring_ptr))], np.zeros(len(p))])
        rings = shapely.linearrings(
            np.take(q, concat_ranges(ring_ptr[cand], np.diff(ring_ptr)[cand]), axis=0),
            indices=np.repeat(np.arange(len(cand)), np.diff(ring_ptr)[cand]),
        )
        tree = shapely.STRtree(shapely.polygons(rings))
        pts = shapely.points(q[ring_ptr[holes]])
        hole_i, out_i = tree.query(pts, predicate="within")
        found = np.full(len(holes), -1)
        if len(hole_i):
            pick = np.lexsort((area[cand[out_i]], hole_i))  # per hole, the smallest container first
            hole_i, out_i = hole_i[pick], out_i[pick]
            firsts = np.flatnonzero(np.diff(np.concatenate([[-1], hole_i])) != 0)
            found[hole_i[firsts]] = cand[out_i[firsts]]
        return found

    def polygons(self, rings: _Band, g0: int, layers: np.ndarray) -> np.ndarray:
        """MultiPolygons (one per layer index in `layers`, all in bands of `rings`), rings closed."""
        band = self.band_of_layer[layers] - g0
        nvert = np.diff(rings.ring_ptr)
        # each band's rings: r0[j] .. r1[j] - 1
        r0 = rings.poly_ptr[rings.band_poly_ptr[:-1]]
        r1 = rings.poly_ptr[rings.band_poly_ptr[1:]]
        band_rings = r1 - r0
        # every layer's rings, then every ring's vertices, as flat gathers
        lr = concat_ranges(r0[band], band_rings[band])  # ring ids of each layer, layer by layer
        # a band's middle layer reuses the coordinates its rings were laid out with
        mid_layer = layers == self._band_mid(g0, g0 + len(rings.bad))[band]
        if len(lr) == 0:
            pts = rings.mid_xy[:0]
        elif mid_layer.all() and lr[-1] - lr[0] == len(lr) - 1:  # consecutive rings (one layer per band): a view
            pts = rings.mid_xy[rings.ring_ptr[lr[0]] : rings.ring_ptr[lr[-1] + 1]]
        elif mid_layer.all():
            pts = np.take(rings.mid_xy, concat_ranges(rings.ring_ptr[lr], nvert[lr]), axis=0)
        else:
            vi = concat_ranges(rings.ring_ptr[lr], nvert[lr])
            pts = rings.line.at(vi, np.repeat(self.z[np.repeat(layers, band_rings[band])], nvert[lr]))
            at_mid = np.repeat(np.repeat(mid_layer, band_rings[band]), nvert[lr])
            pts[at_mid] = np.take(rings.mid_xy, vi[at_mid], axis=0)
        ring_offsets = np.concatenate([[0], np.cumsum(nvert[lr])])
        # polygons of each layer: the band's polygon ring offsets, shifted by the layer's first ring
        p0, p1 = rings.band_poly_ptr[band], rings.band_poly_ptr[band + 1]
        pl = concat_ranges(p0, p1 - p0)
        layer_ring0 = np.concatenate([[0], np.cumsum(band_rings[band])])[:-1]
        first_ring = np.repeat(layer_ring0 - r0[band], p1 - p0)
        poly_offsets = np.append(rings.poly_ptr[pl] + first_ring, len(lr))
        multi_offsets = np.concatenate([[0], np.cumsum(p1 - p0)])
        return shapely.from_ragged_array(GeometryType.MULTIPOLYGON, pts, (ring_offsets, poly_offsets, multi_offsets))

    def iter_polygons(self) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
        """(first layer, MultiPolygons, valid flags) for consecutive runs of layers, all layers in order.

        A layer is flagged invalid when its rings cross (a self-intersecting mesh): the caller
        decides what to do with it (layers.py slices it again with manifold3d's union). The rings
        of the next band groups are found on a second thread meanwhile (numpy releases the GIL)."""
        groups, members = self.groups, self.members
        with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
            ahead = deque(pool.submit(self.rings, *groups[i], *members[i]) for i in range(min(2, len(groups))))
            for i, (g0, g1) in enumerate(groups):
                rings = ahead.popleft().result()
                if i + 2 < len(groups):
                    ahead.append(pool.submit(self.rings, *groups[i + 2], *members[i + 2]))
                yield from self._group_polygons(rings, g0, g1)

    def _group_polygons(self, rings: _Band, g0: int, g1: int) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
        """iter_polygons for the layers of one band group, in chunks of about VERTEX_CHUNK vertices."""
        first = int(self.band_start[g0])
        end = int(self.band_start[g1]) if g1 < len(self.band_start) else len(self.z)
        layers = np.arange(first, end)
        band_v = np.bincount(rings.ring_band, np.diff(rings.ring_ptr), g1 - g0).astype(np.int64)
        cost = np.cumsum(band_v[self.band_of_layer[layers] - g0] + 1)
        cuts = np.concatenate([[0], np.flatnonzero(np.diff(cost // VERTEX_CHUNK)) + 1, [len(layers)]])
        for a, b in zip(cuts[:-1], cuts[1:]):
            chunk = layers[a:b]
            polys = self.polygons(rings, g0, chunk)
            ok = ~rings.bad[self.band_of_layer[chunk] - g0] & shapely.is_valid(polys)
            yield int(chunk[0]), polys, ok
