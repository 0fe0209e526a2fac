"""Loaded-arm throughput: 1e6 path points pre-compensated for the extruder's weight (target < 5 s),
and the loaded simulation of the result.

Run: .venv/bin/python bench/deflection.py [--points 1000000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from robot.cell import load_cell  # noqa: E402
from robot.deflection import gravity_model, loaded_joints, precompensate  # noqa: E402
from robot.evaluate import candidate_transforms, paper_path  # noqa: E402
from robot.kinematics import fk  # noqa: E402
from robot.model import load_robot  # noqa: E402
from robot.pathsolve import solve_path
from robot.poses import tool_frames  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    args = ap.parse_args()
    robot = load_robot("nachi_sc300f02")
    tool = load_cell("paper_cell").tools["extruder"]
    tool_model = robot.with_tool(tool.tcp)
    load_model, wrench = gravity_model(robot, tool.mass_kg, [0.0, 0.0, 300.0])
    path = paper_path(600.0, 300.0, 10.0, 20.0, 0.3)
    T = candidate_transforms(np.array([[0.0, -1600.0, 900.0]]), [0.0])[0]
    q = solve_path(tool_model, T @ tool_frames(path.points, path.axis)).q
    q = np.resize(q, (args.points, 6))
    t = time.perf_counter()
    q_cmd = precompensate(load_model, q, wrench)
    t_pre = time.perf_counter() - t
    t = time.perf_counter()
    qa = loaded_joints(load_model, q_cmd, wrench)
    t_sim = time.perf_counter() - t
    err = np.linalg.norm(fk(tool_model, qa)[:, :3, 3] - fk(tool_model, q)[:, :3, 3], axis=1)
    print(
        f"pre-compensation of {args.points:,} points: {t_pre:.2f} s (target < 5 s); loaded simulation "
        f"{t_sim:.2f} s; loaded TCP error after compensation {err.max():.1e} mm max"
    )


if __name__ == "__main__":
    main()
