"""Solids whose surface touches itself: edges shared by four (six, ...) triangles split into a
2-manifold of the same volume.

Two boxes meeting along one edge, a ring closing on itself, the faces of one STEP solid that a
tessellator welds along a seam: every edge there belongs to two sheets of the surface. Around
such an edge (direction d) each triangle leaves at an angle theta about d, and its winding says
on which side the solid lies: a triangle that runs the edge a -> b has its outward normal at
theta + 90 deg, the solid clockwise of it; one that runs b -> a the opposite. Sorted by angle,
the triangles of a clean touch alternate (solid counter-clockwise, solid clockwise, ...), and each
wedge of solid is closed by a consecutive pair: those are paired, as the two triangles of an
ordinary edge are. The vertices are then split by fans: corners of triangles joined across paired
edges share a vertex, so each sheet gets its own copy of a touching edge's ends (and of a vertex
where two bodies meet). An odd count, triangles that do not alternate (overlapping solids, an
inner face) or a winding that disagrees across an ordinary edge leave the mesh as it is: the
caller refuses it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

#: Two triangles at one angle about a touching edge (radians) cannot be ordered: not a clean touch.
SAME_ANGLE_RAD = 1e-9


@dataclass(frozen=True)
class SeamSplit:
    """The split mesh's vertices (V',3) and faces (F,3) (same triangles, same order), the touching
    edges split and the vertices added."""

    vertices: np.ndarray
    faces: np.ndarray
    edges: int
    added: int


def split_touching(vertices: np.ndarray, faces: np.ndarray) -> SeamSplit | None:
    """Split the edges where a closed, consistently wound surface touches itself (module note); None
    when there is nothing to split or the mesh is not a clean touch."""
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    m = len(F)
    tail, head = F.ravel(), F[:, [1, 2, 0]].ravel()  # half-edge h runs tail[h] -> head[h]; its face is h // 3
    key = np.minimum(tail, head) * len(V) + np.maximum(tail, head)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    counts = np.diff(np.r_[starts, len(ks)])
    if np.any(counts % 2) or not np.any(counts > 2):
        return None  # open or stray faces (odd), or nothing touching
    ordinary = starts[counts == 2]
    h1, h2 = order[ordinary], order[ordinary + 1]
    if np.any(tail[h1] == tail[h2]):
        return None  # two triangles run an ordinary edge the same way: the winding is not consistent
    pairs = [np.column_stack([h1, h2])]
    touching = np.flatnonzero(counts > 2)
    for g in touching.tolist():
        hs = order[starts[g] : starts[g] + counts[g]]
        p = _pair_around_edge(V, F, tail, head, hs)
        if p is None:
            return None
        pairs.append(p)
    pair = np.concatenate(pairs)
    # corners joined across an edge hold one vertex: a's corner with a's corner, b's with b's
    a = np.concatenate([pair[:, 0], _head_corner(pair[:, 0])])
    b = np.concatenate([_head_corner(pair[:, 1]), pair[:, 1]])
    graph = coo_matrix((np.ones(len(a), dtype=np.int8), (a, b)), shape=(3 * m, 3 * m))
    n, label = connected_components(graph, directed=False)
    # number the new vertices in order of first use, so that the result does not depend on scipy's labels
    first = np.full(n, 3 * m)
    np.minimum.at(first, label, np.arange(3 * m))
    rank = np.empty(n, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(n)
    corner_vertex = rank[label]
    new_vertices = np.empty((n, 3))
    new_vertices[corner_vertex] = V[tail]
    return SeamSplit(new_vertices, corner_vertex.reshape(m, 3), len(touching), n - len(np.unique(F)))


def _head_corner(h: np.ndarray) -> np.ndarray:
    """The corner (face * 3 + position) at the head of half-edges h: the next corner of the same face."""
    return h - h % 3 + (h % 3 + 1) % 3


def _pair_around_edge(V, F, tail, head, hs: np.ndarray) -> np.ndarray | None:
    """(k/2, 2) half-edge pairs (a -> b, b -> a) closing the wedges of solid around one touching
    edge of half-edges hs; None when they do not alternate (module note)."""
    a = int(min(tail[hs[0]], head[hs[0]]))
    b = int(max(tail[hs[0]], head[hs[0]]))
    d = V[b] - V[a]
    d /= np.linalg.norm(d)
    e1 = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    opposite = F[hs // 3, (hs % 3 + 2) % 3]  # each triangle's third vertex
    u = V[opposite] - V[a]
    theta = np.arctan2(u @ e2, u @ e1)
    forward = tail[hs] == a  # runs a -> b: the solid lies clockwise of it
    k = np.argsort(theta, kind="stable")
    theta, forward, hs = theta[k], forward[k], hs[k]
    gaps = np.diff(np.r_[theta, theta[0] + 2 * np.pi])
    if np.any(gaps < SAME_ANGLE_RAD):
        return None
    # rotate so that the list opens with a triangle whose solid lies counter-clockwise (b -> a)
    start = int(np.flatnonzero(~forward)[0]) if np.any(~forward) else 0
    forward, hs = np.roll(forward, -start), np.roll(hs, -start)
    if np.any(forward[0::2]) or not np.all(forward[1::2]):
        return None
    return np.column_stack([hs[1::2], hs[0::2]])  # (a -> b, b -> a): each wedge's clockwise and counter-clockwise side
