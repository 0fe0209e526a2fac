"""Contour points and zigzag paths: inside the polygon, covering it, exactly spaced, checked with shapely."""

import manifold3d as m3
import numpy as np
import pytest
import shapely
from shapely.geometry import MultiPolygon, Polygon

from robot.exceptions import InputError
from slicing.bead import spacing_for_void_density, void_density
from slicing.buildability import fill_notes
from slicing.crosssection import from_manifold, from_shapely
from slicing.layers import slice_layers
from slicing.parametric import block, block_toolpath
from slicing.raster import (
    _rotated_extents,
    contour_points,
    raster_tracks,
    read_contour_points,
    scan_segments,
    write_contour_points,
    zigzag_toolpath,
)
from slicing.text import text_model, text_outline
from slicing.toolpath import DEPOSIT, INK, TRAVEL


def plate_with_holes():
    outer = Polygon([(0, 0), (60, 0), (60, 10), (35, 40), (0, 40)])
    return MultiPolygon(
        [outer.difference(shapely.Point(15, 20).buffer(6)).difference(Polygon([(40, 5), (52, 5), (52, 12), (40, 12)]))]
    )


SHAPES = {"plate": plate_with_holes, "text": lambda: text_outline("Rg激", font="noto-sans-cjk-sc", height_mm=30)}


def _rot(points, angle_deg):
    a = np.radians(angle_deg)
    R = np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
    return points @ R.T


@pytest.mark.parametrize("shape", list(SHAPES))
@pytest.mark.parametrize("angle", [0.0, 30.0, 90.0, -47.5])
def test_segments_inside_and_covering(shape, angle):
    poly = SHAPES[shape]()
    s = 0.7
    segs = contour_points(poly, s, angle)
    assert segs.shape[1:] == (2, 2) and len(segs) > 10
    lines = shapely.linestrings(segs)
    # every segment lies in the polygon, its ends on the boundary
    assert shapely.covered_by(lines, poly.buffer(1e-7)).all()
    assert np.abs(shapely.distance(shapely.points(segs.reshape(-1, 2)), poly.boundary)).max() < 1e-7
    # coverage: the summed length is the area over the spacing (Cavalieri), to a discretisation error
    total = np.linalg.norm(segs[:, 1] - segs[:, 0], axis=1).sum()
    assert abs(total * s - poly.area) / poly.area < 0.02
    # planes exactly spacing apart, on the grid (k + 1/2) * s in the rotated frame
    y = _rot(segs[:, 0], angle)[:, 1]
    k = y / s - 0.5
    assert np.allclose(k, np.round(k), atol=1e-9)
    gaps = np.diff(np.unique(np.round(k)))
    assert gaps.min() == 1.0  # adjacent planes exactly one spacing apart (gaps only between glyphs)


def test_segments_equal_shapely_intersection():
    poly = plate_with_holes()
    s = 1.3
    segs = contour_points(poly, s, 0.0)
    ys = (np.arange(-1, int(40 / s) + 2) + 0.5) * s
    ref = shapely.intersection(shapely.MultiLineString([[(-1, y), (61, y)] for y in ys]), poly)
    ref_segs = np.array([np.asarray(g.coords)[[0, -1]] for g in getattr(ref, "geoms", [ref])])
    ref_segs.sort(axis=1)
    ours = np.sort(segs, axis=1)

    def key(a):
        return np.lexsort((a[:, 0, 0], a[:, 0, 1]))

    assert len(ours) == len(ref_segs)
    assert np.allclose(ours[key(ours)], ref_segs[key(ref_segs)], atol=1e-9)


def test_batch_equals_one_by_one():
    polys = [plate_with_holes(), SHAPES["text"](), Polygon()]
    angles = [0.0, 45.0, 90.0]
    segs, line, owner = scan_segments(polys, 0.9, angles)
    for i, (p, a) in enumerate(zip(polys, angles)):
        one = contour_points(p, 0.9, a) if not p.is_empty else np.empty((0, 2, 2))
        assert np.allclose(segs[owner == i], one)


