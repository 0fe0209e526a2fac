"""The robohm subcommands beyond the kinematics: each a thin layer over the pipeline's modules.

Imported by pipeline.cli only for these commands (it brings in the heavy libraries).
"""

from __future__ import annotations

import argparse
import sys
from contextlib import nullcontext
from pathlib import Path

import numpy as np
from rich.console import Console

from pipeline.adaptjob import adapt_outputs
from pipeline.batch import executor_for, run_jobs
from pipeline.cli import command, wrote
from pipeline.cmdargs import given_options, toolpath_formats
from pipeline.inputs import read_part
from pipeline.job import SCHEMA, check_number, load_job, reference_markdown
from pipeline.jobfile import init_job
from pipeline.maps import placement_files, write_map
from pipeline.outputs import atomic_dir, folder_lock
from pipeline.planjob import plan_outputs
from pipeline.postjob import post_toolpath, screw_outputs, verify_files
from pipeline.stages import cell_checks, layers_stage, model_stage, toolpath_stage
from pipeline.stiffnessjob import stiffness_outputs
from pipeline.visionjob import compensate_outputs, surface_outputs
from postproc.gcode import ExtruderSettings, MachiningSettings
from postproc.nachi import NachiSettings
from postproc.screw import HEAD_PRESSURE_PA, Screw
from postproc.verify import VerifySettings
from robot.cell import load_cell
from robot.evaluate import counted_moves
from robot.exceptions import InputError
from robot.model import load_robot
from robot.placement import best_placement
from robot.poses import pose_vector
from slicing.toolpath import TRAVEL, load_toolpath
from vision.stereo import StereoCalibration, locate_part, read_marker_layout


def _default(args: argparse.Namespace, name: str, section: str, key: str):
    """An option's value, or job.toml's default of the key it stands for."""
    v = getattr(args, name)
    return SCHEMA[section][key].default if v is None else v


def _said(console: Console, lines: list[str], files) -> int:
    """Print a command's summary lines and the files it wrote; its exit code (0)."""
    for line in lines:
        console.print(line)
    wrote(console, files)
    return 0


@command("init")
def _cmd_init(args: argparse.Namespace, console: Console) -> int:
    toml = init_job(args.folder, model=args.model, text=args.text, force=args.force)
    console.print(f"wrote {toml}: every key at its default; run it with: robohm run {args.folder}")
    return 0


@command("post")
def _cmd_post(args: argparse.Namespace, console: Console) -> int:
    model = load_robot(args.robot)
    path = load_toolpath(args.toolpath)
    settings = NachiSettings(number=args.number, chunk_steps=args.chunk_steps, callp_style=args.callp, job=args.job)
    cell = load_cell(args.cell)
    with _status(args, console, f"posting and verifying {len(path)} points"):
        files, report = post_toolpath(
            model, path, args.output, settings, at=args.at, controller=args.controller, cell=cell, tool=args.tool
        )
    console.print(report.summary())
    wrote(console, files)
    return 0


@command("run")
def _cmd_run(args: argparse.Namespace, console: Console) -> int:
    results = run_jobs(
        args.jobs,
        workers=args.workers,
        executor=args.executor,
        scheduler=args.scheduler,
        use_cache=not args.no_cache,
        console=None if args.quiet else console,
        overrides=tuple(args.overrides),
    )
    for r in results:
        stream = sys.stdout if r.code == 0 else sys.stderr
        stream.write(("" if r.code == 0 else "robohm run: ") + r.message + "\n")
        if args.verbose and r.code == 0 and not r.up_to_date:
            stream.write(
                f"  reused: {', '.join(r.reused) or 'nothing'}; computed: {', '.join(r.computed) or 'nothing'}\n"
            )
    return max(r.code for r in results)


@command("map")
def _cmd_map(args: argparse.Namespace, console: Console) -> int:
    model = load_robot(args.robot)
    executor = executor_for(args.executor, args.scheduler)
    with executor if executor is not None else nullcontext(), _status(args, console, f"computing the {args.kind} map"):
        files, summary = write_map(
            args.kind,
            model,
            args.output,
            executor=executor,
            load=args.force,
            metric=_default(args, "metric", "accuracy", "metric"),
        )
    console.print(f"{args.kind}: {summary}")
    wrote(console, files)
    return 0


@command("place")
def _cmd_place(args: argparse.Namespace, console: Console) -> int:
    model = load_robot(args.robot)
    src = Path(args.source)
    metric = _default(args, "metric", "accuracy", "metric")
    if src.is_dir():
        job = load_job(src)
        mesh = model_stage(job["model"], read_part(job["model"]))
        path = toolpath_stage(layers_stage(mesh, job["process"], job["limits"]), job["process"], job["limits"])
        metric = args.metric or job["accuracy"]["metric"]
    else:
        path = load_toolpath(src)
        if path.frame != "part":
            raise InputError(f"{src}: the toolpath is already in the robot frame; give a part-frame toolpath")
    r = _default(args, "region", "placement", "region")
    with _status(args, console, "searching placements"):
        pl = best_placement(
            model,
            path.points,
            path.axis,
            region=((r[0], r[1]), (r[2], r[3]), (r[4], r[5])),
            step_mm=_default(args, "step", "placement", "step_mm"),
            angles_deg=_default(args, "angles", "placement", "angles_deg"),
            metric=metric,
            moves=counted_moves(path.kind != TRAVEL, path.layer, metric),
        )
    with atomic_dir(args.output) as tmp:
        names = placement_files(pl, tmp)
    v = pose_vector(pl.T_base_part)[0]
    console.print(pl.how)
    console.print("T_base_part (x, y, z, Rz, Ry, Rx) = (" + ", ".join(f"{x:.3f}" for x in v) + ")")
    console.print(
        ", ".join(f"{k} {pl.scores[k]:.4g}" for k in ("accuracy", "deflection_mm", "margin_deg", "sigma_min"))
    )
    wrote(console, [Path(args.output) / n for n in names])
    return 0


