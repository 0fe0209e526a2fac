"""`robohm post`, `robohm verify` and `robohm screw`: toolpaths to verified programs, programs re-simulated,
the progressive screw's G-code."""

from __future__ import annotations

import argparse

from rich.console import Console

from pipeline.cli.options import default, given_options, status, wrote
from pipeline.postjob import post_toolpath, screw_outputs, verify_files
from pipeline.stages import cell_checks
from postproc.screw import Screw
from postproc.settings import HEAD_PRESSURE_PA, ExtruderSettings, MachiningSettings, NachiSettings, VerifySettings
from robot.cell import load_cell
from robot.exceptions import InputError
from robot.model import load_robot
from slicing.toolpath import load_toolpath


def post(args: argparse.Namespace, console: Console) -> int:
    """A toolpath to NACHI programs (or a motion list) and extruder G-code, verified before they are written."""
    model = load_robot(args.robot)
    path = load_toolpath(args.toolpath)
    settings = NachiSettings(number=args.number, chunk_steps=args.chunk_steps, callp_style=args.callp, job=args.job)
    cell = load_cell(args.cell)
    with status(args, console, f"posting and verifying {len(path)} points"):
        files, report = post_toolpath(
            model, path, args.output, settings, at=args.at, controller=args.controller, cell=cell, tool=args.tool
        )
    console.print(report.summary())
    wrote(console, files)
    return 0


def verify(args: argparse.Namespace, console: Console) -> int:
    """Programs parsed back and re-simulated in the cell: exit 0 PASSED, 4 FAILED, 5 NOT VERIFIED."""
    model = load_robot(args.robot)
    checks = cell_checks(load_cell(args.cell), model)
    settings = VerifySettings(allow_singularities=args.allow_singularities, **checks)
    with status(args, console, f"verifying {len(args.programs)} program file(s)"):
        report = verify_files(model, args.programs, args.toolpath, settings)
    console.print(report.summary())
    return report.exit_code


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