def test_zigzag_block_paper_i():
    """Paper I test path: 10x10x1 mm, 0.1 mm layers, 2 mm track, 0.3 overlap, 0/90 alternation:
    7 tracks a layer on the 8 mm between the outer track centres, spacing evened out to 8/6 mm."""
    path = block_toolpath()
    dep = path.kind == DEPOSIT
    layers = np.unique(path.layer)
    assert len(layers) == 10
    assert np.allclose(np.sort(np.unique(np.round(path.points[dep, 2], 9))), 0.1 * np.arange(1, 11))
    assert np.all(np.abs(path.points[dep, :2]) <= 4 + 1e-9)  # track centres half a bead inside
    for i in layers:
        p = path.points[(path.layer == i) & dep]
        across = 1 if i % 2 == 0 else 0
        assert np.allclose(np.diff(np.unique(np.round(p[:, across], 9))), 8.0 / 6.0)
        work = np.linalg.norm(np.diff(path.points[path.layer == i], axis=0), axis=1)[
            path.kind[path.layer == i][1:] == DEPOSIT
        ]
        assert abs(work.sum() - (7 * 8 + 6 * 8.0 / 6.0)) < 1e-6  # seven 8 mm tracks and six links
    # Paper I counts 60 track-to-track gaps over the 10 layers
    ends, layer = raster_tracks(path)
    assert np.array_equal(np.bincount(layer), [7] * 10) and sum(np.bincount(layer) - 1) == 60


def _beads(path, w, cap="round"):
    """The area the path's beads cover: every work move swept by a w-wide bead (shapely buffers)."""
    work = np.flatnonzero(path.kind[1:] != TRAVEL) + 1
    moves = shapely.linestrings(np.stack([path.points[work - 1, :2], path.points[work, :2]], axis=1))
    return shapely.union_all(
        shapely.buffer(moves, w / 2, cap_style=cap, join_style="mitre" if cap == "square" else "round")
    )


OUTLINES = {
    "rectangle": shapely.box(-50, -30, 50, 30),
    "disc": shapely.Point(0, 0).buffer(40, quad_segs=64),
    "plate": plate_with_holes().geoms[0],
}


@pytest.mark.parametrize("name", list(OUTLINES))
@pytest.mark.parametrize("angle", [0.0, 90.0, 30.0])
def test_beads_end_on_the_outline(name, angle):
    """The beads stay inside the outline (within 0.01 mm) and reach it: the outer beads' edges
    and the tracks' ends lie on the outline, not half a track over it (shapely buffers)."""
    outline, w = OUTLINES[name], 4.0
    layers = slice_layers(from_manifold(m3.Manifold.extrude(from_shapely(outline), 2.0)), 2.0)
    path = zigzag_toolpath(layers, w, 0.3, (angle,), clearance=0.0)
    round_beads = _beads(path, w)
    assert shapely.covered_by(round_beads, outline.buffer(0.01))
    # every raster track ends half a bead from the outline
    ends, _ = raster_tracks(path)
    tips = shapely.points(path.points[ends.ravel(), :2])
    assert np.abs(shapely.distance(tips, outline.boundary) - w / 2).max() < 0.01
    if angle in (0.0, 90.0) and name == "rectangle":
        # where the outline's extreme across the raster is an edge (not a corner a round bead
        # cannot fill, nor a disc's tangent point, where the outer line's track is a dot), the outer
        # beads' edges are on it
        across = [shapely.affinity.rotate(g, -angle, origin=(0, 0)).bounds for g in (round_beads, outline)]
        assert abs(across[0][1] - across[1][1]) < 0.01 and abs(across[0][3] - across[1][3]) < 0.01
    if name == "rectangle" and angle == 0.0:
        # square-ended beads fill the rectangle to its corners
        assert outline.buffer(-0.01).difference(_beads(path, w, "square")).area < 1e-6


def test_volume_balance_of_the_path_is_the_layer_area():
    """Each layer's moves fill (width x length) exactly its polygon's area, a track between two
    neighbours the track spacing, a link along the outline the bead's own width."""
    layers = slice_layers(from_manifold(m3.Manifold.extrude(from_shapely(plate_with_holes()), 3.0)), 1.0)
    for perimeters in (0, 1, 2):
        path = zigzag_toolpath(layers, 2.0, 0.3, (0, 90), perimeters=perimeters, clearance=3.0)
        d = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
        for layer in layers:
            m = path.layer[1:] == layer.index
            filled = float(np.dot(np.nan_to_num(path.width[1:][m]), d[m]))
            assert abs(filled - layer.polygon.area) < 0.01 * layer.polygon.area
    block_path = block_toolpath()
    tracks, layer = raster_tracks(block_path)
    w, y = block_path.width[tracks[:, 1]], block_path.points[tracks[:, 1], 1]
    inner = (layer % 2 == 0) & (np.abs(y) < 3.9)  # 0 deg layers: the tracks between two neighbours
    assert inner.sum() == 25 and np.allclose(w[inner], 8.0 / 6.0)
    links = np.flatnonzero((block_path.kind[1:] == DEPOSIT) & (np.abs(np.diff(block_path.points[:, 0])) < 1e-9)) + 1
    inner_links = links[(block_path.layer[links] % 2 == 0) & (np.abs(block_path.points[links - 1, 1]) < 3.9)]
    inner_links = inner_links[np.abs(block_path.points[inner_links, 1]) < 3.9]
    assert len(inner_links) and np.allclose(block_path.width[inner_links], 2.0)  # the bead's own width


