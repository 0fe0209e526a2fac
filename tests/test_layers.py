"""Layers against exact cross-sections of analytic solids and against trimesh's section (a second library)."""

import manifold3d as m3
import numpy as np
import pytest
import shapely
import trimesh

from robot.exceptions import InputError
from slicing.crosssection import from_manifold
from slicing.layers import layer_frame, slice_layers
from slicing.parametric import block


def test_box_layers_heights_and_areas():
    layers = slice_layers(block((10, 20, 1)), 0.1)
    assert len(layers) == 10
    assert np.allclose([layer.z for layer in layers], 0.05 + 0.1 * np.arange(10))
    assert np.allclose([layer.top for layer in layers], 0.1 + 0.1 * np.arange(10))
    assert np.allclose([layer.area for layer in layers], 200.0)


def test_cylinder_with_bore_is_an_exact_polygon_difference():
    n = 64
    solid = m3.Manifold.cylinder(30, 20, circular_segments=n) - m3.Manifold.cylinder(
        40, 8, circular_segments=n
    ).translate([0, 0, -5])
    layers = slice_layers(from_manifold(solid), 2.0)

    def ngon(r):
        return 0.5 * n * r * r * np.sin(2 * np.pi / n)

    assert np.allclose([layer.area for layer in layers], ngon(20) - ngon(8), rtol=1e-9)
    assert all(len(layer.polygon.geoms) == 1 and len(layer.polygon.geoms[0].interiors) == 1 for layer in layers)


def test_sphere_sections_follow_pi_r2_minus_z2():
    R = 25.0
    sphere = from_manifold(m3.Manifold.sphere(R, circular_segments=256))
    layers = slice_layers(sphere, 2.5)
    z = np.array([layer.z for layer in layers]) - R
    assert np.allclose([layer.area for layer in layers], np.pi * (R * R - z * z), rtol=2e-3, atol=0.5)


def test_slicing_along_x_and_diagonal():
    cube = block((10, 20, 30))
    along_x = slice_layers(cube, 1.0, direction=(1, 0, 0))
    assert len(along_x) == 10 and np.allclose([layer.area for layer in along_x], 20 * 30)
    a = 20.0
    diag = slice_layers(block((a, a, a)), a * np.sqrt(2) / 2, direction=(1, 1, 0), first_layer=a * np.sqrt(2) / 2)
    # the mid-plane of a cube perpendicular to a face diagonal is an a x a*sqrt(2) rectangle
    assert abs(diag[0].area - np.sqrt(2) * a * a) < 1e-6


def test_layers_match_trimesh_sections(rng):
    solid = (
        m3.Manifold.cube([40, 30, 20])
        - m3.Manifold.sphere(12, 48).translate([20, 15, 20])
        + m3.Manifold.cylinder(30, 5, circular_segments=32).translate([5, 5, 0])
    )
    mesh = from_manifold(solid)
    direction = np.array([0.2, -0.3, 1.0])
    layers = slice_layers(mesh, 1.5, direction=direction)
    for layer in layers[::4]:
        origin = layer.origin + layer.z * layer.normal
        sec = mesh.section(plane_origin=origin, plane_normal=layer.normal)
        planar, _ = sec.to_2D(to_2D=trimesh.geometry.plane_transform(origin, layer.normal))
        # even-odd fill of trimesh's closed section curves
        region = shapely.Polygon()
        for curve in planar.discrete:
            region = region.symmetric_difference(shapely.Polygon(curve).buffer(0))
        area = region.area
        assert abs(area - layer.area) < 1e-6 * max(1.0, layer.area)


def test_to_3d_lies_on_the_layer_plane():
    layers = slice_layers(block((10, 10, 5)), 1.0, direction=(0, 1, 1))
    F = layer_frame((0, 1, 1))
    assert np.allclose(F @ F.T, np.eye(3))
    pts = layers[2].to_3d(np.array([[1.0, 2.0], [-3.0, 0.5]]))
    h = (pts - layers[2].origin) @ layers[2].normal
    assert np.allclose(h, layers[2].top)


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"layer_height": 0}, "layer height"),
        ({"layer_height": 0.1, "direction": (0, 0, 0)}, "non-zero"),
        ({"layer_height": 5.0, "first_layer": 50.0}, "thinner than"),
    ],
)
def test_bad_slicing_arguments(kw, message):
    with pytest.raises(InputError, match=message):
        slice_layers(block((10, 10, 10)), **kw)
