"""A job's input files, each read once, here: the stages get values, never paths (DESIGN: stages do no I/O).

The font of a text job is the exception: slicing.text opens it by name and reads its glyphs
lazily (a CJK font is tens of MB; parsing all of it up front would cost seconds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from robot.cell import Cell, load_cell
from slicing.parts import load_model
from slicing.toolpath import DEFAULT_TOOLS
from vision.stereo import StereoCalibration, read_gray_image, read_marker_layout
from vision.surface import GraphSurface
from vision.surface_files import load_surface


@dataclass(frozen=True)
class StereoInputs:
    """A stereo pair (grey images), its calibration and the markers' part-frame positions (id -> (3,) mm)."""

    left: np.ndarray
    right: np.ndarray
    calibration: StereoCalibration
    layout: dict[int, np.ndarray]


def read_cell(values: dict) -> Cell:
    """The job's [cell] (a built-in name or a cell file), with every tool the job names checked."""
    cell = load_cell(values["cell"]["file"])
    process = values["process"]
    cell.tool(process["tool"] or DEFAULT_TOOLS[process["kind"]])
    if values["model"]["multi_axis"]:
        cell.tool(process["machine_tool"])
    return cell


def read_part(model: dict) -> trimesh.Trimesh | None:
    """The [model] file as loaded (mm), or None for a block or text job."""
    return load_model(model["file"], units=model["units"]) if model["file"] is not None else None


def read_stereo(measurement: dict) -> StereoInputs | None:
    """The [measurement] stereo pair, calibration and marker layout, or None when the job has none."""
    m = measurement
    if m["stereo_left"] is None:
        return None
    return StereoInputs(
        read_gray_image(m["stereo_left"]),
        read_gray_image(m["stereo_right"]),
        StereoCalibration.from_json(m["stereo_calibration"]),
        read_marker_layout(m["marker_layout"]),
    )


def read_surface(measurement: dict) -> GraphSurface | None:
    """The [measurement] surface: the probe grid's or the scan's, checked as the job says; None without one."""
    m = measurement
    if m["probe_csv"] is not None:
        return load_surface(
            m["probe_csv"], "probe", m["max_probe_deviation_mm"], m["probe_outliers"] == "warn", units=m["units"]
        )
    if m["scan"] is not None:
        return load_surface(
            m["scan"], "scan", max_scan_outlier_fraction=m["max_scan_outlier_fraction"], units=m["units"]
        )
    return None
