"""The pipeline's stages as plain functions of their inputs (no file I/O; see DESIGN.md).

model -> layers -> toolpath (part frame) -> placement -> robot frame (+ surface compensation)
-> post (programs + G-code). pipeline.inputs reads the job's files; these take the values.
"""

from __future__ import annotations

import warnings

import numpy as np
import trimesh

from pipeline.inputs import StereoInputs
from pipeline.settings import build
from postproc.gcode import (
    ExtruderSettings,
    MachiningSettings,
    cnc_gcode,
    extruder_gcode,
    screw_machining_gcode,
)
from postproc.motion import CellSignals, MotionSettings
from postproc.nachi import NachiSettings, program_texts
from postproc.screw import Screw
from postproc.verify import VerifySettings
from robot.exceptions import InputError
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
from slicing.toolpath import DEPOSIT, MACHINE, WORK_KINDS, Toolpath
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
) -> Placement:
    """The part's placement: where the stereo markers say it is, else the job's fixed transform,
    else the best of a search (robot.placement)."""
    if stereo is not None:
        return _located(stereo, measurement)
    if placement["transform"] is not None:
        T = pose_matrix(np.asarray(placement["transform"], dtype=float))[0]
        how = "fixed transform [x, y, z, Rz, Ry, Rx] = " + ", ".join(f"{v:g}" for v in placement["transform"])
        return Placement(T, {}, [], {}, how)
    r = placement["region"]
    weights = {
        "accuracy": placement["weight_accuracy"],
        "stiffness": placement["weight_stiffness"],
        "margin": placement["weight_margin"],
        "singularity": placement["weight_singularity"],
    }
    return best_placement(
        robot,
        path.points,
        path.axis,
        region=((r[0], r[1]), (r[2], r[3]), (r[4], r[5])),
        step_mm=placement["step_mm"],
        angles_deg=placement["angles_deg"],
        weights=weights,
        load=np.array([0.0, 0.0, -placement["load_n"], 0.0, 0.0, 0.0]),
        x_ref=tuple(placement["x_ref"]),
        max_evaluations=limits["max_placement_evaluations"],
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


def post_stage(path: Toolpath, robot: RobotModel, values: dict, job_name: str, verify: VerifySettings | None = None):
    """NACHI programs (verified), the synced extruder G-code and, if asked, the screw's machining G-code.

    values: the job's sections (pipeline.settings builds the postproc settings from them).
    Returns ({file: text}, VerifyReport, JointPath).
    """
    post, process = values["post"], values["process"]
    signals = build(CellSignals, values)
    tool_output = {
        "extruder": signals.extruder_enable,
        "laser": signals.laser_enable,
        "ink": signals.ink_enable,
        "spindle": signals.spindle_enable,
    }[process["tool"]]
    texts, report, jp = program_texts(
        robot,
        path,
        build(NachiSettings, values, job=job_name),
        build(MotionSettings, values),
        signals,
        verify_settings=verify,
        tool_output=tool_output,
        tool_kind=WORK_KINDS[process["kind"]],
    )
    files = dict(texts)
    screw = Screw.scaled(post["screw_diameter_mm"])
    if process["tool"] == "extruder" and (path.kind == DEPOSIT).any():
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
        files["machining.gcode"] = cnc_gcode(path, spindle_rpm=post["cnc_spindle_rpm"], tool=post["tool_number"])
    return files, report, jp
