"""The `robohm` command line: one argparse parser, one subcommand per capability.

Every RobohmError becomes one line on stderr and its exit code (2 bad input, 3 planning
failure, 4 verification failure); anything else escaping is a bug.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from typing import Callable, Sequence

import numpy as np
from rich.console import Console
from rich.table import Table

from pipeline import __version__
from robot.exceptions import INTERRUPTED, RobohmError

_COMMANDS: dict[str, Callable[[argparse.Namespace, Console], int]] = {}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite number")
    return value


def _robot_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robot",
        default="nachi_sc300f02",
        metavar="NAME_OR_TOML",
        help="built-in robot name or a robot TOML file (default: nachi_sc300f02)",
    )


def build_parser() -> argparse.ArgumentParser:
    """The full robohm argument parser."""
    parser = _Parser(prog="robohm", description="Robotic hybrid manufacturing: part -> NACHI programs + extruder G-code.")
    parser.add_argument("--version", action="version", version=f"robohm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("ik", help="inverse kinematics: every valid joint solution of a TCP pose")
    _robot_arg(p)
    p.add_argument("--pose", nargs=6, type=_number, required=True, metavar=("X", "Y", "Z", "RZ", "RY", "RX"),
                   help="TCP pose in the world frame: mm and degrees, R = Rz*Ry*Rx (NACHI convention)")
    p.add_argument("--all", action="store_true", help="also list branches outside the joint limits")

    p = sub.add_parser("fk", help="forward kinematics: the TCP pose of a joint configuration")
    _robot_arg(p)
    p.add_argument("--joints", nargs=6, type=_number, required=True, metavar=("J1", "J2", "J3", "J4", "J5", "J6"),
                   help="controller joint angles in degrees")

    p = sub.add_parser("slice", help="layers, contour points and the zigzag toolpath of a model or a text")
    p.add_argument("source", metavar="MODEL_OR_TEXT",
                   help="a model file (STEP/STP/STL/OBJ/PLY/3MF/GLB) or, if no such file exists, a text to write")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output folder (replaced whole on success)")
    p.add_argument("--layer", type=_number, default=0.2, metavar="MM", help="layer height, mm (default 0.2)")
    p.add_argument("--track", type=_number, default=2.0, metavar="MM", help="track width, mm (default 2)")
    p.add_argument("--overlap", type=_number, default=0.3, help="overlap between tracks, 0..1 (default 0.3)")
    p.add_argument("--angles", type=_number, nargs="+", default=[0.0, 90.0], metavar="DEG",
                   help="raster angle per layer, cycled (default 0 90)")
    p.add_argument("--perimeters", type=int, default=0, help="inset contour passes before the raster (default 0)")
    p.add_argument("--direction", type=_number, nargs=3, default=[0.0, 0.0, 1.0], metavar=("X", "Y", "Z"),
                   help="slicing direction in the part frame (default 0 0 1)")
    p.add_argument("--clearance", type=_number, default=5.0, metavar="MM", help="lift for travel moves, mm (default 5)")
    p.add_argument("--speed", type=_number, default=10.0, metavar="MM_S", help="deposition speed, mm/s (default 10)")
    p.add_argument("--travel-speed", type=_number, default=50.0, metavar="MM_S", help="travel speed, mm/s (default 50)")
    p.add_argument("--kind", choices=["deposit", "ink", "machine"], default="deposit", help="what the tool does (default deposit)")
    p.add_argument("--units", default=None, help="length unit of the model file if it does not say (mm, m, inch)")
    p.add_argument("--font", default=None, help="font for text: a TTF/OTF/TTC path[#face] or an alias "
                   "(dejavu-sans, noto-sans-cjk-sc, ...; default dejavu-sans)")
    p.add_argument("--height", type=_number, default=20.0, metavar="MM", help="text cap height, mm (default 20)")
    p.add_argument("--depth", type=_number, default=2.0, metavar="MM", help="text extrusion depth, mm (default 2)")
    p.add_argument("--preview", choices=["none", "svg", "png"], default="none", help="write a picture per layer")
    p.add_argument("--quiet", action="store_true", help="no progress bars")

    p = sub.add_parser("post", help="NACHI program (and extruder G-code) from a toolpath, verified before writing")
    p.add_argument("toolpath", metavar="TOOLPATH", help="toolpath .json or .csv (from robohm slice)")
    _robot_arg(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output folder (replaced whole on success)")
    p.add_argument("--at", nargs=6, type=_number, metavar=("X", "Y", "Z", "RZ", "RY", "RX"),
                   help="where the part frame sits in the robot's frame (mm, deg), for part-frame toolpaths")
    p.add_argument("--number", type=int, default=1, help="program number 0..9999 (default 1)")
    p.add_argument("--chunk-steps", type=int, default=2000, help="steps per chunk program (default 2000)")
    p.add_argument("--callp", choices=["plain", "bracket"], default="plain", help="CALLP operand style (default plain)")
    p.add_argument("--tool", type=int, default=1, help="tool number H= (default 1)")
    p.add_argument("--job", default="", help="job name for the header comments")

    p = sub.add_parser("run", help="run job folders: model -> layers -> paths -> place -> programs + report")
    p.add_argument("jobs", nargs="+", metavar="JOB_DIR", help="job folders (each with a job.toml)")
    p.add_argument("--jobs", dest="workers", type=int, default=1, metavar="N", help="run N jobs in parallel processes")
    p.add_argument("--executor", choices=["local", "dask"], default="local", help="where jobs run (dask needs dask.distributed)")
    p.add_argument("--scheduler", default=None, metavar="ADDR", help="Dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--no-cache", action="store_true", help="recompute every stage")
    p.add_argument("--quiet", action="store_true", help="no progress bars, only the result lines")
    p.add_argument("--verbose", action="store_true", help="also list the stages reused and recomputed")

    p = sub.add_parser("map", help="the papers' maps: joint sensitivity, accuracy, stiffness, track width (CSV + PNG)")
    p.add_argument("kind", choices=["sensitivity", "accuracy", "stiffness", "trackwidth"])
    _robot_arg(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output folder (replaced whole on success)")
    p.add_argument("--force", type=_number, nargs=6, default=None, metavar=("FX", "FY", "FZ", "MX", "MY", "MZ"),
                   help="stiffness: the TCP wrench in N and N*m (default the 2224 N extruder weight; add a cutting force)")
    p.add_argument("--executor", choices=["serial", "process", "dask"], default="serial",
                   help="accuracy: run the study's chunks serially, in 2 processes or on Dask")
    p.add_argument("--scheduler", default=None, metavar="ADDR", help="Dask scheduler address")

    p = sub.add_parser("place", help="best position and angle of a path in the robot's envelope")
    p.add_argument("source", metavar="JOB_OR_PATH_FILE", help="a job folder, or a part-frame toolpath .json/.csv")
    _robot_arg(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output folder (replaced whole on success)")
    p.add_argument("--region", type=_number, nargs=6, default=[-500, 500, -1800, -1200, 800, 1400],
                   metavar=("XMIN", "XMAX", "YMIN", "YMAX", "ZMIN", "ZMAX"), help="search region, mm")
    p.add_argument("--step", type=_number, default=100.0, metavar="MM", help="grid step, mm (default 100)")
    p.add_argument("--angles", type=_number, nargs="+", default=list(range(0, 360, 30)), metavar="DEG",
                   help="rotations about z (default every 30)")

    p = sub.add_parser("surface", help="B-spline surface of a probe grid or scan (fit + plot)")
    p.add_argument("points", metavar="PROBE_OR_SCAN", help="x, y, z rows (.csv/.xyz) or a .ply/.pcd scan, mm")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output folder (replaced whole on success)")

    p = sub.add_parser("compensate", help="bend a robot-frame toolpath onto a measured surface")
    p.add_argument("toolpath", metavar="PATH", help="toolpath .json/.csv in the robot frame")
    p.add_argument("surface", metavar="SURFACE", help="probe grid or scan the surface is fitted to")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output folder (replaced whole on success)")
    p.add_argument("--tilt", action="store_true", help="also turn the tool axis to the surface normal")
    p.add_argument("--margin", type=_number, default=0.0, metavar="MM", help="allowed distance beyond the measured area")

    p = sub.add_parser("locate", help="where the part is, from a stereo pair of marker images")
    p.add_argument("left", metavar="LEFT", help="the left image")
    p.add_argument("right", metavar="RIGHT", help="the right image")
    p.add_argument("calibration", metavar="CALIB", help="stereo calibration JSON")
    p.add_argument("layout", metavar="LAYOUT", help="marker layout CSV: id, x, y, z (part frame, mm)")
    p.add_argument("--dictionary", default="DICT_4X4_50", help="ArUco dictionary (default DICT_4X4_50)")
    p.add_argument("--max-residual", type=_number, default=1.0, metavar="MM",
                   help="fail when any marker is further than this from the fitted frame (default 1 mm)")

    p = sub.add_parser("plan", help="multi-axis build plan: subparts, build directions, precedence, fewest switches")
    p.add_argument("model", metavar="MODEL", help="part model (STEP/STL/...)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output folder (replaced whole on success)")
    p.add_argument("--layer", type=_number, default=2.0, metavar="MM", help="layer height of the subpart paths (default 2)")
    p.add_argument("--track", type=_number, default=4.0, metavar="MM", help="track width (default 4)")
    p.add_argument("--overlap", type=_number, default=0.3, help="track overlap (default 0.3)")
    p.add_argument("--units", default=None, help="length unit of the model file if it does not say")

    p = sub.add_parser("job-reference", help="print the job.toml reference (markdown)")

    p = sub.add_parser("verify", help="parse NACHI programs back and re-simulate them "
                                      "(exit 0 PASSED, 4 FAILED, 5 NOT VERIFIED)")
    p.add_argument("programs", nargs="+", metavar="PROGRAM", help="program files (a main program and its chunks)")
    _robot_arg(p)
    p.add_argument("--toolpath", default=None, help="planned toolpath (.json/.csv, robot frame) the TCP must follow")
    p.add_argument("--tool", type=int, action="append", default=None, metavar="H",
                   help="a tool number H= of the cell (repeat for several; default 1)")
    p.add_argument("--allow-singularities", action="store_true",
                   help="report points near a wrist, shoulder or elbow singularity as warnings, not failures")

    p = sub.add_parser("screw", help="G-code to machine the progressive screw, and an example extruder program")
    p.add_argument("--gcode", required=True, metavar="OUT_DIR", help="output folder (replaced whole on success)")
    p.add_argument("--mode", choices=["wrap", "helical"], default="wrap",
                   help="rotary-axis wrap (G1 X A Z) or helical G2 arcs (default wrap)")
    p.add_argument("--diameter", type=_number, default=50.8, metavar="MM", help="screw diameter, mm (default 50.8 = 2 in)")
    p.add_argument("--tool-diameter", type=_number, default=6.0, metavar="MM", help="cutter diameter, mm (default 6)")
    p.add_argument("--depth-per-pass", type=_number, default=2.5, metavar="MM", help="roughing depth of cut, mm (default 2.5)")
    return parser


def _wrote(console: Console, files) -> None:
    """List the files a command wrote."""
    for f in files:
        console.print(f"  wrote {f}")


def command(name: str):
    """Register a subcommand handler."""

    def deco(fn):
        _COMMANDS[name] = fn
        return fn

    return deco


@command("ik")
def _cmd_ik(args: argparse.Namespace, console: Console) -> int:
    from robot.kinematics import BRANCHES, ik, singularity_flags
    from robot.jointpath import FLAG_NAMES
    from robot.model import load_robot
    from robot.poses import pose_matrix

    model = load_robot(args.robot)
    T = pose_matrix(np.array(args.pose))
    q, exists = ik(model, T, limits=False)
    _, valid = ik(model, T, limits=True)
    table = Table(title=f"{model.name}: IK of ({', '.join(f'{v:g}' for v in args.pose)})")
    table.add_column("#", justify="right")
    table.add_column("branch")
    for j in range(6):
        table.add_column(f"J{j + 1} (deg)", justify="right")
    table.add_column("notes")
    shown = 0
    for b in range(8):
        if not exists[0, b] or (not valid[0, b] and not args.all):
            continue
        flags = int(singularity_flags(model, q[0, b])[0])
        notes = [f"near {name} singularity" for bit, name in FLAG_NAMES.items() if flags & bit]
        if not valid[0, b]:
            notes.append("outside joint limits")
        table.add_row(str(b), BRANCHES[b], *(f"{v:.3f}" for v in q[0, b]), ", ".join(notes))
        shown += 1
    if shown == 0:
        reason = "out of reach" if not exists.any() else "reachable only outside the joint limits (try --all)"
        sys.stderr.write(f"robohm ik: pose ({', '.join(f'{v:g}' for v in args.pose)}) is {reason} for {model.name}\n")
        return 3
    console.print(table)
    return 0


@command("fk")
def _cmd_fk(args: argparse.Namespace, console: Console) -> int:
    from robot.kinematics import fk
    from robot.model import load_robot
    from robot.poses import pose_vector

    model = load_robot(args.robot)
    q = np.array(args.joints)
    lo, hi = model.joint_limits.T
    outside = [f"J{j + 1}={q[j]:g} (limits {lo[j]:g}..{hi[j]:g})" for j in range(6) if not lo[j] <= q[j] <= hi[j]]
    v = pose_vector(fk(model, q))[0]
    console.print(f"{model.name}: TCP (x, y, z, Rz, Ry, Rx) = ({', '.join(f'{x:.3f}' for x in v)})  [mm, deg]")
    if outside:
        console.print(f"[yellow]warning:[/] outside the joint limits: {', '.join(outside)}")
    return 0


@command("slice")
def _cmd_slice(args: argparse.Namespace, console: Console) -> int:
    from pipeline.slicejob import SliceSettings, run_slice

    settings = SliceSettings(
        layer=args.layer, track=args.track, overlap=args.overlap, angles=tuple(args.angles),
        perimeters=args.perimeters, direction=tuple(args.direction), clearance=args.clearance,
        speed=args.speed, travel_speed=args.travel_speed, kind=args.kind, units=args.units,
        font=args.font, height=args.height, depth=args.depth, preview=args.preview,
    )
    result = run_slice(args.source, settings, args.output, console=None if args.quiet else console)
    console.print(result.summary())
    return 0


@command("post")
def _cmd_post(args: argparse.Namespace, console: Console) -> int:
    from pipeline.postjob import post_toolpath
    from postproc.nachi import NachiSettings
    from robot.model import load_robot
    from slicing.toolpath import load_toolpath

    model = load_robot(args.robot)
    path = load_toolpath(args.toolpath)
    settings = NachiSettings(number=args.number, chunk_steps=args.chunk_steps, callp_style=args.callp,
                             tool=args.tool, job=args.job)
    files, report = post_toolpath(model, path, args.output, settings, at=args.at)
    console.print(report.summary())
    _wrote(console, files)
    return 0


@command("run")
def _cmd_run(args: argparse.Namespace, console: Console) -> int:
    from pipeline.batch import run_jobs

    results = run_jobs(args.jobs, workers=args.workers, executor=args.executor, scheduler=args.scheduler,
                       use_cache=not args.no_cache, console=None if args.quiet else console)
    for r in results:
        stream = sys.stdout if r.code == 0 else sys.stderr
        stream.write(("" if r.code == 0 else "robohm run: ") + r.message + "\n")
        if args.verbose and r.code == 0 and not r.up_to_date:
            stream.write(f"  reused: {', '.join(r.reused) or 'nothing'}; computed: {', '.join(r.computed) or 'nothing'}\n")
    return max(r.code for r in results)


@command("map")
def _cmd_map(args: argparse.Namespace, console: Console) -> int:
    from pipeline.maps import write_map
    from robot.model import load_robot

    from contextlib import nullcontext

    from pipeline.batch import executor_for

    model = load_robot(args.robot)
    executor = executor_for(args.executor, args.scheduler)
    with (executor if executor is not None else nullcontext()), console.status(f"computing the {args.kind} map"):
        files, summary = write_map(args.kind, model, args.output, executor=executor, load=args.force)
    console.print(f"{args.kind}: {summary}")
    _wrote(console, files)
    return 0


@command("place")
def _cmd_place(args: argparse.Namespace, console: Console) -> int:
    from pathlib import Path

    from pipeline.maps import placement_files
    from pipeline.outputs import atomic_dir
    from robot.model import load_robot
    from robot.placement import best_placement
    from robot.poses import pose_vector

    model = load_robot(args.robot)
    src = Path(args.source)
    if src.is_dir():
        from pipeline.job import load_job
        from pipeline.stages import layers_stage, model_stage, toolpath_stage

        job = load_job(src)
        path = toolpath_stage(layers_stage(model_stage(job["model"]), job["process"], job["limits"]), job["process"],
                              job["limits"])
    else:
        from slicing.toolpath import load_toolpath

        path = load_toolpath(src)
        if path.frame != "part":
            from robot.exceptions import InputError

            raise InputError(f"{src}: the toolpath is already in the robot frame; give a part-frame toolpath")
    r = args.region
    with console.status("searching placements"):
        pl = best_placement(model, path.points, path.axis, region=((r[0], r[1]), (r[2], r[3]), (r[4], r[5])),
                            step_mm=args.step, angles_deg=args.angles)
    with atomic_dir(args.output) as tmp:
        names = placement_files(pl, tmp)
    v = pose_vector(pl.T_base_part)[0]
    console.print(pl.how)
    console.print("T_base_part (x, y, z, Rz, Ry, Rx) = (" + ", ".join(f"{x:.3f}" for x in v) + ")")
    console.print(", ".join(f"{k} {pl.scores[k]:.4g}" for k in ("accuracy", "deflection_mm", "margin_deg", "sigma_min")))
    _wrote(console, [Path(args.output) / n for n in names])
    return 0


@command("surface")
def _cmd_surface(args: argparse.Namespace, console: Console) -> int:
    from pipeline.visionjob import surface_outputs

    files, lines = surface_outputs(args.points, args.output)
    for line in lines:
        console.print(line)
    _wrote(console, files)
    return 0


@command("compensate")
def _cmd_compensate(args: argparse.Namespace, console: Console) -> int:
    from pipeline.visionjob import compensate_outputs

    files, line = compensate_outputs(args.toolpath, args.surface, args.output, args.tilt, args.margin)
    console.print(line)
    _wrote(console, files)
    return 0


@command("locate")
def _cmd_locate(args: argparse.Namespace, console: Console) -> int:
    from robot.poses import pose_vector
    from vision.stereo import StereoCalibration, locate_part, read_marker_layout

    calib = StereoCalibration.from_json(args.calibration)
    T, res = locate_part((args.left, args.right), calib, read_marker_layout(args.layout), args.dictionary,
                         max_residual_mm=args.max_residual)
    v = pose_vector(T)[0]
    console.print("T_base_part (x, y, z, Rz, Ry, Rx) = (" + ", ".join(f"{x:.3f}" for x in v) + ")  [mm, deg]")
    console.print("marker residuals: " + ", ".join(f"{r:.3f}" for r in res) + f" mm (max {res.max():.3f})")
    return 0


@command("plan")
def _cmd_plan(args: argparse.Namespace, console: Console) -> int:
    from pipeline.job import SCHEMA, check_number
    from pipeline.planjob import plan_outputs

    for flag, key in (("--layer", "layer_height_mm"), ("--track", "track_width_mm"), ("--overlap", "overlap")):
        check_number(flag, SCHEMA["process"][key], getattr(args, flag[2:]))
    plan, files = plan_outputs(args.model, args.output, args.layer, args.track, args.overlap, args.units)
    console.print(f"{len(plan.subparts)} subparts, {plan.switches} deposit/machine switches, order: "
                  + " ".join(f"{op[0].upper()}{i}" for op, i in plan.order))
    for s in plan.subparts:
        console.print(f"  subpart {s.index} ({s.name}): direction {np.round(s.direction, 3).tolist()}, {s.volume:.0f} mm3")
    _wrote(console, files)
    return 0


@command("job-reference")
def _cmd_job_reference(args: argparse.Namespace, console: Console) -> int:
    from pipeline.job import reference_markdown

    sys.stdout.write(reference_markdown() + "\n")
    return 0


@command("verify")
def _cmd_verify(args: argparse.Namespace, console: Console) -> int:
    from pipeline.postjob import verify_files
    from robot.model import load_robot

    from postproc.verify import VerifySettings

    settings = VerifySettings(tools=tuple(args.tool or (1,)), allow_singularities=args.allow_singularities)
    report = verify_files(load_robot(args.robot), args.programs, args.toolpath, settings)
    console.print(report.summary())
    return report.exit_code


@command("screw")
def _cmd_screw(args: argparse.Namespace, console: Console) -> int:
    from pipeline.postjob import screw_outputs
    from postproc.gcode import ExtruderSettings, MachiningSettings
    from postproc.screw import Screw

    screw = Screw.scaled(args.diameter)
    files = screw_outputs(args.gcode, screw, MachiningSettings(mode=args.mode, tool_diameter=args.tool_diameter,
                                                               depth_per_pass=args.depth_per_pass), ExtruderSettings())
    console.print(f"screw D {screw.diameter:.2f} mm, L {screw.length:.1f} mm, {float(screw.turns_at(screw.length)):.2f} "
                  f"flight turns; {float(screw.flow(60.0)) / 1000:.2f} cm3/s at 60 rpm against 10 MPa")
    _wrote(console, files)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `robohm` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 2
    console = Console(highlight=False, width=None if sys.stdout.isatty() else 160)
    return guarded(args.command, lambda: _COMMANDS[args.command](args, console))


def guarded(command: str, work: Callable[[], int]) -> int:
    """Run a command: every failure becomes one line on stderr and its exit code (see
    robot.exceptions); an unexpected exception is reported as an internal error (exit 1).
    Python warnings become "warning:" lines on stderr."""
    warnings.showwarning = lambda message, category, *rest, **kw: sys.stderr.write(
        f"robohm {command}: warning: {message}\n")
    try:
        return work()
    except RobohmError as exc:
        sys.stderr.write(f"robohm {command}: {exc}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write(f"robohm {command}: interrupted\n")
        return INTERRUPTED
    except RecursionError:
        sys.stderr.write(f"robohm {command}: an input is nested too deeply to read\n")
        return 2
    except MemoryError:
        sys.stderr.write(f"robohm {command}: the job needs more memory than this machine has; lower a size, "
                         "count or resolution setting\n")
        return 2
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        sys.stderr.write(f"robohm {command}: {where}{exc.strerror or exc}\n")
        return 2
    except Exception as exc:  # a bug: one line, not a traceback, and never a known failure's code
        sys.stderr.write(f"robohm {command}: internal error ({type(exc).__name__}: {exc}); please report it "
                         "with the input that caused it\n")
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
