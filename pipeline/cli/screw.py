"""`robohm screw`: the progressive screw's machining G-code, an example extruder program, the flow curve."""

from __future__ import annotations

import argparse

from rich.console import Console

from pipeline.cli.options import default, given_options, wrote
from pipeline.screwjob import screw_outputs
from postproc.screw import Screw
from postproc.settings import HEAD_PRESSURE_PA, ExtruderSettings, MachiningSettings
from robot.exceptions import InputError


def screw(args: argparse.Namespace, console: Console) -> int:
    """G-code to machine the progressive screw, an example extruder program and the flow curve."""
    out = args.output or args.gcode_dir
    if out is None:
        raise InputError("screw: the output folder is missing: give -o OUT")
    screw = Screw.scaled(default(args, "diameter", "extruder", "screw_diameter_mm"))
    machining = MachiningSettings(
        mode=args.mode, **given_options(args, tool_diameter="tool_diameter", depth_per_pass="depth_per_pass")
    )
    files = screw_outputs(out, screw, machining, ExtruderSettings())
    console.print(
        f"screw D {screw.diameter:.2f} mm, L {screw.length:.1f} mm, {float(screw.turns_at(screw.length)):.2f} "
        f"flight turns; {float(screw.flow(60.0)) / 1000:.2f} cm3/s at 60 rpm against {HEAD_PRESSURE_PA / 1e6:g} MPa"
    )
    wrote(console, files)
    return 0
