"""The cell's tools as a job uses them (the tool of each kind of work), and the verifier's checks of a
cell: its tool numbers, TCPs, loads, outputs and tool change, and its collision queries with the
contact rules of the job's working end."""

from __future__ import annotations

import numpy as np

from postproc.motion import ToolUse
from robot.cell import Cell, Tool, check_cell_for_robot
from robot.collision import TOOL_WORK, CellCollisions, ContactRules
from robot.exceptions import InputError
from robot.model import RobotModel
from slicing.toolpath import DEFAULT_TOOLS, MACHINE, TRAVEL, WORK_KINDS, Toolpath


def main_tool(cell: Cell, process: dict) -> Tool:
    """The cell tool of the job's work ([process] tool, or the kind's default)."""
    return cell.tool(process["tool"] or DEFAULT_TOOLS[process["kind"]])


def job_tools(cell: Cell, process: dict, multi_axis: bool) -> dict[int, ToolUse]:
    """The tool of each kind of work in the job: its main kind on [process] tool; a job that
    machines (multi_axis) does so with [process] machine_tool."""

    tools = {WORK_KINDS[process["kind"]]: _tool_use(main_tool(cell, process))}
    if multi_axis:
        tools[MACHINE] = _tool_use(cell.tool(process["machine_tool"]))
    return tools


def _tool_use(t: Tool) -> ToolUse:
    """A cell tool as the emitter takes it."""
    return ToolUse(t.name, t.h, t.tcp, t.output, t.mass_kg, t.com_mm)


def path_tools(cell: Cell, path: Toolpath, tool: str | None = None) -> dict[int, ToolUse]:
    """The tool of each kind of work a path holds: `tool` for its one kind of work (when it has one),
    else each kind's default cell tool (deposit -> extruder, ink -> ink, machine -> spindle)."""
    names = {v: k for k, v in WORK_KINDS.items()}
    kinds = sorted({int(k) for k in np.unique(path.kind) if k != TRAVEL})
    if tool is not None and len(kinds) > 1:
        raise InputError(f"the path holds {', '.join(names[k] for k in kinds)} work: name no single tool for it")
    out = {}
    for k in kinds:
        out[k] = _tool_use(cell.tool(tool if tool is not None else DEFAULT_TOOLS[names[k]]))
    return out


def cell_checks(
    cell: Cell,
    robot: RobotModel,
    parts: list | None = None,
    operations: list | None = None,
    rules: ContactRules | None = None,
) -> dict:
    """VerifySettings fields for a cell (checked against the robot first: robot.cell.check_cell_for_robot):
    its tool numbers, TCPs, loads, enable outputs and kinds of work, its tool change (home pose, confirm
    input or program), and collision queries against the cell and the placed part's pieces (robot
    frame, with their build directions; see robot.collision.CellCollisions) under the contact rules."""
    check_cell_for_robot(cell, robot)
    change = cell.tool_change
    return {
        "tools": tuple(sorted(t.h for t in cell.tools.values())),
        "tool_tcp": cell.tool_tcps(),
        "tool_load": cell.tool_loads(),
        "external_programs": (change.program,) if change.mode == "callp" else (),
        "tool_change_home": tuple(change.home_deg),
        "tool_change_mode": change.mode,
        "tool_change_input": change.confirm_input,
        "tool_change_s": change.seconds,
        "tool_outputs": {t.h: t.output for t in cell.tools.values()},
        "tool_work": {t.h: TOOL_WORK[t.kind] for t in cell.tools.values()},
        "collisions": CellCollisions(cell, robot, parts, operations, rules=rules),
    }


def contact_rules(values: dict) -> ContactRules:
    """What the working end may touch in a job: one bead ([process] layer_height_mm) into the part as built."""
    return ContactRules(bead_mm=float(values["process"]["layer_height_mm"]))
