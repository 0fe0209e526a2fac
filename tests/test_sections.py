"""The batch slicer (slicing.sections) against manifold3d's own sections, a second slicer."""

from pathlib import Path

import manifold3d as m3
import numpy as np
import pytest
import shapely
import trimesh
from conftest import shuffled_groups
from hypothesis import given, settings
from hypothesis import strategies as st

from robot.exceptions import InputError
from slicing import sections
from slicing.crosssection import to_manifold, to_shapely
from slicing.layers import iter_layers, layer_frame, slice_layers
from slicing.parts import load_model
from slicing.sections import Sections, cycle_order, mesh_edges
from slicing.text import text_model

SAMPLES = Path(__file__).resolve().parents[1] / "samples"


def manifold_sections(solid: m3.Manifold, layers, direction) -> list:
    """manifold3d's section of `solid` at each layer's cut, in the layer's 2D frame."""
    F = layer_frame(direction)
    local = solid.transform(np.hstack([F, np.zeros((3, 1))]).tolist())
    zmin = np.asarray(local.bounding_box()).reshape(2, 3)[0, 2]
    return [to_shapely(local.slice(float(zmin + layer.z))) for layer in layers]


def rings(poly) -> int:
    return sum(1 + len(p.interiors) for p in poly.geoms)


def assert_same_sections(solid: m3.Manifold, layer_height: float, direction=(0.0, 0.0, 1.0)):
    layers = slice_layers(solid, layer_height, direction=direction)
    ref = manifold_sections(solid, layers, direction)
    area = np.array([layer.area for layer in layers])
    ref_area = np.array([r.area for r in ref])
    # manifold3d rounds its sections' vertices to 8 decimals (Clipper2): each moves <= 0.7e-8 mm,
    # which moves the area by <= 0.7e-8 mm per mm of outline on top of the 1e-9 relative
    perimeter = np.array([r.length for r in ref])
    assert np.all(np.abs(area - ref_area) <= 1e-9 * ref_area + 1e-8 * perimeter)
    assert [rings(layer.polygon) for layer in layers] == [rings(r) for r in ref]
    assert all(layer.polygon.is_valid for layer in layers)
    # the same region, not only the same area: nothing of one lies outside the other
    for layer, r in list(zip(layers, ref))[:: max(1, len(layers) // 12)]:
        assert shapely.symmetric_difference(layer.polygon, r).area <= 1e-9 * r.area + 2e-8 * r.length
    return layers


def sphere_with_bores(segments: int) -> m3.Manifold:
    body = m3.Manifold.sphere(100.0, circular_segments=segments)
    for k in range(6):
        a = k * np.pi / 3
        bore = m3.Manifold.cylinder(260, 12, circular_segments=segments // 4)
        body = body - bore.translate([60 * np.cos(a), 60 * np.sin(a), -130])
    return body


def test_sphere_with_bores_matches_manifold3d():
    assert_same_sections(sphere_with_bores(160), 0.7)


def test_bored_block_matches_manifold3d_and_drops_the_wall_quads_diagonals():
    n = 48
    body = m3.Manifold.cube([120.0, 120.0, 30.0])
    for i in range(3):
        for j in range(3):
            body = body - m3.Manifold.cylinder(50.0, 8.0, circular_segments=n).translate(
                [20 + 40 * i, 20 + 40 * j, -10]
            )
    layers = assert_same_sections(body, 0.5)
    for layer in layers:
        (poly,) = layer.polygon.geoms
        assert len(poly.exterior.coords) - 1 == 4
        # each bore an n-gon: the cuts of its quads' diagonals lie on the chords and are dropped
        assert [len(r.coords) - 1 for r in poly.interiors] == [n] * 9


def test_many_band_groups_match_manifold3d(monkeypatch):
    # groups of ~400 crossings: the bores' wall edges and triangles span every group, the sphere's one or two
    monkeypatch.setattr(sections, "BAND_CHUNK", 400)
    block = m3.Manifold.cube([60.0, 60.0, 20.0]) - m3.Manifold.cylinder(40.0, 9.0, circular_segments=40).translate(
        [30, 30, -10]
    )
    solid = block + sphere_with_bores(48).scale([0.25, 0.25, 0.25]).translate([30, 30, 30])
    m = solid.to_mesh64()
    v, f = np.asarray(m.vert_properties)[:, :3], np.asarray(m.tri_verts)
    z = np.arange(0.35, 55.0, 0.7)
    assert len(Sections(v, f, z).band_groups()) >= 10
    assert_same_sections(solid, 0.7)


def test_text_and_its_counters_match_manifold3d():
    mesh = text_model("B8 做", font="noto-sans-cjk-sc", height_mm=20.0, depth_mm=3.0)
    man = to_manifold(mesh)
    layers = assert_same_sections(man, 0.4)
    assert rings(layers[0].polygon) >= 6  # B: 3 rings, 8: 3 rings, and the CJK glyph's


def test_sample_step_part_matches_manifold3d_in_a_tilted_direction():
    mesh = load_model(SAMPLES / "bearing-seat" / "bearing_seat.step")
    man = to_manifold(mesh)
    assert_same_sections(man, 1.0)
    assert_same_sections(man, 1.3, direction=(0.3, -0.2, 1.0))


def test_nested_island_in_a_hole_and_planes_through_vertices():
    frame = m3.Manifold.cube([50, 50, 10]) - m3.Manifold.cube([30, 30, 12]).translate([10, 10, -1])
    solid = frame + m3.Manifold.cube([10, 10, 10]).translate([20, 20, 0])
    layers = assert_same_sections(solid, 1.0)
    # two polygons: the frame with its hole, and the island standing in that hole
    assert sorted(len(p.interiors) for p in layers[3].polygon.geoms) == [0, 1]
    # an octahedron cut through its equator vertices: the square |x| + |y| <= 1, area 2
    octa = trimesh.Trimesh(
        [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]],
        [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]],
    )
    (middle,) = slice_layers(octa, 2.0, first_layer=1.0)
    assert middle.area == pytest.approx(2.0, rel=1e-12)


def test_self_intersecting_mesh_falls_back_to_manifold3d_union():
    # two overlapping boxes in one mesh, not unioned: their rings cross in every layer
    a = trimesh.creation.box((20, 20, 10))
    b = trimesh.creation.box((20, 20, 10))
    b.apply_translation([10, 10, 0])
    both = trimesh.util.concatenate([a, b])
    layers = slice_layers(both, 1.0)
    # the union of two 20 x 20 squares overlapping by 10 x 10
    assert np.allclose([layer.area for layer in layers], 700.0)
    assert all(layer.polygon.is_valid for layer in layers)


def test_open_or_misoriented_mesh_is_refused_not_looped():
    box = trimesh.creation.box((10, 10, 10))
    faces = np.asarray(box.faces)
    with pytest.raises(InputError, match="closed 2-manifold"):
        Sections(np.asarray(box.vertices), faces[1:], np.array([0.0]))
    flipped = faces.copy()
    flipped[0] = flipped[0, ::-1]  # one triangle wound the wrong way: the rings cannot close
    with pytest.raises(InputError, match="consistently oriented"):
        list(Sections(np.asarray(box.vertices), flipped, np.array([-2.0, 0.0, 2.0])).iter_polygons())


def test_iter_layers_streams_the_same_layers_with_progress():
    solid = sphere_with_bores(64)
    seen = []
    streamed = list(iter_layers(solid, 2.0, progress=lambda k, n: seen.append((k, n))))
    listed = slice_layers(solid, 2.0)
    assert [layer.polygon.wkb for layer in streamed] == [layer.polygon.wkb for layer in listed]
    assert seen[-1] == (len(listed), len(listed))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(1, 300), min_size=1, max_size=40), st.randoms(use_true_random=False))
