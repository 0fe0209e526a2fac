"""Model loading: every format, unit conversion, repairs, and the named errors."""

import gmsh
import manifold3d as m3
import numpy as np
import pytest
import trimesh

from robot.exceptions import InputError
from slicing.crosssection import from_manifold, to_manifold
from slicing.parts import centre_on_base, load_model


def bracket():
    """An L bracket with a bore, by manifold3d CSG (mm)."""
    base = m3.Manifold.cube([60, 40, 10])
    wall = m3.Manifold.cube([10, 40, 50])
    bore = m3.Manifold.cylinder(20, 6, circular_segments=48).translate([30, 20, -5])
    return base + wall - bore


def write_step(path, box=(10.0, 20.0, 30.0), hole_r=3.0):
    """A box with a through hole written by gmsh's OpenCASCADE kernel (mm)."""
    gmsh.initialize(["-noenv"])
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("part")
        b = gmsh.model.occ.addBox(0, 0, 0, *box)
        c = gmsh.model.occ.addCylinder(box[0] / 2, box[1] / 2, -1, 0, 0, box[2] + 2, hole_r)
        gmsh.model.occ.cut([(3, b)], [(3, c)])
        gmsh.model.occ.synchronize()
        gmsh.write(str(path))
    finally:
        gmsh.finalize()


def test_step_in_metres_becomes_mm(tmp_path):
    p = tmp_path / "part.step"
    write_step(p)
    mesh = load_model(p)
    assert mesh.is_watertight
    assert np.allclose(mesh.extents, [10, 20, 30], atol=1e-3)
    exact = 10 * 20 * 30 - np.pi * 9 * 30
    assert abs(mesh.volume - exact) / exact < 0.01  # the hole is tessellated
    assert any("mm" in r for r in mesh.metadata["robohm_repairs"])


@pytest.mark.parametrize("ext", ["stl", "obj", "ply", "3mf", "glb"])
def test_mesh_formats_round_trip(tmp_path, ext):
    ref = bracket()
    mesh = from_manifold(ref)
    p = tmp_path / f"bracket.{ext}"
    mesh.export(p)
    units = "mm" if ext == "glb" else None  # glTF is metres by its standard; this file was written in mm
    loaded = load_model(p, units=units)
    assert loaded.is_watertight
    assert abs(loaded.volume - ref.volume()) / ref.volume() < 1e-6
    assert np.allclose(loaded.bounds, mesh.bounds, atol=1e-4)


def test_unwelded_flipped_and_holed_meshes_are_repaired(tmp_path):
    mesh = from_manifold(bracket())
    soup = trimesh.Trimesh(
        mesh.vertices[mesh.faces].reshape(-1, 3), np.arange(len(mesh.faces) * 3).reshape(-1, 3), process=False
    )
    faces = soup.faces.copy()
    faces[:5] = faces[:5, ::-1]  # five faces wound the wrong way
    holed = trimesh.Trimesh(soup.vertices, faces[1:], process=False)  # and one triangle missing
    p = tmp_path / "broken.stl"
    holed.export(p)
    loaded = load_model(p)
    assert loaded.is_watertight and loaded.is_winding_consistent
    assert abs(loaded.volume - mesh.volume) / mesh.volume < 1e-6
    notes = " ".join(loaded.metadata["robohm_repairs"])
    assert "filled holes" in notes and "winding" in notes


def test_inside_out_mesh_is_turned(tmp_path):
    mesh = from_manifold(bracket())
    inverted = trimesh.Trimesh(mesh.vertices, mesh.faces[:, ::-1], process=False)
    p = tmp_path / "inside_out.stl"
    inverted.export(p)
    loaded = load_model(p)
    assert loaded.volume > 0 and abs(loaded.volume - mesh.volume) < 1e-6 * mesh.volume


@pytest.mark.parametrize(
    "content, name, message",
    [
        (b"", "empty.stl", "the file is empty"),
        (b"solid x\nfacet normal 0 0 1\nendsolid x\n", "junk.stl", "broken"),
        (b"hello", "notes.txt", "unsupported model format"),
    ],
)
def test_bad_files_are_named(tmp_path, content, name, message):
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(InputError) as info:
        load_model(p)
    assert str(p) in str(info.value)
    if message != "broken":
        assert message in str(info.value)


def test_open_surface_is_not_a_volume(tmp_path):
    mesh = from_manifold(bracket())
    open_mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[: len(mesh.faces) // 2], process=False)
    p = tmp_path / "open.stl"
    open_mesh.export(p)
    with pytest.raises(InputError, match="not a closed volume"):
        load_model(p)


def test_missing_file():
    with pytest.raises(InputError, match="no such file"):
        load_model("does/not/exist.stl")


def test_centre_on_base():
    mesh = centre_on_base(from_manifold(bracket().translate([100, -50, 7])))
    lo, hi = mesh.bounds
    assert np.allclose((lo + hi)[:2], 0) and abs(lo[2]) < 1e-12
    assert to_manifold(mesh).volume() > 0
