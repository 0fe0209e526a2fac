"""The pipeline's stages as plain functions of their inputs (no file I/O; see DESIGN.md).

model -> layers -> toolpath (part frame) -> placement -> robot frame (+ surface compensation)
-> post (programs + G-code). pipeline.inputs reads the job's files; these take the values.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import trimesh

from pipeline import __version__
from pipeline.celltools import cell_checks, contact_rules, job_tools
from pipeline.inputs import StereoInputs
from pipeline.settings import build, verify_settings
from postproc.bead import ScrewPlan, bead_summary
from postproc.fixtures import check_fixtures
from postproc.gcode import (
    cnc_gcode,
    deposit_segments,
    deposit_totals,
    extruder_gcode,
    material_text,
    screw_machining_gcode,
    screw_plan,
)
from postproc.nachi import program_name, program_texts
from postproc.placecheck import motion_fault
from postproc.screw import Melt, Screw
from postproc.settings import (
    CellSignals,
    ExtruderSettings,
    MachiningSettings,
    MotionSettings,
    NachiSettings,
    VerifySettings,
)
from postproc.travel import lift_travels
from robot.cell import Cell
from robot.collision import CellCollisions
from robot.evaluate import counted_moves
from robot.exceptions import InputError, PlanningError, RobohmError
from robot.kinematics import fk
from robot.model import RobotModel
from robot.placement import Placement, best_placement
from robot.poses import pose_matrix, pose_vector
from robot.trajectory import MotionLimits
from slicing.bead import bead_voids, track_spacing
from slicing.layers import Layer, slice_layers
from slicing.multiaxis import plan_toolpath
from slicing.parametric import block
from slicing.parts import centre_on_base, check_part_size
from slicing.raster import zigzag_toolpath
from slicing.sequence import build_plan
from slicing.text import text_model
from slicing.toolpath import DEPOSIT, KIND_NAMES, MACHINE, TRAVEL, WORK_KINDS, Toolpath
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
    out.metadata.update({k: v for k, v in part.metadata.items() if k.startswith("robohm_")})
    return out


def part_size_check(mesh: trimesh.Trimesh, process: dict) -> None:
    """A model file's part must hold two layers and two tracks (slicing.parts.check_part_size)."""
    check_part_size(mesh, process["layer_height_mm"], process["track_width_mm"])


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
    """The zigzag work path in the part frame (at most limits["max_path_points"] points); a machining job
    mills its layers from the top down (each pass takes the layer under the one before)."""
    return zigzag_toolpath(
        layers[::-1] if process["kind"] == "machine" else layers,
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
    metric: str = "physical",
    accept=None,
) -> Placement:
    """The part's placement: where the stereo markers say it is, else the job's fixed transform,
    else the best of a search (robot.placement) among the candidates accept(T_base_part) finds sound
    (placement_check). On a cell's table ([placement] on = "table") the
    search runs over x, y and the rotation with the base on the build plate, and a located or fixed
    part must rest on the plate (or on the measured surface) within the cell's tolerance.
    load_n: the downward load (N) for the deflection term when [placement] load_n does not say;
    metric: the search's accuracy metric ([accuracy] metric)."""
    on_table = cell is not None and placement["on"] == "table"
    if stereo is not None:
        found = _located(stereo, measurement)
    elif placement["transform"] is not None:
        T = pose_matrix(np.asarray(placement["transform"], dtype=float))[0]
        how = "fixed transform [x, y, z, Rz, Ry, Rx] = " + ", ".join(f"{v:g}" for v in placement["transform"])
        found = Placement(T, {}, [], {}, how)
    else:
        found = _searched(path, robot, placement, limits, cell if on_table else None, load_n, metric, accept)
    if on_table:
        _check_on_table(found, path, cell, measurement)
        if stereo is not None and measurement["probe_csv"] is None and measurement["scan"] is None:
            found = _rested(found, cell)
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
    path: Toolpath,
    robot: RobotModel,
    placement: dict,
    limits: dict,
    cell: Cell | None,
    load_n: float,
    metric: str,
    accept=None,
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
    if cell is not None:
        _check_fits_plate(path, cell, placement["angles_deg"])
    try:
        return _best(robot, path, placement, limits, cell, r, weights, load, metric, accept)
    except PlanningError as exc:  # say how big the part is against the plate and the robot's reach
        raise PlanningError(f"{exc}; {_sizes(path, cell, robot)}") from None


