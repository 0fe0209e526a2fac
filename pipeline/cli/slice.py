"""`robohm slice`: a part (or a line of text) to layers, a toolpath and contour points; it loads only what
slicing needs (not OpenCV, Open3D, the cell's verifier or the report)."""

from __future__ import annotations

import argparse

from rich.console import Console

from pipeline.cli.options import given_options, toolpath_formats
from pipeline.slicejob import SliceSettings, run_slice


def slice_model(args: argparse.Namespace, console: Console) -> int:
    """Layers, contour points and the zigzag toolpath of a model or a text."""
    given = given_options(
        args,
        layer="layer",
        track="track",
        overlap="overlap",
        perimeters="perimeters",
        clearance="clearance",
        speed="speed",
        travel_speed="travel_speed",
        kind="kind",
        height="height",
        depth="depth",
    )
    if args.angles is not None:
        given["angles"] = tuple(args.angles)
    settings = SliceSettings(
        **given,
        direction=tuple(args.direction),
        units=args.units,
        font=args.font,
        preview=args.preview,
        formats=toolpath_formats(args),
        text=args.text,
    )
    result = run_slice(args.source, settings, args.output, console=None if args.quiet else console)
    console.print(result.summary())
    return 0
