"""`robohm post`: a toolpath placed, written as NACHI programs or a motion list with extruder G-code, and
verified as written."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.celltools import cell_checks, path_tools
from pipeline.outputs import atomic_dir
from pipeline.verifyjob import verify_shipped
from postproc.gcode import extruder_gcode
from postproc.motion_csv import motion_csv_texts, read_motion_csv
from postproc.nachi import program_texts, raise_unless_passed
from postproc.post import write_texts
from postproc.screw import Screw
from postproc.settings import ExtruderSettings, NachiSettings, VerifySettings
from postproc.verify import VerifyReport
from robot.cell import Cell
from robot.exceptions import InputError
from robot.model import RobotModel
from robot.poses import pose_matrix
from robot.trajectory import MotionLimits
from slicing.toolpath import DEPOSIT, Toolpath

#: Controller formats `robohm post` writes.
CONTROLLERS = ("nachi", "csv")


def post_toolpath(
    model: RobotModel,
    path: Toolpath,
    out_dir: str | Path,
    settings: NachiSettings,
    at: list[float] | None = None,
    extruder: ExtruderSettings | None = None,
    screw: Screw | None = None,
    controller: str = "nachi",
    cell: Cell | None = None,
    tool: str | None = None,
) -> tuple[list[Path], VerifyReport]:
    """Place (if `at` is given), write and verify the robot program (NACHI, or a motion list with
    controller "csv"); extruder G-code for deposits. With a cell: each kind of work on its cell tool
    (`tool` names the one for a path of one kind), tool changes, collisions with the cell."""
    if controller not in CONTROLLERS:
        raise InputError(f"controller: expected one of {', '.join(CONTROLLERS)}, got {controller!r}")
    if path.frame == "part":
        if at is None:
            raise InputError(
                "the toolpath is in the part frame: give --at X Y Z RZ RY RX (mm, deg) to place it in the robot's frame"
            )
        path = path.transformed(pose_matrix(np.asarray(at, dtype=float))[0], frame="base")
    elif at is not None:
        raise InputError("the toolpath is already in the robot's frame: drop --at")
    out_dir = Path(out_dir)
    path, short = path.without_short_work()
    tools = path_tools(cell, path, tool) if cell is not None else None
    change = cell.tool_change if cell is not None else None
    vs = VerifySettings(**cell_checks(cell, model)) if cell is not None else VerifySettings(tools=(settings.tool,))
    with atomic_dir(out_dir) as tmp:
        if controller == "nachi":
            texts, _, _ = program_texts(model, path, settings, verify_settings=vs, tools=tools, change=change)
        else:
            texts, report, _ = motion_csv_texts(
                model,
                path,
                verify_settings=vs,
                tool=settings.tool,
                joint_speed_pct=settings.joint_speed_pct,
                name=settings.job or "toolpath",
                tools=tools,
                change=change,
            )
            raise_unless_passed(report, "the motion list")
        files = write_texts(texts, tmp)
        # what ships is what was verified: the files as written, read back from disk
        shipped = files if controller == "nachi" else [read_motion_csv(f) for f in files]
        report = verify_shipped(shipped, model, path, vs, "the written programs")
        report.warnings += short
        names = [f.name for f in files]
        extruding = tools is None or DEPOSIT not in tools or cell.tool(tools[DEPOSIT].name).kind == "extruder"
        if (path.kind == DEPOSIT).any() and extruding:  # a laser or ink tool deposits without the screw
            w = float(path.meta.get("track_width_mm", 0.0))
            h = float(path.meta.get("layer_height_mm", 0.0))
            if not (w > 0 and h > 0):
                raise InputError(
                    "the toolpath does not say its track width and layer height (meta "
                    "track_width_mm / layer_height_mm): cannot size the extruder's flow"
                )
            (tmp / "extruder.gcode").write_text(
                extruder_gcode(
                    path,
                    w,
                    h,
                    screw or Screw(),
                    extruder or ExtruderSettings(),
                    job=settings.job,
                    limits=MotionLimits.of(model),  # the screw's steps timed to this robot's motion
                ),
                encoding="ascii",
            )
            names.append("extruder.gcode")
        (tmp / "verification.txt").write_text(report.summary() + "\n", encoding="utf-8")
        names.append("verification.txt")
    return [out_dir / n for n in names], report
