"""Solids whose surface touches itself (slicing.seams): accepted, split into a 2-manifold of the same
volume, and sliced to the analytic areas; an inner face is still refused."""

import gmsh
import manifold3d as m3
import numpy as np
import pytest
import trimesh
from conftest import cli

from robot.exceptions import InputError
from slicing.crosssection import from_manifold
from slicing.layers import slice_layers
from slicing.parts import load_model
from slicing.seams import split_touching


def box(lo, hi) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    b = trimesh.creation.box(hi - lo)
    b.apply_translation((lo + hi) / 2)
    return b


def one_mesh(tmp_path, name, *parts) -> str:
    """The parts written as one STL (their shared vertices weld when it is read)."""
    p = tmp_path / f"{name}.stl"
    trimesh.util.concatenate(list(parts)).export(p)
    return p


def ring(h: float = 10.0) -> list[trimesh.Trimesh]:
    """A C of three bars closed by a block that touches both tips along a vertical edge: a ring that
    touches itself. Cross-section 1200 + 800 + 800 + 400 = 3200 mm^2."""
    c = (
        m3.Manifold.cube([60, 20, h])
        + m3.Manifold.cube([20, 40, h]).translate([0, 20, 0])
        + m3.Manifold.cube([40, 20, h]).translate([20, 40, 0])
    )
    return [from_manifold(c), box((60, 20, 0), (80, 40, h))]


CASES = {  # name: (parts, volume mm^3, cross-section area mm^2 at every layer)
    "edge": ([box((0, 0, 0), (20, 20, 20)), box((20, 20, 0), (40, 40, 20))], 16000.0, 800.0),
    "vertex": ([box((0, 0, 0), (20, 20, 20)), box((20, 20, 20), (40, 40, 40))], 16000.0, 400.0),
    "ring": (ring(), 32000.0, 3200.0),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_touching_solids_load_as_one_manifold_and_slice(tmp_path, name):
    parts, volume, area = CASES[name]
    mesh = load_model(one_mesh(tmp_path, name, *parts))
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert abs(mesh.volume - volume) < 1e-6 * volume
    layers = slice_layers(mesh, 2.0)
    assert len(layers) == round(np.ptp(mesh.vertices[:, 2]) / 2.0)
    assert np.allclose([layer.area for layer in layers], area, rtol=1e-9)


def test_each_body_keeps_its_own_sheet():
    """Two boxes on one edge: the wedges are closed by each box's own faces (two bodies of 8000 mm^3),
    not across the empty quarter between them."""
    m = trimesh.util.concatenate([box((0, 0, 0), (20, 20, 20)), box((20, 20, 0), (40, 40, 20))])
    m.merge_vertices()
    assert not m.is_watertight  # the shared edge has four triangles
    s = split_touching(m.vertices, m.faces)
    assert (s.edges, s.added) == (1, 2)
    bodies = trimesh.Trimesh(s.vertices, s.faces, process=False).split(only_watertight=False)
    assert sorted(round(b.volume, 6) for b in bodies) == [8000.0, 8000.0]


def test_an_inner_face_is_still_refused(tmp_path):
    """Two boxes sharing a whole face: welded, the face is inside the solid (three triangles on its
    edges): not a clean touch."""
    p = one_mesh(tmp_path, "inner", box((0, 0, 0), (10, 20, 20)), box((10, 0, 0), (20, 20, 20)))
    with pytest.raises(InputError, match="not a closed"):
        load_model(p)


def test_overlapping_wedges_are_not_paired():
    """Two boxes on one edge, the second turned so that the wedges overlap: refused (None)."""
    a = box((0, 0, 0), (20, 20, 20))
    b = box((0, 0, 0), (20, 20, 20))
    b.apply_transform(trimesh.transformations.rotation_matrix(np.radians(45), [0, 0, 1]))
    m = trimesh.util.concatenate([a, b])
    m.merge_vertices()
    assert split_touching(m.vertices, m.faces) is None


def test_a_step_solid_with_a_seam_slices(tmp_path, capsys):
    """Two OpenCASCADE boxes meeting along an edge, in one STEP file: robohm slice reads and slices it."""
    p = tmp_path / "seam.step"
    gmsh.initialize(["-noenv"])
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("seam")
        gmsh.model.occ.addBox(0, 0, 0, 20, 20, 20)
        gmsh.model.occ.addBox(20, 20, 0, 20, 20, 20)
        gmsh.model.occ.synchronize()
        gmsh.write(str(p))
    finally:
        gmsh.finalize()
    mesh = load_model(p)
    assert abs(mesh.volume - 16000.0) < 1e-6 * 16000.0  # the GLB cascadio writes holds float32
    assert any("touches itself" in r for r in mesh.metadata["robohm_repairs"])
    code, out, err = cli(capsys, "slice", p, "-o", tmp_path / "s")
    assert code == 0, err
    assert "touches itself" in out and (tmp_path / "s" / "toolpath.npz").is_file()
