"""Closed-loop throughput: one adapt step (height map of a 1e6-point scan, re-plan of the layers
that follow) for a 500 x 500 mm layer (target < 5 s). The CLI's step adds the post and its
verification of the re-planned layers (as robohm run's post stage).

Run: .venv/bin/python bench/adapt.py [--points 1000000]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# bench/slicing.py is named like the package it measures: keep this folder off the import path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from robot.poses import pose_matrix  # noqa: E402
from slicing.parametric import block_toolpath  # noqa: E402
from vision.adapt import footprint_grid, layer_moves, plan_layers, top_height_map  # noqa: E402
from vision.adapt_settings import AdaptSettings


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    args = ap.parse_args()
    h = 5.0
    path = block_toolpath((500.0, 500.0, 100.0), h, 20.0, 0.3, clearance=20.0, deposit_speed=20.0, travel_speed=200.0)
    placed = path.transformed(pose_matrix([0.0, -1600.0, 735.0, 0.0, 0.0, 0.0])[0], frame="base")
    rng = np.random.default_rng(0)
    layer0 = placed.points[layer_moves(placed, 0)]
    t = time.perf_counter()
    grid = footprint_grid(layer0, 5.0, 10.0)
    lo, hi = layer0[:, :2].min(axis=0), layer0[:, :2].max(axis=0)
    xy = rng.uniform(lo, hi, (args.points, 2))
    cloud = np.column_stack([xy, layer0[0, 2] + 0.3 * np.sin(xy[:, 0] / 50.0) + rng.normal(0, 0.02, len(xy))])
    t_grid = time.perf_counter() - t
    t = time.perf_counter()
    z_scan, coverage = top_height_map(cloud, grid)
    t_map = time.perf_counter() - t
    layers = np.unique(placed.layer)[1:]
    t = time.perf_counter()
    plan = plan_layers(placed, grid, z_scan - layer0[0, 2], z_scan, np.zeros(z_scan.shape), layers, h, AdaptSettings())
    t_plan = time.perf_counter() - t
    print(
        f"adapt step, 500 x 500 mm layer ({int(grid.inside.sum()):,} cells of 5 mm), {args.points:,}-point scan: "
        f"grid {t_grid:.2f} s, height map {t_map:.2f} s (coverage {coverage:.0%}), re-plan of {len(layers)} layers "
        f"({len(plan.path.points):,} points) {t_plan:.2f} s; total {t_grid + t_map + t_plan:.2f} s (target < 5 s)"
    )


if __name__ == "__main__":
    main()
