"""Toolpaths of a build plan: each subpart sliced along its own build direction (multi-axis)."""

from __future__ import annotations

from dataclasses import replace

from slicing.layers import slice_layers
from slicing.raster import zigzag_toolpath
from slicing.sequence import BuildPlan
from slicing.toolpath import DEPOSIT, MACHINE, Toolpath


def plan_toolpath(
    plan: BuildPlan,
    layer_height: float,
    track_width: float,
    overlap: float = 0.3,
    angles_deg=(0.0, 90.0),
    clearance: float = 5.0,
    deposit_speed: float = 10.0,
    travel_speed: float = 50.0,
    machine_speed: float = 5.0,
    stock: float = 0.0,
) -> Toolpath:
    """One path for the plan's operations in order (part frame): a deposit op is the subpart's
    zigzag along its direction (tool axis = the direction); a machine op is a finishing raster
    over the subpart's last layer (its far face), `stock` mm below its deposited top."""
    parts = []
    layer_base = 0
    first_layers = []
    for op, i in plan.order:
        first_layers.append(layer_base)
        sub = plan.subparts[i]
        layers = slice_layers(sub.mesh, layer_height, direction=sub.direction)
        if op == "deposit":
            tp = zigzag_toolpath(
                layers, track_width, overlap, angles_deg, 0, clearance, deposit_speed, travel_speed, DEPOSIT
            )
        else:
            last = [layer for layer in layers if not layer.polygon.is_empty][-1:]
            tp = zigzag_toolpath(
                last, track_width, overlap, (angles_deg[0] + 90.0,), 0, clearance, machine_speed, travel_speed, MACHINE
            )
            tp = replace(tp, points=tp.points - stock * sub.direction, meta={})
        parts.append(replace(tp, layer=tp.layer + layer_base, meta={"operation": [op, i]}))
        layer_base += int(tp.layer.max()) + 1
    path = Toolpath.concatenate(parts)
    meta = dict(parts[0].meta)
    meta.update(
        {
            "operations": [list(o) for o in plan.order],
            "operation_first_layer": first_layers,
            "track_width_mm": track_width,
            "layer_height_mm": layer_height,
            "multi_axis": True,
        }
    )
    return replace(path, meta=meta)
