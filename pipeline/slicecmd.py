"""The `robohm slice` command: a part (or a line of text) to layers, a toolpath and contour points.

A module of its own so that the command loads only what slicing needs: not OpenCV, Open3D, the
cell's verifier or the report (pipeline.commands, with the other commands, loads them all), which
takes about a second and 150 MB at start-up.
"""

from __future__ import annotations

import argparse

from rich.console import Console

from pipeline.cli import command
from pipeline.cmdargs import given_options, toolpath_formats
from pipeline.slicejob import SliceSettings, run_slice


@command("slice")
def _cmd_slice(args: argparse.Namespace, console: Console) -> int:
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
    )
    result = run_slice(args.source, settings, args.output, console=None if args.quiet else console)
    console.print(result.summary())
    return 0
