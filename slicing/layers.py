"""Planar layers of a solid, in any slicing direction, all cut in one pass (slicing.sections).

Each layer has a 2D frame (origin, u, v, normal): a 2D point (x, y) is the 3D point
origin + x*u + y*v. The polygon is the solid's cross-section at the layer's mid-height;
``top`` is the height (along the normal, from the origin plane) where the tool deposits it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator

import manifold3d as m3
import numpy as np
import trimesh
from shapely.geometry import MultiPolygon

from robot.exceptions import InputError
from slicing.crosssection import to_manifold, to_shapely
from slicing.limits import MAX_LAYERS
from slicing.sections import Sections


@dataclass(frozen=True)
class Layer:
    """One planar layer: index, mid-plane height z and deposit height top (mm along normal)."""

    index: int
    z: float
    top: float
    polygon: MultiPolygon
    origin: np.ndarray  # (3,) the 2D frame's origin (on the plane through the part's lowest point)
    u: np.ndarray  # (3,) 2D x axis
    v: np.ndarray  # (3,) 2D y axis
    normal: np.ndarray  # (3,) slicing direction

    def to_3d(self, xy: np.ndarray, height: float | None = None) -> np.ndarray:
        """3D points (N,3) of 2D layer points (N,2) at `height` along the normal (default: top)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        h = self.top if height is None else height
        return self.origin + xy[:, :1] * self.u + xy[:, 1:2] * self.v + h * self.normal

    @property
    def area(self) -> float:
        """Cross-section area, mm^2."""
        return float(self.polygon.area)


def layer_frame(direction) -> np.ndarray:
    """Rotation (3,3) whose rows are u, v, n for slicing direction n (deterministic u)."""
    n = np.asarray(direction, dtype=float).reshape(3)
    norm = np.linalg.norm(n)
    if not np.isfinite(norm) or norm < 1e-12:
        raise InputError(f"slicing direction must be a non-zero vector, got {list(direction)}")
    n = n / norm
    ref = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = ref - np.dot(ref, n) * n
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return np.vstack([u, v, n])


def slice_layers(
    mesh: trimesh.Trimesh | m3.Manifold,
    layer_height: float,
    direction=(0.0, 0.0, 1.0),
    first_layer: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    max_layers: int = MAX_LAYERS,
) -> list[Layer]:
    """Slice a closed solid into planar layers of `layer_height` mm along `direction` (iter_layers, as a list)."""
    return list(iter_layers(mesh, layer_height, direction, first_layer, progress, max_layers))


def iter_layers(
    mesh: trimesh.Trimesh | m3.Manifold,
    layer_height: float,
    direction=(0.0, 0.0, 1.0),
    first_layer: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    max_layers: int = MAX_LAYERS,
) -> Iterator[Layer]:
    """Planar layers of a closed solid, `layer_height` mm apart along `direction`, lowest first.

    The first cut is `first_layer` mm above the lowest point (default: half a layer, i.e.
    mid-layer cuts); layer k deposits up to top = first_layer + (k + 1/2) * layer_height.
    Empty cross-sections (e.g. above a gap) are kept as empty layers so indices stay heights.
    More than max_layers layers is refused before any is cut. All layers are cut in one
    vectorised pass over the triangles (slicing.sections), a run of layers at a time; a layer
    whose rings cross (a self-intersecting mesh) is cut again by manifold3d, whose section is
    the union of the overlapping regions.
    """
    if not (np.isfinite(layer_height) and layer_height > 0):
        raise InputError(f"layer height must be a positive number of mm, got {layer_height!r}")
    first = 0.5 * layer_height if first_layer is None else float(first_layer)
    if not (np.isfinite(first) and 0 < first):
        raise InputError(f"first layer height must be a positive number of mm, got {first_layer!r}")
    man = mesh if isinstance(mesh, m3.Manifold) else to_manifold(mesh)
    if man.is_empty():
        raise InputError("slice_layers: the solid is empty")
    F = layer_frame(direction)
    m = man.to_mesh64()
    local = np.asarray(m.vert_properties)[:, :3] @ F.T  # world -> (u, v, n) coordinates
    zmin, zmax = float(local[:, 2].min()), float(local[:, 2].max())
    count = int(np.ceil((zmax - zmin - first) / layer_height - 1e-9))  # cuts strictly below the top
    if zmin + first >= zmax:
        raise InputError(
            f"the part is only {zmax - zmin:.4g} mm thick along the slicing direction, "
            f"thinner than the first cut at {first:g} mm"
        )
    if count > max_layers:
        raise InputError(
            f"the part is {zmax - zmin:.4g} mm along the slicing direction: {count:,} layers of "
            f"{layer_height:g} mm (limit {max_layers:,}); check the layer height and the model's units"
        )
    heights = zmin + first + layer_height * np.arange(count)
    origin = zmin * F[2]  # so that layer heights count from the part's lowest point
    sections = Sections(local, np.asarray(m.tri_verts), heights)
    reference = None
    for k0, polys, valid in sections.iter_polygons():
        for k in range(k0, k0 + len(polys)):
            poly, z = polys[k - k0], float(heights[k])
            if not valid[k - k0]:
                if reference is None:
                    reference = man.transform(np.hstack([F, np.zeros((3, 1))]).tolist())
                poly = to_shapely(reference.slice(z))
            yield Layer(k, z - zmin, z - zmin + 0.5 * layer_height, poly, origin, F[0], F[1], F[2])
        if progress is not None:
            progress(k0 + len(polys), count)
