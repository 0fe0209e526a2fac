"""Bend a planned path onto a measured surface (Paper III §2.2.2).

Each point keeps its height above the path's reference plane (the lowest work point's z, or
one given), measured from the surface instead: z' = surface(x, y) + (z - z_ref). For a graph
surface z(x, y) is evaluated directly; for a parametric surface (u, v) comes from Newton-
Raphson on x(u, v) = x0, y(u, v) = y0 (eq 7) and z0' = z(u, v). The offset cv = z0' - z0
is summarised (min, max, mean) in the returned path's meta["compensation"]; per point it is
compensation_offsets(before, after).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from robot.exceptions import InputError
from slicing.toolpath import TRAVEL, Toolpath


def compensate(
    toolpath: Toolpath, surface, tilt: bool = False, margin_mm: float = 0.0, reference_z: float | None = None
) -> Toolpath:
    """The path with every point lifted or lowered onto `surface` (same frame as the surface: "base").

    tilt=True also turns the tool axis to the surface normal. Points outside the measured
    domain (beyond margin_mm) raise OutsideSurfaceError; nothing is extrapolated silently.
    """
    if toolpath.frame != "base":
        raise InputError("compensate: the path must be in the robot's frame (the frame the surface was measured in)")
    work = toolpath.kind != TRAVEL
    p = toolpath.points
    z_ref = float(p[work, 2].min() if work.any() else p[:, 2].min()) if reference_z is None else float(reference_z)
    z_surf = surface.height(p[:, 0], p[:, 1], margin=margin_mm)
    new = p.copy()
    new[:, 2] = z_surf + (p[:, 2] - z_ref)
    axis = toolpath.axis
    if tilt:
        axis = surface.normal(p[:, 0], p[:, 1], margin=margin_mm)
    cv = new[:, 2] - p[:, 2]
    meta = dict(toolpath.meta)
    meta["compensation"] = {
        "reference_z_mm": z_ref,
        "min_mm": float(cv.min()),
        "max_mm": float(cv.max()),
        "mean_mm": float(cv.mean()),
        "tilted": bool(tilt),
    }
    return replace(toolpath, points=new, axis=axis, frame="base", meta=meta)


def compensation_offsets(before: Toolpath, after: Toolpath) -> np.ndarray:
    """cv (N,) mm: how far each point moved along z."""
    return after.points[:, 2] - before.points[:, 2]
