"""The pipeline's stages as plain functions of their inputs (no file I/O; see DESIGN.md).

model -> layers -> toolpath (part frame) -> place (robot frame) -> post (programs + G-code).
"""

from __future__ import annotations

import numpy as np
import trimesh

from postproc.gcode import ExtruderSettings, MachiningSettings, cnc_gcode, extruder_gcode, screw_machining_gcode
from postproc.nachi import CellSignals, MotionSettings, NachiSettings, program_texts
from postproc.screw import Screw
from postproc.verify import VerifySettings
from robot.model import RobotModel
from robot.placement import Placement, best_placement
from robot.poses import pose_matrix
from slicing.layers import Layer, slice_layers
from slicing.models import centre_on_base, load_model
from slicing.parametric import block
from slicing.raster import zigzag_toolpath
from slicing.text import text_model
from slicing.toolpath import DEPOSIT, MACHINE, WORK_KINDS, Toolpath

def model_stage(model: dict) -> trimesh.Trimesh:
    """The part mesh in the part frame (base face centred on the origin), mm."""
    if model["block_mm"] is not None:
        return block(model["block_mm"])
    if model["text"] is not None:
        return text_model(model["text"], font=model["font"], height_mm=model["height_mm"], depth_mm=model["depth_mm"],
                          line_gap=model["line_gap"])
    mesh = load_model(model["file"], units=model["units"])
    out = centre_on_base(mesh)
    out.metadata["robohm_repairs"] = mesh.metadata.get("robohm_repairs", [])
    return out


def layers_stage(mesh: trimesh.Trimesh, process: dict, limits: dict, progress=None) -> list[Layer]:
    """Planar layers along +z of the part frame (at most limits["max_layers"])."""
    return slice_layers(mesh, process["layer_height_mm"], progress=progress, max_layers=limits["max_layers"])


def plan_stage(mesh: trimesh.Trimesh):
    """The multi-axis build plan (slicing.sequence) and the mesh in the plan's part frame."""
    from slicing.sequence import build_plan

    plan = build_plan(mesh)
    framed = mesh.copy()
    framed.apply_transform(plan.T_part_mesh)
    return plan, framed


def multiaxis_toolpath_stage(plan, process: dict) -> Toolpath:
    """Deposit and machine operations of a plan, each subpart along its own direction (part frame)."""
    from slicing.multiaxis import plan_toolpath

    return plan_toolpath(plan, process["layer_height_mm"], process["track_width_mm"], process["overlap"],
                         process["angles_deg"], process["clearance_mm"], process["speed_mm_s"],
                         process["travel_speed_mm_s"])


def toolpath_stage(layers: list[Layer], process: dict, limits: dict, progress=None) -> Toolpath:
    """The zigzag work path in the part frame (at most limits["max_path_points"] points)."""
    return zigzag_toolpath(layers, process["track_width_mm"], process["overlap"], process["angles_deg"],
                           process["perimeters"], process["clearance_mm"], process["speed_mm_s"],
                           process["travel_speed_mm_s"], WORK_KINDS[process["kind"]], progress=progress,
                           max_points=limits["max_path_points"])


def placement_stage(path: Toolpath, robot: RobotModel, placement: dict, measurement: dict, limits: dict) -> Placement:
    """The part's placement: where stereo markers say it is, else the job's fixed transform, else
    the best of a search (robot.placement)."""
    m = measurement
    if m["stereo_left"] is not None:
        from vision.stereo import StereoCalibration, locate_part, read_marker_layout

        import warnings

        calib = StereoCalibration.from_json(m["stereo_calibration"])
        layout = read_marker_layout(m["marker_layout"])
        with warnings.catch_warnings(record=True) as caught:  # into the report, not onto the console
            warnings.simplefilter("always")
            T, res = locate_part((m["stereo_left"], m["stereo_right"]), calib, layout, m["marker_dictionary"],
                                 max_residual_mm=m["max_marker_residual_mm"])
        how = (f"located by {len(res)} stereo markers: residuals {', '.join(f'{r:.3f}' for r in res)} mm "
               f"(max {res.max():.3f})")
        return Placement(T, {"marker_residuals_mm": res.tolist(), "warnings": [str(w.message) for w in caught]},
                         [], {}, how)
    if placement["transform"] is not None:
        T = pose_matrix(np.asarray(placement["transform"], dtype=float))[0]
        how = "fixed transform [x, y, z, Rz, Ry, Rx] = " + ", ".join(f"{v:g}" for v in placement["transform"])
        return Placement(T, {}, [], {}, how)
    r = placement["region"]
    weights = {"accuracy": placement["weight_accuracy"], "stiffness": placement["weight_stiffness"],
               "margin": placement["weight_margin"], "singularity": placement["weight_singularity"]}
    return best_placement(robot, path.points, path.axis, region=((r[0], r[1]), (r[2], r[3]), (r[4], r[5])),
                          step_mm=placement["step_mm"], angles_deg=placement["angles_deg"], weights=weights,
                          load=np.array([0.0, 0.0, -placement["load_n"], 0.0, 0.0, 0.0]), x_ref=tuple(placement["x_ref"]),
                          max_evaluations=limits["max_placement_evaluations"])


