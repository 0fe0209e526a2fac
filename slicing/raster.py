"""Contour points and zigzag deposition paths (Paper III §2.1, Paper I §7).

Contour points: a family of parallel planes, perpendicular to the layer and spaced
``track_width * (1 - overlap)``, cut each layer polygon; each cut gives entry/exit pairs.
In the layer's 2D frame, rotated by the raster angle, the planes are the lines
y = (k + 1/2) * spacing for integer k (one global grid, so every layer with the same angle
puts its tracks at the same places). The intersection is an even-odd scanline over all
polygon edges of all layers at once.

Zigzag linking (slicing.linking, every layer at once) joins the tracks of each run into a
boustrophedon path: a track is linked to its best-overlapping track on the next line, the link
is deposited when it stays inside the island (its midpoint on the half-way line's own chord, its
ends on one ring of the outline) and is at most max_link long; otherwise the chain ends there
and the tool travels, lifted by a clearance, to the next chain of the layer's tour.
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from robot.exceptions import InputError
from slicing.bead import track_spacing
from slicing.layers import Layer
from slicing.limits import MAX_PATH_POINTS
from slicing.linking import Chains, on_segments, order_tours, tour_points, zigzag_runs
from slicing.ranges import concat_ranges
from slicing.toolpath import DEPOSIT, MACHINE, TRAVEL, Toolpath


def _polygon_edges(polygons: Sequence) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All ring vertices of a batch of (Multi)Polygons, one after the other: edge i runs from vertex i
    to vertex i+1. Returns coords (V,2), owner index (V,) of each vertex, real (V-1,): False where the
    "edge" joins the last point of one ring to the first of the next (rings are closed), and the
    ring (V-1,) of each edge, numbered through the batch.
    """
    geoms = np.asarray(list(polygons), dtype=object)
    parts, owner = shapely.get_parts(geoms, return_index=True)
    rings, ring_part = shapely.get_rings(parts, return_index=True)
    coords, ring_of = shapely.get_coordinates(rings, return_index=True)
    real = ring_of[:-1] == ring_of[1:]
    return coords, owner[ring_part[ring_of]], real, ring_of[:-1]