@pytest.mark.parametrize("source", ["disc", "text"])
def test_island_tips_are_filled_at_a_finite_flow(source):
    """Where a raster line only grazes an island (a disc's extreme, a glyph's tip) its track is a
    dot: no deposit segment may carry its strip's material on a vanishing length (an infinite
    screw flow). Every segment is at least half a bead long and every layer still gets its area's material."""
    if source == "disc":
        outline = OUTLINES["disc"]
        layers = slice_layers(from_manifold(m3.Manifold.extrude(from_shapely(outline), 2.0)), 2.0)
    else:
        layers = slice_layers(text_model("Hello", height_mm=40.0, depth_mm=1.0), 1.0)
    w = 2.0 if source == "text" else 4.0
    path = zigzag_toolpath(layers, w, 0.3, (0.0, 90.0), clearance=5.0)
    d = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
    c = np.concatenate([[0.0], np.cumsum(d)])
    runs = [c[b - 1] - c[max(a, 1) - 1] for kind, a, b in path.segments() if kind == DEPOSIT]
    assert runs and min(runs) >= 0.5 * w - 1e-9
    for layer in layers:
        m = path.layer[1:] == layer.index
        filled = float(np.dot(np.nan_to_num(path.width[1:][m]), d[m]))
        assert abs(filled - layer.polygon.area) < 0.01 * layer.polygon.area


def test_zigzag_deposits_stay_inside_each_layer():
    poly = plate_with_holes()

    solid = from_manifold(m3.Manifold.extrude(from_shapely(poly), 3.0))
    layers = slice_layers(solid, 1.0)
    path = zigzag_toolpath(layers, 2.0, 0.3, (0, 90), perimeters=1, clearance=4.0, kind=INK)
    work = np.flatnonzero(path.kind[1:] == INK) + 1
    moves = shapely.linestrings(np.stack([path.points[work - 1, :2], path.points[work, :2]], axis=1))
    assert shapely.covered_by(moves, poly.buffer(1e-6)).all()
    # travel lifts by the clearance above the layer top
    lifted = path.points[path.kind == TRAVEL, 2]
    assert set(np.round(np.unique(lifted), 9)) <= {1.0, 2.0, 3.0, 5.0, 6.0, 7.0}
    assert path.speed[path.kind == TRAVEL].min() == 50.0 and path.speed[path.kind == INK].max() == 10.0


def test_zigzag_is_deterministic():
    layers = slice_layers(block((30, 20, 2)), 0.5)
    a = zigzag_toolpath(layers, 1.5, 0.2, (0, 45, 90))
    b = zigzag_toolpath(layers, 1.5, 0.2, (0, 45, 90))
    assert np.array_equal(a.points, b.points) and np.array_equal(a.kind, b.kind)


def test_contour_point_file_round_trip(tmp_path):
    layers = slice_layers(block((12, 8, 1)), 0.5)
    p = tmp_path / "contour_points.txt"
    write_contour_points(p, layers, 2.0, 0.3, [0, 90])
    back = read_contour_points(p)
    assert [b[0] for b in back] == [0, 1] and [b[2] for b in back] == [0.0, 90.0]
    # the file holds the path's tracks: its raster moves start and end at the listed points
    path = zigzag_toolpath(layers, 2.0, 0.3, (0, 90))
    ends, _ = raster_tracks(path)
    listed = np.concatenate([b[3] for b in back]).reshape(-1, 2)
    assert len(listed) == 2 * len(ends)
    assert np.allclose(np.sort(listed, axis=0), np.sort(path.points[ends.ravel(), :2], axis=0), atol=5e-5)


def test_void_density_paper_v():
    # touching ellipses, no flattening: 1 - pi/4 (eq 2 with delta = 0)
    assert abs(void_density(1.0, 1.0) - (1 - np.pi / 4)) < 1e-12
    # overlap (negative gap) and flattening both lower the void density (eq 3)
    assert (
        void_density(1.0, 0.5, gap=-0.3, flatten=0.1)
        < void_density(1.0, 0.5, gap=0.0, flatten=0.1)
        < void_density(1.0, 0.5)
    )
    s = spacing_for_void_density(1.0, 0.5, 0.05, flatten=0.1)
    assert abs(void_density(1.0, 0.5, gap=s - 2.0, flatten=0.1) - 0.05) < 1e-12


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"track_width": 0}, "track width"),
        ({"track_width": 2, "overlap": 1.0}, "overlap"),
        ({"track_width": 2, "angles_deg": ()}, "raster angles"),
    ],
)
def test_bad_zigzag_arguments(kw, message):
    with pytest.raises(InputError, match=message):
        zigzag_toolpath(slice_layers(block((5, 5, 1)), 0.5), **kw)


