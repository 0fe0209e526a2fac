"""`robohm surface`, `robohm compensate` and `robohm locate`: measured surfaces, paths bent onto them,
parts located by stereo markers."""

from __future__ import annotations

import argparse

from rich.console import Console

from pipeline.cli.options import default, said, status, toolpath_formats, wrote
from pipeline.visionjob import compensate_outputs, surface_outputs
from robot.poses import pose_vector
from vision.stereo import StereoCalibration, locate_part, read_marker_layout


def surface(args: argparse.Namespace, console: Console) -> int:
    """A bicubic B-spline surface through a probe grid (or a smoothing fit of a scan), with a plot."""
    with status(args, console, "fitting the surface"):
        files, lines = surface_outputs(args.points, args.output, default(args, "units", "measurement", "units"))
    return said(console, lines, files)


def compensate(args: argparse.Namespace, console: Console) -> int:
    """A robot-frame toolpath bent onto a measured surface (Paper III)."""
    with status(args, console, "compensating the path"):
        files, line = compensate_outputs(
            args.toolpath,
            args.surface,
            args.output,
            args.tilt,
            args.margin,
            toolpath_formats(args),
            default(args, "units", "measurement", "units"),
        )
    console.print(line)
    wrote(console, files)
    return 0


def locate(args: argparse.Namespace, console: Console) -> int:
    """The part's pose from the ArUco markers of a stereo pair."""
    calib = StereoCalibration.from_json(args.calibration)
    with status(args, console, "locating the markers"):
        T, res = locate_part(
            (args.left, args.right),
            calib,
            read_marker_layout(args.layout),
            default(args, "dictionary", "measurement", "marker_dictionary"),
            max_residual_mm=default(args, "max_residual", "measurement", "max_marker_residual_mm"),
        )
    v = pose_vector(T)[0]
    console.print("T_base_part (x, y, z, Rz, Ry, Rx) = (" + ", ".join(f"{x:.3f}" for x in v) + ")  [mm, deg]")
    console.print("marker residuals: " + ", ".join(f"{r:.3f}" for r in res) + f" mm (max {res.max():.3f})")
    return 0