@command("adapt")
def _cmd_adapt(args: argparse.Namespace, console: Console) -> int:
    job = load_job(Path(args.job))
    # out/adapt-K/ sits in the job's out/: one writer of a job folder at a time
    with folder_lock(job.folder), _status(args, console, f"re-planning the layers after layer {args.after_layer}"):
        files, lines = adapt_outputs(job, args.scan, args.after_layer)
    return _said(console, lines, files)


@command("identify-stiffness")
def _cmd_identify_stiffness(args: argparse.Namespace, console: Console) -> int:
    model = load_robot(args.robot)
    if args.target is not None:
        T = np.eye(4)
        T[:3, 3] = args.target
        model = model.with_tool(T)
    with _status(args, console, "identifying the joint stiffnesses"):
        files, lines = stiffness_outputs(model, args.measurements, args.output)
    return _said(console, lines, files)


@command("surface")
def _cmd_surface(args: argparse.Namespace, console: Console) -> int:
    with _status(args, console, "fitting the surface"):
        files, lines = surface_outputs(args.points, args.output, _default(args, "units", "measurement", "units"))
    return _said(console, lines, files)


@command("compensate")
def _cmd_compensate(args: argparse.Namespace, console: Console) -> int:
    with _status(args, console, "compensating the path"):
        files, line = compensate_outputs(
            args.toolpath,
            args.surface,
            args.output,
            args.tilt,
            args.margin,
            toolpath_formats(args),
            _default(args, "units", "measurement", "units"),
        )
    console.print(line)
    wrote(console, files)
    return 0


@command("locate")
def _cmd_locate(args: argparse.Namespace, console: Console) -> int:
    calib = StereoCalibration.from_json(args.calibration)
    with _status(args, console, "locating the markers"):
        T, res = locate_part(
            (args.left, args.right),
            calib,
            read_marker_layout(args.layout),
            _default(args, "dictionary", "measurement", "marker_dictionary"),
            max_residual_mm=_default(args, "max_residual", "measurement", "max_marker_residual_mm"),
        )
    v = pose_vector(T)[0]
    console.print("T_base_part (x, y, z, Rz, Ry, Rx) = (" + ", ".join(f"{x:.3f}" for x in v) + ")  [mm, deg]")
    console.print("marker residuals: " + ", ".join(f"{r:.3f}" for r in res) + f" mm (max {res.max():.3f})")
    return 0


@command("plan")
def _cmd_plan(args: argparse.Namespace, console: Console) -> int:
    p = SCHEMA["process"]
    values = {}
    for flag, key in (("--layer", "layer_height_mm"), ("--track", "track_width_mm"), ("--overlap", "overlap")):
        values[key] = _default(args, flag[2:], "process", key)
        check_number(flag, p[key], values[key])
    with _status(args, console, "planning the build"):
        plan, files = plan_outputs(
            args.model,
            args.output,
            values["layer_height_mm"],
            values["track_width_mm"],
            values["overlap"],
            args.units,
            toolpath_formats(args),
        )
    console.print(
        f"{len(plan.subparts)} subparts, {plan.switches} deposit/machine switches, order: "
        + " ".join(f"{op[0].upper()}{i}" for op, i in plan.order)
    )
    for s in plan.subparts:
        console.print(
            f"  subpart {s.index} ({s.name}): direction {np.round(s.direction, 3).tolist()}, {s.volume:.0f} mm3"
        )
    wrote(console, files)
    return 0


@command("job-reference")
def _cmd_job_reference(args: argparse.Namespace, console: Console) -> int:
    if args.output is None:
        sys.stdout.write(reference_markdown() + "\n")
        return 0
    out = Path(args.output)
    tmp = out.with_name(f".{out.name}.robohm-tmp")
    try:
        tmp.write_text(reference_markdown() + "\n", encoding="utf-8")
        tmp.replace(out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise InputError(f"{out}: cannot write it ({exc.strerror})") from None
    wrote(console, [out])
    return 0


@command("verify")
def _cmd_verify(args: argparse.Namespace, console: Console) -> int:
    model = load_robot(args.robot)
    checks = cell_checks(load_cell(args.cell), model)
    settings = VerifySettings(allow_singularities=args.allow_singularities, **checks)
    with _status(args, console, f"verifying {len(args.programs)} program file(s)"):
        report = verify_files(model, args.programs, args.toolpath, settings)
    console.print(report.summary())
    return report.exit_code


@command("screw")
def _cmd_screw(args: argparse.Namespace, console: Console) -> int:
    out = args.output or args.gcode_dir
    if out is None:
        raise InputError("screw: the output folder is missing: give -o OUT")
    screw = Screw.scaled(_default(args, "diameter", "extruder", "screw_diameter_mm"))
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


def _status(args: argparse.Namespace, console: Console, text: str):
    """A spinner with the text while the work runs (nothing with --quiet)."""
    return nullcontext() if args.quiet else console.status(text)
