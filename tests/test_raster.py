"""Contour points and zigzag paths: inside the polygon, covering it, exactly spaced, checked with shapely."""

import manifold3d as m3
import numpy as np
import pytest
import shapely
from shapely.geometry import MultiPolygon, Polygon

from robot.exceptions import InputError
from slicing.crosssection import from_manifold, from_shapely
from slicing.layers import slice_layers
from slicing.parametric import block, block_toolpath
from slicing.raster import (
    contour_points,
    read_contour_points,
    scan_segments,
    spacing_for_void_density,
    void_density,
    write_contour_points,
    zigzag_toolpath,
)
from slicing.text import text_outline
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
    """Paper I test path: 10x10x1 mm, 0.1 mm layers, 2 mm track, 0.3 overlap, 0/90 alternation."""
    path = block_toolpath()
    dep = path.kind == DEPOSIT
    layers = np.unique(path.layer)
    assert len(layers) == 10
    # deposits at each layer's top, inside the block (tracks end on its edges)
    assert np.allclose(np.sort(np.unique(np.round(path.points[dep, 2], 9))), 0.1 * np.arange(1, 11))
    assert np.all(np.abs(path.points[dep, :2]) <= 5 + 1e-9)
    # 7 tracks of 10 mm a layer, spaced 1.4 mm, alternating directions
    for i in layers:
        p = path.points[(path.layer == i) & dep]
        along = 0 if i % 2 == 0 else 1
        across = 1 - along
        assert np.allclose(np.diff(np.unique(np.round(p[:, across], 9))), 1.4)
        work = np.linalg.norm(np.diff(path.points[path.layer == i], axis=0), axis=1)[
            path.kind[path.layer == i][1:] == DEPOSIT
        ]
        assert abs(work.sum() - (8 * 10 + 7 * 1.4)) < 1e-9  # tracks at +-0.7, +-2.1, +-3.5, +-4.9 and seven links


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
    segs, line, owner = scan_segments([layer.polygon for layer in layers], 1.4, [0, 90])
    p = tmp_path / "contour_points.txt"
    write_contour_points(p, layers, 1.4, [0, 90])
    back = read_contour_points(p)
    assert [b[0] for b in back] == [0, 1] and [b[2] for b in back] == [0.0, 90.0]
    assert np.allclose(np.concatenate([b[3] for b in back]), segs, atol=5e-5)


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
