"""The motion model's throughput (issue 36): 1,000,000 moves timed with acceleration, jerk and blending
(goal <= 3 s), and the screw's steps and bead for the deposit segments of the same path.

Run: .venv/bin/python bench/motion.py [--moves 1000000] [--runs 3]
The path is bench/post.py's dense zigzag (1 mm moves over a 600 x 400 mm plate), each point moved by
up to 0.05 mm so every junction turns a little, every 7th move at 200 mm/s among 20 mm/s ones (a ramp
at each), an exact stop every 5,000 moves: the model's worst kind of path, not a cruise.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from post import dense_path  # noqa: E402

from postproc.gcode import deposit_segments, screw_plan  # noqa: E402
from postproc.screw import Screw  # noqa: E402
from postproc.settings import ExtruderSettings  # noqa: E402
from robot.model import load_robot  # noqa: E402
from robot.trajectory import MotionLimits, profile  # noqa: E402
from slicing.toolpath import DEPOSIT, TRAVEL  # noqa: E402

GOAL_S = 3.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=1_000_000)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    limits = MotionLimits.of(load_robot("nachi_sc300f02"))
    path = dense_path(args.moves)
    n = len(path)
    rng = np.random.default_rng(0)
    xyz = path.points + np.column_stack([rng.uniform(-0.05, 0.05, (n, 2)), np.zeros(n)])
    speed = np.full(n, 20.0)
    speed[1::7] = 200.0
    stop = np.zeros(n, dtype=bool)
    stop[::5000] = True
    joint = np.zeros(n, dtype=bool)
    joint[0] = True
    best = np.inf
    for _ in range(args.runs):
        t = time.perf_counter()
        p = profile(xyz, np.zeros((n, 6)), speed, joint, np.full(n, 1.0), stop, limits)
        best = min(best, time.perf_counter() - t)
    programmed = float((np.linalg.norm(np.diff(xyz, axis=0), axis=1) / speed[1:]).sum())
    verdict = "met" if best <= GOAL_S else "NOT MET"
    print(f"motion model, {n:,} moves: {best:.2f} s, best of {args.runs} (goal <= {GOAL_S:g} s) {verdict}")
    hours = (p.total_s / 3600, programmed / 3600)
    print(f"  the path takes {hours[0]:.2f} h with acceleration, {hours[1]:.2f} h at the programmed speeds")
    # the screw's plan for the path as deposit segments of 5,000 moves (an exact stop between them)
    kind = np.full(n, DEPOSIT, dtype=np.int8)
    kind[::5000] = TRAVEL
    deposit = path.__class__(xyz, path.axis, kind, path.layer, np.full(n, 20.0), width=np.full(n, 2.0), frame="base")
    segs = deposit_segments(deposit, 2.0, 1.0, Screw(), ExtruderSettings())
    t = time.perf_counter()
    plan = screw_plan(deposit, 2.0, 1.0, segs, limits=limits)
    took = time.perf_counter() - t
    steps = sum(len(g.flows) for g in plan.after)
    print(
        f"screw plan and bead, {len(segs)} segments ({n:,} moves, {steps:,} screw steps): {took:.2f} s; bead within "
        f"{100 * plan.bead_after.worst:.2f} % ({100 * plan.bead_before.worst:.1f} % at one speed per segment)"
    )


if __name__ == "__main__":
    main()
