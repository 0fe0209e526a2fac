"""Parametric test parts and paths of Papers I and II, built through the normal slicing code."""

from __future__ import annotations

from typing import Sequence

import manifold3d as m3
import trimesh

from slicing.crosssection import from_manifold
from slicing.layers import slice_layers
from slicing.raster import zigzag_toolpath
from slicing.toolpath import DEPOSIT, Toolpath


def block(size: Sequence[float]) -> trimesh.Trimesh:
    """A box of size (x, y, z) mm in the part frame (base face centred on the origin, z up)."""
    x, y, z = (float(v) for v in size)
    return from_manifold(m3.Manifold.cube([x, y, z]).translate([-x / 2.0, -y / 2.0, 0.0]))


def block_toolpath(
    size: Sequence[float] = (10.0, 10.0, 1.0),
    layer_height: float = 0.1,
    track_width: float = 2.0,
    overlap: float = 0.3,
    angles_deg: Sequence[float] = (0.0, 90.0),
    clearance: float = 5.0,
    deposit_speed: float = 10.0,
    travel_speed: float = 50.0,
    kind: int = DEPOSIT,
) -> Toolpath:
    """Zigzag path of a block; defaults are Paper I's 10x10x1 mm laser-deposition test."""
    layers = slice_layers(block(size), layer_height)
    return zigzag_toolpath(layers, track_width, overlap, angles_deg, 0, clearance, deposit_speed, travel_speed, kind)


def paper_zigzag(
    size: Sequence[float] = (10.0, 10.0, 1.0), layer_height: float = 0.1, track_width: float = 2.0, overlap: float = 0.3
) -> Toolpath:
    """Paper I §7's test zigzag (defaults: the 10x10x1 mm block, 0.1 mm layers, 2 mm tracks,
    30% overlap, rasters at 0 and 90 deg): links straight to the next track and layer, no lifts."""
    return block_toolpath(size, layer_height, track_width, overlap, clearance=0.0)
