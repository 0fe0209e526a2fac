"""Placement search throughput with collision rejection: fpm-large and bearing-seat (goal: at most 2x the
search without it).

Run: .venv/bin/python bench/placement.py [--runs 3]
Each sample's path is searched over its [placement] region on its cell's build plate (bearing-seat's
stereo location left out: its search runs over the riser, at 90 deg on a 10 mm grid), best of --runs,
first without asking the candidates for collisions, then with robohm's check (the planned motion on
a subsample of every layer against the cell and the part as built: pipeline.stages.placement_check).
Prints both times, their ratio and the chosen placement.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from pipeline import celltools, stages  # noqa: E402
from pipeline.inputs import read_cell, read_part  # noqa: E402
from pipeline.job import load_job  # noqa: E402
from robot.exceptions import RobohmError  # noqa: E402
from robot.model import load_robot  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
GRAVITY = 9.80665


#: Overrides of a sample's [placement] for the bench: the bearing seat's riser is cut to its footprint at
#: 90 deg (its stereo markers place it there), so its search runs at that angle on a fine grid.
OVERRIDES = {"bearing-seat": ("placement.angles_deg=[90]", "placement.step_mm=10")}


def prepared(name: str):
    """(job, robot, cell, mesh, plan, path) of a sample, its path in the part frame."""
    job = load_job(SAMPLES / name, OVERRIDES.get(name, ()))
    cell = read_cell(job.values)
    robot = load_robot(job["robot"]["model"])
    mesh = stages.model_stage(job["model"], read_part(job["model"]))
    plan = None
    if job["model"]["multi_axis"]:
        plan, mesh = stages.plan_stage(mesh)
        path = stages.multiaxis_toolpath_stage(plan, job["process"])
    else:
        layers = stages.layers_stage(mesh, job["process"], job["limits"])
        path = stages.toolpath_stage(layers, job["process"], job["limits"])
    return job, robot, cell, mesh, plan, path


def search(job, robot, cell, path, accept) -> str:
    """The search's outcome in a line: how it chose, or why it found nothing."""
    tool = celltools.main_tool(cell, job["process"])
    try:
        found = stages.placement_stage(
            path,
            robot.with_tool(tool.tcp),
            job["placement"],
            job["measurement"],
            job["limits"],
            None,
            cell,
            tool.mass_kg * GRAVITY,
            job["accuracy"]["metric"],
            *([accept] if accept is not None else []),
        )
    except RobohmError as exc:  # a search (without collision rejection) may choose a spot off the plate
        return f"refused: {exc}"
    return found.how


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="timed searches of each kind (best is printed)")
    args = ap.parse_args()
    for name in ("fpm-large", "bearing-seat"):
        job, robot, cell, mesh, plan, path = prepared(name)
        figures = {}
        for label in ("without", "with"):
            times = []
            for _ in range(args.runs):
                t = time.perf_counter()
                accept = None
                if label == "with":
                    if not hasattr(stages, "placement_check"):
                        break  # a tree from before collision rejection
                    accept = stages.placement_check(path, robot, cell, job.values, mesh, plan, None)
                found = search(job, robot, cell, path, accept)
                times.append(time.perf_counter() - t)
            if times:
                figures[label] = (min(times), found)
        line = f"{name}: {len(path):,} path points; search without collision rejection {figures['without'][0]:.2f} s"
        if "with" in figures:
            t, found = figures["with"]
            line += f", with {t:.2f} s ({t / figures['without'][0]:.2f}x; goal <= 2x): {found}"
        print(line + f" (best of {args.runs})")


if __name__ == "__main__":
    main()