def placement_to_dict(p: Placement) -> dict:
    """A Placement as JSON-ready data (for the cache and placement.json)."""
    maps = {k: np.asarray(v).tolist() for k, v in p.maps.items()}
    return {"T_base_part": np.asarray(p.T_base_part).tolist(), "scores": p.scores, "table": p.table, "maps": maps, "how": p.how}


def placement_from_dict(d: dict) -> Placement:
    maps = {k: np.asarray(v, dtype=bool if k == "feasible" else float) for k, v in d["maps"].items()}
    return Placement(np.asarray(d["T_base_part"], dtype=float), d["scores"], d["table"], maps, d["how"])


def place_stage(path: Toolpath, placement: Placement) -> Toolpath:
    """The path moved into the robot frame."""
    return path.transformed(placement.T_base_part, frame="base")


def verify_settings(verify: dict, post: dict) -> VerifySettings:
    """The verifier's limits from a job's [verify] and [post] sections (the cell's tool: H = tool_number)."""
    return VerifySettings(margin_deg=verify["joint_limit_margin_deg"], max_tcp_speed_mm_s=verify["max_tcp_speed_mm_s"],
                          tools=(post["tool_number"],), min_wrist_deg=verify["min_wrist_deg"],
                          min_shoulder_mm=verify["min_shoulder_mm"], min_elbow_deg=verify["min_elbow_deg"],
                          allow_singularities=verify["allow_singularities"])


def post_stage(path: Toolpath, robot: RobotModel, post: dict, process: dict, placement: dict, job_name: str,
               verify: VerifySettings | None = None):
    """NACHI programs (verified), the synced extruder G-code and, if asked, the screw's machining G-code.

    Returns ({file: text}, verification Report, JointPath).
    """
    settings = NachiSettings(number=post["program_number"], chunk_steps=post["chunk_steps"],
                             callp_style=post["callp_style"], joint_speed_pct=post["joint_speed_pct"],
                             tool=post["tool_number"], job=job_name)
    motion = MotionSettings(work_zone_mm=post["work_zone_mm"], travel_zone_mm=post["travel_zone_mm"],
                            prime_s=post["prime_s"], retract_s=post["retract_s"], x_ref=tuple(placement["x_ref"]))
    signals = CellSignals(extruder_enable=post["extruder_output"], ink_enable=post["ink_output"],
                          laser_enable=post["laser_output"], spindle_enable=post["spindle_output"],
                          extruder_ready=post["extruder_ready_input"])
    tool_output = {"extruder": signals.extruder_enable, "laser": signals.laser_enable, "ink": signals.ink_enable,
                   "spindle": signals.spindle_enable}[process["tool"]]
    texts, report, jp = program_texts(robot, path, settings, motion, signals, verify_settings=verify,
                                      tool_output=tool_output, tool_kind=WORK_KINDS[process["kind"]])
    files = dict(texts)
    screw = Screw.scaled(post["screw_diameter_mm"])
    if process["tool"] == "extruder" and (path.kind == DEPOSIT).any():
        ext = ExtruderSettings(zone_temps=tuple(post["zone_temps_c"]), mode=post["extruder_mode"],
                               head_pressure=post["head_pressure_mpa"] * 1e6, enable_pin=post["extruder_enable_pin"],
                               retract_s=post["extruder_retract_s"])
        files["extruder.gcode"] = extruder_gcode(path, process["track_width_mm"], process["layer_height_mm"], screw, ext,
                                                 job=job_name)
    if post["screw_machining"]:
        ms = MachiningSettings(mode=post["screw_machining_mode"], tool=post["screw_tool_number"],
                               tool_diameter=post["screw_tool_diameter_mm"], spindle_rpm=post["screw_spindle_rpm"],
                               feed=post["screw_feed_mm_min"], depth_per_pass=post["screw_depth_per_pass_mm"])
        files["screw_machining.gcode"] = screw_machining_gcode(screw, ms)
    if (path.kind == MACHINE).any():
        # the hybrid cell's CNC side: the same machining path as plain G-code in the robot frame
        files["machining.gcode"] = cnc_gcode(path, spindle_rpm=post["cnc_spindle_rpm"], tool=post["tool_number"])
    return files, report, jp


def compensate_stage(path: Toolpath, measurement: dict):
    """The placed path bent onto the measured surface (probe grid or scan); (path, surface) or (path, None)."""
    from vision.compensate import compensate
    from vision.surface import fit_probe_surface, fit_scan_surface, read_points

    if measurement["probe_csv"] is not None:
        surface = fit_probe_surface(read_points(measurement["probe_csv"]), measurement["max_probe_deviation_mm"],
                                    str(measurement["probe_csv"]), measurement["probe_outliers"] == "warn")
    elif measurement["scan"] is not None:
        from vision.clouds import read_cloud

        surface = fit_scan_surface(read_cloud(measurement["scan"]),
                                   max_outlier_fraction=measurement["max_scan_outlier_fraction"])
    else:
        return path, None
    return compensate(path, surface, tilt=measurement["tilt_to_normal"], margin_mm=measurement["surface_margin_mm"]), surface
