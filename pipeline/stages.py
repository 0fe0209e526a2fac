"""The pipeline's stages as plain functions of their inputs (no file I/O; see DESIGN.md).

model -> layers -> toolpath (part frame) -> placement -> robot frame (+ surface compensation)
-> post (programs + G-code). pipeline.inputs reads the job's files; these take the values.
"""

from __future__ import annotations

import warnings

import numpy as np
import trimesh

from pipeline.inputs import StereoInputs
from pipeline.settings import build, verify_settings
from postproc.gcode import (
    ExtruderSettings,
    MachiningSettings,
    cnc_gcode,
    extruder_gcode,
    screw_machining_gcode,
)
from postproc.motion import CellSignals, MotionSettings, ToolUse
from postproc.nachi import NachiSettings, program_texts
from postproc.screw import Screw
from postproc.verify import VerifySettings
from robot.cell import Cell, Tool
from robot.collision import CellCollisions
from robot.exceptions import InputError, PlanningError
from robot.model import RobotModel
from robot.placement import Placement, best_placement
from robot.poses import pose_matrix
from slicing.layers import Layer, slice_layers
from slicing.multiaxis import plan_toolpath
from slicing.parametric import block
from slicing.parts import centre_on_base
from slicing.raster import zigzag_toolpath
from slicing.sequence import build_plan
from slicing.text import text_model
from slicing.toolpath import DEFAULT_TOOLS, DEPOSIT, MACHINE, TRAVEL, WORK_KINDS, Toolpath
from vision.compensate import compensate
from vision.stereo import locate_part
from vision.surface import GraphSurface


def model_stage(model: dict, part: trimesh.Trimesh | None) -> trimesh.Trimesh:
    """The part mesh in the part frame (base face centred on the origin), mm: the block, the text,
    or `part` (the [model] file as pipeline.inputs.read_part loaded it)."""
    if model["block_mm"] is not None:
        return block(model["block_mm"])
    if model["text"] is not None:
        return text_model(
            model["text"],
            font=model["font"],
            height_mm=model["height_mm"],
            depth_mm=model["depth_mm"],
            line_gap=model["line_gap"],
        )
    if part is None:
        raise InputError("[model]: give file, text or block_mm")
    out = centre_on_base(part)
    out.metadata["robohm_repairs"] = part.metadata.get("robohm_repairs", [])
    return out


def layers_stage(mesh: trimesh.Trimesh, process: dict, limits: dict, progress=None) -> list[Layer]:
    """Planar layers along +z of the part frame (at most limits["max_layers"])."""
    return slice_layers(mesh, process["layer_height_mm"], progress=progress, max_layers=limits["max_layers"])


def plan_stage(mesh: trimesh.Trimesh):
    """The multi-axis build plan (slicing.sequence) and the mesh in the plan's part frame."""
    plan = build_plan(mesh)
    framed = mesh.copy()
    framed.apply_transform(plan.T_part_mesh)
    return plan, framed


def multiaxis_toolpath_stage(plan, process: dict) -> Toolpath:
    """Deposit and machine operations of a plan, each subpart along its own direction (part frame)."""
    return plan_toolpath(
        plan,
        process["layer_height_mm"],
        process["track_width_mm"],
        process["overlap"],
        process["angles_deg"],
        process["clearance_mm"],
        process["speed_mm_s"],
        process["travel_speed_mm_s"],
    )


def toolpath_stage(layers: list[Layer], process: dict, limits: dict, progress=None) -> Toolpath:
    """The zigzag work path in the part frame (at most limits["max_path_points"] points)."""
    return zigzag_toolpath(
        layers,
        process["track_width_mm"],
        process["overlap"],
        process["angles_deg"],
        process["perimeters"],
        process["clearance_mm"],
        process["speed_mm_s"],
        process["travel_speed_mm_s"],
        WORK_KINDS[process["kind"]],
        progress=progress,
        max_points=limits["max_path_points"],
    )


def placement_stage(
    path: Toolpath,
    robot: RobotModel,
    placement: dict,
    measurement: dict,
    limits: dict,
    stereo: StereoInputs | None = None,
    cell: Cell | None = None,
    load_n: float = 2224.0,
) -> Placement:
    """The part's placement: where the stereo markers say it is, else the job's fixed transform,
    else the best of a search (robot.placement). On a cell's table ([placement] on = "table") the
    search runs over x, y and the rotation with the base on the build plate, and a located or fixed
    part must rest on the plate (or on the measured surface) within the cell's tolerance.
    load_n: the downward load (N) for the deflection term when [placement] load_n does not say."""
    on_table = cell is not None and placement["on"] == "table"
    if stereo is not None:
        found = _located(stereo, measurement)
    elif placement["transform"] is not None:
        T = pose_matrix(np.asarray(placement["transform"], dtype=float))[0]
        how = "fixed transform [x, y, z, Rz, Ry, Rx] = " + ", ".join(f"{v:g}" for v in placement["transform"])
        found = Placement(T, {}, [], {}, how)
    else:
        found = _searched(path, robot, placement, limits, cell if on_table else None, load_n)
    if on_table:
        _check_on_table(found, path, cell, measurement)
    elif cell is not None:
        found = Placement(
            found.T_base_part,
            found.scores,
            found.table,
            found.maps,
            found.how + ' (placed freely: [placement] on = "free", not on the build plate)',
        )
    return found


