"""Collision checking throughput: fpm-large's verified program against paper_cell, the whole arm and the
whole tool (barrel and nozzle) at every simulated sample (goal: at most 1.5x the time before the tools
reached their TCPs; the figure to compare is "with collisions").

Run: .venv/bin/python bench/collisions.py [--runs 3]
Plans the sample job samples/fpm-large (800 x 800 x 500 mm, the 500 lb extruder), writes its
programs, then verifies them, best of --runs: without the cell's collision queries and with them
(robot links and the tool against the table, and the part as built so far). Prints the time each
takes, the configurations checked and the checks per second.

Then `robohm verify --cell` of a 32-move program in the paper cell with a 327,680-face fixture mesh
(an icosphere beside the work), in a fresh process, best of --runs (goal: at most 5 s, start-up and
the cell's loading included).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from pipeline.celltools import main_tool
from pipeline.inputs import read_cell, read_part  # noqa: E402
from pipeline.job import load_job  # noqa: E402
from pipeline.stages import (
    cell_verify_settings,
    layers_stage,
    model_stage,
    part_pieces,
    placement_stage,
    post_stage,
    robot_frame_stage,
    toolpath_stage,
)
from postproc.nachi_parse import scan_moves  # noqa: E402
from postproc.verify import verify  # noqa: E402
from robot.model import load_robot  # noqa: E402

JOB = Path(__file__).resolve().parents[1] / "samples" / "fpm-large"


def best(runs: int, work) -> tuple[float, object]:
    """The shortest wall time (s) of `runs` calls of work(), and its last result."""
    times, out = [], None
    for _ in range(runs):
        t = time.perf_counter()
        out = work()
        times.append(time.perf_counter() - t)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="timed runs of each verification (best is printed)")
    args = ap.parse_args()
    job = load_job(JOB)
    cell = read_cell(job.values)
    robot = load_robot(job["robot"]["model"])
    mesh = model_stage(job["model"], read_part(job["model"]))
    path = toolpath_stage(layers_stage(mesh, job["process"], job["limits"]), job["process"], job["limits"])
    tool = main_tool(cell, job["process"])
    placement = placement_stage(
        path, robot.with_tool(tool.tcp), job["placement"], job["measurement"], job["limits"], None, cell, 2224.0
    )
    placed = robot_frame_stage(path, placement)
    vs = cell_verify_settings(job.values, cell, robot, *part_pieces(mesh, None, placement, job["process"]["kind"]))
    files = post_stage(placed, robot, job.values, job.name, vs, cell)[0]
    tables = [scan_moves(text, name) for name, text in files.items() if not name.endswith(".gcode")]
    plain = replace(vs, collisions=None)
    verify(tables, robot, planned=placed, settings=plain)  # warm-up
    t_plain, _ = best(args.runs, lambda: verify(tables, robot, planned=placed, settings=plain))
    t_cell, report = best(args.runs, lambda: verify(tables, robot, planned=placed, settings=vs))
    added = t_cell - t_plain
    print(f"fpm-large: {report.moves} moves, {report.collision_checks:,} configurations checked against {cell.name}")
    print(
        f"verify without collisions {t_plain:.2f} s, with {t_cell:.2f} s (best of {args.runs}): {added:.2f} s added, "
        f"{report.collision_checks / max(added, 1e-9):,.0f} checks/s; {report.summary().splitlines()[0]}"
    )


def big_fixture_seconds(runs: int) -> float:
    """Best wall time (s) of robohm verify --cell with a 327,680-face fixture mesh (see the module note)."""
    code = (
        "import sys, trimesh\n"
        "from pathlib import Path\n"
        "from postproc.nachi import write_program\n"
        "from robot.model import load_robot\n"
        "from robot.poses import pose_matrix\n"
        "from slicing.parametric import block_toolpath\n"
        "out = Path(sys.argv[1])\n"
        "trimesh.creation.icosphere(7, 80.0).export(out / 'ball.stl')\n"
        "cell = (Path('robot/cells/paper_cell.toml')).read_text()\n"
        'cell += \'\\n[[fixture]]\\nname = "ball"\\nshape = "mesh"\\nfile = "ball.stl"\\nxyz = [500, -1300, 900]\\n\'\n'
        "(out / 'cell.toml').write_text(cell)\n"
        "T = pose_matrix([0, -1600, 1000, 0, 0, 0])[0]\n"
        "p = block_toolpath((10, 10, 1), 0.5, 2.0, 0.3).transformed(T, 'base')\n"
        "write_program(load_robot('nachi_sc300f02'), p, out / 'prog', 1)\n"
    )
    root = Path(__file__).resolve().parents[1]
    robohm = Path(sys.executable).with_name("robohm")
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-c", code, tmp], check=True, cwd=root)
        argv = [
            str(robohm),
            "verify",
            str(Path(tmp) / "prog" / "SC300F-01-A.001"),
            "--cell",
            str(Path(tmp) / "cell.toml"),
        ]
        times = []
        for _ in range(runs):
            t = time.perf_counter()
            subprocess.run(argv, check=True, capture_output=True)
            times.append(time.perf_counter() - t)
    return min(times)


if __name__ == "__main__":
    main()
    seconds = big_fixture_seconds(3)
    print(
        f"verify 32 moves with a 327,680-face fixture mesh: {seconds:.2f} s (goal <= 5 s): "
        f"{'met' if seconds <= 5.0 else 'NOT MET'}"
    )