def _best(robot, path, placement, limits, cell, r, weights, load, metric, accept) -> Placement:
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
        metric=metric,
        moves=counted_moves(path.kind != TRAVEL, path.layer, metric),
        accept=accept,
        footprint=_footprint(path, cell) if cell is not None else None,
    )


#: Random configurations the robot's reach is estimated from (seeded: the same figure every run).
REACH_SAMPLES = 4000


def _sizes(path: Toolpath, cell: Cell | None, robot: RobotModel) -> str:
    """The part's extent, the plate's and the robot's reach, for a placement that failed."""
    lo, hi = path.points.min(axis=0), path.points.max(axis=0)
    d = hi - lo
    q = np.random.default_rng(0).uniform(robot.joint_limits[:, 0], robot.joint_limits[:, 1], (REACH_SAMPLES, 6))
    reach = float(np.hypot(*fk(robot, q)[:, :2, 3].T).max())
    text = f"the path spans {d[0]:.0f} x {d[1]:.0f} x {d[2]:.0f} mm"
    if cell is not None:
        x0, x1, y0, y1 = cell.table_xy
        text += f", the build plate {x1 - x0:.0f} x {y1 - y0:.0f} mm"
    return text + f", and the robot reaches about {reach:.0f} mm from its J1 axis with this tool"


def _check_fits_plate(path: Toolpath, cell: Cell, angles_deg) -> None:
    """PlanningError when the part's footprint on the plate (its work near the base: _footprint) is
    larger than the build plate at every search angle."""
    low, (bx0, bx1, by0, by1) = _footprint(path, cell)
    if not len(low):
        return
    work = low[:, :2]
    x0, x1, y0, y1 = cell.table_xy
    size = np.array([bx1 - bx0, by1 - by0])
    for a in np.radians(np.asarray(angles_deg, dtype=float)):
        c, s_ = np.cos(a), np.sin(a)
        turned = work @ np.array([[c, s_], [-s_, c]])
        if np.all(np.ptp(turned, axis=0) <= size):
            return
    d = np.ptp(work, axis=0)
    raise PlanningError(
        f"the part is larger than the build plate of {cell.name}: its base spans {d[0]:.0f} x {d[1]:.0f} mm, the "
        f"plate {x1 - x0:.0f} x {y1 - y0:.0f} mm, at none of [placement] angles_deg "
        f"({', '.join(f'{v:g}' for v in angles_deg)}) does it fit; scale the part down, split it, or give the "
        "cell a larger table ([cell] file)"
    )


def _footprint(path: Toolpath, cell: Cell) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The work points on the build plate (within two layers or the plate tolerance of the base; up to
    400 of them, part frame) and the plate's extent widened by its tolerance: what _check_on_table asks."""
    layer = float(path.meta.get("layer_height_mm", 1.0) or 1.0)
    low = np.flatnonzero((path.kind != TRAVEL) & (path.points[:, 2] <= max(2.0 * layer, cell.plate_tolerance_mm)))
    low = low[np.unique(np.linspace(0, len(low) - 1, min(len(low), 400)).astype(int))] if len(low) else low
    x0, x1, y0, y1 = cell.table_xy
    e = cell.plate_tolerance_mm
    return path.points[low], (x0 - e, x1 + e, y0 - e, y1 + e)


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


def _rested(found: Placement, cell: Cell) -> Placement:
    """A located part that stands on the build plate rests on it: its base at the plate's height, level,
    turned about z as the markers say (their height and tilt errors would drive the first layer's tool
    into the plate or lift it off)."""
    T = np.asarray(found.T_base_part, dtype=float)
    yaw = np.degrees(np.arctan2(T[1, 0], T[0, 0]))
    tilt = np.degrees(np.arccos(np.clip(T[2, 2], -1.0, 1.0)))
    rest = pose_matrix([T[0, 3], T[1, 3], cell.table_top_z, yaw, 0.0, 0.0])[0]
    dz = T[2, 3] - cell.table_top_z
    how = (
        f"{found.how}; its base set on the plate at z {cell.table_top_z:g} mm, level (the markers put it "
        f"{abs(dz):.2f} mm {'above' if dz > 0 else 'below'} and {tilt:.2f} deg off level)"
    )
    return Placement(rest, found.scores, found.table, found.maps, how)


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