def test_fill_notes_name_the_layers_a_track_cannot_fill():
    """Strokes narrower than the bead get no track: the report says how much of the layer is left."""
    thin = slice_layers(text_model("robohm", height_mm=20.0, depth_mm=1.0), 1.0)
    path = zigzag_toolpath(thin, 3.0, 0.3, (0.0,), clearance=5.0)
    (note,) = fill_notes(thin, path)
    d = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
    frac = float(np.dot(np.nan_to_num(path.width[1:]), d)) / thin[0].area  # an independent sum of the one layer
    assert f"{100 * frac:.0f}% of its" in note and frac < 0.9
    wide = slice_layers(text_model("robohm", height_mm=60.0, depth_mm=1.0), 1.0)
    assert fill_notes(wide, zigzag_toolpath(wide, 3.0, 0.3, (0.0,), clearance=5.0)) == []


def test_rotated_extents_equal_the_rotated_vertices_bounds():
    """Quarter turns come from the bounding box, other angles from every vertex: both equal the
    extremes of the vertices rotated by the angle."""
    rng = np.random.default_rng(1)
    polys = np.array([shapely.MultiPoint(rng.uniform(-50, 50, (6, 2))).convex_hull for _ in range(64)], dtype=object)
    angles = rng.choice([0.0, 90.0, 180.0, 270.0, -90.0, 450.0, 30.0, 45.0, 123.4], len(polys))
    for poly, a, row in zip(polys, angles, _rotated_extents(polys, angles)):
        xy, t = shapely.get_coordinates(poly), np.radians(a)
        xr, yr = xy @ [np.cos(t), np.sin(t)], xy @ [-np.sin(t), np.cos(t)]
        assert np.allclose(row, [xr.min(), xr.max(), yr.min(), yr.max()], rtol=0, atol=1e-12)


def test_a_track_grazing_a_corner_at_a_runs_end_lays_no_unbounded_flow():
    """A diamond's outer raster lines graze its corners: their tracks are dots, linked to the next line
    at one end only. The dot cannot lay its free end's share of the strip on its own length (that flow
    is unbounded); the link does, and the layer still gets its area's material."""
    diamond = shapely.Polygon([(0, -20), (20, 0), (0, 20), (-20, 0)])
    layers = slice_layers(from_manifold(m3.Manifold.extrude(from_shapely(diamond), 2.0)), 2.0)
    w = 4.0
    path = zigzag_toolpath(layers, w, 0.3, (0.0,), clearance=5.0)
    d = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
    work = path.kind[1:] == DEPOSIT
    assert np.nanmax(path.width[1:][work]) < 3.0 * w
    filled = float(np.dot(np.nan_to_num(path.width[1:][work]), d[work]))
    assert abs(filled - layers[0].polygon.area) < 0.01 * layers[0].polygon.area


def test_scan_along_gives_the_segments_ends_along_their_lines():
    """scan_segments(along=True): each chord's ends as positions along its raster line, the same
    chords as the 2D segments projected onto the raster direction."""
    polys = [plate_with_holes(), OUTLINES["disc"], shapely.box(-3, -2, 9, 4)]
    angles = [0.0, 37.0, 90.0]
    segs, k, own = scan_segments(polys, 1.3, angles)
    ends, k2, own2 = scan_segments(polys, 1.3, angles, along=True)
    a = np.radians(np.asarray(angles))[own]
    direction = np.column_stack([np.cos(a), np.sin(a)])
    assert np.array_equal(k, k2) and np.array_equal(own, own2)
    assert np.allclose(np.einsum("mij,mj->mi", segs, direction), ends, rtol=0, atol=1e-9)
    assert np.all(ends[:, 1] > ends[:, 0])


def test_a_layer_narrower_than_one_track_is_refused_or_filled_by_its_perimeter():
    """A 10 mm square at a 10 mm track holds no track at all: one clear refusal, not a crash. At 6 mm
    with one perimeter the perimeter fits (inset 3 mm: a 4 mm square) and no raster does: the path is
    the perimeter alone, each layer's loop inside the square."""
    layers = slice_layers(block((10, 10, 1)), 0.5)
    with pytest.raises(InputError, match="no layer has any area to fill at a track width of 10 mm"):
        zigzag_toolpath(layers, 10.0, 0.3, (0.0, 90.0), 0)
    path = zigzag_toolpath(layers, 6.0, 0.3, (0.0, 90.0), 1)
    work = path.points[path.kind == DEPOSIT]
    assert len(work) and np.allclose(np.abs(work[:, :2]).max(axis=0), 2.0)  # the loop at +-(5 - 3) mm