def _searched(
    path: Toolpath, robot: RobotModel, placement: dict, limits: dict, cell: Cell | None, load_n: float
) -> Placement:
    """The best placement of a search over the job's region (on a cell's table: its x, y inside the
    plate, z on the plate)."""
    r = list(placement["region"])
    if cell is not None:
        x0, x1, y0, y1 = cell.table_xy
        r[0], r[1], r[2], r[3] = max(r[0], x0), min(r[1], x1), max(r[2], y0), min(r[3], y1)
        if r[0] > r[1] or r[2] > r[3]:
            raise PlanningError(
                f"[placement] region x {placement['region'][0]:g}..{placement['region'][1]:g}, y "
                f"{placement['region'][2]:g}..{placement['region'][3]:g} mm does not overlap the build plate "
                f"(x {x0:g}..{x1:g}, y {y0:g}..{y1:g} mm)"
            )
        r[4] = r[5] = cell.table_top_z
    weights = {
        "accuracy": placement["weight_accuracy"],
        "stiffness": placement["weight_stiffness"],
        "margin": placement["weight_margin"],
        "singularity": placement["weight_singularity"],
    }
    load = placement["load_n"] if placement["load_n"] is not None else load_n
    return best_placement(
        robot,
        path.points,
        path.axis,
        region=((r[0], r[1]), (r[2], r[3]), (r[4], r[5])),
        step_mm=placement["step_mm"],
        angles_deg=placement["angles_deg"],
        weights=weights,
        load=np.array([0.0, 0.0, -load, 0.0, 0.0, 0.0]),
        x_ref=tuple(placement["x_ref"]),
        max_evaluations=limits["max_placement_evaluations"],
    )


def _check_on_table(found: Placement, path: Toolpath, cell: Cell, measurement: dict) -> None:
    """PlanningError unless the part's base rests on the plate (a job with a measured surface: the
    path is bent onto it later) and the work on the plate (within two layers of it) lies over the plate."""
    T = found.T_base_part
    base_z = float(T[2, 3])
    has_surface = measurement["probe_csv"] is not None or measurement["scan"] is not None
    if not has_surface and abs(base_z - cell.table_top_z) > cell.plate_tolerance_mm:
        raise PlanningError(
            f"the part's base is at z = {base_z:.1f} mm ({found.how}), but the build plate of {cell.name} is at "
            f"z = {cell.table_top_z:g} mm (tolerance {cell.plate_tolerance_mm:g} mm): place it on the plate, or set "
            '[placement] on = "free" for a part held above it'
        )
    pts = path.points @ T[:3, :3].T + T[:3, 3]
    layer = float(path.meta.get("layer_height_mm", 1.0) or 1.0)
    low = (path.kind != TRAVEL) & (pts[:, 2] - base_z <= max(2.0 * layer, cell.plate_tolerance_mm))
    x0, x1, y0, y1 = cell.table_xy
    e = cell.plate_tolerance_mm
    out = low & ((pts[:, 0] < x0 - e) | (pts[:, 0] > x1 + e) | (pts[:, 1] < y0 - e) | (pts[:, 1] > y1 + e))
    if out.any():
        i = int(np.flatnonzero(out)[0])
        raise PlanningError(
            f"path point {i} at ({pts[i, 0]:.1f}, {pts[i, 1]:.1f}) mm lies off the build plate of {cell.name} "
            f"(x {x0:g}..{x1:g}, y {y0:g}..{y1:g} mm)"
        )


def _located(stereo: StereoInputs, measurement: dict) -> Placement:
    """The placement the stereo markers give, with their residuals (and any warnings, for the report)."""
    with warnings.catch_warnings(record=True) as caught:  # into the report, not onto the console
        warnings.simplefilter("always")
        T, res = locate_part(
            (stereo.left, stereo.right),
            stereo.calibration,
            stereo.layout,
            measurement["marker_dictionary"],
            max_residual_mm=measurement["max_marker_residual_mm"],
        )
    how = (
        f"located by {len(res)} stereo markers: residuals {', '.join(f'{r:.3f}' for r in res)} mm (max {res.max():.3f})"
    )
    return Placement(
        T, {"marker_residuals_mm": res.tolist(), "warnings": [str(w.message) for w in caught]}, [], {}, how
    )


def placement_to_dict(p: Placement) -> dict:
    """A Placement as JSON-ready data (for the cache and placement.json)."""
    maps = {k: np.asarray(v).tolist() for k, v in p.maps.items()}
    return {
        "T_base_part": np.asarray(p.T_base_part).tolist(),
        "scores": p.scores,
        "table": p.table,
        "maps": maps,
        "how": p.how,
    }


def placement_from_dict(d: dict) -> Placement:
    maps = {k: np.asarray(v, dtype=bool if k == "feasible" else float) for k, v in d["maps"].items()}
    return Placement(np.asarray(d["T_base_part"], dtype=float), d["scores"], d["table"], maps, d["how"])