def test_cycle_order_walks_every_cycle_of_a_permutation(lengths, rnd):
    n = sum(lengths)
    nxt = np.empty(n, dtype=np.int64)
    for cyc in shuffled_groups(lengths, rnd):  # a cycle through each group of shuffled nodes
        nxt[cyc] = np.roll(cyc, -1)
    order, ptr = cycle_order(nxt)
    assert sorted(order.tolist()) == list(range(n))
    assert sorted(np.diff(ptr).tolist()) == sorted(lengths)
    for a, b in zip(ptr[:-1], ptr[1:]):
        ring = order[a:b]
        assert np.array_equal(nxt[ring], np.roll(ring, -1))
    # keyed: the same cycles from the same first nodes, sorted by the first node's key (ties as unkeyed)
    key = np.array([rnd.randrange(4) for _ in range(n)])
    keyed, kptr = cycle_order(nxt, key)
    cycles = [order[a:b].tolist() for a, b in zip(ptr[:-1], ptr[1:])]
    expect = sorted(cycles, key=lambda c: key[c[0]])  # (sorted is stable)
    assert [keyed[a:b].tolist() for a, b in zip(kptr[:-1], kptr[1:])] == expect


@pytest.mark.parametrize("n_vertices", [None, 2**31 - 1])  # the packed-key sort, and the argsort when keys are too wide
def test_mesh_edges_match_trimesh_adjacency(n_vertices):
    mesh = trimesh.creation.icosphere(subdivisions=3)
    f = np.asarray(mesh.faces, dtype=np.int32)
    edges = mesh_edges(f, n_vertices or len(mesh.vertices))
    ends = {tuple(e) for e in edges.ends.tolist()}
    assert len(ends) == len(edges.ends) == len(mesh.edges_unique)
    assert ends == {tuple(e) for e in np.sort(mesh.edges_unique, axis=1).tolist()}
    # corner c of triangle t starts edge of_corner[t, c], to corner c + 1
    corner_ends = np.sort(np.stack([f, np.roll(f, -1, axis=1)], axis=-1), axis=-1)
    assert np.array_equal(edges.ends[edges.of_corner], corner_ends)
    # the two faces on each edge: trimesh's face adjacency, keyed by the shared edge
    pairs = {
        tuple(e): set(p)
        for e, p in zip(np.sort(mesh.face_adjacency_edges, axis=1).tolist(), mesh.face_adjacency.tolist())
    }
    assert all(pairs[tuple(e)] == set(p) for e, p in zip(edges.ends.tolist(), edges.faces.tolist()))