def placement_check(path: Toolpath, robot: RobotModel, cell: Cell, values: dict, mesh, plan, surface=None):
    """accept(T_base_part) for the placement search: None when the part placed there lies on the build
    plate and (its path bent onto the measured surface, checked against the fixtures, its travels
    lifted) moves clear of the cell on a subsample of every layer and every joint move
    (postproc.placecheck), else why not."""
    process, meas = values["process"], values["measurement"]
    machines = values["model"]["multi_axis"] or bool((path.kind == MACHINE).any())
    tools = job_tools(cell, process, machines)
    motion = build(MotionSettings, values)

    def accept(T: np.ndarray) -> str | None:
        candidate = Placement(T, {}, [], {}, "candidate")
        pieces, operations = part_pieces(mesh, plan, candidate, process["kind"])
        vs = cell_verify_settings(values, cell, robot, pieces, operations)
        try:
            _check_on_table(candidate, path, cell, meas)
            bent = compensate_stage(robot_frame_stage(path, candidate), surface, meas)
            placed = clear_stage(bent, cell, values, pieces, vs.collisions)
        except RobohmError as exc:
            return str(exc)
        return motion_fault(robot, placed, tools, cell.tool_change, motion, vs, vs.collisions)  # may raise

    return accept


def clear_stage(path: Toolpath, cell: Cell, values: dict, pieces: list, collisions: CellCollisions) -> Toolpath:
    """The robot-frame path checked against the cell's fixtures and keep-outs (PlanningError when one
    cuts the part or lies in the tool's way along the work: postproc.fixtures) and with its travels
    lifted over what stands ([process] travel_clearance_mm: postproc.travel)."""
    process = values["process"]
    machines = values["model"]["multi_axis"] or bool((path.kind == MACHINE).any())
    uses = job_tools(cell, process, machines)
    check_fixtures(path, pieces, cell, collisions, {k: u.h for k, u in uses.items()})
    lifted, count = lift_travels(
        path, cell, {k: cell.tool(u.name) for k, u in uses.items()}, process["travel_clearance_mm"]
    )
    return lifted


