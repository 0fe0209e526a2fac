"""The bead's cross-section and what it leaves between tracks: the spacing of neighbouring tracks,
the void density of stacked beads (Paper V eqs 2-3), a bead's area and the overlap at which the beads
just fill the layer. Lengths in mm."""

from __future__ import annotations

import numpy as np

from robot.exceptions import InputError

#: The bead cross-sections robohm models: a full ellipse ("round") or a flattened one ("flat").
BEAD_SHAPES = ("round", "flat")


def track_spacing(track_width: float, overlap: float) -> float:
    """Distance between neighbouring raster lines, mm: track_width * (1 - overlap) (Paper I §7)."""
    return track_width * (1.0 - overlap)


def void_density(a: float, b: float, gap: float = 0.0, flatten: float = 0.0) -> float:
    """Area void density of stacked elliptical tracks, Paper V eq 3 (eq 2 for gap = 0).

    rho = 1 - pi*a*b / ((2a + gap) * (2b - flatten)); a, b the track's semi-axes (mm, width
    and height halves), gap the space between tracks (negative for overlap), flatten the
    flattening delta of the top and bottom (mm).
    """
    cell = (2 * a + gap) * (2 * b - flatten)
    if not cell > 0:
        raise InputError("void density: (2a + gap) and (2b - flatten) must be positive")
    return 1.0 - np.pi * a * b / cell


def spacing_for_void_density(a: float, b: float, target: float, flatten: float = 0.0) -> float:
    """Track spacing 2a + gap (mm) that gives void density `target` (Paper V eq 3 solved for the gap)."""
    if not (0 <= target < 1):
        raise InputError(f"target void density must be in [0, 1), got {target!r}")
    if not (2 * b - flatten) > 0:
        raise InputError("void density: 2b - flatten must be positive")
    return np.pi * a * b / ((1.0 - target) * (2 * b - flatten))


def bead_area(track_width: float, layer_height: float, shape: str = "round") -> float:
    """Cross-section of one bead, mm^2: "round" an ellipse w x h (Paper V §3's stacked
    elliptical tracks), "flat" a rectangle with round sides (a stadium: (w - h) h + pi h^2 / 4)."""
    w, h = float(track_width), float(layer_height)
    if shape == "round":
        return np.pi * w * h / 4.0
    if shape == "flat":
        return (w - h) * h + np.pi * h * h / 4.0 if w >= h else np.pi * w * h / 4.0
    raise InputError(f"bead shape {shape!r}: expected one of {', '.join(BEAD_SHAPES)}")


def bead_voids(track_width: float, layer_height: float, spacing: float, shape: str = "round") -> float:
    """Predicted void fraction of the deposit (0..1): one track-spacing x layer-height cell less the
    bead's own cross-section (Paper V eqs 2-3 for the round bead, flattening 0); 0 where the
    overlapping beads fill the cell (the extra material is squeezed into the neighbours)."""
    if not (spacing > 0 and layer_height > 0):
        raise InputError("void fraction: spacing and layer height must be positive (mm)")
    if shape == "round":
        a, b = track_width / 2.0, layer_height / 2.0
        return max(0.0, float(void_density(a, b, gap=spacing - track_width)))
    return max(0.0, 1.0 - bead_area(track_width, layer_height, shape) / (spacing * layer_height))


def zero_void_overlap(track_width: float, layer_height: float, shape: str = "round") -> float:
    """The overlap at which the beads just fill the layer (bead_voids = 0): spacing = area / height,
    overlap = 1 - spacing / width (round bead: 1 - pi/4 = 0.215, whatever the size)."""
    spacing = bead_area(track_width, layer_height, shape) / layer_height
    return float(min(max(1.0 - spacing / track_width, 0.0), 0.9))
