"""`robohm map` (the papers' maps) and `robohm place` (a path's best placement in the envelope)."""

from __future__ import annotations

import argparse
from contextlib import nullcontext
from pathlib import Path

from rich.console import Console

from pipeline.batch import executor_for
from pipeline.cli.options import default, status, wrote
from pipeline.inputs import read_part
from pipeline.job import load_job
from pipeline.mapjob import write_map
from pipeline.outputs import atomic_dir
from pipeline.report.maps import placement_files
from pipeline.stages import layers_stage, model_stage, toolpath_stage
from robot.evaluate import counted_moves
from robot.exceptions import InputError
from robot.model import load_robot
from robot.placement import best_placement
from robot.poses import pose_vector
from slicing.toolpath import TRAVEL, load_toolpath


def map_(args: argparse.Namespace, console: Console) -> int:
    """A map of the papers (sensitivity, accuracy, stiffness, track width) as CSV and PNG."""
    model = load_robot(args.robot)
    executor = executor_for(args.executor, args.scheduler)
    with executor if executor is not None else nullcontext(), status(args, console, f"computing the {args.kind} map"):
        files, summary = write_map(
            args.kind,
            model,
            args.output,
            executor=executor,
            load=args.force,
            metric=default(args, "metric", "accuracy", "metric"),
        )
    console.print(f"{args.kind}: {summary}")
    wrote(console, files)
    return 0


def place(args: argparse.Namespace, console: Console) -> int:
    """The best position and rotation of a path in the envelope."""
    model = load_robot(args.robot)
    src = Path(args.source)
    metric = default(args, "metric", "accuracy", "metric")
    if src.is_dir():
        job = load_job(src)
        mesh = model_stage(job["model"], read_part(job["model"]))
        path = toolpath_stage(layers_stage(mesh, job["process"], job["limits"]), job["process"], job["limits"])
        metric = args.metric or job["accuracy"]["metric"]
    else:
        path = load_toolpath(src)
        if path.frame != "part":
            raise InputError(f"{src}: the toolpath is already in the robot frame; give a part-frame toolpath")
    r = default(args, "region", "placement", "region")
    with status(args, console, "searching placements"):
        pl = best_placement(
            model,
            path.points,
            path.axis,
            region=((r[0], r[1]), (r[2], r[3]), (r[4], r[5])),
            step_mm=default(args, "step", "placement", "step_mm"),
            angles_deg=default(args, "angles", "placement", "angles_deg"),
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