def post_stage(
    path: Toolpath,
    robot: RobotModel,
    values: dict,
    job_name: str,
    verify: VerifySettings | None = None,
    cell: Cell | None = None,
    T_base_part: np.ndarray | None = None,
    job_hash: str = "",
    spill: Path | None = None,
):
    """NACHI programs (verified), the synced extruder G-code, the job's machining G-code and, if
    asked, the screw's machining G-code, every file headed by the job's provenance.

    values: the job's sections (pipeline.settings builds the postproc settings from them); cell:
    the tools (H=, TCP, enable output) and the tool change; T_base_part: the placement (the part
    frame of machining.gcode); job_hash: the job's content hash for the headers; spill: a folder
    to keep the files' texts in on disk (postproc.spilled), else they are held in memory. Returns
    ({file: text}, VerifyReport, JointPath, process summary dict).
    """
    post, process, ext, cnc = values["post"], values["process"], values["extruder"], values["cnc"]
    # a path that machines (a multi-axis plan, or robohm adapt's face milling) does so with [process] machine_tool
    machines = values["model"]["multi_axis"] or bool((path.kind == MACHINE).any())
    tools = job_tools(cell, process, machines) if cell is not None else None
    screw = Screw.scaled(ext["screw_diameter_mm"])
    extruder = build(ExtruderSettings, values)
    deposit_tool = cell.tool(tools[DEPOSIT].name).kind if tools is not None and DEPOSIT in tools else "extruder"
    w, h = process["track_width_mm"], process["layer_height_mm"]
    segs = (
        deposit_segments(path, w, h, screw, extruder)
        if deposit_tool == "extruder" and (path.kind == DEPOSIT).any()
        else []
    )
    motion = build(MotionSettings, values)
    plan = screw_plan(path, w, h, segs, screw, extruder, motion, MotionLimits.of(robot)) if segs else None
    summary = process_summary(path, process, screw, extruder, segs, plan)
    lim = MotionLimits.of(robot)
    summary["motion_limits"] = (
        f"TCP {lim.accel:g} mm/s2, jerk {lim.jerk:g} mm/s3 ({lim.smoothing_s:g} s to build the acceleration up), "
        f"joints {lim.joint_accel.min():g}..{lim.joint_accel.max():g} deg/s2, zones of A=1..8 "
        f"{lim.accuracy_mm[0]:g}..{lim.accuracy_mm[-1]:g} mm ({Path(robot.source).name} [motion])"
    )
    nachi_settings = build(NachiSettings, values, job=job_name)
    siblings = [program_name(robot.program_prefix, nachi_settings.number)]
    siblings += ["extruder.gcode"] if segs else []
    siblings += ["machining.gcode"] if (path.kind == MACHINE).any() else []
    siblings += ["screw_machining.gcode"] if post["screw_machining"] else []
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC") if post["date"] else None
    header = provenance(job_name, job_hash, tools, T_base_part, summary, motion, siblings, date)
    texts, report, jp = program_texts(
        robot,
        path,
        replace(nachi_settings, header=header, date=date),
        motion,
        build(CellSignals, values),
        verify_settings=verify,
        tools=tools,
        change=cell.tool_change if cell is not None else None,
        spill=spill,
    )
    files = texts  # the G-code files join the programs (on disk too, with spill)
    header = (*header, *report.cycle.header_lines())  # the G-code files state the cycle time the programs do
    if segs:
        files["extruder.gcode"] = extruder_gcode(
            path, w, h, screw, extruder, job=job_name, header=header, segments=segs, motion=motion, plan=plan
        )
    if post["screw_machining"]:
        files["screw_machining.gcode"] = screw_machining_gcode(screw, build(MachiningSettings, values), header=header)
    if (path.kind == MACHINE).any():
        frame, where = _cnc_frame(cnc["frame"], T_base_part, cell)
        h_tool = tools[MACHINE].h if tools is not None else 1
        files["machining.gcode"] = cnc_gcode(
            path.transformed(frame), spindle_rpm=cnc["spindle_rpm"], tool=h_tool, header=header, frame=where
        )
    return files, report, jp, summary


def _cnc_frame(name: str, T_base_part: np.ndarray | None, cell: Cell | None) -> tuple[np.ndarray, str]:
    """The transform from the robot base frame to machining.gcode's frame, and its description."""
    if name == "part":
        if T_base_part is None:
            raise InputError("[cnc] frame = 'part': the job has no placement to take the part frame from")
        return np.linalg.inv(T_base_part), "the part frame (origin at the base face centre, z up the build)"
    if cell is None:
        raise InputError("[cnc] frame = 'table': the job has no cell")
    x0, x1, y0, y1 = cell.table_xy
    T = np.eye(4)
    T[:3, 3] = [-(x0 + x1) / 2.0, -(y0 + y1) / 2.0, -cell.table_top_z]
    return T, "the table frame (origin at the build plate's centre, axes as the robot base)"


