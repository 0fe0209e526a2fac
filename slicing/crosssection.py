"""Conversions between manifold3d CrossSections, shapely geometry and trimesh meshes."""

from __future__ import annotations

import manifold3d as m3
import numpy as np
import shapely
import trimesh
from shapely.geometry import MultiPolygon, Polygon

from robot.exceptions import InputError


def to_shapely(cs: m3.CrossSection) -> MultiPolygon:
    """A CrossSection as a shapely MultiPolygon with holes (same 2D coordinates)."""
    polys = []
    for comp in cs.decompose():
        rings = [np.asarray(r, dtype=float) for r in comp.to_polygons()]
        rings = [r for r in rings if len(r) >= 3]
        if not rings:
            continue
        # the outer ring: the largest counter-clockwise one (holes run clockwise)
        lr = [shapely.LinearRing(r) for r in rings]
        areas = shapely.area(shapely.polygons(lr)) * np.where(shapely.is_ccw(lr), 1.0, -1.0)
        outer = int(np.argmax(areas))
        holes = [r for i, r in enumerate(rings) if i != outer]
        polys.append(Polygon(rings[outer], holes))
    return MultiPolygon(polys)


def from_shapely(geom: Polygon | MultiPolygon) -> m3.CrossSection:
    """A shapely (Multi)Polygon as a CrossSection (outer rings CCW, holes CW)."""
    contours = []
    geom = shapely.normalize(shapely.make_valid(geom)) if not geom.is_valid else geom
    for poly in getattr(geom, "geoms", [geom]):
        if not isinstance(poly, Polygon) or poly.is_empty:
            continue
        poly = shapely.geometry.polygon.orient(poly, sign=1.0)
        contours.append(np.asarray(poly.exterior.coords)[:-1])
        contours.extend(np.asarray(r.coords)[:-1] for r in poly.interiors)
    return m3.CrossSection(contours, m3.FillRule.Positive)


def to_manifold(mesh: trimesh.Trimesh, what: str = "mesh") -> m3.Manifold:
    """A trimesh mesh as a manifold3d Manifold (float64 vertices); InputError if not a closed 2-manifold."""
    man = m3.Manifold(
        m3.Mesh64(
            vert_properties=np.array(mesh.vertices, dtype=np.float64, order="C"),
            tri_verts=np.array(mesh.faces, dtype=np.uint64, order="C"),
        )
    )
    status = man.status()
    if status != m3.Error.NoError:
        raise InputError(f"{what}: not a closed, oriented 2-manifold ({status.name})")
    return man


def from_manifold(man: m3.Manifold) -> trimesh.Trimesh:
    """A Manifold as a trimesh mesh (mm), vertices merged as manifold3d keeps them."""
    mesh = man.to_mesh64()
    return trimesh.Trimesh(
        vertices=np.asarray(mesh.vert_properties)[:, :3], faces=np.asarray(mesh.tri_verts), process=False
    )