def scan_segments(
    polygons: Sequence,
    spacing,
    angles_deg: Sequence[float] | float = 0.0,
    phase: float = 0.5,
    offset=0.0,
    with_rings: bool = False,
    along: bool = False,
) -> tuple[np.ndarray, ...]:
    """Contour-point segments of many polygons in one vectorised even-odd scanline.

    The planes are y = offset + (k + phase) * spacing in each polygon's frame rotated by its
    angle (spacing and offset in mm, one value or one per polygon). Returns segs (M,2,2) end
    points in each polygon's own 2D frame (ordered along the raster direction), line (M,) the
    integer plane index k, owner (M,) the polygon index. Segments are sorted by owner, then k,
    then position along the line. with_rings: also (M,2) the ring each end lies on (rings of one
    polygon numbered alike in every call; compare them only between segments of one polygon).
    along: segs are instead (M,2) the two ends' positions along their line (mm, in the rotated frame).
    """
    n = len(polygons)
    spacing = np.broadcast_to(np.asarray(spacing, dtype=float), (n,))
    offset = np.broadcast_to(np.asarray(offset, dtype=float), (n,))
    if not (np.isfinite(spacing).all() and (spacing > 0).all() and np.isfinite(offset).all()):
        raise InputError(f"track spacing must be a positive number of mm, got {spacing[~(spacing > 0)][:1]!r}")
    angles = np.broadcast_to(np.radians(np.asarray(angles_deg, dtype=float)), (n,))
    empty = (
        np.empty((0, 2) if along else (0, 2, 2)),
        np.empty(0, dtype=np.int64),
        np.empty(0, dtype=np.int64),
        np.empty((0, 2), int),
    )
    if n == 0:
        return empty if with_rings else empty[:3]
    geoms = np.asarray(list(polygons), dtype=object)
    # groups of whole polygons of about _EDGE_CHUNK vertices or line crossings (at most twice a ring's
    # count of lines across its bounds): every temporary then stays small (in cache, reused from the
    # heap) instead of streaming fresh gigabytes through memory
    parts, owner = shapely.get_parts(geoms, return_index=True)
    rings = np.bincount(owner, 1 + shapely.get_num_interior_rings(parts), n)
    box = shapely.bounds(geoms)
    across = np.nan_to_num(np.hypot(box[:, 2] - box[:, 0], box[:, 3] - box[:, 1]))
    sizes = np.maximum(shapely.get_num_coordinates(geoms), 2 * rings * (across / spacing + 1))
    group = (np.cumsum(sizes) // _EDGE_CHUNK).astype(np.int64)
    bounds = np.concatenate([[0], np.flatnonzero(np.diff(group)) + 1, [n]])

    def work(ab):
        a, b = int(ab[0]), int(ab[1])
        coords, owner, real, ring = _polygon_edges(geoms[a:b])
        if len(coords) < 2:
            return empty
        segs, k, own, rings = _scan_chunk(
            coords, owner, real, ring, angles[a:b], spacing[a:b], offset[a:b], phase, along
        )
        return segs, k, own + a, rings

    with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:  # ufuncs release the GIL
        parts = list(pool.map(work, zip(bounds[:-1], bounds[1:])))
    out = tuple(np.concatenate([q[i] for q in parts]) for i in range(4))
    return out if with_rings else out[:3]


_EDGE_CHUNK = 65536
#: Sub-line crossings of one group of islands in _strip_areas (bounds its memory).
_STRIP_CROSSINGS = 2_000_000
#: Most scanline/edge crossings one group of polygons may produce (about 100 bytes each while scanning).
MAX_CROSSINGS = 20_000_000


def _scan_chunk(
    coords: np.ndarray,
    owner: np.ndarray,
    real: np.ndarray,
    ring: np.ndarray,
    angles: np.ndarray,
    spacing: np.ndarray,
    offset: np.ndarray,
    phase: float,
    along: bool = False,
):
    """scan_segments for the ring vertices of a run of whole polygons (_polygon_edges)."""
    # rotate by -angle so that the planes are the lines y = offset + (k + phase) * spacing: every vertex
    # once for y (an edge's ends are vertices i and i+1), x only where an edge crosses a line
    cos, sin = np.cos(angles), np.sin(angles)
    c, s = cos[owner], sin[owner]
    yv = c * coords[:, 1] - s * coords[:, 0] - offset[owner]
    sp = spacing[owner[:-1]]
    y0, y1 = yv[:-1], yv[1:]
    # half-open rule: an edge crosses line y when min(y0, y1) <= y < max(y0, y1)
    lo = np.ceil(np.minimum(y0, y1) / sp - phase).astype(np.int64)
    hi = np.ceil(np.maximum(y0, y1) / sp - phase).astype(np.int64)
    count = np.where(real, np.maximum(hi - lo, 0), 0)
    total = int(count.sum())
    if total > MAX_CROSSINGS:
        raise InputError(
            f"the raster would cut {total:,} edge crossings at a {sp.min():g} mm plane spacing (limit "
            f"{MAX_CROSSINGS:,}): the part is too large for this track width, or its units are wrong"
        )
    if total == 0:
        z = np.empty(0, dtype=np.int64)
        return np.empty((0, 2) if along else (0, 2, 2)), z, z, np.empty((0, 2), int)
    edge = np.repeat(np.arange(len(count)), count)
    k = lo[edge] + (np.arange(total) - np.repeat(np.cumsum(count) - count, count))
    y = (k + phase) * sp[edge]
    t = (y - y0[edge]) / (y1[edge] - y0[edge])
    own = owner[edge]
    ce, se = c[edge], s[edge]
    x0 = ce * coords[edge, 0] + se * coords[edge, 1]
    x1 = ce * coords[edge + 1, 0] + se * coords[edge + 1, 1]
    x = x0 + t * (x1 - x0)
    y = y + offset[own]
    order, _ = _line_major(own, k, x)
    x, k, own, y, ring = x[order], k[order], own[order], y[order], ring[edge[order]]
    # even-odd: crossings pair up in order along each line of each polygon
    xa, xb = x[0::2], x[1::2]
    k2, own2, y2 = k[0::2], own[0::2], y[0::2]
    keep = xb - xa > 1e-9
    xa, xb, k2, own2, y2 = xa[keep], xb[keep], k2[keep], own2[keep], y2[keep]
    rings = np.column_stack([ring[0::2][keep], ring[1::2][keep]])
    if along:
        return np.column_stack([xa, xb]), k2, own2, rings
    ca, sa = cos[own2], sin[own2]
    segs = np.empty((len(xa), 2, 2))
    segs[:, 0, 0], segs[:, 0, 1] = ca * xa - sa * y2, sa * xa + ca * y2
    segs[:, 1, 0], segs[:, 1, 1] = ca * xb - sa * y2, sa * xb + ca * y2
    return segs, k2, own2, rings


def contour_points(polygon: Polygon | MultiPolygon, spacing: float, angle_deg: float = 0.0) -> np.ndarray:
    """Entry/exit point pairs (M,2,2) where planes spaced `spacing` mm cut `polygon` (2D mm)."""
    return scan_segments([polygon], spacing, angle_deg)[0]


def write_contour_points(
    path: str | Path,
    layers: Sequence[Layer],
    track_width: float,
    overlap: float,
    angles_deg: Sequence[float],
    perimeters: int = 0,
    meta: str = "",
    tracks: RasterTracks | None = None,
) -> None:
    """Write the contour points of the layers' raster tracks in robohm's plain text format (like
    the paper's BOEING.txt): the planes of zigzag_toolpath's tracks (layer i at angles_deg[i %
    len], deg) cut the track-centre region, the outline inset by half a bead (and the perimeters).

    Format: '#' comment lines, then per layer a line 'LAYER <index> <top mm> <angle deg>'
    followed by one line per plane cut: 'x_entry y_entry x_exit y_exit' in mm in the
    layer's 2D frame (4 decimals). Layers without segments are listed with no lines.
    """
    spacing = track_spacing(track_width, overlap)
    angles = [float(angles_deg[i % len(angles_deg)]) for i in range(len(layers))]
    grid, segs, _, own, _ = _tracks_for(tracks, layers, track_width, overlap, angles, perimeters)
    seg_layer = grid.layer[own]
    starts = np.searchsorted(seg_layer, np.arange(len(layers) + 1))
    out = [
        "# robohm contour points v2",
        "# units: mm; coordinates in each layer's 2D frame (see the toolpath for 3D)",
        f"# track planes {spacing:.4f} mm nominal, evened out per island; outline inset by half a bead",
        f"# {meta}" if meta else "#",
        "# LAYER <index> <top_mm> <raster_angle_deg>, then: x_entry y_entry x_exit y_exit",
    ]
    row = "%.4f %.4f %.4f %.4f"
    for i, layer in enumerate(layers):
        out.append(f"LAYER {layer.index} {layer.top:.4f} {float(angles[i]):g}")
        block = segs[starts[i] : starts[i + 1]].reshape(-1)
        if len(block):  # one %-format a layer: the text np.savetxt(fmt="%.4f") writes, a row at a time
            out.append("\n".join([row] * (len(block) // 4)) % tuple(block.tolist()))
    Path(path).write_text("\n".join(out) + "\n", encoding="ascii")


#: Sub-lines per strip in the area integral of _strip_areas.
_SUB = 8
#: The outermost track lines sit this far (mm) inside the track-centre region, so that the
#: half-open scanline rule cuts them (a line on a horizontal edge would cut nothing).
_EDGE_EPS = 1e-9


@dataclass(frozen=True)
class TrackGrid:
    """The raster lines of a batch of layers, one grid per island of the track-centre regions.

    parts (P,) the islands (shapely Polygons), layer (P,) the position of each island's layer
    in the batch, angle (P,) its raster angle (deg), offset (P,) the first line's position
    across the raster (mm, in the frame rotated by the angle), pitch (P,) the evened-out
    spacing (mm), count (P,) the number of lines, base (P,) the global id of the first line
    (ids of one island are base..base+count-1; islands are two ids apart so that no line of
    one is the neighbour of a line of another).
    """

    parts: np.ndarray
    layer: np.ndarray
    angle: np.ndarray
    offset: np.ndarray
    pitch: np.ndarray
    count: np.ndarray
    base: np.ndarray
    extent: np.ndarray  # (P,4) xmin, xmax, ymin, ymax in the rotated frame, mm

    def line_index(self) -> tuple[np.ndarray, np.ndarray]:
        """(island (L,), line j within it (L,)) of every raster line, island by island."""
        return np.repeat(np.arange(len(self.count)), self.count), concat_ranges(np.zeros(len(self.count)), self.count)

    @property
    def lines(self) -> int:
        """Number of global line ids (an upper bound on the ids used)."""
        return int(self.base[-1] + self.count[-1] + 2) if len(self.base) else 0


def track_grid(centres: Sequence, spacing: float, angles_deg: Sequence[float]) -> TrackGrid:
    """Evened-out raster lines over each island of the layers' track-centre regions (mm, deg).

    Over an island's span s across the raster (between its outer track centres), n = round(s /
    spacing) + 1 lines with the spacing adjusted to s / (n - 1): the outer tracks run on the
    island's edges, so their beads end on the outline; an island narrower than half a spacing
    gets one line through its middle.
    """
    geoms = np.asarray(list(centres), dtype=object)
    parts, layer = shapely.get_parts(geoms, return_index=True)
    keep = ~shapely.is_empty(parts) & (shapely.area(parts) > 0)
    parts, layer = parts[keep], layer[keep]
    angle = np.asarray(angles_deg, dtype=float)[layer] if len(layer) else np.empty(0)
    if len(parts) == 0:
        z = np.empty(0)
        return TrackGrid(parts, layer, angle, z, z, z.astype(int), z.astype(int), np.empty((0, 4)))
    extent = _rotated_extents(parts, angle)
    span = extent[:, 3] - extent[:, 2] - 2.0 * _EDGE_EPS
    count = np.where(span > 0, np.floor(span / spacing + 0.5) + 1, 1).astype(np.int64)
    pitch = np.where(count > 1, span / np.maximum(count - 1, 1), spacing)
    offset = np.where(count > 1, extent[:, 2] + _EDGE_EPS, 0.5 * (extent[:, 2] + extent[:, 3]))
    base = np.cumsum(count + 2) - (count + 2)
    return TrackGrid(parts, layer, angle, offset, pitch, count, base, extent)


def _rotated_extents(parts: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(P,4) xmin, xmax, ymin, ymax of each polygon in its frame rotated by its angle (deg), mm."""
    extent = np.empty((len(parts), 4))
    # a quarter turn of the bounding box is exact: (x, y) -> (y, -x); the other angles rotate every vertex
    quarter = np.mod(angle, 90.0) == 0.0
    q = np.flatnonzero(quarter)
    if len(q):
        x0, y0, x1, y1 = shapely.bounds(parts[q]).T
        boxes = np.stack([[x0, x1, y0, y1], [y0, y1, -x1, -x0], [-x1, -x0, -y1, -y0], [-y1, -y0, x0, x1]])
        turn = (np.mod(angle[q], 360.0) // 90).astype(np.int64)
        extent[q] = boxes[turn, :, np.arange(len(q))]
    rest = np.flatnonzero(~quarter)
    if len(rest):
        xy, owner = shapely.get_coordinates(parts[rest], return_index=True)
        a = np.radians(angle[rest])
        c, s = np.cos(a)[owner], np.sin(a)[owner]  # the cosines per polygon, as the scan takes them
        xr = c * xy[:, 0] + s * xy[:, 1]
        yr = c * xy[:, 1] - s * xy[:, 0]
        first = np.searchsorted(owner, np.arange(len(rest)))
        extent[rest] = np.column_stack(
            [
                np.minimum.reduceat(xr, first),
                np.maximum.reduceat(xr, first),
                np.minimum.reduceat(yr, first),
                np.maximum.reduceat(yr, first),
            ]
        )
    return extent


@dataclass(frozen=True)
class RasterTracks:
    """The raster tracks of a batch of layers, as the path and the contour-point file both take
    them (track_segments): the settings they were cut for, and _track_segments' arrays."""

    layers: tuple  # held, so that the layers' identities in key cannot be reused
    key: tuple
    arrays: tuple


def track_segments(
    layers: Sequence[Layer], track_width: float, overlap: float, angles_deg: Sequence[float], perimeters: int = 0
) -> RasterTracks:
    """The layers' raster tracks, cut once for zigzag_toolpath and write_contour_points (tracks=)."""
    spacing = track_spacing(track_width, overlap)
    angles = [float(angles_deg[i % len(angles_deg)]) for i in range(len(layers))]
    key = _tracks_key(layers, track_width, overlap, angles, perimeters)
    return RasterTracks(tuple(layers), key, _track_segments(layers, track_width, spacing, angles, perimeters))


def _tracks_key(layers, track_width, overlap, angles, perimeters) -> tuple:
    """What a RasterTracks was cut for: these very layers (by identity) and the settings."""
    return tuple(id(layer) for layer in layers), float(track_width), float(overlap), tuple(angles), int(perimeters)


def _tracks_for(tracks, layers, track_width, overlap, angles, perimeters):
    """_track_segments' arrays: from `tracks` when they were cut for these layers and settings."""
    if tracks is not None and tracks.key == _tracks_key(layers, track_width, overlap, angles, perimeters):
        return tracks.arrays
    return _track_segments(layers, track_width, track_spacing(track_width, overlap), angles, perimeters)


def _track_segments(
    layers: Sequence[Layer], track_width: float, spacing: float, angles: Sequence[float], perimeters: int
):
    """The raster tracks of the layers, as the path and the contour-point file both take them:
    (TrackGrid, segs (M,2,2), line index k within its island (M,), island (M,), ring (M,2) of the
    island's outline each end lies on). The track centres run in the outline inset by half a
    bead and the perimeters (_band)."""
    centres = _bands(layers, track_width, spacing, perimeters)
    grid = track_grid(centres, spacing, angles)
    segs, k, own, rings = scan_segments(
        grid.parts, grid.pitch, grid.angle, phase=0.0, offset=grid.offset, with_rings=True
    )
    return grid, segs, k, own, rings


def _strip_areas(grid: TrackGrid, owned: Sequence, edge: float) -> tuple[np.ndarray, np.ndarray]:
    """(area mm^2, height mm), each (grid.lines,): the area of its layer's region `owned` that
    each raster line fills, and the strip's height across the raster.

    Line j of an island fills the strip half-way to its neighbours (the outer lines out to
    the outline: `edge` mm past them and beyond), within the island's share of the region
    (the island grown by `edge`, mitred, so that square corners stay filled). Paper I §7's
    volume balance: a track between two neighbours fills spacing x layer height; an outer
    track the spacing's half plus its own bead's free half.
    """
    out, height = np.zeros(grid.lines), np.zeros(grid.lines)
    if len(grid.parts) == 0:
        return out, height
    # the island's share, owned ∩ grown, is never built as a polygon: on every sub-line the chords of
    # the two are scanned separately and their overlap measured in 1D (_common_chords)
    regions = np.asarray(list(owned), dtype=object)[grid.layer]
    grown = _buffered(grid.parts, edge, join_style="mitre")
    n = grid.count
    part, j = grid.line_index()
    # Cavalieri: the area between two lines is the integral of the region's chord. Where no vertex of
    # either region lies inside a strip, the chord is linear across it and its middle line (the
    # track's own) gives the area exactly; the other strips (and the outer ones, open outwards) take
    # the midpoint rule on _SUB sub-lines, scanned on the regions clipped to them
    curved = _curved_strips(grid, regions, grown)
    m, own, length = _common_chords(
        scan_segments(regions, grid.pitch, grid.angle, 0.0, grid.offset, along=True),
        scan_segments(grown, grid.pitch, grid.angle, 0.0, grid.offset, along=True),
    )
    inside = (m >= 0) & (m < n[own])
    line = grid.base[own] + m
    flat = inside & ~curved[np.where(inside, line, 0)]
    out += np.bincount(line[flat], length[flat] * grid.pitch[own[flat]], minlength=len(out))
    bent = curved[grid.base[part] + j]
    regions, grown = _clip_to_strips(grid, part, j, bent, regions, grown)
    q = grid.pitch / _SUB
    # islands in groups of about _STRIP_CROSSINGS sub-line crossings (a line crosses each ring about
    # twice): the sub-segments of a large part are summed group by group, never held all at once
    sub_lines = np.bincount(part, bent, len(n)) * _SUB + 2 * _SUB
    est = sub_lines * 2 * (2 + shapely.get_num_interior_rings(regions) + shapely.get_num_interior_rings(grown))
    group = np.cumsum(est) // _STRIP_CROSSINGS
    cuts = np.concatenate([[0], np.flatnonzero(np.diff(group)) + 1, [len(n)]])
    for a, b in zip(cuts[:-1], cuts[1:]):
        own_ = slice(a, b)
        args = (q[own_], grid.angle[own_], 0.5, (grid.offset - 0.5 * grid.pitch)[own_])
        m, own, length = _common_chords(
            scan_segments(regions[own_], *args, along=True), scan_segments(grown[own_], *args, along=True)
        )
        own = own + a
        strip = grid.base[own] + np.clip(np.floor((m + 0.5) / _SUB).astype(np.int64), 0, n[own] - 1)
        fine = curved[strip]
        out += np.bincount(strip[fine], length[fine] * q[own[fine]], minlength=len(out))
    half = 0.5 * grid.pitch[part]
    height[grid.base[part] + j] = np.where(j > 0, half, edge) + np.where(j < n[part] - 1, half, edge)
    return out, height


def _curved_strips(grid: TrackGrid, regions: np.ndarray, grown: np.ndarray) -> np.ndarray:
    """(grid.lines,) True for the strips whose chord may bend: a vertex of the island's region or
    of its grown outline lies in it (strip j spans lines j -+ half a pitch), and the outer ones."""
    curved = np.zeros(grid.lines, dtype=bool)
    a = np.radians(grid.angle)
    cos, sin = np.cos(a), np.sin(a)
    for geoms in (regions, grown):
        xy, owner = shapely.get_coordinates(geoms, return_index=True)
        y = cos[owner] * xy[:, 1] - sin[owner] * xy[:, 0]
        s = np.floor((y - grid.offset[owner]) / grid.pitch[owner] + 0.5).astype(np.int64)
        curved[grid.base[owner] + np.clip(s, 0, grid.count[owner] - 1)] = True
    curved[grid.base] = True
    curved[grid.base + grid.count - 1] = True
    return curved


def _clip_to_strips(grid: TrackGrid, part, j, bent, regions: np.ndarray, grown: np.ndarray):
    """The regions and grown outlines cut to their islands' curved strips (bent, per line of
    grid.line_index(): part, j), as boxes in the rotated frame, consecutive strips merged; an island
    mostly curved is kept whole (cutting costs more)."""
    n = grid.count
    clip = np.flatnonzero(np.bincount(part, bent, len(n)) <= 0.5 * n)
    if len(clip) == 0:
        return regions, grown
    on = bent & np.isin(part, clip)
    # runs of consecutive curved strips of one island: [first, last]
    starts = on & ~np.r_[False, on[:-1] & (part[1:] == part[:-1])]
    ends = on & ~np.r_[on[1:] & (part[1:] == part[:-1]), False]
    isl, s0, s1 = part[starts], j[starts], j[ends]
    big = 10.0 * (np.abs(grid.extent).max() + 1.0)
    lo = np.where(s0 == 0, -big, grid.offset[isl] + (s0 - 0.5) * grid.pitch[isl])
    hi = np.where(s1 == n[isl] - 1, big, grid.offset[isl] + (s1 + 0.5) * grid.pitch[isl])
    x0, x1 = grid.extent[isl, 0] - big, grid.extent[isl, 1] + big
    a = np.radians(grid.angle[isl])
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    bx = np.stack([x0, x1, x1, x0], axis=1)
    by = np.stack([lo, lo, hi, hi], axis=1)
    boxes = shapely.polygons(np.stack([c * bx - s * by, s * bx + c * by], axis=-1))
    keep, which = np.unique(isl, return_inverse=True)
    bands = shapely.multipolygons(boxes, indices=which)  # one per island cut, in island order
    regions, grown = regions.copy(), grown.copy()
    regions[keep] = shapely.intersection(regions[keep], bands)
    grown[keep] = shapely.intersection(grown[keep], bands)
    return regions, grown


def _line_major(own: np.ndarray, k: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, key): the stable order of points by owner, then line k, then position x along the
    line, and each point's dense (owner, line) key. One complex number key + 1j * x per point, which
    numpy compares lexicographically."""
    key = (own - own.min()) * (int(k.max() - k.min()) + 1) + (k - k.min())
    return np.argsort(key + 1j * x, kind="stable"), key


def _common_chords(a, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the chords of two scans (scan_segments(..., along=True) of two regions on the same lines)
    overlap: (line k, owner, overlap length mm) pieces, in 1D along each line (a sweep over the sorted
    chord ends; each scan's chords on one line are disjoint, so coverage is 0 or 1)."""
    xs, ks, owns, da, db = [], [], [], [], []
    for ends, k, own, which in (a + (0,), b + (1,)):
        # each chord's two ends in turn: a scan comes sorted by owner, line and position, so its ends
        # are one sorted run
        xs.append(ends.reshape(-1))
        ks.append(np.repeat(k, 2))
        owns.append(np.repeat(own, 2))
        step = np.tile(np.array([1, -1], dtype=np.int8), len(k))
        zero = np.zeros(2 * len(k), dtype=np.int8)
        da.append(step if which == 0 else zero)
        db.append(zero if which == 0 else step)
    x, k, own = np.concatenate(xs), np.concatenate(ks), np.concatenate(owns)
    if len(x) == 0:
        return k, own, x
    order, key = _line_major(own, k, x)  # the stable sort merges the two scans' sorted runs
    x, k, own, key = x[order], k[order], own[order], key[order]
    both = (np.cumsum(np.concatenate(da)[order]) > 0) & (np.cumsum(np.concatenate(db)[order]) > 0)
    piece = np.flatnonzero(both[:-1] & (key[1:] == key[:-1]))
    return k[piece], own[piece], x[piece + 1] - x[piece]


def read_contour_points(path: str | Path) -> list[tuple[int, float, float, np.ndarray]]:
    """Read a contour-point file: [(layer index, top mm, angle deg, segs (M,2,2))]."""
    path = Path(path)
    result: list[tuple[int, float, float, list]] = []
    for no, raw in enumerate(path.read_text(encoding="ascii").splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        try:
            if parts[0] == "LAYER":
                result.append((int(parts[1]), float(parts[2]), float(parts[3]), []))
                continue
            if len(parts) != 4 or not result:
                raise ValueError
            result[-1][3].append([float(v) for v in parts])
        except (ValueError, IndexError):
            raise InputError(f"{path}, line {no}: expected 'LAYER i top angle' or four numbers, got {raw!r}") from None
    return [(i, top, ang, np.asarray(rows, dtype=float).reshape(-1, 2, 2)) for i, top, ang, rows in result]


def zigzag_toolpath(
    layers: Sequence[Layer],
    track_width: float,
    overlap: float = 0.3,
    angles_deg: Sequence[float] = (0.0, 90.0),
    perimeters: int = 0,
    clearance: float = 5.0,
    deposit_speed: float = 10.0,
    travel_speed: float = 50.0,
    kind: int = DEPOSIT,
    max_link: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    max_points: int = MAX_PATH_POINTS,
    tracks: RasterTracks | None = None,
) -> Toolpath:
    """Deposition path over `layers`: optional perimeters, then the zigzag raster (part frame).

    Beads sit inside the outline: perimeter j runs along the polygon inset by track_width/2 +
    j*spacing (spacing = track_width * (1 - overlap)), and the raster's track centres fill the
    polygon inset by track_width/2 + perimeters*spacing, on lines evened out over each island
    (track_grid). Layer i uses angles_deg[i % len]. Each work move carries the width of the
    layer it fills (Toolpath.width; _strip_areas): the path's material is the layer's area x
    its height. Moves between runs lift by `clearance` mm along the layer normal. A link
    between neighbouring tracks is worked (not travelled) when it stays inside and is at most
    max_link mm long (default 3 track widths). Speeds in mm/s. The tool axis is the layer
    normal. A path estimated beyond max_points points is refused. tracks: track_segments() of the
    same layers and settings, to cut them once for this and write_contour_points.
    """
    _check_raster(track_width, overlap, angles_deg, perimeters, clearance, deposit_speed, travel_speed)
    spacing = track_spacing(track_width, overlap)
    max_link = 3.0 * track_width if max_link is None else float(max_link)
    angles = [float(angles_deg[i % len(angles_deg)]) for i in range(len(layers))]
    grid, segs, k, own, rings = _tracks_for(tracks, layers, track_width, overlap, angles, perimeters)
    if 2 * len(segs) > max_points:
        raise InputError(
            f"the zigzag path would have about {2 * len(segs):,} points (limit {max_points:,}): use wider "
            "tracks or thicker layers, or raise [limits] max_path_points"
        )
    # the half-way lines between the planes decide whether a link stays inside (see _split_runs)
    mid = scan_segments(grid.parts, grid.pitch, grid.angle, phase=0.5, offset=grid.offset)
    owned = _bands(layers, track_width, spacing, perimeters - 0.5)  # the outline if no perimeters
    strips = _strip_areas(grid, owned, 0.5 * (spacing if perimeters else track_width))
    points, kinds, layer_ids, width = _linked(
        layers,
        angles,
        grid,
        (segs, k, own, rings),
        mid,
        strips,
        track_width,
        spacing,
        perimeters,
        max_link,
        clearance,
        kind,
    )
    if progress is not None:
        progress(len(layers), len(layers))
    return _assemble(
        [(points, kinds, layer_ids, width)],
        layers,
        track_width,
        overlap,
        spacing,
        angles_deg,
        perimeters,
        deposit_speed,
        travel_speed,
    )


def _linked(
    layers: Sequence[Layer],
    angles: Sequence[float],
    grid: TrackGrid,
    tracks: tuple,
    midway: tuple,
    strips: tuple,
    track_width: float,
    spacing: float,
    perimeters: int,
    max_link: float,
    clearance: float,
    kind: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """zigzag_toolpath's linking, every layer at once: the tracks' runs up the lines, cut into chains
    (the perimeters' first), each layer's tour through them, and the tour's points lifted between
    chains (_lifted's arrays). tracks: _track_segments' (segs, k, own, rings); midway: scan_segments
    of the half-way lines; strips: _strip_areas. Lengths in mm, angles in degrees (one per layer)."""
    segs, k, own, rings = tracks
    mid, mk, mown = midway
    line, seg_layer = grid.base[own] + k, grid.layer[own]
    mid_line = grid.base[mown] + mk  # the half-way line between lines k and k+1 has id k
    a = np.radians(np.asarray(angles, dtype=float))
    along = np.column_stack([np.cos(a), np.sin(a)])
    xs = np.einsum("mij,mj->mi", segs, along[seg_layer])  # (M,2) track ends along the raster direction
    mid_xs = np.einsum("mij,mj->mi", mid, along[grid.layer[mown]])
    perimeter = _perimeter_chains(layers, track_width, spacing, perimeters)
    raster = []
    if len(segs):  # a layer narrower than one track has no raster, perhaps only perimeters
        visit, rev, run = zigzag_runs(line, xs)
        fwd, mir = _split_runs(
            segs,
            line,
            xs,
            (visit, rev, run),
            seg_layer,
            rings,
            mid_xs,
            mid_line,
            max_link,
            strips,
            along[seg_layer],
            0.5 * track_width,
        )
        raster = [_alternatives(*fwd, *mir)]
    chains = Chains.join([perimeter, *raster])
    if len(chains.layer) == 0:
        raise InputError(
            f"zigzag: no layer has any area to fill at a track width of {track_width:g} mm (every layer is "
            "narrower than one track): use narrower tracks"
        )
    seq, rev = order_tours(chains)
    xy, width, visit = tour_points(chains, seq, rev)
    return _lifted(layers, chains.layer[seq], xy, width, visit, clearance, kind)


def _alternatives(fwd: Chains, run_f: np.ndarray, mir: Chains, run_m: np.ndarray) -> Chains:
    """Each run's chains zigzagged both ways (its first track walked along the raster direction, or
    against it): a run that stays one chain either way offers both, and the tour walks the one whose
    end is nearer; otherwise the way that cuts it into fewer chains (along on a tie)."""
    n = int(max(run_f.max(initial=-1), run_m.max(initial=-1))) + 1
    nf, nm = np.bincount(run_f, minlength=n), np.bincount(run_m, minlength=n)
    both = (nf == 1) & (nm == 1)
    mirror = ~both & (nm < nf)
    kf = np.flatnonzero(both[run_f] | ~mirror[run_f])
    km = np.flatnonzero(both[run_m] | mirror[run_m])
    run = np.concatenate([run_f[kf], run_m[km]])
    variant = np.concatenate([np.zeros(len(kf), int), np.ones(len(km), int)])
    order = np.lexsort((variant, run))
    chains = Chains.concat([fwd.take(kf), mir.take(km)]).take(order)
    pair = both[run[order]]
    alt = np.where(pair & (variant[order] == 0), 1, np.where(pair, -1, 0))
    return dataclasses.replace(chains, alt=alt)


def _lifted(
    layers: Sequence[Layer],
    chain_layer: np.ndarray,
    xy: np.ndarray,
    width: np.ndarray,
    visit: np.ndarray,
    clearance: float,
    kind: int,
):
    """The path through the walked chains: each chain entered from `clearance` above its first point
    and left upwards from its last (for machining the plunge and the way back out are cuts, the spindle
    running; travel otherwise); the moves in between are work of `kind`. chain_layer (C,) the
    layer position of each walked chain, xy (P,2) / width (P,) / visit (P,) its points (tour_points).
    Returns (points (N,3), kinds, layer ids, widths: the chains' work widths, 0 for the travel moves)."""
    n = np.bincount(visit, minlength=len(chain_layer))
    lifted = clearance > 0
    per = n + 1 + int(lifted)  # lift above the start, the chain, lift above the end
    first = np.concatenate([[0], np.cumsum(per)[:-1]])
    total = int(per.sum())
    tops = np.array([layer.top for layer in layers])
    frame = {tuple(np.round(np.r_[layer.origin, layer.u, layer.v, layer.normal], 12)) for layer in layers}
    if len(frame) > 1:
        raise InputError("zigzag: the layers do not share one slicing frame (slice them in one call)")
    chain_of = np.repeat(np.arange(len(n)), per)
    xy_all = np.empty((total, 2))
    kinds = np.full(total, kind, dtype=np.int8)
    width_all = np.zeros(total)
    body = concat_ranges(first + 1, n)
    xy_all[body] = xy
    width_all[body] = width
    xy_all[first] = xy_all[first + 1]
    height = tops[chain_layer][chain_of]
    height[first] += clearance
    kinds[first] = TRAVEL
    # down onto the first point: a cutter plunges into its stock with the spindle on (a cut), a nozzle travels
    kinds[first + 1] = kind if kind == MACHINE else TRAVEL
    width_all[first + 1] = 0.0
    if lifted:
        last = first + per - 1
        xy_all[last] = xy_all[last - 1]
        height[last] += clearance
        kinds[last] = kind if kind == MACHINE else TRAVEL  # a cutter backs out of its cut with the spindle on
    layer = layers[0]
    pts = layer.origin + xy_all[:, :1] * layer.u + xy_all[:, 1:2] * layer.v + height[:, None] * layer.normal
    index = np.array([layer.index for layer in layers], dtype=np.int32)
    return pts, kinds, index[chain_layer][chain_of], width_all


def _check_raster(track_width, overlap, angles_deg, perimeters, clearance, deposit_speed, travel_speed) -> None:
    """InputError naming the first zigzag setting that is out of range."""
    if not (np.isfinite(track_width) and track_width > 0):
        raise InputError(f"track width must be a positive number of mm, got {track_width!r}")
    if not (0 <= overlap <= 0.9):
        raise InputError(
            f"overlap must be in [0, 0.9], got {overlap!r}: below 0 the beads leave gaps between the tracks, "
            "above 0.9 they pile up"
        )
    if not angles_deg:
        raise InputError("raster angles: give at least one angle")
    if perimeters < 0 or int(perimeters) != perimeters:
        raise InputError(f"perimeters must be a whole number >= 0, got {perimeters!r}")
    for name, v in (("deposit speed", deposit_speed), ("travel speed", travel_speed)):
        if not (np.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive number of mm/s, got {v!r}")
    if not (np.isfinite(clearance) and clearance >= 0):
        raise InputError(f"clearance must be a number of mm >= 0, got {clearance!r}")


def _assemble(
    pieces, layers, track_width, overlap, spacing, angles_deg, perimeters, deposit_speed, travel_speed
) -> Toolpath:
    """The layers' (points, kinds, layer ids) joined into one part-frame Toolpath with its speeds and meta."""
    points = np.vstack([p[0] for p in pieces])
    kind_arr = np.concatenate([p[1] for p in pieces]).astype(np.int8)
    layer_ids = np.concatenate([p[2] for p in pieces])
    width = np.concatenate([p[3] for p in pieces])
    speed = np.where(kind_arr == TRAVEL, travel_speed, deposit_speed).astype(float)
    axis = np.broadcast_to(layers[0].normal, points.shape).copy()
    layer_height = 2.0 * (layers[0].top - layers[0].z) if layers else 0.0
    meta = {
        "track_width_mm": track_width,
        "layer_height_mm": round(layer_height, 9),
        "overlap": overlap,
        "spacing_mm": spacing,
        "angles_deg": [float(a) for a in angles_deg],
        "perimeters": int(perimeters),
        "inset": "half a bead",
    }
    return Toolpath(points, axis, kind_arr, layer_ids, speed, frame="part", meta=meta, width=width)


def raster_tracks(path: Toolpath, tol_deg: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The raster tracks of a planar zigzag path (z up, as zigzag_toolpath makes it): work moves
    that run along their layer's raster direction (path.meta["angles_deg"], layer i at angle
    i % len). Returns (K,2) point indices (start, end) in path order and (K,) their layers.
    A straight perimeter edge parallel to the raster counts as a track too."""
    angles = path.meta.get("angles_deg")
    if not angles:
        raise InputError("raster tracks: the path has no raster angles (meta angles_deg); is it a zigzag path?")
    if len(path) < 2:
        return np.empty((0, 2), dtype=int), np.empty(0, dtype=np.int32)
    d = np.diff(path.points, axis=0)
    a = np.radians(np.asarray(angles, dtype=float)[path.layer[1:] % len(angles)])
    length = np.linalg.norm(d[:, :2], axis=1)
    along = np.abs(d[:, 0] * np.cos(a) + d[:, 1] * np.sin(a))
    work = (path.kind[1:] != TRAVEL) & (path.layer[1:] == path.layer[:-1])
    end = (
        np.flatnonzero(
            work & (length > 1e-9) & (np.abs(d[:, 2]) < 1e-9) & (along >= np.cos(np.radians(tol_deg)) * length)
        )
        + 1
    )
    return np.column_stack([end - 1, end]), path.layer[end]


def _band(polygon, track_width: float, spacing: float, j: float):
    """The polygon inset to the centre line of perimeter j (j may be fractional: half-way between two)."""
    return polygon.buffer(-(track_width / 2.0 + j * spacing)) if j > -0.5 else polygon


def _bands(layers: Sequence[Layer], track_width: float, spacing: float, j: float) -> np.ndarray:
    """_band of every layer's polygon (_buffered)."""
    polys = np.asarray([layer.polygon for layer in layers], dtype=object)
    if j <= -0.5 or len(polys) == 0:
        return polys
    return _buffered(polys, -(track_width / 2.0 + j * spacing))


def _buffered(geoms: np.ndarray, distance: float, **style) -> np.ndarray:
    """shapely.buffer of every geometry by `distance` mm, one vectorised GEOS call on each of two
    threads (it releases the GIL); halves of about equal vertex counts."""
    if len(geoms) < 2:
        return shapely.buffer(geoms, distance, **style)
    work = np.cumsum(shapely.get_num_coordinates(geoms))
    cut = int(np.searchsorted(work, 0.5 * work[-1])) + 1
    with ThreadPoolExecutor(max_workers=min(2, os.cpu_count() or 1)) as pool:
        return np.concatenate(
            list(pool.map(lambda p: shapely.buffer(p, distance, **style), (geoms[:cut], geoms[cut:])))
        )


def _perimeter_chains(layers: Sequence[Layer], track_width: float, spacing: float, perimeters: int) -> Chains:
    """The perimeter loops of every layer as closed chains (_perimeter_loops)."""
    loops = [
        (i, c, w)
        for i, layer in enumerate(layers)
        for c, w in _perimeter_loops(layer.polygon, track_width, spacing, perimeters)
    ]
    if not loops:
        return Chains.join([])
    length = np.array([len(c) for _, c, _ in loops])
    return Chains(
        np.vstack([c for _, c, _ in loops]),
        np.concatenate([w for _, _, w in loops]),
        np.concatenate([[0], np.cumsum(length)]),
        np.array([i for i, _, _ in loops], dtype=np.int64),
        np.ones(len(loops), dtype=bool),
        np.zeros(len(loops), dtype=np.int64),
    )


def _perimeter_loops(
    polygon, track_width: float, spacing: float, perimeters: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The perimeter loops of one layer, each ((K,2) points, (K,) widths): perimeter j's loops
    share the band half-way to its neighbours (the outer one out to the outline) in
    proportion to their lengths."""
    loops = []
    for j in range(perimeters):
        inset = _band(polygon, track_width, spacing, j)
        rings = []
        for part in getattr(inset, "geoms", [inset]):
            if isinstance(part, Polygon) and not part.is_empty:
                rings.append(np.asarray(part.exterior.coords))
                rings.extend(np.asarray(r.coords) for r in part.interiors)
        if not rings:
            continue
        band = _band(polygon, track_width, spacing, j - 0.5).area - _band(polygon, track_width, spacing, j + 0.5).area
        length = sum(float(np.linalg.norm(np.diff(r, axis=0), axis=1).sum()) for r in rings)
        w = band / length if length > 0 else 0.0
        loops.extend((r, np.concatenate([[0.0], np.full(len(r) - 1, w)])) for r in rings)
    return loops


def _split_runs(
    segs: np.ndarray,
    line: np.ndarray,
    xs: np.ndarray,
    runs: tuple[np.ndarray, np.ndarray, np.ndarray],
    seg_layer: np.ndarray,
    end_ring: np.ndarray,
    mid_xs: np.ndarray,
    mid_line: np.ndarray,
    max_link: float,
    area: tuple[np.ndarray, np.ndarray],
    along: np.ndarray,
    min_run: float = 0.0,
) -> list[tuple[Chains, np.ndarray]]:
    """Points and move widths of each run (and the run of each resulting chain), zigzagged both ways
    (its first track along the raster direction, and against it: the two variants share their dots
    and so their material), cut where a link would leave the region or be longer
    than max_link. A lone track shorter than min_run mm (a line grazing an island's tip, down to a
    single point) is a dot no extruder can lay at the path's speed: it is left out, and its strip's
    material is laid by the next line in, whose beads widen a little over their length (an island
    of one dot has no such line: its track is drawn out along its line to min_run instead).

    A link joins planes k and k+-1 and crosses the half-way line between them once, at its
    midpoint; it stays inside the region when that crossing lies on one of the half-way
    line's own contour segments (mid_xs, mid_line: the scan at phase 1/2). area: each line's
    strip (area, height) from _strip_areas, shared out to the moves as below; the width of a
    move is its share over its length. Vectorised over all links of every layer.
    """
    idx, rev, run_id = runs
    track = np.linalg.norm(segs[idx, 1] - segs[idx, 0], axis=1)
    oks = [_worked_links(segs, line, xs, idx, r, run_id, end_ring, mid_xs, mid_line, max_link) for r in (rev, ~rev)]
    # Each line's strip: its tracks fill their length x the strip's height (spacing between two
    # neighbours, half a spacing and the free bead half at the outer lines); the rest of the strip
    # lies past the tracks' ends and is filled at each end by the worked link that turns there
    # (a link runs along the outline: the bead's own width) or, at a run's end, by the track.
    lone = np.ones(len(idx), dtype=bool)  # a run of a single track, either way
    for ok in oks:
        lone &= ~ok & ~np.append(ok[1:], False)
    dot = np.flatnonzero(lone & (track < min_run))
    stays = np.zeros(int(line.max()) + 3, dtype=bool)  # stays[k + 1]: line k has a track that stays
    others = np.ones(len(idx), dtype=bool)
    others[dot] = False
    stays[line[idx[others]] + 1] = True
    # a dot's line whose other tracks are all dots hands its strip to the neighbouring line of its
    # island (line ids of different islands are 2 apart), the one above if both have tracks
    lone_line = np.unique(line[idx[dot]])
    lone_line = lone_line[~stays[lone_line + 1]]
    near = np.where(stays[lone_line + 2], lone_line + 1, np.where(stays[lone_line], lone_line - 1, -1))
    extra_from, extra_to = lone_line[near >= 0], near[near >= 0]
    drop = dot[stays[line[idx[dot]] + 1] | np.isin(line[idx[dot]], extra_from)]
    stretch = np.setdiff1d(dot, drop)  # an island of one dot: drawn out along its line to min_run
    keep = np.ones(len(idx), dtype=bool)
    keep[drop] = False  # left out; a lone track's neighbours in the visit order start runs
    return [
        _run_chains(
            segs, line, idx, r, run_id, ok, keep, stretch, extra_from, extra_to, seg_layer, area, along, min_run
        )
        for r, ok in zip((rev, ~rev), oks)
    ]


def _worked_links(segs, line, xs, idx, rev, run_id, end_ring, mid_xs, mid_line, max_link) -> np.ndarray:
    """ok (M,): the link from visit j-1 into visit j is worked (_split_runs)."""
    entry = np.where(rev[:, None], segs[idx, 1], segs[idx, 0])
    exit_ = np.where(rev[:, None], segs[idx, 0], segs[idx, 1])
    ok = np.zeros(len(idx), dtype=bool)
    inner = np.flatnonzero(run_id[1:] == run_id[:-1]) + 1
    if inner.size and len(mid_line):
        short = np.linalg.norm(entry[inner] - exit_[inner - 1], axis=1) <= max_link + 1e-9
        x_exit = np.where(rev[inner - 1], xs[idx[inner - 1], 0], xs[idx[inner - 1], 1])
        x_entry = np.where(rev[inner], xs[idx[inner], 1], xs[idx[inner], 0])
        x_mid = 0.5 * (x_exit + x_entry)
        m = np.minimum(line[idx[inner]], line[idx[inner - 1]])  # the half-way line between k and k+1 is k
        ok[inner] = short & on_segments(mid_line, mid_xs, m, x_mid)
        # a link from one ring of the island's outline to another (the outer one to a hole's) passes
        # between them beside the half-way line's crossing, through the hole's tip: not worked
        ring_exit = np.where(rev[inner - 1], end_ring[idx[inner - 1], 0], end_ring[idx[inner - 1], 1])
        ring_entry = np.where(rev[inner], end_ring[idx[inner], 1], end_ring[idx[inner], 0])
        ok[inner] &= ring_exit == ring_entry
    return ok


def _run_chains(
    segs, line, idx, rev, run_id, ok, keep, stretch, extra_from, extra_to, seg_layer, area, along, min_run
) -> tuple[Chains, np.ndarray]:
    """One variant's chains and their runs (_split_runs): visits `keep`, the dots `stretch` drawn out."""
    entry = np.where(rev[:, None], segs[idx, 1], segs[idx, 0])
    exit_ = np.where(rev[:, None], segs[idx, 0], segs[idx, 1])
    track = np.linalg.norm(exit_ - entry, axis=1)
    if stretch.size:
        centre = 0.5 * (entry[stretch] + exit_[stretch])
        sign = np.where(rev[stretch], -1.0, 1.0)[:, None]
        entry[stretch] = centre - sign * (0.5 * min_run) * along[idx[stretch]]
        exit_[stretch] = centre + sign * (0.5 * min_run) * along[idx[stretch]]
        track[stretch] = min_run
    idx, ok, entry, exit_, track, run_id = idx[keep], ok[keep], entry[keep], exit_[keep], track[keep], run_id[keep]
    cuts = np.flatnonzero(~ok)
    link = np.zeros(len(idx))
    link[1:] = np.linalg.norm(entry[1:] - exit_[:-1], axis=1)
    present = np.zeros(int(line.max()) + 1, dtype=bool)
    present[line[idx]] = True
    ids, local = np.flatnonzero(present), (np.cumsum(present) - 1)[line[idx]]
    strip, height = area[0][ids], area[1][ids]
    # a dot's strip (the cap of an island's tip) goes to the next line in, spread along its tracks
    extra = np.bincount(np.searchsorted(ids, extra_to), area[0][extra_from], len(ids))
    line_len = np.bincount(local, track, len(ids))
    base = track * (height[local] + extra[local] / np.maximum(line_len[local], 1e-12))
    strip = strip + extra
    filled = np.bincount(local, base, len(ids))
    base *= np.where(filled > strip, strip / np.maximum(filled, 1e-300), 1.0)[local]
    end = np.maximum(strip - filled, 0.0) / (2.0 * np.bincount(local, minlength=len(ids)))  # each track end's share
    linked_in = ok
    linked_out = np.append(ok[1:], False)
    # a track shorter than min_run at a chain's end (a line grazing the island's tip, linked on one side)
    # cannot lay its free end's share on its own length (the flow would be unbounded): the link lays it
    hand = (track < min_run) & (linked_in != linked_out)
    free_ends = 2 - linked_in.astype(int) - linked_out.astype(int) - hand.astype(int)
    track_w = (base + end[local] * free_ends) / np.maximum(track, 1e-12)
    into = np.zeros(len(idx))
    into[1:] = end[local[1:]] + end[local[:-1]]
    into += np.where(hand & linked_in, end[local], 0.0)
    into[1:] += np.where(hand & linked_out, end[local], 0.0)[:-1]
    link_w = np.where(ok, into / np.maximum(link, 1e-12), 0.0)
    pts = np.empty((2 * len(idx), 2))
    pts[0::2], pts[1::2] = entry, exit_
    w = np.empty(2 * len(idx))
    w[0::2], w[1::2] = link_w, track_w
    w[2 * cuts] = 0.0  # the move onto a chain's first point is travel
    ptr = np.append(2 * cuts, 2 * len(idx))
    chains = Chains(pts, w, ptr, seg_layer[idx[cuts]], np.zeros(len(cuts), dtype=bool), np.zeros(len(cuts), int))
    return chains, run_id[cuts]