def robot_frame_stage(path: Toolpath, placement: Placement) -> Toolpath:
    """The part-frame path moved into the robot frame by the placement."""
    return path.transformed(placement.T_base_part, frame="base")


def compensate_stage(path: Toolpath, surface: GraphSurface | None, measurement: dict) -> Toolpath:
    """The robot-frame path bent onto the measured surface (Paper III), or as it is without one."""
    if surface is None:
        return path
    return compensate(path, surface, tilt=measurement["tilt_to_normal"], margin_mm=measurement["surface_margin_mm"])


def post_stage(
    path: Toolpath,
    robot: RobotModel,
    values: dict,
    job_name: str,
    verify: VerifySettings | None = None,
    cell: Cell | None = None,
):
    """NACHI programs (verified), the synced extruder G-code and, if asked, the screw's machining G-code.

    values: the job's sections (pipeline.settings builds the postproc settings from them); cell:
    the tools (H=, TCP, enable output) and the tool change. Returns ({file: text}, VerifyReport, JointPath).
    """
    post, process = values["post"], values["process"]
    tools = job_tools(cell, process, values["model"]["multi_axis"]) if cell is not None else None
    texts, report, jp = program_texts(
        robot,
        path,
        build(NachiSettings, values, job=job_name),
        build(MotionSettings, values),
        build(CellSignals, values),
        verify_settings=verify,
        tools=tools,
        change=cell.tool_change if cell is not None else None,
    )
    files = dict(texts)
    screw = Screw.scaled(post["screw_diameter_mm"])
    deposit_tool = cell.tool(tools[DEPOSIT].name).kind if tools is not None and DEPOSIT in tools else "extruder"
    if deposit_tool == "extruder" and (path.kind == DEPOSIT).any():
        files["extruder.gcode"] = extruder_gcode(
            path,
            process["track_width_mm"],
            process["layer_height_mm"],
            screw,
            build(ExtruderSettings, values),
            job=job_name,
        )
    if post["screw_machining"]:
        files["screw_machining.gcode"] = screw_machining_gcode(screw, build(MachiningSettings, values))
    if (path.kind == MACHINE).any():
        # the hybrid cell's CNC side: the same machining path as plain G-code in the robot frame
        h = tools[MACHINE].h if tools is not None else 1
        files["machining.gcode"] = cnc_gcode(path, spindle_rpm=post["cnc_spindle_rpm"], tool=h)
    return files, report, jp


def main_tool(cell: Cell, process: dict) -> Tool:
    """The cell tool of the job's work ([process] tool, or the kind's default)."""
    return cell.tool(process["tool"] or DEFAULT_TOOLS[process["kind"]])


def job_tools(cell: Cell, process: dict, multi_axis: bool) -> dict[int, ToolUse]:
    """The tool of each kind of work in the job: its main kind on [process] tool; a multi-axis
    job machines with [process] machine_tool."""

    tools = {WORK_KINDS[process["kind"]]: _tool_use(main_tool(cell, process))}
    if multi_axis:
        tools[MACHINE] = _tool_use(cell.tool(process["machine_tool"]))
    return tools


def _tool_use(t: Tool) -> ToolUse:
    """A cell tool as the emitter takes it."""
    return ToolUse(t.name, t.h, t.tcp, t.output)


def part_pieces(mesh: trimesh.Trimesh, plan, placement: Placement, kind: str) -> tuple[list, list]:
    """The placed part as the verifier's collision pieces: (mesh, build direction) in the robot frame
    and the operations that make them (none for ink: nothing is built)."""
    if kind == "ink":
        return [], []
    T = placement.T_base_part
    if plan is None:
        whole = mesh.copy()
        whole.apply_transform(T)
        return [(whole, T[:3, 2].copy())], [(kind, 0)]
    pieces = []
    for sub in plan.subparts:
        m = sub.mesh.copy()
        m.apply_transform(T)
        pieces.append((m, T[:3, :3] @ np.asarray(sub.direction, dtype=float)))
    return pieces, [(op, i) for op, i in plan.order]


def cell_checks(cell: Cell, robot: RobotModel, parts: list | None = None, operations: list | None = None) -> dict:
    """VerifySettings fields for a cell: its tool numbers and TCPs, its tool-change program and home
    pose, and collision queries against the cell and the placed part's pieces (robot frame, with
    their build directions; see robot.collision.CellCollisions)."""
    return {
        "tools": tuple(sorted(t.h for t in cell.tools.values())),
        "tool_tcp": cell.tool_tcps(),
        "external_programs": (cell.tool_change.program,) if cell.tool_change.mode == "callp" else (),
        "tool_change_home": tuple(cell.tool_change.home_deg),
        "collisions": CellCollisions(cell, robot, parts, operations),
    }


def cell_verify_settings(
    values: dict, cell: Cell, robot: RobotModel, parts: list | None = None, operations: list | None = None
) -> VerifySettings:
    """The verifier's limits for a job ([verify]) in a cell (cell_checks)."""
    return verify_settings(values, **cell_checks(cell, robot, parts, operations))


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