def process_summary(
    path: Toolpath, process: dict, screw: Screw, extruder: ExtruderSettings, segs: list, plan: ScrewPlan | None = None
) -> dict:
    """The process figures of a job for the headers and the report: bead, spacing, predicted voids
    (Paper V eqs 2-3), material (cm^3, g: what leaves the nozzle, primes and suck-backs included, when
    the screw's plan is given), flow and screw speed, the bead along the path (postproc.bead), the
    screw model's assumptions."""
    w, h = process["track_width_mm"], process["layer_height_mm"]
    spacing = track_spacing(w, process["overlap"])
    out = {
        "bead_mm": [w, h],
        "bead_shape": process["bead_shape"],
        "overlap": process["overlap"],
        "overlap_auto": bool(process.get("overlap_auto", False)),
        "spacing_mm": spacing,
        "voids": bead_voids(w, h, spacing, process["bead_shape"]),
    }
    if segs:
        melt = Melt()  # the melt deposit_segments sized the flow with
        totals = deposit_totals(segs, melt)
        f_d, f_p = screw.shape_factors()
        out.update(totals)
        out["min_rpm"] = min(g.rpm for g in segs)
        out["mean_flow_mm3_s"] = totals["volume_cm3"] * 1000.0 / max(totals["deposit_s"], 1e-9)
        layer_cm3: dict[str, float] = {}  # the material of each layer (a segment counts in its first point's)
        for g in segs:
            key = str(int(path.layer[g.start]))
            layer_cm3[key] = layer_cm3.get(key, 0.0) + g.volume_mm3 / 1000.0
        out["layer_cm3"] = layer_cm3
        if plan is not None:
            out["nominal_cm3"] = out["volume_cm3"]
            out.update(bead_summary(plan, melt.density))
        out["screw"] = (
            f"D {screw.diameter:.1f} mm, metering H {screw.metering_depth:.2f} mm x W {screw.channel_width():.2f} mm, "
            f"flight width {screw.flight_width:.2f} mm, F_d {f_d:.3f}, F_p {f_p:.3f}, head pressure "
            f"{extruder.head_pressure / 1e6:g} MPa, Carreau mu0 {melt.mu0:g} Pa*s, mu_inf {melt.mu_inf:g} Pa*s, "
            f"melt density {melt.density:g} kg/m3"
        )
    return out


def provenance(job_name, job_hash, tools, T_base_part, summary, motion, siblings, date) -> tuple[str, ...]:
    """The header lines every emitted file carries (each at most 120 characters)."""
    lines = [f"robohm {__version__}; job {job_name}; content hash {job_hash[:16] or 'none'}"]
    lines.append("units: mm, mm/s, deg (poses x y z Rz Ry Rx, R = Rz Ry Rx); flow mm3/s; screw rpm")
    for kind, t in sorted((tools or {}).items()):
        tcp = pose_vector(t.tcp)[0]
        lines.append(
            f"tool {t.name} H={t.h} for {KIND_NAMES[kind]}, TCP {' '.join(f'{v:.3f}' for v in tcp)}"
            + (f", output O{t.output}" if t.output is not None else ", no enable output")
        )
    if T_base_part is not None:
        v = pose_vector(np.asarray(T_base_part))[0]
        lines.append(f"placement: part frame in the robot base at {' '.join(f'{x:.3f}' for x in v)}")
    if motion.compensate_deflection:
        loads = ", ".join(f"{t.name} {t.mass_kg:g} kg" for _, t in sorted((tools or {}).items()) if t.mass_kg > 0)
        lines.append(
            f"targets PRE-COMPENSATED for the tool weight ({loads or 'none'}) on the joint stiffnesses: above the plan"
        )
    if "volume_cm3" in summary:
        lines.append(
            f"material {material_text(summary['volume_cm3'], summary['mass_g'], summary['material'], True)}; flow "
            f"{summary['mean_flow_mm3_s']:.0f} mm3/s mean, screw {summary['min_rpm']:.1f}..{summary['max_rpm']:.1f} rpm"
        )
    lines.append(
        f"bead {summary['bead_mm'][0]:g} x {summary['bead_mm'][1]:g} mm ({summary['bead_shape']}), overlap "
        f"{summary['overlap']:.3f}, predicted voids {100 * summary['voids']:.1f} % (Paper V eq 3)"
    )
    lines.append("files that belong together: " + ", ".join(siblings))
    return tuple(lines)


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


def cell_verify_settings(
    values: dict, cell: Cell, robot: RobotModel, parts: list | None = None, operations: list | None = None
) -> VerifySettings:
    """The verifier's limits for a job ([verify]) in a cell (cell_checks), for targets pre-compensated
    for the tool's weight when [placement] compensate_deflection says so."""
    return verify_settings(
        values,
        **cell_checks(cell, robot, parts, operations, contact_rules(values)),
        compensated_deflection=values["placement"]["compensate_deflection"],
    )
